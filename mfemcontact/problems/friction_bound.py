"""The step solve of a contact problem, and its fallbacks when semi-smooth Newton cycles.

Two fallbacks that are exact (the committed state satisfies the law to the Newton tolerance),
and a last one that is not and says so:

- a **smaller tangential augmentation** for every law (:data:`RHO_T_RETRIES`, below);
- the **bound iteration** for a slip threshold that depends on the pressure;
- **lagged tributary areas** where the step has no solution near (its model error stated).

Smaller rho_T.  The solution of the Alart-Curnier equations does not depend on rho_T; only
the path of semi-smooth Newton does: stick or slip is decided on |lambda_T + rho_T g_T| <= s,
so with a large rho_T a node whose traction is at the threshold (|lambda_T + rho_T g_T| / s
within 0.5 % of 1) flips with every iterate's error in g_T.  Measured on the harder experiment
(E = 1.5 MPa, sigma = 0.53 MPa, P = 1.85 N) at a_H/37 (49.6k unknowns, 3734 contact nodes) near
gross sliding (d = 1.2 mm): Newton cycles with period 3, |r| 1.6e-4, 1.2e-3, 2.1e-3, 1.6e-4,
... N, with 1-4 nodes changing state per iteration (stick/slip nodes at the threshold and one
leading-edge node at lambda_N ~ +-100 Pa), and the step is cut back again and again (the
published rim size, a_H/74, crawled at 0.1-0.2 um steps).  At the stalled iterate the Newton
matrix is nearly singular through the tributary-area term of the slip forces sigma A(u)
(theory.md section 5.1).  From the same state to d = 1.26 mm:
rho_T = mu/h (the default): cut back at every second step; mu/h / 10: one failed step, then
11 um steps in 5-12 iterations; mu/h / 100: no failure, 15 um steps in 6-10 iterations.
So a step whose Newton solve fails is solved again from the same start with rho_T scaled by
0.1, then by 0.01, before the step is cut back; a solution found that way is handed to Newton
at the scene's rho_T, which accepts it at once when it meets the tolerance there (or polishes
it in a few iterations), so the tolerance keeps its meaning.  Where the polish cycles as well
(the harder experiment at a_H/74, d = 0.97 mm) the solution at the smaller rho_T is kept: its
stick rows (A0 rho_T g_T) meet the tolerance at that rho_T, so 1/f of it at the scene's (the
log says ``polished: False``).  Last, at the smallest scale, Newton with the tributary-area
term t dA/du left out of the matrix (``ContactProblem.use_area_tangent(False)``; the residual,
so the solution, is unchanged): a modified Newton method that converges linearly but does not
see the near-singular mode (on the a_H/74 step where the exact matrix cycled at rho_T/100, 11
iterations), then the polish as above.  The iterations of every attempt count in the step's
total.  The stepper starts the following steps at the scale that converged
(``RunState.rho_T_scale``, checkpointed): near gross sliding the failing attempts otherwise
cost 25-45 of a step's 40-61 iterations (a_H/37).  A run that never fails is solved exactly as
before.

Lagged areas, the last fallback.  Where the step has no solution near the last converged
state (the harder experiment at a_H/74, d = 0.9675 mm: every stick/slip branch of the nodes
that cycle is inconsistent, tools/held_branches.py), no Newton variant can converge.  The cause
there is the current-area friction force sigma A^i(u), whose feedback sigma dA/du is as stiff
as the body at sigma/mu ~ 1 (theory.md section 3.2): with the contact forces on the committed
state's tributary areas (``ContactProblem.use_lagged_area``) the same step converges in 12
iterations.  So, once the step has been cut back :data:`LAGGED_AFTER_CUTBACKS` times in a row
(``lagged``, the stepper decides; a step that a shorter one gets past, as the coarse
nu = 0.4999 case's does, is cut back and stays exact), the last attempt solves it with lagged
areas at the smallest scale and polishes that with the current ones at the scene's rho_T.  A
polish that converges makes the step exact as any other.  Where it does not, the lagged
solution is kept and the step's model error is stated: :func:`area_lag`, the relative change
of the nodal contact forces between the committed and the current areas (the history column
``area_lag``, 0 for an exact step; its part in the friction force, :func:`q_lag`, in the
column ``Q_lag``).  The stepper then starts the next step with lagged areas
(``lagged_first``, checkpointed as ``RunState.lagged_area``) and goes back to the exact order
once a polish converges.

The bound iteration.

With Coulomb-Orowan (threshold min(f |t_N|, sigma)) or Coulomb (f |t_N|) the semi-smooth
Newton method on the implicit law can cycle: a node whose tangential traction is at a
threshold that moves with its own pressure sticks at one iterate and slips at the next,
and the line search finds no decrease (measured: the 0.27 N study case with f = 10, a node
at the rim cycling 111 <-> 110 sticking nodes, |r| stuck at 6e-6 N against a tolerance of
1.4e-10 N, at every cut-back of the step; at a later step a dozen nodes, most of them on the
Tresca part of the limit, |r| stalling at 8e-4 N; holding the cycling nodes on the slip
branch did not converge either).  Large f makes the coupling strong: the
threshold changes f = 10 times as fast as the pressure.

:func:`solve` first runs Newton on the implicit law.  If that fails it falls back on the
**bound iteration** (the fixed point on the threshold of Panagiotopoulos' method): hold the
threshold of every node at s_m = min(f p_m, sigma) from the pressure p_m of the last
iterate (``ContactProblem.frozen_limit``), solve that Tresca-like problem by Newton (each
node's threshold fixed, so the solve converges like Tresca), update p, repeat.  A fixed
point is a solution of the implicit law.  The fixed point converges linearly (contraction
about 0.7 per outer iteration measured at the rim of the 0.27 N case; Anderson mixing of the
thresholds, depth 2 and 4, and Irons-Tuck (Aitken) relaxation did not converge in 80 outer
iterations there where the plain iteration took 20: the map switches nodes between stick and
slip, it is not smooth).  Once the threshold changes by less than
``switch`` sigma (Coulomb: the largest threshold), and every ``retry`` outer iterations,
Newton on the implicit law is tried again from the current iterate (at most
``implicit_iterations``; on the first failing step of the 0.27 N case 73 Newton iterations
in all with retries every 10 outer iterations at up to 25, 67 every 5 at up to 6), and the
step ends when it converges, so the committed state
always satisfies the implicit law to the Newton tolerance.  The fallback's cost is in the
reported Newton iterations (all inner iterations).  If it does not converge in
``max_outer`` outer iterations the step fails and is cut back like any other.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from ..physics.friction import FrictionLaw, slip_limit
from ..solvers import newton

#: laws whose slip threshold depends on the normal traction
PRESSURE_DEPENDENT = (FrictionLaw.COULOMB_OROWAN, FrictionLaw.COULOMB)


def threshold(prob, x) -> np.ndarray:
    """The law's slip threshold (Pa) of every contact node at the iterate x."""
    return slip_limit(prob.law, prob.split(x)[1], prob.sigma, prob.f)[0]


