"""Write the README's result tables from the committed files under ``results/``.

Every table (and the few measured sentences) of ``README.md`` that reports a result sits
between two markers,

    <!-- table:NAME -->
    ...generated text...
    <!-- /table:NAME -->

and is rendered here from the CSV/JSON files named in :data:`SOURCES`. Run

    python tools/readme_tables.py            # rewrite README.md in place
    python tools/readme_tables.py --check    # exit 1 (and list the blocks) when README.md differs

``tests/test_readme_tables.py`` runs the check in the default suite, so a README number
that is not the committed result fails the tests. To change a number, re-run the
command that made its source file (named in the README section) and then this script.
Standard library only.
"""

from __future__ import annotations

import argparse
import csv
import json
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "results"
MARKER = re.compile(r"(<!-- table:(?P<name>[a-z_]+) -->\n)(?P<body>.*?)(<!-- /table:(?P=name) -->)", re.S)


# ---------------------------------------------------------------------------------- helpers


def read_csv(path: Path) -> list[dict]:
    """Rows of a CSV file; lines starting with '#' (a header of comments) are skipped."""
    with open(path, newline="") as fh:
        return list(csv.DictReader(line for line in fh if not line.startswith("#")))


def f(value, digits: int = 3) -> str:
    """Fixed-point with ``digits`` decimals (no sign on a zero: 0.000, not -0.000)."""
    text = f"{float(value):.{digits}f}"
    return text[1:] if text.startswith("-") and float(text) == 0.0 else text


def signed(value, digits: int = 3) -> str:
    return f"{float(value):+.{digits}f}"


def g(value, digits: int = 3) -> str:
    """``digits`` significant digits."""
    return f"{float(value):.{digits}g}"


def thousands(value) -> str:
    """An integer with a thin space every three digits: 11 538."""
    return f"{int(round(float(value))):,}".replace(",", " ")


def pct(value, digits: int = 1) -> str:
    return f"{100.0 * float(value):.{digits}f} %"


def table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def span(values, fmt=lambda v: f"{v:g}", unit: str = "") -> str:
    """'lo-hi unit' (or one value when they are equal)."""
    lo, hi = min(values), max(values)
    text = fmt(lo) if fmt(lo) == fmt(hi) else f"{fmt(lo)}-{fmt(hi)}"
    return text + (f" {unit}" if unit else "")


def history(folder: Path) -> list[dict]:
    return read_csv(folder / "history.csv")


def run_json(folder: Path) -> dict:
    return json.loads((folder / "run.json").read_text())


# ------------------------------------------------------------------------------------ blocks


def demo() -> str:
    """`make demo` (results/demo/run.json, history.csv)."""
    folder = RESULTS / "demo"
    info, rows = run_json(folder), history(folder)
    b = info["blocks"]
    normal = [r for r in rows if r["phase"] == "normal"]
    shear = [r for r in rows if r["phase"] == "shear"]
    its = [int(r["newton_its"]) for r in rows]
    sp = info["static_point"]
    last = rows[-1]
    sigma = info_scene(info)["effects"]["shear_strength"]
    A0 = float(normal[-1]["A"])
    Qmax = max(float(r["Q"]) for r in shear)
    return (f"{thousands(info['n_unknowns'])} unknowns ({b['u']} displacement, {b['lambda_N']} + "
            f"{b['lambda_T']} contact multipliers, w), {len(normal)} normal + {len(shear)} shear steps, "
            f"{span(its, lambda v: str(v))} Newton iterations per step, {info['wall_time']:.1f} s wall time "
            f"(`results/demo/run.json`; {info['checkpoints']} checkpoints took "
            f"{1e3 * info['checkpoint_time']:.0f} ms in total). The run reaches gross sliding at "
            f"d = {1e3 * info['d_gross_sliding']:.3f} mm and ends on Q / (sigma A) = "
            f"{float(last['Q']) / (sigma * float(last['A'])):.4f}. The area falls from {1e6 * A0:.2f} to "
            f"{1e6 * float(last['A']):.2f} mm^2 ({100 * (float(last['A']) / A0 - 1):.0f} %); the tangential "
            f"force peaks at {Qmax:.2f} N before settling on sigma A = {sigma * float(last['A']):.2f} N. "
            f"Static point: A_s/A_0 = {sp['A'] / A0:.3f}, d_s = {1e3 * sp['d']:.3f} mm, "
            f"l_par/l_perp = {sp['l_par'] / sp['l_perp']:.2f}.\n")


