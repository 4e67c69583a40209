"""The resolution study's pieces: Richardson extrapolation on synthetic sequences, the
static point interpolated to the release of the last sticking node (synthetic rows and a
tiny run with the release step cap), and the driver's table (finished rows skipped,
killed runs resumed, a row written as each run ends)."""

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from mfemcontact.io.output import HISTORY_COLUMNS, read_history, write_table
from mfemcontact.richardson import observed_rate, oscillation, richardson
from mfemcontact.io.summary import release_point

from conftest import demo_scene_toml, script_module

ROOT = Path(__file__).resolve().parents[1]


def _driver():
    return script_module("drivers/resolution_study.py")


# -- Richardson ---------------------------------------------------------------------------------

def test_rate_and_limit_of_a_known_sequence():
    h = np.array([4.0, 2.0, 1.0, 0.5])
    q = 0.8 + 0.3 * h ** 1.7
    assert observed_rate(h, q) == pytest.approx(1.7, abs=1e-10)
    lim, rate = richardson(h[::-1], q[::-1])  # any order of the levels
    assert rate == pytest.approx(1.7, abs=1e-10) and lim == pytest.approx(0.8, abs=1e-12)


def test_rate_and_limit_of_a_sequence_with_unequal_refinement_ratios():
    h = np.array([0.3, 0.075, 0.0375])  # ratios 4 and 2 (the time-step study's steps)
    q = 0.5 + 0.2 * h ** 1.3
    assert observed_rate(h, q) == pytest.approx(1.3, rel=1e-8)
    assert richardson(h, q)[0] == pytest.approx(0.5, abs=1e-10)
    assert math.isnan(observed_rate(h, [0.5, 0.6, 0.55]))
    # four levels whose last difference grows again: no rate (the time-step study at 13 um)
    assert math.isnan(observed_rate([0.3, 0.15, 0.075, 0.0375], [0.7103, 0.7250, 0.7279, 0.7349]))


def test_two_levels_need_the_rate_and_an_oscillating_sequence_has_none():
    h = np.array([2.0, 1.0])
    q = 1.0 - 0.2 * h ** 2
    assert math.isnan(observed_rate(h, q))
    assert richardson(h, q, rate=2.0)[0] == pytest.approx(1.0, abs=1e-12)
    assert richardson(h, q, rate=1.0)[0] != pytest.approx(1.0, abs=1e-3)  # the wrong rate misses it
    assert math.isnan(richardson([4.0, 2.0, 1.0], [1.0, 1.1, 1.05])[0])
    assert oscillation([1.0, 4.0, 2.0], [1.05, 1.0, 1.1]) == (1.0, 1.1)  # any order of the levels
    assert oscillation([4.0, 2.0, 1.0], [1.0, 1.1, 1.15]) is None and oscillation(h, q) is None


# -- the static point ---------------------------------------------------------------------------

def _rows(d, n_stick, Q):
    base = dict(t=0.0, d=0.0, Q=0.0, A=1.0, n_contact=100, n_stick=100, phase="normal", l_par=1.0, l_perp=1.0,
                lift=0.0, lay=0.0, dil=0.0, comp=0.0, total=0.0, global_lift=0.0)
    rows = [base]
    for di, ni, qi in zip(d, n_stick, Q):
        rows.append(dict(base, t=di / 1e-4, d=di, Q=qi, A=1.0 - di, n_stick=ni, phase="shear"))
    return rows


def test_release_is_where_the_stick_count_line_reaches_zero():
    # stick fraction 1 - d/d_s (Cattaneo-Mindlin), d_s = 0.43 mm, sampled every 0.1 mm
    ds = 0.43e-3
    d = np.array([0.1, 0.2, 0.3, 0.4, 0.5]) * 1e-3
    n = np.maximum(0.0, 100 * (1 - d / ds))
    rows = _rows(d, n, Q=2.0 * d)
    s = release_point(rows)
    assert s["d"] == pytest.approx(ds, rel=1e-12)
    assert (s["d_lo"], s["d_hi"]) == pytest.approx((0.4e-3, 0.5e-3)) and s["d_err"] == pytest.approx(0.05e-3)
    assert s["Q"] == pytest.approx(2.0 * ds, rel=1e-12) and s["A"] == pytest.approx(1.0 - ds, rel=1e-12)


def test_release_with_a_stick_fraction_is_where_the_line_reaches_the_threshold():
    """static_stick_fraction f: gross sliding once n_stick <= f n_contact; the release is
    interpolated to n_stick = f n_contact; a stick count that never reaches zero (a patch
    that re-sticks) still has a static point with f > 0 and none without."""
    d = np.array([0.1, 0.2, 0.3, 0.4, 0.5]) * 1e-3
    n = [60, 40, 20, 8, 30]  # of 100 in contact; falls by 20 per 0.1 mm, crosses 10 at 0.35 mm
    rows = _rows(d, n, Q=2.0 * d)
    assert release_point(rows) is None
    s = release_point(rows, 0.1)
    assert s["d"] == pytest.approx(0.35e-3, rel=1e-12) and s["Q"] == pytest.approx(0.7e-3, rel=1e-12)
    assert (s["d_lo"], s["d_hi"]) == pytest.approx((0.3e-3, 0.4e-3))
    from mfemcontact.io.summary import sliding, static_point

    assert static_point(rows, 0.1) == 4 and sliding(100, 10, 0.1) and not sliding(100, 11, 0.1)
    assert not sliding(0, 0, 0.1)


