"""The sphere/plane shear study: 4 loads x 3 models, summary table and figures.

Sample runs:
    python drivers/sphere_study.py                      # all twelve at the certified setting (p1x1):
                                                        # results/sphere + results/summary.csv
    python drivers/sphere_study.py --loads 0.27 2.12 --models neo-hookean
    python drivers/sphere_study.py --summary-only       # rebuild table and figures from finished runs
    mpirun -n 2 python drivers/sphere_study.py          # one case per rank (needs mpi4py)
    python drivers/sphere_study.py --loads 2.12 --models linear   # beside a running study: takes
                                                        # that case over (each case is locked)
    python drivers/sphere_study.py --mesh coarse        # the scenes' own mesh (rim a_H/8), minutes:
                                                        # results/sphere_coarse, results/summary_coarse.csv
    python drivers/sphere_study.py --mesh coarse --summary-only --reading first_slip
                                                        # its runs predate the stick-zone count
    python drivers/sphere_study.py --friction coulomb-orowan --models neo-hookean
                                                        # the published appendix's law, f = 10
    mpirun -n 2 python drivers/sphere_study.py --dt 0.15 --loads 2.12 1.65 0.55 0.27
                                                        # every shear step 0.15 s: results/sphere_dt0.15

Each case is drivers/sphere_shear.py on scenes/sphere_shear_P<load>_<model>.toml (see
that driver for the boundary conditions) with the mesh setting of ``--mesh`` (default
:data:`STUDY_MESH`, p1x1: p = 1 at the published rim size; the resolution study certifies it
at the controller's steps only, by 0.01 %, and the study is moving to p1x0.5 at a fixed 0.15 s
step, README); its folder results/sphere/P<load>_<model>
holds history.csv and the per-case figures.  A case whose run.json says "ok" is not
run again.  Writes results/summary.csv (columns: load_N, model, A0, As, Qs,
As_over_A0, ds, lpar_over_lperp_s, lift, lay, dil, comp, total, global_lift; SI units,
mechanism shares as fractions of A0 at d_s, the onset of gross sliding) and the study
figures results/sphere/{A_vs_Q_all,area_ratio_vs_load,mechanisms_at_ds}.png.
``--reading`` says where the static point is read (mfemcontact.io.summary): ``zone``
(default, the resolution study's rule) where the stick zone of the shear is gone, between
two steps; ``first_slip`` on the first step with no sticking node (the only reading of
histories without the ``n_zone`` column, written by older versions).

``--mesh`` is ``coarse`` (the scenes' own mesh) or one of the resolution study's mesh settings
(drivers/resolution_study.py SETTINGS: p<order>x<node spacing over the published one>; at
0.55 and 1.65 N the published size scaled with a_H), with that study's static-point rules (runs end
0.02 mm after the stick zone is gone, steps capped at 5 um near it); a killed case resumes
from its checkpoint.  The neo-Hookean cases at 0.27 and 2.12 N are then the resolution study's
runs of that setting: a finished one in runs/resolution is copied, not run again.
``--step-travel`` adds the resolution study's step rule (every shear step V dt = 0.288 h,
e.g. 0.0375 s at 13 um; folders and summary suffixed ``_t0.288``); ``--dt S`` fixes every
shear step at S seconds at every load instead (suffix ``_dt<S>``; the neo-Hookean cases are
then drivers/time_step_study.py's runs of that step, adopted when finished; a case whose run
with the controller's steps (the study's at that setting, or the resolution study's of the
setting for the neo-Hookean case) stepped exactly so up to its static point, as every case at
0.27 N did at 0.15 s, is that run and is adopted too, :func:`adopt_controller_run`).  The controller's
steps depend on the Newton iteration counts (0.15 s at 0.27 N, 0.3 s at 2.12 N in the p1x1
study), and at 2.12 N 0.3 against 0.15 s steps move Q_s by 0.31 % (README, the study section).

``--friction coulomb-orowan`` runs the same scenes with the slip limit min(f |t_N|, sigma)
(``--friction-coefficient`` f, default 10, sigma unchanged) into
results/sphere_coulomb_orowan (summary results/summary_coulomb_orowan.csv; with ``--mesh coarse``
results/sphere_coulomb_orowan_coarse) and compares them with the finished Tresca runs of the same
mesh setting (results/sphere, results/sphere_coarse): comparison.csv (A_s/A_0, Q_s, d_s of both
laws per case and their differences) and A_vs_Q_vs_tresca.png (A(Q) of both, per load).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from sphere_shear import LOADS, MODELS, ROOT, scene_path  # noqa: E402

COARSE = "coarse"  # the scenes' own mesh (rim a_H/8)
#: the mesh setting of the study (results/sphere, results/summary.csv): the cheapest setting the
#: resolution study certified (results/resolution/certification.csv: within 1 % / 0.01 mm of the
#: extrapolated values at 0.27 and 2.12 N); another setting writes to results/sphere_<mesh>,
#: results/summary_<mesh>.csv (the coarse mesh's runs: results/sphere_coarse).  p1x1 until the
#: twelve cases at p1x0.5 with STUDY_DT = 0.15 are in (results/sphere_p1x0.5_dt0.15; p1x1 is
#: within only at the controller's steps, 0.99 % on Q_s at 2.12 N, and 1.01 % at 0.15 s)
STUDY_MESH = "p1x1"
#: the shear step of the study at a resolution-study mesh setting (s): every shear step fixed
#: at STUDY_DT at every load, 0 for the step controller's steps (the coarse mesh always takes
#: the controller's); another step's folders and summary get the suffix _dt<S>, the
#: controller's (when STUDY_DT is not 0) _controller
STUDY_DT = 0.0
MAX_DT = 0.6  # s: the longest fixed shear step --dt accepts (60 um of travel)


def case_dir(out: Path, load: float, model: str) -> Path:
    return out / f"P{load:g}_{MODELS[model]}"


def finished(folder: Path, scene) -> bool:
    """run.json says ok, for the same scene (a changed scene file runs the case again)."""
    from mfemcontact.io.checkpoint import same_scene

    p = folder / "run.json"
    if not p.exists():
        return False
    info = json.loads(p.read_text())
    return info.get("status") == "ok" and (same_scene(info.get("scene", {}), scene)
                                           or same_scene(info.get("adopted_as", {}), scene))


def mesh_overrides(load: float, mesh: str = COARSE, travel: float | None = None, dt: float = 0.0) -> dict:
    """The scene fields of the mesh setting ``mesh``: none for the scenes' own coarse mesh
    (rim a_H/8), else the resolution study's settings (resolution_study.SETTINGS: p1x1 = p = 1
    at the published rim size of the load, scaled with a_H between 0.27 and 2.12 N; p1x2 twice
    coarser, ...), with its static-point rules (the stick zone, steps capped near it) and, with
    ``travel``, its step rule (every shear step V dt = travel h, resolution_study.cases), or
    with ``dt`` (s) every shear step fixed at dt."""
    if mesh == COARSE:
        return {}
    import resolution_study as rs

    return rs.setting_case(load, mesh, travel=travel, dt=dt).overrides()


def study_scene(load: float, model: str, friction: str = "tresca", f: float | None = None, mesh: str = COARSE,
                travel: float | None = None, dt: float = 0.0):
    """The study scene of a case, with another friction law (and coefficient f) and another
    mesh setting (and step rule) if asked."""
    from mfemcontact.io.scene import load_scene

    over = dict(mesh_overrides(load, mesh, travel, dt))
    if friction != "tresca":
        over["effects.friction"] = friction
        if f is not None:
            over["effects.friction_coefficient"] = f
    return load_scene(scene_path(load, model), over or None)


#: where drivers/resolution_study.py runs its cases (a finished one of the same scene is adopted)
RESOLUTION_RUNS = ROOT / "runs" / "resolution"


def adopt_resolution_run(folder: Path, scene, load: float, mesh: str, runs: Path = RESOLUTION_RUNS,
                         travel: float | None = None, dt: float = 0.0) -> bool:
    """At a resolution-study mesh setting the neo-Hookean Tresca case of a load is that study's
    run of the setting (the same scene, same overrides): when it has finished (run.json ok,
    same scene) in ``runs``, its folder is copied to ``folder`` instead of run again.  True
    when adopted."""
    import shutil

    import resolution_study as rs

    if mesh == COARSE:
        return False
    src = runs / rs.setting_case(load, mesh, travel=travel, dt=dt).label
    if not finished(src, scene):
        return False
    shutil.copytree(src, folder, dirs_exist_ok=True)
    return True


def fixed_step_path(rows: list[dict], dt: float, dt_release: float, easy_iterations: int) -> tuple[int | None, str]:
    """Did a run of the step controller (its history ``rows``) step exactly as the fixed step
    ``dt`` would have, up to its static point?  (row, "") when so, row being the history row
    where the stick zone is gone (:func:`mfemcontact.io.summary.zone_end_row`), through which
    the two runs are the same computation; (None, why not) otherwise.

    The fixed step is the same controller with dt_initial = dt_max = dt, so the two take the
    same steps from the same state for as long as the controller never proposes a step longer
    than dt: no cut-back, every shear step dt up to the first release-capped one (dt_release,
    the same cap in both), each of those taking more than ``easy_iterations`` Newton iterations
    (an easy step would have grown the next proposal, which the release cap can hide), and
    from there to the static point every step at the cap.  Only the rows after the static point
    differ (the controller's next step is longer), and the summary reads none of them."""
    from mfemcontact.io.summary import stick_zone_point, zone_end_row

    if stick_zone_point(rows) is None:
        return None, "no release of the stick zone in its history"
    end = zone_end_row(rows)
    shear = [k for k in range(end + 1) if rows[k].get("phase") == "shear"]
    capped = False
    for k in shear:
        r = rows[k]
        if r.get("cutbacks", 0):
            return None, f"a cut-back at d = {r['d'] * 1e3:.4g} mm"
        step = r["dt"]
        if not capped and abs(step - dt) <= 1e-9 * dt:
            if r["newton_its"] <= easy_iterations and k != end:
                return None, (f"an easy step ({int(r['newton_its'])} Newton iterations) at d = "
                              f"{r['d'] * 1e3:.4g} mm: the controller's next proposal grew past {dt:g} s")
            continue
        if abs(step - dt_release) <= 1e-9 * dt_release and dt_release < dt:
            capped = True
            continue
        return None, f"a step of {step:g} s at d = {r['d'] * 1e3:.4g} mm"
    return end, ""


def adopt_controller_run(folder: Path, scene, src: Path, src_scene, dt: float) -> str:
    """With every shear step fixed at ``dt`` (``--dt``): the study's run of the same case with the
    controller's steps (``src``, finished, of ``src_scene``) is adopted when the two scenes
    differ only in the largest step (``loading.dt_max``) and the controller stepped exactly as
    the fixed step would have up to the static point (:func:`fixed_step_path`; at 0.27 N every
    shear step of the p1x1 study was 0.15 s).  Its folder is copied without the checkpoint;
    its run.json keeps the scene that ran and adds ``adopted_as`` (``scene``, which
    :func:`finished` accepts) and ``adopted_from`` (the folder, the row through which the runs
    are the same); a partial run of ``scene`` in ``folder`` is removed first.  Returns "" when
    adopted, else why not."""
    import shutil

    from mfemcontact.io.checkpoint import fingerprint_of_dict
    from mfemcontact.io.output import read_history

    if not finished(src, src_scene):
        return f"no finished run of the controller's scene in {src}"
    a, b = fingerprint_of_dict(scene.to_dict()), fingerprint_of_dict(src_scene.to_dict())
    for d in (a, b):
        d.get("loading", {}).pop("dt_max", None)
    if a != b:
        return "the scenes differ in more than the largest step"
    end, why = fixed_step_path(read_history(src / "history.csv"), dt, scene.loading.dt_release,
                               scene.solver.easy_iterations)
    if end is None:
        return why
    for old in folder.glob("*") if folder.exists() else ():  # a partial run of this scene: replaced
        if old.is_dir():
            shutil.rmtree(old)
        elif old.name != ".running.lock":
            old.unlink()
    shutil.copytree(src, folder, dirs_exist_ok=True,
                    ignore=shutil.ignore_patterns("checkpoint*", ".running.lock", "error.txt"))
    info = json.loads((src / "run.json").read_text())
    info["adopted_as"] = scene.to_dict()
    info["adopted_from"] = dict(folder=str(src.relative_to(ROOT)) if src.is_relative_to(ROOT) else str(src),
                                same_through_row=end,
                                why=f"every shear step {dt:g} s (then the release cap) up to the static point")
    (folder / "run.json").write_text(json.dumps(info, indent=1))
    return ""


def controller_sources(controller_out: Path, runs: Path, load: float, model: str, mesh: str) -> list[Path]:
    """Runs with the controller's steps that a fixed-step case may be (:func:`adopt_controller_run`):
    the study's own at this mesh setting (``controller_out``), and for the neo-Hookean case at a
    resolution-study setting that study's run of the setting (in ``runs``), the same scene."""
    import resolution_study as rs

    out = [case_dir(controller_out, load, model)]
    if mesh != COARSE and model == "neo-hookean":
        out.append(runs / rs.setting_case(load, mesh).label)
    return out


def run_cases(cases, out: Path, rank: int = 0, size: int = 1, force: bool = False,
              friction: str = "tresca", f: float | None = None, mesh: str = COARSE,
              runs: Path = RESOLUTION_RUNS, travel: float | None = None, dt: float = 0.0,
              controller_out: Path | None = None) -> None:
    """Run the cases of this rank; a finished case (run.json ok, same scene) is skipped, a
    killed one resumes from its checkpoint (``force``: every case afresh); a case that is a
    finished run of the resolution study (``runs``, :func:`adopt_resolution_run`) is copied,
    and with ``dt`` one whose run with the controller's steps (in ``controller_out``, or the
    resolution study's, :func:`controller_sources`) stepped as dt would have
    (:func:`adopt_controller_run`).
    The unfinished cases are dealt round-robin over the ranks (every rank finds the same ones
    at the start), so a restart spreads what is left evenly.  Each case is claimed first
    (:func:`mfemcontact.costs.claim`): a case another process is running, or has finished meanwhile, is skipped,
    so a second invocation beside a running study (e.g. ``--loads 2.12 --models linear``)
    takes over its last case instead of running it twice."""
    from mfemcontact.costs import claim

    todo = []
    for load, model in cases:
        scene = study_scene(load, model, friction, f, mesh, travel, dt)
        if finished(case_dir(out, load, model), scene) and not force:
            if rank == 0:
                print(f"P = {load} N {model}: done already ({case_dir(out, load, model)})")
        else:
            todo.append((load, model, scene))
    for k, (load, model, scene) in enumerate(todo):
        if k % size != rank:
            continue
        folder = case_dir(out, load, model)
        lock = claim(folder)
        if lock is None:
            print(f"[rank {rank}] P = {load} N {model}: another process is running it, skipped", flush=True)
            continue
        try:
            if not force and finished(folder, scene):
                print(f"[rank {rank}] P = {load} N {model}: finished by another process, skipped", flush=True)
                continue
            if not force and adopt_resolution_run(folder, scene, load, mesh, runs, travel, dt):
                print(f"[rank {rank}] P = {load} N {model}: the resolution study's run, copied to {folder}")
                continue
            if not force and dt and controller_out is not None:
                src_scene, why = study_scene(load, model, friction, f, mesh), ""
                for src in controller_sources(controller_out, runs, load, model, mesh):
                    why = adopt_controller_run(folder, scene, src, src_scene, dt)
                    if not why:
                        print(f"[rank {rank}] P = {load} N {model}: {src} stepped {dt:g} s up to its static "
                              f"point, copied to {folder}", flush=True)
                        break
                    print(f"[rank {rank}] P = {load} N {model}: {src} not adopted ({why})", flush=True)
                if not why:
                    continue
            run_case(load, model, scene, folder, rank, force)
        finally:
            lock.release()


def run_case(load: float, model: str, scene, folder: Path, rank: int, force: bool) -> None:
    """One case: resumed from its checkpoint (afresh with ``force`` or a checkpoint of another
    scene); a failure is recorded in ``folder/error.txt`` and does not stop the others."""
    import sphere_shear
    from mfemcontact.errors import InputError

    t0 = time.perf_counter()
    try:
        try:
            res, row = sphere_shear.run(scene, folder, progress=False, resume=not force)
        except InputError as exc:  # a checkpoint of another scene (the scene file changed)
            if "different scene" not in str(exc):
                raise
            print(f"[rank {rank}] P = {load} N {model}: its checkpoint is of another scene, "
                  "run afresh", flush=True)
            res, row = sphere_shear.run(scene, folder, progress=False)
        print(f"[rank {rank}] P = {load} N {model}: {res.status}, {len(res.history)} steps, "
              f"{res.info['n_unknowns']} unknowns, {time.perf_counter() - t0:.0f} s, "
              f"As/A0 = {row['As_over_A0']:.4f}, ds = {row['ds'] * 1e3:.3f} mm", flush=True)
    except Exception as exc:  # a failing case is recorded and does not stop the others
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "error.txt").write_text(f"{type(exc).__name__}: {exc}\n")
        print(f"[rank {rank}] P = {load} N {model}: FAILED {exc}", flush=True)