def info_scene(info: dict) -> dict:
    return info["scene"]


STUDY_CASES = [f"P{p}_{m}" for p in ("0.27", "0.55", "1.65", "2.12")
               for m in ("neohookean", "mooneyrivlin", "linear")]


def study_cost(folder: str = "sphere") -> str:
    """Size and cost of the twelve study runs (results/<folder>/<case>/run.json, history.csv)."""
    infos = [run_json(RESULTS / folder / c) for c in STUDY_CASES]
    hists = [history(RESULTS / folder / c) for c in STUDY_CASES]
    its = [int(r["newton_its"]) for h in hists for r in h]
    return (f"{span([i['n_unknowns'] for i in infos], thousands)} unknowns, "
            f"{span([i['n_contact_nodes'] for i in infos], thousands)} candidate contact nodes; the cases took "
            f"{span([i['wall_time'] / 60 for i in infos], lambda v: f'{v:.0f}', 'min')} wall time on the 2 "
            f"shared cores ({span([len(h) for h in hists], str)} steps, "
            f"{span(its, str)} Newton iterations per step; `run.json`, `history.csv` of each case).\n")


def study_cost_coarse() -> str:
    """The same for the coarse mesh's runs (results/sphere_coarse)."""
    return study_cost("sphere_coarse")


def study(name: str = "summary.csv") -> str:
    """The 4 loads x 3 models at the study's certified setting (results/summary.csv)."""
    rows = []
    for r in read_csv(RESULTS / name):
        rows.append([r["load_N"], r["model"], f(1e6 * float(r["A0"]), 2), f(r["As_over_A0"]),
                     f(1e3 * float(r["ds"])), f(r["Qs"]), f(r["lpar_over_lperp_s"]),
                     signed(r["lift"]), signed(r["lay"]), signed(r["dil"]), signed(r["comp"]),
                     signed(r["global_lift"])])
    return table(["P [N]", "model", "A_0 [mm^2]", "A_s/A_0", "d_s [mm]", "Q_s [N]",
                  "l_par/l_perp at d_s", "lifting", "laying", "dilation", "compression",
                  "global lift"], rows)


def study_coarse() -> str:
    """The same on the coarse mesh (rim a_H/8; results/summary_coarse.csv)."""
    return study("summary_coarse.csv")


def study_published() -> str:
    """The study at the certified setting (p1x1) beside the coarse mesh's: what the resolution
    changed (results/summary.csv, results/summary_coarse.csv)."""
    coarse = {(r["load_N"], r["model"]): r for r in read_csv(RESULTS / "summary_coarse.csv")}
    rows = []
    for r in read_csv(RESULTS / "summary.csv"):
        c = coarse.get((r["load_N"], r["model"]))
        if c is None:
            continue
        rows.append([r["load_N"], r["model"], f(1e6 * float(c["A0"]), 2), f(1e6 * float(r["A0"]), 2),
                     f(c["As_over_A0"]), f(r["As_over_A0"]), f(c["Qs"]), f(r["Qs"]),
                     f(1e3 * float(c["ds"])), f(1e3 * float(r["ds"])), signed(c["lift"]), signed(r["lift"])])
    return table(["P [N]", "model", "A_0 coarse [mm^2]", "A_0 published", "A_s/A_0 coarse", "A_s/A_0 published",
                  "Q_s coarse [N]", "Q_s published", "d_s coarse [mm]", "d_s published", "lifting coarse",
                  "lifting published"], rows)


#: the study at the fixed shear step and at the step controller's (issue 13: the switch of the
#: study default moves them to summary.csv and summary_controller.csv)
STEP_SUMMARIES = ("summary_dt0.15.csv", "summary.csv", "sphere_dt0.15")


