"""Nodal contact: tributary areas, exact Jacobian (finite differences), patch test, convergence order."""

import mfem.ser as mfem
import numpy as np
import pytest

from mfemcontact.solvers import newton
from mfemcontact.fem.body import ElasticBody, direct_solve
from mfemcontact.problems.surface import ContactSurface, RigidPlane
from mfemcontact.physics.friction import STATE_DECAY, STATE_SLIP, STATE_STICK, FrictionLaw
from mfemcontact.physics.materials import MaterialLaw
from mfemcontact.fem.meshing import sphere_cap_mesh
from mfemcontact.problems.contact_problem import ContactProblem, Step

MU = 0.6e6
LAW = MaterialLaw.neo_hookean(MU, 50 * MU)
SIGMA = 0.41e6


def box(n=3, p=1, size=1e-3):
    """Unit box with MFEM's attributes remapped: bottom 1, y = 0 -> 2, x = 0 -> 5, top -> 3, others 4."""
    mesh = mfem.Mesh.MakeCartesian3D(n, n, n, mfem.Element.HEXAHEDRON, size, size, size)
    remap = {1: 1, 2: 2, 3: 4, 4: 4, 5: 5, 6: 3}
    for be in range(mesh.GetNBE()):
        mesh.SetBdrAttribute(be, remap[mesh.GetBdrAttribute(be)])
    mesh.SetAttributes()
    return mesh


@pytest.mark.parametrize("p", [1, 2, 3])
def test_tributary_areas_sum_to_surface_area(p, rng):
    """Flat faces: sum of nodal areas = face area exactly, also after an affine stretch."""
    mesh = box(2, p)
    body = ElasticBody(mesh, p, LAW)
    surf = ContactSurface(body.fes, body.X, 3)
    A = surf.areas(body.X)
    assert A.sum() == pytest.approx(1e-6, rel=1e-13)
    assert (A > 0).all()
    F = np.array([[1.2, 0.1, 0.0], [0.05, 0.9, 0.0], [0.0, 0.0, 1.0]])
    assert surf.areas(body.X @ F.T).sum() == pytest.approx(1e-6 * np.linalg.det(F[:2, :2]), rel=1e-12)
    if p == 1:  # theory.md section 3.2: 1/4 |(x_k - x_i) x (x_k+1 - x_i)| summed over the faces at i
        h = 0.5e-3
        assert A.max() == pytest.approx(h * h, rel=1e-12)  # interior node: 4 quarter faces
        assert A.min() == pytest.approx(h * h / 4, rel=1e-12)  # corner


def test_tributary_areas_of_the_curved_cap_converge_to_the_sphere():
    """p = 2: Gauss-Lobatto nodal weights on the curved cap reproduce the spherical cap area."""
    R, h = 9.42e-3, 2e-3
    exact = np.pi * R * h  # half of 2 pi R h
    errs = []
    for p in (1, 2):
        mesh = sphere_cap_mesh(element_size=3e-3, contact_element_size=1e-3, contact_region_radius=1.5e-3, order=p)
        body = ElasticBody(mesh, p, LAW)
        errs.append(abs(ContactSurface(body.fes, body.X, 3).areas(body.X).sum() / exact - 1))
    assert errs[1] < 1e-3 and errs[1] < errs[0]


def test_area_derivative_matches_finite_differences(rng):
    mesh = sphere_cap_mesh(element_size=4e-3, contact_element_size=1e-3, contact_region_radius=1.5e-3, order=2)
    body = ElasticBody(mesh, 2, LAW)
    surf = ContactSurface(body.fes, body.X, 3)
    x = body.X + 1e-4 * rng.standard_normal(body.X.shape)
    A, D = surf.areas(x, derivative=True)
    d = rng.standard_normal(x.shape)
    h = 1e-9
    fd = (surf.areas(x + h * d) - surf.areas(x - h * d)) / (2 * h)
    np.testing.assert_allclose(D @ d.ravel(), fd, rtol=1e-6, atol=1e-6 * np.abs(fd).max())


