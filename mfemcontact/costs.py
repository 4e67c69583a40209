"""What a run costs: wall time, peak memory, unknowns, steps, Newton iterations.

Each case runs in its own process (``python drivers/sphere_shear.py --scene ...
--set ...``) so that its peak resident memory can be read from the operating
system (``os.wait4`` rusage of that child alone).  Finished cases (run.json
status "ok" plus a ``cost.json``) are not run again.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

from .io.toml_text import _toml_value

ROOT = Path(__file__).resolve().parents[1]


def claim(folder: Path):
    """A lock on a case folder (``folder/.running.lock``, :mod:`filelock`) while this process
    runs the case, or None if another process holds it.  The lock goes with its process, also
    a killed one, so several invocations on one study (another mpirun, a single case started
    beside it) never run a case twice and a stale lock never blocks."""
    from filelock import FileLock, Timeout

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    lock = FileLock(folder / ".running.lock")
    try:
        lock.acquire(timeout=0)
    except Timeout:
        return None
    return lock


def run_case(scene: Path, out: Path, overrides: dict | None = None, force: bool = False,
             log: bool = True, resume: bool = False) -> dict:
    """Run one shear case in a child process; returns its cost record (also ``out/cost.json``).

    ``resume``: a run stopped before the end continues from its checkpoint (``--resume``);
    wall and CPU time then add those of the earlier attempt recorded in cost.json (a run
    whose parent was killed too left none: then they are the last part's only)."""
    out = Path(out)
    cost_file = out / "cost.json"
    if cost_file.exists() and not force:
        rec = json.loads(cost_file.read_text())
        if rec.get("status") == "ok":
            return rec
    out.mkdir(parents=True, exist_ok=True)
    prior = {}
    if resume and (out / "checkpoint.npz").exists() and cost_file.exists():
        prior = json.loads(cost_file.read_text())
    cmd = [sys.executable, str(ROOT / "drivers" / "sphere_shear.py"), "--scene", str(scene), "--out", str(out),
           "--no-progress"] + (["--resume"] if resume else [])
    for k, v in (overrides or {}).items():  # TOML literals: true, 1e-05, "text", [0, 1]
        cmd += ["--set", f"{k}={v if isinstance(v, str) else _toml_value(v)}"]
    t0 = time.perf_counter()
    with open(out / "stdout.log", "w") as fh:
        p = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT)
        _, status, ru = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t0
    code = os.waitstatus_to_exitcode(status)
    rec = dict(command=" ".join(cmd), exit_code=code, wall_s=wall + prior.get("wall_s", 0.0),
               peak_MB=max(ru.ru_maxrss / 1024.0, prior.get("peak_MB", 0.0)),
               cpu_s=ru.ru_utime + ru.ru_stime + prior.get("cpu_s", 0.0))
    run_json = out / "run.json"
    if run_json.exists():
        info = json.loads(run_json.read_text())
        rec.update(status=info.get("status"), n_unknowns=info.get("n_unknowns"),
                   n_steps=info.get("n_steps"), run_wall_s=info.get("wall_time"))
    else:
        rec["status"] = f"failed (exit {code})"
    hist = out / "history.csv"
    if hist.exists():
        from .io.output import read_history

        rows = read_history(hist)
        rec["newton_its"] = int(sum(r["newton_its"] for r in rows))
        rec["cutbacks"] = int(sum(r["cutbacks"] for r in rows))  # per row: cut-backs before that step
    cost_file.write_text(json.dumps(rec, indent=1))
    if log:
        print(f"  {out.name}: {rec['status']}, {rec.get('n_unknowns')} unknowns, {rec.get('n_steps')} steps, "
              f"{wall:.0f} s, {rec['peak_MB']:.0f} MB", flush=True)
    return rec


# -- memory estimate before a run -----------------------------------------------------------