def study_step() -> str:
    """Each study case with every shear step fixed at 0.15 s against the step controller's
    steps, and whether the fixed-step case is the controller's run adopted (run.json)."""
    fixed_name, controller_name, folder = STEP_SUMMARIES
    controller = {(r["load_N"], r["model"]): r for r in read_csv(RESULTS / controller_name)}
    rows = []
    for r in read_csv(RESULTS / fixed_name):
        c = controller.get((r["load_N"], r["model"]))
        if c is None:
            continue
        adopted = "adopted_from" in run_json(RESULTS / folder / f"P{r['load_N']}_{r['model']}")

        def rel(key):
            return signed(100.0 * (float(r[key]) / float(c[key]) - 1.0), 2) + " %"

        rows.append([r["load_N"], r["model"], "the controller's, adopted" if adopted else "its own",
                     f(c["As_over_A0"], 4), f(r["As_over_A0"], 4), rel("As_over_A0"),
                     f(c["Qs"], 4), f(r["Qs"], 4), rel("Qs"),
                     f(1e3 * float(c["ds"])), f(1e3 * float(r["ds"]))])
    return table(["P [N]", "model", "fixed-step run", "A_s/A_0 controller", "A_s/A_0 fixed", "change",
                  "Q_s controller [N]", "Q_s fixed", "change", "d_s controller [mm]", "d_s fixed"], rows)


def coulomb_orowan() -> str:
    """Coulomb-Orowan against Tresca at the study loads, coarse mesh
    (results/sphere_coulomb_orowan_coarse/comparison.csv)."""
    out = []
    for r in read_csv(RESULTS / "sphere_coulomb_orowan_coarse" / "comparison.csv"):
        out.append([r["load_N"], r["model"], f(r["As_over_A0_tresca"]), f(r["As_over_A0_co"]),
                    signed(r["dAs_over_A0"]), f(r["Qs_tresca"]), f(r["Qs_co"]),
                    f"{100 * float(r['dQs_rel']):+.1f} %", f(1e3 * float(r["ds_tresca"])),
                    f(1e3 * float(r["ds_co"]))])
    return table(["P [N]", "model", "A_s/A_0 Tresca", "A_s/A_0 C-O", "difference", "Q_s Tresca [N]",
                  "Q_s C-O [N]", "difference", "d_s Tresca [mm]", "d_s C-O [mm]"], out)


def mesh_independence() -> str:
    """Rim a_H/4, /8, /16 at 0.27 and 2.12 N (results/mesh_independence/table.csv)."""
    rows = sorted(read_csv(RESULTS / "mesh_independence" / "table.csv"),
                  key=lambda r: (float(r["load_N"]), -float(r["h_over_aH"])))
    out = []
    for r in rows:
        k = round(1.0 / float(r["h_over_aH"]))
        out.append([r["load_N"], f"a_H/{k} = {g(1e3 * float(r['h_rim_m']), 4)} mm",
                    thousands(r["n_unknowns"]), f"{r['steps']} / {r['newton_its']}",
                    thousands(r["wall_s"]), thousands(r["peak_MB"]), g(1e6 * float(r["A0"]), 4),
                    f(r["As_over_A0"], 4), f(1e3 * float(r["ds"])), f(r["Qs"])])
    return table(["P [N]", "rim element", "unknowns", "steps / Newton its", "wall [s]", "peak [MB]",
                  "A_0 [mm^2]", "A_s/A_0", "d_s [mm]", "Q_s [N]"], out)


def _discretisation(r: dict) -> str:
    rim = float(r["rim_factor"])
    parts = [f"p = {r['order']}"]
    band = float(r["rim_band"])
    parts.append(f"ball a_H/{round(rim / 2)} + band {band:g} a_H at a_H/{rim:g}" if band > 0
                 else f"a_H/{rim:g}")
    if float(r["dt_max"]) != 0.3:
        parts.append(f"dt_max {float(r['dt_max']):g} s")
    if r["solver"] != "condensed":
        parts.append(r["solver"])
    if int(r["watchdog"]):
        parts.append(f"watchdog {r['watchdog']}")
    return ", ".join(parts)


