"""Hertz: frictionless small-load indentation of the spherical cap by the rigid plane.

Contact radius: the force-weighted second moment of the nodal contact forces,
a = sqrt(5/2 <r^2>_f), which is exact for the Hertz pressure
p0 sqrt(1 - r^2/a^2) and converges smoothly (the outermost active node itself
only brackets a to within an element).  Force-approach: the body is finite and
clamped at its bottom, so its approach w is Hertz's delta_H plus a compliance
linear in P; fitting w = alpha P^(2/3) + c P gives alpha, Hertz's coefficient
(9 / (16 R E*^2))^(1/3).
"""

import numpy as np
import pytest

from mfemcontact.physics import analytic
from mfemcontact.solvers import newton
from mfemcontact.fem.body import ElasticBody
from mfemcontact.solvers.linalg import newton_linear_solve
from mfemcontact.problems.surface import RigidPlane
from mfemcontact.physics.friction import FrictionLaw
from mfemcontact.physics.materials import MaterialLaw
from mfemcontact.fem.meshing import sphere_cap_mesh
from mfemcontact.problems.contact_problem import ContactProblem, Step

E, NU, R = 1.8e6, 0.49, 9.42e-3
MU, KAPPA = E / (2 * (1 + NU)), E / (3 * (1 - 2 * NU))
A_TARGET = 0.6e-3  # contact radius at the largest load: a / R = 0.064 (small strain)
LAWS = {"linear": MaterialLaw.linear(MU, KAPPA), "neo-hookean": MaterialLaw.neo_hookean(MU, KAPPA)}
MESHES = (0.2e-3, 0.1e-3)  # element size in the contact region


def indent(law, h):
    mesh = sphere_cap_mesh(element_size=2e-3, contact_element_size=h, contact_region_radius=1.5 * A_TARGET)
    body = ElasticBody(mesh, 1, law, "fbar")
    prob = ContactProblem(body, RigidPlane(z0=0.0), FrictionLaw.FRICTIONLESS)
    P_max = analytic.hertz_load_from_approach(A_TARGET ** 2 / R, R, E, NU)
    x = prob.initial_guess()
    solve = newton_linear_solve(prob)  # the production path: condensed, kept factorisation
    out = []
    for P in P_max * np.array([0.25, 0.6, 1.0]):
        prob.set_step(Step(P=P, dt=0.0, frictional=False))
        res = newton.solve(prob, x, solve)
        assert res.converged, res.reason
        x = res.x
        ev = prob.commit(x, 0.0)
        assert ev["P_contact"] == pytest.approx(P, rel=1e-8)  # equilibrium
        xc = body.X[prob.surface.nodes] + ev["u_true"].reshape(-1, 3)[prob.surface.nodes]
        f = ev["areas"] * -ev["lam_N"]
        a = np.sqrt(2.5 * np.sum(f * (xc[:, 0] ** 2 + xc[:, 1] ** 2)) / np.sum(f))
        out.append((P, ev["w"], a))
    P, w, a = np.array(out).T
    alpha, _ = np.linalg.lstsq(np.c_[P ** (2 / 3), P], w, rcond=None)[0]
    return abs(a[-1] / analytic.hertz_contact_radius(P[-1], R, E, NU) - 1), \
        abs(alpha / analytic.hertz_approach(1.0, R, E, NU) - 1)


@pytest.mark.parametrize("model", LAWS)
def test_hertz_contact_radius_and_force_approach(model):
    errors = np.array([indent(LAWS[model], h) for h in MESHES])
    print(f"{model}: |a/a_H - 1| = {errors[:, 0]}, |alpha/alpha_H - 1| = {errors[:, 1]} for h = {MESHES}")
    assert errors[-1, 0] < 0.02 and errors[-1, 1] < 0.02
    assert errors[-1, 0] < errors[0, 0]  # converging under refinement
