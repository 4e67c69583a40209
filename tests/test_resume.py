"""Runs that survive a kill: checkpoint on converged steps, ``run --resume``.

A tiny shear scene (the demo scene on a 3 mm / 0.4 mm mesh, 0.8 mm of travel: 4 normal and
8 shear steps) is run uninterrupted once; a second run is killed with SIGKILL after a few
shear rows and resumed; the resumed history must equal the uninterrupted one to 1e-10 (of
each column's magnitude; wall_time and the linear-cost columns excluded).  The subprocesses run with one numba/MKL
thread each, the same for the reference and the killed run.
"""

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pytest

from conftest import assert_same_history, demo_scene_toml
from mfemcontact.io import checkpoint
from mfemcontact.errors import InputError
from mfemcontact.io.output import read_history
from mfemcontact.runner import run_contact
from mfemcontact.io.scene import load_scene

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, NUMBA_NUM_THREADS="1", MKL_NUM_THREADS="1", OMP_NUM_THREADS="1",
           MPLBACKEND="Agg")

# scenes/demo_shear.toml with a coarser rim and a shorter travel; exact linear solves, so that
# a resumed run repeats the uninterrupted one to round-off (with inexact Newton, the default,
# the iterates depend on which factorisation the kept-factor solver holds, and a resumed run
# starts with a fresh one: test_inexact_newton_resume_agrees_to_the_newton_tolerance)
TINY = {"scene.description": "demo_shear on a tiny mesh: checkpoint / resume tests",
        "loading.shear_distance": 0.8e-3, "discretisation.rim_element_size": 0.4e-3,
        "solver.newton_forcing": 0.0}


def _run_cmd(scene: Path, out: Path, *extra) -> list[str]:
    return [sys.executable, "-m", "mfemcontact", "run", str(scene), "--out", str(out), *extra]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    folder = tmp_path_factory.mktemp("resume")
    scene = folder / "tiny.toml"
    scene.write_text(demo_scene_toml("resume_tiny", TINY))
    ref = folder / "reference"
    proc = subprocess.run(_run_cmd(scene, ref), capture_output=True, text=True, env=ENV)
    assert proc.returncode == 0, proc.stderr[-2000:]
    rows = read_history(ref / "history.csv")
    assert sum(r["phase"] == "shear" for r in rows) >= 6  # room to kill after 4 shear rows
    return scene, ref


def test_sigkill_then_resume_equals_uninterrupted_run(tiny, tmp_path):
    scene, ref = tiny
    out = tmp_path / "killed"
    hist = out / "history.csv"
    proc = subprocess.Popen(_run_cmd(scene, out), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, env=ENV)
    try:
        while not (hist.exists() and hist.read_text().count(",shear,") >= 4):
            assert proc.poll() is None, "the run ended before it could be killed"
            time.sleep(0.01)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    n_killed = len(read_history(hist))
    n_total = len(read_history(ref / "history.csv"))
    assert n_killed < n_total
    ck = checkpoint.read(out / checkpoint.FILENAME)
    assert ck["n_rows"] in (n_killed - 1, n_killed)  # history first, then the checkpoint

    r = subprocess.run(_run_cmd(scene, out, "--resume"), capture_output=True, text=True,
                       env=ENV)
    assert r.returncode == 0, r.stderr[-2000:]
    info = json.loads((out / "run.json").read_text())
    assert info["status"] == "ok" and info["resumed_at_step"] == ck["n_rows"]
    assert info["n_steps"] == n_total
    assert_same_history(ref / "history.csv", hist)
    # every step's surface snapshot exists once the run is complete
    assert sorted(p.name for p in (out / "surface").glob("step_*.npz")) == \
        [f"step_{k:04d}.npz" for k in range(1, n_total + 1)]


def test_kill_between_history_row_and_checkpoint(tiny, tmp_path):
    """An interruption right after a history row (before its checkpoint): the resume drops
    the extra row and recomputes it."""
    scene_path, ref = tiny
    scene = load_scene(scene_path)
    out = tmp_path / "between"

    class Killed(Exception):
        pass

    def on_step(prob, ev, row):  # called after the row is written, before the checkpoint
        if row["phase"] == "shear" and row["t"] >= 2.0:
            raise Killed

    with pytest.raises(Killed):
        run_contact(scene, out, progress=False, on_step=on_step)
    rows = read_history(out / "history.csv")
    ck = checkpoint.read(out / checkpoint.FILENAME)
    assert ck["n_rows"] == len(rows) - 1
    with open(out / "history.csv", "a") as fh:  # and a partial line, as if killed mid-write
        fh.write("3.25,0.000325,0.85")
    res = run_contact(scene, out, resume=True, progress=False)
    assert res.status == "ok" and res.info["resumed_at_step"] == len(rows) - 1
    assert len(res.history) == len(read_history(ref / "history.csv"))
    # in-process threads may differ from the subprocess reference: round-off only
    assert_same_history(ref / "history.csv", out / "history.csv", rtol=1e-10)