def accuracy_cost() -> str:
    """One setting at a time from the study default (results/accuracy_cost/table.csv)."""
    out = []
    before_path = RESULTS / "accuracy_cost" / "table_direct.csv"
    before = ({(r["load_N"], r["case"]): r for r in read_csv(before_path)} if before_path.exists() else {})
    for r in read_csv(RESULTS / "accuracy_cost" / "table.csv"):
        ref = float(r["err_As_over_A0"]) == 0.0 and float(r["err_Qs"]) == 0.0
        old = before.get((r["load_N"], r["case"]))
        err = (lambda key: "ref." if ref else pct(r[key]))
        case = r["case"] + ("" if r["status"] == "ok" else f" ({r['status']})")
        out.append([r["load_N"], case, _discretisation(r), thousands(r["n_unknowns"]),
                    f"{r['steps']} / {r['newton_its']}", thousands(r["cpu_s"]),
                    thousands(old["cpu_s"]) if old and r["solver"] != "krylov" else "-", thousands(r["wall_s"]),
                    thousands(r["peak_MB"]), f(r["As_over_A0"], 4), err("err_As_over_A0"),
                    pct(r["err_As_vs_other_order"]), err("err_Qs"), err("err_ds"), err("err_AQ_curve")])
    return table(["P [N]", "case", "discretisation", "unknowns", "steps / its", "CPU [s]",
                  "CPU, direct path [s]", "wall [s]",
                  "peak [MB]", "A_s/A_0", "err A_s/A_0", "vs other order", "err Q_s", "err d_s",
                  "err A(Q)"], out)


def step_bench() -> str:
    """Seconds per Newton iteration split into parts: the condensed default and the old direct
    path measured in one run (results/bench/step.csv), beside the previous table
    (results/bench/step_before.csv, the direct path before the rework); one table per mesh
    family (column ``mesh``: the scene's refined ball, rows without the column, then the
    resolution study's surface layer)."""
    rows = read_csv(RESULTS / "bench" / "step.csv")
    families = {}
    for r in rows:
        families.setdefault(r.get("mesh") or "ball", []).append(r)
    text = _step_table(families.pop("ball", []), with_before=True)
    for fam, sel in sorted(families.items()):
        text += (f"\nThe {'surface-layer meshes of the resolution study' if fam == 'layer' else fam} "
                 f"(`--mesh {fam}`):\n\n" + _step_table(sel, with_before=False))
    return text


def _shear_steps(r: dict) -> int:
    """The shear steps a step-benchmark row was measured over (empty: rows of before the
    column, 2; bench/step.shear_steps_of for the benchmark's own rows)."""
    return int(float(r.get("shear_steps") or 2))


def _step_table(rows: list[dict], with_before: bool) -> str:
    """The per-part table of one mesh family and its growth exponents."""
    before = ({int(r["factor"]): r for r in read_csv(RESULTS / "bench" / "step_before.csv")}
              if with_before else {})
    parts = ("assembly", "contact", "linear_solve", "bookkeeping")
    out = []
    new = sorted((r for r in rows if r["solver"] == "condensed"), key=lambda r: int(r["n_unknowns"]))
    for r in new:
        order, fac = r["order"], int(r["factor"])
        steps = _shear_steps(r)
        old = next((x for x in rows if x["solver"] == "direct" and x["factor"] == r["factor"]
                    and x["order"] == order and _shear_steps(x) == steps), None)
        prev = before.get(fac) if order == "1" else None
        tot = float(r["total_s_per_it"])
        cuts = int(float(r.get("cutbacks") or 0))
        rim = f"a_H/{fac}" + ("" if steps == 2 else
                              " (normal loading only)" if steps == 0 else f" ({steps} shear step{'s' * (steps > 1)})")
        cells = [f"{order}", rim, thousands(r["n_unknowns"]),
                 r["newton_its"] + (f" ({cuts} cut-back{'s' if cuts > 1 else ''})" if cuts else ""),
                 f"{int(float(r['factorisations']))} / {int(float(r['linear_its']))}",
                 g(tot, 3)] + [g(float(r[k + "_s_per_it"]), 2) for k in parts]
        cells.append(f"{float(r['peak_MB']) / 1e3:.1f} ({float(r['peak_MB']) / float(r['n_unknowns']) * 1e3:.0f})")
        cells.append(f"{g(float(old['total_s_per_it']), 3)} ({old['newton_its']} its)" if old else "-")
        cells.append(f"x{float(old['total_s_per_it']) / tot:.2f}" if old else "-")
        # the whole measured solve (Newton iterations x seconds each): the paths may need
        # different iteration counts (a cut-back in one of them)
        cells.append(f"x{float(old['total_s_per_it']) * float(old['newton_its']) / (tot * float(r['newton_its'])):.2f}"
                     if old else "-")
        if with_before:
            cells.append(g(float(prev["total_s_per_it"]), 3) if prev else "-")
        out.append(cells)
    text = table(["p", "rim", "unknowns", "Newton its", "factorisations / FGMRES its", "s / iteration",
                  "assembly", "contact", "linear solve", "bookkeeping", "peak GB (kB / unknown)",
                  "direct [s] (its)", "speed-up per iteration", "speed-up of the solve"]
                 + (["direct, previous table [s]"] if with_before else []), out)
    for order, steps in sorted({(r["order"], _shear_steps(r)) for r in new}, key=lambda k: (k[0], -k[1])):
        sel = [r for r in new if r["order"] == order and _shear_steps(r) == steps]
        if len(sel) >= 2 and sel[0].get("total_exponent") not in (None, ""):
            exps = ", ".join(f"{name} {float(sel[0][key + '_exponent']):.2f}" for name, key in
                             (("linear solve", "linear_solve"), ("assembly", "assembly"),
                              ("bookkeeping", "bookkeeping"), ("total", "total")))
            n = [int(x["n_unknowns"]) for x in sel]
            over = "" if steps == 2 else ", normal loading only" if steps == 0 else f", {steps} shear steps"
            text += (f"\nGrowth exponents of the condensed path at p = {order}{over} (t = c n^b over "
                     f"{thousands(min(n))}-{thousands(max(n))} unknowns): **{exps}**.\n")
    return text


