"""(Semi-smooth) Newton solver with backtracking line search.

The solver knows nothing about the physics.  A *system* provides

- ``linearise(x) -> (r, K)``: residual and its (generalised) Jacobian at x;
  for contact the active and stick/slip sets are fixed inside this call from
  the iterate, which makes the method a semi-smooth Newton method;
- ``residual(x) -> r`` (used by the line search);
- optionally ``energy(x) -> float``: a potential whose gradient is r; when
  present the line search is Armijo backtracking on this energy (robust for
  nearly incompressible hyperelasticity, where the residual norm is not a good
  merit function); otherwise on the residual norm;
- optionally ``block_norms(r) -> dict`` (per-block residual norms for the log)
  and ``describe(x) -> dict`` (active-set counts etc. for the log);
- optionally ``scale`` (a force scale in the units of r: the reference of the
  relative tolerance, e.g. the applied load).

Watchdog (Chamberlain et al. 1982, on the residual-norm line search only):
with ``watchdog = m > 0`` a full Newton step that does not reduce ||r|| is
still taken, up to m times in a row, as long as the residual stays finite
and below ``watchdog_growth`` times the last verified norm.  As soon as an
iterate is below that verified norm the watch ends; if m relaxed steps in a
row do not get there, the iteration returns to the verified iterate and
backtracks along its Newton direction as the monotone line search would.
Semi-smooth Newton for contact often needs such steps: a stick/slip or
contact change makes the first full step raise ||r|| although the next
steps converge quadratically, and the monotone search then crawls with
step 1/16 for many iterations (measured at nu = 0.4999, README).

Inexact Newton (``forcing = eta_max > 0``, for a linear solver with a settable relative
tolerance ``linear_solve.set_forcing(eta)``): the k-th linear solve is asked for the relative
residual eta_k = min(eta_max, ||r_k|| / max(||r_0||, scale)) only (Dembo, Eisenstat and Steihaug
1982: eta_k = O(||r_k||) keeps the convergence quadratic); the solver's own tolerance is the
floor.  After a step that needed the line search (alpha < 1) or did not halve ||r||, eta_max
is divided by 10 for the rest of the solve (nu = 0.4999 needed 16 iterations in a shear step
without that safeguard, 11 with exact solves).  With ``exact_while_changing`` (default) and a
system whose ``describe`` reports ``changed`` (nodes whose contact or stick/slip state moved
since the last iterate), a solve is exact while more than ``changing_fraction`` (1 %) of the
``active`` nodes changed and inexact once the set has (nearly) settled: a loose direction in a step where thousands of nodes come into contact made the
first load step of a 145k-unknown mesh fail after 25 iterations that the exact solves converge in
(README, step benchmark).  Convergence is always judged on the true nonlinear residual.

Convergence: ||r|| <= atol + rtol * max(||r_0||, scale), or a full Newton step
with ||dx|| <= xtol ||x|| (the residual is then at its round-off floor).  The same floor,
1e3 times the tolerance, ends an iteration that cycles among contact states: when
``cycle_window`` iterations in a row each changed some node's contact or stick/slip state
(``describe()["changed"]``) without improving on the best residual so far, and that best is
below the floor, the best iterate is returned as converged (``NewtonResult.floor``); so it is
``cycle_window`` iterations after the first iterate below the floor when states changed in
any of the last ``cycle_window`` iterations (a creeping best, each iterate a little better,
never counts as a cycle: at a_H/74 such solves ran to the 25-iteration cap), and at the
iteration cap under the same condition.  Such
a cycle is the semi-smooth Newton's limit where a few nodes sit within round-off of their
stick/slip threshold (the a_H/74 harder experiment: |r| cycling between 2e-8 and 4e-6 N, with
1-7 nodes changing per iteration, against a tolerance of 9e-10 N).  A residual containing
NaN (an inverted element) makes the line search cut the step; the iteration
fails cleanly (``converged = False`` with a reason) and the caller cuts the
load step; so does a linear solve that raises ``LinearSolverError``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import LinearSolverError


@dataclass(frozen=True)
class NewtonOptions:
    """Newton controls: iteration cap, tolerances (units of the residual), line search."""

    max_iterations: int = 25
    rtol: float = 1e-9
    atol: float = 1e-12
    line_search: bool = True
    max_backtracks: int = 10
    armijo: float = 1e-4
    xtol: float = 1e-11  # increment criterion: a full step with |dx| <= xtol |x| has converged
    watchdog: int = 0  # relaxed (non-monotone) full steps in a row before backtracking; 0 = monotone
    watchdog_growth: float = 1e3  # a relaxed step may not raise |r| above this times the verified |r|
    forcing: float = 0.0  # inexact Newton: the linear solve to eta = min(forcing, |r| / ref); 0 = off
    cycle_window: int = 4  # contact-state cycling without progress for this many iterations ends at the floor
    exact_while_changing: bool = True  # exact solves while the contact/stick set changes much ...
    changing_fraction: float = 0.01  # ... i.e. more than this fraction of the active nodes changed


@dataclass
class NewtonResult:
    x: np.ndarray
    converged: bool
    iterations: int
    residual_norms: list = field(default_factory=list)
    reason: str = ""
    log: list = field(default_factory=list)
    floor: bool = False  # converged at the floor 1e3 x tol, ended by contact-state cycling
    wall_time: float = 0.0
    #: the failed attempts of a solve made of several (problems.friction_bound.solve): per
    #: attempt its settings, reason and the iterate it stopped at (where a linear solve failed)
    failures: list = field(default_factory=list)

    def observed_order(self) -> float:
        """Convergence order from the last three residual norms (q in e_{k+1} ~ e_k^q)."""
        r = [v for v in self.residual_norms if v > 0]
        if len(r) < 3:
            return math.nan
        r0, r1, r2 = r[-3:]
        return math.log(r2 / r1) / math.log(r1 / r0)


def _norm(r: np.ndarray) -> float:
    return float(np.linalg.norm(r)) if np.all(np.isfinite(r)) else math.inf


def _changing(described: dict, fraction: float) -> bool | None:
    """Did more than ``fraction`` of the active nodes (at least one node) change state?
    None when the system does not count changes."""
    if "changed" not in described:
        return None
    return described["changed"] > fraction * described.get("active", 0)


def solve(system, x0: np.ndarray, linear_solve, options: NewtonOptions = NewtonOptions(),
          verbose: bool = False) -> NewtonResult:
    """Solve system(x) = 0 from x0; ``linear_solve(K, r)`` returns K^{-1} r."""
    t0 = time.perf_counter()
    x = np.array(x0, dtype=float, copy=True)
    r, K = system.linearise(x)
    rn = _norm(r)
    scale = float(getattr(system, "scale", 0.0) or 0.0)
    ref_norm = max(rn if math.isfinite(rn) else 0.0, scale)  # of the tolerance and the forcing
    tol = options.atol + options.rtol * ref_norm
    result = NewtonResult(x=x, converged=False, iterations=0, residual_norms=[rn])
    if not math.isfinite(rn):
        result.reason = "non-finite residual at the initial guess (inverted element?)"
        return result
    forcing = getattr(linear_solve, "set_forcing", None) if options.forcing > 0 else None
    eta_max = options.forcing  # tightened tenfold after every step that was not a clear descent
    # nodes whose contact state changed since the last iterate (the previous solve's last one
    # for the start); None = the system does not say, and the forcing applies throughout
    changing = None
    if forcing is not None and options.exact_while_changing and hasattr(system, "describe"):
        changing = _changing(system.describe(x), options.changing_fraction)
    use_watchdog = options.watchdog > 0 and options.line_search and getattr(system, "energy", None) is None
    watch = None  # (x, r, K, |r|, dx) of the last verified iterate while relaxed steps are taken
    relaxed, cooldown = 0, False  # cooldown: no relaxed step right after a return
    best = (rn, x)  # the iterate with the smallest residual, and how many iterations cycled since
    cycling, flips = 0, []  # flips: did each iteration change some node's state?
    at_floor = None  # the iteration whose iterate first came below the floor 1e3 x tol
    for it in range(1, options.max_iterations + 1):
        if rn <= tol:
            result.converged = True
            break
        if forcing is not None and not changing:
            forcing(min(eta_max, rn / ref_norm) if ref_norm > 0 else eta_max)
        try:
            dx = -linear_solve(K, r)
        except LinearSolverError as exc:  # a failed iteration: the caller cuts the step back
            result.reason = f"linear solve failed at iteration {it}: {exc}"
            break
        if not np.all(np.isfinite(dx)):
            result.reason = f"linear solve returned non-finite values at iteration {it}"
            break
        alpha = 1.0
        x_new = x + dx
        if options.line_search and getattr(system, "energy", None) is not None:
            e0 = system.energy(x)
            slope = float(r @ dx)  # directional derivative of the energy (< 0 for a descent step)
            e_new = system.energy(x_new)
            accepted = e_new <= e0 + options.armijo * min(slope, 0.0)
            if not accepted:
                # energy differences below round-off near convergence: accept a full step
                # that reduces the residual instead
                accepted = _norm(system.residual(x_new)) <= (1.0 - options.armijo) * rn
            back = 0
            while not accepted and back < options.max_backtracks:
                alpha *= 0.5
                x_new = x + alpha * dx
                e_new = system.energy(x_new)
                accepted = e_new <= e0 + options.armijo * alpha * min(slope, 0.0)
                back += 1
            if not math.isfinite(e_new):
                result.reason = f"line search found no admissible step at iteration {it} (inverted elements)"
                break
            r_new = None
        else:
            r_new = system.residual(x_new)
            rn_new = _norm(r_new)
        if use_watchdog:
            ref = rn if watch is None else watch[3]
            cool, cooldown = cooldown, False
            if rn_new <= (1.0 - options.armijo) * ref:  # below the verified norm: the watch ends
                watch, relaxed = None, 0
                r_new = None  # accepted
            elif (not cool and relaxed < options.watchdog and math.isfinite(rn_new)
                  and rn_new <= options.watchdog_growth * ref):
                if watch is None:
                    watch = (x, r, K, rn, dx)
                relaxed += 1
                r_new = None  # taken without a decrease
            elif watch is not None:  # back to the verified iterate, backtrack along its direction
                x, r, K, rn, dx = watch
                watch, relaxed, cooldown = None, 0, True
                x_new = x + dx
                r_new = system.residual(x_new)
                rn_new = _norm(r_new)
        if options.line_search and r_new is not None:
            back = 0
            while not (rn_new <= (1.0 - options.armijo * alpha) * rn) and back < options.max_backtracks:
                alpha *= 0.5
                x_new = x + alpha * dx
                r_new = system.residual(x_new)
                rn_new = _norm(r_new)
                back += 1
            if not math.isfinite(rn_new):
                result.reason = f"line search found no admissible step at iteration {it} (inverted elements)"
                break
            if not (rn_new <= (1.0 - options.armijo * alpha) * rn):
                if rn <= 1e3 * tol:  # stagnation at the round-off floor of the residual
                    result.converged = True
                    break
                result.reason = (f"line search failed at iteration {it}: |r| {rn:.3e} -> {rn_new:.3e} "
                                 f"with step {alpha:.1e}")
                break
        rn_before = rn
        small_step = alpha == 1.0 and np.linalg.norm(dx) <= options.xtol * np.linalg.norm(x_new)
        x = x_new
        r, K = system.linearise(x)
        rn = _norm(r)
        if forcing is not None and (alpha < 1.0 or not rn <= 0.5 * rn_before):
            eta_max *= 0.1  # a loose step that needed a line search or hardly helped: solve tighter
        result.iterations = it
        result.residual_norms.append(rn)
        entry = {"iteration": it, "residual": rn, "step": alpha}
        if use_watchdog:
            entry["relaxed"] = relaxed
        if hasattr(system, "block_norms"):
            entry.update(system.block_norms(r))
        if hasattr(system, "describe"):
            entry.update(system.describe(x))
            if changing is not None:
                changing = _changing(entry, options.changing_fraction)
        result.log.append(entry)
        if verbose:
            print("  newton " + ", ".join(f"{k} {v:.3e}" if isinstance(v, float) else f"{k} {v}"
                                           for k, v in entry.items()))
        if not math.isfinite(rn):
            result.reason = f"non-finite residual at iteration {it}"
            break
        if small_step and rn <= 1e3 * tol:
            result.converged = True
            break
        flips.append(entry.get("changed", 0) > 0)
        if rn < best[0]:
            best, cycling = (rn, x), 0
            if rn <= 1e3 * tol and at_floor is None:
                at_floor = it
        elif flips[-1]:
            cycling += 1
            if cycling >= options.cycle_window and best[0] <= 1e3 * tol:
                rn, x = best
                result.converged = result.floor = True
                break
        else:
            cycling = 0
        if (at_floor is not None and it - at_floor >= options.cycle_window
                and any(flips[-options.cycle_window:])):
            # below the floor for cycle_window iterations while states still flip: the
            # flipping, not the step, keeps |r| above tol; more iterations only creep
            rn, x = best
            result.converged = result.floor = True
            break
    else:
        if rn <= tol:
            result.converged = True
        elif any(flips[-options.cycle_window:]) and best[0] <= 1e3 * tol:
            # the cap, reached while states still flip and the best iterate is below the floor
            rn, x = best
            result.converged = result.floor = True
        else:
            result.reason = f"no convergence in {options.max_iterations} iterations (|r| = {rn:.3e}, tol {tol:.3e})"
    if result.converged or rn <= tol:
        result.converged = True
        result.reason = ""
    elif watch is not None and watch[3] < rn:  # stopped inside a watch: hand back the verified iterate
        x = watch[0]
    result.x = x
    result.wall_time = time.perf_counter() - t0
    return result
