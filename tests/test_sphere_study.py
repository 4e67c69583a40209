"""drivers/sphere_study.py: the friction law of the study cases and the comparison of two laws."""

from __future__ import annotations

from pathlib import Path

import pytest

from mfemcontact.costs import claim
from mfemcontact.io.output import HISTORY_COLUMNS, read_history, write_table

from conftest import script_module


def _driver():
    return script_module("drivers/sphere_study.py")


def test_coulomb_orowan_changes_the_friction_law_and_nothing_else():
    st = _driver()
    tresca = st.study_scene(0.27, "neo-hookean")
    co = st.study_scene(0.27, "neo-hookean", "coulomb-orowan", 10.0)
    assert tresca.effects.friction == "tresca" and co.effects.friction == "coulomb-orowan"
    assert co.effects.friction_coefficient == 10.0
    assert co.effects.shear_strength == tresca.effects.shear_strength  # the same sigma
    assert co.discretisation == tresca.discretisation and co.loading == tresca.loading
    assert co.material == tresca.material


def test_bad_friction_coefficient_is_one_error_line(capsys):
    st = _driver()
    rc = st.main(["--friction", "coulomb-orowan", "--friction-coefficient", "-1", "--summary-only",
                  "--out", "/nonexistent"])
    err = capsys.readouterr().err
    assert rc == 2 and "effects.friction_coefficient" in err and "(0, inf)" in err and "Traceback" not in err


def _history(folder: Path, As: float, Qs: float, ds: float, zone: bool = True) -> None:
    """A normal row (A = 1) and four shear rows; gross sliding (no sticking node) at d = ds,
    and the stick zone gone there too (n_zone 75, 50, 0: its line reaches 0 at ds; without the
    column if not ``zone``)."""
    base = dict(t=0.0, d=0.0, Q=0.0, A=1.0, n_contact=100, n_stick=100, phase="normal", l_par=1.0,
                l_perp=1.0, lift=0.0, lay=0.0, dil=0.0, comp=0.0, total=0.0, global_lift=0.0)
    rows = [base,
            dict(base, d=0.25 * ds, Q=0.25 * Qs, A=0.25 * (3 + As), n_stick=75, n_zone=75, phase="shear"),
            dict(base, d=0.5 * ds, Q=0.5 * Qs, A=0.5 * (1 + As), n_stick=50, n_zone=50, phase="shear"),
            dict(base, d=ds, Q=Qs, A=As, n_stick=0, n_zone=0, phase="shear"),
            dict(base, d=1.2 * ds, Q=Qs, A=As, n_stick=0, n_zone=0, phase="shear")]
    folder.mkdir(parents=True)
    cols = HISTORY_COLUMNS if zone else [c for c in HISTORY_COLUMNS if c != "n_zone"]
    write_table(folder / "history.csv", [{c: r.get(c, "") for c in cols} for r in rows], cols)


def test_the_comparison_reads_both_laws_static_points(tmp_path):
    st = _driver()
    cases = [(0.27, "neo-hookean"), (2.12, "neo-hookean")]
    tresca, co = tmp_path / "tresca", tmp_path / "co"
    _history(st.case_dir(tresca, 0.27, "neo-hookean"), 0.80, 1.00, 0.48e-3)
    _history(st.case_dir(co, 0.27, "neo-hookean"), 0.78, 0.96, 0.45e-3)
    _history(st.case_dir(tresca, 2.12, "neo-hookean"), 0.85, 4.0, 1.0e-3)  # no Coulomb-Orowan run
    rows, paths = st.compare_laws(cases, co, tresca, 10.0)
    assert len(rows) == 1 and paths[0].exists() and paths[1].stat().st_size > 1000
    r = rows[0]
    assert r["As_over_A0_tresca"] == pytest.approx(0.80) and r["As_over_A0_co"] == pytest.approx(0.78)
    assert r["dAs_over_A0"] == pytest.approx(-0.02) and r["dQs_rel"] == pytest.approx(-0.04)
    assert r["dds"] == pytest.approx(-0.03e-3)
    assert len(read_history(paths[0])) == 1