def _first_clause(reason: str) -> str:
    """A failure reason up to where the step's own attempts begin (the text says the rest)."""
    return reason.split(": step ")[0]


def stability() -> str:
    """The stability matrix (results/stability/table.csv)."""
    out = []
    for r in read_csv(RESULTS / "stability" / "table.csv"):
        out.append([r["case"], r["stresses"], "yes" if r["passed"] == "True" else f"no ({_first_clause(r['reason'])})",
                    r["steps"], r["cutbacks"], f"{r['newton_its']} ({r['max_its_per_step']})",
                    f"{float(r['wall_s']):.0f}", f(r["Q_over_sigmaA"], 4), f(r["min_J"]),
                    f(r["d_gross_mm"]), _lagged(r)])
    return table(["case", "what it stresses", "passed", "steps", "cut-backs", "Newton its (max/step)",
                  "wall [s]", "Q/(sum s_i A_i) at the end", "min J", "d at gross sliding [mm]",
                  "lagged-area steps (largest area_lag)"], out)


def _lagged(r: dict) -> str:
    """A stability row's lagged-area steps and their largest model error (0 / empty: none)."""
    n = int(float(r.get("lagged_steps") or 0))
    return f"{n} ({100 * float(r['max_area_lag']):.2f} %)" if n else "0"


def line_search() -> str:
    """Monotone (results/stability/table_monotone.csv) against watchdog (table.csv)."""
    mono = {r["case"]: r for r in read_csv(RESULTS / "stability" / "table_monotone.csv")}
    out = []
    for r in read_csv(RESULTS / "stability" / "table.csv"):
        m = mono.get(r["case"])
        before = f"{m['newton_its']} ({m['max_its_per_step']}), {m['cutbacks']}" if m else "-"
        out.append([r["case"], before, f"{r['newton_its']} ({r['max_its_per_step']}), {r['cutbacks']}"])
    return table(["case", "monotone: Newton its (max per step), cut-backs",
                  "watchdog 3: the same"], out)


def linear_solvers() -> str:
    """One Newton-like sequence per system and solver (results/bench/linear_solvers.csv)."""
    first: dict[tuple, dict] = {}
    for r in read_csv(RESULTS / "bench" / "linear_solvers.csv"):
        key = (r["order"], r["nu"], r["ndof"], r["solver"])
        first.setdefault(key, r)
    systems = []
    for (order, nu, ndof, _solver) in first:
        if (order, nu, ndof) not in systems:
            systems.append((order, nu, ndof))
    out = []
    for order, nu, ndof in systems:
        d = first.get((order, nu, ndof, "direct"))
        if d is None:
            continue

        def ratio(solver):
            r = first.get((order, nu, ndof, solver))
            if r is None or r["status"] != "ok":
                return "-"
            its = f" ({r['newton_iterations']} its)" if solver == "krylov" else ""
            return f"x{g(r['newton_ratio'], 2)}{its}"

        out.append([f"{order}, {nu}", f"{round(int(ndof) / 1e3)}k", g(d["newton_s"], 3), ratio("scipy"),
                    ratio("krylov"), ratio("krylov-chol"), f"{float(d['peak_rss_mb']) / 1e3:.1f} GB"])
    return table(["p, nu", "unknowns", "direct [s]", "SuperLU", "krylov (AMG)", "krylov-chol",
                  "direct peak memory"], out)


