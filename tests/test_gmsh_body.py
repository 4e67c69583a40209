"""geometry.type = "gmsh": .geo safety, physical-group mapping, bad inputs, two-material patch test."""

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from mfemcontact.fem import gmsh_body, meshing, refinement
from mfemcontact.fem.body import ElasticBody, StaticProblem
from mfemcontact.errors import InputError
from mfemcontact.physics.materials import MaterialLaw
from mfemcontact.io.scene import load_scene
from mfemcontact.fem.body import direct_solve

ROOT = Path(__file__).resolve().parents[1]


def box_geo(groups=("bottom", "contact", "free"), split=None, extra="", nx=2):
    """A 2 x 1 x 1 mm box (z = 0 bottom, z = 1 mm top), transfinite hexes; ``split``: two
    physical volumes "soft" (x < 1 mm) and "stiff" (x > 1 mm)."""
    sel = {
        "bottom": "Surface In BoundingBox{-e, -e, -e, 2e-3 + e, 1e-3 + e, e}",
        "contact": "Surface In BoundingBox{-e, -e, 1e-3 - e, 2e-3 + e, 1e-3 + e, 1e-3 + e}",
        "top": "Surface In BoundingBox{-e, -e, 1e-3 - e, 2e-3 + e, 1e-3 + e, 1e-3 + e}",
    }
    lines = ['SetFactory("OpenCASCADE");', "DefineConstant[ n = {%d, Name \"n\"} ];" % nx,
             "e = 1e-7;"]
    if split:
        lines += ["Box(1) = {0, 0, 0, 1e-3, 1e-3, 1e-3};", "Box(2) = {1e-3, 0, 0, 1e-3, 1e-3, 1e-3};",
                  "BooleanFragments{ Volume{1}; Delete; }{ Volume{2}; Delete; }"]
    else:
        lines += ["Box(1) = {0, 0, 0, 2e-3, 1e-3, 1e-3};"]
    lines += ["Transfinite Curve{:} = n + 1;", "Transfinite Surface{:};", "Recombine Surface{:};",
              "Transfinite Volume{:};"]
    named = []
    for g in groups:
        if g in sel:
            lines.append(f"{g}() = {sel[g]};")
            named.append(g)
    lines.append("all() = Abs(CombinedBoundary{ Volume{:}; });")
    if "free" in groups:
        lines.append("free() = all();")
        for g in named:
            lines.append(f"free() -= {g}();")
        named.append("free")
    for g in named:
        lines.append(f'Physical Surface("{g}") = {{{g}()}};')
    if split:
        lines += ['Physical Volume("soft") = {Volume In BoundingBox{-e, -e, -e, 1e-3 + e, 1e-3 + e, 1e-3 + e}};',
                  'Physical Volume("stiff") = {Volume In BoundingBox{1e-3 - e, -e, -e, 2e-3 + e, 1e-3 + e, 1e-3 + e}};']
    return "\n".join(lines) + "\n" + extra


def block_scene(tmp_path, geo_text=None, geo_name="body.geo", materials=None, extra=""):
    if geo_text is not None:
        (tmp_path / geo_name).write_text(geo_text)
    mats = materials or '[material]\nmodel = "linear"\nE = 1e6\nnu = 0.3\n'
    text = textwrap.dedent(f"""\
        [scene]
        kind = "block"
        [geometry]
        type = "gmsh"
        file = "{geo_name}"
        symmetry = "none"
        """) + mats + textwrap.dedent("""\
        [loading]
        top_displacement = [0.0, 0.0, -1e-5]
        load_steps = 1
        [output]
        checkpoint = false
        """) + extra
    path = tmp_path / "scene.toml"
    path.write_text(text)
    return path


def run_cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "mfemcontact", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd, timeout=120)


# --------------------------------------------------------------------------- .geo safety


@pytest.mark.parametrize("command", ['SystemCall "touch {m}";', 'Shell "touch {m}";',
                                     'NonBlockingSystemCall "touch {m}";',
                                     'OnelabRun("x", "touch {m}");',
                                     'Solver.Executable0 = "touch {m}";'])
def test_geo_running_commands_is_refused_before_gmsh(tmp_path, command):
    marker = tmp_path / "marker"
    scene = block_scene(tmp_path, box_geo(extra=command.format(m=marker) + "\n"))
    with pytest.raises(InputError, match="refused before gmsh") as exc:
        load_scene(scene)
    assert "geometry.file" in str(exc.value)
    assert not marker.exists()  # gmsh never saw the script
    # the same through the command line: one error line, exit code 2
    out = run_cli("check", scene)
    assert out.returncode == 2 and not marker.exists()
    err = [ln for ln in out.stderr.splitlines() if ln.startswith("error: ")]
    assert len(err) == 1 and err[0].startswith("error: geometry.file"), out.stderr


