"""Parameter identification (theory.md section 8): identify_mu, identify_sigma, CLI.

identify_mu is checked on synthetic data: the contact area of the coarse PDMS cap at a known
mu = 0.6 MPa and P = 0.27 N, computed with the plain runner, is handed to identify_mu with a
start off by a factor 1.5; the mu that generated it must come back within 0.5 %.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mfemcontact import cli, identify
from mfemcontact.errors import InputError
from mfemcontact.io.scene import default_scene, load_scene

ROOT = Path(__file__).parent.parent
MU_TRUE, NU, LOAD = 0.6e6, 0.49, 0.27

# coarse PDMS cap (theory.md section 1), half model, neo-Hookean, pure normal load: ~3 s per model run
COARSE_TOML = f"""
[scene]
name = "identify_coarse"
kind = "contact"
[material]
model = "neo-hookean"
mu = {MU_TRUE!r}
nu = {NU!r}
[effects]
friction = "none"
[loading]
normal_load = {LOAD!r}
normal_steps = 1
shear_distance = 0.0
[discretisation]
element_size = 3e-3
rim_element_size = 0.4e-3
"""


@pytest.fixture(scope="module")
def coarse(tmp_path_factory):
    path = tmp_path_factory.mktemp("identify") / "coarse.toml"
    path.write_text(COARSE_TOML)
    return path


@pytest.fixture(scope="module")
def synthetic_area(coarse, tmp_path_factory):
    """A_0 of the model at mu = MU_TRUE, straight from the runner (sphere-cap mesh)."""
    from mfemcontact.runner import run_contact

    scene = load_scene(coarse)
    seen = {}

    def on_step(prob, ev, row):
        seen["prob"], seen["ev"] = prob, ev

    res = run_contact(scene, tmp_path_factory.mktemp("synthetic"), progress=False, on_step=on_step)
    assert res.status == "ok" and res.history[-1]["P"] == pytest.approx(LOAD, rel=1e-12)
    area = identify.pressure_moment_area(seen["prob"], seen["ev"], symmetric=True)
    return area, float(seen["ev"]["A"])


# --------------------------------------------------------------------------- identify_mu


def test_identify_mu_recovers_synthetic_mu(coarse, synthetic_area):
    area, nodal = synthetic_area
    scene = load_scene(coarse)
    lines = []
    res = identify.identify_mu(scene, load=LOAD, area=area, mu0=1.5 * MU_TRUE, log=lines.append)
    assert res.converged, res
    assert abs(res.mu / MU_TRUE - 1) < 5e-3           # the requirement
    assert abs(res.mu / MU_TRUE - 1) < 1e-3           # what it actually achieves (~5e-5)
    assert abs(res.area / area - 1) <= 1e-4
    assert res.evaluations == len(res.history) == len(lines) <= 8
    assert res.history[0][0] == pytest.approx(1.5 * MU_TRUE)
    # nu held fixed, E and kappa follow
    assert res.nu == pytest.approx(NU, rel=1e-12)
    assert res.E == pytest.approx(2 * res.mu * (1 + NU), rel=1e-12)
    assert res.kappa == pytest.approx(res.E / (3 * (1 - 2 * NU)), rel=1e-12)
    assert res.scene.material.mu == pytest.approx(res.mu) and res.scene.loading.shear_distance == 0
    # the mesh (sized with the scene's mu) is the runner's: the same nodal area near MU_TRUE
    assert res.area_nodal == pytest.approx(nodal, rel=1e-3)
    # A decreases with mu
    mus, areas = np.array(res.history).T
    order = np.argsort(mus)
    assert np.all(np.diff(areas[order]) < 0)
    text = str(res)
    assert "converged" in text and " Pa" in text and "m^2" in text


def test_cli_identify_mu_end_to_end(coarse, synthetic_area, capsys):
    """Started at the answer, one model run suffices; the options in effect are printed."""
    area, _ = synthetic_area
    code = cli.main(["identify-mu", "--load", str(LOAD), "--area", repr(area), "--scene", str(coarse),
                     "--mu0", repr(MU_TRUE)])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "--load P          = 0.27 N" in out and "--mu0             = 600000.0 Pa" in out
    assert any("discretisation.rim_element_size" in ln and "= 0.0004" in ln for ln in out.splitlines())
    assert "converged after 1 model evaluations" in out
    assert "mu    = 600000 Pa" in out


def _fake_evaluate(area_of_mu):
    def evaluate(mu):
        a = area_of_mu(mu)
        return identify.Evaluation(mu=mu, area=a, area_nodal=a, area_pressure=a, n_contact=1,
                                   wall_time=0.0)
    return evaluate


def test_solver_on_power_laws_and_staircases():
    """The root finder alone, on closed-form A(mu) (no FE)."""
    target = 3e-6
    for exponent in (-2 / 3, -0.4, -1.0):  # Hertz, the coarse-mesh slope, steeper
        for mu0 in (0.2e6, 0.9e6, 5e6):
            f = _fake_evaluate(lambda mu: target * (mu / 0.6e6) ** exponent)
            best, ok, msg, _ = identify._solve(f, mu0, target, 1e-4, 20)
            assert ok and abs(best.mu / 0.6e6 - 1) < 1e-3, (exponent, mu0, msg)
    # a staircase (the nodal area): the target falls into a step, no mu meets it
    steps = _fake_evaluate(lambda mu: 1e-6 * (8 - math.floor(mu / 0.25e6)))
    best, ok, msg, _ = identify._solve(steps, 0.3e6, 5.5e-6, 1e-4, 40, smooth=False)
    assert not ok and "jumps across A0" in msg
    assert 0.74e6 < best.mu < 0.76e6  # the step at mu = 0.75 MPa
    best, ok, msg, _ = identify._solve(steps, 0.3e6, 5.5e-6, 1e-4, 5, smooth=False)
    assert not ok and "within 5 evaluations" in msg


# --------------------------------------------------------------------------- identify_sigma


def _write_summary(path, rows):
    cols = ["load_N", "model", "A0", "As", "Qs", "As_over_A0", "ds", "lpar_over_lperp_s", "lift",
            "lay", "dil", "comp", "total", "global_lift"]
    lines = [",".join(cols)]
    for load, model, As, Qs in rows:
        vals = dict.fromkeys(cols, "0.1")
        vals.update(load_N=repr(load), model=model, A0=repr(1.2 * float(As)), As=repr(float(As)), Qs=repr(float(Qs)))
        lines.append(",".join(vals[c] for c in cols))
    path.write_text("\n".join(lines) + "\n")


def test_identify_sigma_recovers_sigma_with_noise(tmp_path, rng):
    sigma = 0.41e6
    As = rng.uniform(2e-6, 1.2e-5, 12)
    Qs = sigma * As + rng.normal(0.0, 0.02, As.size)       # 0.02 N noise on Q_s of 1-5 N
    table = tmp_path / "exp.csv"
    table.write_text("As,Qs\n" + "".join(f"{float(a)!r},{float(q)!r}\n" for a, q in zip(As, Qs)))
    fit = identify.identify_sigma(table)
    s, c, r2, n = fit                                      # unpacks as the 4-tuple
    slope, icpt = np.polyfit(As, Qs, 1)
    assert s == pytest.approx(slope, rel=1e-10) and c == pytest.approx(icpt, rel=1e-8, abs=1e-12)
    assert abs(s / sigma - 1) < 0.02 and n == 12 and r2 > 0.99
    assert abs(s - sigma) < 4 * fit.sigma_stderr
    assert fit.sigma_origin == pytest.approx(np.dot(As, Qs) / np.dot(As, As), rel=1e-12)
    assert abs(fit.sigma_origin / sigma - 1) < 0.02 and fit.r2_origin > 0.99
    # exact data: exact slope, zero intercept, R^2 = 1
    exact = identify.fit_sigma([1e-6, 2e-6, 4e-6], [0.41, 0.82, 1.64])
    assert exact.sigma == pytest.approx(sigma, rel=1e-12) and abs(exact.intercept) < 1e-12
    assert exact.r2 == pytest.approx(1.0) and exact.sigma_origin == pytest.approx(sigma)


def test_identify_sigma_summary_csv_and_cli(tmp_path, rng, capsys):
    rows = []
    for model, sigma in (("neohookean", 0.41e6), ("mooneyrivlin", 0.30e6), ("linear", 0.5e6)):
        for load in (0.27, 0.55, 1.65, 2.12):
            As = 2e-6 * load ** (2 / 3) * 3
            rows.append((load, model, As, sigma * As * (1 + rng.normal(0, 0.005))))
    table = tmp_path / "summary.csv"
    _write_summary(table, rows)
    fit = identify.identify_sigma(table, model="neo-hookean")   # same as neohookean
    assert fit.n == 4 and abs(fit.sigma / 0.41e6 - 1) < 0.03 and fit.model == "neo-hookean"
    assert identify.identify_sigma(table, model="mooneyrivlin").sigma == pytest.approx(0.3e6, rel=0.03)
    assert identify.identify_sigma(table).n == 12
    assert cli.main(["identify-sigma", str(table), "--model", "neohookean"]) == 0
    out = capsys.readouterr().out
    assert "--model = neohookean" in out and "4 rows" in out
    line = next(ln for ln in out.splitlines() if ln.strip().startswith("sigma "))
    assert float(line.split("=")[1].split("Pa")[0]) == pytest.approx(fit.sigma, rel=1e-5)
    assert "through the origin" in out and "intercept c" in out and " N " in out
    assert cli.main(["identify-sigma", str(table), "--model", "gent"]) == 2
    err = capsys.readouterr().err
    assert "error: --model = 'gent'" in err and "linear, mooneyrivlin, neohookean" in err


# --------------------------------------------------------------------------- bad input


def test_identify_mu_bad_input(coarse):
    scene = load_scene(coarse)
    cases = [
        (dict(load=-1.0, area=3e-6), "load", "(0, inf) [N]"),
        (dict(load=0.0, area=3e-6), "load", "(0, inf) [N]"),
        (dict(load=float("nan"), area=3e-6), "load", "(0, inf) [N]"),
        (dict(load=LOAD, area=-3e-6), "area", "(0, inf) [m^2]"),
        (dict(load=LOAD, area=1e-3), "area", "must fit on the cap"),
        (dict(load=LOAD, area=3e-6, mu0=-5.0), "mu0", "(0, inf) [Pa]"),
        (dict(load=LOAD, area=3e-6, rtol=0.0), "rtol", "(0, 0.1]"),
        (dict(load=LOAD, area=3e-6, area_measure="tributary"), "area_measure", "'pressure'"),
        (dict(load=LOAD, area=3e-6, max_evaluations=0), "max_evaluations", ">= 1"),
    ]
    for kw, field, allowed in cases:
        with pytest.raises(InputError) as exc:
            identify.identify_mu(scene, **kw)
        assert exc.value.field == field and allowed in str(exc.value), (kw, str(exc.value))
    with pytest.raises(InputError, match="scene.kind"):
        identify.identify_mu(default_scene("halfspace"), load=LOAD, area=3e-6)


def test_cli_identify_mu_bad_input(coarse, tmp_path, capsys):
    cases = [
        (["--load", "-1", "--area", "3e-6"], "error: --load = -1.0: expected a number in (0, inf) [N]"),
        (["--load", "0.27", "--area", "0"], "error: --area = 0.0: expected a number in (0, inf) [m^2]"),
        (["--load", "0.27", "--area", "1e-3"], "error: --area = 0.001: expected a number in (0, "),
        (["--load", "0.27", "--area", "3e-6", "--mu0", "-2"], "error: --mu0 = -2.0"),
        (["--load", "0.27", "--area", "3e-6", "--rtol", "0.5"], "error: --rtol = 0.5"),
        (["--load", "0.27", "--area", "3e-6", "--scene", str(tmp_path / "none.toml")],
         "no such file"),
    ]
    for argv, message in cases:
        if "--scene" not in argv:
            argv = argv + ["--scene", str(coarse)]
        assert cli.main(["identify-mu", *argv]) == 2, argv
        err = capsys.readouterr().err
        assert message in err, (argv, err)
        assert "Traceback" not in err


def test_identify_sigma_bad_input(tmp_path):
    def table(text, name="t.csv"):
        p = tmp_path / name
        p.write_text(text)
        return p

    with pytest.raises(InputError, match="no such file"):
        identify.identify_sigma(tmp_path / "none.csv")
    p = table("A,Q\n1e-6,0.4\n2e-6,0.8\n", "cols.csv")
    with pytest.raises(InputError) as exc:
        identify.identify_sigma(p)
    assert exc.value.field == "column As" and "cols.csv" in str(exc.value) and "A, Q" in str(exc.value)
    with pytest.raises(InputError, match="column Qs"):
        identify.identify_sigma(table("As,Q\n1e-6,0.4\n2e-6,0.8\n", "q.csv"))
    with pytest.raises(InputError, match=r"one\.csv.*1 data row.*at least 2"):
        identify.identify_sigma(table("As,Qs\n1e-6,0.4\n", "one.csv"))
    with pytest.raises(InputError, match=r"line 3 column Qs.*finite number \[N\]"):
        identify.identify_sigma(table("As,Qs\n1e-6,0.4\n2e-6,abc\n", "nan.csv"))
    with pytest.raises(InputError, match="all areas are equal"):
        identify.identify_sigma(table("As,Qs\n1e-6,0.4\n1e-6,0.5\n", "flat.csv"))
    with pytest.raises(InputError, match=r"no 'model' column"):
        identify.identify_sigma(table("As,Qs\n1e-6,0.4\n2e-6,0.8\n", "nomodel.csv"), model="linear")
    p = tmp_path / "summary.csv"
    _write_summary(p, [(0.27, "linear", 1e-6, 0.4), (0.55, "linear", 2e-6, 0.8)])
    with pytest.raises(InputError, match=r"no rows .* its models: linear"):
        identify.identify_sigma(p, model="neohookean")


def test_cli_identify_sigma_bad_input_subprocess(tmp_path):
    """Through the installed entry point: exit 2, one error line, no traceback."""
    p = tmp_path / "cols.csv"
    p.write_text("A,Q\n1e-6,0.4\n2e-6,0.8\n")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    r = subprocess.run([sys.executable, "-m", "mfemcontact", "identify-sigma", str(p)],
                       capture_output=True, text=True, env=env)
    assert r.returncode == 2 and "error: column As" in r.stderr and "cols.csv" in r.stderr
    assert "Traceback" not in r.stderr + r.stdout
    r = subprocess.run([sys.executable, "-m", "mfemcontact", "identify-sigma",
                        str(tmp_path / "none.csv")], capture_output=True, text=True, env=env)
    assert r.returncode == 2 and "no such file" in r.stderr and "Traceback" not in r.stderr
