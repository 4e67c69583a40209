"""Adaptive refinement between steps (mfemcontact.problems.adapt): the indicator, the transfer of
nodal fields through MFEM refinement and derefinement (exact for fields the coarse space
represents), a patch state (uniform pressure) refined and re-solved (no iteration needed), and
a converged sphere state refined near the rim and re-solved at the same load (three
quadratically convergent iterations, the same forces)."""

import numpy as np
import pytest
import mfem.ser as mfem

from mfemcontact.fem.meshing import mesh_geometry
from mfemcontact.fem.refinement import SurfaceLayer, element_levels
from mfemcontact.fem.spaces import node_coordinates
from mfemcontact.io.scene import load_scene
from mfemcontact.physics.friction import STATE_OPEN, STATE_SLIP, STATE_STICK
from mfemcontact.physics.mechanisms import mechanism_split
from mfemcontact.problems import adapt
from mfemcontact.problems.contact_problem import Step
from mfemcontact.runner import build_contact_problem, linear_solver, newton_options
from mfemcontact.solvers import newton

from conftest import demo_scene_toml


def _affine(X):
    B = np.array([[0.3, -0.2, 0.1], [0.05, 0.4, -0.3], [-0.1, 0.2, 0.25]])
    return (np.array([1.0, -2.0, 0.5]) + X @ B.T).ravel()


@pytest.mark.parametrize("order", [1, 2])
def test_fields_follow_refinement_and_derefinement_exactly(order):
    """An affine field (in every space) is reproduced at the new nodes after a refinement
    and the original values come back after the derefinement that undoes it."""
    mesh = mfem.Mesh.MakeCartesian3D(3, 3, 2, mfem.Element.HEXAHEDRON, 1.0, 1.0, 0.5)
    mesh.EnsureNCMesh()
    X0 = node_coordinates(adapt.NodalFields(mesh, order, {}).fes)
    fields = adapt.NodalFields(mesh, order, {"f": _affine(X0)})
    ne0 = mesh.GetNE()
    info = adapt.adapt_mesh(mesh, lambda C: (C.mean(axis=1)[:, 0] < 0.4).astype(int), fields)
    assert mesh.GetNE() > ne0 and info["refined"] and not info["derefined"]
    np.testing.assert_allclose(fields["f"], _affine(node_coordinates(fields.fes)), atol=1e-13)
    back = adapt.adapt_mesh(mesh, lambda C: np.zeros(len(C), dtype=int), fields)
    assert back["derefined"] and mesh.GetNE() == ne0 and (element_levels(mesh) == 0).all()
    np.testing.assert_allclose(fields["f"], _affine(X0), atol=1e-13)


def test_front_faces_are_where_the_nodes_disagree():
    faces = np.array([[0, 1, 2, 3], [2, 3, 4, 5], [4, 5, 6, 7], [6, 7, 8, 9]])
    state = np.array([STATE_STICK] * 4 + [STATE_SLIP] * 2 + [STATE_OPEN] * 4)
    # face 1: stick and slip; face 2: slip and open; faces 0 and 3 uniform
    assert adapt.front_faces(faces, state).tolist() == [1, 2]
    lam = np.array([-1.0, -1.0, -1.0, -1.0, -0.5, -0.5, 0.0, 0.0, 0.0, 0.0])
    assert adapt.traction_jump_faces(faces, lam, 0.3).tolist() == [1, 2]
    assert adapt.traction_jump_faces(faces, np.zeros(10), 0.3).size == 0


def test_bulk_errors_vanish_for_a_linear_field_and_not_for_a_quadratic():
    mesh = mfem.Mesh.MakeCartesian3D(3, 3, 3, mfem.Element.HEXAHEDRON, 1.0, 1.0, 1.0)
    fields = adapt.NodalFields(mesh, 1, {})
    X = node_coordinates(fields.fes)
    assert adapt.bulk_errors(fields.fes, _affine(X)).max() < 1e-12
    quad = np.column_stack([X[:, 0] ** 2, X[:, 1] * X[:, 2], 0 * X[:, 0]]).ravel()
    assert adapt.bulk_errors(fields.fes, quad).max() > 1e-3