def assembly() -> str:
    """Residual + tangent against MFEM's native integrator (results/bench/assembly.csv)."""
    by = {}
    for r in read_csv(RESULTS / "bench" / "assembly.csv"):
        by.setdefault((int(r["order"]), int(r["ndofs"])), {})[r["path"]] = r
    out = []
    for (p, n), paths in sorted(by.items()):
        def cell(path):
            r = paths[path]
            return f"{g(r['seconds'], 3)} ({f(r['speedup_vs_native'], 2)})"
        out.append([str(p), thousands(n), g(paths["native"]["seconds"], 4), cell("batched"), cell("batched-1t"),
                    cell("director")])
    return table(["p", "DOFs", "native [s]", "batched, 2 threads [s] (speedup)",
                  "batched, 1 thread [s] (speedup)", "director [s] (speedup)"], out)


def halfspace() -> str:
    """Extreme uz_bar at the largest level (results/halfspace/summary.csv)."""
    rows = read_csv(RESULTS / "halfspace" / "summary.csv")
    top = max(float(r["q_over_mu"]) for r in rows)
    out = []
    names = {"neo-hookean": "neo-Hookean", "mooney-rivlin": "Mooney-Rivlin", "linear": "linear"}
    for r in rows:
        if float(r["q_over_mu"]) != top:
            continue
        out.append([f"{names[r['model']]}, {r['load']}", thousands(r["n_dofs"]),
                    f"{float(r['uz_bar_min']):.4f} ({f(r['x_at_min_over_r'], 2)})",
                    f"{float(r['uz_bar_max']):.4f} ({f(r['x_at_max_over_r'], 2)})",
                    f(r["uz_bar_side"], 4), f"{float(r['wall_time_s']):.0f}"])
    nu = 0.49
    c = (1 - 2 * nu) / 4  # closed form: uz_bar = -(1 - 2 nu)/4 (rho/r) cos(theta) inside
    out.append(["linear closed form", "", f"{-c:.4f} (1)", f"{c:.4f} (-1)", "0", ""])
    return table([f"model, load (q_x/mu = {top:g})", "dofs", "min uz_bar (x/r)", "max uz_bar (x/r)",
                  "uz_bar at (0, r)", "wall [s]"], out)


def virtual_experiment() -> str:
    """Bias +- scatter of the tracer estimates at N = 250 (results/virtual_experiment/**/bias.csv)."""
    variants = [("", "image", "images + pipeline (jumps dropped)"),
                ("", "image_truncate", "images + pipeline, jumps truncated"),
                ("", "ideal", "exact tracers (sampling only)"),
                ("hardcore9px", "image", "images, resolvable tracers (hard-core 9 px), jumps dropped"),
                ("steps_only", "image", "images at the steps only, jumps dropped")]
    out, ref = [], {}
    for folder, method, label in variants:
        rows = [r for r in read_csv(RESULTS / "virtual_experiment" / folder / "bias.csv")
                if r["method"] == method and int(r["count"]) == 250]
        by = {r["mechanism"]: r for r in rows}
        ref = {m: float(by[m]["node_set"]) for m in ("lift", "lay", "in_plane")}
        cells = [f"{signed(by[m]['bias'])} +- {f(by[m]['std'])}" for m in ("lift", "lay", "in_plane")]
        r = by["lift"]
        out.append([label] + cells + [f"{float(r['tracers_frame0']):.0f} / {float(r['tracers_kept']):.0f}"])
    head = [""] + [f"{name} ({ref[m]:.3f})" for name, m in
                   (("lifting", "lift"), ("laying", "lay"), ("in-plane", "in_plane"))]
    return table(head + ["tracers found / kept"], out)