def band_check(cases, out: Path, mesh: str) -> list[dict]:
    """Did the rim stay inside the mesh setting's rim band up to the static point (where the
    stick zone is gone)?  Per finished case with surface snapshots: the smallest and largest
    reference radius of the nodes that changed contact state, over a_H, against the band
    1 -+ rim_band (:func:`mfemcontact.io.summary.rim_in_band`); written to out/band_check.csv,
    a case outside printed."""
    import resolution_study as rs
    from mfemcontact.io import summary
    from mfemcontact.io.output import read_history, write_table

    rows_out = []
    for load, model in cases:
        folder = case_dir(out, load, model)
        if not ((folder / "history.csv").exists() and (folder / "surface" / "reference.npz").exists()):
            continue
        rows = read_history(folder / "history.csv")
        lo, hi = summary.rim_path(folder / "surface", rows, summary.zone_end_row(rows))
        band = rs.setting_case(load, mesh).overrides()["discretisation.rim_band"]
        aH = study_scene(load, model, mesh=mesh).hertz_radius
        inside = summary.rim_in_band(lo, hi, aH, band)
        rows_out.append(dict(load_N=load, model=MODELS[model], rim_lo_over_aH=lo / aH, rim_hi_over_aH=hi / aH,
                             band=band, inside=inside))
        if not inside:
            print(f"P = {load:g} N {model}: the rim left the band (r/a_H {lo / aH:.3f}-{hi / aH:.3f}, band "
                  f"1 -+ {band:g}): the static point was read where the mesh is coarser")
    if rows_out:
        write_table(out / "band_check.csv", rows_out, list(rows_out[0]))
    return rows_out


