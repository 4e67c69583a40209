#!/usr/bin/env python
"""Semi-smooth Newton cycling, tested branch by branch: does the step have a solution with
the cycling nodes on some stick/slip branch?

    python tools/held_branches.py scenes/stability/hard_experiment_fine.toml runs/stability/hard_experiment_fine --dt 0.3
    python tools/held_branches.py SCENE RUN --node=-0.52,0.09 --node=-0.53,0.08 --csv held.csv

From the run's last checkpoint (as tools/newton_trace.py) the next shear step is solved once
as Newton would (the scene's options, the exact matrix, no fallback); the nodes that flipped
between stick and slip in its last ``--window`` iterations are the cycling nodes (at most
``--max-nodes``, most flips first; or give them with ``--node=x/R,y/R``, repeated, the nearest
contact node each).  Then, for every assignment of those nodes to stick or slip
(``ContactProblem.hold_branches``; every other node follows the law), Newton solves the step
from the checkpoint: with the branches held the system is smooth and Newton converges
quadratically.  At each held solution the law is evaluated free again, per held node:

- ``ratio`` = |lambda_T + rho_T g_T| / s (stick is consistent for <= 1, slip for >= 1),
- ``slip_along`` (m): the step's slip g_T along the traction lambda_T (slip must go with the
  traction: a held slip node with slip_along < 0 slips backwards, i.e. wants to stick),
- ``wants``: the branch the law picks there;

and ``true_residual`` (N), the residual of the free law at the held solution.  An assignment
with every ``wants`` equal to its held branch is a solution of the step (its true residual is
Newton's); when none is, the step has no solution near those branches and the cycling is not
Newton's fault (README, "The hard cases at the published size").
"""

from __future__ import annotations

import argparse
import csv
import itertools
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from mfemcontact.physics.friction import STATE_SLIP, STATE_STICK  # noqa: E402
from mfemcontact.problems.friction_bound import threshold  # noqa: E402
from mfemcontact.runner import linear_solver, newton_options  # noqa: E402
from mfemcontact.solvers import newton  # noqa: E402
from newton_trace import contact_positions, trace_step  # noqa: E402
from soft_mode import STATE_NAMES, open_step, run_arguments  # noqa: E402

BRANCHES = (STATE_STICK, STATE_SLIP)


def cycling_nodes(states: list[np.ndarray], window: int, max_nodes: int) -> np.ndarray:
    """The nodes that flipped between stick and slip from one iterate to the next in the last
    ``window`` iterates of ``states`` (node state codes per iterate), most flips first."""
    recent = np.array(states[-(window + 1):])
    flips = ((recent[1:] != recent[:-1]) & np.isin(recent[1:], BRANCHES) & np.isin(recent[:-1], BRANCHES)).sum(0)
    order = np.argsort(-flips, kind="stable")
    return order[flips[order] > 0][:max_nodes]


def branch_report(prob, x: np.ndarray, nodes: np.ndarray) -> dict:
    """At x, with the law free: per node of ``nodes`` the ratio |lhat| / s, the slip along the
    traction (m) and the branch the law picks; and the free law's residual norm (N)."""
    prob.hold_branches()
    c = prob._contact(x, derivatives=False)
    lam, g = c["lam_T"][nodes], c["g_T"][nodes]
    s = threshold(prob, x)[nodes]
    ratio = np.linalg.norm(lam + prob.rho_T * g, axis=1) / s
    along = np.einsum("ij,ij->i", g, lam) / np.maximum(np.linalg.norm(lam, axis=1), 1e-300)
    wants = np.asarray(prob.evaluate(x)["state"])[nodes]
    return dict(ratio=ratio, slip_along=along, wants=wants, true_residual=float(np.linalg.norm(prob.residual(x))))


def held_solve(prob, x0, solve, options, nodes, branches) -> tuple[newton.NewtonResult, dict]:
    """Newton from x0 with ``nodes`` held on ``branches``, and the :func:`branch_report` there."""
    prob.hold_branches(nodes, branches)
    try:
        res = newton.solve(prob, x0, solve, options)
    finally:
        prob.hold_branches()
    return res, branch_report(prob, res.x, nodes)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    run_arguments(ap, "solve")
    ap.add_argument("--node", action="append", dest="nodes",
                    help="a node to hold, as x/R,y/R (repeat; default: the cycling ones)")
    ap.add_argument("--window", type=int, default=6, help="last iterations in which the cycling nodes flip")
    ap.add_argument("--max-nodes", type=int, default=4, help="at most this many nodes (2^n held solves)")
    ap.add_argument("--csv", type=Path)
    a = ap.parse_args(argv)
    if (opened := open_step(a)) is None:
        return 2
    scene, prob, ck, t, dt, x0 = opened
    where, inc = contact_positions(prob, x0)
    solve, options = linear_solver(scene, prob), newton_options(scene)
    head = f"{a.run}: d = {scene.loading.shear_velocity * t * 1e3:.4f} mm, step dt = {dt:.3g} s"
    if a.nodes:
        nodes = []
        for text in a.nodes:
            p = np.array([float(v) for v in text.split(",")])
            dist = np.hypot(*(where - p).T)
            dist[~inc] = np.inf
            nodes.append(int(dist.argmin()))
        nodes = np.array(nodes)
    else:
        res, states = trace_step(prob, x0, solve, options)
        print(f"{head}, free: " + ("converged" if res.converged else res.reason) + f" ({res.iterations} iterations)")
        nodes = cycling_nodes(states, a.window, a.max_nodes)
        if nodes.size == 0:
            print("no node flipped between stick and slip in the last iterations: nothing to hold")
            return 1
    names = " ".join(f"{where[j, 0]:+.2f},{where[j, 1]:+.2f}" for j in nodes)
    print(f"{head}; held nodes (x/R,y/R): {names}")
    rows = []
    for branches in itertools.product(BRANCHES, repeat=nodes.size):
        res, rep = held_solve(prob, x0, solve, options, nodes, branches)
        held = "".join(STATE_NAMES[b][:2] for b in branches)
        consistent = bool(res.converged and np.all(rep["wants"] == np.array(branches)))
        print(f"  held {held:<{2 * nodes.size}}  {'converged' if res.converged else 'failed':9s} "
              f"{res.iterations:2d} its  |r| held {res.residual_norms[-1]:.2e}  true {rep['true_residual']:.2e} N  "
              + "  ".join(f"[{STATE_NAMES[int(w)]} ratio {q:.6f} slip {g * 1e6:+.3f} um]"
                          for w, q, g in zip(rep["wants"], rep["ratio"], rep["slip_along"]))
              + ("  CONSISTENT" if consistent else ""))
        for k, j in enumerate(nodes):
            rows.append(dict(held=held, converged=res.converged, iterations=res.iterations,
                             held_residual=res.residual_norms[-1], true_residual=rep["true_residual"],
                             node=int(j), x_over_R=round(float(where[j, 0]), 4), y_over_R=round(float(where[j, 1]), 4),
                             branch=STATE_NAMES[branches[k]], wants=STATE_NAMES[int(rep["wants"][k])],
                             ratio=float(rep["ratio"][k]), slip_along_m=float(rep["slip_along"][k]),
                             consistent=consistent))
    if a.csv:
        with open(a.csv, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
