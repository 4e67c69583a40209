"""The top-level command line: check, run (with a fake runner), forwarding, errors."""

from __future__ import annotations

import os
import subprocess
import sys
import tomllib
import types
from pathlib import Path

import pytest

from mfemcontact import cli
from mfemcontact.errors import InputError
from mfemcontact.io.scene import load_scene, scene_from_dict

DATA = Path(__file__).parent / "data"
ROOT = Path(__file__).parent.parent
SPHERE = DATA / "sphere_shear.toml"
BLOCK = DATA / "block_mesh.toml"


@pytest.fixture
def bad_scene(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text('[material]\nE = 1.8e6\nnu = 0.5\n')
    return p


def fake_module(monkeypatch, name, **attrs):
    mod = types.ModuleType(name)
    for k, v in attrs.items():
        setattr(mod, k, v)
    monkeypatch.setitem(sys.modules, name, mod)
    return mod


def run_cli(*args):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "mfemcontact", *map(str, args)],
                          capture_output=True, text=True, cwd=ROOT, env=env)


# --------------------------------------------------------------------------- check


def test_check_valid(capsys):
    assert cli.main(["check", str(SPHERE)]) == 0
    out, err = capsys.readouterr()
    assert "Options used:" in out
    assert "loading.normal_load" in out and "0.27" in out
    assert "material.mu " in out and "(derived)" in out
    assert err == ""


def test_check_several_quiet(capsys):
    assert cli.main(["check", "--quiet", str(SPHERE), str(BLOCK)]) == 0
    out, _ = capsys.readouterr()
    assert out.count(": ok") == 2


def test_check_toml_output_reads_back(capsys):
    assert cli.main(["check", "--toml", str(BLOCK)]) == 0
    out, _ = capsys.readouterr()
    assert scene_from_dict(tomllib.loads(out)) == load_scene(BLOCK)


def test_check_invalid(capsys, bad_scene):
    assert cli.main(["check", str(bad_scene)]) == 2
    out, err = capsys.readouterr()
    assert err.startswith("error: material.nu = 0.5")
    assert "(-1, 0.5)" in err and "Traceback" not in err
    assert err.count("\n") == 1


def test_check_with_set_and_unset(capsys):
    assert cli.main(["check", str(SPHERE), "--set", "effects.friction=none",
                     "--unset", "material.E", "--set", "material.mu=7e5"]) == 0
    out, _ = capsys.readouterr()
    assert 'effects.friction                 = "none"' in out
    assert "material.mu                      = 700000.0" in out
    assert cli.main(["check", str(SPHERE), "--set", "material.mu=7e5"]) == 2
    assert "exactly two" in capsys.readouterr().err
    assert cli.main(["check", str(SPHERE), "--set", "loading.nromal_load=1"]) == 2
    assert "did you mean 'normal_load'" in capsys.readouterr().err
    assert cli.main(["check", str(SPHERE), "--unset", "loading.nope"]) == 2


def test_check_warns_about_ignored_fields(capsys, tmp_path):
    p = tmp_path / "w.toml"
    p.write_text("[geometry]\nlx = 0.02\n")
    assert cli.main(["check", str(p)]) == 0
    _, err = capsys.readouterr()
    assert "warning: geometry.lx = 0.02 is ignored" in err