def read_summary_row(history: Path, load: float, model: str, reading: str, rows=None) -> dict:
    """summary_row of one finished case (its history file, or its ``rows`` read from it) with the
    static point read by ``reading``; InputError (naming the file) for a history that cannot be
    read that way."""
    from mfemcontact.errors import InputError
    from mfemcontact.io.output import read_history
    from mfemcontact.io.summary import summary_row

    try:
        return summary_row(read_history(history) if rows is None else rows, load, model, reading=reading)
    except ValueError as exc:
        raise InputError("--reading", reading, f"{history}: {exc}; read it with --reading first_slip") from None


def write_summary(cases, out: Path, summary: Path, reading: str = "zone") -> list[dict]:
    from mfemcontact.io.output import write_table
    from mfemcontact.io.summary import SUMMARY_COLUMNS

    rows = []
    for load, model in cases:
        if reportable(case_dir(out, load, model)):
            rows.append(read_summary_row(case_dir(out, load, model) / "history.csv", load, model, reading))
    write_table(summary, rows, SUMMARY_COLUMNS)
    return rows


def reported(cases, out: Path) -> list[tuple[float, str]]:
    """The cases a summary covers: those asked for, and the other study cases (LOADS x MODELS)
    with a folder in ``out``, so that running a few cases does not drop the others' rows from
    the table; in load, then model order."""
    order = {m: k for k, m in enumerate(MODELS)}
    more = [(load, model) for load in LOADS for model in MODELS
            if (load, model) not in cases and (case_dir(out, load, model) / "history.csv").exists()]
    return sorted(set(cases) | set(more), key=lambda c: (c[0], order.get(c[1], len(order))))


