"""Half-space under a tangential traction (theory.md section 7): surface loads and the FE study.

Independent references: closed-form resultants of the load under affine motions,
central finite differences of the load stiffness, MFEM's own boundary linear form,
and the closed-form linear-elastic surface displacement of a uniform tangential
traction on a disc (``analytic.cerruti_disc_surface_uz``, verified in test_analytic).

Measured linear-elastic accuracy (nu = 0.49, README): the surface u_z is a
(1 - 2 nu) = 0.02 effect, about 1/50 of |u|, and the discretisation error of u_z does
not scale with (1 - 2 nu) (p = 1 F-bar gives the same absolute error at nu = 0.4999),
so 2 % of u_z needs |u| to about 4e-4 pointwise.  The study's linear discretisation
(scenes/halfspace_linear.toml: p = 3, r/2 on the disc, hanging-node refinement to r/4
within r/2 of the disc edge, 256k dofs) meets 2 % inside and outside (slow test); the
default suite checks the cheaper members of the same family (p = 2 on the same mesh,
p = 3 on the mesh one size coarser) and the p = 1 F-bar levels the hyperelastic study
mesh reaches.
"""

import math

import numpy as np
import pytest

from mfemcontact.problems import halfspace
from mfemcontact.physics.analytic import cerruti_disc_surface_uz
from mfemcontact.fem.body import ElasticBody
from mfemcontact.physics.materials import MaterialLaw
from mfemcontact.fem.meshing import halfspace_cylinder_mesh
from mfemcontact.io.scene import scene_from_dict
from mfemcontact.problems.traction import SurfaceTraction, follower_density

R = 1e-3


def make_scene(model="linear", ratios=(0.1,), load="follower", nu=0.49, **disc):
    d = {"scene": {"kind": "halfspace", "name": f"t_{model.replace('-', '')}"},
         "geometry": {"load_radius": R},
         "material": {"model": model, "E": 1.8e6, "nu": nu},
         "loading": {"traction_ratios": list(ratios), "load_steps": 1},
         "discretisation": {"rim_element_size": R / 8, "element_size": 2.5 * R}}
    if model != "linear":
        d["loading"]["traction_load"] = load
    for k, v in disc.items():
        sec, key = k.split("__")
        d.setdefault(sec, {})[key] = v
    return scene_from_dict(d)


def body_on(refinement=0.5, order=1):
    mesh = halfspace_cylinder_mesh(load_radius=R, refinement=refinement, order=order)
    return ElasticBody(mesh, order, MaterialLaw.neo_hookean(1.0, 50.0), "fbar" if order == 1 else "none")


# --------------------------------------------------------------------------- surface loads
@pytest.fixture(scope="module")
def coarse_body():
    return body_on(0.5, 2)


def test_dead_load_resultant_and_mfem_form(coarse_body):
    b = coarse_body
    dead = SurfaceTraction(b, 3, kind="dead")
    f = dead.force(None, 2.0).reshape(-1, 3).sum(axis=0)
    half_disc = math.pi * R * R / 2
    assert f[0] == pytest.approx(2.0 * half_disc, rel=1e-5)  # order-2 chord error ~ 3e-7
    assert abs(f[1]) < 1e-12 * f[0] and abs(f[2]) < 1e-12 * f[0]
    # the follower load in the reference configuration is the same linear form (own quadrature)
    for direction in ("tangent", "fixed"):
        fol = SurfaceTraction(b, 3, kind="follower", direction=direction)
        f0 = fol.force(np.zeros(b.n_true), 2.0)
        assert np.abs(f0 - dead.force(None, 2.0)).max() < 1e-12 * np.abs(f0).max()
        assert fol.reference_area() == pytest.approx(half_disc, rel=1e-5)


def _affine(b, F):
    X = b.true_coordinates().reshape(-1, 3)
    return (X @ (np.asarray(F) - np.eye(3)).T).ravel()


@pytest.mark.parametrize("theta", [0.0, 0.3])
def test_follower_resultant_under_stretch_and_rotation(coarse_body, theta):
    """u = (R_y(theta) diag(1.3, 0.8, 1) - I) X: current area 1.04 A0, surface tilted by theta."""
    b = coarse_body
    c, s = math.cos(theta), math.sin(theta)
    Ry = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    u = _affine(b, Ry @ np.diag([1.3, 0.8, 1.0]))
    q = 3.0
    tan = SurfaceTraction(b, 3, kind="follower", direction="tangent")
    fix = SurfaceTraction(b, 3, kind="follower", direction="fixed")
    A0 = tan.reference_area()
    assert tan.current_area(u) == pytest.approx(1.04 * A0, rel=1e-12)
    ft = tan.force(u, q).reshape(-1, 3).sum(axis=0)
    ff = fix.force(u, q).reshape(-1, 3).sum(axis=0)
    np.testing.assert_allclose(ft, q * 1.04 * A0 * Ry[:, 0], rtol=0, atol=1e-12 * q * A0)
    np.testing.assert_allclose(ff, q * 1.04 * A0 * np.array([1.0, 0, 0]), rtol=0, atol=1e-12 * q * A0)
    # the dead load does not see the motion
    fd = SurfaceTraction(b, 3, kind="dead").force(u, q).reshape(-1, 3).sum(axis=0)
    assert fd[0] == pytest.approx(q * A0, rel=1e-12)


