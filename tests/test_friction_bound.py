"""problems/friction_bound.py: the step solve and its fallbacks (a smaller rho_T, the bound
iteration of a pressure-dependent slip threshold).

The bound iteration (a fixed point on the threshold, each solve at fixed thresholds) must end
on the solution of the implicit law: the same state as Newton on the implicit law where that
converges."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from mfemcontact.io.scene import load_scene
from mfemcontact.physics.friction import STATE_SLIP
from mfemcontact.problems import friction_bound
from mfemcontact.problems.contact_problem import Step
from mfemcontact.runner import build_contact_problem, linear_solver, newton_options
from mfemcontact.solvers import newton

from conftest import demo_scene_toml


@pytest.fixture(scope="module")
def coulomb_orowan(tmp_path_factory):
    """(prob, solve, opts, x0) of the Coulomb-Orowan demo sphere at its first shear step; the
    tests solve it without committing, so they can share it."""
    return _pressed(tmp_path_factory.mktemp("co"), "coulomb-orowan")


def _pressed(tmp_path, friction: str, f: float = 2.0):
    """The demo sphere pressed to P (frictionless approach), and the first shear step set."""
    tmp_path.mkdir(parents=True, exist_ok=True)
    p = tmp_path / "s.toml"
    p.write_text(demo_scene_toml("bound", {"effects.friction": friction, "effects.friction_coefficient": f,
                                           "output.checkpoint": False}))
    scene = load_scene(p)
    prob = build_contact_problem(scene)
    solve, opts = linear_solver(scene, prob), newton_options(scene)
    x, P = prob.initial_guess(), scene.loading.normal_load
    for s in (0.5, 1.0):
        prob.set_step(Step(P=s * P, dt=0.0, frictional=False))
        res = newton.solve(prob, x, solve, opts)
        assert res.converged
        x = res.x
    prob.commit(x, 0.0)
    d = 0.15 * scene.hertz_radius  # well into partial slip
    prob.set_step(Step(P=P, dt=d / scene.loading.shear_velocity, plate=(d, 0.0), frictional=True))
    return prob, solve, opts, x


def test_bound_iteration_ends_on_the_implicit_solution(coulomb_orowan):
    prob, solve, opts, x0 = coulomb_orowan
    ref = newton.solve(prob, x0, solve, opts)
    assert ref.converged
    res = friction_bound.bound_iteration(prob, x0, solve, opts)
    assert res.converged and prob.frozen_limit is None
    outer = [e for e in res.log if "outer" in e]
    assert outer and res.iterations >= sum(e["inner_iterations"] for e in outer)
    scale = np.abs(ref.x).max()
    o = prob.block_offsets
    for k, name in enumerate(prob.block_names):  # each block to the Newton tolerance's size
        blk = slice(o[k], o[k + 1])
        if o[k + 1] > o[k]:
            ref_k = np.abs(ref.x[blk]).max() + 1e-300
            assert np.abs(res.x[blk] - ref.x[blk]).max() <= 1e-6 * ref_k, name
    # the state exercises the pressure-dependent branch: slipping nodes at f p < sigma
    ev = prob.evaluate(res.x)
    limit = friction_bound.threshold(prob, res.x)
    coulomb_slip = (ev["state"] == STATE_SLIP) & (limit < prob.sigma * (1 - 1e-9))
    assert coulomb_slip.sum() >= 3 and scale > 0
    # and the implicit residual there is at the Newton tolerance
    assert np.linalg.norm(prob.residual(res.x)) <= opts.atol + opts.rtol * max(ref.residual_norms[0], prob.scale)


def test_the_fallback_is_taken_only_for_a_pressure_dependent_threshold(tmp_path, coulomb_orowan):
    one = None
    for friction in ("tresca", "coulomb-orowan"):
        prob, solve, opts, x0 = _pressed(tmp_path, friction) if friction == "tresca" else coulomb_orowan
        one = replace(opts, max_iterations=1)  # too few: the implicit Newton fails
        res = friction_bound.solve(prob, x0, solve, one)
        assert not res.converged and prob.frozen_limit is None
        if friction == "tresca":
            assert not res.reason.startswith("bound iteration")
        else:
            assert res.reason.startswith("bound iteration 1: the solve at a fixed threshold failed")
        ok = friction_bound.solve(prob, x0, solve, opts)  # Newton converges: no fallback
        assert ok.converged and not any("outer" in e for e in ok.log)
    assert one is not None


def test_a_bound_iteration_that_does_not_converge_fails_cleanly(coulomb_orowan):
    prob, solve, opts, x0 = coulomb_orowan
    res = friction_bound.bound_iteration(prob, x0, solve, opts, max_outer=1, switch=0.0, retry=10)
    assert not res.converged and "no convergence in 1 outer iterations" in res.reason
    assert prob.frozen_limit is None


def test_a_failed_step_is_solved_again_at_a_smaller_rho_T(tmp_path, monkeypatch):
    """The rho_T retry: the first attempt fails (here made to, as a cycling Newton iteration
    does), the retry at 0.1 rho_T converges, and the state handed back is the solution at the
    scene's rho_T: the same state as the plain solve, its residual at the tolerance there, with
    rho_T restored and every attempt's iterations counted."""
    prob, solve, opts, x0 = _pressed(tmp_path, "tresca")
    ref = newton.solve(prob, x0, solve, opts)
    assert ref.converged and ref.iterations >= 3
    rho0 = prob.rho_T
    seen = []
    real = friction_bound.solve_law

    def cycling_at_rho0(p, x, ls, o, **kw):
        seen.append(p.rho_T / rho0)
        if p.rho_T == rho0:  # fails as a cycling iteration does: too few iterations
            return real(p, x, ls, replace(o, max_iterations=1), **kw)
        return real(p, x, ls, o, **kw)

    monkeypatch.setattr(friction_bound, "solve_law", cycling_at_rho0)
    res = friction_bound.solve(prob, x0, solve, opts)
    assert res.converged and seen == [1.0, 0.1]
    assert prob.rho_T == rho0 and {"rho_T_scale": 0.1} in res.log
    assert res.iterations >= 1 + 3  # the failed attempt and the retry
    tol = opts.atol + opts.rtol * max(ref.residual_norms[0], prob.scale)
    assert np.linalg.norm(prob.residual(res.x)) <= tol
    o = prob.block_offsets
    for k, name in enumerate(prob.block_names):
        blk = slice(o[k], o[k + 1])
        if o[k + 1] > o[k]:
            assert np.abs(res.x[blk] - ref.x[blk]).max() <= 1e-6 * (np.abs(ref.x[blk]).max() + 1e-300), name
    assert friction_bound.scale_used(res) == 0.1
    # the next step starts at the scale that converged: no failed attempt at rho_T first
    seen.clear()
    nxt = friction_bound.solve(prob, x0, solve, opts, start=0.1)
    assert nxt.converged and seen == [0.1] and friction_bound.scale_used(nxt) == 0.1
    assert np.linalg.norm(prob.residual(nxt.x)) <= tol and prob.rho_T == rho0
    # a retry ladder that fails throughout fails with every attempt's reason, rho_T restored
    monkeypatch.setattr(friction_bound, "solve_law",
                        lambda p, x, ls, o, **kw: real(p, x, ls, replace(o, max_iterations=1), **kw))
    bad = friction_bound.solve(prob, x0, solve, opts)
    assert not bad.converged and prob.rho_T == rho0
    assert "rho_T x 0.1:" in bad.reason and "rho_T x 0.01:" in bad.reason
    assert "rho_T x 0.01, matrix without dA/du:" in bad.reason and prob.area_tangent
    assert "rho_T x 0.01, lagged areas:" in bad.reason and not prob.lagged_area