def test_the_study_summary_reads_the_static_point_where_the_stick_zone_is_gone(tmp_path):
    """Zone reading: a stick zone of 80 nodes at d = 0.1 and 40 at 0.2 mm is gone at 0.3 mm (the
    count's line), between the steps at 0.2 and 0.4 mm; the first-slip reading takes the step at
    0.4 mm.  Q and A are linear in d, so the zone reading is exact on them."""
    from mfemcontact.io.summary import summary_row

    base = dict(t=0.0, d=0.0, Q=0.0, A=1.0, n_contact=100, n_stick=100, phase="normal", l_par=1.0,
                l_perp=1.0, lift=0.0, lay=0.0, dil=0.0, comp=0.0, total=0.0, global_lift=0.0)
    rows = [base] + [dict(base, d=d, Q=2.0 * d, A=1.0 - 0.5 * d, n_stick=n, n_zone=z, phase="shear")
                     for d, n, z in ((0.1, 90, 80), (0.2, 60, 40), (0.4, 0, 0), (0.5, 0, 0))]
    z = summary_row(rows, 0.27, "neo-hookean", reading="zone")
    f = summary_row(rows, 0.27, "neo-hookean", reading="first_slip")
    assert z["ds"] == pytest.approx(0.3) and z["Qs"] == pytest.approx(0.6) and z["As_over_A0"] == pytest.approx(0.85)
    assert f["ds"] == pytest.approx(0.4) and f["Qs"] == pytest.approx(0.8)
    with pytest.raises(ValueError, match="reading must be one of"):
        summary_row(rows, 0.27, "neo-hookean", reading="1pct")


def test_a_history_without_zone_counts_is_one_error_line_naming_the_other_reading(tmp_path, capsys):
    st = _driver()
    _history(st.case_dir(tmp_path, 0.27, "neo-hookean"), 0.80, 1.00, 0.48e-3, zone=False)
    args = ["--summary-only", "--loads", "0.27", "--models", "neo-hookean", "--out", str(tmp_path),
            "--summary", str(tmp_path / "summary.csv")]
    assert st.main(args) == 2
    err = capsys.readouterr().err
    assert "n_zone" in err and "--reading first_slip" in err and "Traceback" not in err
    assert st.main(args + ["--reading", "first_slip"]) == 0
    row = read_history(tmp_path / "summary.csv")[0]
    assert row["As_over_A0"] == pytest.approx(0.80) and row["ds"] == pytest.approx(0.48e-3)


def test_a_mesh_setting_is_the_resolution_studys_case_of_that_load():
    """--mesh p1x1: p = 1 at the published rim size (13 um at 0.27 N, 25 um at 2.12 N, scaled
    with a_H between), the material and the friction untouched; coarse is the scene itself."""
    st = _driver()
    coarse = st.study_scene(0.27, "mooney-rivlin")
    assert st.study_scene(0.27, "mooney-rivlin", mesh="coarse") == coarse
    h = {}
    for load in (0.27, 0.55, 1.65, 2.12):
        sc = st.study_scene(load, "mooney-rivlin", mesh="p1x1")
        assert sc.material == st.study_scene(load, "mooney-rivlin").material and sc.effects == coarse.effects
        assert sc.discretisation.order == 1 and sc.discretisation.locking == "fbar"
        assert sc.loading.gross_sliding == "stick_zone"
        h[load] = sc.discretisation.rim_element_size / sc.hertz_radius
    assert st.study_scene(0.27, "linear", mesh="p1x1").discretisation.rim_element_size == pytest.approx(13e-6)
    assert st.study_scene(2.12, "linear", mesh="p1x1").discretisation.rim_element_size == pytest.approx(25e-6)
    assert st.study_scene(0.55, "linear", mesh="p1x1").discretisation.rim_element_size == pytest.approx(
        13e-6 * st.study_scene(0.55, "linear").hertz_radius / coarse.hertz_radius, rel=1e-3)  # (to 0.01 um)
    sc = st.study_scene(2.12, "neo-hookean", mesh="p2x2")
    assert sc.discretisation.order == 2 and sc.discretisation.rim_element_size == pytest.approx(100e-6)