def test_follower_density_properties(rng):
    a = rng.normal(size=(50, 3))
    d = np.array([1.0, 0, 0])
    g = follower_density(a, 2.0, d)
    n = a / np.linalg.norm(a, axis=1, keepdims=True)
    np.testing.assert_allclose(np.linalg.norm(g, axis=1), 2.0 * np.linalg.norm(a, axis=1), rtol=1e-12)
    np.testing.assert_allclose(np.einsum("ij,ij->i", g, n), 0.0, atol=1e-12)  # tangential
    assert (g[:, 0] > 0).all()
    np.testing.assert_allclose(follower_density(-a, 2.0, d), g, rtol=1e-14)  # orientation-free


@pytest.mark.parametrize("order", [1, 2])
@pytest.mark.parametrize("direction", ["tangent", "fixed"])
def test_follower_stiffness_matches_finite_differences(direction, order, rng):
    b = coarse_body_cache(order)
    tr = SurfaceTraction(b, 3, kind="follower", direction=direction)
    X = b.true_coordinates().reshape(-1, 3)
    u = (2e-4 * np.sin(X @ rng.normal(size=(3, 3)) * 2e3)).ravel()  # 20 % of r, smooth
    du = rng.normal(size=u.size) * 1e-4
    q = 2.0
    _, K = tr.force_and_stiffness(u, q)
    eps = 1e-4
    fd = (tr.force(u + eps * du, q) - tr.force(u - eps * du, q)) / (2 * eps)
    err = np.linalg.norm(fd - K @ du) / np.linalg.norm(K @ du)
    assert err < 1e-6, err
    assert abs(K - K.T).max() > 1e-3 * abs(K).max()  # a follower load is not conservative


_BODIES = {}


def coarse_body_cache(order):
    if order not in _BODIES:
        _BODIES[order] = body_on(0.5, order)
    return _BODIES[order]


# --------------------------------------------------------------------------- linear elasticity
def band_errors(res, q_over_mu):
    """Max |u_z - closed form| / max|closed form| over the top nodes, inside and outside."""
    lv = res.level(q_over_mu)
    X = lv.X
    uz = cerruti_disc_surface_uz(X[:, 0], X[:, 1], lv.q, R, res.mu, res.nu)
    scale = (1 - 2 * res.nu) * lv.q * R / (4 * res.mu)  # = max |closed form|
    rr = np.hypot(X[:, 0], X[:, 1]) / R
    err = np.abs(lv.u[:, 2] - uz) / scale
    inside = err[rr <= 0.8].max()
    outside = err[(rr >= 1.2) & (rr <= 5.0)].max()
    return inside, outside, err, rr


@pytest.fixture(scope="module")
def linear_default():
    return halfspace.run(make_scene("linear", ratios=(0.1, 0.66)))


@pytest.fixture(scope="module")
def linear_coarse():
    return halfspace.run(make_scene("linear", ratios=(0.1,), discretisation__refine_uniform=0,
                                    discretisation__rim_element_size=R / 4,
                                    discretisation__element_size=5 * R))


def test_linear_sign_and_linearity(linear_default):
    res = linear_default
    a, b = res.level(0.1), res.level(0.66)
    np.testing.assert_allclose(a.uz_bar, b.uz_bar, atol=1e-9)  # uz_bar independent of q
    t = a.profile_table(R)
    ahead = (t["x_over_r"] > 0.2) & (t["x_over_r"] < 0.8)
    assert (t["uz_bar"][ahead] < 0).all() and (t["uz_bar"][(t["x_over_r"] < -0.2) & (t["x_over_r"] > -0.8)] > 0).all()
    # inside the disc u_z is linear in x with slope -(1 - 2 nu)/4 (closed form), within 10 %
    mid = np.abs(t["x_over_r"]) < 0.5
    slope = np.polyfit(t["x_over_r"][mid], t["uz_bar"][mid], 1)[0]
    print(f"linear slope in |x| < r/2: {slope:.5f} (closed form {-(1 - 2 * res.nu) / 4:.5f})")
    assert slope == pytest.approx(-(1 - 2 * res.nu) / 4, rel=0.10), slope