def reportable(folder: Path) -> bool:
    """A case enters the summary, the band check and the figures when it has a history and its
    run.json (if any: hand-made histories have none) says ok; a running, killed or failed case
    is left out with a line saying so, since its static point may not be reached yet."""
    info = folder / "run.json"
    status = json.loads(info.read_text()).get("status") if info.exists() else "ok"
    if status != "ok":
        print(f"{folder.name}: run.json says {status!r}, left out of the summary and the figures")
    return status == "ok" and (folder / "history.csv").exists()


def study_figures(cases, out: Path, rows: list[dict], sigma: float) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from mfemcontact.io.output import read_history
    from mfemcontact.io.plots import save_figure

    paths = []
    styles = {"neo-hookean": "-", "mooney-rivlin": "--", "linear": ":"}
    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    for j, load in enumerate(sorted({c[0] for c in cases})):
        for model in MODELS:
            h = case_dir(out, load, model) / "history.csv"
            if (load, model) not in cases or not h.exists():
                continue
            hist = read_history(h)
            sh = [r for r in hist if r["phase"] == "shear"]
            A0 = [r for r in hist if r["phase"] == "normal"][-1]["A"]
            Q = np.array([0.0] + [r["Q"] for r in sh])
            A = np.array([A0] + [r["A"] for r in sh]) * 1e6
            ax.plot(Q, A, styles[model], color=f"C{j}", label=f"{load} N {MODELS[model]}")
    amax = ax.get_ylim()[1]
    a = np.linspace(0, amax, 20)
    ax.plot(sigma * a * 1e-6, a, "k-", lw=0.8, label=r"$Q = \sigma A$")
    ax.set_xlabel("Q [N]")
    ax.set_ylabel("A [mm$^2$]")
    ax.legend(fontsize=6, ncol=2)
    ax.set_title("contact area against tangential force")
    paths.append(save_figure(fig, out / "A_vs_Q_all.png"))
    fig, ax = plt.subplots(figsize=(5, 3.8))
    for model, tag in MODELS.items():
        rr = sorted([r for r in rows if r["model"] == tag], key=lambda r: r["load_N"])
        if rr:
            ax.plot([r["load_N"] for r in rr], [r["As_over_A0"] for r in rr], "o" + styles[model], label=tag)
    ax.set_xlabel("P [N]")
    ax.set_ylabel("$A_s/A_0$")
    ax.legend()
    ax.set_title("area reduction at the onset of sliding")
    paths.append(save_figure(fig, out / "area_ratio_vs_load.png"))
    if rows:
        fig, ax = plt.subplots(figsize=(8, 3.8))
        labels = [f"{r['load_N']:g} N\n{r['model'][:6]}" for r in rows]
        x = np.arange(len(rows))
        bottom_pos = np.zeros(len(rows))
        bottom_neg = np.zeros(len(rows))
        for key, name, col in (("lift", "lifting", "C0"), ("lay", "laying", "C2"),
                               ("dil", "dilation", "C1"), ("comp", "compression", "C4")):
            v = np.array([r[key] for r in rows])
            base = np.where(v >= 0, bottom_pos, bottom_neg)
            ax.bar(x, v, bottom=base, color=col, label=name)
            bottom_pos += np.maximum(v, 0)
            bottom_neg += np.minimum(v, 0)
        ax.plot(x, [r["total"] for r in rows], "k_", ms=18, mew=2, label="total")
        ax.set_xticks(x, labels, fontsize=7)
        ax.axhline(0, color="0.5", lw=0.6)
        ax.set_ylabel("contribution at $d_s$ / $A_0$")
        ax.legend(fontsize=7, ncol=5)
        paths.append(save_figure(fig, out / "mechanisms_at_ds.png"))
    return paths