def test_a_killed_case_resumes_and_a_checkpoint_of_another_scene_runs_afresh(tmp_path, monkeypatch):
    import sphere_shear
    from mfemcontact.errors import InputError

    st = _driver()
    calls = []

    def fake_run(scene, folder, progress=True, resume=False):
        calls.append(resume)
        if resume and len(calls) == 1:
            raise InputError("--resume", "ck", "the checkpoint belongs to a different scene (x)")
        raise RuntimeError("stop")  # (recorded as a failed case)

    monkeypatch.setattr(sphere_shear, "run", fake_run)
    st.run_cases([(0.27, "neo-hookean")], tmp_path)
    assert calls == [True, False]  # resumed first, afresh after the refusal
    st.run_cases([(0.27, "neo-hookean")], tmp_path, force=True)
    assert calls[-1] is False and "stop" in (tmp_path / "P0.27_neohookean" / "error.txt").read_text()


def test_a_finished_resolution_run_of_the_same_scene_is_adopted_not_run(tmp_path, monkeypatch):
    import json

    st = _driver()  # (puts drivers/ on the path)
    import resolution_study as rs
    import sphere_shear

    monkeypatch.setattr(sphere_shear, "run", lambda *a, **k: (_ for _ in ()).throw(RuntimeError("ran")))
    runs, out = tmp_path / "resolution", tmp_path / "sphere"
    scene = st.study_scene(0.27, "neo-hookean", mesh="p1x1")
    src = runs / rs.setting_case(0.27, "p1x1").label
    src.mkdir(parents=True)
    (src / "history.csv").write_text("t\n0\n")
    (src / "run.json").write_text(json.dumps(dict(status="ok", scene=scene.to_dict())))
    st.run_cases([(0.27, "neo-hookean")], out, mesh="p1x1", runs=runs)
    dst = st.case_dir(out, 0.27, "neo-hookean")
    assert (dst / "history.csv").read_text() == "t\n0\n" and st.finished(dst, scene)
    # another scene (the coarse mesh), another model, or an unfinished run: run, not adopted
    assert not st.adopt_resolution_run(tmp_path / "x", st.study_scene(0.27, "neo-hookean"), 0.27, "coarse", runs)
    other = st.study_scene(0.27, "mooney-rivlin", mesh="p1x1")
    assert not st.adopt_resolution_run(tmp_path / "y", other, 0.27, "p1x1", runs)
    (src / "run.json").write_text(json.dumps(dict(status="running", scene=scene.to_dict())))
    st.run_cases([(0.27, "neo-hookean")], tmp_path / "again", mesh="p1x1", runs=runs)
    assert "ran" in (st.case_dir(tmp_path / "again", 0.27, "neo-hookean") / "error.txt").read_text()


def test_the_band_check_flags_a_rim_that_left_the_band(tmp_path, monkeypatch, capsys):
    import numpy as np

    from mfemcontact.io import summary

    st = _driver()
    folder = tmp_path / "P0.27_mooneyrivlin"
    (folder / "surface").mkdir(parents=True)
    np.savez(folder / "surface" / "reference.npz", x=np.zeros(1))
    base = dict(t=0.0, d=0.0, Q=0.0, A=1.0, n_contact=10, n_stick=10, phase="normal", l_par=1.0, l_perp=1.0,
                lift=0.0, lay=0.0, dil=0.0, comp=0.0, total=0.0, global_lift=0.0)
    rows = [base] + [dict(base, d=d, t=d / 1e-4, phase="shear", n_zone=n) for d, n in ((1e-4, 5), (2e-4, 2), (3e-4, 0))]
    write_table(folder / "history.csv", rows, HISTORY_COLUMNS)
    aH = st.study_scene(0.27, "mooney-rivlin").hertz_radius
    seen = []
    for lo, inside in ((0.6, True), (0.5, False)):  # the band at 0.27 N is 1 -+ 0.45
        monkeypatch.setattr(summary, "rim_path", lambda f, r, last, lo=lo: (seen.append(last) or (lo * aH, 1.1 * aH)))
        out = st.band_check([(0.27, "mooney-rivlin")], tmp_path, "p1x1")
        assert out[0]["inside"] is inside and out[0]["band"] == 0.45
    assert seen == [3, 3]  # the rim's path up to the row after the zone's release
    assert "left the band" in capsys.readouterr().out
    assert read_history(tmp_path / "band_check.csv")[0]["rim_lo_over_aH"] == pytest.approx(0.5)


