"""Adaptive step control: growth on easy steps, cut-back on failure, a clear error at the minimum."""

import pytest

from mfemcontact.solvers.stepping import StepController, SteppingError


def test_grows_on_easy_steps_up_to_the_maximum():
    c = StepController(h=0.1, h_min=0.01, h_max=0.2, growth=1.5, easy_iterations=5)
    c.accepted(3)
    assert c.h == pytest.approx(0.15)
    c.accepted(3)
    assert c.h == pytest.approx(0.2)
    c.accepted(9)  # a hard step does not grow
    assert c.h == pytest.approx(0.2)


def test_cuts_back_and_refuses_below_the_minimum_saying_where():
    c = StepController(h=0.1, h_min=0.02, h_max=1.0, cut=0.5)
    c.rejected("shear at d = 1 mm", "no convergence")
    c.rejected("shear at d = 1 mm", "no convergence")
    assert c.h == pytest.approx(0.025) and c.total_cutbacks == 2
    with pytest.raises(SteppingError, match=r"shear at d = 1 mm.*no convergence.*minimum 0.02"):
        c.rejected("shear at d = 1 mm", "no convergence")


def test_consecutive_cutback_limit_resets_after_success():
    c = StepController(h=1.0, h_min=1e-9, h_max=1.0, cut=0.5, max_cutbacks=2)
    c.rejected("x", "r")
    c.rejected("x", "r")
    c.accepted(10)
    c.rejected("x", "r")
    c.rejected("x", "r")
    with pytest.raises(SteppingError):
        c.rejected("x", "r")


def test_gross_sliding_by_the_stick_count_or_by_the_stick_zone():
    """loading.gross_sliding: stick_count waits for the sticking nodes (here two that stick
    again); stick_zone is there once no node has stuck at every shear step."""
    from types import SimpleNamespace

    import numpy as np

    from mfemcontact.physics.friction import STATE_OPEN, STATE_SLIP, STATE_STICK
    from mfemcontact.stepper import RunState, Shear

    def shear(rule):
        L = SimpleNamespace(shear_velocity=1e-4, shear_distance=1e-3, gross_sliding=rule, static_stick_fraction=0.0)
        return Shear(SimpleNamespace(loading=L))

    def ev(*states):
        st = np.array(states)
        return {"state": st, "n_contact": int((st != STATE_OPEN).sum()), "n_stick": int((st == STATE_STICK).sum())}

    zone = np.array([True, False, False, False])  # node 0 has stuck at every step so far
    later = RunState(x=np.zeros(1), ctl=None, t=1.0, stick_zone=zone)
    released = ev(STATE_OPEN, STATE_STICK, STATE_STICK, STATE_SLIP)  # node 0 lifted; 1, 2 stick again
    held = ev(STATE_STICK, STATE_SLIP, STATE_SLIP, STATE_SLIP)
    assert not shear("stick_count").gross(later, released)
    assert shear("stick_zone").gross(later, released) and not shear("stick_zone").gross(later, held)
    assert shear("stick_count").gross(later, ev(STATE_SLIP, STATE_SLIP, STATE_OPEN, STATE_SLIP))
    first = RunState(x=np.zeros(1), ctl=None, t=0.0)  # the first shear step starts the zone
    assert not shear("stick_zone").gross(first, held)
    assert shear("stick_zone").gross(first, ev(STATE_SLIP, STATE_SLIP, STATE_SLIP, STATE_OPEN))
    lost = RunState(x=np.zeros(1), ctl=None, t=1.0, stick_zone=None)  # not followed: the count
    assert not shear("stick_zone").gross(lost, released)


def test_a_stick_zone_run_stops_after_the_zone_is_gone(tmp_path):
    """The demo shear with gross_sliding = stick_zone: the run stops stop_after_gross_sliding
    after the first row whose stick zone is empty, and no later than the count rule's run."""
    from conftest import demo_scene_toml

    from mfemcontact.io.scene import load_scene
    from mfemcontact.runner import run_contact

    ends = {}
    for rule in ("stick_count", "stick_zone"):
        p = tmp_path / f"{rule}.toml"
        p.write_text(demo_scene_toml(rule, {"loading.gross_sliding": rule, "loading.shear_distance": 1.2e-3,
                                            "discretisation.rim_element_size": 0.4e-3,
                                            "loading.stop_after_gross_sliding": 0.05e-3}))
        res = run_contact(load_scene(p), tmp_path / rule, progress=False)
        assert res.status == "ok"
        shear_rows = [r for r in res.history if r["phase"] == "shear"]
        ends[rule] = shear_rows[-1]["d"]
        if rule == "stick_zone":
            k = next(j for j, r in enumerate(shear_rows) if r["n_zone"] == 0)
            assert k > 0 and shear_rows[k - 1]["n_zone"] > 0
            assert ends[rule] == pytest.approx(shear_rows[k]["d"] + 0.05e-3, rel=1e-9)
    assert ends["stick_zone"] <= ends["stick_count"] * (1 + 1e-12) and ends["stick_count"] < 1.2e-3


def test_a_step_that_ended_on_the_floor_grows_like_an_easy_one():
    """Its iterations went to nodes flipping at their threshold, which no shorter step removes."""
    c = StepController(h=0.1, h_min=0.01, h_max=1.0, growth=1.5, easy_iterations=5)
    c.accepted(25, floor=True)
    assert c.h == pytest.approx(0.15)
    c.accepted(25)
    assert c.h == pytest.approx(0.15)