def mixed_state_problem(law, rng):
    """A cap problem at a generic state with open, stick, slip and decaying nodes."""
    mesh = sphere_cap_mesh(element_size=4e-3, contact_element_size=1e-3, contact_region_radius=1.5e-3)
    body = ElasticBody(mesh, 1, LAW, "fbar")
    prob = ContactProblem(body, RigidPlane(z0=-2e-5), law, shear_strength=SIGMA, friction_coefficient=0.8,
                          regularisation_time=0.2)
    n = prob.n_c
    st = prob.state
    st.u = 1e-5 * rng.standard_normal(body.n_true)
    st.in_contact = rng.random(n) < 0.6
    st.lam_T = 0.5 * SIGMA * rng.standard_normal((n, 2))
    prob.set_step(Step(P=0.3, dt=0.05, plate=(3e-6, 0.0), frictional=True))
    x = prob.initial_guess()
    x[:prob.n_u] += 2e-6 * rng.standard_normal(prob.n_u)
    o = prob.block_offsets
    # compressive multipliers on about half of the nodes, small positive ones elsewhere (away
    # from the kink of the Coulomb limit f max(-lambda_N, 0) at lambda_N = 0)
    x[o[1]:o[2]] = np.where(rng.random(n) < 0.5, -SIGMA * (0.5 + rng.random(n)), 0.05 * SIGMA * (0.5 + rng.random(n)))
    if prob.has_T:
        x[o[2]:o[3]] = SIGMA * rng.standard_normal(2 * n)
    x[o[3]] = -1e-5
    return prob, x


@pytest.mark.parametrize("law", [FrictionLaw.FRICTIONLESS, FrictionLaw.TRESCA, FrictionLaw.COULOMB_OROWAN,
                                 FrictionLaw.COULOMB])
def test_full_contact_jacobian_matches_finite_differences(law, rng):
    prob, x = mixed_state_problem(law, rng)
    R, J = prob.linearise(x)
    c = prob._last
    if prob.has_T:
        ts = c["tstate"]
        assert (ts == STATE_STICK).any() and (ts == STATE_SLIP).any() and (ts == STATE_DECAY).any()
    assert c["active"].any() and (~c["active"]).any()
    d = rng.standard_normal(x.size)
    o = prob.block_offsets
    d[:o[1]] *= 1e-6   # displacement scale (m)
    d[o[1]:o[3]] *= 1e4  # traction scale (Pa)
    d[o[3]] *= 1e-6
    h = 1e-4
    fd = (prob.residual(x + h * d) - prob.residual(x - h * d)) / (2 * h)
    # the active and stick/slip sets are frozen over the stencil
    prob.linearise(x + h * d)
    assert (prob._last["active"] == c["active"]).all()
    Jd = J @ d
    for k in range(4):
        blk = slice(o[k], o[k + 1])
        if o[k + 1] > o[k]:
            scale = np.abs(Jd[blk]).max() + 1e-30
            assert np.abs(fd[blk] - Jd[blk]).max() <= 1e-6 * scale, prob.block_names[k]


def block_problem(mesh, law, order=1):
    """The quarter-model block of the patch tests: roller bottom, symmetry planes x = 0, y = 0."""
    body = ElasticBody(mesh, order, LAW, "fbar" if order == 1 else "none")
    prob = ContactProblem(body, RigidPlane(z0=1e-3), law, shear_strength=SIGMA, regularisation_time=0.2,
                          bottom="roller", zero_components=((5, 0),), body_fraction=0.25)
    return body, prob


def press_and_check_uniform_pressure(prob):
    """Press to P = 0.05 then 0.1 N; every node in contact, pressure P / A, zero gap."""
    x = prob.initial_guess()
    for P in (0.05, 0.1):
        prob.set_step(Step(P=P, dt=1.0, frictional=False))
        res = newton.solve(prob, x, direct_solve)
        assert res.converged, res.reason
        x = res.x
    ev = prob.commit(x, 0.0)
    assert ev["active"].all()
    np.testing.assert_allclose(-ev["lam_N"], 0.25 * 0.1 / ev["areas"].sum(), rtol=1e-10)
    assert np.abs(ev["g_N"]).max() < 1e-14
    return ev


@pytest.mark.parametrize("law", [FrictionLaw.FRICTIONLESS, FrictionLaw.TRESCA])
def test_patch_test_uniform_pressure_and_zero_gap(law):
    """A flat-topped block pressed frictionlessly (roller bottom, two symmetry planes: a
    quarter model): uniform pressure P / A (current area), zero gap, to solver precision."""
    _, prob = block_problem(box(3), law)
    ev = press_and_check_uniform_pressure(prob)
    assert ev["P_contact"] == pytest.approx(0.1, rel=1e-12)