def test_the_step_rule_is_the_resolution_studys_and_adopts_its_run(tmp_path, capsys):
    import json

    st = _driver()
    import resolution_study as rs

    over = st.mesh_overrides(0.27, "p1x1", rs.STEP_TRAVEL)
    assert over == rs.setting_case(0.27, "p1x1", travel=rs.STEP_TRAVEL).overrides()
    assert over["loading.dt_max"] == over["loading.dt_initial"] == 0.0375
    assert "loading.dt_max" not in st.mesh_overrides(0.27, "p1x1")
    scene = st.study_scene(0.27, "neo-hookean", mesh="p1x1", travel=rs.STEP_TRAVEL)
    runs = tmp_path / "runs"
    src = runs / "P0.27_p1_h13um_dt0.0375"
    src.mkdir(parents=True)
    (src / "run.json").write_text(json.dumps(dict(status="ok", scene=scene.to_dict())))
    assert st.adopt_resolution_run(tmp_path / "a", scene, 0.27, "p1x1", runs, rs.STEP_TRAVEL)
    assert not st.adopt_resolution_run(tmp_path / "b", st.study_scene(0.27, "neo-hookean", mesh="p1x1"), 0.27,
                                       "p1x1", runs)  # the controller's steps: another run
    assert st.main(["--step-travel", "--mesh", "coarse", "--summary-only"]) == 2
    err = capsys.readouterr().err
    assert "--step-travel" in err and "Traceback" not in err


def test_a_case_still_running_is_left_out_of_the_summary_and_the_figures(tmp_path, capsys):
    import json

    st = _driver()
    _history(st.case_dir(tmp_path, 0.27, "neo-hookean"), 0.80, 1.00, 0.48e-3)
    _history(st.case_dir(tmp_path, 0.27, "linear"), 0.95, 1.10, 0.60e-3)
    (st.case_dir(tmp_path, 0.27, "linear") / "run.json").write_text(json.dumps({"status": "running"}))
    (st.case_dir(tmp_path, 0.27, "neo-hookean") / "run.json").write_text(json.dumps({"status": "ok"}))
    args = ["--summary-only", "--loads", "0.27", "--models", "neo-hookean", "linear", "--out", str(tmp_path),
            "--summary", str(tmp_path / "summary.csv")]
    assert st.main(args) == 0
    rows = read_history(tmp_path / "summary.csv")
    assert [r["model"] for r in rows] == ["neohookean"]
    assert "P0.27_linear: run.json says 'running', left out" in capsys.readouterr().out


def test_the_unfinished_cases_are_dealt_over_the_ranks(tmp_path, monkeypatch):
    """With the first of three cases finished, two ranks get one unfinished case each and the
    second rank the last one, not the finished one's turn."""
    import json

    import sphere_shear

    st = _driver()
    cases = [(0.27, "neo-hookean"), (0.27, "linear"), (0.55, "neo-hookean")]
    done = st.case_dir(tmp_path, *cases[0])
    done.mkdir(parents=True)
    (done / "run.json").write_text(json.dumps({"status": "ok", "scene": st.study_scene(*cases[0]).to_dict()}))
    assert st.finished(done, st.study_scene(*cases[0]))
    ran = {0: [], 1: []}
    for rank in (0, 1):
        def fake_run(scene, folder, progress=True, resume=False, rank=rank):
            ran[rank].append(folder.name)
            raise RuntimeError("stop")

        monkeypatch.setattr(sphere_shear, "run", fake_run)
        st.run_cases(cases, tmp_path, rank=rank, size=2)
    assert ran == {0: ["P0.27_linear"], 1: ["P0.55_neohookean"]}


