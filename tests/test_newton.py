"""The Newton solver on small closed-form systems: monotone and watchdog line searches.

Rosenbrock's residual r = (10 (x2 - x1^2), 1 - x1) from (-1.2, 1): the first full
Newton step lands on x1 = 1 exactly but raises |r| tenfold (4.9 -> 48.4), the second
is exact.  arctan(x) from x = 2: full Newton steps diverge (|x| grows every step).
"""

import math

import numpy as np
import pytest

from mfemcontact.solvers import newton


class Rosenbrock:
    scale = 0.0

    def residual(self, x):
        return np.array([10.0 * (x[1] - x[0] ** 2), 1.0 - x[0]])

    def linearise(self, x):
        return self.residual(x), np.array([[-20.0 * x[0], 10.0], [-1.0, 0.0]])


class Arctan:
    scale = 0.0

    def residual(self, x):
        return np.arctan(x)

    def linearise(self, x):
        return self.residual(x), np.array([[1.0 / (1.0 + x[0] ** 2)]])


def solve(system, x0, **kw):
    opts = newton.NewtonOptions(rtol=0.0, atol=1e-12, **kw)
    return newton.solve(system, np.array(x0, float), lambda K, r: np.linalg.solve(K, r), opts)


def test_watchdog_takes_the_non_monotone_full_step():
    res = solve(Rosenbrock(), [-1.2, 1.0], watchdog=3)
    assert res.converged
    np.testing.assert_allclose(res.x, [1.0, 1.0], atol=1e-12)
    assert res.iterations == 2
    assert res.residual_norms[1] > 5 * res.residual_norms[0]  # the relaxed step raised |r|
    assert res.log[0]["relaxed"] == 1 and res.log[1]["relaxed"] == 0


def test_monotone_line_search_backtracks_on_the_same_system():
    res = solve(Rosenbrock(), [-1.2, 1.0], watchdog=0)
    assert res.converged
    np.testing.assert_allclose(res.x, [1.0, 1.0], atol=1e-10)
    assert res.iterations > 2
    assert all(b <= a for a, b in zip(res.residual_norms, res.residual_norms[1:]))


@pytest.mark.parametrize("watchdog", [0, 3])
def test_diverging_full_steps_fall_back_to_backtracking(watchdog):
    pure = solve(Arctan(), [2.0], line_search=False, max_iterations=4)
    assert not pure.converged and abs(pure.x[0]) > 10  # plain Newton runs away
    res = solve(Arctan(), [2.0], watchdog=watchdog, max_iterations=40)
    assert res.converged
    assert abs(res.x[0]) < 1e-12
    if watchdog:
        # three relaxed steps raise |r|, then the iteration returns to x = 2 and halves the step
        assert [e["relaxed"] for e in res.log[:4]] == [1, 2, 3, 0]
        assert res.log[3]["step"] == 0.5 and res.log[3]["residual"] < math.atan(2.0)
    else:
        assert all(b < a for a, b in zip(res.residual_norms, res.residual_norms[1:]))


def test_a_run_stopped_inside_a_watch_hands_back_the_verified_iterate():
    res = solve(Arctan(), [2.0], watchdog=3, max_iterations=2)
    assert not res.converged
    assert res.residual_norms[-1] > math.atan(2.0)  # the relaxed iterates were worse
    assert res.x[0] == 2.0


def test_a_failing_linear_solve_ends_the_iteration_cleanly():
    from mfemcontact.errors import LinearSolverError

    def singular(K, r):
        raise LinearSolverError("singular matrix")

    res = newton.solve(Rosenbrock(), np.array([-1.2, 1.0]), singular, newton.NewtonOptions())
    assert not res.converged and "linear solve failed at iteration 1" in res.reason


class SwitchingSystem(Arctan):
    """arctan(x) from x = 1.3 (six Newton steps) with a made-up contact log: ``changed`` nodes
    per described iterate."""

    def __init__(self, changes, active=None):
        self.changes = list(changes)
        self.active = active
        self.described = 0

    def describe(self, x):
        n = self.changes[min(self.described, len(self.changes) - 1)]
        self.described += 1
        return {"changed": n} if self.active is None else {"changed": n, "active": self.active}


def _forcing_log(system, exact_while_changing):
    asked = []

    def linear_solve(K, r):
        asked.append(linear_solve.eta)
        linear_solve.eta = None
        return np.linalg.solve(K, r)

    linear_solve.eta = None

    def set_forcing(eta):
        linear_solve.eta = eta

    linear_solve.set_forcing = set_forcing
    opts = newton.NewtonOptions(rtol=0.0, atol=1e-12, forcing=0.01, exact_while_changing=exact_while_changing)
    res = newton.solve(system, np.array([1.3]), linear_solve, opts)
    assert res.converged and len(asked) >= 5
    return asked