def test_geo_include_is_checked_too(tmp_path):
    (tmp_path / "evil.geo").write_text('Shell "echo hi";\n')
    with pytest.raises(InputError, match="Shell"):
        load_scene(block_scene(tmp_path, box_geo(extra='Include "evil.geo";\n')))
    with pytest.raises(InputError, match="computed path"):
        load_scene(block_scene(tmp_path, box_geo(extra='Include StrCat("ev", "il.geo");\n')))


def test_safe_geo_runs_and_parameters_reach_gmsh(tmp_path):
    path = tmp_path / "b.geo"
    path.write_text(box_geo())
    with gmsh_body.open_body(path, {}, symmetry=False) as b:
        assert b.mesh.GetNE() == 8  # n = 2 elements along every edge
        ne2 = b.mesh.GetNE()
        assert b.parameters == {"n": 2.0}
    with gmsh_body.open_body(path, {"n": 3}, symmetry=False) as b:
        assert b.mesh.GetNE() == ne2 * 27 // 8
        areas = meshing.boundary_areas(b.mesh)
    assert areas[meshing.BOTTOM] == pytest.approx(2e-6, rel=1e-12)
    assert areas[meshing.CONTACT] == pytest.approx(2e-6, rel=1e-12)
    assert areas[meshing.FREE] == pytest.approx(6e-6, rel=1e-12)
    with pytest.raises(InputError, match=r"geometry.parameters.lc = .*DefineConstant.*it has: n"):
        with gmsh_body.open_body(path, {"lc": 1.0}, symmetry=False):
            pass


# --------------------------------------------------------------------------- physical groups


def test_regions_and_groups_by_name(tmp_path):
    path = tmp_path / "two.geo"
    path.write_text(box_geo(split=True))
    with gmsh_body.open_body(path, symmetry=False) as b:
        mesh = b.mesh
        assert b.regions == {"soft": 1, "stiff": 2}
        assert gmsh_body.mesh_regions(mesh) == b.regions
        attrs = np.array([mesh.GetAttribute(e) for e in range(mesh.GetNE())])
        C = refinement._element_corners(mesh).mean(axis=1)
        assert np.array_equal(attrs, np.where(C[:, 0] < 1e-3, 1, 2))
        assert set(meshing.boundary_areas(mesh)) == {meshing.BOTTOM, meshing.CONTACT, meshing.FREE}
        # the interface x = 1 mm is no boundary
        assert meshing.boundary_areas(mesh)[meshing.FREE] == pytest.approx(6e-6, rel=1e-12)


def _cli_error(scene):
    out = run_cli("run", scene, "--out", scene.parent / "out")
    assert out.returncode == 2, out.stderr
    assert "Traceback" not in out.stderr + out.stdout
    # one error line (a first run may also print a notice that the numba kernels compile)
    err = [ln for ln in out.stderr.splitlines() if ln.startswith("error: ")]
    assert len(err) == 1, out.stderr
    assert all("error" not in ln.lower() for ln in out.stderr.splitlines() if ln not in err)
    return err[0]


def test_bad_input_missing_file(tmp_path):
    err = _cli_error(block_scene(tmp_path, None, geo_name="nowhere.geo"))
    assert "geometry.file" in err and "no such file" in err


def test_bad_input_mesh_without_contact_group(tmp_path):
    err = _cli_error(block_scene(tmp_path, box_geo(groups=("bottom", "free"))))
    assert "physical surface 'contact'" in err and "missing" in err


def test_bad_input_unknown_group(tmp_path):
    err = _cli_error(block_scene(tmp_path, box_geo(groups=("bottom", "top", "free"))))
    assert "physical surface 'top'" in err and "allowed: bottom, symmetry, contact, free" in err


def test_bad_input_group_bound_to_two_materials(tmp_path):
    mats = ('[[material]]\nmodel = "linear"\nE = 1e6\nnu = 0.3\nregions = ["soft"]\n'
            '[[material]]\nmodel = "linear"\nE = 1e7\nnu = 0.3\nregions = ["soft", "stiff"]\n')
    err = _cli_error(block_scene(tmp_path, box_geo(split=True), materials=mats))
    assert "material[1].regions" in err and "'soft' is already bound to material[0]" in err


