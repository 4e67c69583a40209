"""Mesh independence of the sphere shear study.

Sample runs:
    python drivers/mesh_independence.py                         # P = 0.27 and 2.12 N, neo-Hookean
    python drivers/mesh_independence.py --loads 0.27 --factors 4 8
    python drivers/mesh_independence.py --table-only

The study scenes (scenes/sphere_shear_P<load>_neohookean.toml, rim element size
h = a_H / 8, see drivers/sphere_shear.py for the boundary conditions) are re-run
with the rim element twice coarser (a_H / 4) and twice finer (a_H / 16), all else
equal.  Each case runs in its own process (peak memory measured by the OS).
Writes results/mesh_independence/{table.csv, A_vs_Q.png} with, per case: rim size,
unknowns, steps, Newton iterations, wall time, peak memory, A_0, A_s/A_0, d_s, Q_s,
and per load the Richardson estimate of A_s/A_0 from the three meshes.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
COLUMNS = ["load_N", "h_over_aH", "h_rim_m", "n_unknowns", "steps", "newton_its", "wall_s", "peak_MB",
           "A0", "As_over_A0", "ds", "Qs", "status"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--loads", type=float, nargs="+", default=[0.27, 2.12])
    ap.add_argument("--factors", type=int, nargs="+", default=[4, 8, 16], help="a_H / h_rim")
    ap.add_argument("--out", default=str(ROOT / "results" / "mesh_independence"))
    ap.add_argument("--runs", default=str(ROOT / "runs" / "mesh_independence"),
                    help="where the runs go (large; not committed)")
    ap.add_argument("--table-only", action="store_true")
    args = ap.parse_args(argv)
    from mfemcontact.costs import run_case
    from mfemcontact.io.output import read_history, write_table
    from mfemcontact.io.scene import load_scene
    from mfemcontact.io.summary import summary_row

    out, runs = Path(args.out), Path(args.runs)
    out.mkdir(parents=True, exist_ok=True)
    print(f"loads {args.loads} N, a_H/h = {args.factors}; runs in {runs}; table in {out}")
    table, curves = [], {}
    for load in args.loads:
        path = ROOT / "scenes" / f"sphere_shear_P{load:g}_neohookean.toml"
        scene = load_scene(path)
        aH = scene.hertz_radius
        for f in args.factors:
            h = round(aH / f * 1e7) * 1e-7
            folder = runs / f"P{load:g}_aH_over_{f}"
            if args.table_only and not (folder / "cost.json").exists():
                continue
            if args.table_only:
                import json
                cost = json.loads((folder / "cost.json").read_text())
            else:
                cost = run_case(path, folder, {"discretisation.rim_element_size": h})
            rows = read_history(folder / "history.csv")
            s = summary_row(rows, load, "neo-hookean")
            table.append(dict(load_N=load, h_over_aH=1.0 / f, h_rim_m=h, n_unknowns=cost.get("n_unknowns"),
                              steps=cost.get("n_steps"), newton_its=cost.get("newton_its"),
                              wall_s=cost["wall_s"], peak_MB=cost["peak_MB"], A0=s["A0"],
                              As_over_A0=s["As_over_A0"], ds=s["ds"], Qs=s["Qs"], status=cost["status"]))
            curves[(load, f)] = rows
    write_table(out / "table.csv", table, COLUMNS)
    for load in args.loads:
        rr = sorted([r for r in table if r["load_N"] == load], key=lambda r: -r["h_over_aH"])
        line = ", ".join(f"a_H/{round(1 / r['h_over_aH'])}: As/A0 = {r['As_over_A0']:.4f}, "
                         f"ds = {r['ds'] * 1e3:.3f} mm, {r['wall_s']:.0f} s" for r in rr)
        print(f"P = {load} N: {line}")
        if len(rr) >= 3:
            q = [r["As_over_A0"] for r in rr[-3:]]
            if (q[1] - q[0]) * (q[2] - q[1]) > 0 and abs(q[2] - q[1]) > 0:
                p = math.log2(abs((q[1] - q[0]) / (q[2] - q[1])))
                rich = q[2] + (q[2] - q[1]) / (2 ** p - 1)
                print(f"   observed order {p:.2f}; Richardson As/A0 = {rich:.4f}; finest error "
                      f"{abs(q[2] / rich - 1) * 100:.2f} %")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(args.loads), figsize=(5.2 * len(args.loads), 4), squeeze=False)
    for ax, load in zip(axes[0], args.loads):
        for j, f in enumerate(args.factors):
            rows = curves.get((load, f))
            if not rows:
                continue
            sh = [r for r in rows if r["phase"] == "shear"]
            A0 = [r for r in rows if r["phase"] == "normal"][-1]["A"]
            ax.plot([0] + [r["Q"] for r in sh], [1.0] + [r["A"] / A0 for r in sh], f"C{j}-",
                    label=f"h = a_H/{f}")
        ax.set_xlabel("Q [N]")
        ax.set_ylabel("$A/A_0$")
        ax.set_title(f"P = {load} N, neo-Hookean")
        ax.legend()
    fig.tight_layout()
    fig.savefig(out / "A_vs_Q.png", dpi=130)
    print(f"wrote {out / 'table.csv'} and {out / 'A_vs_Q.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