def test_newton_without_the_area_term_in_the_matrix_ends_on_the_same_state(tmp_path):
    """The last resort of the retry: the matrix without the tributary-area term (a modified
    Newton method, the residual unchanged) converges, more slowly, to the exact solve's state."""
    prob, solve, opts, x0 = _pressed(tmp_path, "tresca")
    ref = newton.solve(prob, x0, solve, opts)
    prob.use_area_tangent(False)
    try:
        mod = newton.solve(prob, x0, solve, replace(opts, max_iterations=int(friction_bound.MODIFIED_ITERATION_FACTOR * opts.max_iterations)))
    finally:
        prob.use_area_tangent(True)
    assert ref.converged and mod.converged and mod.iterations > ref.iterations
    o = prob.block_offsets
    for k, name in enumerate(prob.block_names):
        blk = slice(o[k], o[k + 1])
        if o[k + 1] > o[k]:
            assert np.abs(mod.x[blk] - ref.x[blk]).max() <= 1e-6 * (np.abs(ref.x[blk]).max() + 1e-300), name


def test_a_retry_whose_polish_cycles_is_kept_and_logged(tmp_path, monkeypatch):
    """When Newton at the scene's rho_T cycles from the retry's solution too, that solution is
    kept: converged, logged as not polished, its residual at rho_T within 1/f of the tolerance."""
    prob, solve, opts, x0 = _pressed(tmp_path, "tresca")
    rho0 = prob.rho_T
    real_law, real_newton = friction_bound.solve_law, friction_bound.newton.solve
    monkeypatch.setattr(friction_bound, "solve_law", lambda p, x, ls, o, **kw: real_law(
        p, x, ls, replace(o, max_iterations=1) if p.rho_T == rho0 else o, **kw))

    def polish_cycles(p, x, ls, o, **kw):
        if p.rho_T == rho0 and o.max_iterations == friction_bound.POLISH_ITERATIONS:
            return newton.NewtonResult(x=x, converged=False, iterations=4, reason="cycles")
        return real_newton(p, x, ls, o, **kw)

    monkeypatch.setattr(friction_bound.newton, "solve", polish_cycles)
    res = friction_bound.solve(prob, x0, solve, opts)
    assert res.converged and prob.rho_T == rho0
    assert {"rho_T_scale": 0.1, "polished": False} in res.log and friction_bound.scale_used(res) == 0.1
    ref = real_newton(prob, x0, solve, opts)
    tol = opts.atol + opts.rtol * max(ref.residual_norms[0], prob.scale)
    assert np.linalg.norm(prob.residual(res.x)) <= tol / 0.1