def _scene(tmp_path):
    over = {"discretisation.element_size": 4e-3, "discretisation.rim_element_size": 0.25e-3,
            "discretisation.rim_nc_levels": 3, "discretisation.rim_depth_layers": 2,
            "output.checkpoint": False}
    p = tmp_path / "scene.toml"
    p.write_text(demo_scene_toml("adapt", over))
    return load_scene(p)


def test_refined_converged_state_re_solves_in_three_quadratic_iterations(tmp_path):
    """The normal-load state of a sphere, refined once more along its rim (the front of the
    contact flags): the transferred state is re-solved at the same load in <= 3 quadratically
    convergent Newton iterations (the issue asked for 2; why 3, below), with the same load, the
    same area to the resolution, and the contact multipliers in the same place."""
    scene = _scene(tmp_path)
    prob = build_contact_problem(scene)
    solve = linear_solver(scene, prob)
    opts = newton_options(scene)
    x = prob.initial_guess()
    P = scene.loading.normal_load
    for s in (0.5, 1.0):
        prob.set_step(Step(P=s * P, dt=0.0, frictional=False))
        res = newton.solve(prob, x, solve, opts)
        assert res.converged
        x = res.x
    ev = prob.commit(x, 0.0)
    d = scene.discretisation
    layer = SurfaceLayer(d.rim_element_size, d.rim_nc_levels, d.rim_refine_factor * scene.hertz_radius,
                         d.rim_depth_layers)
    geom = mesh_geometry(prob.body.mesh)

    def target_of(p, node_state):
        rule = adapt.FrontRule(layer, adapt.front_points(p, node_state), margin=d.rim_element_size)
        return lambda C: rule.target_levels(C, geom)

    ne0, n_c0 = prob.body.mesh.GetNE(), prob.n_c
    new, extra, info = adapt.adapt(prob, prob.state, target_of(prob, ev["state"]),
                                   lambda m: build_contact_problem(scene, m), coarsen=False,
                                   true_fields={"u0": prob.state.u},
                                   surface_fields={"lamN0": prob.state.lam_N})
    np.testing.assert_allclose(extra["lamN0"], new.state.lam_N, rtol=0, atol=0)
    assert new.body.mesh.GetNE() > ne0 and new.n_c > n_c0 and info["refined"]
    np.testing.assert_array_equal(extra["u0"], new.state.u)
    solve = linear_solver(scene, new)
    new.set_step(Step(P=P, dt=0.0, frictional=False))
    res = newton.solve(new, new.initial_guess(), solve, opts)
    # the refined problem is a different discrete one: the carried state leaves a residual of
    # 0.25 P (0.42 P with rim 0.125 mm, 4 levels: it does not fall with h; half of it is F-bar's
    # element-mean J changing with the split, the rest the bulk one element under the contact),
    # all in the momentum rows, so three quadratically convergent iterations (measured |r|:
    # 3.4e-2, 3.7e-4, 2.4e-6, 2.7e-11 N against a tolerance of 7e-11 N; even an ideal quadratic
    # rate from 3.4e-2 needs three).  An exactly represented state needs none
    # (test_patch_state_survives_an_adaption_exactly)
    r = res.residual_norms
    assert res.converged and res.iterations <= 3
    assert all(b <= 10.0 * a * a / r[0] for a, b in zip(r[1:], r[2:]))
    ev2 = new.commit(res.x, 0.0)
    assert ev2["P_contact"] == pytest.approx(ev["P_contact"], rel=1e-8)
    assert ev2["A"] == pytest.approx(ev["A"], rel=0.05)
    assert new.state.in_contact.sum() >= ev["n_contact"]
    assert ev2["n_contact"] > 2 * ev["n_contact"]  # the rim got finer
    # the mechanism split's reference on the new mesh: an exact partition of the area change,
    # and (the state is the d = 0 state) the reference area is the area of the re-solved state
    in0, A0 = adapt.reference_on(new, extra["u0"])
    split = mechanism_split(in0, A0, ev2["active"], ev2["areas"])
    parts = split["lift"] + split["lay"] + split["dil"] + split["comp"]
    assert parts == pytest.approx(split["total"], abs=1e-12)
    # measured: 266 nodes in contact at d = 0 against 268 after the re-solve, total 0.6 %
    assert abs(split["total"]) < 0.02 and abs(in0.sum() - ev2["n_contact"]) <= 0.05 * ev2["n_contact"]


