"""Hard cases stay stable: small versions in make test, the matrix as slow.

The pass criteria (drivers/stability_matrix.py::check): gross sliding reached, no NaN
in the history, no inverted element (element-centre J > 0), and the run ends on the slip
capacity sum_i s_i A_i within 1 % (Q = sigma A with Tresca).
"""

import math
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "drivers"))
import stability_matrix as sm  # noqa: E402


@pytest.mark.parametrize("name", ["hard_experiment", "large_steps",
                                  # slow, for the 15-minute default suite: the cut-back path is
                                  # unit-tested in test_stepping, the bound iteration in
                                  # test_friction_bound
                                  pytest.param("forced_cutbacks", marks=pytest.mark.slow),
                                  pytest.param("coulomb_orowan_P0.27", marks=pytest.mark.slow)])
def test_hard_case_on_a_coarse_mesh(name, tmp_path):
    """coulomb_orowan_P0.27 (rim a_H/4): without the bound iteration it stopped at d = 0.20 mm
    (|r| 2.6e-6 N, no decrease at any cut-back); with it, 25 steps, 320 Newton iterations, at
    most 67 in a step, Q = 0.9997 sum_i s_i A_i at the end."""
    rec = sm.run_case(name, tmp_path, rim_factor=4.0)
    print(rec)
    assert rec["passed"], rec["reason"]
    if name == "large_steps":
        assert rec["steps"] < 30  # it really took large steps (and recovered where it cut back)
    if name == "forced_cutbacks":
        assert rec["cutbacks"] >= 1  # a step failed, was cut back, and the run still got there


@pytest.fixture(scope="module")
def harder_at_a_third(tmp_path_factory):
    """hard_experiment on the _fine cases' surface layer at a_H/37 (49.6k unknowns, 3734
    contact nodes; about 11 min), run once for the two tests below."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(sm.FINE, "hard_experiment_fine", ("hard_experiment", 37.0))
        rec = sm.run_case("hard_experiment_fine", tmp_path_factory.mktemp("harder"), rim_factor=6.0)
    print(rec)
    return rec


@pytest.mark.slow
def test_harder_experiment_on_the_fine_case_layer_at_a_third_of_the_published_size(harder_at_a_third):
    """From d = 1.18 mm Newton cycled at the stick/slip threshold and the step was cut back at
    every second step (theory.md section 5.1).  With the smaller-rho_T retry
    (friction_bound.RHO_T_RETRIES) it must reach gross sliding (the stick zone gone) without a
    cut-back and without an inverted element.  Measured: 57 steps, 0 cut-backs, 440 Newton
    iterations, the zone gone at d = 1.3925 mm, min J 0.953, Q = 0.982 sum_i s_i A_i."""
    rec = harder_at_a_third
    assert rec["cutbacks"] == 0 and math.isfinite(rec["d_gross_mm"]) and rec["min_J"] > 0
    assert "NaN" not in rec["reason"] and "no gross sliding" not in rec["reason"]
    # where the end state is measured today; the matrix's 1 % is the expected failure below
    assert 0.97 <= rec["Q_over_sigmaA"] <= 1.01


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="issue 13 item 6: Q = 0.982 sum_i s_i A_i at the end at a_H/37 "
                                       "(2-4 % of the contact nodes, entering near the leading edge, "
                                       "stick for about one step), outside the matrix's 1 %")
def test_harder_experiment_at_a_third_of_the_published_size_passes_the_matrix_check(harder_at_a_third):
    """The matrix's whole check (gross sliding on the stick zone, Q on sigma A within 1 %, no
    inverted element), as asked for the _fine rows: an expected failure until the end state
    meets 1 % (strict: it fails loudly once it passes, so the mark must go)."""
    assert harder_at_a_third["passed"], harder_at_a_third["reason"]


@pytest.mark.slow
@pytest.mark.parametrize("name", [c for c in sm.CASES if c not in sm.FINE])
def test_stability_matrix_case(name, tmp_path):
    rec = sm.run_case(name, tmp_path, rim_factor=6.0)
    assert rec["passed"], rec["reason"]


@pytest.mark.parametrize("name", list(sm.CASES))
def test_committed_stability_scene_is_the_matrix_case(name):
    """scenes/stability/<case>.toml (a scene per case, for `mfemcontact run` and sweeps) has not
    drifted from the matrix definition (refresh: drivers/stability_matrix.py --write-scenes)."""
    from mfemcontact.io.checkpoint import scene_fingerprint
    from mfemcontact.io.scene import load_scene

    committed = load_scene(ROOT / "scenes" / "stability" / f"{name}.toml")
    assert scene_fingerprint(committed) == scene_fingerprint(sm.case_scene(name, 6.0))


def test_nearly_incompressible_shear_does_not_crawl(tmp_path):
    """nu = 0.4999 (kappa/mu = 5000) on the coarse mesh: with the watchdog line search no shear
    step needs more than 15 Newton iterations.  Measured (rim a_H/4): 263 iterations in all,
    at most 11 per shear step; the monotone line search (solver.watchdog = 0) needs 389, and
    up to 23 per shear step because it crawls with step 1/16 after stick/slip changes."""
    rec = sm.run_case("nu_0.4999", tmp_path, rim_factor=4.0)
    assert rec["passed"], rec["reason"]
    from mfemcontact.io.output import read_history

    rows = read_history(tmp_path / "nu_0.4999" / "history.csv")
    shear = [int(r["newton_its"]) for r in rows if r["phase"] == "shear"]
    assert max(shear) <= 15, shear
    assert rec["cutbacks"] == 0


def test_the_sweep_lists_every_matrix_case():
    """scenes/sweeps/stability_matrix.toml runs the matrix's scenes (the published-size cases
    apart, they are for the driver)."""
    import tomllib

    sweep = tomllib.loads((ROOT / "scenes" / "sweeps" / "stability_matrix.toml").read_text())
    names = [c["name"] for c in sweep["case"]]
    assert sorted(names) == sorted(c for c in sm.CASES if c not in sm.FINE)
    assert all(c["scene"] == f"../stability/{c['name']}.toml" for c in sweep["case"])


def test_the_driver_keeps_rows_another_driver_wrote_meanwhile(tmp_path, monkeypatch):
    """Two drivers on one table: the rows another one writes while a case runs survive this
    one's write (the kept rows are read just before writing, not when the driver starts)."""
    import csv

    from mfemcontact.io.output import write_table

    table = tmp_path / "table.csv"

    def row(case, steps):
        return {c: "" for c in sm.COLUMNS} | dict(case=case, passed=True, steps=steps, wall_s=1.0, reason="")

    write_table(table, [row("P_0.05", 1)], sm.COLUMNS)

    def run_case(name, out, rim_factor):  # meanwhile another driver writes its row
        write_table(table, [row("P_0.05", 1), row("P_4", 2)], sm.COLUMNS)
        return row(name, 3)

    monkeypatch.setattr(sm, "run_case", run_case)
    sm.main(["--cases", "large_steps", "--table", str(table), "--out", str(tmp_path / "runs")])
    with open(table, newline="") as fh:
        got = {r["case"]: r["steps"] for r in csv.DictReader(fh)}
    assert got == {"P_0.05": "1", "P_4": "2", "large_steps": "3"}