#: rho_T scale factors tried in turn when the step solve fails (module docstring)
RHO_T_RETRIES = (0.1, 0.01)
#: Newton iterations allowed at the scene's rho_T after a retry converged
POLISH_ITERATIONS = 4
#: consecutive cut-backs of a step before its solve may fall back on lagged areas: the lagged
#: error is first order in the step, and the shorter the lagged steps the sooner the current-area
#: problem is solvable again (the harder experiment at a_H/74 from d = 0.9675 mm: lagged at
#: 0.075 s, two cut-backs from 0.3 s, no polish converged in 37 steps, and at 1.179 mm the
#: lagged solve failed too; at 0.0375 s the fifth step was exact again and the rest stayed so,
#: tools/lagged_step_refinement.py, README)
LAGGED_AFTER_CUTBACKS = 3
#: iteration cap of the last resort, Newton with the tributary-area term left out of the matrix,
#: as a multiple of the Newton cap (linear convergence: 40 at the default 25; 11 were needed on
#: the a_H/74 step where the exact matrix cycled)
MODIFIED_ITERATION_FACTOR = 1.6


def solve(prob, x0: np.ndarray, linear_solve, options: newton.NewtonOptions,
          rho_T_retries: tuple = RHO_T_RETRIES, start: float = 1.0, lagged: bool = True,
          lagged_first: bool = False, **law_options) -> newton.NewtonResult:
    """The step solve from x0 (:func:`solve_law`) at rho_T x ``start``; if it fails and the
    problem has tangential unknowns, again from x0 at each smaller scale of ``rho_T_retries``
    in turn, then at the smallest scale with the tributary-area term left out of the matrix,
    last, where ``lagged``, at that scale with lagged tributary areas (module docstring;
    ``lagged_first``: that one first).  A solve at a scale below 1 or with lagged areas is
    polished at the scene's rho_T with the current areas.  ``iterations`` is the total of all attempts, ``failures``
    the failed ones (their scale, matrix, reason and last iterate); a converged solve at a
    scale f < 1 appends ``{"rho_T_scale": f}`` to ``log`` (:func:`scale_used`: the stepper
    starts the next step there), one that kept a lagged-area solution ``{"area_lag": e}``
    (:func:`lag_used`)."""
    tangential = prob.has_T and prob.step.frictional
    scales = [start if tangential else 1.0] + ([f for f in rho_T_retries if f < start] if tangential else [])
    # (scale, matrix): "exact", "modified" (no dA/du) at the smallest scale, "lagged" areas last
    attempts = [(f, "exact") for f in scales]
    if tangential and rho_T_retries:
        attempts += [(scales[-1], "modified")]
    if tangential and (lagged or lagged_first):
        last = (scales[-1], "lagged")
        attempts = [last] + attempts if lagged_first else attempts + [last]
    rho0, spent, reasons, failures, res = prob.rho_T, 0, [], [], None
    try:
        for f, mode in attempts:
            prob.set_augmentation(rho_T=f * rho0)
            prob.use_area_tangent(mode != "modified")
            prob.use_lagged_area(mode == "lagged")
            opts = options if mode != "modified" else replace(
                options, max_iterations=max(1, int(MODIFIED_ITERATION_FACTOR * options.max_iterations)))
            res = solve_law(prob, x0, linear_solve, opts, **law_options)
            prob.use_area_tangent(True)
            prob.use_lagged_area(False)
            spent += res.iterations
            label = {"exact": "", "modified": ", matrix without dA/du", "lagged": ", lagged areas"}[mode]
            label = "" if f == 1.0 and mode == "exact" else f"rho_T x {f:g}{label}: "
            if not res.converged:
                reasons.append(label + res.reason)
                failures.append(dict(rho_T_scale=f, area_tangent=mode != "modified", lagged_area=mode == "lagged",
                                     reason=res.reason, x=res.x.copy()))
                continue
            if mode == "modified":
                res.log = res.log + [{"area_tangent": False}]
            if f == 1.0 and mode != "lagged":
                break
            prob.set_augmentation(rho_T=rho0)
            polish = newton.solve(prob, res.x, linear_solve,
                                  replace(options, max_iterations=min(options.max_iterations, POLISH_ITERATIONS)))
            spent += polish.iterations
            if polish.converged:
                polish.log = res.log + polish.log + ([{"rho_T_scale": f}] if f < 1.0 else [])
                res = polish
                break
            if mode == "lagged":  # no solution with the current areas near: keep it, stated
                res.log = res.log + polish.log + [{"rho_T_scale": f, "area_lag": area_lag(prob, res.x),
                                                   "Q_lag": q_lag(prob, res.x)}]
                break
            # the polish cycles too (a_H/74): keep the solution at f rho_T, whose stick rows
            # (-rho_T g_T A0) meet the tolerance at f rho_T, i.e. 1/f of it at rho_T; logged
            res.log = res.log + polish.log + [{"rho_T_scale": f, "polished": False}]
            break
    finally:
        prob.set_augmentation(rho_T=rho0)
        prob.use_area_tangent(True)
        prob.use_lagged_area(False)
    res.iterations = spent
    res.failures = failures
    if not res.converged:
        res.reason = "; ".join(reasons)
    return res


