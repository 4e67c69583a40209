"""Small-mesh versions of the sphere/plane shear study.

- a coarse P = 0.27 N neo-Hookean shear run through the scene/runner path with
  hanging-node rim refinement reaches gross sliding and ends on Q = sigma A;
  the mechanism shares add up to the total area change on every row; the
  contact sizes, the summary row and the figures come out of it;
- the area at Q = 0 at a small load approaches the Hertz area pi a^2 (a from
  Hertz with E* = E / (1 - nu^2), an independent closed form) as the rim is
  refined.
"""

import math
from pathlib import Path

import numpy as np
import pytest

from mfemcontact.physics import analytic
from mfemcontact.fem import meshing, refinement
from mfemcontact.io.output import read_history
from mfemcontact.runner import build_mesh, run_contact
from mfemcontact.io.scene import load_scene
from mfemcontact.io.summary import static_point, summary_row

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def coarse_run(tmp_path_factory):
    scene = load_scene(ROOT / "scenes" / "sphere_shear_P0.27_neohookean.toml").replace(
        discretisation__rim_element_size=0.25e-3, discretisation__rim_nc_levels=1,
        loading__dt_initial=0.5, loading__dt_max=1.0, loading__normal_steps=3,
        loading__stop_after_gross_sliding=0.1e-3)
    out = tmp_path_factory.mktemp("sphere")
    res = run_contact(scene, out, progress=False)
    return scene, out, res


def test_nonconforming_rim_refinement_of_the_study_mesh():
    """One hanging-node level halves the elements near the summit of the graded base mesh, the
    new surface nodes lie on the sphere (the cap area gets closer to the exact one)."""
    scene = load_scene(ROOT / "scenes" / "sphere_shear_P0.27_neohookean.toml").replace(
        discretisation__rim_element_size=0.25e-3, discretisation__rim_nc_levels=1)
    base = build_mesh(scene.replace(discretisation__rim_element_size=0.5e-3,
                                    discretisation__rim_nc_levels=0))
    mesh = build_mesh(scene)
    assert mesh.Nonconforming() and not base.Nonconforming()
    assert refinement.element_sizes(mesh).min() == pytest.approx(0.5 * refinement.element_sizes(base).min(),
                                                              rel=0.05)
    assert mesh.GetNE() >= base.GetNE() + 7 * 30  # the ~40 elements meeting the ball split into 8
    assert meshing.mesh_quality(mesh)["min_detJ"] > 0
    exact = meshing.mesh_geometry(mesh).exact_boundary_areas()[meshing.CONTACT]
    err = [abs(meshing.boundary_areas(m)[meshing.CONTACT] / exact - 1) for m in (base, mesh)]
    assert err[1] < err[0]


def test_coarse_shear_run_reaches_gross_sliding_on_the_friction_line(coarse_run):
    scene, out, res = coarse_run
    assert res.status == "ok"
    rows = read_history(out / "history.csv")
    assert len(rows) == len(res.history)
    k = static_point(rows)
    assert k is not None, "no gross sliding"
    sigma = scene.effects.shear_strength
    last = rows[-1]
    assert last["n_stick"] == 0 and last["Q"] == pytest.approx(sigma * last["A"], rel=0.01)
    # at the onset of sliding the nodes lifted just before still carry decaying traction
    # (Prakash-Clifton, theory.md section 4), so Q_s >= sigma A_s; it decays within a few tau
    assert rows[k]["Q"] >= sigma * rows[k]["A"] * (1 - 1e-6)
    assert last["d"] >= rows[k]["d"] + scene.loading.stop_after_gross_sliding * (1 - 1e-9)
    for r in rows:  # force balance every step
        assert r["P_contact"] == pytest.approx(r["P"], rel=1e-6)


