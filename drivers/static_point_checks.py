"""Does the static point depend on the step or on the regularisation time?  The 26 um study case re-run.

Sample runs:
    python drivers/static_point_checks.py              # run what is missing, then the table
    python drivers/static_point_checks.py --table-only

The resolution study's case P0.27_p1_h26um (drivers/resolution_study.py; boundary conditions
of drivers/sphere_shear.py: bottom clamped but for the rigid translation w that carries P,
symmetry plane y = 0, the plate pressed on the summit and moved in x at V) run on to "no
sticking node" (``loading.static_stick_fraction`` = 0, so that the whole sliding is recorded)
with

- ``study``: the study's fields (dt_release = 0.05 s, tau = 0.2 s): the study's own run folder;
- ``dt_release_0.025``: half the step near the release;
- ``tau_0.1``: half the Prakash-Clifton regularisation time.

For each: the static point read by the 1 % rule (summary.release_point, f = 0.01) and where
the stick zone is gone (summary.stick_zone_release), with A_s/A_0 and Q_s there, and the
range of the sticking-node count after d = 0.45 mm (the re-sticking during the sliding).
Runs go to runs/experiments/h26_<name> (child processes, resumed when killed);
``results/resolution/static_point_checks.csv``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "drivers"))

CHECKS = {"dt_release_0.025": {"loading.dt_release": 0.025}, "tau_0.1": {"effects.regularisation_time": 0.1}}
FOLDERS = {"dt_release_0.025": "h26_dtrel0.025", "tau_0.1": "h26_tau0.1"}
COLUMNS = ["check", "dt_release_s", "tau_s", "ds_mm", "As_over_A0", "Qs", "ds_zone_mm", "ds_zone_err_mm",
           "As_over_A0_zone", "Qs_zone", "n_stick_sliding_min", "n_stick_sliding_max", "steps", "status"]


def overrides(check: str) -> dict:
    import resolution_study as rs

    case = next(c for c in rs.cases([0.27]) if c.label == "P0.27_p1_h26um")
    return {**case.overrides(), "loading.static_stick_fraction": 0.0, **CHECKS.get(check, {})}


def row(check: str, folder: Path) -> dict:
    from mfemcontact.io.output import read_history
    from mfemcontact.io.summary import reference_row, release_point, stick_zone_point

    over = overrides(check)
    out = dict(check=check, dt_release_s=over["loading.dt_release"],
               tau_s=over.get("effects.regularisation_time", 0.2), status="missing")
    info = json.loads((folder / "run.json").read_text()) if (folder / "run.json").exists() else {}
    if info.get("status") != "ok" or not (folder / "history.csv").exists():
        return out
    rows = read_history(folder / "history.csv")
    A0 = reference_row(rows)["A"]
    s, z = release_point(rows, 0.01), stick_zone_point(rows, folder / "surface")
    out.update(status="ok", steps=len(rows))
    if s is not None:
        out.update(ds_mm=s["d"] * 1e3, As_over_A0=s["A"] / A0, Qs=s["Q"])
    if z is not None:
        out.update(ds_zone_mm=z["d"] * 1e3, ds_zone_err_mm=z["d_err"] * 1e3, As_over_A0_zone=z["A"] / A0,
                   Qs_zone=z["Q"])
    sliding = [r["n_stick"] for r in rows if r.get("phase") == "shear" and r["d"] > 0.45e-3]
    if sliding:
        out.update(n_stick_sliding_min=int(min(sliding)), n_stick_sliding_max=int(max(sliding)))
    return out


def main(argv=None) -> int:
    import resolution_study as rs
    from mfemcontact.costs import run_case
    from mfemcontact.io.output import write_table

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--table-only", action="store_true")
    ap.add_argument("--out", default=str(ROOT / "results" / "resolution" / "static_point_checks.csv"))
    args = ap.parse_args(argv)
    folders = {"study": ROOT / "runs" / "resolution" / "P0.27_p1_h26um",
               **{k: ROOT / "runs" / "experiments" / v for k, v in FOLDERS.items()}}
    rows = []
    for check, folder in folders.items():
        r = row(check, folder)
        if r["status"] != "ok" and check != "study" and not args.table_only:
            print(f"{check}: running into {folder}", flush=True)
            run_case(rs.study_scene(0.27), folder, overrides(check), resume=True)
            r = row(check, folder)
        rows.append(r)
        print(f"{check:17s} 1 % rule: d_s {r.get('ds_mm', float('nan')):.4f} mm, A_s/A_0 "
              f"{r.get('As_over_A0', float('nan')):.4f}, Q_s {r.get('Qs', float('nan')):.4f} N | stick zone: "
              f"d_s {r.get('ds_zone_mm', float('nan')):.4f} mm, A_s/A_0 {r.get('As_over_A0_zone', float('nan')):.4f}, "
              f"Q_s {r.get('Qs_zone', float('nan')):.4f} N | sticking in the sliding "
              f"{r.get('n_stick_sliding_min', '-')}-{r.get('n_stick_sliding_max', '-')} ({r['status']})")
    write_table(args.out, rows, COLUMNS)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
