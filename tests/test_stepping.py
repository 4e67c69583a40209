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
