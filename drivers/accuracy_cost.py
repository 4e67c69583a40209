"""What accuracy costs in time.

Sample runs:
    python drivers/accuracy_cost.py --loads 0.27            # the P = 0.27 N settings
    python drivers/accuracy_cost.py                         # P = 0.27 and 2.12 N (hours on 2 cores)
    python drivers/accuracy_cost.py --cases band_aH/16      # one setting at both loads
    python drivers/accuracy_cost.py --table-only            # table and Pareto plot from finished runs
    python drivers/accuracy_cost.py --plot-only             # pareto.png from the tables (+ AMR study)

The neo-Hookean study scenes (drivers/sphere_shear.py for the boundary conditions)
are run with one setting changed at a time from the study default (p = 1, rim
element a_H/8 in the refined ball, dt_max = 0.3 s, the default linear solver
``condensed``):

- rim element a_H/4, a_H/16 (hanging-node refinement of the ball 1.4 a_H);
- rim band: the ball at a_H/8 and a band 0.35 a_H on either side of the Hertz
  rim circle at a_H/16 (``discretisation.rim_band``: static refinement along
  the path the rim sweeps during shear; the adaptive alternative,
  ``discretisation.rim_following``, is compared in drivers/amr_study.py); at 0.27 N, where the trailing edge lifts nodes down to
  0.63 a_H, also a band of 0.45 a_H;
- p = 2 (rim element a_H/4 and a_H/8: the node spacing of p = 1 at a_H/8, a_H/16)
  and, at 0.27 N, p = 2 with the ball at a_H/4 and a 0.45 a_H rim band at a_H/8, and
  p = 3 at a_H/2 (node spacing a_H/6, 84k unknowns);
- dt_max = 0.6 s and 0.15 s (the time-step control);
- the Krylov solver (AMG block preconditioner) instead of the kept factorisation;
- the watchdog line search (``solver.watchdog = 3``, the default since the
  stability study); every other case keeps the monotone line search it was
  first run with (``solver.watchdog = 0``), so their costs compare;
- at 0.27 N, ``make demo``'s coarse scene (scenes/demo_shear.toml) as it is.

Each case runs in a child process (wall time, CPU time and peak memory from the
OS; mfemcontact.costs).  The reference is the finest case run (p = 2 at a_H/8,
else p = 1 at a_H/16); the errors of A_s/A_0, Q_s, d_s and of the A(Q)/A_0 curve
(largest difference over the common Q range) are against it, and a Richardson
estimate of A_s/A_0 from the rim sequence a_H/4, /8, /16 is printed when the
observed order is positive.  A second, check reference is the finest run of the
other polynomial order (column err_As_vs_other_order); the 1 % choice asks for
both.  A rim-band case whose rim (the nodes that changed
contact state up to the static point) left the band gets the status "rim leaves
the band" and is not a candidate.  The cheapest case (CPU time: wall times of runs that
shared the cores are inflated, see :func:`plot`) within 1 % on A_s/A_0 is printed
per load.  Writes results/accuracy_cost/{table.csv, pareto.png}.  The plot also draws the
Pareto front of the same settings solved with PARDISO on the full block system, the default
before issue 12 (``table_direct.csv``, kept as it was measured), so the move of the front
is seen.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from mfemcontact.io.summary import rim_in_band, rim_path, static_point  # noqa: E402

#: the same settings solved with the direct path (PARDISO on the full block system), the
#: default when they were first run; kept to show the move of the CPU-time front
BEFORE = "table_direct.csv"
RIM_BAND = 0.35  # half-width / a_H of the rim band (discretisation.rim_band)
COLUMNS = ["load_N", "case", "order", "rim_factor", "rim_band", "dt_max", "solver", "watchdog", "n_unknowns", "steps",
           "newton_its", "wall_s", "cpu_s", "peak_MB", "As_over_A0", "Qs", "ds", "err_As_over_A0", "err_Qs",
           "err_ds", "err_AQ_curve", "err_As_vs_other_order", "status"]
REFERENCES = ("p2_rim_aH/8", "rim_aH/16")  # the first one present is the reference
#: the check reference: the finest run of the other polynomial order (first present)
SECOND = {"p2_rim_aH/8": ("rim_aH/16",), "rim_aH/16": ("p2_rim_aH/8", "p2_rim_aH/4")}


@dataclass(frozen=True)
class Setting:
    """One case: the study default with some settings changed, or another scene as it is."""

    label: str
    order: int = 1
    factor: float = 8.0          # a_H / rim element size
    dt_max: float = 0.3          # s
    solver: str = "condensed"     # solver.linear_solver (the default; table_direct.csv: "direct")
    band: float = 0.0            # discretisation.rim_band
    watchdog: int = 0            # solver.watchdog (0: the monotone line search of the first runs)
    scene: str | None = None     # another scene as it is (make demo) instead of the study scene
    loads: tuple = ()            # only at these loads (empty: at every load)

    def overrides(self, aH: float) -> dict:
        if self.scene:
            return {"solver.watchdog": self.watchdog}
        over = {"discretisation.rim_element_size": round(aH / self.factor * 1e7) * 1e-7,
                "loading.dt_max": self.dt_max, "solver.linear_solver": self.solver,
                "discretisation.rim_band": self.band, "solver.watchdog": self.watchdog}
        if self.order > 1:
            over.update({"discretisation.order": self.order, "discretisation.locking": "none"})
        return over

    def folder(self, runs: Path, load: float) -> Path:
        tag = f"P{load:g}_p{self.order}_aH{self.factor:g}"
        if self.scene:
            return runs / f"P{load:g}_{Path(self.scene).stem}"
        if self.watchdog:
            tag += f"_watchdog{self.watchdog}"
        if self.band > 0:
            return runs / f"{tag}_band{self.band:g}_dt{self.dt_max:g}_{self.solver}"
        if self.order == 1 and self.dt_max == 0.3 and self.solver == "direct" and not self.watchdog:  # shared with the mesh study
            return ROOT / "runs" / "mesh_independence" / f"P{load:g}_aH_over_{self.factor:g}"
        return runs / f"{tag}_dt{self.dt_max:g}_{self.solver}"

    def columns(self, scene) -> dict:
        """The table's description of the setting (from the scene for another scene)."""
        if not self.scene:
            return dict(order=self.order, rim_factor=self.factor, rim_band=self.band, dt_max=self.dt_max,
                        solver=self.solver, watchdog=self.watchdog)
        d = scene.discretisation
        return dict(order=d.order, rim_factor=round(scene.hertz_radius / d.rim_element_size, 2),
                    rim_band=d.rim_band, dt_max=scene.loading.dt_max, solver=scene.solver.linear_solver,
                    watchdog=self.watchdog)


