"""drivers/time_step_study.py: the scene of each step size and the fit over the sequence."""

from __future__ import annotations

import math

import pytest

from conftest import script_module


def _driver():
    return script_module("drivers/time_step_study.py")


def test_every_shear_step_is_dt_and_the_rest_is_the_resolution_case():
    ts = _driver()
    import resolution_study as rs

    case = rs.setting_case(0.27, "p1x2")
    for dt in (0.3, 0.0375):
        over = ts.overrides(case, dt)
        assert over["loading.dt_max"] == over["loading.dt_initial"] == dt
        assert over["loading.dt_release"] == min(0.05, dt)
        assert {k: v for k, v in over.items() if not k.startswith("loading.dt_")} == \
            {k: v for k, v in case.overrides().items() if not k.startswith("loading.dt_")}
    sc = ts.overrides(case, 0.0375)
    from mfemcontact.io.scene import load_scene

    scene = load_scene(rs.study_scene(0.27), sc)  # a valid scene (dt_min <= dt_initial <= dt_max)
    assert scene.loading.dt_max == 0.0375


def test_the_fit_recovers_a_first_order_step_error():
    ts = _driver()
    dts = [0.3, 0.15, 0.075]
    rows = [dict(status="ok", dt_s=dt, ds_mm=0.43 + 0.1 * dt, As_over_A0=0.72 - 0.02 * dt, Qs=0.80 + 0.05 * dt)
            for dt in dts]
    rows.append(dict(status="missing", dt_s=0.0375))
    out = {f["quantity"]: f for f in ts.fit(rows)}
    assert out["Qs"]["rate"] == pytest.approx(1.0)
    assert out["Qs"]["richardson"] == pytest.approx(0.80)
    assert out["As_over_A0"]["study_off"] == pytest.approx(-0.02 * 0.3)
    assert out["ds_mm"]["finest_off"] == pytest.approx(0.1 * 0.075)
    two = ts.fit(rows[:2])  # two levels: no observed rate, extrapolated at rate 1
    assert math.isnan(two[0]["rate"]) and two[0]["richardson"] == pytest.approx(0.43)
    growing = [dict(status="ok", dt_s=dt, ds_mm=0.44, As_over_A0=0.73, Qs=q) for dt, q in zip(dts, (0.853, 0.851, 0.842))]
    q = {f["quantity"]: f for f in ts.fit(growing)}["Qs"]  # differences that grow as dt falls
    assert math.isnan(q["rate"]) and math.isnan(q["richardson"])
    slow = [dict(status="ok", dt_s=dt, ds_mm=0.44, As_over_A0=a, Qs=0.8) for dt, a in zip((0.3, 0.075, 0.0375),
                                                                                          (0.7103, 0.7279, 0.7349))]
    a = {f["quantity"]: f for f in ts.fit(slow)}["As_over_A0"]  # rate 0.21: not asymptotic
    assert math.isnan(a["rate"]) and math.isnan(a["richardson"])


def test_a_bad_step_is_one_error_line(capsys):
    ts = _driver()
    assert ts.main(["--dt", "0.3", "-1", "--table-only"]) == 2
    err = capsys.readouterr().err
    assert "--dt" in err and "(0, 1]" in err and "Traceback" not in err


def test_a_call_with_some_steps_keeps_the_rows_of_the_others(tmp_path):
    ts = _driver()
    from mfemcontact.io.output import write_table

    path = tmp_path / "t.csv"
    write_table(path, [dict(case="c", dt_s=0.3, status="ok", Qs=0.85), dict(case="c", dt_s=0.075, status="missing")],
                ts.COLUMNS)
    rows = ts.merged(path, [dict(case="c", dt_s=0.075, status="ok", Qs=0.84), dict(case="c", dt_s=0.15, status="ok", Qs=0.845)])
    assert [float(r["dt_s"]) for r in rows] == [0.3, 0.15, 0.075]
    assert [r["status"] for r in rows] == ["ok"] * 3 and float(rows[-1]["Qs"]) == 0.84


def test_a_resolution_run_whose_steps_were_all_dt_is_the_run_at_dt(tmp_path):
    ts = _driver()
    import json

    from mfemcontact.io.output import HISTORY_COLUMNS, write_table

    def run(dts, zone):
        folder = tmp_path / f"r{len(list(tmp_path.iterdir()))}"
        folder.mkdir()
        from mfemcontact.io.summary import RELEASE_COLUMNS

        base = {c: 1.0 for c in RELEASE_COLUMNS}
        rows = [dict(base, phase="normal", dt=0.0, d=0.0, n_zone=float("nan"))] + \
            [dict(base, phase="shear", dt=dt, d=1e-5 * (k + 1), n_zone=z) for k, (dt, z) in enumerate(zip(dts, zone))]
        write_table(folder / "history.csv", rows, HISTORY_COLUMNS)
        (folder / "cost.json").write_text(json.dumps({"status": "ok"}))
        return folder

    assert ts.steps_were(run([0.15, 0.15, 0.05, 0.05, 0.2], [9, 5, 2, 0, 0]), 0.15, 0.05)  # after the release: any
    assert not ts.steps_were(run([0.15, 0.225, 0.05, 0.05], [9, 5, 2, 0]), 0.15, 0.05)  # the controller grew it
    assert not ts.steps_were(run([0.15, 0.15], [9, 5]), 0.15, 0.05)  # no release
    assert not ts.steps_were(tmp_path / "none", 0.15, 0.05)