def test_settings_target_the_front_one_level_finer_than_the_layer(tmp_path):
    """AdaptSettings: the static part is the layer one level short (2 h); the finest level
    h appears only within the margin of the flagged points, near the surface."""
    scene = _scene(tmp_path)
    prob = build_contact_problem(scene)
    st = adapt.AdaptSettings.of_scene(scene)
    assert st.base.size == pytest.approx(2 * st.size) and st.base.levels == st.levels - 1
    geom = mesh_geometry(prob.body.mesh)
    from mfemcontact.fem.refinement import _element_corners

    C = _element_corners(prob.body.mesh)
    front = np.array([[0.8e-3, 0.0, 0.0]])
    rule = adapt.FrontRule(st.base, front, margin=st.margin * st.size)
    t = rule.target_levels(C, geom)
    base = st.base.target_levels(C, geom)
    up = np.flatnonzero(t > base)
    assert up.size and (t - base).max() == 1
    centre = C.mean(axis=1)
    assert np.hypot(centre[up, 0] - 0.8e-3, centre[up, 1]).max() < st.margin * st.size + 2 * st.base.size


@pytest.mark.parametrize("order", [1, 2])
def test_patch_state_survives_an_adaption_exactly(order):
    """The patch test's pressed block (uniform pressure P/A, a homogeneous deformation, which
    every refinement represents) refined near the top corner (hanging nodes on the contact
    face) and re-solved at the same load: the carried state is already the solution (no
    Newton iteration beyond the first check), the multipliers are the uniform P/A on the new
    contact nodes too, and the load is carried to round-off."""
    from test_contact import block_problem, box, press_and_check_uniform_pressure

    from mfemcontact.fem.body import direct_solve
    from mfemcontact.physics.friction import FrictionLaw

    _, prob = block_problem(box(3), FrictionLaw.FRICTIONLESS, order)
    ev = press_and_check_uniform_pressure(prob)
    top = float(prob.body.X[:, 2].max())

    def target(C):  # one level on the elements of the top layer next to the corner x = y = 0
        c = C.mean(axis=1)
        return ((c[:, 0] < 0.5e-3) & (c[:, 1] < 0.5e-3) & (c[:, 2] > top - 0.4e-3)).astype(int)

    new, _, info = adapt.adapt(prob, prob.state, target, lambda m: block_problem(m, FrictionLaw.FRICTIONLESS,
                                                                                   order)[1], coarsen=False)
    assert info["refined"] and new.body.P is not None and new.n_c > prob.n_c
    p_uniform = -ev["lam_N"][0]
    np.testing.assert_allclose(-new.state.lam_N, p_uniform, rtol=1e-10)
    new.set_step(Step(P=0.1, dt=0.0, frictional=False))
    x0 = new.initial_guess()
    r0 = np.linalg.norm(new.residual(x0))
    res = newton.solve(new, x0, direct_solve)
    assert res.converged and res.iterations <= 1, res.residual_norms
    print(f"p = {order}: |r| after the transfer {r0:.2e} N, Newton iterations {res.iterations}")
    assert r0 <= 1e-8 * 0.1  # the carried state is the solution (N)
    ev2 = new.commit(res.x, 0.0)
    assert ev2["active"].all() and ev2["P_contact"] == pytest.approx(0.1, rel=1e-12)
    np.testing.assert_allclose(-ev2["lam_N"], p_uniform, rtol=1e-8)
