"""Rim-following adaptive refinement against the static rim band at the same finest rim element.

Sample runs:
    python drivers/amr_study.py --rim-factor 16              # a_H/16 at 0.27 and 2.12 N (minutes)
    python drivers/amr_study.py --published --loads 2.12     # the published rim size (25 um at 2.12 N)
    python drivers/amr_study.py --published --loads 2.12 --methods adaptive --region 1.4
                                                             # the adaptive base over the band's disc
    python drivers/amr_study.py --table-only

The neo-Hookean study scenes (drivers/sphere_shear.py: bottom clamped but for the rigid
translation w that carries P, symmetry plane y = 0, the plate pressed on the summit and
moved in x at V) on the resolution study's surface layer (two layers of the rim element h
under the surface, the bulk under the disc at ~a_H/8, levels to ~a_H/2), h = a_H / rim-factor:

- ``band``: the static band |rho - a_H| <= 0.35 a_H (0.45 at 0.27 N) at h, the rest at 2 h;
- ``adaptive``: ``discretisation.rim_following``: the layer at 2 h, and after every
  committed step h within ``amr_margin`` = 2 h of the current contact front.

The band's surface layer covers the disc of ``discretisation.rim_refine_factor`` = 1.4 a_H
(its design: it holds the band and the rim's path).  An adaptive run's base covers
``--region F`` a_H, by default 1.15 (``ADAPTIVE_REGION``; column region_factor, label suffix
``_rF`` unless F = 1.4, the rows of the first runs): the contact at d = 0 reaches about
1.06 a_H, and outside it the front rule refines where the rim goes anyway.

Each run is a child process (mfemcontact.costs.run_case: wall, CPU time and peak memory
from the OS; a killed run resumes).  ``results/amr/table.csv``: one row per run as it
finishes (rows with status "ok" are not run again), columns load_N, method, h_min_um,
peak_unknowns, cpu_s, peak_MB, As_over_A0, Qs, ds (the static point interpolated to the
release of the last sticking node) and the run's counts.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "drivers"))

COLUMNS = ["load_N", "method", "h_min_um", "rim_factor", "peak_unknowns", "cpu_s", "peak_MB", "As_over_A0", "Qs",
           "ds", "wall_s", "steps", "newton_its", "adaptions", "n_unknowns_start", "status", "case",
           "region_factor"]
METHODS = ("band", "adaptive")
REGION = 1.4  # discretisation.rim_refine_factor of the study scenes: the disc of the surface layer / a_H
#: the adaptive runs' default base disc / a_H (``--region``): at the published size it gives
#: 0.49x / 0.51x the band's peak unknowns at 0.27 / 2.12 N against 0.59x / 0.63x with the
#: band's 1.4, with A_s/A_0 within 0.23 % of the band at both loads (README, rim following)
ADAPTIVE_REGION = 1.15


def overrides(load: float, method: str, rim_factor: float, region: float = REGION) -> dict:
    """The scene fields of one run (the resolution study's mesh settings at h = a_H / rim_factor;
    ``region``: the surface layer's disc / a_H of an adaptive run)."""
    import resolution_study as rs
    from mfemcontact.io.scene import load_scene

    aH = load_scene(rs.study_scene(load)).hertz_radius
    case = rs.Case(load, 1, float(f"{aH / rim_factor:.3g}"), aH)
    over = case.overrides()
    if method == "adaptive":
        over.update({"discretisation.rim_following": True, "discretisation.rim_band": 0.0})
        if region != REGION:
            over["discretisation.rim_refine_factor"] = region
    elif region != REGION:
        raise SystemExit("--region: for the adaptive runs only (the band's disc holds the band)")
    return over


def label(load: float, method: str, rim_factor: float, region: float = REGION) -> str:
    return f"P{load:g}_{method}_aH{rim_factor:g}" + ("" if region == REGION else f"_r{region:g}")


def result_row(load, method, rim_factor, cost: dict, folder: Path, region: float = REGION) -> dict:
    from mfemcontact.io.output import read_history
    from mfemcontact.io.summary import reference_row, release_point

    info = json.loads((folder / "run.json").read_text()) if (folder / "run.json").exists() else {}
    over = overrides(load, method, rim_factor, region)
    row = dict(load_N=load, method=method, region_factor=region, h_min_um=round(over["discretisation.rim_element_size"] * 1e6, 3),
               rim_factor=rim_factor, peak_unknowns=info.get("peak_unknowns", info.get("n_unknowns")),
               cpu_s=cost.get("cpu_s"), peak_MB=cost.get("peak_MB"), wall_s=cost.get("wall_s"),
               steps=cost.get("n_steps"), newton_its=cost.get("newton_its"), adaptions=info.get("adaptions", 0),
               n_unknowns_start=info.get("n_unknowns"), status=cost.get("status"),
               case=label(load, method, rim_factor, region))
    hist = folder / "history.csv"
    rows = read_history(hist) if hist.exists() else []
    import resolution_study as rs

    s = release_point(rows, rs.STICK_FRACTION) if rows else None
    if s is None:
        row["status"] = "no gross sliding" if row["status"] == "ok" else row["status"]
        return row
    row.update(As_over_A0=s["A"] / reference_row(rows)["A"], Qs=s["Q"], ds=s["d"])
    return row


def published_factor(load: float) -> float:
    """a_H / h for the published rim size of the load (resolution_study.P1_SIZES), to 0.1."""
    import resolution_study as rs
    from mfemcontact.io.scene import load_scene

    if load not in rs.P1_SIZES:
        raise SystemExit(f"--published: no published rim size at {load:g} N (only at "
                         f"{', '.join(f'{x:g}' for x in rs.P1_SIZES)} N)")
    return round(load_scene(rs.study_scene(load)).hertz_radius / rs.P1_SIZES[load][1], 1)


def reuse_resolution_run(load: float, rim_factor: float, folder: Path) -> None:
    """The band run at the published size is the resolution study's p = 1 run of that size:
    copy its finished folder (same scene fields) instead of solving it again."""
    import shutil

    import resolution_study as rs

    from mfemcontact.io.scene import load_scene

    case = rs.Case(load, 1, rs.P1_SIZES[load][1], load_scene(rs.study_scene(load)).hertz_radius)
    src = ROOT / "runs" / "resolution" / case.label
    done = src / "cost.json"
    if folder.exists() or not done.exists() or json.loads(done.read_text()).get("status") != "ok":
        return
    if overrides(load, "band", rim_factor) != case.overrides():  # not the same mesh after all
        return
    shutil.copytree(src, folder, ignore=shutil.ignore_patterns("fields", "*.vtu", "*.pvd"))
    print(f"  the band run is {src.relative_to(ROOT)} (copied)", flush=True)


def read_table(table: Path) -> list[dict]:
    """The rows of results/amr/table.csv (none before the first run); rows written without the
    region_factor column get the region of their label (_r<F>) or the band's."""
    from mfemcontact.io.output import read_history

    rows = read_history(table) if table.exists() else []
    for r in rows:
        if not isinstance(r.get("region_factor"), float):
            m = re.search(r"_r([0-9.]+)$", str(r.get("case", "")))
            r["region_factor"] = float(m.group(1)) if m else REGION
    return rows


def main(argv=None) -> int:
    import resolution_study as rs
    from mfemcontact.costs import run_case
    from mfemcontact.io.output import write_table

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--loads", type=float, nargs="+", default=[0.27, 2.12])
    ap.add_argument("--rim-factor", type=float, default=16.0, help="h = a_H / rim-factor")
    ap.add_argument("--published", action="store_true",
                    help="h = the published rim size of the load (13 um at 0.27 N, 25 um at 2.12 N: "
                         "rim-factor a_H / h to 0.1); its band run is the resolution study's run when "
                         "that has finished (its folder is copied, not run again)")
    ap.add_argument("--methods", nargs="+", default=list(METHODS), choices=METHODS)
    ap.add_argument("--region", type=float, default=ADAPTIVE_REGION,
                    help=f"the adaptive runs' surface-layer disc / a_H (default {ADAPTIVE_REGION}; "
                         f"{REGION} is the band's)")
    ap.add_argument("--table-only", action="store_true")
    ap.add_argument("--rederive", action="store_true",
                    help="recompute the static point of the finished runs from their folders (costs kept)")
    ap.add_argument("--runs", default=str(ROOT / "runs" / "amr"))
    ap.add_argument("--out", default=str(ROOT / "results" / "amr"))
    args = ap.parse_args(argv)
    table = Path(args.out) / "table.csv"
    rows = read_table(table)
    if args.rederive:
        for i, r in enumerate(rows):
            folder = Path(args.runs) / r["case"]
            if r.get("status") == "ok" and (folder / "history.csv").exists():
                cost = dict(status="ok", cpu_s=r["cpu_s"], peak_MB=r["peak_MB"], wall_s=r["wall_s"],
                            n_steps=r["steps"], newton_its=r["newton_its"])
                rows[i] = result_row(float(r["load_N"]), r["method"], float(r["rim_factor"]), cost, folder,
                                     r["region_factor"])
        write_table(table, rows, COLUMNS)
        args.table_only = True
    done = {r["case"] for r in rows if r.get("status") == "ok"}
    if not args.table_only:
        for load in args.loads:
            rim_factor = published_factor(load) if args.published else args.rim_factor
            for method in args.methods:
                region = args.region if method == "adaptive" else REGION
                name = label(load, method, rim_factor, region)
                if name in done:
                    print(f"{name}: in the table, skipped", flush=True)
                    continue
                print(f"{name}:", flush=True)
                folder = Path(args.runs) / name
                if method == "band" and args.published:
                    reuse_resolution_run(load, rim_factor, folder)
                cost = run_case(rs.study_scene(load), folder, overrides(load, method, rim_factor, region),
                                resume=True)
                new = result_row(load, method, rim_factor, cost, folder, region)
                rows = [r for r in read_table(table) if r["case"] != name] + [new]  # (another study may have written)
                rows.sort(key=lambda r: (float(r["load_N"]), float(r["rim_factor"]), str(r["method"]),
                                         -float(r["region_factor"])))
                write_table(table, rows, COLUMNS)
    for r in rows:
        def f(k, fmt):
            v = r.get(k)
            return format(v, fmt) if isinstance(v, (int, float)) and math.isfinite(v) else "-"
        print(f"P = {r['load_N']:g} N {r['method']:8s} region {float(r['region_factor']):g} a_H h {f('h_min_um', '.3g')} um: peak unknowns "
              f"{r.get('peak_unknowns')}, CPU {f('cpu_s', '.0f')} s, A_s/A_0 {f('As_over_A0', '.4f')}, "
              f"Q_s {f('Qs', '.4f')} N, d_s {f('ds', '.3g')} m ({r.get('status')})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
