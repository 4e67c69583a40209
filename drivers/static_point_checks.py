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
- ``tau_0.1``: half the Prakash-Clifton regularisation time;
- ``locking_none``: no F-bar (``discretisation.locking`` = "none"): plain trilinear hexes at
  nu = 0.49, which lock; do the separated spots inside the contact line (column
  ``As_enclosed_over_A0_zone``, the area within the contact line) come from F-bar?
- ``nu_0.3``, ``nu_0.45``: ``material.nu`` 0.3 and 0.45 (another material, so another static
  point): does the node-scale part of the contact tractions that makes the spots
  (tools/pressure_roughness.py) come from the near-incompressibility?

For each: the static point read by the 1 % rule (summary.release_point, f = 0.01) and where
the stick zone is gone (summary.stick_zone_release), with A_s/A_0 and Q_s there, and the
range of the sticking-node count after d = 0.45 mm (the re-sticking during the sliding).
Runs go to runs/experiments/h26_<name> (child processes, resumed when killed);
``results/resolution/static_point_checks.csv``.  A row whose run folder is gone keeps its
finished row of that table (the folders are scratch; the table is the record).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "drivers"))

CHECKS = {"dt_release_0.025": {"loading.dt_release": 0.025}, "tau_0.1": {"effects.regularisation_time": 0.1},
          "locking_none": {"discretisation.locking": "none"}, "nu_0.3": {"material.nu": 0.3},
          "nu_0.45": {"material.nu": 0.45}}
FOLDERS = {"dt_release_0.025": "h26_dtrel0.025", "tau_0.1": "h26_tau0.1", "locking_none": "h26_locking_none",
           "nu_0.3": "h26_nu0.3", "nu_0.45": "h26_nu0.45"}
NU = 0.49  # the study's Poisson ratio (scenes/sphere_shear_P0.27_neohookean.toml)
COLUMNS = ["check", "dt_release_s", "tau_s", "locking", "nu", "ds_mm", "As_over_A0", "Qs", "ds_zone_mm", "ds_zone_err_mm",
           "As_over_A0_zone", "Qs_zone", "As_enclosed_over_A0_zone", "n_stick_sliding_min",
           "n_stick_sliding_max", "steps", "status"]


def study_case():
    """The resolution study's case these checks vary (P0.27_p1_h26um)."""
    import resolution_study as rs

    return next(c for c in rs.cases([0.27]) if c.label == "P0.27_p1_h26um")


def overrides(check: str) -> dict:
    return {**study_case().overrides(), "loading.static_stick_fraction": 0.0, **CHECKS.get(check, {})}


def row(check: str, folder: Path) -> dict:
    import resolution_study as rs

    from mfemcontact.io.output import read_history
    from mfemcontact.io.summary import enclosed_areas, reference_row, release_point, stick_zone_point

    over = overrides(check)
    out = dict(check=check, dt_release_s=over["loading.dt_release"],
               tau_s=over.get("effects.regularisation_time", 0.2), locking=over["discretisation.locking"],
               nu=over.get("material.nu", NU), status="missing")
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
        enc = enclosed_areas(folder / "surface")
        if enc is not None and len(enc) == len(rows):
            out["As_enclosed_over_A0_zone"] = rs._at(enc, z["d"], rows) / rs._at(enc, 0.0, rows, reference=True)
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
    from mfemcontact.io.output import read_history

    study = study_case()
    kept = {r["check"]: r for r in (read_history(args.out) if Path(args.out).exists() else [])
            if r.get("status") == "ok"}
    rows = []
    for check, folder in folders.items():
        r = row(check, folder)
        if r["status"] != "ok" and check in kept:  # its folder is gone: the table's row
            r = {**kept[check], **{k: v for k, v in r.items() if k in ("dt_release_s", "tau_s", "locking", "nu")}}
        if check == "study" and r.get("As_enclosed_over_A0_zone") in (None, ""):
            # the same run's row in the resolution study's table (its zone reading is this one)
            same = [t for t in rs.read_table(ROOT / "results" / "resolution" / "table.csv")
                    if rs.row_key(t) == study.key()]
            if same and same[0].get("As_enclosed_over_A0_zone") not in (None, ""):
                r["As_enclosed_over_A0_zone"] = same[0]["As_enclosed_over_A0_zone"]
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