def test_release_falls_back_to_the_midpoint_and_to_the_step_itself():
    d = np.array([0.1, 0.2, 0.3]) * 1e-3
    s = release_point(_rows(d, [5, 5, 0], Q=d))  # no falling stick count to extrapolate
    assert s["d"] == pytest.approx(0.25e-3)
    s = release_point(_rows(d[:1], [0], Q=d[:1]))  # slipping from the first shear step
    assert s["d"] == s["d_hi"] == s["d_lo"] == pytest.approx(0.1e-3)
    assert release_point(_rows(d, [5, 4, 3], Q=d)) is None


def test_release_step_cap_brackets_the_static_point(tmp_path):
    """A tiny run: the capped bracket is at most V dt_release wide and lies inside the
    uncapped step that crossed the static point (the histories agree before it)."""
    from mfemcontact.runner import run_contact
    from mfemcontact.io.scene import load_scene

    tiny = {"loading.shear_distance": 0.8e-3, "discretisation.rim_element_size": 0.4e-3}
    out = {}
    for cap in (0.0, 0.2):
        p = tmp_path / f"cap{cap}.toml"
        p.write_text(demo_scene_toml("release", {**tiny, "loading.dt_release": cap}))
        res = run_contact(load_scene(p), tmp_path / f"out{cap}", progress=False)
        assert res.status == "ok"
        out[cap] = release_point(res.history)
    coarse, fine = out[0.0], out[0.2]
    assert fine["d_hi"] - fine["d_lo"] <= 1e-4 * 0.2 * (1 + 1e-9)
    # the cap holds until the stick zone is gone too: its reading is bracketed by one capped step
    from mfemcontact.io import checkpoint
    from mfemcontact.io.summary import stick_zone_release

    zone = stick_zone_release(tmp_path / "out0.2" / "surface")
    assert zone is not None and zone["d_hi"] - zone["d_lo"] <= 1e-4 * 0.2 * (1 + 1e-9)
    # the stepper's own zone, in the history (n_zone), is the snapshots' zone
    from mfemcontact.io.output import read_history
    from mfemcontact.io.summary import stick_zone_release_history

    hist = read_history(tmp_path / "out0.2" / "history.csv")
    from_history = stick_zone_release_history(hist)  # (d written to 12 digits)
    assert from_history == {k: pytest.approx(v, rel=1e-9, abs=1e-15) for k, v in zone.items()}
    assert all(math.isnan(r["n_zone"]) for r in hist if r["phase"] == "normal")
    n = [r["n_zone"] for r in hist if r["phase"] == "shear"]
    assert n[0] > 0 and all(b <= a for a, b in zip(n, n[1:]))  # the zone only shrinks
    ck = checkpoint.read(tmp_path / "out0.2" / "checkpoint.npz")  # both kept for a resume
    assert ck["releasing"] is True and not np.asarray(ck["stick_zone"]).any()
    assert coarse["d_hi"] - coarse["d_lo"] > fine["d_hi"] - fine["d_lo"]
    assert coarse["d_lo"] - 1e-12 <= fine["d_lo"] <= fine["d"] <= fine["d_hi"] <= coarse["d_hi"] + 1e-12
    rs = _driver()  # the driver's row of that run; a Hertz radius 10 x too large puts the rim outside its band
    aH = load_scene(tmp_path / "cap0.2.toml").hertz_radius
    driver = release_point(read_history(tmp_path / "out0.2" / "history.csv"), rs.STICK_FRACTION)
    assert driver["d"] <= fine["d"]  # at most 1 % of the nodes sticking: no later than none
    for a, status in ((aH, None), (10 * aH, "rim leaves the band")):
        row = rs.result_row(rs.Case(0.27, 1, 0.4e-3, a), dict(status="ok"), tmp_path / "out0.2")
        assert row["ds"] == pytest.approx(driver["d"]) and row["Qs"] == pytest.approx(driver["Q"])
        assert status is None or row["status"] == status
        # the area within the contact line: the contact area plus the enclosed separations
        assert row["As_enclosed_over_A0_zone"] >= row["As_over_A0_zone"] * (1 - 1e-12)


# -- the driver's table ---------------------------------------------------------------------------

class FakeRuns:
    """run_case stand-in: writes a history reaching gross sliding and records its calls;
    ``kill`` = label of a case whose run is killed (KeyboardInterrupt) before it ends."""

    def __init__(self, kill=None):
        self.calls, self.kill = [], kill

    def __call__(self, scene, folder, overrides, resume=False):
        folder = Path(folder)
        self.calls.append((folder.name, resume))
        if folder.name == self.kill:
            self.kill = None
            raise KeyboardInterrupt
        folder.mkdir(parents=True, exist_ok=True)
        h = overrides["discretisation.rim_element_size"]
        rows = _rows(np.array([0.1, 0.2, 0.3]) * 1e-3, [50, 20, 0], Q=np.array([1.0, 1.5, 1.6]) + h)
        write_table(folder / "history.csv", rows, HISTORY_COLUMNS)
        (folder / "run.json").write_text('{"n_contact_nodes": 7}')
        return dict(status="ok", n_unknowns=int(1e-3 / h), n_steps=len(rows), newton_its=9, wall_s=1.0,
                    cpu_s=1.5, peak_MB=100.0)