def settings() -> list[Setting]:
    """Every case, the study default first."""
    return [Setting("default"), Setting("rim_aH/4", factor=4), Setting("rim_aH/16", factor=16),
            Setting("band_aH/16", factor=16, band=RIM_BAND),
            Setting("band0.45_aH/16", factor=16, band=0.45, loads=(0.27,)),
            Setting("p2_rim_aH/4", order=2, factor=4), Setting("p2_rim_aH/8", order=2, factor=8),
            Setting("p2_band_aH/8", order=2, factor=8, band=0.45, loads=(0.27,)),
            Setting("p3_rim_aH/2", order=3, factor=2, loads=(0.27,)),
            Setting("dt_0.6", dt_max=0.6), Setting("dt_0.15", dt_max=0.15), Setting("krylov", solver="krylov"),
            Setting("watchdog", watchdog=3),
            Setting("make_demo", scene="scenes/demo_shear.toml", loads=(0.27,))]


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


def pareto_front(points):
    """Indices of the points (cost, error) no other point beats in both."""
    return [i for i, (c, e) in enumerate(points)
            if not any((c2 <= c and e2 < e) or (c2 < c and e2 <= e) for c2, e2 in points)]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--loads", type=float, nargs="+", default=[0.27, 2.12])
    ap.add_argument("--cases", nargs="+", help="labels to run (default: all)")
    ap.add_argument("--runs", default=str(ROOT / "runs" / "accuracy_cost"))
    ap.add_argument("--out", default=str(ROOT / "results" / "accuracy_cost"))
    ap.add_argument("--table-only", action="store_true")
    ap.add_argument("--plot-only", action="store_true",
                    help="redraw pareto.png from table.csv and results/amr/table.csv (no runs needed)")
    args = ap.parse_args(argv)
    if args.plot_only:
        return plot_from_tables(Path(args.out), args.loads)
    from mfemcontact.costs import run_case
    from mfemcontact.io.output import read_history, write_table
    from mfemcontact.io.scene import load_scene
    from mfemcontact.io.summary import summary_row

    runs, out = Path(args.runs), Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    table = []
    ref_As = {}  # the reference run's A_s/A_0 per load (for the AMR study's points on the plot)
    for load in args.loads:
        study = ROOT / "scenes" / f"sphere_shear_P{load:g}_neohookean.toml"
        aH = load_scene(study).hertz_radius
        done = {}
        for st in settings():
            if (args.cases and st.label not in args.cases) or (st.loads and load not in st.loads):
                continue
            path = ROOT / st.scene if st.scene else study
            folder = st.folder(runs, load)
            if args.table_only:
                if not (folder / "cost.json").exists():
                    continue
                cost = json.loads((folder / "cost.json").read_text())
            else:
                print(f"P = {load} N, {st.label}:", flush=True)
                cost = run_case(path, folder, st.overrides(aH))
            if not (folder / "history.csv").exists():
                continue
            rows = read_history(folder / "history.csv")
            cols = st.columns(load_scene(path))
            status = cost["status"]
            if cols["rim_band"] > 0 and status == "ok":  # the band must hold the rim's path
                lo, hi = rim_path(folder / "surface", rows, static_point(rows))
                b = cols["rim_band"]
                print(f"P = {load} N, {st.label}: the rim went from {lo / aH:.3f} to {hi / aH:.3f} a_H, "
                      f"the band is [{1 - b:.2f}, {1 + b:.2f}] a_H")
                if not rim_in_band(lo, hi, aH, b):
                    status = "rim leaves the band"
            done[st.label] = (dict(cost, status=status), rows, summary_row(rows, load, "neo-hookean"), cols)
        ref_label = next((k for k in REFERENCES if k in done), None)
        if ref_label is None:
            continue
        ref = done[ref_label]
        ref_As[load] = ref[2]["As_over_A0"]
        second = next((k for k in SECOND[ref_label] if k in done), None)
        rows_load = []
        for label, (cost, rows, s, opts) in done.items():
            def rel(key):
                return abs(s[key] / ref[2][key] - 1) if label != ref_label else 0.0
            rows_load.append(dict(load_N=load, case=label, **opts, n_unknowns=cost.get("n_unknowns"),
                                  steps=cost.get("n_steps"), newton_its=cost.get("newton_its"),
                                  wall_s=cost["wall_s"], cpu_s=cost.get("cpu_s"), peak_MB=cost["peak_MB"],
                                  As_over_A0=s["As_over_A0"], Qs=s["Qs"], ds=s["ds"],
                                  err_As_over_A0=rel("As_over_A0"), err_Qs=rel("Qs"), err_ds=rel("ds"),
                                  err_AQ_curve=curve_error(curve(rows), curve(ref[1])) if label != ref_label
                                  else 0.0,
                                  err_As_vs_other_order=abs(s["As_over_A0"] / done[second][2]["As_over_A0"] - 1)
                                  if second else math.nan, status=cost["status"]))
        table += rows_load
        seq = [done[k][2]["As_over_A0"] for k in ("rim_aH/4", "default", "rim_aH/16") if k in done]
        if len(seq) == 3 and (seq[1] - seq[0]) * (seq[2] - seq[1]) > 0 and abs(seq[2] - seq[1]) < abs(seq[1] - seq[0]):
            p = math.log2(abs((seq[1] - seq[0]) / (seq[2] - seq[1])))
            rich = seq[2] + (seq[2] - seq[1]) / (2 ** p - 1)
            print(f"P = {load} N: rim sequence As/A0 {seq}, order {p:.2f}, Richardson {rich:.4f}")
        elif len(seq) == 3:
            print(f"P = {load} N: rim sequence As/A0 {[round(v, 4) for v in seq]} does not converge monotonically "
                  "at an observable rate: no Richardson estimate")
        pair = [done[k][2]["As_over_A0"] for k in ("p2_rim_aH/4", "p2_rim_aH/8") if k in done]
        if len(pair) == 2:  # two levels: the rate is not observed, bracket it between 1 and 2
            ext = [pair[1] + (pair[1] - pair[0]) / (2 ** q - 1) for q in (1, 2)]
            print(f"P = {load} N: p = 2 at a_H/4, a_H/8: As/A0 {pair[0]:.4f}, {pair[1]:.4f}; extrapolated "
                  f"{ext[0]:.4f} (rate 1) to {ext[1]:.4f} (rate 2)")
        ok = sorted((r for r in rows_load if r["case"] != ref_label and r["err_As_over_A0"] <= 0.01
                     and r["status"] == "ok"),
                    key=lambda r: r["cpu_s"])
        print(f"P = {load} N: reference {ref_label}; cheapest within 1 % on As/A0: "
              + (f"{ok[0]['case']} ({100 * ok[0]['err_As_over_A0']:.2f} %, {ok[0]['cpu_s']:.0f} CPU s)" if ok
                 else "none"))
        if second:
            both = [r for r in ok if r["case"] != second and r["err_As_vs_other_order"] <= 0.01]
            print(f"P = {load} N: the references {ref_label} and {second} differ by "
                  f"{100 * abs(done[second][2]['As_over_A0'] / ref[2]['As_over_A0'] - 1):.2f} %; cheapest within 1 % "
                  "of both: " + (f"{both[0]['case']} ({100 * both[0]['err_As_over_A0']:.2f} / "
                                 f"{100 * both[0]['err_As_vs_other_order']:.2f} %, {both[0]['cpu_s']:.0f} CPU s)"
                                 if both else "none"))
    write_table(out / "table.csv", table, COLUMNS)
    plot(table, args.loads, out / "pareto.png", amr=amr_rows(), ref_As=ref_As, before=before_rows(out))
    print(f"wrote {out / 'table.csv'}, {out / 'pareto.png'} ({len(table)} rows)")
    return 0