# Peak resident memory of a contact run, fitted to the step benchmark (bench/step.py,
# results/bench/step.csv, 2.12 N scene, condensed path with single-precision factors,
# numpy.polyfit of log(peak - BASE) on log n): MB = BASE + C n^EXP per mesh family, since
# the fill of the factors depends on the mesh's shape:
# - "ball": hanging-node levels in a ball around the summit (p = 1, 44k-417k unknowns);
# - "layer": levels confined to a surface layer (``discretisation.rim_depth_layers`` > 0,
#   the resolution study's meshes; p = 1, 49k-152k unknowns of the benchmark and the 583k of
#   the 6.5 um resolution run, 7.0 GB): the factors of a thin refined layer fill like a
#   two-dimensional problem's, about 12 kB per unknown from 150k on (24 GB: about 1.6M).
# The direct path (1.6-2.0 x the growing part at 44k-115k) and p >= 2 (denser rows, more
# fill) are scaled.
MEMORY_BASE_MB = 380.0
MEMORY_FIT = {"ball": (1.66e-3, 1.195), "layer": (1.84e-3, 1.137)}  # (C [MB], EXP)
MEMORY_FACTOR = {"condensed": 1.0, "direct": 2.0, "auto": 2.0, "krylov": 1.0}
# p >= 2 per family: the ball's p = 2 runs of the accuracy-cost study (36-89k unknowns) lie
# within 5 % of 1.6 x; the layer's p = 2 runs of the resolution study (100k, 122k) need 2.85 x
MEMORY_ORDER_FACTOR = {"ball": {1: 1.0, 2: 1.6, 3: 2.2}, "layer": {1: 1.0, 2: 2.85, 3: 4.0}}


def mesh_family(scene) -> str:
    """The memory fit a scene's mesh belongs to: "layer" (refinement confined to a surface
    layer, ``discretisation.rim_depth_layers`` > 0) or "ball"."""
    return "layer" if getattr(scene.discretisation, "rim_depth_layers", 0) > 0 else "ball"


def estimate_peak_mb(n_unknowns: int, order: int = 1, solver: str = "condensed", mesh: str = "ball") -> float:
    """Estimated peak memory (MB) of a contact run with n unknowns on a mesh of family ``mesh``
    ("ball" or "layer", :func:`mesh_family`); a fit, +-35 %."""
    if mesh not in MEMORY_FIT:
        raise ValueError(f"mesh = {mesh!r}: one of {sorted(MEMORY_FIT)}")
    coeff, exponent = MEMORY_FIT[mesh]
    grow = coeff * float(n_unknowns) ** exponent
    by_order = MEMORY_ORDER_FACTOR[mesh]
    return MEMORY_BASE_MB + grow * MEMORY_FACTOR.get(solver, 2.0) * by_order.get(order, max(by_order.values()))


def available_mb() -> float:
    """Memory available to a new allocation now (MemAvailable of /proc/meminfo), MB; inf if unknown."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("inf")


def memory_check(scene, prob, margin: float = 0.9) -> dict:
    """Size of the built problem and its memory estimate; refuses a run that will not fit.

    Returns ``rim_element_um`` (the smallest contact-surface element edge, um), the
    candidate contact nodes, the unknowns, ``estimated_peak_MB`` and ``available_MB``.
    Raises InputError (naming the mesh inputs) when the estimate exceeds ``margin`` times
    the available memory, before anything is solved.
    """
    import numpy as np

    from .errors import InputError

    d = scene.discretisation
    A0 = prob.A0[prob.A0 > 0]
    # a nodal tributary area is about (edge / p)^2 on a regular face: edge ~ p sqrt(A)
    rim_um = float(d.order * np.sqrt(A0.min()) * 1e6) if A0.size else float("nan")
    est = estimate_peak_mb(prob.size, d.order, scene.solver.linear_solver, mesh_family(scene))
    avail = available_mb()
    info = dict(rim_element_um=rim_um, n_contact_nodes=int(prob.n_c), n_unknowns=int(prob.size),
                estimated_peak_MB=est, available_MB=avail)
    if est > margin * avail:
        raise InputError("discretisation.rim_element_size", d.rim_element_size,
                         f"the mesh has {prob.size} unknowns ({prob.n_c} contact nodes, rim elements "
                         f"{rim_um:.0f} um); its estimated peak memory {est / 1024:.1f} GB exceeds "
                         f"{margin:.0%} of the {avail / 1024:.1f} GB available: coarsen the rim "
                         f"(rim_element_size, rim_nc_levels) or the order")
    return info