def _depth(r: dict) -> str:
    d = r.get("depth_layers") or "2"
    b = r.get("bulk_levels") or "0"
    return f"{int(float(d))} / {int(float(b))}"


def resolution() -> str:
    """The runs of the resolution study (results/resolution/table.csv), coarse to fine."""
    rows = sorted(read_csv(RESULTS / "resolution" / "table.csv"),
                  key=lambda r: (float(r["load_N"]), int(float(r["order"])), -float(r["node_spacing_um"]),
                                 r.get("bulk_levels") or "0", r.get("depth_layers") or "2",
                                 -float(r.get("shear_dt_s") or 1.0)))
    out = []
    for r in rows:
        ok = r["status"] == "ok"
        step = f"{float(r['shear_dt_s']):.3g} s" if r.get("shear_dt_s") else "controller"
        out.append([r["load_N"], r["order"], g(r["h_rim_um"]), _depth(r), step, thousands(r["n_unknowns"]),
                    thousands(r["n_contact_nodes"]), f"{r['steps']} / {r['newton_its']}",
                    thousands(r["cpu_s"]), thousands(r["peak_MB"]),
                    _cell(r, "As_over_A0_zone", 4, ok), _cell(r, "Qs_zone", 3, ok),
                    _cell(r, "ds_zone", 3, ok, 1e3), _cell(r, "As_over_A0", 4, ok), r["status"]])
    return table(["P [N]", "p", "rim h [um]", "depth layers / bulk levels", "shear step", "unknowns", "contact nodes",
                  "steps / Newton its", "CPU [s]", "peak [MB]", "A_s/A_0 (zone)", "Q_s [N] (zone)",
                  "d_s [mm] (zone)", "A_s/A_0 (1 %)", "status"], out)


def _cell(r: dict, column: str, digits: int, ok: bool, scale: float = 1.0) -> str:
    """A table cell of a resolution row: "-" for a failed run or an empty reading."""
    return f(scale * float(r[column]), digits) if ok and r.get(column) not in (None, "") else "-"


def resolution_sizes() -> str:
    """What each case of the resolution study costs before it runs (results/resolution/sizes.csv)."""
    rows = read_csv(RESULTS / "resolution" / "sizes.csv")
    out = []
    for r in rows:
        mark = "~" if r["predicted"] == "True" else ""
        out.append([r["load_N"], r["order"], g(r["h_rim_um"]), g(r["node_spacing_um"]), r["rim_nc_levels"],
                    mark + thousands(r["n_contact_nodes"]), mark + thousands(r["n_unknowns"]),
                    mark + f(float(r["estimated_peak_MB"]) / 1024, 1), "yes" if r["fits"] == "True" else "no"])
    return table(["P [N]", "p", "rim h [um]", "node spacing [um]", "levels", "contact nodes", "unknowns",
                  "est. peak [GB]", "fits in 24 GB"], out)


def amr() -> str:
    """Rim following against the static band at the same finest element (results/amr/table.csv):
    per load the band's row, then the adaptive rows with their ratios to the band (the base
    disc / a_H in brackets where it is not the band's 1.4)."""
    rows = read_csv(RESULTS / "amr" / "table.csv")
    out = []
    for load in sorted({r["load_N"] for r in rows}, key=float):
        for factor in sorted({r["rim_factor"] for r in rows if r["load_N"] == load}, key=float):
            same = [r for r in rows if r["load_N"] == load and r["rim_factor"] == factor]
            band = next((r for r in same if r["method"] == "band"), None)
            for r in sorted(same, key=lambda r: (r["method"] != "band", -float(r.get("region_factor") or 1.4))):
                method = r["method"]
                region = float(r.get("region_factor") or 1.4)
                ok = r["status"] == "ok"
                rel = band is not None and band["status"] == "ok" and ok and method == "adaptive"

                def ratio(k):
                    return f" ({float(r[k]) / float(band[k]):.2f}x)" if rel else ""

                def diff(k):
                    return f" ({100 * (float(r[k]) / float(band[k]) - 1):+.2f} %)" if rel else ""

                out.append([load, g(r["h_min_um"]), method + (f" ({region:g} a_H)" if region != 1.4 else ""),
                            r.get("adaptions") or "0",
                            (thousands(r["peak_unknowns"]) + ratio("peak_unknowns")) if ok else "-",
                            (thousands(r["cpu_s"]) + ratio("cpu_s")) if ok else "-",
                            (thousands(r["peak_MB"]) + ratio("peak_MB")) if ok else "-",
                            (f(r["As_over_A0"], 4) + diff("As_over_A0")) if ok else "-",
                            (f(r["Qs"], 4) + diff("Qs")) if ok else "-",
                            f(1e3 * float(r["ds"]), 3) if ok else "-", r["status"]])
    return table(["P [N]", "finest h [um]", "method", "adaptions", "peak unknowns", "CPU [s]", "peak [MB]",
                  "A_s/A_0", "Q_s [N]", "d_s [mm]", "status"], out)