def amr_rows() -> list[dict]:
    """The rows of the AMR study (results/amr/table.csv; none before it ran)."""
    from mfemcontact.io.output import read_history

    path = ROOT / "results" / "amr" / "table.csv"
    return read_history(path) if path.exists() else []


def before_rows(out: Path) -> list[dict]:
    """The rows of the same settings solved with the direct path (``BEFORE``; none if absent)."""
    from mfemcontact.io.output import read_history

    path = out / BEFORE
    rows = read_history(path) if path.exists() else []
    for r in rows:
        r["load_N"] = float(r["load_N"])
    return rows


def plot_from_tables(out: Path, loads) -> int:
    """pareto.png from the committed tables alone (the reference of a load: its row whose
    case is one of REFERENCES)."""
    from mfemcontact.io.output import read_history

    table = read_history(out / "table.csv")
    ref_As = {}
    for label in reversed(REFERENCES):  # the first one present wins
        ref_As.update({float(r["load_N"]): float(r["As_over_A0"]) for r in table if r["case"] == label})
    for r in table:
        r["load_N"] = float(r["load_N"])
    plot(table, loads, out / "pareto.png", amr=amr_rows(), ref_As=ref_As, before=before_rows(out))
    print(f"wrote {out / 'pareto.png'}")
    return 0