def test_solves_are_exact_while_the_contact_set_changes():
    """The start and the first iterate change nodes (3, 2): those two solves get no forcing
    (None = the solver's own tolerance); once nothing changes the forcing is set."""
    asked = _forcing_log(SwitchingSystem([3, 2, 0]), exact_while_changing=True)
    assert asked[:2] == [None, None] and all(eta is not None for eta in asked[2:])
    # the switch off: every solve inexact, as before it existed
    asked = _forcing_log(SwitchingSystem([3, 2, 0]), exact_while_changing=False)
    assert all(eta is not None and eta <= 0.01 for eta in asked)


def test_a_system_that_reports_no_changes_gets_the_forcing_throughout():
    asked = _forcing_log(SwitchingSystem([0]), exact_while_changing=True)
    assert asked and all(eta is not None for eta in asked)


class NewtonCycle:
    """f(x) = x^3 - 2x + 2 from x = 0: full Newton steps cycle 0 -> 1 -> 0 -> ... (|f| = 2, 1),
    standing in for a contact solve whose iterates flip a node's state (``changed``)."""

    scale = 0.0

    def __init__(self, changed=1):
        self.changed = changed

    def residual(self, x):
        return x ** 3 - 2.0 * x + 2.0

    def linearise(self, x):
        return self.residual(x), np.array([[3.0 * x[0] ** 2 - 2.0]])

    def describe(self, x):
        return {"changed": self.changed}


def _cycle(system, atol):
    opts = newton.NewtonOptions(rtol=0.0, atol=atol, line_search=False, max_iterations=20)
    return newton.solve(system, np.array([0.0]), lambda K, r: np.linalg.solve(K, r), opts)


def test_a_contact_cycle_below_the_floor_ends_on_its_best_iterate():
    res = _cycle(NewtonCycle(), atol=1e-3)  # floor 1e3 x tol = 1 = |f(1)|
    assert res.converged and res.floor and res.x[0] == 1.0
    assert res.iterations == 1 + newton.NewtonOptions().cycle_window


def test_a_cycle_above_the_floor_or_without_state_changes_fails():
    assert not _cycle(NewtonCycle(), atol=1e-4).converged  # floor 0.1 < 1
    res = _cycle(NewtonCycle(changed=0), atol=1e-3)  # no contact change: a plain Newton cycle
    assert not res.converged and not res.floor and res.iterations == 20


def test_a_few_changes_among_many_active_nodes_keep_the_forcing():
    """3 of 1000 active nodes changing (a stick/slip front moving in a shear step) is below
    the 1 % of ``changing_fraction``: inexact solves; 30 of 1000 is above: exact."""
    asked = _forcing_log(SwitchingSystem([3], active=1000), exact_while_changing=True)
    assert all(eta is not None for eta in asked)
    asked = _forcing_log(SwitchingSystem([30, 30, 0], active=1000), exact_while_changing=True)
    assert asked[:2] == [None, None] and all(eta is not None for eta in asked[2:])


def test_the_cap_reached_while_states_flip_below_the_floor_ends_on_the_best_iterate():
    """A cycle that keeps finding slightly better iterates never counts cycle_window idle
    iterations; at the cap its best iterate is taken when it is below the floor."""
    opts = newton.NewtonOptions(rtol=0.0, atol=1e-3, line_search=False, max_iterations=3, cycle_window=50)
    res = newton.solve(NewtonCycle(), np.array([0.0]), lambda K, r: np.linalg.solve(K, r), opts)
    assert res.converged and res.floor and res.x[0] == 1.0
    opts = newton.NewtonOptions(rtol=0.0, atol=1e-3, line_search=False, max_iterations=3, cycle_window=50)
    res = newton.solve(NewtonCycle(changed=0), np.array([0.0]), lambda K, r: np.linalg.solve(K, r), opts)
    assert not res.converged


class Creep(NewtonCycle):
    """f(x) = x with the Jacobian taken as 10: each full step keeps 0.9 of x, a best iterate
    that creeps down (the a_H/74 solves at the floor) and never counts as an idle cycle."""

    def residual(self, x):
        return x.copy()

    def linearise(self, x):
        return self.residual(x), np.array([[10.0]])


def test_a_creeping_best_below_the_floor_ends_cycle_window_iterations_after_reaching_it():
    opts = newton.NewtonOptions(rtol=0.0, atol=1e-3, line_search=False, max_iterations=100)
    res = newton.solve(Creep(), np.array([1.0]), lambda K, r: np.linalg.solve(K, r), opts)
    # below the floor (1) from iteration 1; states flip: it ends at 1 + cycle_window
    assert res.converged and res.floor and res.iterations == 1 + opts.cycle_window
    assert res.x[0] == pytest.approx(0.9 ** (1 + opts.cycle_window))
    res = newton.solve(Creep(changed=0), np.array([1.0]), lambda K, r: np.linalg.solve(K, r), opts)
    # no state changes: a slow but honest convergence to tol, 0.9^k <= 1e-3 at k = 66
    assert res.converged and not res.floor and res.iterations == 66