def _with_current_areas(prob, x: np.ndarray) -> dict:
    """The contact quantities at x on the current tributary areas, whatever the problem's
    area mode (``ContactProblem._contact``)."""
    lagged = prob.lagged_area
    prob.use_lagged_area(False)
    try:
        return prob._contact(x, derivatives=False)
    finally:
        prob.use_lagged_area(lagged)


def area_lag(prob, x: np.ndarray) -> float:
    """The model error of a lagged-area solution x: sum_i |A^i(u) - A^i(u_n)| |t^i| over
    sum_i A^i(u) |t^i| (current areas A(u) at x, committed ones A(u_n), nodal tractions t^i)."""
    c = _with_current_areas(prob, x)
    t = np.hypot(c["lam_N"], np.linalg.norm(c["lam_T"], axis=1))
    A, A_n = c["A"], prob._committed_areas()
    return float(np.sum(np.abs(A - A_n) * t) / max(float(np.sum(A * t)), 1e-300))


def q_lag(prob, x: np.ndarray) -> float:
    """The lagged-area error in the friction force Q of a lagged-area solution x, signed:
    (Q on the committed areas, the force the body is in equilibrium with, minus Q on the
    current areas, the one reported) over the latter, sum_i (A^i(u_n) - A^i(u)) t_x^i over
    sum_i A^i(u) t_x^i.  Smaller than :func:`area_lag`, an L1 bound over all force components,
    where stretched and shrunk areas cancel."""
    c = _with_current_areas(prob, x)
    tx, A, A_n = c["lam_T"][:, 0], c["A"], prob._committed_areas()
    active = c["active"]
    den = float(np.sum((A * tx)[active]))
    return float(np.sum(((A_n - A) * tx)[active]) / den) if den != 0.0 else 0.0