def test_quadratic_convergence_on_frozen_active_set():
    mesh = sphere_cap_mesh(element_size=4e-3, contact_element_size=1e-3, contact_region_radius=2e-3)
    body = ElasticBody(mesh, 1, LAW, "fbar")
    prob = ContactProblem(body, RigidPlane(), FrictionLaw.FRICTIONLESS)
    x = prob.initial_guess()
    for P in (0.1, 0.2, 0.3):
        prob.set_step(Step(P=P, dt=1.0, frictional=False))
        res = newton.solve(prob, x, direct_solve, newton.NewtonOptions(rtol=1e-11, atol=1e-15))
        assert res.converged, res.reason
        x = res.x
        prob.commit(x, 0.0)
    # last step: the active set settles, then the error squares each iteration
    norms = [r for r in res.residual_norms if r > 1e-12 * res.residual_norms[0]]
    q = [np.log(norms[k + 1] / norms[k]) / np.log(norms[k] / norms[k - 1]) for k in range(1, len(norms) - 1)]
    assert max(q) > 1.8, (norms, q)


def test_results_do_not_depend_on_the_augmentation_parameters():
    """Alart-Curnier is exact at convergence: rho_N, rho_T x 1/10 and x 10 give the same state."""
    mesh = sphere_cap_mesh(element_size=4e-3, contact_element_size=0.5e-3, contact_region_radius=1.5e-3)
    results = []
    for factor in (0.1, 1.0, 10.0):
        body = ElasticBody(mesh, 1, LAW, "fbar")
        prob = ContactProblem(body, RigidPlane(), FrictionLaw.TRESCA, shear_strength=SIGMA,
                              regularisation_time=0.2)
        prob.rho_N *= factor
        prob.rho_T *= factor
        x = prob.initial_guess()
        steps = [Step(P=s * 0.27, dt=0.0, frictional=False) for s in (0.5, 1.0)]
        steps += [Step(P=0.27, dt=1.0, plate=(d, 0.0)) for d in (2e-4, 4.5e-4)]
        for k, st in enumerate(steps):
            prob.set_step(st)
            res = newton.solve(prob, x, direct_solve, newton.NewtonOptions(rtol=1e-11))
            assert res.converged, (factor, res.reason)
            x = res.x
            ev = prob.commit(x, float(k))
        results.append((ev["Q"], ev["A"], ev["w"], ev["u_true"].copy(), ev["state"].copy()))
    Q0, A0, w0, u0, s0 = results[1]
    assert 0 < Q0 and (s0 == 1).any() and (s0 == 2).any()  # partial slip
    for Q, A, w, u, s in (results[0], results[2]):
        assert Q == pytest.approx(Q0, rel=1e-8)
        assert A == pytest.approx(A0, rel=1e-12)
        assert w == pytest.approx(w0, rel=1e-8)
        assert np.abs(u - u0).max() <= 1e-8 * np.abs(u0).max()
        assert (s == s0).all()


@pytest.mark.parametrize("order", [1, 2])
def test_patch_test_with_hanging_nodes_on_the_contact_surface(order):
    """Nonconforming (hanging-node) refinement of part of the contact face: hanging nodes carry no
    multiplier, their areas are lumped to their masters, and the patch test still holds exactly.
    At p = 2 a fine vertex in the middle of a coarse edge is an exact copy of the coarse edge's
    midpoint dof (one 1 in its row of P): it must not become a second contact node, whose rows
    would duplicate its master's and make the Newton matrix singular."""
    mesh = box(3)
    mesh.EnsureNCMesh()
    centres = []
    for e in range(mesh.GetNE()):
        c = mfem.Vector(3)
        mesh.GetElementCenter(e, c)
        centres.append(c.GetDataArray().copy())
    top = [e for e, c in enumerate(centres) if c[2] > 2e-3 / 3 * 1.01 and c[0] < 0.5e-3]
    mesh.GeneralRefinement(mfem.intArray(top), 1, 0)
    body, prob = block_problem(mesh, FrictionLaw.TRESCA, order=order)
    assert body.P is not None
    assert prob.surface.n < prob.surface.n_all  # hanging nodes dropped from the contact unknowns
    # every contact node is a distinct true dof: no two identical rows of P
    masters = body.P[3 * prob.surface.nodes].tocsr()
    assert (np.diff(masters.indptr) == 1).all()
    assert np.unique(masters.indices).size == prob.surface.n
    assert prob.surface.areas(body.X).sum() == pytest.approx(1e-6, rel=1e-13)
    press_and_check_uniform_pressure(prob)


