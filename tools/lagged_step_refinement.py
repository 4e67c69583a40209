#!/usr/bin/env python
"""Does the lagged-area answer converge with the step?  The step-refinement check of the
step solve's last fallback (problems.friction_bound, theory.md 5.1).

    python tools/lagged_step_refinement.py runs/scratch/hard_experiment_fine_d0.9675_backup \\
        --dt 0.3 0.15 0.075 0.0375 --to 1.0275 --csv results/stability/lagged_step_refinement.csv

From the run's checkpoint (a state where the next step has no solution with the current
tributary areas) the run is continued once per ``--dt``: every shear step fixed at dt s
(dt_initial = dt_max = dt) and solved with the committed state's areas from the first step
on (the checkpoint's ``lagged_area`` set), up to the plate travel ``--to`` mm.  Each branch is
a run folder ``<run>_lagged_dt<dt>`` beside ``--work`` (default runs/scratch); a killed one
resumes from its checkpoint, a finished one is read.  The table has, per dt and per plate
travel reached by every branch (the coarsest step's grid): Q (N), A (m^2), the stick-zone
count n_zone, the step's model error area_lag and its part in Q, Q_lag; then per quantity at
the last common travel the observed order in dt of the three finest steps and the Richardson
estimate of the dt -> 0 limit.  A lagged step's error is first order in dt when the path is smooth, so the
answer converges when the observed order is near 1 and the differences shrink.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

ROOT = Path(__file__).resolve().parents[1]
QUANTITIES = ("Q", "A", "n_zone", "area_lag", "Q_lag")


def branch_scene(run: Path, dt: float, to_m: float):
    """The run's scene with every shear step dt and the run's end at plate travel to_m (m),
    not before (no stop after gross sliding)."""
    from mfemcontact.io.scene import scene_from_dict

    scene = scene_from_dict(json.loads((run / "run.json").read_text())["scene"])
    return scene.with_overrides({"loading.dt_initial": dt, "loading.dt_max": dt,
                                 "loading.shear_distance": to_m, "loading.stop_after_gross_sliding": to_m,
                                 "output.vtu": False})


def start_branch(run: Path, out: Path, scene, dt: float) -> None:
    """Copy the run's checkpoint and history to ``out`` and set them up for the branch: the
    scene (hash and fingerprint), the controller's step and bound dt, lagged areas first."""
    from mfemcontact.io import checkpoint as ckpt

    out.mkdir(parents=True, exist_ok=True)
    shutil.copy2(run / "history.csv", out / "history.csv")
    ck = ckpt.read(run / ckpt.FILENAME)
    if ck.get("phase") != "shear":
        raise SystemExit(f"error: {run}: the checkpoint is in the {ck.get('phase')} phase, not the shear")
    ck.update({"scene_hash": ckpt.scene_hash(scene), "scene": json.dumps(ckpt.scene_fingerprint(scene)),
               "ctl.h": dt, "ctl.h_max": dt, "lagged_area": True, "stopped": False})
    ckpt.write(out / ckpt.FILENAME, ck)
    (out / "branch.json").write_text(json.dumps(dict(source=str(run), dt=dt), indent=1))


def run_branch(run: Path, work: Path, dt: float, to_m: float) -> Path:
    """The branch of step dt: run (or resumed, or read when finished); its folder."""
    from mfemcontact.runner import run_contact

    from mfemcontact.io.output import read_history

    out = work / f"{run.name}_lagged_dt{dt:g}"
    scene = branch_scene(run, dt, to_m)
    if (out / "branch.json").exists():
        if read_history(out / "history.csv")[-1]["d"] >= to_m - 1e-12:
            return out  # finished
    else:
        start_branch(run, out, scene, dt)
    print(f"dt = {dt:g} s: continuing {run} lagged to d = {to_m * 1e3:g} mm in {out}", flush=True)
    run_contact(scene, out, resume=True, progress=False)
    return out