def test_table_rows_as_runs_end_finished_skipped_killed_resumed(tmp_path):
    rs = _driver()
    todo = [rs.Case(0.27, 1, 26e-6, 0.924e-3), rs.Case(0.27, 1, 13e-6, 0.924e-3)]
    table, runs = tmp_path / "table.csv", tmp_path / "runs"
    fake = FakeRuns(kill=todo[1].label)
    with pytest.raises(KeyboardInterrupt):
        rs.run_study(todo, table, runs, run_case=fake)
    rows = read_history(table)  # the first run's row was written before the second was killed
    assert [r["case"] for r in rows] == [todo[0].label] and rows[0]["status"] == "ok"
    assert set(rs.COLUMNS) <= set(rows[0]) and rows[0]["n_contact_nodes"] == 7
    # the stick line through 49, 19 of the threshold (1 % of 100 nodes) crosses it at d = 0.2 + 0.1 * 19/30 mm
    assert rows[0]["As_over_A0"] == pytest.approx(1 - (0.2e-3 + 0.1e-3 * 19 / 30))
    rs.run_study(todo, table, runs, run_case=fake)
    assert fake.calls[-1] == (todo[1].label, True)  # the killed run again, from its checkpoint
    assert todo[0].label not in [c for c, _ in fake.calls[2:]]  # the finished row is not run again
    rows = read_history(table)
    assert sorted(r["h_rim_um"] for r in rows) == [13, 26] and all(r["status"] == "ok" for r in rows)
    n = len(fake.calls)
    rs.run_study(todo, table, runs, run_case=fake, max_unknowns=10,
                 sizes={c.label: dict(n_unknowns=100) for c in todo})
    assert len(fake.calls) == n and len(read_history(table)) == 2


def test_a_case_another_invocation_runs_is_skipped_and_the_table_keeps_both_rows(tmp_path):
    from mfemcontact.costs import claim

    rs = _driver()
    todo = [rs.Case(0.27, 1, 26e-6, 0.924e-3), rs.Case(0.27, 1, 13e-6, 0.924e-3)]
    table, runs = tmp_path / "table.csv", tmp_path / "runs"
    held = claim(runs / todo[0].label)  # another invocation runs the first case
    fake = FakeRuns()
    rs.run_study(todo, table, runs, run_case=fake)
    assert [c for c, _ in fake.calls] == [todo[1].label]
    held.release()  # its run ends: its row goes in beside this one's
    rows = rs.run_study(todo[:1], table, runs, run_case=fake)
    assert sorted(r["case"] for r in rows) == sorted(c.label for c in todo)
    assert [r["case"] for r in read_history(table)].count(todo[0].label) == 1


def test_max_unknowns_skips_the_largest(tmp_path):
    rs = _driver()
    todo = [rs.Case(2.12, 2, 100e-6, 1.84e-3), rs.Case(2.12, 2, 50e-6, 1.84e-3)]
    fake = FakeRuns()
    rs.run_study(todo, tmp_path / "t.csv", tmp_path / "runs", run_case=fake, max_unknowns=1000,
                 sizes={todo[0].label: dict(n_unknowns=500), todo[1].label: dict(n_unknowns=5000)})
    assert [c for c, _ in fake.calls] == [todo[0].label]
    rows = read_history(tmp_path / "t.csv")
    assert len(rows) == 1 and rows[0]["node_spacing_um"] == 50 and rows[0]["order"] == 2


def test_a_dry_run_of_some_cases_updates_their_rows_in_place_and_keeps_the_others(tmp_path):
    rs = _driver()
    cs = rs.cases([0.27])
    path = tmp_path / "sizes.csv"

    def size(n):
        return dict(rim_element_um=1.0, n_contact_nodes=10, n_unknowns=n, estimated_peak_MB=1.0)

    rs.write_sizes(cs, {c.label: size(1053894 + i) for i, c in enumerate(cs)}, path)
    before = path.read_text().splitlines()
    rs.write_sizes([cs[3], cs[1]], {cs[3].label: size(7), cs[1].label: size(8)}, path)
    after = path.read_text().splitlines()
    assert len(after) == len(before) and [r.split(",")[0] for r in after] == [r.split(",")[0] for r in before]
    changed = [i for i, (a, b) in enumerate(zip(before, after)) if a != b]
    assert changed == [2, 4]  # rows of cs[1] and cs[3] (after the header), no other row rewritten
    assert ",1053894," in after[1]  # integers stay integers


def test_study_cases_and_their_mesh_settings():
    rs = _driver()
    cs = rs.cases([0.27, 2.12])
    got = {}
    for c in cs:
        got.setdefault((c.load, c.order), []).append(round(c.h * 1e6, 3))
    got = {k: sorted(v) for k, v in got.items()}
    assert got[(0.27, 1)] == [6.5, 13, 26] and got[(0.27, 2)] == [13, 26, 52]
    assert got[(2.12, 1)] == [12.5, 25, 50] and got[(2.12, 2)] == [25, 50, 100]
    for c in cs:  # the graded contact region h 2^L stays within a factor 2 of a_H / 2
        L = c.overrides()["discretisation.rim_nc_levels"]
        assert 1 <= L <= rs.MAX_NC_LEVELS and abs(math.log2(c.h * 2 ** L / (0.5 * c.aH))) <= 0.5
        assert c.overrides()["discretisation.locking"] == ("fbar" if c.order == 1 else "none")
        assert c.overrides()["discretisation.rim_depth_layers"] == rs.DEPTH_LAYERS
        assert c.overrides()["discretisation.rim_bulk_levels"] == min(rs.BULK_LEVELS - (c.order - 1), L)
    # the check of the depth grading: its own labels and table keys
    deep = rs.cases([0.27], depth=4)[0]
    assert deep.label.endswith("_d4") and deep.key() != cs[0].key()
    assert deep.overrides()["discretisation.rim_depth_layers"] == 4
    assert rs.row_key(dict(load_N=0.27, model="neohookean", order=1, h_rim_um=26, bulk_levels=2)) == cs[0].key()
    # rows from before the bulk levels are the bulk-free variant, labelled _b0
    legacy = rs.row_key(dict(load_N=0.27, model="neohookean", order=1, h_rim_um=26))
    assert legacy == rs.cases([0.27], bulk=0)[0].key() and rs.cases([0.27], bulk=0)[0].label.endswith("_b0")