def test_held_branch_is_the_law_where_it_agrees_and_the_other_formula_where_it_does_not():
    """physics.friction.tangential_law with ``held``: holding every node on the branch the law
    picks changes nothing; holding a sticking node on slip gives the slip row lambda_T - s t
    and its derivatives, a slipping node on stick the stick row -rho_T g_T, as the law gives
    for a node on that side of the threshold."""
    from mfemcontact.physics.friction import tangential_law

    rho, s = 2.0, np.array([1.0, 1.0, 1.0])
    lam = np.array([[0.3, 0.1], [0.9, 0.2], [0.1, -0.2]])
    g = np.array([[0.05, 0.0], [0.4, 0.1], [0.0, 0.0]])  # |lhat| = 0.41, 1.70, 0.22
    branch, decay = np.ones(3, bool), np.zeros((3, 2))
    free = tangential_law(lam, g, s, rho, branch, decay)
    assert list(free[1]) == [STATE_STICK, STATE_SLIP, STATE_STICK]
    same = tangential_law(lam, g, s, rho, branch, decay, held=free[1].astype(np.int8))
    for a, b in zip(free, same):
        assert np.array_equal(a, b)
    swapped = tangential_law(lam, g, s, rho, branch, decay,
                             held=np.array([STATE_SLIP, STATE_STICK, 0], np.int8))
    assert list(swapped[1]) == [STATE_SLIP, STATE_STICK, STATE_STICK]
    lhat = lam[0] + rho * g[0]
    t = lhat / np.linalg.norm(lhat)
    assert np.allclose(swapped[0][0], lam[0] - s[0] * t)
    assert np.allclose(swapped[4][0], -t)
    k = s[0] / np.linalg.norm(lhat)
    P = np.eye(2) - np.outer(t, t)
    assert np.allclose(swapped[2][0], np.eye(2) - k * P) and np.allclose(swapped[3][0], -rho * k * P)
    assert np.allclose(swapped[0][1], -rho * g[1]) and np.allclose(swapped[3][1], -rho * np.eye(2))
    assert np.allclose(swapped[2][1], 0.0) and np.allclose(swapped[4][1], 0.0)
    for a, b in zip(free, swapped):  # the free node is the law's
        assert np.array_equal(a[2], b[2])
    # a node held on slip with lhat = 0 slips along lambda_T; with lambda_T = 0 too it has
    # no direction and stays on stick (finite rows, no NaN)
    lam0, g0 = np.array([[0.0, 0.5], [0.0, 0.0]]), np.zeros((2, 2))
    held = tangential_law(lam0, g0, s[:2], rho, branch[:2], decay[:2],
                          held=np.array([STATE_SLIP, STATE_SLIP], np.int8))
    assert list(held[1]) == [STATE_SLIP, STATE_STICK]
    assert np.allclose(held[0][0], [0.0, 0.5 - s[0]]) and np.allclose(held[0][1], 0.0)
    assert all(np.isfinite(a).all() for a in held)


def test_lagged_areas_are_the_committed_states_and_the_matrix_is_exact_for_them(rng):
    """use_lagged_area: the contact forces act on the committed state's tributary areas, so
    the residual equals the current-area one where the displacement is the committed one and
    differs elsewhere; the Newton matrix (no dA/du term) matches finite differences of that
    residual; the condensed path has the same residual."""
    prob, x = mixed_state_problem(FrictionLaw.TRESCA, rng)
    o = prob.block_offsets
    at_committed = x.copy()  # the committed displacement: x's, moved by 2 um at random
    at_committed[:o[1]] += 2e-6 * rng.standard_normal(o[1])
    prob.state.u, prob.state.w = prob.displacement(at_committed), float(at_committed[o[3]])
    current = prob.residual(x), prob.residual(at_committed)
    prob.use_lagged_area(True)
    lagged = prob.residual(x), prob.residual(at_committed)
    assert np.allclose(lagged[1], current[1], rtol=1e-12, atol=1e-18)
    assert np.abs(lagged[0][:o[1]] - current[0][:o[1]]).max() > 1e-6 * np.abs(current[0][:o[1]]).max()
    R, J = prob.linearise(x)
    assert np.array_equal(R, lagged[0])
    d = rng.standard_normal(x.size)
    d[:o[1]] *= 1e-6
    d[o[1]:o[3]] *= 1e4
    d[o[3]] *= 1e-6
    h = 1e-4
    fd = (prob.residual(x + h * d) - prob.residual(x - h * d)) / (2 * h)
    Jd = J @ d
    for k in range(4):
        blk = slice(o[k], o[k + 1])
        scale = np.abs(Jd[blk]).max() + 1e-30
        assert np.abs(fd[blk] - Jd[blk]).max() <= 1e-6 * scale, prob.block_names[k]
    prob.use_condensed(True)
    assert np.array_equal(prob.linearise(x)[0], R)
    prob.use_condensed(False)
    prob.use_lagged_area(False)
    _, J_current = prob.linearise(x)
    assert np.abs(J_current @ d - Jd)[:o[1]].max() > 1e-6 * np.abs(Jd[:o[1]]).max()  # dA/du is gone