def test_mechanism_shares_add_up_and_shrink_the_area(coarse_run):
    scene, out, res = coarse_run
    rows = read_history(out / "history.csv")
    shear = [r for r in rows if r["phase"] == "shear"]
    normal = [r for r in rows if r["phase"] == "normal"]
    assert all(math.isnan(r["lift"]) for r in normal[:-1])  # before d = 0 there is no S_0
    assert all(normal[-1][k] == 0 for k in ("lift", "lay", "dil", "comp", "total", "global_lift"))
    A0 = normal[-1]["A"]
    for r in shear:
        assert r["lift"] + r["lay"] + r["dil"] + r["comp"] == pytest.approx(r["total"], abs=1e-10)
        assert r["total"] == pytest.approx((r["A"] - A0) / A0, rel=1e-9, abs=1e-10)  # 12 digits in the CSV
        assert r["lift"] <= 0 <= r["lay"] and r["comp"] <= 0 <= r["dil"]
    s = summary_row(rows, 0.27, scene.material.model)
    assert 0.5 < s["As_over_A0"] < 1.0      # shear shrinks the contact (theory.md section 1)
    assert s["lift"] < 0 and s["total"] < 0
    assert s["lpar_over_lperp_s"] < 1.0     # ... more along the shear direction
    # the sizes at d = 0: a circle, l_par = l_perp within an element
    h = scene.discretisation.rim_element_size
    assert normal[-1]["l_par"] == pytest.approx(normal[-1]["l_perp"], abs=2 * h)
    # ... and its equivalent radius agrees with the area's within an element
    assert math.sqrt(normal[-1]["l_par"] * normal[-1]["l_perp"]) / 2 == pytest.approx(
        math.sqrt(A0 / math.pi), abs=h)


def test_outputs_of_the_shear_run(coarse_run):
    scene, out, res = coarse_run
    from mfemcontact.io import plots

    snaps = sorted((out / "surface").glob("step_*.npz"))
    assert len(snaps) == len(res.history)
    last = np.load(snaps[-1])
    assert int(last["active"].sum()) == res.history[-1]["n_contact"]
    assert res.static_u is not None
    paths = [plots.plot_mechanisms(res.history, out),
             plots.plot_contact_maps(out, [0.0, res.history[-1]["d"]], out),
             plots.plot_surface_dilation(out, res.history[-1]["d"], out),
             plots.plot_stress_slices(res.problem.body, res.static_u, out)]
    assert all(p.stat().st_size > 10_000 for p in paths)


def test_area_at_zero_shear_converges_towards_hertz(tmp_path):
    """P = 0.03 N (a_H / R = 0.05): neo-Hookean A_0 against pi a_Hertz^2 at two rim sizes.

    The nodal tributary area in contact overestimates the area by O(h) (the last
    contact node carries its whole tributary patch): the error must fall at
    first order, and the Richardson extrapolation 2 A(h/2) - A(h) must be close
    to Hertz within the model error of Hertz's idealisation (small strain, half-space),
    O(a/R) = 0.05 at this load (measured 0.972, i.e. 2.8 % below)."""
    P = 0.03
    base = load_scene(ROOT / "scenes" / "sphere_shear_P0.27_neohookean.toml").replace(
        loading__normal_load=P, loading__shear_distance=0.0, loading__normal_steps=2)
    m = base.material
    a = analytic.hertz_contact_radius(P, base.geometry.cap_radius, m.E, m.nu)
    ratios = []
    for h in (a / 3, a / 6):
        sc = base.replace(discretisation__rim_element_size=h, discretisation__rim_nc_levels=1)
        res = run_contact(sc, tmp_path / f"hertz-{h:.3g}", progress=False)
        ratios.append(res.history[-1]["A"] / (math.pi * a * a))
    errors = [abs(r - 1) for r in ratios]
    rate = math.log2(errors[0] / errors[1])
    extrapolated = 2 * ratios[1] - ratios[0]
    print(f"A0 / (pi a^2) at h = a/3, a/6: {ratios}; rate {rate:.2f}; Richardson {extrapolated:.4f}")
    assert errors[1] < errors[0]
    assert 0.7 < rate < 1.6
    assert extrapolated == pytest.approx(1.0, abs=a / base.geometry.cap_radius)