def test_convergence_plot_from_a_table(tmp_path):
    rs = _driver()
    rows = []
    for load in (0.27, 2.12):
        for order in (1, 2):
            for h in (26.0, 13.0, 6.5):
                rows.append(dict(load_N=load, model="neohookean", order=order, h_rim_um=h * order,
                                 node_spacing_um=h, As_over_A0=0.75 + 0.01 * h ** (order + 0.0),
                                 Qs=0.3 + 0.001 * h, ds=0.4e-3, status="ok", bulk_levels=2))
                rows[-1].update(As_over_A0_zone=rows[-1]["As_over_A0"] - 0.01, Qs_zone=rows[-1]["Qs"],
                                ds_zone=0.39e-3)
    lines = rs.plot(rows, tmp_path / "c.png")
    assert (tmp_path / "c.png").stat().st_size > 1000
    ext = rs.extrapolations(rows)
    p1 = next(e for e in ext if e["load_N"] == 0.27 and e["order"] == 1 and e["quantity"] == "As_over_A0")
    # the study reading is the stick zone's (0.01 below the 1 % reading here), the other beside it
    assert p1["rate"] == pytest.approx(1.0) and p1["limit"] == pytest.approx(0.74)
    assert any(line.startswith("[zone, controller steps]") and "Richardson 0.74" in line for line in lines)
    assert any(line.startswith("[stick_1pct, controller steps]") and "Richardson 0.75" in line for line in lines)
    # a row without a stick-zone reading (no snapshots) drops out of the study reading only
    rows[0].update(As_over_A0_zone="", Qs_zone="", ds_zone="")
    e0 = next(e for e in rs.extrapolations(rows) if e["load_N"] == 0.27 and e["order"] == 1
              and e["quantity"] == "As_over_A0")
    assert e0["h"] == [13.0, 6.5] and not np.isfinite(e0["limit"])
    assert len(next(e for e in rs.extrapolations(rows, "stick_1pct") if e["load_N"] == 0.27)["h"]) == 3
    # what the accuracy costs: every run's worst deviation from the limit against its CPU time
    for k, r in enumerate(rows):
        r.update(cpu_s=100.0 * (k + 1), case=f"c{k}")
    cert, _ = rs.certification(rows)
    runs = [c for c in cert if c["case"] != "limit"]
    assert len(runs) == len(rows) and not np.isfinite(runs[0]["worst_As_over_A0"])  # no zone reading
    assert all(np.isfinite(c["worst_As_over_A0"]) for c in runs[1:])
    rs.cost_plot(runs, tmp_path / "cost.png")
    assert (tmp_path / "cost.png").stat().st_size > 1000


def test_run_case_resumes_from_the_checkpoint_and_adds_the_earlier_cost(tmp_path):
    """costs.run_case(resume=True) continues the run of the folder (run.json says where) and its
    wall/CPU time include the earlier attempt's cost.json."""
    import json
    import os

    from mfemcontact.costs import run_case

    os.environ.update(NUMBA_NUM_THREADS="1", MKL_NUM_THREADS="1", OMP_NUM_THREADS="1", MPLBACKEND="Agg")
    p = tmp_path / "tiny.toml"
    p.write_text(demo_scene_toml("tiny", {"loading.shear_distance": 0.8e-3,
                                          "discretisation.rim_element_size": 0.4e-3,
                                          "output.checkpoint": True}))
    out = tmp_path / "run"
    first = run_case(p, out, log=False, resume=True)  # no checkpoint yet: a fresh run
    assert first["status"] == "ok" and "--resume" in first["command"]
    n = len(read_history(out / "history.csv"))
    assert (out / "checkpoint.npz").exists()
    (out / "cost.json").write_text(json.dumps(dict(first, status="killed", wall_s=1000.0, cpu_s=500.0)))
    again = run_case(p, out, log=False, resume=True)
    assert again["status"] == "ok" and again["wall_s"] > 1000.0 and again["cpu_s"] > 500.0
    assert json.loads((out / "run.json").read_text())["resumed_at_step"] == n
    assert len(read_history(out / "history.csv")) == n


def test_bulk_check_refines_the_bulk_at_a_fixed_surface_and_only_loads_normally():
    _driver()
    sys.path.insert(0, str(ROOT / "drivers"))
    import bulk_check

    rs = sys.modules["resolution_study"]
    a, b = bulk_check.overrides(0.27, 26.0, 1), bulk_check.overrides(0.27, 26.0, 3)
    assert a["loading.shear_distance"] == 0.0 and b["loading.shear_distance"] == 0.0
    assert (a["discretisation.rim_bulk_levels"], b["discretisation.rim_bulk_levels"]) == (1, 3)
    surface = {k: v for k, v in a.items() if k != "discretisation.rim_bulk_levels" and k != "loading.shear_distance"}
    study = [c for c in rs.cases([0.27]) if c.label == "P0.27_p1_h26um"][0].overrides()
    assert all(study[k] == v for k, v in surface.items() if k != "discretisation.rim_bulk_levels")
    assert bulk_check.case_label(0.27, 26.0, 3) == "P0.27_p1_h26um_b3_normal"