def compare_laws(cases, out: Path, tresca: Path, f: float,
                 reading: str = "zone") -> tuple[list[dict], list[Path]]:
    """Per case finished under both laws: A_s/A_0, Q_s, d_s of the Tresca runs (``tresca``) and
    of the runs in ``out`` (both static points read by ``reading``), with their differences
    (out/comparison.csv), and A(Q) of both per load (out/A_vs_Q_vs_tresca.png)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from mfemcontact.io.output import read_history, write_table
    from mfemcontact.io.plots import save_figure
    from mfemcontact.io.summary import reference_row

    rows, curves = [], {}
    for load, model in cases:
        ht, hc = case_dir(tresca, load, model) / "history.csv", case_dir(out, load, model) / "history.csv"
        if not (ht.exists() and hc.exists()):
            continue
        t, c = read_history(ht), read_history(hc)
        st, sc = read_summary_row(ht, load, model, reading, t), read_summary_row(hc, load, model, reading, c)
        rows.append(dict(load_N=load, model=st["model"], f=f,
                         As_over_A0_tresca=st["As_over_A0"], As_over_A0_co=sc["As_over_A0"],
                         Qs_tresca=st["Qs"], Qs_co=sc["Qs"], ds_tresca=st["ds"], ds_co=sc["ds"],
                         dAs_over_A0=sc["As_over_A0"] - st["As_over_A0"], dQs_rel=sc["Qs"] / st["Qs"] - 1,
                         dds=sc["ds"] - st["ds"]))
        curves[(load, model)] = (t, c)
    write_table(out / "comparison.csv", rows, ["load_N", "model", "f", "As_over_A0_tresca", "As_over_A0_co",
                                               "Qs_tresca", "Qs_co", "ds_tresca", "ds_co", "dAs_over_A0",
                                               "dQs_rel", "dds"])
    paths = [out / "comparison.csv"]
    if curves:
        fig, ax = plt.subplots(figsize=(6.4, 4.6))
        for j, ((load, model), (t, c)) in enumerate(sorted(curves.items())):
            for hist, ls, law in ((t, "-", "Tresca"), (c, "--", f"Coulomb-Orowan f = {f:g}")):
                sh = [r for r in hist if r["phase"] == "shear"]
                A0 = reference_row(hist)["A"]
                ax.plot([0.0] + [r["Q"] for r in sh], np.array([A0] + [r["A"] for r in sh]) * 1e6, ls,
                        color=f"C{j}", label=f"{load:g} N {MODELS[model]}, {law}")
        ax.set_xlabel("Q [N]")
        ax.set_ylabel("A [mm$^2$]")
        ax.legend(fontsize=6)
        ax.set_title("contact area against tangential force: the two friction laws")
        paths.append(save_figure(fig, out / "A_vs_Q_vs_tresca.png"))
    return rows, paths


def step_suffix(mesh: str, travel: float | None, dt: float) -> tuple[str, str]:
    """(folder suffix, description) of a shear-step rule: V dt = travel h (``_t<travel>``), every
    step ``dt`` s, or the controller's steps (dt 0); the study's own rule (:data:`STUDY_DT`, the
    controller's on the coarse mesh) has no suffix."""
    if travel is not None:
        return f"_t{travel:.3g}", f", every shear step V dt = {travel:.3g} h"
    own = 0.0 if mesh == COARSE else STUDY_DT
    words = f", every shear step {dt:g} s" if dt else ", the step controller's shear steps"
    if dt == own:
        return "", words
    return (f"_dt{dt:g}" if dt else "_controller"), words


def main(argv=None) -> int:
    import resolution_study as rs

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--loads", type=float, nargs="+", default=list(LOADS))
    ap.add_argument("--models", nargs="+", default=list(MODELS), choices=sorted(MODELS))
    ap.add_argument("--friction", default="tresca", choices=("tresca", "coulomb-orowan"),
                    help="friction law of every case (default tresca, the study's)")
    ap.add_argument("--friction-coefficient", type=float, default=10.0,
                    help="f of coulomb-orowan (default 10, the published appendix's)")
    ap.add_argument("--out", help="case folders (default results/sphere, results/sphere_<law> for another law)")
    ap.add_argument("--summary", help="summary table (default results/summary.csv, results/summary_<law>.csv)")
    ap.add_argument("--summary-only", action="store_true")
    ap.add_argument("--reading", default="zone", choices=("zone", "first_slip"),
                    help="static point: where the stick zone is gone (the study rule, needs histories "
                         "with n_zone) or the first step with no sticking node")
    ap.add_argument("--force", action="store_true", help="re-run finished cases")
    ap.add_argument("--step-travel", type=float, nargs="?", const=rs.STEP_TRAVEL, default=None, metavar="C",
                    help="with a resolution-study --mesh: every shear step at V dt = C h (without C the "
                         f"study rule, {rs.STEP_TRAVEL:.4g}); folders and summary get the suffix _t<C>")
    ap.add_argument("--dt", type=float, default=None, metavar="S",
                    help="with a resolution-study --mesh: every shear step fixed at S seconds at every load "
                         f"(dt_initial = dt_max = S, near the release min({rs.DT_RELEASE:g} s, S)); 0: the step "
                         f"controller's steps; default {STUDY_DT:g} (the study's; the coarse mesh: 0); another "
                         "step's folders and summary get the suffix _dt<S> (the controller's _controller)")
    ap.add_argument("--mesh", default=STUDY_MESH, choices=[COARSE] + sorted(rs.SETTINGS),
                    help=f"mesh setting: the scenes' own (coarse, rim a_H/8) or one of the resolution "
                         f"study's (p<order>x<node spacing / published>, e.g. p1x1: p = 1 at the "
                         f"published rim size); default {STUDY_MESH} (the study's); another setting's "
                         f"folders and summary get the suffix _<mesh>")
    args = ap.parse_args(argv)
    if args.step_travel is not None and (args.mesh == COARSE or not 0.0 < args.step_travel <= rs.MAX_TRAVEL):
        print(f"error: --step-travel: V dt / h in (0, {rs.MAX_TRAVEL:g}] with a resolution-study --mesh (given "
              f"{args.step_travel:g}, --mesh {args.mesh})", file=sys.stderr)
        return 2
    if args.dt and (args.mesh == COARSE or args.step_travel is not None or not 0.0 < args.dt <= MAX_DT):
        print(f"error: --dt: a fixed shear step in (0, {MAX_DT:g}] s with a resolution-study --mesh and without "
              f"--step-travel, or 0 (given {args.dt:g}, --mesh {args.mesh})", file=sys.stderr)
        return 2
    if args.dt is None:
        args.dt = 0.0 if args.mesh == COARSE or args.step_travel is not None else STUDY_DT
    cases = [(load, model) for load in args.loads for model in args.models]
    tag = "" if args.friction == "tresca" else "_" + args.friction.replace("-", "_")
    stag, steps = step_suffix(args.mesh, args.step_travel, args.dt)
    meshtag = "" if args.mesh == STUDY_MESH else f"_{args.mesh}"
    mtag = meshtag + stag
    controller = tag + meshtag + step_suffix(args.mesh, None, 0.0)[0]  # the controller's runs (--dt adopts)
    tag += mtag
    args.out = args.out or str(ROOT / "results" / f"sphere{tag}")
    args.summary = args.summary or str(ROOT / "results" / f"summary{tag}.csv")
    f = args.friction_coefficient if args.friction != "tresca" else None
    from mfemcontact.errors import InputError

    try:
        if f is not None:
            study_scene(*cases[0], args.friction, f, args.mesh, args.step_travel, args.dt)  # validates f
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"cases: {len(cases)}; friction = {args.friction}" + (f" (f = {f:g})" if f is not None else "")
          + f"; mesh = {args.mesh}{steps}; out = {args.out}; summary = {args.summary}")
    out = Path(args.out)
    rank, size, comm = 0, 1, None
    try:
        from mpi4py import MPI

        comm = MPI.COMM_WORLD
        rank, size = comm.Get_rank(), comm.Get_size()
    except ImportError:
        pass
    if not args.summary_only:
        run_cases(cases, out, rank, size, args.force, args.friction, f, args.mesh, travel=args.step_travel,
                  dt=args.dt, controller_out=ROOT / "results" / f"sphere{controller}")
    if comm is not None:  # a rank done early sleeps (MPI's blocking barrier spins on a core)
        from mfemcontact.sweep import wait_for_all

        wait_for_all(comm)
    if rank == 0:
        try:
            rows = write_summary(reported(cases, out), out, Path(args.summary), args.reading)
            comp, paths = ([], []) if f is None else compare_laws(cases, out, ROOT / "results" / f"sphere{mtag}", f,
                                                                  args.reading)
        except InputError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        key = {name: model for model, name in MODELS.items()}  # summary rows name the model by MODELS' value
        done = [(r["load_N"], key[r["model"]]) for r in rows]
        if args.mesh != COARSE:
            band_check(done, out, args.mesh)
        figs = study_figures(done, out, rows, 0.41e6)
        print(f"{len(rows)} rows -> {args.summary} (static point: {args.reading}); "
              f"figures: {', '.join(str(p) for p in figs)}")
        if f is not None:
            for r in comp:
                print(f"P = {r['load_N']:g} N {r['model']}: A_s/A_0 {r['As_over_A0_tresca']:.4f} (Tresca) -> "
                      f"{r['As_over_A0_co']:.4f}, Q_s {r['Qs_tresca']:.4f} -> {r['Qs_co']:.4f} N, "
                      f"d_s {1e3 * r['ds_tresca']:.4f} -> {1e3 * r['ds_co']:.4f} mm")
            print("comparison: " + ", ".join(str(p) for p in paths))
    return 0


if __name__ == "__main__":
    sys.exit(main())