def plot(table, loads, path: Path, amr=(), ref_As=None, before=()) -> None:
    """Error of A_s/A_0 against CPU time, the Pareto front of each load as a line; the runs of
    the AMR study (``amr``: rows of results/amr/table.csv, errors against ``ref_As``, the
    reference A_s/A_0 per load) as triangles (rim following) and diamonds (its static band);
    the front of the same settings solved with the direct path (``before``: rows of
    table_direct.csv, their own errors) as a dotted line with small dots.

    CPU time (user + system of the run's process, all threads), not wall time: part of
    the runs shared the 2 cores with other work, which inflates their wall time by up
    to 3x but hardly their CPU time; on 2 free cores wall time is about CPU time / 1.7.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    for j, load in enumerate(loads):
        rr = [r for r in table if r["load_N"] == load and r["err_As_over_A0"] > 0]
        if not rr:
            continue
        pts = [(r["cpu_s"], 100 * r["err_As_over_A0"]) for r in rr]
        valid = [k for k, r in enumerate(rr) if r["status"] == "ok"]
        ax.loglog(*zip(*[pts[k] for k in valid]), "o", color=f"C{j}", label=f"P = {load} N")
        for k, r in enumerate(rr):
            if r["status"] != "ok":  # e.g. a rim band the rim left: shown, not on the front
                ax.loglog(*pts[k], "x", color=f"C{j}")
        front = sorted((valid[i] for i in pareto_front([pts[k] for k in valid])), key=lambda i: pts[i][0])
        ax.plot([pts[i][0] for i in front], [pts[i][1] for i in front], "-", color=f"C{j}", lw=0.8)
        old = [(float(r["cpu_s"]), 100 * float(r["err_As_over_A0"])) for r in before
               if r["load_N"] == load and float(r["err_As_over_A0"]) > 0 and r["status"] == "ok"]
        if old:
            ax.loglog(*zip(*old), ".", color=f"C{j}", alpha=0.5, ms=4,
                      label=f"P = {load} N, direct path (before)")
            of = sorted(old[i] for i in pareto_front(old))
            ax.plot([c for c, _ in of], [e for _, e in of], ":", color=f"C{j}", lw=0.9, alpha=0.7)
        for r, (c, e) in zip(rr, pts):
            special = r["case"] in ("default", "make_demo")
            if special:
                ax.plot(c, e, "s" if r["case"] == "default" else "*", ms=10, mfc="none", color="k")
            ax.annotate(r["case"], (c, e), fontsize=6, xytext=(3, 3), textcoords="offset points")
        for r in amr:
            if float(r["load_N"]) != load or r["status"] != "ok" or not ref_As or load not in ref_As:
                continue
            e = 100 * abs(float(r["As_over_A0"]) / ref_As[load] - 1)
            c = float(r["cpu_s"])
            ax.loglog(c, max(e, 1e-3), "^" if r["method"] == "adaptive" else "D", color=f"C{j}", mfc="none")
            ax.annotate(f"/{float(r['rim_factor']):.0f}", (c, max(e, 1e-3)), fontsize=5, color=f"C{j}",
                        xytext=(3, -6), textcoords="offset points")
    if amr:  # legend entries of the AMR study's markers (annotated with a_H / finest h)
        ax.plot([], [], "^", color="0.4", mfc="none", label="rim following (AMR study), a_H/h")
        ax.plot([], [], "D", color="0.4", mfc="none", label="its static band")
    ax.axhline(1.0, color="k", lw=0.7, ls="--")
    plain = matplotlib.ticker.FuncFormatter(lambda v, _: f"{v:g}")
    for axis in (ax.xaxis, ax.yaxis):
        axis.set_major_formatter(plain)
        axis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.set_xlabel("CPU time [s] (2 threads; wall time on 2 free cores ~ CPU / 1.7)")
    ax.set_ylabel("error of $A_s/A_0$ [%] vs the finest run")
    ax.set_title("square: study default, star: make demo, x: rim left the band; line: Pareto front\n"
                 "(dotted: the direct path before); triangle: rim following, diamond: its static band "
                 "(amr_study)", fontsize=8)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=130)


if __name__ == "__main__":
    sys.exit(main())