def test_an_oscillating_sequence_has_its_limit_within_half_its_range_of_the_finest_value(tmp_path):
    """Q_s = 0.8378, 0.8145, 0.8190 at 26 / 13 / 6.5 um (the zone reading at 0.27 N): no rate,
    the limit in 0.8190 +- (0.8378 - 0.8145) / 2 (Stern et al. 2001); a monotone sequence
    keeps its Richardson interval."""
    rs = _driver()
    rows = [dict(load_N=0.27, model="neohookean", order=1, h_rim_um=h, node_spacing_um=h, status="ok",
                 bulk_levels=2, As_over_A0=0.75 + 0.001 * h, Qs=0.8, ds=0.43e-3, As_over_A0_zone=0.7 + 0.001 * h,
                 Qs_zone=q, ds_zone=0.43e-3)
            for h, q in ((26.0, 0.8378), (13.0, 0.8145), (6.5, 0.8190))]
    ext = {e["quantity"]: e for e in rs.extrapolations(rows)}
    lo, hi = rs.limit_interval(ext["Qs"])
    assert not np.isfinite(ext["Qs"]["limit"])
    assert lo == pytest.approx(0.8190 - 0.01165) and hi == pytest.approx(0.8190 + 0.01165)
    lo, hi = rs.limit_interval(ext["As_over_A0"])  # 0.726, 0.713, 0.7065: rate 1, limit 0.7
    assert ext["As_over_A0"]["rate"] == pytest.approx(1.0) and (lo, hi) == (pytest.approx(0.6935), pytest.approx(0.7065))
    assert any("oscillating" in line for line in rs.plot(rows, tmp_path / "c.png"))


def test_certified_setting_is_the_cheapest_within_one_percent_of_the_limit_at_every_load():
    rs = _driver()
    rows = []
    for load, sizes in ((0.27, (26.0, 13.0, 6.5)), (2.12, (50.0, 25.0, 12.5))):
        for h in sizes:  # q = q_inf + C h^2 (rate 2): 2 x published is 1.08 % off, published 0.27 %
            x = h / sizes[1]
            rows.append(dict(load_N=load, model=rs.MODEL, order=1, h_rim_um=h, node_spacing_um=h, status="ok",
                             As_over_A0=0.7 * (1 + 0.0027 * x * x), Qs=0.8 * (1 + 0.0027 * x * x), ds=4.6e-4,
                             cpu_s=100.0 / x ** 3, case=f"P{load:g}_p1_h{h:g}um", depth_layers=2, bulk_levels=2))
            rows[-1].update(As_over_A0_zone=rows[-1]["As_over_A0"], Qs_zone=rows[-1]["Qs"], ds_zone=4.4e-4)
    cert, lines = rs.certification(rows)
    limits = [c for c in cert if c["case"] == "limit" and c["quantity"] == "As_over_A0"]
    assert all(c["limit_lo"] < 0.7 < c["limit_hi"] and c["limit_hi"] - c["limit_lo"] < 1e-3 for c in limits)
    assert lines[-1] == "certified setting (controller steps): p = 1, node spacing 1 x the published rim size"
    coarse = [c for c in cert if c.get("spacing_over_published") == 2.0]
    assert coarse and not any(c["within"] for c in coarse)
    # a p = 2 sequence that does not meet p = 1's limit is flagged, and widens the interval
    for h in (52.0, 26.0):
        rows.append(dict(load_N=0.27, model=rs.MODEL, order=2, h_rim_um=h, node_spacing_um=h / 2, status="ok",
                         As_over_A0=0.74 + 1e-4 * h, Qs=0.8, ds=4.6e-4, cpu_s=50.0, case=f"P0.27_p2_h{h:g}um",
                         depth_layers=2, bulk_levels=2, As_over_A0_zone=0.74 + 1e-4 * h, Qs_zone=0.8,
                         ds_zone=4.4e-4))
    lines = rs.certification(rows)[1]
    assert any(line.startswith("P = 0.27 N, As_over_A0") and "do not meet" in line for line in lines)


