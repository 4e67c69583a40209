"""Volumetric locking at nu = 0.4999: plain trilinear hexes lock, F-bar does not.

Reference with a closed form (Lame): a thick-walled cylinder a <= r <= b under an
internal pressure p, plane strain, outer surface free.  Small-strain elasticity gives

    u_r(r) = (1 + nu) p a^2 / (E (b^2 - a^2)) ((1 - 2 nu) r + b^2 / r),

the standard nearly incompressible locking benchmark (e.g. Simo & Rifai 1990, Zienkiewicz &
Taylor vol. 1).  The model is a quarter ring of one element thickness: u_z = 0 on both z
faces and u_x = 0 / u_y = 0 on the planes x = 0 / y = 0 (all exact for the plane-strain
solution, which has no shear stress on these planes).  The neo-Hookean law at p = 1e-6 mu
is linear to O(1e-6), well below the discretisation errors measured here.

F-bar p = 1 on the straight-sided (polygonal) rings of a refinement sequence converges at
order 2 to the closed form; the Richardson extrapolation of the sequence agrees with the
closed form to within the extrapolation's own error estimate; plain p = 1 on the same meshes
locks (a fraction of the closed-form displacement), and the old cantilever check is kept as
a bending case (F-bar p = 1 against p = 3, plain p = 1 locks).
"""

import math

import mfem.ser as mfem
import numpy as np
import pytest

from mfemcontact.solvers import newton
from mfemcontact.fem.body import ElasticBody, StaticProblem, direct_solve
from mfemcontact.physics.materials import MaterialLaw

MU, NU = 1.0, 0.4999
KAPPA = 2 * MU * (1 + NU) / (3 * (1 - 2 * NU))
LAW = MaterialLaw.neo_hookean(MU, KAPPA)
A_IN, B_OUT, PRESSURE = 1.0, 2.0, 1e-6 * MU


def lame_inner_displacement(nu=NU):
    """Closed-form u_r(a) of the plane-strain thick cylinder (m per unit of the lengths)."""
    E = 2 * MU * (1 + nu)
    a, b, p = A_IN, B_OUT, PRESSURE
    return (1 + nu) * p * a * a / (E * (b * b - a * a)) * ((1 - 2 * nu) * a + b * b / a)


class _Ring(mfem.VectorPyCoefficient):
    """(xi, eta, z) in [0,1]^2 x [0, H] -> quarter ring a <= r <= b, 0 <= theta <= pi/2."""

    def EvalValue(self, x):
        r = A_IN + (B_OUT - A_IN) * x[0]
        t = 0.5 * math.pi * x[1]
        return [r * math.cos(t), r * math.sin(t), x[2]]


class _RadialPressure(mfem.VectorPyCoefficient):
    def EvalValue(self, x):
        r = math.hypot(x[0], x[1])
        return [PRESSURE * x[0] / r, PRESSURE * x[1] / r, 0.0]


def ring_inner_displacement(n_r, locking):
    """Mean radial displacement of the inner surface, quarter ring with n_r x 2 n_r x 1 hexes."""
    mesh = mfem.Mesh.MakeCartesian3D(n_r, 2 * n_r, 1, mfem.Element.HEXAHEDRON, 1.0, 1.0,
                                     (B_OUT - A_IN) / n_r)
    mesh.Transform(_Ring(3))
    body = ElasticBody(mesh, 1, LAW, locking)
    # MakeCartesian3D faces: 1 z = 0, 6 z = H, 2 eta = 0 (y = 0), 4 eta = 1 (x = 0), 5 xi = 0 (r = a)
    fixed = np.concatenate([body.essential_true_dofs([1, 6], component=2),
                            body.essential_true_dofs([2], component=1),
                            body.essential_true_dofs([4], component=0)])
    marker = mfem.intArray([1 if attr == 5 else 0 for attr in range(1, 7)])
    coef = _RadialPressure(3)
    lf = mfem.LinearForm(body.fes)
    lf.AddBoundaryIntegrator(mfem.VectorBoundaryLFIntegrator(coef), marker)
    lf.Assemble()
    f = body.restrict_forces(np.array(lf.GetDataArray(), copy=True))
    prob = StaticProblem(body, fixed, np.zeros(body.n_true), f)
    res = newton.solve(prob, np.zeros(prob.free.size), direct_solve)
    assert res.converged, res.reason
    u = prob.full(res.x).reshape(-1, 3)
    X = body.true_coordinates().reshape(-1, 3)
    R = np.hypot(X[:, 0], X[:, 1])
    inner = np.isclose(R, A_IN)
    return float(np.mean((u[inner, 0] * X[inner, 0] + u[inner, 1] * X[inner, 1]) / R[inner]))