def test_a_run_of_some_cases_keeps_the_other_finished_cases_in_the_summary(tmp_path):
    st = _driver()
    _history(st.case_dir(tmp_path, 0.27, "neo-hookean"), 0.80, 1.00, 0.48e-3)
    _history(st.case_dir(tmp_path, 2.12, "linear"), 0.95, 4.6, 1.2e-3)
    args = ["--summary-only", "--loads", "2.12", "--models", "linear", "--out", str(tmp_path),
            "--summary", str(tmp_path / "summary.csv")]
    assert st.main(args) == 0
    rows = read_history(tmp_path / "summary.csv")
    assert [(r["load_N"], r["model"]) for r in rows] == [(0.27, "neohookean"), (2.12, "linear")]


def test_a_case_another_process_runs_or_has_finished_is_not_run_twice(tmp_path, monkeypatch, capsys):
    """A second invocation beside a running study: the case whose folder lock another process
    holds is skipped, one that another process finished after this one's start is skipped, the
    rest run; the lock is released after each case."""
    import json

    from filelock import FileLock

    st = _driver()
    import sphere_shear
    cases = [(0.27, "neo-hookean"), (0.27, "linear"), (0.55, "neo-hookean")]
    held = st.case_dir(tmp_path, *cases[0])
    other = claim(held)  # another process's claim (a second lock on the file conflicts)
    assert other is not None and claim(held) is None
    ran = []

    def fake_run(scene, folder, progress=True, resume=False):
        ran.append(folder.name)
        if folder.name == "P0.27_linear":  # meanwhile, another process finishes the third case
            done = st.case_dir(tmp_path, *cases[2])
            done.mkdir(parents=True, exist_ok=True)
            (done / "run.json").write_text(json.dumps({"status": "ok", "scene": st.study_scene(*cases[2]).to_dict()}))
        raise RuntimeError("stop")

    monkeypatch.setattr(sphere_shear, "run", fake_run)
    st.run_cases(cases, tmp_path)
    assert ran == ["P0.27_linear"]
    out = capsys.readouterr().out
    assert "P = 0.27 N neo-hookean: another process is running it, skipped" in out
    assert "P = 0.55 N neo-hookean: finished by another process, skipped" in out
    lock = FileLock(st.case_dir(tmp_path, *cases[1]) / ".running.lock")
    lock.acquire(timeout=0)  # released after its case
    lock.release()
    other.release()
    assert claim(held) is not None  # free again once its holder lets go


def test_a_fixed_shear_step_is_the_time_step_studys_case_and_a_bad_one_is_one_error_line(tmp_path, capsys):
    """--dt 0.15 at p1x1: every shear step 0.15 s (dt_initial = dt_max), the release cap 0.05 s;
    the 2.12 N neo-Hookean scene is the time-step study's run of that step, in its folder, so a
    finished one is adopted.  --dt with the coarse mesh or with --step-travel, or out of range,
    is refused with one line."""
    import json

    st = _driver()
    import resolution_study as rs
    import time_step_study as ts
    scene = st.study_scene(2.12, "neo-hookean", mesh="p1x1", dt=0.15)
    assert scene.loading.dt_max == pytest.approx(0.15) and scene.loading.dt_initial == pytest.approx(0.15)
    assert scene.loading.dt_release == pytest.approx(0.05)
    case = rs.setting_case(2.12, "p1x1")
    assert scene.to_dict() == st.study_scene(2.12, "neo-hookean").with_overrides(ts.overrides(case, 0.15)).to_dict()
    runs = tmp_path / "runs"
    src = ts.folder_of(runs, case, 0.15)
    assert src.name == "P2.12_p1_h25um_dt0.15" == rs.setting_case(2.12, "p1x1", dt=0.15).label
    src.mkdir(parents=True)
    (src / "run.json").write_text(json.dumps(dict(status="ok", scene=scene.to_dict())))
    assert st.adopt_resolution_run(tmp_path / "a", scene, 2.12, "p1x1", runs, dt=0.15)
    assert not st.adopt_resolution_run(tmp_path / "b", st.study_scene(2.12, "neo-hookean", mesh="p1x1"), 2.12,
                                       "p1x1", runs)  # the controller's steps: another run
    for bad in (["--dt", "0.15", "--mesh", "coarse"], ["--dt", "0.15", "--step-travel"], ["--dt", "-1"],
                ["--dt", "5"]):
        assert st.main(bad + ["--summary-only"]) == 2
        err = capsys.readouterr().err
        assert "--dt" in err and "Traceback" not in err
    with pytest.raises(ValueError, match="not both"):
        rs.setting_case(2.12, "p1x1", travel=0.5, dt=0.15)


