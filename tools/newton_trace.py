#!/usr/bin/env python
"""The Newton iterations of a run's next shear step, traced: where a step that crawls or
fails spends its iterations.

    python tools/newton_trace.py scenes/stability/hard_experiment_fine.toml runs/stability/hard_experiment_fine
    python tools/newton_trace.py scenes/stability/nu_0.4999.toml runs/stability/nu_0.4999 --dt 0.3 --csv trace.csv
    python tools/newton_trace.py SCENE RUN --dt 0.3 --lagged-area

Rebuilds the scene's contact problem at the run's last checkpoint (as tools/soft_mode.py:
displacements, multipliers, contact states, rho_T scale), sets the next shear step (``--dt``,
default the step controller's next step) and runs one Newton solve of it with the scene's
options, the exact matrix and no fallback (the first attempt of the step,
``problems.friction_bound``). Printed per iteration: the residual norm (N), the line-search
step, and the contact nodes whose state (open, stick, slip, decaying) changed from the
previous iterate, with where they are (x/R, y/R from the contact's centre,
physics.mechanisms.contact_centre, over the largest contact radius, reference positions; the
plate moves in +x). Semi-smooth Newton cycling shows
as the same few nodes flipping back and forth while the residual stalls. ``--csv`` writes the
same per iteration (the changed nodes as ``from>to@x/R,y/R`` separated by ``;``).
``--lagged-area`` solves the step with the contact forces on the committed state's tributary
areas (``ContactProblem.use_lagged_area``): whether a cycle comes from the dA/du feedback.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from mfemcontact.runner import linear_solver, newton_options  # noqa: E402
from mfemcontact.physics.mechanisms import contact_centre  # noqa: E402
from mfemcontact.solvers import newton  # noqa: E402
from soft_mode import STATE_NAMES, open_step, run_arguments  # noqa: E402


def trace_step(prob, x0: np.ndarray, solve, options) -> tuple[newton.NewtonResult, list[np.ndarray]]:
    """Newton on ``prob`` from x0, and the node states (``evaluate()["state"]``) of every
    iterate it linearised at, the start first."""
    states = []
    linearise = prob.linearise

    def recording(x):
        states.append(np.asarray(prob.evaluate(x)["state"]).copy())
        return linearise(x)

    prob.linearise = recording
    try:
        res = newton.solve(prob, x0, solve, options)
    finally:
        del prob.linearise  # back to the class's method
    return res, states


def contact_positions(prob, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(x/R, y/R of every contact node's reference position from the contact's centre at x
    (physics.mechanisms.contact_centre), over the largest contact radius; the in-contact mask)."""
    X = prob.surface.X[:, :2]
    inc = np.asarray(prob.evaluate(x)["state"]) > 0
    centre = contact_centre(X, inc)
    return (X - centre) / float(np.hypot(*(X[inc] - centre).T).max()), inc


def changes(before: np.ndarray, after: np.ndarray, where: np.ndarray) -> list[str]:
    """``from>to@x/R,y/R`` of every node whose state differs (``where``: (n, 2) positions)."""
    return [f"{STATE_NAMES.get(int(before[j]), '?')}>{STATE_NAMES.get(int(after[j]), '?')}"
            f"@{where[j, 0]:+.2f},{where[j, 1]:+.2f}"
            for j in np.flatnonzero(before != after)]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    run_arguments(ap, "solve")
    ap.add_argument("--show", type=int, default=6, help="changed nodes to print per iteration")
    ap.add_argument("--csv", type=Path)
    ap.add_argument("--lagged-area", action="store_true", help="the committed state's tributary areas")
    a = ap.parse_args(argv)
    if (opened := open_step(a)) is None:
        return 2
    scene, prob, ck, t, dt, x0 = opened
    prob.use_lagged_area(a.lagged_area)
    where, _ = contact_positions(prob, x0)
    res, states = trace_step(prob, x0, linear_solver(scene, prob), newton_options(scene))
    print(f"{a.run}: d = {scene.loading.shear_velocity * t * 1e3:.4f} mm, step dt = {dt:.3g} s, "
          + ("lagged areas, " if a.lagged_area else "") + "rho_T x "
          f"{float(ck.get('rho_T_scale') or 1.0):g}: " + ("converged" if res.converged else res.reason)
          + f" ({res.iterations} iterations)")
    rows = []
    for k, e in enumerate(res.log):
        moved = changes(states[k], states[k + 1], where) if k + 1 < len(states) else []
        rows.append(dict(iteration=e["iteration"], residual=e["residual"], step=e["step"], changed=len(moved),
                         nodes=";".join(moved)))
        print(f"  it {e['iteration']:2d}  |r| {e['residual']:.3e}  step {e['step']:.4g}  changed {len(moved)}"
              + (": " + " ".join(moved[:a.show]) if moved else ""))
    if a.csv:
        with open(a.csv, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=["iteration", "residual", "step", "changed", "nodes"])
            w.writeheader()
            w.writerows(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