def _failing_unless_lagged(monkeypatch, seen):
    """solve_law made to fail (one iteration) for every attempt but the lagged-area one."""
    real = friction_bound.solve_law

    def law(p, x, ls, o, **kw):
        seen.append((p.rho_T, p.lagged_area, p.area_tangent))
        return real(p, x, ls, o if p.lagged_area else replace(o, max_iterations=1), **kw)

    monkeypatch.setattr(friction_bound, "solve_law", law)


def test_a_step_without_a_solution_is_taken_with_lagged_areas_and_its_error_stated(tmp_path, monkeypatch):
    """The last fallback: every other attempt fails (made to), the lagged-area solve converges;
    when the polish with the current areas fails too (made to) the lagged solution is kept, with
    its model error area_lag in the log: the committed state's areas carry the contact forces
    (its residual with lagged areas at the tolerance), the current areas differ from them by
    that error; when the polish converges the step is the exact solution."""
    prob, solve, opts, x0 = _pressed(tmp_path, "tresca")
    ref = newton.solve(prob, x0, solve, opts)
    tol = opts.atol + opts.rtol * max(ref.residual_norms[0], prob.scale)
    seen = []
    _failing_unless_lagged(monkeypatch, seen)
    # the polish converges: an exact step
    res = friction_bound.solve(prob, x0, solve, opts)
    assert res.converged and friction_bound.lag_used(res) is None
    assert [m[1:] for m in seen] == [(False, True)] * 3 + [(False, False), (True, True)]
    assert {"rho_T_scale": 0.01} in res.log and np.linalg.norm(prob.residual(res.x)) <= tol
    o = prob.block_offsets
    assert np.abs(res.x[:o[1]] - ref.x[:o[1]]).max() <= 1e-6 * np.abs(ref.x[:o[1]]).max()
    # the polish fails: the lagged solution is kept and stated
    real_newton = friction_bound.newton.solve

    def polish_fails(p, x, ls, o, **kw):
        if not p.lagged_area and o.max_iterations == friction_bound.POLISH_ITERATIONS:
            return newton.NewtonResult(x=x, converged=False, iterations=4, reason="cycles")
        return real_newton(p, x, ls, o, **kw)

    monkeypatch.setattr(friction_bound.newton, "solve", polish_fails)
    seen.clear()
    kept = friction_bound.solve(prob, x0, solve, opts)
    lag = friction_bound.lag_used(kept)
    assert kept.converged and lag is not None and not prob.lagged_area
    assert lag == pytest.approx(friction_bound.area_lag(prob, kept.x), rel=1e-12)
    assert 1e-4 < lag < 0.1  # the areas change over the step (2.3 % in this first, large shear step)
    # its part in Q: the friction force on the committed areas (the body's) against the reported one
    q = friction_bound.q_lag_used(kept)
    assert q == pytest.approx(friction_bound.q_lag(prob, kept.x), rel=1e-12) and q != 0.0
    reported = prob.evaluate(kept.x)["Q"]
    prob.use_lagged_area(True)
    body = prob.evaluate(kept.x)["Q"]
    prob.use_lagged_area(False)
    assert q == pytest.approx(body / reported - 1.0, rel=1e-9)
    assert friction_bound.q_lag_used(res) == 0.0  # an exact step
    prob.set_augmentation(rho_T=0.01 * prob.rho_T)
    prob.use_lagged_area(True)
    lagged_residual = np.linalg.norm(prob.residual(kept.x))
    prob.use_lagged_area(False)
    prob.set_augmentation(rho_T=100.0 * prob.rho_T)
    assert lagged_residual <= tol < np.linalg.norm(prob.residual(kept.x))
    # the next step starts with lagged areas
    seen.clear()
    nxt = friction_bound.solve(prob, x0, solve, opts, lagged_first=True)
    assert nxt.converged and seen[0][1] and len(seen) == 1
