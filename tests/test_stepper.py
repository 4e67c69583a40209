"""One "advance a step" path for both phases of a contact run (mfemcontact.stepper.Stepper).

On the tiny demo scene of the resume tests: every committed step of the normal loading and of
the shear passes through ``Stepper.after_commit`` exactly once, in the order of the history
rows, with the increment the row records; a failed Newton solve is cut back by
``solver.step_cut`` and the step retried (the row counts the cut-back), as the scene says.
"""

import numpy as np
import pytest

from conftest import demo_scene_toml
from mfemcontact import stepper
from mfemcontact.io.scene import load_scene
from mfemcontact.runner import run_contact
from mfemcontact.solvers.newton import NewtonResult

TINY = {"scene.description": "demo_shear on a tiny mesh: stepper tests",
        "loading.shear_distance": 0.3e-3, "discretisation.rim_element_size": 0.4e-3,
        "output.checkpoint": False}


@pytest.fixture
def scene(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(demo_scene_toml("stepper_tiny", TINY))
    return load_scene(path)


def test_both_phases_commit_through_the_hook_and_a_failed_solve_is_cut_back(scene, tmp_path,
                                                                          monkeypatch):
    seen = []

    def hook(self, phase, inc, ev, before):
        seen.append((phase.name, inc.t, inc.d, inc.dt))
        return ev

    solve = stepper.newton.solve
    failed, first_step = [], []

    def first_shear_solve_fails(prob, x, lin, opts):
        # every attempt at the first shear step (friction_bound.solve's retries included) fails
        if prob.step.dt > 0 and (not first_step or prob.step is first_step[0]):
            first_step[:1] = [prob.step]
            failed.append(prob.step.dt)
            return NewtonResult(x=x, converged=False, iterations=1, reason="forced failure")
        return solve(prob, x, lin, opts)

    monkeypatch.setattr(stepper.Stepper, "after_commit", hook)
    monkeypatch.setattr(stepper.newton, "solve", first_shear_solve_fails)
    res = run_contact(scene, tmp_path / "out", progress=False)
    assert res.status == "ok"
    rows = res.history
    assert [s[0] for s in seen] == [r["phase"] for r in rows]
    normal = [r for r in rows if r["phase"] == "normal"]  # (the steps grow after easy ones)
    assert len(normal) >= 2 and normal[-1]["P"] == pytest.approx(scene.loading.normal_load, rel=1e-12)
    assert "shear" in [r["phase"] for r in rows]
    np.testing.assert_array_equal([s[1:] for s in seen], [(r["t"], r["d"], r["dt"]) for r in rows])
    first = next(r for r in rows if r["phase"] == "shear")
    # the attempts: at rho_T, at each smaller rho_T, with the matrix without dA/du (lagged areas
    # only after friction_bound.LAGGED_AFTER_CUTBACKS cut-backs in a row)
    assert failed == [scene.loading.dt_initial] * (2 + len(stepper.friction_bound.RHO_T_RETRIES))
    assert first["cutbacks"] == 1
    assert first["dt"] == pytest.approx(scene.loading.dt_initial * scene.solver.step_cut, rel=1e-12)
    assert first["d"] == pytest.approx(scene.loading.shear_velocity * first["dt"], rel=1e-12)