def test_linear_matches_closed_form_default_mesh(linear_coarse, linear_default):
    """p = 1 F-bar on the hyperelastic study mesh (12k hexes) against the closed form, with the
    bound from the method's rate instead of a number set above the measured one.

    Next to the edge of the uniform traction the displacement gradient is log-singular, so
    p = 1 converges at first order (at best) in the max norm: halving h (coarse: rim r/4,
    5 r far; default: r/8, 2.5 r) must at least halve the error in the disc (rho <= 0.8 r),
    outside it (1.2..5 r) and in the core (rho <= 0.5 r).  Measured 0.423 -> 0.128,
    1.322 -> 0.280, 0.073 -> 0.028 (ratios 0.30, 0.21, 0.38).  The far band (3..10 r) is set
    by the far-field grading both meshes share (0.108 -> 0.079): it must fall.  This is why
    the linear study uses p = 3 (see the module docstring); the absolute error, 6e-4 to
    1.4e-3 in uz_bar, is what the hyperelastic results carry.
    """
    ci, co, ec, rc = band_errors(linear_coarse, 0.1)
    fi, fo, ef, rf = band_errors(linear_default, 0.1)
    core_c, core_f = ec[rc <= 0.5].max(), ef[rf <= 0.5].max()
    far_c, far_f = ec[(rc >= 3) & (rc <= 10)].max(), ef[(rf >= 3) & (rf <= 10)].max()
    print(f"linear nu=0.49 p=1, coarse -> default mesh: inside {ci:.4f} -> {fi:.4f}, outside "
          f"{co:.4f} -> {fo:.4f}, core {core_c:.4f} -> {core_f:.4f}, far {far_c:.4f} -> {far_f:.4f}")
    assert fi <= 0.5 * ci and fo <= 0.5 * co and core_f <= 0.5 * core_c
    assert far_f < far_c


def test_linear_closed_form_within_2_percent_at_nu_03():
    """Where the coupling is not tiny (1 - 2 nu = 0.4) the same model meets 2 %.

    Mesh r/6 on the disc, grading 1.1 (17k hexes): measured 1.4 % inside, 1.3 % outside
    (the default grading 1.25 gives 1.1 % / 3.0 %: the error outside is set by the
    grading of the far field).
    """
    res = halfspace.run(make_scene("linear", nu=0.3, discretisation__rim_element_size=R / 6),
                        growth=1.1)
    inside, outside, err, rr = band_errors(res, 0.1)
    print(f"linear nu=0.3: inside {inside:.4f}, outside {outside:.4f}")
    assert inside < 0.02 and outside < 0.02


# --------------------------------------------------------------------------- the p = 3 family
LINEAR_SCENE = "scenes/halfspace_linear.toml"


def study_linear(**over):
    """The linear study scene (p = 3, edge refinement), level 0.1, with overrides."""
    from pathlib import Path

    from mfemcontact.io.scene import load_scene

    base = load_scene(Path(__file__).resolve().parents[1] / LINEAR_SCENE)
    over = {"loading.traction_ratios": [0.1], **over}
    return halfspace.run(base.with_overrides(over))


def test_linear_p2_and_coarse_p3():
    """Cheaper members of the study's family (default suite; the study mesh itself is slow).

    Measured: p = 2 on the study mesh (3076 hexes, 77k dofs, 20 s): 16.4 % inside, 25.6 %
    outside; p = 3 on the mesh one size coarser (r on the disc, r/2 at the edge, 1744 hexes,
    146k dofs, 80 s): 35 % inside (at 0.78 r, next to the edge; 8.3 % for rho <= 0.5 r),
    7.6 % outside.  The slow test has p = 3 on the study mesh at 0.9 % / 1.5 %: the error
    falls with p on a fixed mesh and with h at p = 3.
    """
    p2 = study_linear(**{"discretisation.order": 2})
    p3c = study_linear(**{"discretisation.rim_element_size": R / 2})
    assert p3c.n_elements < p2.n_elements  # the coarser member (no pinned counts: the mesher may change)
    i2, o2, _, _ = band_errors(p2, 0.1)
    i3, o3, e3, rr3 = band_errors(p3c, 0.1)
    print(f"p = 2 study mesh ({p2.n_dofs} dofs): inside {i2:.4f} outside {o2:.4f}; "
          f"p = 3 coarse ({p3c.n_dofs} dofs): inside {i3:.4f} outside {o3:.4f} "
          f"core {e3[rr3 <= 0.5].max():.4f}")
    assert i2 < 0.20 and o2 < 0.30
    assert i3 < 0.40 and o3 < 0.09 and e3[rr3 <= 0.5].max() < 0.10


