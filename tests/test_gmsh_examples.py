"""The gmsh example bodies against the built-in cap and against Hertz's elliptic contact."""

from pathlib import Path

import numpy as np
import pytest

from mfemcontact.physics import analytic
from mfemcontact import runner
from mfemcontact.identify import pressure_moment_area
from mfemcontact.io.scene import load_scene

ROOT = Path(__file__).resolve().parents[1]
NORMAL_ONLY = {"loading.shear_distance": 0.0, "output.checkpoint": False}


def normal_contact(scene_file, tmp_path, **overrides):
    scene = load_scene(ROOT / "scenes" / scene_file, {**NORMAL_ONLY, **overrides})
    seen = {}

    def on_step(prob, ev, row):
        seen.update(prob=prob, ev=ev, row=row)

    res = runner.run_contact(scene, tmp_path / scene.name, progress=False, on_step=on_step)
    assert res.status == "ok"
    return seen["prob"], seen["ev"], seen["row"]


def test_gmsh_cap_reproduces_the_builtin_cap(tmp_path):
    """scenes/gmsh_pdms_cap.toml (meshes/pdms_cap.geo) and the built-in cap of
    scenes/demo_shear.toml at the same rim refinement (0.3 mm within 1.3 a_H), P = 0.27 N.
    Measured: approach w 85.05 vs 85.69 um (0.75 %), pressure-moment area A_p 2.776 vs
    2.930 mm^2, nodal A_0 3.147 vs 3.336 mm^2: at this rim size the two node layouts give
    contact areas 5-6 % apart (the built-in A_p itself moves 5 % from rim 0.3 to 0.15 mm)."""
    out = {}
    for name in ("gmsh_pdms_cap.toml", "demo_shear.toml"):
        prob, ev, row = normal_contact(name, tmp_path, **{"loading.normal_steps": 2})
        assert row["P"] == pytest.approx(0.27, rel=1e-9)
        out[name] = (row["w"], pressure_moment_area(prob, ev, True), row["A"])
    (wg, apg, ag), (wb, apb, ab) = out.values()
    print(f"w {wg:.6g} / {wb:.6g}, A_p {apg:.6g} / {apb:.6g}, A {ag:.6g} / {ab:.6g}")
    assert wg == pytest.approx(wb, rel=0.01)
    assert apg == pytest.approx(apb, rel=0.07)
    assert ag == pytest.approx(ab, rel=0.07)


def test_ellipsoidal_cap_is_the_hertz_ellipse(tmp_path):
    """meshes/ellipsoidal_cap.geo (radii of curvature 9.42 and 4.7 mm), linear elastic,
    frictionless, P = 0.1 N: semi-axes from the second moments of the nodal contact forces,
    a^2 = 5 <x^2>_f, b^2 = 5 <y^2>_f (exact for the Hertz pressure), against Johnson's
    closed form (a = 0.745 mm, b = 0.469 mm).  Measured at rim 0.2 mm: +0.31 %, +1.66 %."""
    P = 0.1
    prob, ev, row = normal_contact(
        "gmsh_ellipsoidal_cap.toml", tmp_path, **{
            "material.model": "linear", "effects.friction": "none", "loading.normal_load": P,
            "loading.normal_steps": 2, "discretisation.rim_element_size": 0.2e-3,
            "discretisation.rim_refine_factor": 1.5})
    s = prob.surface
    X = prob.body.X[s.nodes] + ev["u_full"].reshape(-1, 3)[s.nodes]
    f = np.where(ev["active"], ev["areas"] * np.maximum(-ev["lam_N"], 0.0), 0.0)
    a = np.sqrt(5.0 * np.sum(f * X[:, 0] ** 2) / f.sum())
    b = np.sqrt(5.0 * np.sum(f * X[:, 1] ** 2) / f.sum())
    aH, bH = analytic.hertz_elliptic_semi_axes(P, 9.42e-3, 4.7e-3, 1.8e6, 0.49)
    print(f"a {a:.6g} (Hertz {aH:.6g}), b {b:.6g} (Hertz {bH:.6g})")
    assert a == pytest.approx(aH, rel=0.02)
    assert b == pytest.approx(bH, rel=0.02)


def test_hertz_ellipse_closed_form_limits():
    """R1 -> R2: the circle; and Johnson's approximation b/a ~ (R2/R1)^(2/3) (within 1 % for R1/R2 <= 2)."""
    a, b = analytic.hertz_elliptic_semi_axes(0.1, 9.42e-3, 9.42e-3 * (1 - 1e-9), 1.8e6, 0.49)
    aH = analytic.hertz_contact_radius(0.1, 9.42e-3, 1.8e6, 0.49)
    assert a == pytest.approx(aH, rel=1e-6) and b == pytest.approx(aH, rel=1e-6)
    for R2 in (7e-3, 4.7e-3):
        a, b = analytic.hertz_elliptic_semi_axes(0.1, 9.42e-3, R2, 1.8e6, 0.49)
        assert b / a == pytest.approx((R2 / 9.42e-3) ** (2 / 3), rel=0.01)
        # load: P = (2/3) pi a b p0 with A = 1/(2 R1) from eq. (4.39) -- the area grows as P^(2/3)
        a2, b2 = analytic.hertz_elliptic_semi_axes(0.8, 9.42e-3, R2, 1.8e6, 0.49)
        assert a2 == pytest.approx(2 * a, rel=1e-9) and b2 == pytest.approx(2 * b, rel=1e-9)