def test_a_setting_between_the_ladders_levels_is_certified_not_extrapolated():
    """p1x0.7: its row does not enter the sequence (the limits stay those of the three ladder
    levels, a sequence of ratio 2), it is certified against them, and as the cheapest setting
    within at both loads it is the certified one; its mesh keeps the ladder's contact-region
    elements or finer (h 2^L <= a_H / 2) and its size cache is rebuilt when its settings change."""
    rs = _driver()
    rows = []
    for load, pub in ((0.27, 13.0), (2.12, 25.0)):
        for x in (2.0, 1.0, 0.5, 0.7):  # q = q_inf (1 + 0.012 x^2): published 1.2 % off, 0.7 x 0.59 %
            h = x * pub
            q = 1 + 0.012 * x * x
            rows.append(dict(load_N=load, model=rs.MODEL, order=1, h_rim_um=h, node_spacing_um=h, status="ok",
                             As_over_A0=0.7 * q, Qs=0.8 * q, ds=4.6e-4, As_over_A0_zone=0.7 * q, Qs_zone=0.8 * q,
                             ds_zone=4.4e-4, cpu_s=100.0 / x ** 2.5, case=f"P{load:g}_p1_h{h:g}um",
                             depth_layers=2, bulk_levels=2))
    ladder = [r for r in rows if r["node_spacing_um"] / {0.27: 13.0, 2.12: 25.0}[r["load_N"]] != 0.7]
    assert rs.extrapolations(rows) == rs.extrapolations(ladder)
    cert, lines = rs.certification(rows)
    mid = [c for c in cert if c.get("spacing_over_published") == 0.7]
    assert len(mid) == 2 and all(c["within"] and c["dev_Qs"] == pytest.approx(0.0059, abs=2e-4) for c in mid)
    assert not any(c["within"] for c in cert if c.get("spacing_over_published") == 1.0)
    assert lines[-1] == "certified setting (controller steps): p = 1, node spacing 0.7 x the published rim size"
    # the cases: 0.7 x the published size, L from h 2^L <= a_H / 2 (the ladder's L unchanged)
    for load, label in ((0.27, "P0.27_p1_h9.1um"), (2.12, "P2.12_p1_h17.5um")):
        c = rs.setting_case(load, "p1x0.7")
        pub = rs.setting_case(load, "p1x1")
        assert c.label == label and c.nc_levels == pub.nc_levels == 5
        assert c.h * 2 ** c.nc_levels <= pub.h * 2 ** pub.nc_levels <= 0.5 * c.aH
        assert rs.setting_case(load, "p1x0.7", dt=0.15).label == label + "_dt0.15"
    assert [c.nc_levels for c in rs.cases([0.27, 2.12]) if c.order == 1] == [4, 5, 6, 4, 5, 6]
    assert [c.label for c in rs.intermediate_cases([0.27, 2.12, 0.55])] == ["P0.27_p1_h9.1um", "P2.12_p1_h17.5um"]


def test_a_cached_size_of_other_mesh_settings_is_built_again(tmp_path, monkeypatch):
    rs = _driver()
    case = rs.setting_case(0.27, "p1x0.7")
    built = []
    monkeypatch.setattr(rs, "size_in_child", lambda c: built.append(c.label) or
                        dict(n_unknowns=1, n_contact_nodes=1, estimated_peak_MB=1.0, fits=True,
                             overrides=c.overrides()))
    cache = tmp_path / case.label / "size.json"
    cache.parent.mkdir()
    stale = dict(n_unknowns=2, n_contact_nodes=2, estimated_peak_MB=1.0, fits=True,
                 overrides=dict(case.overrides(), **{"discretisation.rim_nc_levels": 6}))
    cache.write_text(json.dumps(stale))
    assert rs.size_table([case], 10**9, tmp_path)[case.label]["n_unknowns"] == 1
    assert built.count(case.label) == 1  # the coarser ladder levels are sized too (then cached)
    assert rs.size_table([case], 10**9, tmp_path)[case.label]["n_unknowns"] == 1
    assert built.count(case.label) == 1  # the new cache holds


def test_static_point_checks_change_one_field_of_the_study_case():
    rs = _driver()
    checks = script_module("drivers/static_point_checks.py")
    study = [c for c in rs.cases([0.27]) if c.label == "P0.27_p1_h26um"][0].overrides()
    for name, changed in checks.CHECKS.items():
        over = checks.overrides(name)
        assert over["loading.static_stick_fraction"] == 0.0  # the whole sliding is recorded
        diff = {k for k in over if over[k] != study.get(k)} - {"loading.static_stick_fraction"}
        assert diff == set(changed)
        assert checks.row(name, Path("/nonexistent"))["nu"] == changed.get("material.nu", checks.NU)
    from mfemcontact.io.scene import load_scene

    assert load_scene(rs.study_scene(0.27)).material.nu == checks.NU  # the nu column of the unchanged checks


def test_a_run_ended_on_the_stick_zone_before_the_one_percent_rule_keeps_its_zone_reading(tmp_path):
    """The study ends runs on the stick zone (GROSS_SLIDING): at 6.5 um more than 1 % of the
    contact nodes re-stick, so the 1 % reading may be missing; the row keeps the zone reading,
    leaves the 1 % columns empty, says so, and takes the mechanism split at the zone release."""
    rs = _driver()
    assert rs.Case(0.27, 1, 26e-6, 0.924e-3).overrides()["loading.gross_sliding"] == rs.GROSS_SLIDING == "stick_zone"
    rows = _rows(np.array([0.1, 0.2, 0.3]) * 1e-3, [50, 20, 5], Q=np.array([1.0, 1.5, 1.6]))
    for r, (n, lift) in zip(rows[1:], ((40, -0.1), (10, -0.2), (0, -0.3))):
        r.update(n_zone=n, lift=lift)
    write_table(tmp_path / "history.csv", rows, HISTORY_COLUMNS)
    (tmp_path / "run.json").write_text('{"n_contact_nodes": 7}')
    row = rs.result_row(rs.Case(0.27, 1, 26e-6, 0.924e-3), dict(status="ok"), tmp_path)
    # the zone line through 40, 10 reaches 0 at d = 0.2 + 0.1 / 3 mm
    dz = 0.2e-3 + 0.1e-3 / 3
    assert row["status"] == "ok" and row["ds_zone"] == pytest.approx(dz)
    assert row["As_over_A0_zone"] == pytest.approx(1 - dz) and "As_over_A0" not in row and "Qs" not in row
    assert row["lift"] == pytest.approx(-0.2 - 0.1 / 3) and "1 % rule not met" in row["note"]
    rows[-1]["n_stick"] = 0  # with the 1 % rule met as well, both readings and no note
    write_table(tmp_path / "history.csv", rows, HISTORY_COLUMNS)
    row = rs.result_row(rs.Case(0.27, 1, 26e-6, 0.924e-3), dict(status="ok"), tmp_path)
    assert math.isfinite(row["As_over_A0"]) and "note" not in row