def _controller_rows(steps, its=7, zone_end=None):
    """A history: the normal phase, then shear rows of the given steps (s) at 0.1 mm/s, the
    stick zone shrinking to 0 at the last row."""
    base = dict(t=0.0, d=0.0, Q=0.0, A=1.0, n_contact=10, n_stick=10, phase="normal", l_par=1.0, l_perp=1.0,
                lift=0.0, lay=0.0, dil=0.0, comp=0.0, total=0.0, global_lift=0.0, cutbacks=0, newton_its=4, dt=0.0)
    rows, t = [base], 0.0
    n = len(steps)
    for k, dt in enumerate(steps):
        t += dt
        rows.append(dict(base, t=t, d=1e-4 * t, phase="shear", dt=dt, newton_its=its,
                         n_zone=max(0, 3 * (n - 1 - k)), n_stick=max(0, 3 * (n - 1 - k))))
    return rows


def test_a_controller_run_that_stepped_as_the_fixed_step_would_is_that_run_up_to_its_static_point():
    st = _driver()
    ok = _controller_rows([0.15] * 6 + [0.05, 0.05])
    end, why = st.fixed_step_path(ok, 0.15, 0.05, 5)
    assert end == len(ok) - 1 and why == ""
    tail = ok + [dict(ok[-1], t=ok[-1]["t"] + 0.2, d=ok[-1]["d"] + 2e-5, dt=0.2)]  # after the static point
    assert st.fixed_step_path(tail, 0.15, 0.05, 5)[0] == len(ok) - 1
    grown = _controller_rows([0.15] * 3 + [0.225] * 3 + [0.05])
    assert st.fixed_step_path(grown, 0.15, 0.05, 5) == (None, "a step of 0.225 s at d = 0.0675 mm")
    easy = _controller_rows([0.15] * 6 + [0.05], its=5)  # the next proposals grew: hidden by the cap
    assert "easy step" in st.fixed_step_path(easy, 0.15, 0.05, 5)[1]
    cut = _controller_rows([0.15] * 6 + [0.05])
    cut[3]["cutbacks"] = 1
    assert "cut-back" in st.fixed_step_path(cut, 0.15, 0.05, 5)[1]
    assert "a step of 0.15 s" in st.fixed_step_path(_controller_rows([0.15, 0.05, 0.15, 0.05]), 0.15, 0.05, 5)[1]
    never = _controller_rows([0.15] * 4)
    never[-1]["n_zone"] = 2
    assert st.fixed_step_path(never, 0.15, 0.05, 5)[0] is None


