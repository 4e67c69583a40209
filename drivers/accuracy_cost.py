"""What accuracy costs in time (issue 6, section 1).

Sample runs:
    python drivers/accuracy_cost.py --loads 0.27            # the P = 0.27 N settings
    python drivers/accuracy_cost.py                         # P = 0.27 and 2.12 N (hours on 2 cores)
    python drivers/accuracy_cost.py --table-only            # table and Pareto plot from finished runs

The neo-Hookean study scenes (drivers/sphere_shear.py for the boundary conditions)
are run with one setting changed at a time from the study default (p = 1, rim
element a_H/8, dt_max = 0.3 s, direct solver): rim element a_H/4, a_H/16; p = 2
(rim element a_H/4 and a_H/8, same node spacing as p = 1 at a_H/8 and a_H/16);
dt_max = 0.6 s and 0.15 s; the Krylov solver.  Rim-following refinement is not
implemented (static refinement only).  Each case runs in a child process (wall
time and peak memory from the OS; drivers use mfemcontact.costs).  The reference
is the finest case run (p = 1, a_H/16, or p = 2, a_H/8 when present); the errors
of A_s/A_0, Q_s, d_s and of the A(Q)/A_0 curve (largest difference over the
common Q range) are against it, and a Richardson estimate of A_s/A_0 from the
rim sequence a_H/4, /8, /16 is given when the observed order is positive.
Writes results/accuracy_cost/{table.csv, pareto.png}.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = dict(order=1, factor=8, dt_max=0.3, solver="direct")
COLUMNS = ["load_N", "case", "order", "rim_factor", "dt_max", "solver", "n_unknowns", "steps", "newton_its",
           "wall_s", "peak_MB", "As_over_A0", "Qs", "ds", "err_As_over_A0", "err_Qs", "err_ds", "err_AQ_curve",
           "status"]


def settings():
    """(label, order, a_H/h, dt_max, solver) of every case, the study default first."""
    d = DEFAULT
    out = [("default", d["order"], d["factor"], d["dt_max"], d["solver"]),
           ("rim_aH/4", 1, 4, d["dt_max"], d["solver"]), ("rim_aH/16", 1, 16, d["dt_max"], d["solver"]),
           ("p2_rim_aH/4", 2, 4, d["dt_max"], d["solver"]), ("p2_rim_aH/8", 2, 8, d["dt_max"], d["solver"]),
           ("dt_0.6", 1, 8, 0.6, d["solver"]), ("dt_0.15", 1, 8, 0.15, d["solver"]),
           ("krylov", 1, 8, d["dt_max"], "krylov")]
    return out


def folder_for(runs: Path, load: float, order: int, factor: int, dt_max: float, solver: str) -> Path:
    if order == 1 and dt_max == DEFAULT["dt_max"] and solver == "direct":  # shared with the mesh study
        return ROOT / "runs" / "mesh_independence" / f"P{load:g}_aH_over_{factor}"
    return runs / f"P{load:g}_p{order}_aH{factor}_dt{dt_max:g}_{solver}"


def curve(rows):
    sh = [r for r in rows if r["phase"] == "shear"]
    A0 = [r for r in rows if r["phase"] == "normal"][-1]["A"]
    return np.array([0.0] + [r["Q"] for r in sh]), np.array([1.0] + [r["A"] / A0 for r in sh])


def curve_error(c, ref):
    """Largest |A/A0 - A_ref/A0_ref| over the Q range both curves cover before the static point."""
    Q, a = c
    Qr, ar = ref
    top = min(Q.max(), Qr.max())
    grid = np.linspace(0, top, 200)
    # Q is not monotone near sliding: use the rising branch of each curve
    def rising(Q, a):
        k = int(np.argmax(Q))
        return Q[:k + 1], a[:k + 1]
    Q1, a1 = rising(Q, a)
    Q2, a2 = rising(Qr, ar)
    return float(np.max(np.abs(np.interp(grid, Q1, a1) - np.interp(grid, Q2, a2))))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--loads", type=float, nargs="+", default=[0.27, 2.12])
    ap.add_argument("--cases", nargs="+", help="labels to run (default: all)")
    ap.add_argument("--runs", default=str(ROOT / "runs" / "accuracy_cost"))
    ap.add_argument("--out", default=str(ROOT / "results" / "accuracy_cost"))
    ap.add_argument("--table-only", action="store_true")
    args = ap.parse_args(argv)
    from mfemcontact.costs import run_case
    from mfemcontact.output import read_history, write_table
    from mfemcontact.scene import load_scene
    from mfemcontact.summary import summary_row

    runs, out = Path(args.runs), Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    table = []
    for load in args.loads:
        path = ROOT / "scenes" / f"sphere_shear_P{load:g}_neohookean.toml"
        aH = load_scene(path).hertz_radius
        done = {}
        for label, order, f, dt_max, solver in settings():
            if args.cases and label not in args.cases:
                continue
            folder = folder_for(runs, load, order, f, dt_max, solver)
            over = {"discretisation.rim_element_size": round(aH / f * 1e7) * 1e-7, "loading.dt_max": dt_max,
                    "solver.linear_solver": solver}
            if order == 2:
                over.update({"discretisation.order": 2, "discretisation.locking": "none"})
            if args.table_only:
                if not (folder / "cost.json").exists():
                    continue
                cost = json.loads((folder / "cost.json").read_text())
            else:
                print(f"P = {load} N, {label}:", flush=True)
                cost = run_case(path, folder, over)
            if not (folder / "history.csv").exists():
                continue
            rows = read_history(folder / "history.csv")
            done[label] = (cost, rows, summary_row(rows, load, "neo-hookean"), dict(order=order, rim_factor=f,
                                                                                      dt_max=dt_max, solver=solver))
        ref_label = next((k for k in ("p2_rim_aH/8", "rim_aH/16") if k in done), None)
        if ref_label is None:
            continue
        ref = done[ref_label]
        for label, (cost, rows, s, opts) in done.items():
            def rel(key):
                return abs(s[key] / ref[2][key] - 1) if label != ref_label else 0.0
            table.append(dict(load_N=load, case=label, **opts, n_unknowns=cost.get("n_unknowns"),
                              steps=cost.get("n_steps"), newton_its=cost.get("newton_its"), wall_s=cost["wall_s"],
                              peak_MB=cost["peak_MB"], As_over_A0=s["As_over_A0"], Qs=s["Qs"], ds=s["ds"],
                              err_As_over_A0=rel("As_over_A0"), err_Qs=rel("Qs"), err_ds=rel("ds"),
                              err_AQ_curve=curve_error(curve(rows), curve(ref[1])) if label != ref_label else 0.0,
                              status=cost["status"]))
        seq = [done[k][2]["As_over_A0"] for k in ("rim_aH/4", "default", "rim_aH/16") if k in done]
        if len(seq) == 3 and (seq[1] - seq[0]) * (seq[2] - seq[1]) > 0:
            p = math.log2(abs((seq[1] - seq[0]) / (seq[2] - seq[1])))
            rich = seq[2] + (seq[2] - seq[1]) / (2 ** p - 1)
            print(f"P = {load} N: rim sequence As/A0 {seq}, order {p:.2f}, Richardson {rich:.4f}")
    write_table(out / "table.csv", table, COLUMNS)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4.2))
    for j, load in enumerate(args.loads):
        rr = [r for r in table if r["load_N"] == load and r["err_As_over_A0"] > 0]
        ax.loglog([r["wall_s"] for r in rr], [100 * r["err_As_over_A0"] for r in rr], "o", color=f"C{j}",
                  label=f"P = {load} N")
        for r in rr:
            ax.annotate(r["case"], (r["wall_s"], 100 * r["err_As_over_A0"]), fontsize=6)
    ax.axhline(1.0, color="k", lw=0.7, ls="--")
    ax.set_xlabel("wall time [s] (2 cores)")
    ax.set_ylabel("error of $A_s/A_0$ [%] vs the finest run")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "pareto.png", dpi=130)
    print(f"wrote {out / 'table.csv'}, {out / 'pareto.png'} ({len(table)} rows)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