def test_force_runs_a_finished_case_again_once_and_replaces_its_row(tmp_path, capsys):
    rs = _driver()
    todo = [rs.Case(0.27, 1, 26e-6, 0.924e-3)]
    table, runs = tmp_path / "table.csv", tmp_path / "runs"
    fake = FakeRuns()
    rs.run_study(todo, table, runs, run_case=fake)
    rs.run_study(todo, table, runs, run_case=fake)
    assert len(fake.calls) == 1  # finished: skipped
    rs.run_study(todo, table, runs, run_case=fake, force=True)
    assert len(fake.calls) == 2 and len(read_history(table)) == 1
    (runs / todo[0].label / "run.json").write_text('{"status": "ok", "n_contact_nodes": 7}')
    rs.run_study(todo, table, runs, run_case=fake, force=True)  # the forced run has finished
    assert len(fake.calls) == 2
    assert rs.main(["--force"]) == 2 and "--cases" in capsys.readouterr().err


def test_the_step_rule_fixes_every_shear_step_at_a_travel_per_rim_element_and_is_its_own_sequence(tmp_path):
    rs = _driver()
    ruled = {round(c.h * 1e6, 3): c for c in rs.cases([0.27], travel=rs.STEP_TRAVEL) if c.order == 1}
    assert [ruled[h].dt for h in (26, 13, 6.5)] == [0.075, 0.0375, 0.01875]
    c = ruled[13]
    assert c.label == "P0.27_p1_h13um_dt0.0375" and c.step_travel() == pytest.approx(rs.STEP_TRAVEL)
    over = c.overrides()
    assert over["loading.dt_max"] == over["loading.dt_initial"] == 0.0375 and over["loading.dt_release"] == 0.0375
    plain = rs.setting_case(0.27, "p1x1")
    assert {k: v for k, v in over.items() if not k.startswith("loading.dt_")} == \
        {k: v for k, v in plain.overrides().items() if not k.startswith("loading.dt_")}
    assert c.key() != plain.key() and plain.dt == 0 and "loading.dt_max" not in plain.overrides()
    ts = script_module("drivers/time_step_study.py")  # the time-step study names its runs the same way
    assert ts.folder_of(tmp_path, plain, 0.0375).name == c.label
    # the two rules are two sequences: the fixed-step rows do not enter the controller's fit
    rows = []
    for travel in (None, rs.STEP_TRAVEL):
        for h, q in ((26.0, 0.76), (13.0, 0.73), (6.5, 0.715)):
            dt = rs.rule_dt(h * 1e-6, travel, 1e-4)
            rows.append(dict(load_N=0.27, model=rs.MODEL, order=1, h_rim_um=h, node_spacing_um=h, status="ok",
                             As_over_A0=q, Qs=0.8, ds=4.4e-4, As_over_A0_zone=q + (0.01 if travel else 0.0),
                             Qs_zone=0.8, ds_zone=4.4e-4, depth_layers=2, bulk_levels=2, case=f"c{h}{travel}",
                             shear_dt_s=dt or "", step_travel=1e-4 * dt / (h * 1e-6) if dt else ""))
    assert rs.step_rules(rows) == [0.0, round(rs.STEP_TRAVEL, 3)]
    for rule, lim in ((0.0, 0.70), (round(rs.STEP_TRAVEL, 3), 0.71)):
        e = next(e for e in rs.extrapolations(rows, rule=rule) if e["quantity"] == "As_over_A0")
        assert len(e["h"]) == 3 and e["limit"] == pytest.approx(lim) and e["step_travel"] == rule
    assert len({rs.row_key(r) for r in rows}) == 6
    assert rs.main(["--step-travel", "-1", "--table-only"]) == 2