def test_bad_input_unknown_and_unbound_region(tmp_path):
    mats = ('[[material]]\nmodel = "linear"\nE = 1e6\nnu = 0.3\nregions = ["soft"]\n'
            '[[material]]\nmodel = "linear"\nE = 1e7\nnu = 0.3\nregions = ["stif"]\n')
    err = _cli_error(block_scene(tmp_path, box_geo(split=True), materials=mats))
    assert "material[1].regions" in err and "no physical volume 'stif'" in err
    mats = '[material]\nmodel = "linear"\nE = 1e6\nnu = 0.3\nregions = ["soft"]\n'
    (tmp_path / "out").mkdir(exist_ok=True)
    err = _cli_error(block_scene(tmp_path, box_geo(split=True), materials=mats))
    assert "'stiff'" in err and "has no material" in err


def test_bad_input_inverted_element(tmp_path):
    import meshio

    # one unit hex (mm) with its top and bottom faces swapped: det J < 0 everywhere
    pts = 1e-3 * np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                           [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], float)
    hexa = np.array([[4, 5, 6, 7, 0, 1, 2, 3]])
    quads = np.array([[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4]])
    mesh = meshio.Mesh(pts, [("quad", quads), ("hexahedron", hexa)],
                       cell_data={"gmsh:physical": [np.array([1, 2, 3]), np.array([4])],
                                  "gmsh:geometrical": [np.array([1, 2, 3]), np.array([1])]},
                       field_data={"bottom": np.array([1, 2]), "contact": np.array([2, 2]),
                                   "free": np.array([3, 2]), "body": np.array([4, 3])})
    meshio.write(tmp_path / "inverted.msh", mesh, file_format="gmsh22", binary=False)
    err = _cli_error(block_scene(tmp_path, None, geo_name="inverted.msh"))
    assert "geometry.file" in err and "inverted" in err


def test_tetrahedra_are_refused(tmp_path):
    path = tmp_path / "tet.geo"
    path.write_text('SetFactory("OpenCASCADE");\nBox(1) = {0, 0, 0, 1e-3, 1e-3, 1e-3};\n'
                    'Physical Surface("bottom") = {5};\nPhysical Surface("contact") = {6};\n'
                    "Mesh.MeshSizeMax = 0.5e-3;\n")
    with pytest.raises(InputError, match="only hexahedra"):
        with gmsh_body.open_body(path, symmetry=False):
            pass


# --------------------------------------------------------------------------- two materials


@pytest.mark.parametrize("locking", ["none", "fbar"])
def test_two_material_patch_test(tmp_path, locking):
    """Soft (x < 1 mm) and stiff (x > 1 mm, E ten times larger) halves with the same nu under
    uniaxial stress along z: the uniform strain eps_zz = e, eps_xx = eps_yy = -nu e is an exact
    solution across the interface (its traction sigma_xx = 0 is continuous).  Bottom and top
    carry the affine displacement, the sides are free; the computed field must be the affine
    one at every node and the top reaction E_soft e A/2 + E_stiff e A/2."""
    path = tmp_path / "two.geo"
    path.write_text(box_geo(split=True, nx=3))
    E1, E2, nu, e = 1.0e6, 10.0e6, 0.3, -1e-4
    laws = [MaterialLaw.linear(E / (2 * (1 + nu)), E / (3 * (1 - 2 * nu))) for E in (E1, E2)]
    with gmsh_body.open_body(path, symmetry=False) as b:
        mesh = b.mesh
        attrs = np.array([mesh.GetAttribute(i) for i in range(mesh.GetNE())])
        body = ElasticBody(mesh, 1, laws, locking, material_index=attrs - 1)

        def exact(X):
            return e * np.array([-nu * X[0], -nu * X[1], X[2]])

        g = body.project(exact)
        fixed = np.concatenate([body.essential_true_dofs([meshing.BOTTOM]),
                                body.essential_true_dofs([meshing.CONTACT])])
        prob = StaticProblem(body, fixed, g)
        x = np.zeros(prob.free.size)
        for _ in range(2):  # linear: one Newton step; the second checks the residual
            r, K = prob.linearise(x)
            x = x - direct_solve(K, r)
        u = prob.full(x)
        assert np.max(np.abs(u - g)) <= 1e-9 * abs(e) * 2e-3
        top = [body.essential_true_dofs([meshing.CONTACT], component=c) for c in range(3)]
        _, rr, _ = body.internal(u, tangent=False)
        Fz = float(rr[top[2]].sum())
        assert Fz == pytest.approx((E1 + E2) * e * 1e-6, rel=1e-9)
        assert abs(float(rr[top[0]].sum())) <= 1e-9 * abs(Fz)