def table(branches: dict[float, Path], start_d: float) -> tuple[list[dict], list[dict]]:
    """Rows at the common plate travels after start_d (m), and per quantity the observed order
    in dt and Richardson limit of the three finest steps (mfemcontact.richardson; NaN when
    the differences do not shrink monotonically)."""
    from mfemcontact.io.output import read_history
    from mfemcontact.richardson import richardson

    hist = {dt: [r for r in read_history(p / "history.csv") if r["phase"] == "shear" and r["d"] > start_d + 1e-12]
            for dt, p in branches.items()}
    coarsest = max(hist)
    rows = []
    for r0 in hist[coarsest]:
        same = {dt: next((r for r in h if abs(r["d"] - r0["d"]) <= 1e-9), None) for dt, h in hist.items()}
        if any(v is None for v in same.values()):
            continue
        for dt, r in sorted(same.items(), reverse=True):
            rows.append(dict(dt=dt, d_mm=r["d"] * 1e3, **{q: r.get(q) for q in QUANTITIES}))
    orders = []
    dts = sorted(branches)[:3]
    if rows and len(dts) == 3:
        last = max(r["d_mm"] for r in rows)
        at = {r["dt"]: r for r in rows if r["d_mm"] == last}
        coarse_first = dts[::-1]
        for q in ("Q", "A"):  # the steps as the mesh sizes of a refinement sequence
            lim, p = richardson(coarse_first, [at[d][q] for d in coarse_first])
            orders.append(dict(quantity=q, d_mm=last, dts=" ".join(f"{d:g}" for d in dts), order=p, limit=lim,
                               finest=at[dts[0]][q], rel_change_finest=abs(at[dts[0]][q] - at[dts[1]][q])
                               / abs(at[dts[0]][q])))
    return rows, orders


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run", help="a run folder with checkpoint.npz, history.csv and run.json")
    ap.add_argument("--dt", type=float, nargs="+", required=True, help="shear steps (s), one branch each")
    ap.add_argument("--to", type=float, required=True, help="plate travel where the branches end (mm)")
    ap.add_argument("--work", default=str(ROOT / "runs" / "scratch"), help="where the branch folders go")
    ap.add_argument("--csv", help="write the table here (and the orders to <name>_order.csv)")
    args = ap.parse_args(argv)
    run = Path(args.run)
    if not (run / "checkpoint.npz").exists() or not (run / "run.json").exists():
        print(f"error: run: {run} has no checkpoint.npz and run.json", file=sys.stderr)
        return 2
    if any(not 0.0 < d <= 10.0 for d in args.dt):
        print(f"error: --dt: steps in (0, 10] s (given {args.dt})", file=sys.stderr)
        return 2
    from mfemcontact.io import checkpoint as ckpt

    start_d = float(ckpt.read(run / ckpt.FILENAME)["state.plate"][0])
    if not args.to * 1e-3 > start_d:
        print(f"error: --to: beyond the checkpoint's plate travel {start_d * 1e3:g} mm (given {args.to:g})",
              file=sys.stderr)
        return 2
    branches = {dt: run_branch(run, Path(args.work), dt, args.to * 1e-3) for dt in args.dt}
    rows, orders = table(branches, start_d)
    for r in rows:
        print(f"dt {r['dt']:<7g} d {r['d_mm']:.4f} mm  Q {r['Q']:.5f} N  A {r['A']:.6e} m^2  "
              f"n_zone {r['n_zone']:>5}  area_lag {r['area_lag']:.4f}")
    for o in orders:
        print(f"{o['quantity']} at d = {o['d_mm']:.4f} mm, steps {o['dts']} s: order {o['order']:.2f}, "
              f"limit {o['limit']:.6g}, finest {o['finest']:.6g} (last halving changed it by "
              f"{100 * o['rel_change_finest']:.2f} %)")
    if args.csv:
        from mfemcontact.io.output import write_table

        path = Path(args.csv)
        write_table(path, rows, ["dt", "d_mm", *QUANTITIES])
        if orders:
            write_table(path.with_name(path.stem + "_order.csv"), orders, list(orders[0]))
        print(f"-> {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
