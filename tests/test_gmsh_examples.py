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


def shear_run(scene_file, tmp_path, **overrides):
    """History rows (list of dicts) of a scene's run to its end, and the normal-load end state."""
    scene = load_scene(ROOT / "scenes" / scene_file, {"output.checkpoint": False, **overrides})
    rows, normal = [], {}

    def on_step(prob, ev, row):
        rows.append(dict(row))
        if row["phase"] == "normal":
            normal.update(prob=prob, ev=ev, row=row)

    res = runner.run_contact(scene, tmp_path / scene.name, progress=False, on_step=on_step)
    assert res.status == "ok"
    return rows, normal


def test_gmsh_cap_reproduces_the_builtin_cap(tmp_path):
    """scenes/gmsh_pdms_cap.toml (meshes/pdms_cap.geo, structured: its cap nodes where the
    built-in cap has them) and the built-in cap of scenes/demo_shear.toml at the same rim
    resolution (0.3 mm), P = 0.27 N, sheared to gross sliding.  A_0 within 0.5 % and A(Q) within
    1 % (the gmsh area interpolated at the built-in's Q on the shear branch while nodes stick,
    up to the static point).  Measured: A_0 -0.02 %, A(Q) within 0.47 %, w +0.17 %, Q_s -0.1 % (the old
    split-tetrahedra mesh: A_0 -5.7 %, results/gmsh/cap_causes.csv)."""
    out = {}
    for name in ("gmsh_pdms_cap.toml", "demo_shear.toml"):
        rows, normal = shear_run(name, tmp_path)
        assert normal["row"]["P"] == pytest.approx(0.27, rel=1e-9)
        shear = [r for r in rows if r["phase"] != "normal"]
        # the branch while nodes stick: up to the last step before the static point
        last = max(i for i, r in enumerate(shear) if r["n_stick"] > 0)
        branch = shear[:last + 1]
        out[name] = dict(A0=normal["row"]["A"], w=normal["row"]["w"],
                         Ap=pressure_moment_area(normal["prob"], normal["ev"], True),
                         Q=np.array([r["Q"] for r in branch]), A=np.array([r["A"] for r in branch]))
    g, b = out["gmsh_pdms_cap.toml"], out["demo_shear.toml"]
    assert np.all(np.diff(g["Q"]) > 0) and np.all(np.diff(b["Q"]) > 0)  # Q rises to the static point
    inside = (b["Q"] >= g["Q"][0]) & (b["Q"] <= g["Q"][-1])
    dA = np.interp(b["Q"][inside], g["Q"], g["A"]) / b["A"][inside] - 1
    print(f"A0 {g['A0'] / b['A0'] - 1:+.4%}, A_p {g['Ap'] / b['Ap'] - 1:+.4%}, "
          f"w {g['w'] / b['w'] - 1:+.4%}, A(Q) max {np.abs(dA).max():.4%} over {inside.sum()} steps")
    assert g["A0"] == pytest.approx(b["A0"], rel=0.005)
    assert inside.sum() >= 4 and np.abs(dA).max() < 0.01
    assert g["w"] == pytest.approx(b["w"], rel=0.01)
    assert g["Ap"] == pytest.approx(b["Ap"], rel=0.01)


def test_ellipsoidal_cap_is_the_hertz_ellipse(tmp_path):
    """meshes/pdms_cap.geo with Ry (radii of curvature 9.42 and 4.7 mm), linear elastic,
    frictionless, P = 0.1 N: semi-axes from the second moments of the nodal contact forces,
    a^2 = 5 <x^2>_f, b^2 = 5 <y^2>_f (exact for the Hertz pressure), against Johnson's
    closed form (a = 0.745 mm, b = 0.469 mm), on the 0.2 mm grid bisected once within
    1.5 a_H (rim 0.1 mm).  Measured: a +0.66 %, b +0.41 %; at rim 0.2 / 0.1 / 0.05 mm b is
    +4.0 / +0.41 / +0.20 % (results/gmsh/ellipse_convergence.csv: it converges to the closed form)."""
    P = 0.1
    prob, ev, row = normal_contact(
        "gmsh_ellipsoidal_cap.toml", tmp_path, **{
            "material.model": "linear", "effects.friction": "none", "loading.normal_load": P,
            "loading.normal_steps": 2,
            "geometry.parameters": {"R": 9.42e-3, "Ry": 4.7e-3, "lc": 3e-3, "lc_contact": 0.2e-3},
            "discretisation.rim_element_size": 0.1e-3, "discretisation.rim_nc_levels": 1,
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


def test_finite_cylinder_reaches_its_static_point(tmp_path):
    """scenes/gmsh_finite_cylinder.toml (the 2 mm cylindrical cap, P = 1 N) slides: a step
    with every contact node slipping, where Q is the Tresca force sigma A of the strip."""
    rows, normal = shear_run("gmsh_finite_cylinder.toml", tmp_path)
    static = [r for r in rows if r["phase"] != "normal" and r["n_stick"] == 0 and r["n_slip"] > 0]
    assert static, [(r["d"], r["n_stick"]) for r in rows]
    r = static[0]
    print(f"static point d = {r['d']:.4g} m, Q = {r['Q']:.4g} N, A = {r['A']:.4g} m^2")
    assert r["Q"] == pytest.approx(0.41e6 * r["A"], rel=0.05)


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
