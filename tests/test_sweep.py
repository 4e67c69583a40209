"""Parameter sweeps: ``mpiexec -n 2 python -m mfemcontact sweep`` gives the
same histories as a serial sweep; a failing case is recorded and the others finish; a re-run
skips finished cases and resumes interrupted ones.

Four tiny contact cases (2 loads x 2 models: the demo scene on a 4 mm / 0.5 mm mesh, two
normal steps and 0.15 mm of shear, about 5 steps each) and one case with a bad override.
"""

import csv
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import assert_same_history, demo_scene_toml
from mfemcontact import sweep
from mfemcontact.errors import InputError
from mfemcontact.io.output import read_history

ROOT = Path(__file__).resolve().parents[1]
ONE_THREAD = {"NUMBA_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
ENV = dict(os.environ, MPLBACKEND="Agg", **ONE_THREAD)
MPIEXEC = shutil.which("mpiexec", path=str(Path(sys.executable).parent)) or shutil.which("mpiexec")

# scenes/demo_shear.toml on a coarser mesh, two normal steps and 0.15 mm of shear
BASE = demo_scene_toml("sweep_tiny", {"loading.normal_steps": 2, "loading.shear_distance": 0.15e-3,
                                      "discretisation.element_size": 4e-3,
                                      "discretisation.rim_element_size": 0.5e-3})

SWEEP = """\
[sweep]
description = "2 loads x 2 models, and a bad override"
base = "base.toml"
case_name = "P{loading.normal_load}_{material.model}"

[axes]
"loading.normal_load" = [0.1, 0.27]
"material.model" = ["neo-hookean", "linear"]

[[case]]
name = "bad_nu"
set = { "material.nu" = 0.7 }
"""

GOOD = ["P0.1_neo-hookean", "P0.1_linear", "P0.27_neo-hookean", "P0.27_linear"]


def table(out: Path) -> dict:
    with open(out / "sweep.csv", newline="") as fh:
        return {r["case"]: r for r in csv.DictReader(fh)}


@pytest.fixture(scope="module")
def sweep_file(tmp_path_factory):
    folder = tmp_path_factory.mktemp("sweep")
    (folder / "base.toml").write_text(BASE)
    path = folder / "sweep.toml"
    path.write_text(SWEEP)
    return path


def test_sweep_file_cases(sweep_file, tmp_path):
    cases = sweep.load_sweep(sweep_file)
    assert [c.name for c in cases] == GOOD + ["bad_nu"]
    assert cases[1].overrides == {"loading.normal_load": 0.1, "material.model": "linear"}
    assert cases[-1].overrides == {"material.nu": 0.7}
    assert all(c.scene == sweep_file.parent / "base.toml" for c in cases)
    # nested tables work as well as quoted dotted keys; names default from the keys
    (tmp_path / "base.toml").write_text(BASE)
    (tmp_path / "s.toml").write_text('[sweep]\nbase = "base.toml"\n[axes.material]\n'
                                     'nu = [0.45, 0.49]\n')
    assert [(c.name, c.overrides) for c in sweep.load_sweep(tmp_path / "s.toml")] == [
        ("nu-0.45", {"material.nu": 0.45}), ("nu-0.49", {"material.nu": 0.49})]
    bad = {"[[case]]\nname = 'a'\nscene = 'base.toml'\n[[case]]\nname = 'a'\nscene = 'base.toml'\n":
           "used twice", "[sweep]\nbse = 'base.toml'\n": "sweep.bse",
           "[axes]\n'material.nu' = [0.4]\n": "needs a base scene",
           "[[case]]\nname = 'a b'\nscene = 'base.toml'\n": "folder name"}
    for text, message in bad.items():
        (tmp_path / "bad.toml").write_text(text)
        with pytest.raises(InputError, match=message):
            sweep.load_sweep(tmp_path / "bad.toml")


def _sweep_cmd(sweep_file, out, n=None):
    cmd = [sys.executable, "-m", "mfemcontact", "sweep", str(sweep_file), "--out", str(out)]
    return ([MPIEXEC, "-n", str(n)] + cmd) if n else cmd


@pytest.mark.mpi
@pytest.mark.skipif(MPIEXEC is None, reason="mpiexec not found (pip install mpich, the [mpi] extra)")
def test_mpiexec_sweep_equals_serial_and_reruns_skip_or_resume(sweep_file, tmp_path, monkeypatch,
                                                               capsys):
    pytest.importorskip("mpi4py", reason="mpi4py not installed (the [mpi] extra)")
    par, ser = tmp_path / "mpi", tmp_path / "serial"
    proc = subprocess.run(_sweep_cmd(sweep_file, par, n=2), capture_output=True, text=True,
                          env=ENV)
    assert proc.returncode == 1, proc.stdout[-3000:] + proc.stderr[-3000:]  # bad_nu failed
    assert "[rank 1/2]" in proc.stdout

    # the serial reference, in this process and without mpi4py (the serial fallback)
    for k, v in ONE_THREAD.items():
        monkeypatch.setenv(k, v)
    monkeypatch.setitem(sys.modules, "mpi4py", None)
    assert sweep.main([str(sweep_file), "--out", str(ser)]) == 1
    capsys.readouterr()

    tp, ts = table(par), table(ser)
    assert list(tp) == list(ts) == GOOD + ["bad_nu"]
    assert {tp[c]["rank"] for c in GOOD} == {"0", "1"}  # spread over both ranks
    for c in GOOD:
        assert tp[c]["status"] == ts[c]["status"] == "ok" and tp[c]["action"] == "ran"
        assert tp[c]["steps"] == ts[c]["steps"] and int(tp[c]["steps"]) >= 4
        assert int(tp[c]["n_unknowns"]) > 0
        # to the Newton tolerance: with inexact Newton (the default) the iterates depend on the
        # round-off of the threads a rank has, and an iteration count may differ by one
        assert_same_history(ser / c / "history.csv", par / c / "history.csv", rtol=1e-7, ignore=("newton_its",))
        assert not (par / c / "error.txt").exists()
    for t, out in ((tp, par), (ts, ser)):
        assert t["bad_nu"]["status"] == "error" and "material.nu" in t["bad_nu"]["message"]
        assert "material.nu = 0.7" in (out / "bad_nu" / "error.txt").read_text()
    # the loads differ, and so do the models
    a = read_history(par / "P0.27_neo-hookean" / "history.csv")[-1]
    b = read_history(par / "P0.27_linear" / "history.csv")[-1]
    c = read_history(par / "P0.1_neo-hookean" / "history.csv")[-1]
    assert a["P"] == pytest.approx(0.27) and c["P"] == pytest.approx(0.1) and a["w"] != b["w"]

    # a re-run skips the finished cases and resumes an interrupted one (run.json not ok)
    history = {c: (ser / c / "history.csv").read_text() for c in GOOD}
    info_path = ser / "P0.1_linear" / "run.json"
    info = json.loads(info_path.read_text())
    info_path.write_text(json.dumps({**info, "status": "running"}))
    assert sweep.main([str(sweep_file), "--out", str(ser)]) == 1
    capsys.readouterr()
    t = table(ser)
    assert [t[c]["action"] for c in GOOD] == ["skipped", "resumed", "skipped", "skipped"]
    assert all(t[c]["status"] == "ok" for c in GOOD) and t["bad_nu"]["status"] == "error"
    assert {c: (ser / c / "history.csv").read_text() for c in GOOD} == history
    assert json.loads(info_path.read_text())["resumed_at_step"] == int(t["P0.1_linear"]["steps"])
    # --list reads the state without running anything
    assert sweep.main([str(sweep_file), "--out", str(ser), "--list"]) == 0
    out = capsys.readouterr().out
    assert "P0.27_linear: done" in out and "bad_nu: to run" in out