def richardson(values):
    """Observed order and extrapolated value of a sequence with h halved each time."""
    q1, q2, q3 = values[-3:]
    order = math.log2((q1 - q2) / (q2 - q3))
    return order, q3 + (q3 - q2) / (2 ** order - 1)


def check_fbar_sequence(levels):
    exact = lame_inner_displacement()
    fbar = [ring_inner_displacement(n, "fbar") for n in levels]
    plain = [ring_inner_displacement(n, "none") for n in levels]
    order, extrapolated = richardson(fbar)
    errors = [abs(v / exact - 1) for v in fbar]
    print(f"\nLame u_r(a): closed form {exact:.6e}; F-bar/closed form "
          + ", ".join(f"{v / exact:.5f}" for v in fbar)
          + f"; plain/closed form " + ", ".join(f"{v / exact:.4f}" for v in plain)
          + f"; observed order {order:.2f}; Richardson/closed form {extrapolated / exact:.6f}")
    # F-bar converges at the rate of p = 1 on a polygonal boundary (order 2)
    assert 1.7 < order < 2.3, order
    # the extrapolation meets the closed form within its own error estimate (the last
    # correction |Q_R - Q_3|) plus 1e-5 for the O(p/mu) = 1e-6 of the finite-strain law
    assert abs(extrapolated / exact - 1) < abs(extrapolated - fbar[-1]) / abs(exact) + 1e-5
    # every F-bar mesh within the error the rate predicts from the finest one (C h^2, C from it)
    h = np.array([1.0 / n for n in levels])
    C = errors[-1] / h[-1] ** 2
    for e, hh in zip(errors, h):
        assert e < 1.5 * C * hh ** 2 + 1e-5, (hh, e)
    # locking: on every mesh plain trilinear misses a large part of the closed form, ten
    # times or more F-bar's error (it recovers only slowly, 0.02 -> 0.80 of u_r from 2 to 32
    # elements across the wall, while F-bar is within 0.2 % from 8)
    plain_err = [abs(v / exact - 1) for v in plain]
    assert all(p > 10 * e for p, e in zip(plain_err, errors)), (plain_err, errors)
    assert plain_err[0] > 0.5, plain_err
    return fbar, plain, exact


def test_fbar_converges_to_the_lame_closed_form_and_plain_trilinear_locks():
    check_fbar_sequence([2, 4, 8, 16])


@pytest.mark.slow
def test_fbar_lame_fine_sequence():
    check_fbar_sequence([8, 16, 32, 64])


# -- bending: the cantilever kept as a second, bending-dominated case --------------------
L_BEAM = 5.0
LAW_BEAM = MaterialLaw.neo_hookean(MU, 2 * MU * (1 + 0.499) / (3 * (1 - 2 * 0.499)))


def tip_deflection(nx, ny, order, locking):
    mesh = mfem.Mesh.MakeCartesian3D(nx, ny, ny, mfem.Element.HEXAHEDRON, L_BEAM, 1.0, 1.0)
    body = ElasticBody(mesh, order, LAW_BEAM, locking)
    fixed = body.essential_true_dofs([5])  # MakeCartesian3D: attribute 5 is the face x = 0
    f = body.body_force(lambda X: np.array([0.0, 0.0, -1e-4 * MU]))
    prob = StaticProblem(body, fixed, np.zeros(body.n_true), f)
    res = newton.solve(prob, np.zeros(prob.free.size), direct_solve)
    assert res.converged, res.reason
    u = prob.full(res.x).reshape(-1, 3)
    X = body.true_coordinates().reshape(-1, 3)
    return u[np.isclose(X[:, 0], L_BEAM), 2].mean()


def test_cantilever_plain_trilinear_locks_fbar_does_not():
    """Bending at nu = 0.499 against a p = 3 run (10 x 2 x 2), itself converged to about
    1.5 % (a 20 x 4 x 4 p = 3 run differs by that much), hence the 3 % band for F-bar."""
    reference = tip_deflection(10, 2, 3, "none")
    assert tip_deflection(20, 4, 1, "none") / reference < 0.7
    assert abs(tip_deflection(20, 4, 1, "fbar") / reference - 1.0) < 0.03
