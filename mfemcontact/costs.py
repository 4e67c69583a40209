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

ROOT = Path(__file__).resolve().parents[1]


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
    for k, v in (overrides or {}).items():
        cmd += ["--set", f"{k}={v}"]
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
        from .output import read_history

        rows = read_history(hist)
        rec["newton_its"] = int(sum(r["newton_its"] for r in rows))
        rec["cutbacks"] = int(sum(r["cutbacks"] for r in rows))  # per row: cut-backs before that step
    cost_file.write_text(json.dumps(rec, indent=1))
    if log:
        print(f"  {out.name}: {rec['status']}, {rec.get('n_unknowns')} unknowns, {rec.get('n_steps')} steps, "
              f"{wall:.0f} s, {rec['peak_MB']:.0f} MB", flush=True)
    return rec