BLOCKS = {
    "amr": amr,
    "resolution": resolution, "resolution_sizes": resolution_sizes,
    "demo": demo, "study_cost": study_cost, "study_cost_coarse": study_cost_coarse, "study": study,
    "study_coarse": study_coarse, "study_published": study_published, "study_step": study_step,
    "mesh_independence": mesh_independence,
    "coulomb_orowan": coulomb_orowan,
    "accuracy_cost": accuracy_cost, "step_bench": step_bench, "stability": stability,
    "line_search": line_search, "linear_solvers": linear_solvers, "assembly": assembly,
    "halfspace": halfspace, "virtual_experiment": virtual_experiment,
}

#: the files each block reads (for the reader of the README and the test)
SOURCES = {
    "amr": ["results/amr/table.csv"],
    "resolution": ["results/resolution/table.csv"],
    "resolution_sizes": ["results/resolution/sizes.csv"],
    "demo": ["results/demo/run.json", "results/demo/history.csv"],
    "study_cost": [f"results/sphere/{c}/run.json" for c in STUDY_CASES],
    "study_cost_coarse": [f"results/sphere_coarse/{c}/run.json" for c in STUDY_CASES],
    "study": ["results/summary.csv"],
    "study_coarse": ["results/summary_coarse.csv"],
    "study_published": ["results/summary.csv", "results/summary_coarse.csv"],
    "study_step": [f"results/{STEP_SUMMARIES[0]}", f"results/{STEP_SUMMARIES[1]}"],  # + each case's run.json
    "mesh_independence": ["results/mesh_independence/table.csv"],
    "coulomb_orowan": ["results/sphere_coulomb_orowan_coarse/comparison.csv"],
    "accuracy_cost": ["results/accuracy_cost/table.csv", "results/accuracy_cost/table_direct.csv"],
    "step_bench": ["results/bench/step.csv", "results/bench/step_before.csv"],
    "stability": ["results/stability/table.csv"],
    "line_search": ["results/stability/table_monotone.csv", "results/stability/table.csv"],
    "linear_solvers": ["results/bench/linear_solvers.csv"],
    "assembly": ["results/bench/assembly.csv"],
    "halfspace": ["results/halfspace/summary.csv"],
    "virtual_experiment": ["results/virtual_experiment/bias.csv"],
}


# ------------------------------------------------------------------------------------ driver


def render(text: str) -> tuple[str, list[str]]:
    """``text`` with every marked block re-rendered; also the names of the blocks that changed.

    An unknown block name raises ValueError.
    """
    changed = []

    def sub(m):
        name = m["name"]
        if name not in BLOCKS:
            raise ValueError(f"README block {name!r}: no renderer (known: {', '.join(BLOCKS)})")
        body = BLOCKS[name]()
        if body.endswith("|\n"):  # a blank line ends a table before the closing marker
            body += "\n"
        if body != m["body"]:
            changed.append(name)
        return m.group(1) + body + m.group(4)

    return MARKER.sub(sub, text), changed


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--check", action="store_true", help="only report the blocks that differ (exit 1)")
    ap.add_argument("--readme", default=str(ROOT / "README.md"))
    args = ap.parse_args(argv)
    path = Path(args.readme)
    text = path.read_text()
    new, changed = render(text)
    if args.check:
        if changed:
            print(f"{path}: blocks differ from results/: {', '.join(changed)} "
                  f"(run python tools/readme_tables.py)", file=sys.stderr)
            return 1
        return 0
    if changed:
        path.write_text(new)
        print(f"{path}: rewrote {', '.join(changed)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