def test_with_a_fixed_step_the_controllers_run_of_that_path_is_adopted_with_its_provenance(tmp_path, monkeypatch):
    import json

    import sphere_shear

    st = _driver()
    monkeypatch.setattr(sphere_shear, "run", lambda *a, **k: (_ for _ in ()).throw(RuntimeError("ran")))
    ctl, out = tmp_path / "sphere", tmp_path / "sphere_dt0.15"
    for model, its in (("neo-hookean", 7), ("linear", 5)):  # the linear run's steps were easy: not adopted
        src = st.case_dir(ctl, 0.27, model)
        src.mkdir(parents=True)
        write_table(src / "history.csv", _controller_rows([0.15] * 6 + [0.05, 0.05], its=its), HISTORY_COLUMNS)
        (src / "run.json").write_text(json.dumps(dict(status="ok", scene=st.study_scene(0.27, model, mesh="p1x1")
                                                      .to_dict())))
        (src / "checkpoint.npz").write_text("x")
    cases = [(0.27, "neo-hookean"), (0.27, "linear")]
    partial = st.case_dir(out, 0.27, "neo-hookean") / "surface"  # a killed fixed-step run: replaced
    partial.mkdir(parents=True)
    (partial / "step_0099.npz").write_text("x")
    (partial.parent / "checkpoint.npz").write_text("x")
    st.run_cases(cases, out, mesh="p1x1", runs=tmp_path / "none", dt=0.15, controller_out=ctl)
    nh, lin = st.case_dir(out, 0.27, "neo-hookean"), st.case_dir(out, 0.27, "linear")
    fixed = st.study_scene(0.27, "neo-hookean", mesh="p1x1", dt=0.15)
    assert st.finished(nh, fixed) and not (nh / "checkpoint.npz").exists()
    assert not (nh / "surface").exists() and (nh / ".running.lock").exists()
    assert not st.finished(nh, st.study_scene(0.27, "neo-hookean", mesh="p1x1", dt=0.075))
    info = json.loads((nh / "run.json").read_text())
    assert info["scene"]["loading"]["dt_max"] != 0.15 and info["adopted_as"]["loading"]["dt_max"] == 0.15
    assert info["adopted_from"]["same_through_row"] == 8
    assert (nh / "history.csv").read_text() == (st.case_dir(ctl, 0.27, "neo-hookean") / "history.csv").read_text()
    assert "ran" in (lin / "error.txt").read_text()
    # another step, another scene, or no finished run: not adopted
    src = st.case_dir(ctl, 0.27, "neo-hookean")
    slower = st.study_scene(0.27, "neo-hookean", mesh="p1x1", dt=0.075)
    assert "differ" in st.adopt_controller_run(tmp_path / "x", slower, src, st.study_scene(0.27, "neo-hookean",
                                                                                          mesh="p1x1"), 0.075)
    other = st.study_scene(0.27, "mooney-rivlin", mesh="p1x1")
    assert "no finished run of" in st.adopt_controller_run(tmp_path / "y", fixed, src, other, 0.15)
    assert "differ" in st.adopt_controller_run(tmp_path / "z", st.study_scene(0.27, "mooney-rivlin", mesh="p1x1",
                                                                               dt=0.15),
                                               src, st.study_scene(0.27, "neo-hookean", mesh="p1x1"), 0.15)
    assert not (tmp_path / "x").exists() and not (tmp_path / "z").exists()


