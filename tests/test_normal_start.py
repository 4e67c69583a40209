"""The start of the first normal step (``solver.normal_start``).

``approach`` translates the unloaded body by the Hertz approach delta = a^2 / R of the
step's load, so Newton starts from the nodes that translation pushes into the plane (a
disc of radius sqrt(2 R delta) = sqrt(2) a on the paraboloid) instead of the summit's
nodes.  The start must not change the answer: the frictionless normal step has one
solution, reached from both starts to the Newton tolerance.
"""

import numpy as np

from mfemcontact.problems.contact_problem import Step
from mfemcontact.runner import build_contact_problem, linear_solver, newton_options
from mfemcontact.solvers import newton
from mfemcontact.stepper import start_approach

from conftest import coarse_demo_scene


def _scene(tmp_path, **over):
    return coarse_demo_scene(tmp_path, "start", 0.25e-3, 2, **over)


def test_the_approach_is_hertz_and_rest_has_none(tmp_path):
    scene = _scene(tmp_path)
    P, R, mu = scene.loading.normal_load, scene.geometry.cap_radius, scene.material.mu
    a = (3.0 * 0.25 * P * R / (16.0 * mu)) ** (1.0 / 3.0)  # Hertz at nu = 1/2, a quarter of the load
    assert abs(start_approach(scene, 0.25 * P) - a * a / R) <= 1e-12 * a * a / R
    assert start_approach(scene.replace(solver__normal_start="rest"), 0.25 * P) is None
    assert start_approach(scene, 0.0) is None


def test_the_start_translates_the_body_and_presses_the_disc_into_the_plane(tmp_path):
    scene = _scene(tmp_path)
    prob = build_contact_problem(scene)
    delta = start_approach(scene, 0.25 * scene.loading.normal_load)
    x0 = prob.approach_start(delta)
    comp = prob.body.true_to_vdof_index() % 3
    ut = prob.displacement(x0)
    assert np.allclose(ut[comp == 2], delta) and np.allclose(ut[comp != 2], 0.0)
    assert prob.split(x0)[3] == delta
    # the nodes pushed into the plane: those within sqrt(2 R delta) of the axis (paraboloid),
    # counted from the geometry of the surface nodes, not from the code under test
    X = prob.surface.X
    z0 = prob.plane.z0
    pushed = (X[:, 2] + delta) > z0
    r = np.hypot(X[:, 0], X[:, 1])
    R = scene.geometry.cap_radius
    assert pushed.sum() > 10
    assert np.all(r[pushed] <= np.sqrt(2.0 * R * delta) * 1.01)


def test_both_starts_reach_the_same_first_step(tmp_path):
    """The first normal step (P/4, frictionless) from the summit and from the approach:
    the same displacements, multipliers and w to the Newton tolerance."""
    out = {}
    for start in ("rest", "approach"):
        scene = _scene(tmp_path, **{"solver.normal_start": start})
        prob = build_contact_problem(scene)
        P = 0.25 * scene.loading.normal_load
        prob.set_step(Step(P=P, dt=0.0, frictional=False))
        delta = start_approach(scene, P)
        x0 = prob.initial_guess() if delta is None else prob.approach_start(delta)
        res = newton.solve(prob, x0, linear_solver(scene, prob), newton_options(scene))
        assert res.converged, res.reason
        out[start] = (res.x, res.iterations, prob.evaluate(res.x))
    (xa, ia, ea), (xb, ib, eb) = out["rest"], out["approach"]
    assert np.linalg.norm(xa - xb) <= 1e-6 * np.linalg.norm(xa)
    assert ea["n_contact"] == eb["n_contact"] > 10
    print(f"Newton iterations: rest {ia}, approach {ib}")