def test_check_missing_file(capsys, tmp_path):
    assert cli.main(["check", str(tmp_path / "none.toml")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_subprocess_valid_and_invalid(bad_scene):
    ok = run_cli("check", SPHERE)
    assert ok.returncode == 0, ok.stderr
    assert "geometry.cap_radius" in ok.stdout
    bad = run_cli("check", bad_scene)
    assert bad.returncode == 2
    assert "error: material.nu" in bad.stderr
    assert "Traceback" not in bad.stderr + bad.stdout


def test_subprocess_help_lists_commands():
    r = run_cli("--help")
    assert r.returncode == 0
    for cmd in ("run", "sweep", "tracers", "identify-mu", "identify-sigma", "check", "schema"):
        assert cmd in r.stdout
    r = run_cli("run", "--help")
    assert r.returncode == 0 and "--resume" in r.stdout and "--set" in r.stdout


def test_usage_errors_exit_2(capsys):
    assert cli.main([]) == 2
    assert cli.main(["frobnicate"]) == 2
    assert cli.main(["run", str(SPHERE)]) == 2  # --out missing
    assert cli.main(["--help"]) == 0


def test_schema(capsys):
    assert cli.main(["schema"]) == 0
    out, _ = capsys.readouterr()
    assert "### [material]" in out and "`shear_strength`" in out
    assert cli.main(["schema", "--kind", "halfspace"]) == 0
    out, _ = capsys.readouterr()
    s = scene_from_dict(tomllib.loads(out))
    assert s.kind == "halfspace" and not s.needs_contact


# --------------------------------------------------------------------------- run


def test_run_calls_runner(monkeypatch, capsys, tmp_path):
    calls = []
    fake_module(monkeypatch, "mfemcontact.runner",
                run_scene=lambda scene, out, resume=False: calls.append((scene, out, resume)))
    rc = cli.main(["run", str(SPHERE), "--out", str(tmp_path / "o"), "--resume",
                   "--set", "material.nu=0.499", "--set", "loading.normal_load=2.12"])
    assert rc == 0
    (scene, out, resume), = calls
    assert scene.material.nu == 0.499 and scene.loading.normal_load == 2.12
    assert out == tmp_path / "o" and resume is True
    assert "Options used:" in capsys.readouterr().out


def test_run_input_error_inside_runner(monkeypatch, capsys, tmp_path):
    def run_scene(scene, out, resume=False):
        raise InputError("loading.normal_load", 99.0, "too large for this mesh")

    fake_module(monkeypatch, "mfemcontact.runner", run_scene=run_scene)
    assert cli.main(["run", str(SPHERE), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "error: loading.normal_load = 99.0: too large" in err and "Traceback" not in err


def test_run_missing_runner(monkeypatch, capsys, tmp_path):
    monkeypatch.setitem(sys.modules, "mfemcontact.runner", None)  # import fails
    assert cli.main(["run", str(SPHERE), "--out", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert "error:" in err and "mfemcontact.runner" in err


def test_run_bad_scene_does_not_call_runner(monkeypatch, capsys, bad_scene, tmp_path):
    calls = []
    fake_module(monkeypatch, "mfemcontact.runner", run_scene=lambda *a, **k: calls.append(a))
    assert cli.main(["run", str(bad_scene), "--out", str(tmp_path)]) == 2
    assert calls == []


# --------------------------------------------------------------------------- forwarding


def test_sweep_forwards(monkeypatch, tmp_path):
    seen = []
    fake_module(monkeypatch, "mfemcontact.sweep", main=lambda argv: seen.append(argv) or 0)
    assert cli.main(["sweep", "s.toml", "--out", str(tmp_path)]) == 0
    assert seen == [["s.toml", "--out", str(tmp_path)]]


def test_tracers_forwards_everything(monkeypatch):
    seen = []
    fake_module(monkeypatch, "mfemcontact.tracers.cli", main=lambda argv: seen.append(argv) or 3)
    assert cli.main(["tracers", "--frames", "x/*.tif", "-v", "--help"]) == 3
    assert seen == [["--frames", "x/*.tif", "-v", "--help"]]


def test_identify_mu(monkeypatch, capsys):
    seen = []

    def identify_mu(scene, load, area):
        seen.append((scene, load, area))
        return 6.0e5

    fake_module(monkeypatch, "mfemcontact.identify", identify_mu=identify_mu)
    assert cli.main(["identify-mu", "--load", "2.12", "--area", "1e-5"]) == 0
    (scene, load, area), = seen
    assert scene.loading.normal_load == 2.12 and load == 2.12 and area == 1e-5
    assert scene.kind == "contact"
    assert "mu = 600000.0 Pa" in capsys.readouterr().out
    assert cli.main(["identify-mu", "--load", "1.0", "--area", "1e-5", str(SPHERE)]) == 0
    assert seen[-1][0].name == "sphere_shear_P0.27_neohookean"
    assert seen[-1][0].loading.normal_load == 1.0
    assert cli.main(["identify-mu", "--load", "-1", "--area", "1e-5"]) == 2
    assert "error: --load = -1.0" in capsys.readouterr().err


def test_identify_sigma(monkeypatch, capsys, tmp_path):
    table = tmp_path / "t.csv"
    table.write_text("A_s,Q_s\n1e-6,0.4\n2e-6,0.8\n")
    fake_module(monkeypatch, "mfemcontact.identify", identify_sigma=lambda p: 4.0e5)
    assert cli.main(["identify-sigma", str(table)]) == 0
    assert "sigma = 400000.0 Pa" in capsys.readouterr().out
    assert cli.main(["identify-sigma", str(tmp_path / "none.csv")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_missing_function_in_module(monkeypatch, capsys, tmp_path):
    fake_module(monkeypatch, "mfemcontact.identify")
    table = tmp_path / "t.csv"
    table.write_text("x\n")
    assert cli.main(["identify-sigma", str(table)]) == 1
    assert "mfemcontact.identify.identify_sigma" in capsys.readouterr().err