@pytest.mark.slow
def test_linear_closed_form_within_2_percent_study_mesh():
    """The study's linear scene: u_z within 2 % of the closed form inside and outside.

    p = 3, 3076 hexes, 256k dofs, 2-4 min.  Measured 0.91 % inside (rho <= 0.8 r), 1.48 %
    outside (1.2 r <= rho <= 5 r), 0.24 % for rho <= 0.5 r; against 35 % / 7.6 % on the
    coarser p = 3 mesh and 16 % / 26 % at p = 2 on this mesh (default-suite test).
    """
    res = study_linear()
    assert res.order == 3
    inside, outside, err, rr = band_errors(res, 0.1)
    print(f"linear p = 3 study mesh ({res.n_dofs} dofs, {res.wall_time:.0f} s): inside {inside:.4f}, "
          f"outside {outside:.4f}, core {err[rr <= 0.5].max():.4f}")
    assert inside < 0.02 and outside < 0.02
    assert err[rr <= 0.5].max() < 0.005


# --------------------------------------------------------------------------- hyperelastic limit
@pytest.mark.parametrize("model", ["neo-hookean", "mooney-rivlin"])
def test_hyperelastic_small_load_approaches_linear(model, linear_coarse):
    """uz_bar(q) of the hyperelastic models -> the linear uz_bar as q -> 0, linearly in q.

    Coarse mesh (3.6k hexes), follower load.  Measured max |uz_bar - linear| / max |linear|
    (r <= 3 r): NH 0.033, 0.066 at q/mu = 0.005, 0.01; MR 0.053, 0.106; the linear
    extrapolation 2 uz_bar(0.005) - uz_bar(0.01) matches the linear model to 3e-4 / 4e-4.
    """
    kw = dict(discretisation__rim_element_size=R / 4, discretisation__element_size=5 * R)
    hyp = halfspace.run(make_scene(model, ratios=(0.005, 0.01), **kw))
    assert hyp.completed, hyp.reason
    lin = linear_coarse.level(0.1)
    np.testing.assert_array_equal(hyp.level(0.01).X, lin.X)
    ul = lin.uz_bar
    near = np.hypot(*lin.X[:, :2].T) <= 3 * R
    scale = np.abs(ul[near]).max()
    u1, u2 = hyp.level(0.005).uz_bar, hyp.level(0.01).uz_bar
    d1 = np.abs(u1 - ul)[near].max() / scale
    d2 = np.abs(u2 - ul)[near].max() / scale
    d0 = np.abs(2 * u1 - u2 - ul)[near].max() / scale
    print(f"{model}: |uz_bar - linear| / max|linear| = {d1:.4f} (q/mu = 0.005), {d2:.4f} (0.01), "
          f"extrapolated to 0: {d0:.2e}")
    assert d2 < 0.15
    assert d2 / d1 == pytest.approx(2.0, rel=0.05)  # first order in q
    assert d0 < 5e-3


# --------------------------------------------------------------------------- slow: truncation, refinement
@pytest.mark.slow
def test_truncation_radius_20_vs_30():
    """Neo-Hookean at q/mu = 0.66: 20 r -> 30 r moves uz_bar near the disc by < 1 % of max.

    Compared at the profile nodes, which are the same near the disc (the grading is a
    function of rho; 2.721 r vs 2.725 r at the farthest compared node).  Measured (2.5 min):
    0.96 % of max |uz_bar| for |rho/r - 1| > 0.2 (largest at x = -0.78 r), 2.6 % at the
    leading edge x = r, where the profile is not mesh-converged either (r/8 -> r/16 moves
    it by 22 %); the linear model, whose truncation data is exact, moves by 0.0003 in
    uz_bar too (5 % of its tiny max): what is left is far-mesh discretisation, not truncation.
    """
    a = halfspace.run(make_scene("neo-hookean", ratios=(0.4, 0.66)))
    b = halfspace.run(make_scene("neo-hookean", ratios=(0.4, 0.66), geometry__radius_factor=30.0,
                                 geometry__height_factor=30.0))
    assert a.completed and b.completed
    ta, tb = a.level(0.66).profile_table(R), b.level(0.66).profile_table(R)
    near = np.abs(ta["x_over_r"]) <= 3.0
    x, ua = ta["x_over_r"][near], ta["uz_bar"][near]
    j = np.abs(tb["x_over_r"][None, :] - x[:, None]).argmin(axis=1)
    assert np.abs(tb["x_over_r"][j] - x).max() < 0.01  # the same profile nodes (to 0.4 % at 2.7 r)
    ub = tb["uz_bar"][j]
    d = np.abs(ua - ub) / np.abs(ua).max()
    off_edge = np.abs(np.abs(x) - 1.0) > 0.2
    print(f"truncation 20 r -> 30 r: max |d uz_bar| / max |uz_bar| = {d[off_edge].max():.4f} "
          f"(|x/r| - 1 > 0.2), {d.max():.4f} overall")
    assert d[off_edge].max() < 0.01
    assert d.max() < 0.03