def test_the_spread_over_the_step_at_the_finest_studied_mesh_widens_the_limit(tmp_path):
    rs = _driver()
    from mfemcontact.io.output import write_table

    cols = ["case", "load_N", "dt_s", "status", "ds_mm", "As_over_A0", "Qs"]
    for h, vals in ((26, [(0.3, 0.73, 0.85), (0.075, 0.74, 0.84)]), (13, [(0.3, 0.70, 0.90), (0.075, 0.725, 0.816),
                                                                         (0.0375, 0.727, 0.814)])):
        write_table(tmp_path / f"time_step_P0.27_p1_h{h}um.csv",
                    [dict(case=f"P0.27_p1_h{h}um", load_N=0.27, dt_s=dt, status="ok", ds_mm=0.43, As_over_A0=a, Qs=q)
                     for dt, a, q in vals], cols)
    write_table(tmp_path / "time_step_P0.27_p1_h13um_fit.csv", [dict(quantity="Qs")], ["quantity"])
    sp = rs.step_spreads(tmp_path)[0.27]
    # the finest mesh; its 0.3 s run (V dt / h = 2.3 > SPREAD_TRAVEL) is left out
    assert sp["h_um"] == 13 and sp["n"] == 2
    assert sp["As_over_A0"] == pytest.approx(0.001 / 0.726) and sp["ds"] == 0.0
    rows = []
    for h in (26.0, 13.0, 6.5):  # rate 1 to 0.72: limit interval [0.72 - 0.0025, 0.72 + 0.0025]
        rows.append(dict(load_N=0.27, model=rs.MODEL, order=1, h_rim_um=h, node_spacing_um=h, status="ok",
                         As_over_A0_zone=0.72 + 0.0025 * h / 6.5, Qs_zone=0.8, ds_zone=4.3e-4, cpu_s=1.0,
                         case=f"c{h}", depth_layers=2, bulk_levels=2))
    plain = next(c for c in rs.certification(rows)[0] if c["case"] == "limit" and c["quantity"] == "As_over_A0")
    wide, lines = rs.certification(rows, spreads={0.27: sp})
    wide = next(c for c in wide if c["case"] == "limit" and c["quantity"] == "As_over_A0")
    u = sp["As_over_A0"] * 0.5 * (plain["limit_lo"] + plain["limit_hi"])
    assert wide["limit_lo"] == pytest.approx(plain["limit_lo"] - u) and wide["limit_hi"] == pytest.approx(plain["limit_hi"] + u)
    assert any("widened by the step spread" in line and "13 um" in line for line in lines)
    other = rs.certification(rows, "stick_1pct", spreads={0.27: sp})[0]  # only the study reading is widened
    assert all(not c.get("step_spread") for c in other)
    # a p = 2 pair whose own limits (rate 1 and 2) miss p = 1's by less than the spread meets it
    # once both carry the spread (the spread is an uncertainty of every reading); by more, not
    big = dict(sp, As_over_A0=0.006)
    for offset, meets in ((0.007, True), (0.02, False)):
        p2 = [dict(load_N=0.27, model=rs.MODEL, order=2, h_rim_um=2 * h, node_spacing_um=h, status="ok",
                   As_over_A0_zone=0.72 - offset + 0.0025 * h / 6.5, Qs_zone=0.8, ds_zone=4.3e-4, cpu_s=1.0,
                   case=f"q{h}", depth_layers=2, bulk_levels=2) for h in (26.0, 13.0)]
        plain_p2 = next(c for c in rs.certification(rows + p2)[0]
                        if c["case"] == "limit" and c["quantity"] == "As_over_A0")
        assert plain_p2["sequences_meet"] is False  # without the spread they miss
        both = next(c for c in rs.certification(rows + p2, spreads={0.27: big})[0]
                    if c["case"] == "limit" and c["quantity"] == "As_over_A0")
        assert both["sequences_meet"] is meets


def test_a_setting_at_the_centre_of_a_wide_limit_interval_is_within_but_not_within_its_bound():
    rs = _driver()
    rows = [dict(load_N=0.27, model=rs.MODEL, order=1, h_rim_um=h, node_spacing_um=h, status="ok",
                 As_over_A0_zone=a, Qs_zone=0.8, ds_zone=4.3e-4, cpu_s=100.0 / h, case=f"P0.27_p1_h{h:g}um",
                 depth_layers=2, bulk_levels=2)
            for h, a in ((26.0, 0.73), (13.0, 0.70), (6.5, 0.72))]  # oscillating: 0.72 +- 0.015 (+-2.1 %)
    cert, lines = rs.certification(rows)
    fine = next(c for c in cert if c["case"] == "P0.27_p1_h6.5um")
    assert fine["dev_As_over_A0"] == pytest.approx(0.0, abs=1e-12) and fine["within"]
    assert fine["worst_As_over_A0"] == pytest.approx(0.015 / 0.705) and not fine["within_bound"]
    assert not any(c["within"] for c in cert if c["case"] in ("P0.27_p1_h26um", "P0.27_p1_h13um"))
    assert lines[-1].startswith("certified setting (controller steps): p = 1, node spacing 0.5 x")
    assert "not of every value its uncertainty allows" in lines[-1]


def test_a_two_level_sequence_is_bounded_by_the_rates_1_and_p_plus_1():
    """No observed rate with two levels: the limit lies between the Richardson limits for rate 1
    and for p + 1, the a priori rate of degree-p elements (2 at p = 1, 3 at p = 2)."""
    rs = _driver()
    rows = [dict(load_N=2.12, model=rs.MODEL, order=p, h_rim_um=p * h, node_spacing_um=h, status="ok",
                 As_over_A0_zone=0.82 + 0.0005 * h, Qs_zone=3.66 + 0.0025 * h, ds_zone=9.5e-4, cpu_s=1.0,
                 case=f"p{p}_{h}", depth_layers=2, bulk_levels=2)
            for p in (1, 2) for h in (50.0, 25.0)]
    ext = {(e["order"], e["quantity"]): e for e in rs.extrapolations(rows)}
    assert rs.rate_bounds(1) == (1.0, 2.0) and rs.rate_bounds(2) == (1.0, 3.0)
    for p, top in ((1, 2.0), (2, 3.0)):
        e = ext[(p, "Qs")]
        assert e["rate_bounds"] == (1.0, top)
        q50, q25 = 3.66 + 0.125, 3.66 + 0.0625
        lo, hi = rs.limit_interval(e)
        assert lo == pytest.approx(q25 - (q50 - q25)) and hi == pytest.approx(q25 - (q50 - q25) / (2 ** top - 1))
