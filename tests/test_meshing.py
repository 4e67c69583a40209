"""Geometry checks of mfemcontact.fem.meshing against exact volumes, areas and surfaces."""

import math

import numpy as np
import pytest
import mfem.ser as mfem

from mfemcontact import InputError
from mfemcontact.fem import meshing as M
from mfemcontact.fem import refinement as R


# ---------------------------------------------------------------- helpers


def node_coords(mesh):
    nodes = mesh.GetNodes()
    fes = nodes.FESpace()
    assert fes.GetOrdering() == mfem.Ordering.byVDIM
    return fes, nodes.GetDataArray().reshape(-1, 3)


def bdr_dofs(mesh, attr):
    fes, _ = node_coords(mesh)
    dofs = set()
    for i in range(mesh.GetNBE()):
        if mesh.GetBdrAttribute(i) == attr:
            dofs.update(fes.GetBdrElementDofs(i))
    return np.array(sorted(dofs))


def master_dofs(mesh):
    """Scalar node dofs that are true (not hanging) dofs of the nodal space."""
    fes, X = node_coords(mesh)
    Rm = fes.GetConformingRestriction()
    if Rm is None:
        return np.arange(len(X))
    cols = np.asarray(Rm.GetJArray()).copy()
    return np.unique(cols // 3)  # byVDIM: vdof = 3 * dof + component


def outward_normal_check(mesh, expected):
    """Fraction of boundary elements whose MFEM normal agrees with expected(attr, x)."""
    ip = mfem.IntegrationPoint()
    ip.Set2(0.5, 0.5)
    nor = mfem.Vector(3)
    good = 0
    for i in range(mesh.GetNBE()):
        T = mesh.GetBdrElementTransformation(i)
        T.SetIntPoint(ip)
        mfem.CalcOrtho(T.Jacobian(), nor)
        x = np.array(T.Transform(ip))  # PyMFEM returns the point
        good += float(nor.GetDataArray() @ expected(mesh.GetBdrAttribute(i), x)) > 0
    return good / mesh.GetNBE()


def rel(a, b):
    return abs(a / b - 1.0)


# ---------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def cap1():
    return M.sphere_cap_mesh()


@pytest.fixture(scope="module")
def cap2():
    return M.sphere_cap_mesh(order=2)


@pytest.fixture(scope="module")
def hs1():
    return M.halfspace_cylinder_mesh()


# ---------------------------------------------------------------- sphere cap


def test_candidate_contact_region_radius():
    a_h = (3 * 2.12 * 9.42e-3 / (16 * 0.6e6)) ** (1 / 3)
    assert M.candidate_contact_region_radius(2.12, 9.42e-3, 0.6e6) == pytest.approx(1.3 * a_h, rel=1e-14)
    assert M.candidate_contact_region_radius(2.12, 9.42e-3, 0.6e6, factor=1.0) == pytest.approx(1.8405e-3, rel=1e-3)
    # the default contact region of the cap mesh covers every load case of theory.md section 1
    worst = max(M.candidate_contact_region_radius(P, 9.42e-3, mu) for P, mu in [(2.12, 0.6e6), (1.85, 0.5e6)])
    assert worst < 2.5e-3


def test_cap_default_mesh(cap1):
    g = M.mesh_geometry(cap1)
    assert isinstance(g, M.SphereCapGeometry)
    assert 2000 <= cap1.GetNE() <= 10000
    assert sorted(cap1.bdr_attributes.ToList()) == [1, 2, 3, 4]
    assert cap1.attributes.ToList() == [1]
    q = M.mesh_quality(cap1)
    assert q["min_detJ"] > 0 and q["max_aspect"] < 12 and q["n_elements"] == cap1.GetNE()
    _, X = node_coords(cap1)
    assert X[:, 2].max() == pytest.approx(0.0, abs=1e-15)  # summit on the plane z = 0
    assert X[:, 2].min() == pytest.approx(-8e-3, rel=1e-14)
    assert X[:, 1].min() == pytest.approx(0.0, abs=1e-15)  # half model y >= 0
    assert np.hypot(X[:, 0], X[:, 1]).max() == pytest.approx(15e-3, rel=1e-13)
    # trilinear geometry: O(h^2) chord errors only
    assert rel(M.mesh_volume(cap1), g.exact_volume()) < 3e-3


def test_cap_curved_geometry_exact(cap2):
    g = M.mesh_geometry(cap2)
    assert M.mesh_quality(cap2)["min_detJ"] > 0
    assert rel(M.mesh_volume(cap2), g.exact_volume()) < 1e-6
    areas, exact = M.boundary_areas(cap2), g.exact_boundary_areas()
    assert set(areas) == set(exact) == {1, 2, 3, 4}
    for attr in exact:
        assert rel(areas[attr], exact[attr]) < 3e-6, attr
    _, X = node_coords(cap2)
    cap = bdr_dofs(cap2, M.CONTACT)
    r = np.linalg.norm(X[cap] - g.sphere_center, axis=1)
    np.testing.assert_allclose(r, g.cap_radius, rtol=1e-13)
    assert np.hypot(X[cap, 0], X[cap, 1]).max() == pytest.approx(g.cap_base_radius, rel=1e-13)
    lateral = bdr_dofs(cap2, M.FREE)
    lateral = lateral[X[lateral, 2] < g.z_shoulder - 1e-9]
    np.testing.assert_allclose(np.hypot(X[lateral, 0], X[lateral, 1]), 15e-3, rtol=1e-13)
    np.testing.assert_allclose(X[bdr_dofs(cap2, M.BOTTOM), 2], g.z_bottom, rtol=1e-14)
    np.testing.assert_allclose(X[bdr_dofs(cap2, M.SYMMETRY), 1], 0.0, atol=1e-18)


def test_cap_volume_converges_with_order_and_size():
    g = M.mesh_geometry(M.sphere_cap_mesh(element_size=3e-3))
    e_coarse = rel(M.mesh_volume(M.sphere_cap_mesh(element_size=3e-3)), g.exact_volume())
    e_fine = rel(M.mesh_volume(M.sphere_cap_mesh(element_size=1.5e-3)), g.exact_volume())
    e_p3 = rel(M.mesh_volume(M.sphere_cap_mesh(element_size=3e-3, order=3)), g.exact_volume())
    assert e_fine < e_coarse / 2.5  # about h^2
    assert e_p3 < 1e-7


def test_cap_boundary_normals_outward(cap1):
    g = M.mesh_geometry(cap1)

    def expected(attr, x):
        if attr == M.BOTTOM:
            return np.array([0, 0, -1.0])
        if attr == M.SYMMETRY:
            return np.array([0, -1.0, 0])
        if attr == M.CONTACT:
            return x - g.sphere_center
        if abs(x[2] - g.z_shoulder) < 1e-12:
            return np.array([0, 0, 1.0])
        return np.array([x[0], x[1], 0.0])

    assert outward_normal_check(cap1, expected) == 1.0


def test_cap_full_model():
    m = M.sphere_cap_mesh(half=False, order=2, element_size=3e-3)
    g = M.mesh_geometry(m)
    assert sorted(m.bdr_attributes.ToList()) == [1, 3, 4]
    assert M.mesh_quality(m)["min_detJ"] > 0
    assert rel(M.mesh_volume(m), g.exact_volume()) < 1e-5
    areas, exact = M.boundary_areas(m), g.exact_boundary_areas()
    for attr in exact:
        assert rel(areas[attr], exact[attr]) < 1e-5, attr
    _, X = node_coords(m)
    assert X[:, 1].min() == pytest.approx(-15e-3, rel=1e-13)


def test_cap_grading_fine_in_contact_region(cap1):
    hf, c, hc = 1.5e-3 / 4, 2.5e-3, 1.5e-3
    g = M.mesh_geometry(cap1)
    C = R._element_corners(cap1)
    rho = np.hypot(C[..., 0], C[..., 1])
    on_top = C[..., 2].max(axis=1) > (g.top_height(rho)).max(axis=1) - 1e-12
    inside = on_top & (rho.max(axis=1) <= c * (1 + 1e-9))
    size = R.element_sizes(cap1)
    assert inside.sum() > 40
    assert size[inside].max() < 1.05 * hf
    assert size.max() < 1.25 * hc
    assert size[on_top & (rho.min(axis=1) > 8e-3)].min() > 2 * hf  # coarse outside


def test_cap_input_errors():
    with pytest.raises(InputError):
        M.sphere_cap_mesh(cap_height=10e-3)
    with pytest.raises(InputError):
        M.sphere_cap_mesh(element_size=-1.0)
    with pytest.raises(InputError):
        M.sphere_cap_mesh(order=0)
    with pytest.raises(InputError):
        M.sphere_cap_mesh(cylinder_radius=5e-3)


# ---------------------------------------------------------------- half-space


def test_halfspace_default_mesh(hs1):
    g = M.mesh_geometry(hs1)
    assert 2000 <= hs1.GetNE() <= 20000
    assert sorted(hs1.bdr_attributes.ToList()) == [2, 3, 4, 5]
    q = M.mesh_quality(hs1)
    assert q["min_detJ"] > 0 and q["max_aspect"] < 15
    assert q["h_min"] < 1e-3 / 8  # fine at the load
    _, X = node_coords(hs1)
    np.testing.assert_allclose(X[bdr_dofs(hs1, M.CONTACT), 2], 0.0, atol=1e-18)
    np.testing.assert_allclose(X[bdr_dofs(hs1, M.FREE), 2], 0.0, atol=1e-18)
    disc = bdr_dofs(hs1, M.CONTACT)
    assert np.hypot(X[disc, 0], X[disc, 1]).max() == pytest.approx(1e-3, rel=1e-13)
    assert X[:, 2].min() == pytest.approx(-20e-3, rel=1e-14)
    assert np.hypot(X[:, 0], X[:, 1]).max() == pytest.approx(20e-3, rel=1e-13)
    assert rel(M.mesh_volume(hs1), g.exact_volume()) < 5e-3
    # element size on the loaded disc
    C = R._element_corners(hs1)
    rho = np.hypot(C[..., 0], C[..., 1]).max(axis=1)
    on_disc = (C[..., 2].max(axis=1) > -1e-15) & (rho <= 1e-3 * (1 + 1e-9))
    assert on_disc.sum() > 50
    assert R.element_sizes(hs1)[on_disc].max() < 1.3 * 1e-3 / 8


def test_halfspace_curved_areas_and_normals():
    m = M.halfspace_cylinder_mesh(order=2, refinement=0.6)
    g = M.mesh_geometry(m)
    assert rel(M.mesh_volume(m), g.exact_volume()) < 2e-5
    areas, exact = M.boundary_areas(m), g.exact_boundary_areas()
    assert set(areas) == {2, 3, 4, 5}
    for attr in exact:
        assert rel(areas[attr], exact[attr]) < 2e-5, attr

    def expected(attr, x):
        if attr == M.SYMMETRY:
            return np.array([0, -1.0, 0])
        if attr in (M.CONTACT, M.FREE):
            return np.array([0, 0, 1.0])
        if abs(x[2] + g.height) < 1e-12:
            return np.array([0, 0, -1.0])
        return np.array([x[0], x[1], 0.0])

    assert outward_normal_check(m, expected) == 1.0


def test_halfspace_refinement_knob():
    n = [M.halfspace_cylinder_mesh(refinement=f).GetNE() for f in (0.5, 1.0)]
    assert n[0] < n[1] / 4


# ---------------------------------------------------------------- box


def test_box_mesh():
    m = M.box_mesh(2e-3, 1e-3, 0.5e-3, 4, 3, 2, order=2)
    assert m.GetNE() == 24
    g = M.mesh_geometry(m)
    assert M.mesh_volume(m) == pytest.approx(1e-9, rel=1e-12)
    areas, exact = M.boundary_areas(m), g.exact_boundary_areas()
    assert set(areas) == {1, 3, 4}
    for attr in exact:
        assert areas[attr] == pytest.approx(exact[attr], rel=1e-12)
    _, X = node_coords(m)
    np.testing.assert_allclose(X[bdr_dofs(m, M.BOTTOM), 2], 0.0, atol=1e-18)
    np.testing.assert_allclose(X[bdr_dofs(m, M.CONTACT), 2], 0.5e-3, rtol=1e-14)
    q = M.mesh_quality(m)
    assert q["max_aspect"] == pytest.approx(2.0, rel=1e-9)  # 0.5 x 0.333 x 0.25 mm cells
    assert q["h_min"] == pytest.approx(0.25e-3) and q["h_max"] == pytest.approx(0.5e-3)


def test_mesh_quality_detects_inverted_element():
    m = M.box_mesh(1.0, 1.0, 1.0, 2, 2, 2)
    _, X = node_coords(m)
    centre = np.argmin(np.linalg.norm(X - 0.5, axis=1))
    X[centre] = [1.4, 1.4, 1.4]  # push the shared centre node through a corner
    m.NodesUpdated()
    assert M.mesh_quality(m)["min_detJ"] < 0


# ---------------------------------------------------------------- refinement, snapping


def test_snap_after_uniform_refinement():
    m = M.sphere_cap_mesh(element_size=3e-3)
    g = M.mesh_geometry(m)
    e0 = rel(M.mesh_volume(m), g.exact_volume())
    m.UniformRefinement()
    assert rel(M.mesh_volume(m), g.exact_volume()) == pytest.approx(e0, rel=1e-6)  # same polyhedron
    moved = R.snap_to_geometry(m)
    assert 0 < moved < 1e-4
    assert rel(M.mesh_volume(m), g.exact_volume()) < e0 / 3
    _, X = node_coords(m)
    cap = bdr_dofs(m, M.CONTACT)
    np.testing.assert_allclose(np.linalg.norm(X[cap] - g.sphere_center, axis=1), g.cap_radius, rtol=1e-13)
    rim = np.intersect1d(cap, bdr_dofs(m, M.FREE))  # cap/shoulder circle
    np.testing.assert_allclose(X[rim, 2], g.z_shoulder, rtol=1e-13)
    np.testing.assert_allclose(np.hypot(X[rim, 0], X[rim, 1]), g.cap_base_radius, rtol=1e-13)
    V = np.array([m.GetVertexArray(i) for i in range(m.GetNV())])
    np.testing.assert_array_equal(V, X[: m.GetNV()])  # vertices follow the nodes
    assert M.mesh_quality(m)["min_detJ"] > 0


def test_snap_halfspace_disc_edge():
    m = M.halfspace_cylinder_mesh(refinement=0.5)
    g = M.mesh_geometry(m)
    m.UniformRefinement()
    a0 = rel(M.boundary_areas(m)[M.CONTACT], g.exact_boundary_areas()[M.CONTACT])
    R.snap_to_geometry(m)
    a1 = rel(M.boundary_areas(m)[M.CONTACT], g.exact_boundary_areas()[M.CONTACT])
    assert a1 < a0 / 3
    _, X = node_coords(m)
    np.testing.assert_allclose(X[bdr_dofs(m, M.FREE), 2], 0.0, atol=1e-18)


@pytest.mark.parametrize("order", [1, 2])
def test_refine_near_nonconforming(order):
    m = M.sphere_cap_mesh(element_size=3e-3, order=order)
    g = M.mesh_geometry(m)
    e0 = rel(M.mesh_volume(m), g.exact_volume())
    ne0 = m.GetNE()
    radius, target = 1.2e-3, 0.2e-3
    passes = R.refine_near(m, [0.0, 0.0, 0.0], radius, target)
    assert passes >= 1 and m.GetNE() > ne0 and m.Nonconforming()
    # hanging nodes exist: conforming H1 space is smaller than the broken one
    fec = mfem.H1_FECollection(order, 3)
    fes = mfem.FiniteElementSpace(m, fec, 3)
    assert fes.GetConformingVSize() < fes.GetVSize()
    assert fes.GetConformingProlongation() is not None
    # every element meeting the ball is small enough
    C = R._element_corners(m)
    lo, hi = C.min(axis=1), C.max(axis=1)
    meets = np.linalg.norm(np.maximum(0, np.maximum(lo, -hi)), axis=1) <= radius
    assert R.element_sizes(m)[meets].max() <= target * (1 + 1e-9)
    # geometry still right: volume, positive Jacobians, true cap nodes on the sphere
    assert rel(M.mesh_volume(m), g.exact_volume()) <= e0 * 1.001 + 1e-7
    assert M.mesh_quality(m)["min_detJ"] > 0
    _, X = node_coords(m)
    cap = np.intersect1d(bdr_dofs(m, M.CONTACT), master_dofs(m))
    r = np.linalg.norm(X[cap] - g.sphere_center, axis=1)
    np.testing.assert_allclose(r, g.cap_radius, rtol=1e-13)
    # watertight: hanging nodes are the interpolation of their masters (x = P R x)
    nfes = m.GetNodes().FESpace()
    P, Rm = nfes.GetConformingProlongation(), nfes.GetConformingRestriction()
    xc, x2 = mfem.Vector(Rm.Height()), mfem.Vector(P.Height())
    Rm.Mult(m.GetNodes(), xc)
    P.Mult(xc, x2)
    np.testing.assert_allclose(x2.GetDataArray(), m.GetNodes().GetDataArray(), rtol=0, atol=1e-15)
    # hanging nodes sit on their (coarse) master faces, close to the sphere
    allcap = bdr_dofs(m, M.CONTACT)
    assert np.abs(np.linalg.norm(X[allcap] - g.sphere_center, axis=1) / g.cap_radius - 1).max() < 1e-3


def _layered_cap(levels, depth_layers, band=None, size=0.1e-3, region=1.2e-3):
    m = M.sphere_cap_mesh(element_size=3e-3, contact_element_size=size * 2 ** levels,
                          contact_region_radius=region)
    marked = R.refine_surface_layer(m, size, levels, region, depth_layers, band=band)
    return m, marked


def _columns(m, rho0):
    """Sizes and depths (top corner) of the elements whose corners straddle rho = rho0 on y ~ 0."""
    g = M.mesh_geometry(m)
    C = R._element_corners(m)
    rho = np.hypot(C[..., 0], C[..., 1])
    hit = (rho.min(axis=1) <= rho0) & (rho.max(axis=1) >= rho0) & (C[..., 1].min(axis=1) <= 1e-12)
    depth = (g.top_height(rho) - C[..., 2]).min(axis=1)
    return R.element_sizes(m)[hit], depth[hit]


@pytest.mark.parametrize("depth_layers", [2, 4])
def test_surface_layer_graded_into_the_depth(depth_layers):
    """Each level is depth_layers of its elements deep: at the rim the finest elements stop at
    depth_layers x size, the next ones at about twice that, and the bulk under the layer keeps
    the base size; the geometry stays exact (cap nodes on the sphere, positive Jacobians)."""
    size, levels = 0.1e-3, 2
    m, marked = _layered_cap(levels, depth_layers, size=size)
    assert len(marked) == levels and min(marked) > 0 and m.Nonconforming()
    h, depth = _columns(m, 0.6e-3)
    fine = h <= 1.5 * size
    assert fine.any()
    # the finest elements are the top depth_layers layers, none deeper
    assert depth[fine].max() < (depth_layers - 0.5) * size + 1e-9
    assert depth[fine].max() > (depth_layers - 1.5) * size
    # below 2 x depth_layers x (2 size) nothing is refined: the base size (4 size) again
    deep = depth > 2.0 * depth_layers * 2 * size + 1e-9
    assert deep.any() and h[deep].min() > 3.0 * size
    assert M.mesh_quality(m)["min_detJ"] > 0
    g = M.mesh_geometry(m)
    _, X = node_coords(m)
    cap = np.intersect1d(bdr_dofs(m, M.CONTACT), master_dofs(m))
    np.testing.assert_allclose(np.linalg.norm(X[cap] - g.sphere_center, axis=1), g.cap_radius, rtol=1e-13)


def test_surface_layer_grows_as_the_area_not_the_volume():
    """One more level (half the size) multiplies the refined elements by about 4 (a surface
    layer of fixed depth in elements), where the refined ball of refine_near multiplies by 8."""
    region = 1.2e-3
    ne = []
    for levels in (2, 3):
        base = M.sphere_cap_mesh(element_size=3e-3, contact_element_size=0.4e-3,
                                 contact_region_radius=region)
        n0 = base.GetNE()
        R.refine_surface_layer(base, 0.4e-3 / 2 ** levels, levels, region, 2)
        ne.append(base.GetNE() - n0)
    assert 3.0 < ne[1] / ne[0] < 5.5
    ball = []
    for passes in (2, 3):
        base = M.sphere_cap_mesh(element_size=3e-3, contact_element_size=0.4e-3,
                                 contact_region_radius=region)
        n0 = base.GetNE()
        R.refine_near(base, [0.0, 0.0, 0.0], region, 1e-9, max_passes=passes)
        ball.append(base.GetNE() - n0)
    assert ball[1] / ball[0] > 6.0


def test_surface_layer_band_last_level_only():
    """With a band, the last level refines only the band: no finest element away from it."""
    size, levels, band = 0.1e-3, 2, (0.5e-3, 0.8e-3)
    m, _ = _layered_cap(levels, 2, band=band, size=size)
    C = R._element_corners(m)
    rho = np.hypot(C[..., 0], C[..., 1])
    fine = R.element_sizes(m) <= 1.5 * size
    assert fine.any()
    # a finest element either meets the band or is a 2:1 transition neighbour of one
    assert rho.min(axis=1)[fine].min() >= band[0] - 4 * size
    assert rho.max(axis=1)[fine].max() <= band[1] + 4 * size
    assert (_columns(m, 0.2e-3)[0] > 1.5 * size).all()


def test_bulk_levels_refine_the_bulk_under_the_disc():
    """The first bulk_levels levels refine everything under the disc down to the depth of the
    region (the Hertz field), the others only the surface layer."""
    size, levels, region = 0.1e-3, 2, 0.8e-3
    m, _ = _layered_cap(levels, 2, size=size, region=region)
    mb = M.sphere_cap_mesh(element_size=3e-3, contact_element_size=size * 2 ** levels,
                           contact_region_radius=region)
    R.refine_surface_layer(mb, size, levels, region, 2, bulk_levels=1)
    assert mb.GetNE() > m.GetNE()
    h, depth = _columns(mb, 0.3e-3)
    mid = (depth > 0.3e-3) & (depth < 0.6e-3)  # under the layer, inside the region's depth
    assert mid.any() and h[mid].max() <= 2.0 * size * 1.5
    h0, depth0 = _columns(m, 0.3e-3)
    assert h0[(depth0 > 0.3e-3) & (depth0 < 0.6e-3)].max() > 3.0 * size  # without: the base size
    with pytest.raises(InputError, match="bulk_levels"):
        R.SurfaceLayer(size, levels, region, 2, bulk_levels=3)


def test_surface_layer_input_errors():
    m = M.sphere_cap_mesh(element_size=3e-3)
    with pytest.raises(InputError, match="depth_layers"):
        R.refine_surface_layer(m, 1e-4, 2, 1e-3, 0)
    with pytest.raises(InputError, match="size"):
        R.refine_surface_layer(m, -1e-4, 2, 1e-3, 2)


# ---------------------------------------------------------------- cache


def test_cached_mesh_roundtrip(tmp_path):
    params = dict(element_size=3e-3, order=2)
    m1 = M.cached_mesh("sphere_cap", cache_dir=tmp_path, **params)
    files = sorted(p.name for p in tmp_path.iterdir())
    assert len(files) == 2 and files[0].startswith("sphere_cap-") and files[1].endswith(".mesh")
    m2 = M.cached_mesh("sphere_cap", cache_dir=tmp_path, **params)
    assert m2.GetNE() == m1.GetNE() and m2.GetNBE() == m1.GetNBE()
    np.testing.assert_allclose(node_coords(m2)[1], node_coords(m1)[1], rtol=0, atol=1e-18)
    assert M.mesh_geometry(m2) == M.mesh_geometry(m1)
    assert [m2.GetBdrAttribute(i) for i in range(m2.GetNBE())] == [m1.GetBdrAttribute(i) for i in range(m1.GetNBE())]
    M.cached_mesh("box", cache_dir=tmp_path, lx=1.0, ly=1.0, lz=1.0, nx=1, ny=1, nz=1)
    assert len(list(tmp_path.glob("*.mesh"))) == 2
    with pytest.raises(InputError):
        M.cached_mesh("torus", cache_dir=tmp_path)
    with pytest.raises(InputError):
        M.cached_mesh("box", cache_dir=tmp_path, lx=1.0)


def test_cache_key_covers_the_mesher_source(tmp_path, monkeypatch):
    """The key holds the sha256 of meshing.py itself: an edited mesher (here: its digest
    changed) builds a new file instead of reloading a mesh made by the old code."""
    import hashlib
    from pathlib import Path

    assert M.MESHER_SOURCE_DIGEST == hashlib.sha256(Path(M.__file__).read_bytes()).hexdigest()
    box = dict(lx=1.0, ly=1.0, lz=1.0, nx=1, ny=1, nz=1)
    M.cached_mesh("box", cache_dir=tmp_path, **box)
    M.cached_mesh("box", cache_dir=tmp_path, **box)
    assert len(list(tmp_path.glob("*.mesh"))) == 1
    monkeypatch.setattr(M, "MESHER_SOURCE_DIGEST", "0" * 64)
    M.cached_mesh("box", cache_dir=tmp_path, **box)
    assert len(list(tmp_path.glob("*.mesh"))) == 2