def test_resume_refuses_a_changed_scene(tiny, tmp_path, capsys):
    scene_path, ref = tiny
    out = tmp_path / "copy"
    shutil.copytree(ref, out)
    before = (out / "history.csv").read_text()
    changed = load_scene(scene_path).with_overrides({"effects.shear_strength": 0.42e6})
    with pytest.raises(InputError, match="different scene.*shear_strength"):
        run_contact(changed, out, resume=True, progress=False)
    from mfemcontact import cli

    rc = cli.main(["run", str(scene_path), "--out", str(out), "--resume",
                   "--set", "loading.normal_load=0.3"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "error: --resume" in err and "loading.normal_load = 0.3" in err
    assert (out / "history.csv").read_text() == before  # nothing touched
    # output settings do not change the history: a resume with them changed is accepted
    same = load_scene(scene_path).with_overrides({"output.every": 2})
    assert checkpoint.scene_hash(same) == checkpoint.scene_hash(load_scene(scene_path))


def test_resume_without_checkpoint_starts_fresh(tiny, tmp_path):
    scene_path, ref = tiny
    normal_only = load_scene(scene_path).with_overrides({"loading.shear_distance": 0.0})
    out = tmp_path / "fresh"
    res = run_contact(normal_only, out, resume=True, progress=False)
    info = json.loads((out / "run.json").read_text())
    assert res.status == "ok" and info["status"] == "ok" and "resumed_at_step" not in info
    # the same steps and numbers as the normal loading of the reference run
    ref_rows = read_history(ref / "history.csv")
    n_normal = sum(r["phase"] == "normal" for r in ref_rows)
    assert n_normal >= 2 and all(r["phase"] == "normal" for r in ref_rows[:n_normal])
    assert info["checkpoints"] == info["n_steps"] == n_normal
    normal = tmp_path / "normal.csv"
    with open(ref / "history.csv") as fh:
        normal.write_text("".join(fh.readlines()[:1 + n_normal]))
    assert_same_history(normal, out / "history.csv")


def test_resume_of_a_finished_run_keeps_its_history(tiny, tmp_path):
    """The checkpoint of a finished run is kept: resuming it only rewrites run.json."""
    scene_path, ref = tiny
    out = tmp_path / "done"
    shutil.copytree(ref, out)
    res = run_contact(load_scene(scene_path), out, resume=True, progress=False)
    n = len(read_history(ref / "history.csv"))
    assert res.status == "ok" and res.info["resumed_at_step"] == n and len(res.history) == n
    assert (out / "history.csv").read_text() == (ref / "history.csv").read_text()
    assert res.static_u is not None  # the static point is restored with the checkpoint
    # (the rows of a resumed run are read back from history.csv: 12 digits)
    assert json.loads((out / "run.json").read_text())["static_point"] == pytest.approx(
        json.loads((ref / "run.json").read_text())["static_point"], rel=1e-10, nan_ok=True)


def test_where_a_run_ends_is_no_difference_for_resume(tiny, tmp_path, capsys):
    """loading.stop_after_gross_sliding only ends a run: a run told to stop sooner is the
    reference's prefix (all rows but its last, clipped to the end, to 1e-10), and the finished
    reference resumed with the sooner end is accepted and stops at once."""
    scene_path, ref = tiny
    rows = read_history(ref / "history.csv")
    d_gross = next(r["d"] for r in rows if r["phase"] == "shear" and r["n_stick"] == 0)
    assert rows[-1]["d"] >= d_gross + 0.1e-3 * (1 - 1e-9)  # the reference ended on the stop rule
    short = load_scene(scene_path).with_overrides({"loading.stop_after_gross_sliding": 0.04e-3})
    out = tmp_path / "short"
    res = run_contact(short, out, progress=False)
    k = len(res.history)
    assert res.status == "ok" and 4 < k <= len(rows)
    assert res.history[-1]["d"] == pytest.approx(d_gross + 0.04e-3, rel=1e-9)
    with open(ref / "history.csv") as fa, open(out / "history.csv") as fb:
        (tmp_path / "a.csv").write_text("".join(fa.readlines()[:k]))
        (tmp_path / "b.csv").write_text("".join(fb.readlines()[:k]))
    assert_same_history(tmp_path / "a.csv", tmp_path / "b.csv")
    done = tmp_path / "done"
    shutil.copytree(ref, done)
    capsys.readouterr()
    res = run_contact(short, done, resume=True, progress=False)
    printed = capsys.readouterr().out
    assert "ends elsewhere now" in printed and "loading.stop_after_gross_sliding = 4e-05" in printed
    assert res.status == "ok" and len(res.history) == len(rows)
    assert (done / "history.csv").read_text() == (ref / "history.csv").read_text()


def test_same_scene_fills_keys_added_since_the_run_with_their_defaults():
    """A finished run's run.json scene lacks keys added later: they take today's defaults;
    a changed value is a different scene."""
    scene = load_scene(ROOT / "scenes" / "demo_shear.toml")
    d = scene.to_dict()
    del d["discretisation"]["rim_band"], d["solver"]["watchdog"]  # as written before they existed
    assert checkpoint.same_scene(d, scene)
    d["material"]["nu"] = 0.499
    assert not checkpoint.same_scene(d, scene)
    assert not checkpoint.same_scene({"material": {"nu": 0.7}}, scene)  # invalid: not the same


def test_a_field_added_since_the_checkpoint_is_accepted_at_its_default(tiny, capsys):
    """A checkpoint written before a field existed (its scene JSON lacks the field) resumes
    when the scene has the field at its default, and is refused when it does not."""
    scene_path, _ = tiny
    scene = load_scene(scene_path)
    written = checkpoint.scene_fingerprint(scene)
    written["loading"].pop("static_stick_fraction")
    ck = {"scene_hash": "written by an older version", "scene": json.dumps(written)}
    checkpoint.check_scene(ck, scene, Path("ck.npz"))
    assert "loading.static_stick_fraction" in capsys.readouterr().out
    with pytest.raises(InputError, match="static_stick_fraction"):
        checkpoint.check_scene(ck, scene.with_overrides({"loading.static_stick_fraction": 0.01}),
                               Path("ck.npz"))
    with pytest.raises(InputError, match="shear_strength"):  # and other differences still count
        checkpoint.check_scene(ck, scene.with_overrides({"effects.shear_strength": 0.42e6}), Path("ck.npz"))


def test_inexact_newton_resume_agrees_to_the_newton_tolerance(tmp_path):
    """With inexact Newton (the default) a killed and resumed run has the uninterrupted run's
    history to the Newton tolerance (rtol 1e-9 on the residual: 1e-7 on the columns); an
    iteration count may differ by one (the resumed run starts with fresh factors)."""
    p = tmp_path / "inexact.toml"
    p.write_text(demo_scene_toml("resume_inexact", {k: v for k, v in TINY.items() if k != "solver.newton_forcing"}))
    scene = load_scene(p)
    assert scene.solver.newton_forcing > 0
    ref = run_contact(scene, tmp_path / "ref", progress=False)

    class Killed(Exception):
        pass

    def on_step(prob, ev, row):
        if row["phase"] == "shear" and row["d"] >= 0.3e-3:
            raise Killed

    with pytest.raises(Killed):
        run_contact(scene, tmp_path / "killed", progress=False, on_step=on_step)
    res = run_contact(scene, tmp_path / "killed", resume=True, progress=False)
    assert res.status == ref.status == "ok"
    its = [abs(a["newton_its"] - b["newton_its"]) for a, b in zip(ref.history, res.history)]
    assert max(its) <= 1
    assert_same_history(tmp_path / "ref" / "history.csv", tmp_path / "killed" / "history.csv", rtol=1e-7,
                        ignore=("newton_its",))


def test_the_gross_sliding_rule_may_change_only_before_gross_sliding(capsys):
    """loading.gross_sliding decides where gross sliding is found: a checkpoint that has not
    found it yet resumes under the other rule (reported); one that has is refused."""
    scene = load_scene(ROOT / "scenes" / "demo_shear.toml")
    ck = dict(scene_hash=checkpoint.scene_hash(scene),
              scene=json.dumps(checkpoint.scene_fingerprint(scene), sort_keys=True), d_gross=None)
    other = scene.with_overrides({"loading.gross_sliding": "stick_zone"})
    checkpoint.check_scene(ck, other, Path("ck.npz"))
    assert "loading.gross_sliding = 'stick_zone'" in capsys.readouterr().out
    with pytest.raises(InputError, match="different scene"):
        checkpoint.check_scene(dict(ck, d_gross=0.4e-3), other, Path("ck.npz"))
    with pytest.raises(InputError, match="different scene"):  # any other field stays refused
        checkpoint.check_scene(ck, scene.with_overrides({"material.nu": 0.45}), Path("ck.npz"))


def test_a_run_that_stops_on_a_failed_step_leaves_it_for_diagnosis(tiny, tmp_path, monkeypatch, capsys):
    """A linear solve that fails in the shear from t = 2 s on (every attempt and every cut-back,
    down to dt_min): the run stops, failed_step.npz beside the checkpoint holds the step (it
    starts at the checkpoint's time) and each attempt's iterate, rho_T scale and matrix, and
    tools/soft_mode.py --failed linearises there; resumed without the fault the run ends ok
    and the stale file is gone."""
    import mfemcontact.runner as runner
    from conftest import script_module
    from mfemcontact.errors import LinearSolverError

    scene_path, ref = tiny
    scene = load_scene(scene_path)
    real = runner.linear_solver

    class Faulty:
        def __init__(self, solve, prob):
            self.solve, self.prob = solve, prob

        def __getattr__(self, name):
            return getattr(self.solve, name)

        def __call__(self, K, r):
            step = self.prob.step
            if step.frictional and step.plate[0] >= 2.0 * scene.loading.shear_velocity:
                raise LinearSolverError("FGMRES did not converge (injected)")
            return self.solve(K, r)

    monkeypatch.setattr(runner, "linear_solver", lambda sc, prob=None: Faulty(real(sc, prob), prob))
    out = tmp_path / "failing"
    res = run_contact(scene, out, progress=False)
    assert res.status.startswith("failed") and "injected" in res.status
    f = checkpoint.read(out / checkpoint.FAILED_STEP)
    ck = checkpoint.read(out / checkpoint.FILENAME)
    assert f["t"] - f["dt"] == pytest.approx(float(ck["t"]), abs=1e-12) and f["dt"] < scene.loading.dt_min * 2
    n = int(f["attempts"])
    assert n >= 3 and [bool(f[f"area_tangent_{k}"]) for k in range(n)][-2] is False  # the modified matrix
    assert bool(f[f"lagged_area_{n - 1}"]) and not bool(f["lagged_area_0"])  # lagged areas, the last resort
    assert all(f[f"x_{k}"].shape == ck["x"].shape and "injected" in str(f[f"reason_{k}"]) for k in range(n))
    assert json.loads((out / "run.json").read_text())["failed_step"] == checkpoint.FAILED_STEP
    tool = script_module("tools/soft_mode.py")
    assert tool.main([str(scene_path), str(out), "--failed", "--iterations", "5"]) == 0
    printed = capsys.readouterr().out
    assert "the failed step's attempt 0" in printed and "injected" in printed and "smallest |eigenvalue|" in printed
    assert "smallest element-centre J" in printed and "Newton step from a double LU" in printed
    assert tool.main([str(scene_path), str(out), "--failed", str(n)]) == 2  # no such attempt: one error line
    monkeypatch.setattr(runner, "linear_solver", real)
    res = run_contact(scene, out, resume=True, progress=False)
    assert res.status == "ok" and not (out / checkpoint.FAILED_STEP).exists()
    assert tool.main([str(scene_path), str(out), "--failed"]) == 2


def test_newton_trace_solves_the_next_step_from_the_checkpoint(tiny, tmp_path, capsys):
    """tools/newton_trace.py on the finished tiny run: the next shear step from its checkpoint
    converges, one line per iteration, the CSV has them; a run without a checkpoint is one
    error line."""
    import csv as _csv

    from conftest import script_module

    scene_path, ref = tiny
    tool = script_module("tools/newton_trace.py")
    out = tmp_path / "trace.csv"
    assert tool.main([str(scene_path), str(ref), "--dt", "0.2", "--csv", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "converged" in printed and "  it  1  |r|" in printed
    rows = list(_csv.DictReader(open(out)))
    assert rows and float(rows[-1]["residual"]) < float(rows[0]["residual"])
    assert all(int(r["changed"]) == (len(r["nodes"].split(";")) if r["nodes"] else 0) for r in rows)
    assert tool.main([str(scene_path), str(ref), "--dt", "0.2", "--lagged-area"]) == 0
    assert "lagged areas" in capsys.readouterr().out
    assert tool.main([str(scene_path), str(tmp_path)]) == 2
    assert "no checkpoint.npz" in capsys.readouterr().err
    # another physics on the checkpoint's state: refused, unless asked for as a what-if
    other = ["--dt", "0.2", "--set", "effects.regularisation_time=0.05"]
    assert tool.main([str(scene_path), str(ref), *other]) == 2
    assert "regularisation_time" in capsys.readouterr().err
    assert tool.main([str(scene_path), str(ref), *other, "--what-if"]) == 0
    printed = capsys.readouterr().out
    assert "what-if" in printed and "converged" in printed


def test_held_branches_find_the_one_consistent_branch(tiny, tmp_path, capsys):
    """tools/held_branches.py on the finished tiny run's next step, one node held: on the
    branch the free solution has, the held solution is the step's solution (consistent, its
    true residual Newton's); on the other branch Newton converges too, but the law wants the
    node back (so the tool can tell a solution from a held artefact)."""
    import csv as _csv

    from conftest import script_module

    scene_path, ref = tiny
    tool = script_module("tools/held_branches.py")
    out = tmp_path / "held.csv"
    assert tool.main([str(scene_path), str(ref), "--dt", "0.2", "--node=0,0", "--csv", str(out)]) == 0
    rows = list(_csv.DictReader(open(out)))
    assert [r["branch"] for r in rows] == ["stick", "slip"]
    assert all(r["converged"] == "True" for r in rows)
    good = [r for r in rows if r["consistent"] == "True"]
    bad = [r for r in rows if r["consistent"] == "False"]
    assert len(good) == 1 and len(bad) == 1 and bad[0]["wants"] == good[0]["branch"]
    assert float(good[0]["true_residual"]) < 1e-6 * float(bad[0]["true_residual"])
    assert "CONSISTENT" in capsys.readouterr().out


def test_steps_without_a_current_area_solution_are_taken_lagged_stated_and_resumed(tiny, tmp_path, monkeypatch):
    """Shear steps from t = 2 s to 3 s made to fail at every attempt but the lagged-area one
    (and its polish): the run ends ok, each such step cut back LAGGED_AFTER_CUTBACKS times
    before lagged areas are tried (friction_bound) unless the step before was lagged; those rows
    have area_lag > 0, every other row 0; the
    step after a lagged one starts lagged, and the first exact step after the window goes back
    to the exact order, and the last checkpoint says so (lagged_area False)."""
    import csv as _csv

    from mfemcontact.problems import friction_bound
    from mfemcontact.solvers import newton as _newton

    scene_path, _ = tiny
    scene = load_scene(scene_path)
    V = scene.loading.shear_velocity
    real_law, real_newton = friction_bound.solve_law, friction_bound.newton.solve
    starts = []

    def in_window(p):
        return p.step.frictional and 2.0 * V <= p.step.plate[0] <= 3.0 * V + 1e-15

    def law(p, x, ls, o, **kw):
        starts.append((p.step.plate[0], p.lagged_area))
        if in_window(p) and not p.lagged_area:
            return real_law(p, x, ls, replace(o, max_iterations=1), **kw)
        return real_law(p, x, ls, o, **kw)

    def polish(p, x, ls, o, **kw):
        if in_window(p) and not p.lagged_area and o.max_iterations == friction_bound.POLISH_ITERATIONS:
            return _newton.NewtonResult(x=x, converged=False, iterations=1, reason="injected")
        return real_newton(p, x, ls, o, **kw)

    monkeypatch.setattr(friction_bound, "solve_law", law)
    monkeypatch.setattr(friction_bound.newton, "solve", polish)
    out = tmp_path / "lagged"
    res = run_contact(scene, out, progress=False)
    assert res.status == "ok"
    rows = list(_csv.DictReader(open(out / "history.csv")))
    lagged = [r for r in rows if float(r["area_lag"]) > 0]
    assert int(lagged[0]["cutbacks"]) == friction_bound.LAGGED_AFTER_CUTBACKS
    assert all(int(r["cutbacks"]) == 0 for r in lagged[1:])
    assert lagged and all(2.0 * V - 1e-15 <= float(r["d"]) <= 3.0 * V + 1e-15 for r in lagged)
    assert all(float(r["area_lag"]) == 0.0 for r in rows if r not in lagged)
    assert all(float(r["Q_lag"]) != 0.0 for r in lagged)  # its part in Q, stated beside it
    assert all(float(r["Q_lag"]) == 0.0 for r in rows if r not in lagged)
    first_after = next(k for k, (d, _) in enumerate(starts) if d > 3.0 * V + 1e-15)
    assert starts[first_after][1]  # the step after a lagged one starts lagged ...
    d_next = [lg for d, lg in starts if d > starts[first_after][0] + 1e-15]
    assert d_next and not d_next[0]  # ... and the exact order is back once it polished
    assert checkpoint.read(out / checkpoint.FILENAME)["lagged_area"] is False


def test_cycling_nodes_are_the_stick_slip_flippers_of_the_last_iterations():
    """tools/held_branches.cycling_nodes on synthetic per-iterate states: the nodes that flip
    between stick and slip in the window, most flips first; contact changes (open, decay) and
    flips before the window do not count; at most max_nodes."""
    import numpy as np

    from conftest import script_module
    from mfemcontact.physics.friction import STATE_DECAY, STATE_OPEN, STATE_SLIP, STATE_STICK

    tool = script_module("tools/held_branches.py")
    St, Sl, Op, De = STATE_STICK, STATE_SLIP, STATE_OPEN, STATE_DECAY
    states = [np.array(s) for s in (
        [Sl, St, St, Op, St],   # nodes 0 and 4 flip only before a window of 4
        [St, St, St, Op, Sl],
        [St, Sl, St, De, Sl],   # node 3: open <-> decay, not a stick/slip flip
        [St, St, Sl, Op, Sl],
        [St, Sl, St, De, Sl],
        [St, St, St, Op, Sl],
    )]
    assert list(tool.cycling_nodes(states, window=4, max_nodes=4)) == [1, 2]
    assert list(tool.cycling_nodes(states, window=4, max_nodes=1)) == [1]
    assert list(tool.cycling_nodes(states, window=5, max_nodes=4)) == [1, 2, 0, 4]  # ties: node order


def test_lagged_step_refinement_branches_a_run_and_fits_the_order(tiny, tmp_path, capsys):
    """tools/lagged_step_refinement.py from the tiny run's last checkpoint: one branch per step,
    each continued with that fixed shear step from the checkpoint's state to the given travel
    (the branches share the coarsest step's travels, so the table has a row per step there);
    a second call reads the finished branches instead of running them; the order of three
    values with differences halving is 1 and the Richardson limit that of a + b h."""
    import csv as _csv

    from conftest import script_module

    tool = script_module("tools/lagged_step_refinement.py")
    _, ref = tiny
    start = float(checkpoint.read(ref / checkpoint.FILENAME)["state.plate"][0])
    to_mm = start * 1e3 + 0.04  # V = 0.1 mm/s: 0.4 s
    out = tmp_path / "table.csv"
    args = [str(ref), "--dt", "0.2", "0.1", "0.05", "--to", f"{to_mm:.6g}", "--work", str(tmp_path),
            "--csv", str(out)]
    assert tool.main(args) == 0
    rows = list(_csv.DictReader(open(out)))
    assert sorted({float(r["dt"]) for r in rows}) == [0.05, 0.1, 0.2]
    assert len(rows) == 6  # the coarse step's two travels, each at three steps
    for dt, n in ((0.2, 2), (0.1, 4), (0.05, 8)):
        hist = read_history(tmp_path / f"{ref.name}_lagged_dt{dt:g}" / "history.csv")
        shear = [r for r in hist if r["phase"] == "shear" and r["d"] > start + 1e-12]
        assert len(shear) == n and all(abs(r["dt"] - dt) < 1e-12 for r in shear)
    assert (tmp_path / "table_order.csv").exists()
    capsys.readouterr()
    assert tool.main(args) == 0
    assert "continuing" not in capsys.readouterr().out
    from mfemcontact.richardson import richardson  # the tool's order: steps as mesh sizes

    lim, p = richardson([0.4, 0.2, 0.1], [1.0 + 0.4, 1.0 + 0.2, 1.0 + 0.1])
    assert p == pytest.approx(1.0) and lim == pytest.approx(1.0)
    assert all(math.isnan(v) for v in richardson([0.4, 0.2, 0.1], [1.0, 2.0, 1.5]))
    assert tool.main([str(tmp_path), "--dt", "0.1", "--to", "1"]) == 2