def lag_used(res: newton.NewtonResult) -> float | None:
    """The :func:`area_lag` of a converged :func:`solve` that kept a lagged-area solution, or
    None (the step is exact)."""
    return next((e["area_lag"] for e in reversed(res.log) if "area_lag" in e), None)


def q_lag_used(res: newton.NewtonResult) -> float:
    """The :func:`q_lag` of a converged :func:`solve` that kept a lagged-area solution, else 0."""
    return next((e["Q_lag"] for e in reversed(res.log) if "Q_lag" in e), 0.0)


def scale_used(res: newton.NewtonResult) -> float:
    """The rho_T scale a converged :func:`solve` ended at (1 without a retry)."""
    return next((e["rho_T_scale"] for e in reversed(res.log) if "rho_T_scale" in e), 1.0)


def solve_law(prob, x0: np.ndarray, linear_solve, options: newton.NewtonOptions,
              max_outer: int = 80, switch: float = 1e-3, retry: int = 5,
              implicit_iterations: int = 8, first_iterations: int = 12) -> newton.NewtonResult:
    """Newton on the implicit law from x0; for a pressure-dependent threshold, the bound
    iteration when that fails (module docstring), the first attempt then capped at
    ``first_iterations`` (a cycling Newton iteration otherwise runs to the cap of 25).
    Returns the NewtonResult of the final implicit solve, its ``iterations`` the total of
    all Newton iterations of the step and ``log`` the outer iterations' records."""
    dependent = prob.law in PRESSURE_DEPENDENT and prob.step.frictional
    first = replace(options, max_iterations=min(options.max_iterations, first_iterations)) if dependent else options
    res = newton.solve(prob, x0, linear_solve, first)
    if res.converged or not dependent:
        return res
    return bound_iteration(prob, x0, linear_solve, options, max_outer, switch, retry, implicit_iterations,
                           first_reason=res.reason, spent=res.iterations)


def bound_iteration(prob, x0: np.ndarray, linear_solve, options: newton.NewtonOptions,
                    max_outer: int = 80, switch: float = 1e-3, retry: int = 5,
                    implicit_iterations: int = 8, first_reason: str = "",
                    spent: int = 0) -> newton.NewtonResult:
    """The bound iteration from x0 (see the module docstring); the threshold starts from the
    pressure of the committed state."""
    t0 = time.perf_counter()
    x = np.array(x0, dtype=float, copy=True)
    limit = slip_limit(prob.law, prob.state.lam_N, prob.sigma, prob.f)[0]
    implicit = replace(options, max_iterations=min(options.max_iterations, implicit_iterations))
    scale = prob.sigma if prob.sigma > 0 else max(float(limit.max()), 1.0)  # Pa: of the change
    total, log, change = spent, [], np.inf
    out = newton.NewtonResult(x=x, converged=False, iterations=total,
                              reason=f"bound iteration after: {first_reason}")
    try:
        for m in range(1, max_outer + 1):
            prob.frozen_limit = limit
            inner = newton.solve(prob, x, linear_solve, options)
            total += inner.iterations
            if not inner.converged:
                out.reason = f"bound iteration {m}: the solve at a fixed threshold failed: {inner.reason}"
                break
            x = inner.x
            prob.frozen_limit = None
            new = threshold(prob, x)
            change = float(np.abs(new - limit).max()) / scale
            log.append({"outer": m, "inner_iterations": inner.iterations, "threshold_change": change})
            limit = new
            if change <= switch or m % retry == 0:
                final = newton.solve(prob, x, linear_solve, implicit)
                total += final.iterations
                if final.converged:
                    final.iterations = total
                    final.log = log + final.log
                    final.wall_time = time.perf_counter() - t0
                    return final
        else:
            out.reason = (f"bound iteration: no convergence in {max_outer} outer iterations "
                          f"(threshold change {change:.2e} sigma)")
    finally:
        prob.frozen_limit = None
    out.iterations, out.log, out.x = total, log, x
    out.wall_time = time.perf_counter() - t0
    return out
