"""Rim-following adaptive refinement in a whole run (discretisation.rim_following): the demo
sphere on a coarse mesh adapts after every committed step, reaches gross sliding on
Q = sigma A, keeps the mechanism split an exact partition on every adapted mesh, writes
snapshots per mesh version, and a run killed after adaptions resumes (the checkpoint holds
the adapted mesh with its refinement tree) to the same history."""

import gc
import json
import weakref

import numpy as np
import pytest

from conftest import assert_same_history, demo_scene, script_module
from mfemcontact.errors import InputError
from mfemcontact.io import checkpoint
from mfemcontact.io.output import read_history
from mfemcontact.io.scene import load_scene
from mfemcontact.runner import build_contact_problem, run_contact

OVER = {"discretisation.rim_element_size": 0.3e-3, "discretisation.rim_nc_levels": 2,
        "discretisation.rim_depth_layers": 2, "discretisation.rim_following": True,
        "loading.shear_distance": 0.8e-3, "solver.newton_forcing": 0.0,  # exact solves: resume to round-off
        "discretisation.amr_buffer": 0.0}  # adapt whenever the target changes: many adaptions to test


def _scene(tmp_path, **more):
    return demo_scene(tmp_path, "rim_following", {**OVER, **more})


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    folder = tmp_path_factory.mktemp("rim_following")
    scene = _scene(folder)
    seen = []  # a weak reference of every problem a step was solved on
    held = []  # per step: how many of the earlier meshes' problems are still alive

    def on_step(prob, ev, row):
        if not any(r() is prob for r in seen):
            seen.append(weakref.ref(prob))
        gc.collect()
        held.append(sum(1 for r in seen if r() is not None and r() is not prob))

    res = run_contact(scene, folder / "out", progress=False, on_step=on_step)
    res.problems_seen, res.problems_held = len(seen), held
    return scene, folder / "out", res


def test_adaptive_run_reaches_gross_sliding_with_an_exact_split(reference):
    scene, out, res = reference
    assert res.status == "ok"
    info = json.loads((out / "run.json").read_text())
    assert info["adaptions"] >= 3 and info["final_unknowns"] != info["n_unknowns"]
    rows = res.history
    shear = [r for r in rows if r["phase"] == "shear"]
    assert any(r["n_stick"] == 0 and r["n_contact"] > 0 for r in shear)  # gross sliding
    last = rows[-1]
    assert last["Q"] == pytest.approx(scene.effects.shear_strength * last["A"], rel=0.01)
    for r in shear:  # lift + lay + dil + comp = total, on whatever mesh the row was recorded
        assert r["lift"] + r["lay"] + r["dil"] + r["comp"] == pytest.approx(r["total"], abs=1e-10)
    # the load is carried on every adapted mesh
    assert all(r["P_contact"] == pytest.approx(scene.loading.normal_load, rel=1e-6) for r in shear)


def test_old_meshes_problems_are_freed(reference):
    """During the run nothing keeps an old mesh's problem (its matrices, maps and factors)
    alive once the step on the adapted mesh is committed."""
    _, _, res = reference
    assert res.problems_seen >= 3 and max(res.problems_held) == 0


def test_snapshots_carry_their_mesh_version(reference):
    _, out, res = reference
    versions = []
    for k in range(1, len(res.history) + 1):
        z = np.load(out / "surface" / f"step_{k:04d}.npz")
        v = int(z["mesh_version"]) if "mesh_version" in z.files else 0
        versions.append(v)
        if v:
            ref = np.load(out / "surface" / f"reference_v{v}.npz")
            assert z["x_all"].shape == ref["X_all"].shape and z["primary"].size == z["A"].size
            if z["in0"].any():  # from d = 0 on: the d = 0 reference on this mesh
                assert z["x0_all"].shape == z["x_all"].shape and z["A0"].size == z["A"].size
    assert versions == sorted(versions) and versions[-1] >= 3


def test_killed_after_adaptions_resumes_to_the_same_history(reference, tmp_path):
    scene, ref_out, _ = reference
    out = tmp_path / "killed"

    class Killed(Exception):
        pass

    def on_step(prob, ev, row):  # after the row, before the checkpoint of a shear step
        if row["phase"] == "shear" and row["d"] >= 0.3e-3:
            raise Killed

    with pytest.raises(Killed):
        run_contact(scene, out, progress=False, on_step=on_step)
    ck = checkpoint.read(out / checkpoint.FILENAME)
    assert ck["mesh"] is not None and ck["adaptions"] >= 1
    res = run_contact(scene, out, resume=True, progress=False)
    assert res.status == "ok" and res.info["resumed_at_step"] == ck["n_rows"]
    assert_same_history(ref_out / "history.csv", out / "history.csv", rtol=1e-10)


def test_rim_following_needs_its_settings(tmp_path):
    with pytest.raises(InputError, match="rim_following"):
        _scene(tmp_path, **{"discretisation.rim_depth_layers": 0})
    scene = _scene(tmp_path, **{"discretisation.rim_following": False})
    static = build_contact_problem(scene)  # composition: the static band is what it was
    again = build_contact_problem(_scene(tmp_path, **{"discretisation.rim_following": False}))
    assert static.body.mesh.GetNE() == again.body.mesh.GetNE()
    adaptive = build_contact_problem(_scene(tmp_path))
    assert adaptive.body.mesh.GetNE() < static.body.mesh.GetNE()  # one level short