def test_with_a_fixed_step_the_resolution_studys_controller_run_of_the_setting_is_adopted(tmp_path, monkeypatch):
    """No study run with the controller's steps at the setting, but the resolution study's run of
    it (the neo-Hookean case, same scene) stepped as the fixed step: that one is adopted; the
    other models have no such source and run."""
    import json

    import resolution_study as rs
    import sphere_shear

    st = _driver()
    monkeypatch.setattr(sphere_shear, "run", lambda *a, **k: (_ for _ in ()).throw(RuntimeError("ran")))
    runs, ctl, out = tmp_path / "resolution", tmp_path / "sphere_p2x1", tmp_path / "sphere_p2x1_dt0.15"
    assert st.controller_sources(ctl, runs, 0.27, "linear", "p2x1") == [st.case_dir(ctl, 0.27, "linear")]
    srcs = st.controller_sources(ctl, runs, 0.27, "neo-hookean", "p2x1")
    assert srcs == [st.case_dir(ctl, 0.27, "neo-hookean"), runs / rs.setting_case(0.27, "p2x1").label]
    assert st.controller_sources(ctl, runs, 0.27, "neo-hookean", "coarse") == [st.case_dir(ctl, 0.27, "neo-hookean")]
    src = srcs[1]
    src.mkdir(parents=True)
    write_table(src / "history.csv", _controller_rows([0.15] * 6 + [0.05, 0.05], its=7), HISTORY_COLUMNS)
    (src / "run.json").write_text(json.dumps(dict(status="ok", scene=st.study_scene(0.27, "neo-hookean",
                                                                                    mesh="p2x1").to_dict())))
    st.run_cases([(0.27, "neo-hookean"), (0.27, "linear")], out, mesh="p2x1", runs=runs, dt=0.15,
                 controller_out=ctl)
    nh = st.case_dir(out, 0.27, "neo-hookean")
    assert st.finished(nh, st.study_scene(0.27, "neo-hookean", mesh="p2x1", dt=0.15))
    assert json.loads((nh / "run.json").read_text())["adopted_from"]["folder"] == str(src)
    assert "ran" in (st.case_dir(out, 0.27, "linear") / "error.txt").read_text()


def test_the_studys_own_step_rule_has_no_suffix_and_another_is_named(monkeypatch):
    st = _driver()
    for study_dt in (0.0, 0.15):
        monkeypatch.setattr(st, "STUDY_DT", study_dt)
        assert st.step_suffix("p1x1", None, study_dt)[0] == ""
        assert st.step_suffix("coarse", None, 0.0)[0] == ""  # the coarse mesh: the controller's steps
        assert st.step_suffix("p1x1", None, 0.075) == ("_dt0.075", ", every shear step 0.075 s")
        assert st.step_suffix("p1x1", 0.288, 0.0)[0] == "_t0.288"
    assert st.step_suffix("p1x1", None, 0.0) == ("_controller", ", the step controller's shear steps")
    monkeypatch.setattr(st, "STUDY_DT", 0.0)
    assert st.step_suffix("p1x1", None, 0.15)[0] == "_dt0.15"


def test_a_controller_run_on_the_fixed_steps_path_is_the_fixed_step_run_through_its_static_point(tmp_path):
    """The premise of the adoption, on the tiny demo scene: the controller with dt_max = 1 s
    that never grows its step (no step is easy) and the same scene with dt_max = dt_initial
    (the fixed step) compute the same history through the static point (fixed_step_path), to
    round-off; so does the summary read from them."""
    from conftest import assert_same_history, demo_scene
    from mfemcontact.io.summary import summary_row
    from mfemcontact.runner import run_contact

    st = _driver()
    base = {"loading.shear_distance": 0.8e-3, "discretisation.rim_element_size": 0.4e-3,
            "solver.newton_forcing": 0.0, "loading.dt_initial": 0.5, "loading.dt_release": 0.1,
            "solver.easy_iterations": 0, "output.checkpoint": False}
    runs = {}
    for name, dt_max in (("controller", 1.0), ("fixed", 0.5)):
        (tmp_path / name).mkdir()
        scene = demo_scene(tmp_path / name, f"adopt_{name}", {**base, "loading.dt_max": dt_max})
        assert run_contact(scene, tmp_path / name / "run", progress=False).status == "ok"
        runs[name] = read_history(tmp_path / name / "run" / "history.csv")
    end, why = st.fixed_step_path(runs["controller"], 0.5, 0.1, 0)
    assert why == "" and end is not None and any(r["dt"] == 0.1 for r in runs["controller"][:end + 1])
    for name in runs:
        write_table(tmp_path / f"{name}.csv", runs[name][:end + 1], HISTORY_COLUMNS)
    assert_same_history(tmp_path / "controller.csv", tmp_path / "fixed.csv", rtol=1e-10)
    a, b = (summary_row(runs[n], 0.27, "neohookean") for n in ("controller", "fixed"))
    assert a["ds"] == pytest.approx(b["ds"], rel=1e-10) and a["Qs"] == pytest.approx(b["Qs"], rel=1e-10)
