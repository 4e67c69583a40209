"""Is the bulk under the contact resolved?  The resolution study's meshes at fixed surface, bulk refined.

Sample runs:
    python drivers/bulk_check.py                              # 26 um: bulk levels 0-3; 13 um: 2-3
    python drivers/bulk_check.py --sizes 26 --bulk-levels 1 2 3
    python drivers/bulk_check.py --table-only

The resolution study (drivers/resolution_study.py) refines the contact surface (the rim
element h, a surface layer two elements of h deep, graded into the depth) over a bulk that
stays at about a_H/8 under the contact disc (``rim_bulk_levels`` = 2) in every member of
its sequence, so its extrapolation is that of the surface at a fixed bulk.  This check
refines the bulk at a fixed surface: the normal loading alone (``loading.shear_distance`` =
0, boundary conditions of drivers/sphere_shear.py: bottom clamped but for the rigid
translation w that carries P, symmetry plane y = 0, the plate pressed on the summit) of the
0.27 N neo-Hookean study case at rim size h with ``rim_bulk_levels`` = b, reporting the
contact area A_0 (the reference of A_s/A_0, and Q_s = sigma A_s follows it) and the approach
w.  A case whose memory estimate does not fit is refused before it solves (row status
"refused").  One child process per case (mfemcontact.costs.run_case: CPU time, peak
memory), folders runs/bulk_check/<case>; ``results/resolution/bulk_check.csv`` gets one row
per case as it finishes, finished rows are not run again.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "drivers"))

COLUMNS = ["load_N", "h_rim_um", "bulk_levels", "n_unknowns", "n_contact_nodes", "A0_mm2", "w_um", "steps",
           "newton_its", "cpu_s", "peak_MB", "status", "case"]
DEFAULT = {26.0: (0, 1, 2, 3), 13.0: (2, 3)}  # rim size (um) -> bulk levels


def case_label(load: float, h_um: float, bulk: int) -> str:
    return f"P{load:g}_p1_h{h_um:g}um_b{bulk}_normal"


def overrides(load: float, h_um: float, bulk: int) -> dict:
    """The resolution study's p = 1 mesh fields at h, its bulk at ``bulk`` levels, no shear."""
    import dataclasses

    import resolution_study as rs

    study = {c.label: c for c in rs.cases([load]) if c.order == 1}
    label = f"P{load:g}_p1_h{h_um:g}um"
    if label not in study:
        raise SystemExit(f"--sizes: {h_um:g} um is not a p = 1 size of the study at {load:g} N "
                         f"({', '.join(sorted(study))})")
    over = dataclasses.replace(study[label], bulk=bulk).overrides()
    over["discretisation.rim_bulk_levels"] = bulk
    over["loading.shear_distance"] = 0.0
    return over


def result_row(load: float, h_um: float, bulk: int, cost: dict, folder: Path) -> dict:
    from mfemcontact.io.output import read_history

    info = json.loads((folder / "run.json").read_text()) if (folder / "run.json").exists() else {}
    row = dict(load_N=load, h_rim_um=h_um, bulk_levels=bulk, n_unknowns=info.get("n_unknowns", cost.get("n_unknowns")),
               n_contact_nodes=info.get("n_contact_nodes"), steps=cost.get("n_steps"),
               newton_its=cost.get("newton_its"), cpu_s=cost.get("cpu_s"), peak_MB=cost.get("peak_MB"),
               status=cost.get("status"), case=case_label(load, h_um, bulk))
    hist = folder / "history.csv"
    rows = read_history(hist) if hist.exists() else []
    log = folder / "stdout.log"
    if rows and row["status"] == "ok":
        last = rows[-1]
        row.update(A0_mm2=last["A"] * 1e6, w_um=last["w"] * 1e6)
    elif log.exists() and "estimated peak memory" in log.read_text():
        row["status"] = "refused (memory estimate)"
    return row


def main(argv=None) -> int:
    import resolution_study as rs
    from mfemcontact.costs import run_case
    from mfemcontact.io.output import read_history, write_table

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--load", type=float, default=0.27)
    ap.add_argument("--sizes", type=float, nargs="+", help="rim element sizes, um (default 26 and 13)")
    ap.add_argument("--bulk-levels", type=int, nargs="+", help="rim_bulk_levels (default per size)")
    ap.add_argument("--table-only", action="store_true")
    ap.add_argument("--runs", default=str(ROOT / "runs" / "bulk_check"))
    ap.add_argument("--out", default=str(ROOT / "results" / "resolution" / "bulk_check.csv"))
    args = ap.parse_args(argv)
    table = Path(args.out)
    rows = read_history(table) if table.exists() else []
    done = {r["case"] for r in rows if r.get("status") == "ok" or str(r.get("status")).startswith("refused")}
    sizes = args.sizes or list(DEFAULT)
    if not args.table_only:
        for h in sizes:
            for b in args.bulk_levels or DEFAULT.get(h, (2, 3)):
                name = case_label(args.load, h, b)
                if name in done:
                    print(f"{name}: in the table, skipped", flush=True)
                    continue
                print(f"{name}:", flush=True)
                folder = Path(args.runs) / name
                cost = run_case(rs.study_scene(args.load), folder, overrides(args.load, h, b), resume=True)
                rows = [r for r in rows if r["case"] != name] + [result_row(args.load, h, b, cost, folder)]
                rows.sort(key=lambda r: (float(r["load_N"]), -float(r["h_rim_um"]), int(r["bulk_levels"])))
                write_table(table, rows, COLUMNS)
    prev = {}
    for r in rows:
        a = r.get("A0_mm2")
        key = float(r["h_rim_um"])
        change = ""
        if isinstance(a, float) and key in prev:
            change = f" ({100 * (a / prev[key] - 1):+.2f} % from one bulk level fewer)"
        if isinstance(a, float):
            prev[key] = a
        n, w = r.get("n_unknowns"), r.get("w_um")
        print(f"P = {r['load_N']:g} N, h {r['h_rim_um']:g} um, bulk levels {int(r['bulk_levels'])}: "
              f"{int(n) if isinstance(n, (int, float)) else '-'} unknowns, "
              f"A_0 {format(a, '.5f') if isinstance(a, float) else '-'} mm2{change}, "
              f"w {format(w, '.3f') if isinstance(w, float) else '-'} um ({r.get('status')})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