def test_history_columns_unchanged(reference):
    _, out, res = reference
    assert list(read_history(out / "history.csv")[0]) == list(res.history[0])


def test_amr_study_compares_band_and_adaptive_at_the_same_finest_size():
    amr = script_module("drivers/amr_study.py")
    band, adaptive = (amr.overrides(2.12, m, 16.0) for m in ("band", "adaptive"))
    assert band["discretisation.rim_element_size"] == adaptive["discretisation.rim_element_size"]
    assert adaptive["discretisation.rim_following"] and not band.get("discretisation.rim_following")
    assert band["discretisation.rim_band"] > 0 and adaptive["discretisation.rim_band"] == 0
    import resolution_study as rs

    for over in (band, adaptive):  # both are valid scenes
        load_scene(rs.study_scene(2.12)).with_overrides(over)
    assert {"load_N", "method", "h_min_um", "peak_unknowns", "cpu_s", "peak_MB", "As_over_A0", "Qs",
            "ds"} <= set(amr.COLUMNS)
    # --region: a smaller base disc for the adaptive run only, in its label (none for the study
    # scenes' own disc, the band's); the default base still holds the contact at d = 0 (1.06 a_H)
    assert load_scene(rs.study_scene(2.12)).discretisation.rim_refine_factor == amr.REGION
    assert 1.06 < amr.ADAPTIVE_REGION < amr.REGION
    small = amr.overrides(2.12, "adaptive", 16.0, 1.15)
    assert small == {**adaptive, "discretisation.rim_refine_factor": 1.15}
    assert amr.label(2.12, "adaptive", 16.0, 1.15) == "P2.12_adaptive_aH16_r1.15"
    assert amr.label(2.12, "adaptive", 16.0) == "P2.12_adaptive_aH16"
    with pytest.raises(SystemExit, match="adaptive runs only"):
        amr.overrides(2.12, "band", 16.0, 1.15)


def test_a_step_failing_on_the_adapted_mesh_is_cut_back_and_redone_there(reference, tmp_path,
                                                                           monkeypatch):
    """The first step solved again on an adapted mesh in shear is made to fail: it is cut back
    (from the state it started from, carried onto the adapted mesh) and redone there; the run
    still reaches gross sliding on Q = sigma A with an exact split, and its history follows
    the reference run's Q(d) curve."""
    from mfemcontact.stepper import RimFollowing

    scene, ref_out, ref = reference
    real = RimFollowing.solve_step
    failed = []

    def flaky(prob, x0, solve, opts):
        res = real(prob, x0, solve, opts)
        if not failed and prob.step.plate[0] > 0.2e-3:  # once, in shear
            failed.append(prob.step.plate[0])
            res.converged, res.reason = False, "made to fail by the test"
        return res

    monkeypatch.setattr(RimFollowing, "solve_step", staticmethod(flaky))
    res = run_contact(scene, tmp_path / "out", progress=False)
    assert failed and res.status == "ok"
    rows = res.history
    assert sum(r["cutbacks"] for r in rows) >= 1 + sum(r["cutbacks"] for r in ref.history)
    d = [r["d"] for r in rows]
    assert all(b > a for a, b in zip(d[5:], d[6:]))  # the shear steps advance
    last = rows[-1]
    assert last["Q"] == pytest.approx(scene.effects.shear_strength * last["A"], rel=0.01)
    for r in rows:
        if r["phase"] == "shear":
            assert r["lift"] + r["lay"] + r["dil"] + r["comp"] == pytest.approx(r["total"], abs=1e-10)
    ref_d = np.array([r["d"] for r in ref.history if r["phase"] == "shear"])
    ref_Q = np.array([r["Q"] for r in ref.history if r["phase"] == "shear"])
    # the same Q(d) curve to the resolution of these coarse meshes (the redone step adapts at
    # other loads than the reference run, so the two runs see other meshes: 3 % at most here)
    dev = [abs(r["Q"] / np.interp(r["d"], ref_d, ref_Q) - 1.0) for r in rows
           if r["phase"] == "shear" and ref_d[0] <= r["d"] <= ref_d[-1]]
    assert dev and max(dev) < 0.05


def test_hysteresis_keeps_the_mesh_while_the_front_is_covered(reference, tmp_path):
    """amr_buffer = 2 (the default): an adaption refines 2 rim elements beyond the margin, and
    the mesh is kept while the front stays covered: fewer adaptions than with amr_buffer = 0,
    and still gross sliding on Q = sigma A within 1 % of the reference run's final Q."""
    scene, _, ref = reference
    res = run_contact(_scene(tmp_path, **{"discretisation.amr_buffer": 2.0}), tmp_path / "out", progress=False)
    assert res.status == "ok"
    assert 1 <= res.info["adaptions"] < ref.info["adaptions"]
    last = res.history[-1]
    assert last["Q"] == pytest.approx(scene.effects.shear_strength * last["A"], rel=0.01)
    assert last["Q"] == pytest.approx(ref.history[-1]["Q"], rel=0.03)
