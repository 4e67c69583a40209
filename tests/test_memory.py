"""A run that will not fit in memory is refused up front, with its estimate; the estimate
follows the measured peaks of the step benchmark."""

from pathlib import Path

import pytest

from mfemcontact import costs
from mfemcontact.errors import InputError
from mfemcontact.io.output import read_history
from mfemcontact.runner import run_contact
from mfemcontact.io.scene import load_scene

from conftest import demo_scene_toml

ROOT = Path(__file__).resolve().parents[1]


def test_a_run_that_does_not_fit_is_refused_before_solving(tmp_path, monkeypatch):
    p = tmp_path / "s.toml"
    p.write_text(demo_scene_toml("mem", {"discretisation.element_size": 4e-3,
                                         "discretisation.rim_element_size": 0.6e-3}))
    scene = load_scene(p)
    monkeypatch.setattr(costs, "available_mb", lambda: 100.0)  # a 100 MB machine
    with pytest.raises(InputError) as exc:
        run_contact(scene, tmp_path / "out", progress=False)
    msg = str(exc.value)
    assert "discretisation.rim_element_size" in msg and "estimated peak memory" in msg
    assert "unknowns" in msg and "contact nodes" in msg
    assert not (tmp_path / "out" / "history.csv").exists() or not read_history(tmp_path / "out" / "history.csv")


def test_the_driver_refuses_it_with_one_line_not_a_traceback(tmp_path, monkeypatch, capsys):
    import sys

    sys.path.insert(0, str(ROOT / "drivers"))
    import sphere_shear

    p = tmp_path / "s.toml"
    p.write_text(demo_scene_toml("mem", {"discretisation.element_size": 4e-3,
                                         "discretisation.rim_element_size": 0.6e-3}))
    monkeypatch.setattr(costs, "available_mb", lambda: 100.0)
    code = sphere_shear.main(["--scene", str(p), "--out", str(tmp_path / "out"), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    assert err.startswith("error: discretisation.rim_element_size") and "estimated peak memory" in err


@pytest.mark.parametrize("mesh", ["ball", "layer"])
def test_estimate_brackets_the_measured_peaks(mesh):
    """Within 35 % of every condensed p = 1 peak of the family in results/bench/step.csv (the
    fit's data; rows without the mesh column are the ball's)."""
    rows = [r for r in read_history(ROOT / "results" / "bench" / "step.csv")
            if r["solver"] == "condensed" and int(r["order"]) == 1 and (r.get("mesh") or "ball") == mesh]
    assert len(rows) >= 3
    for r in rows:
        est = costs.estimate_peak_mb(int(r["n_unknowns"]), 1, "condensed", mesh)
        assert abs(est / float(r["peak_MB"]) - 1) < 0.35, (r["n_unknowns"], est, r["peak_MB"])


def test_the_layer_family_is_read_from_the_scene():
    from mfemcontact.io.scene import load_scene

    scene = load_scene(ROOT / "scenes" / "sphere_shear_P2.12_neohookean.toml")
    assert costs.mesh_family(scene) == "ball"
    layer = scene.with_overrides({"discretisation.rim_depth_layers": 2, "discretisation.rim_nc_levels": 4})
    assert costs.mesh_family(layer) == "layer"
    n = 500_000
    assert costs.estimate_peak_mb(n, mesh="layer") < costs.estimate_peak_mb(n, mesh="ball")
    with pytest.raises(ValueError, match="mesh"):
        costs.estimate_peak_mb(n, mesh="cube")


def test_estimate_brackets_the_resolution_study_peaks():
    """Within 35 % of the peak of every finished run of the resolution study (surface-layer
    meshes, p = 1 and p = 2; results/resolution/table.csv): data the p = 1 fit did not all see."""
    rows = [r for r in read_history(ROOT / "results" / "resolution" / "table.csv") if r["status"] == "ok"]
    assert {int(r["order"]) for r in rows} == {1, 2}
    for r in rows:
        est = costs.estimate_peak_mb(int(r["n_unknowns"]), int(r["order"]), "condensed", "layer")
        assert abs(est / float(r["peak_MB"]) - 1) < 0.35, (r["case"], est, r["peak_MB"])