def test_one_material_is_the_one_law_path(tmp_path):
    """A single [material] (no regions) builds the body exactly as before: one law, no index."""
    from mfemcontact import runner

    scene = load_scene(block_scene(tmp_path, box_geo(split=True)))
    mesh = runner.build_mesh(scene)
    laws, index = runner.material_laws(scene, mesh)
    assert len(laws) == 1 and index is None


# --------------------------------------------------------------------------- curved meshes

COARSE_CAP = {"lc": 6e-3, "lc_contact": 1e-3}
CAP_AREA = 2 * np.pi * 9.42e-3 * 2e-3 / 2  # half of the spherical cap 2 pi R h


def _contact_area(mesh):
    return meshing.boundary_areas(mesh)[meshing.CONTACT]


def test_second_order_geo_and_msh_are_curved(tmp_path):
    """pdms_cap.geo meshed at order 2: curved nodes, the cap area to 1e-4 where order 1
    is 2.5 % low; the same mesh saved as .msh (gmsh API) and read back stays curved."""
    import gmsh

    geo = ROOT / "meshes" / "pdms_cap.geo"
    with gmsh_body.open_body(geo, COARSE_CAP, order=1) as b:
        err1 = abs(_contact_area(b.mesh) / CAP_AREA - 1)
    with gmsh_body.open_body(geo, COARSE_CAP, order=2) as b:
        assert b.mesh.GetNodes().FESpace().GetMaxElementOrder() == 2
        err2 = abs(_contact_area(b.mesh) / CAP_AREA - 1)
        ne = b.mesh.GetNE()
        gmsh.write(str(tmp_path / "cap2.msh"))  # still open inside the context
    assert err1 > 3e-3 and err2 < 1e-4, (err1, err2)
    with gmsh_body.open_body(tmp_path / "cap2.msh") as b:
        assert b.geometry is None  # a .msh has no exact surface
        assert b.mesh.GetNE() == ne and b.mesh.GetNodes().FESpace().GetMaxElementOrder() == 2
        assert abs(_contact_area(b.mesh) / CAP_AREA - 1) < 1e-4


def test_rim_refinement_puts_new_nodes_on_the_exact_surface():
    """Hanging-node refinement near the summit of an order-1 gmsh cap: with the gmsh model as
    the exact surface every (non-hanging) contact node stays on the sphere |x - c| = R; the
    hanging nodes follow their coarse neighbours (watertight), as on the built-in cap."""
    from mfemcontact.fem.spaces import to_scipy

    geo = ROOT / "meshes" / "pdms_cap.geo"
    with gmsh_body.open_body(geo, COARSE_CAP) as b:
        ne0 = b.mesh.GetNE()
        refinement.refine_near(b.mesh, b.summit, 1.5e-3, 0.4e-3, geometry=b.geometry)
        mesh = b.mesh
        assert mesh.GetNE() > 2 * ne0 and mesh.Nonconforming()
        nodes, fes, X, _ = refinement._node_view(mesh)
        ids = sorted({d for i in range(mesh.GetNBE()) if mesh.GetBdrAttribute(i) == meshing.CONTACT
                      for d in fes.GetBdrElementDofs(i)})
        R = to_scipy(fes.GetConformingRestriction())
        masters = set((R.indices // 3).tolist()) if fes.GetOrdering() == 1 else set(R.indices % len(X))
        ids = [i for i in ids if i in masters]
        r = np.linalg.norm(X[ids] - np.array([0, 0, -9.42e-3]), axis=1)
        assert len(ids) > 100 and np.max(np.abs(r - 9.42e-3)) < 1e-9


def test_multi_material_scene_round_trip_and_overrides(tmp_path):
    import tomllib

    from mfemcontact.io.scene import scene_from_dict

    mats = ('[[material]]\nmodel = "linear"\nE = 1e6\nnu = 0.3\nregions = ["soft"]\n'
            '[[material]]\nmodel = "linear"\nE = 1e7\nnu = 0.3\nregions = ["stiff"]\n')
    s = load_scene(block_scene(tmp_path, box_geo(split=True), materials=mats))
    assert [m.E for m in s.materials] == [1e6, 1e7]
    assert scene_from_dict(tomllib.loads(s.to_toml()), base_dir=tmp_path) == s
    with pytest.raises(InputError, match=r"material.nu .*2 \[\[material\]\] entries"):
        s.with_overrides({"material.nu": 0.2})
    assert s.with_overrides({"loading.load_steps": 2}).materials == s.materials
    bad = mats.replace('model = "linear"\nE = 1e7', 'model = "neo-hookean"\nE = 1e7')
    with pytest.raises(InputError, match=r"material\[1\].model"):
        load_scene(block_scene(tmp_path, box_geo(split=True), materials=bad))
