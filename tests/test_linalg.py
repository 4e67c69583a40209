"""Linear solvers of the Newton step (mfemcontact.solvers.linalg), checked against scipy's spsolve."""

import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from mfemcontact import InputError
from mfemcontact.solvers import linalg as L
from mfemcontact.solvers.krylov import rigid_body_modes

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
import model_systems as MS  # noqa: E402

NX = 12  # 12 x 12 x 6 Q1 hexes: 3549 DOFs (3.1k free after clamping the bottom)


def _relerr(x, y):
    return np.linalg.norm(x - y) / np.linalg.norm(y)


def make_solver(kind, **options):
    """``make_linear_solver``, but "direct" must be PARDISO: without pypardiso the factory falls
    back to SuperLU (with a warning), and a "direct" test would silently test SuperLU instead."""
    if kind == "direct" and L._pypardiso is None:
        pytest.fail(f"'direct' tests need pypardiso (MKL PARDISO): {L._PARDISO_IMPORT_ERROR}")
    solver = L.make_linear_solver(kind, **options)
    if kind == "direct":
        assert isinstance(solver, L.DirectSolver), type(solver)
    return solver


def test_pardiso_is_installed():
    """PARDISO is the default solver (a dependency): its absence is an error, not a skip."""
    assert L._pypardiso is not None, f"pypardiso missing: {L._PARDISO_IMPORT_ERROR}"


@pytest.fixture(scope="module")
def models():
    return {nu: MS.model_elasticity(NX, order=1, nu=nu) for nu in (0.3, 0.49, 0.499)}


@pytest.fixture(scope="module")
def spd_system(models):
    """Clamped-bottom elasticity stiffness (SPD), random right-hand side."""
    m = models[0.49]
    s = MS.model_contact_system(m, friction=False, with_w=False, radius=(0.0, 0.0, 0.0))
    n_u = s.block_offsets[1]
    K = s.A[:n_u, :n_u].tocsr()
    b = np.random.default_rng(1).standard_normal(n_u)
    return K, b, s.near_nullspace, spla.spsolve(K.tocsc(), b)


@pytest.fixture(scope="module")
def contact_system(models):
    """Non-symmetric saddle point: active/separated normal rows, stick/slip friction, w."""
    s = MS.model_contact_system(models[0.49], friction=True, with_w=True)
    return s, spla.spsolve(s.A.tocsc(), s.b)


def test_model_contact_system_structure(contact_system):
    s, _ = contact_system
    A, off = s.A, s.block_offsets
    info = s.info
    assert info["n_active"] > 0 and info["n_stick"] > 0 and info["n_slip"] > 0
    assert info["n_candidates"] > info["n_active"]  # some separated nodes too
    assert off[0] == 0 and off[-1] == A.shape[0] and len(off) == 5
    assert abs(A - A.T).max() > 1e-3 * abs(A).max()  # not symmetric
    D = A[off[1]:, off[1]:]
    assert np.count_nonzero(D.diagonal() == 0) >= info["n_active"] + 2 * info["n_stick"]


def test_rigid_body_modes_nullspace(models):
    m = models[0.3]
    R = rigid_body_modes(m.coords)
    assert R.shape == (m.ndof, 6)
    assert np.linalg.matrix_rank(R) == 6
    KR = m.K @ R
    scale = abs(m.K).max() * np.abs(R).max(axis=0)
    assert np.all(np.abs(KR).max(axis=0) < 1e-10 * scale)
    # a non-rigid field is not in the null space (the check can fail)
    bend = (m.coords[:, [0]] ** 2 * np.array([[0.0, 0.0, 1.0]])).ravel()
    assert np.abs(m.K @ bend).max() > 1e-3 * scale[0]


def test_rigid_body_modes_ordering(models):
    X = models[0.3].coords
    Rv = rigid_body_modes(X, "byVDIM")
    Rn = rigid_body_modes(X, "byNODES")
    n = X.shape[0]
    perm = (np.arange(3)[None, :] * n + np.arange(n)[:, None]).ravel()  # byVDIM k <- byNODES
    np.testing.assert_allclose(Rn[perm], Rv)
    with pytest.raises(ValueError):
        rigid_body_modes(X[:, :2])


SOLVER_OPTIONS = {
    "direct": {},
    "scipy": {},
    "krylov": {"rtol": 1e-12},
}


@pytest.mark.parametrize("kind", list(SOLVER_OPTIONS))
def test_spd_elasticity_matches_spsolve(kind, spd_system):
    K, b, modes, xref = spd_system
    solver = make_solver(kind, **SOLVER_OPTIONS[kind])
    assert isinstance(solver, L.LinearSolver)
    x = solver.solve(K, b, block_offsets=None, near_nullspace=modes)
    assert _relerr(x, xref) < 1e-8
    st = solver.stats
    assert st.converged and st.residual < 1e-10
    assert st.wall_time > 0 and st.n == K.shape[0]
    if kind == "krylov":
        assert 1 <= st.iterations < 100


@pytest.mark.parametrize("kind", list(SOLVER_OPTIONS))
def test_contact_saddle_point_matches_spsolve(kind, contact_system):
    s, xref = contact_system
    solver = make_solver(kind, **SOLVER_OPTIONS[kind])
    x = solver.solve(s.A, s.b, block_offsets=s.block_offsets, near_nullspace=s.near_nullspace)
    assert _relerr(x, xref) < 1e-8
    # the multiplier and w parts too, not only the (dominant) displacements
    n_u = s.block_offsets[1]
    assert _relerr(x[n_u:], xref[n_u:]) < 1e-8
    assert solver.stats.residual < 1e-10


@pytest.mark.parametrize("opts", [
    {"variant": "lower"},
    {"variant": "diag"},
    {"method": "gmres"},
    {"backend": "scipy"},
    {"gamma": 10.0, "cycles": 2},
    {"u_solver": "cholesky"},
])
def test_krylov_variants_match_spsolve(opts, contact_system):
    s, xref = contact_system
    solver = L.make_linear_solver("krylov", rtol=1e-12, **opts)
    x = solver.solve(s.A, s.b, s.block_offsets, s.near_nullspace)
    assert _relerr(x, xref) < 1e-7
    assert solver.stats.iterations < 200


def test_krylov_iterations_bounded_in_nu(models):
    its = {}
    for nu, m in models.items():
        s = MS.model_contact_system(m, friction=True, with_w=True)
        solver = L.make_linear_solver("krylov", rtol=1e-10)
        x = solver.solve(s.A, s.b, s.block_offsets, s.near_nullspace)
        assert solver.stats.converged
        assert np.linalg.norm(s.A @ x - s.b) < 1e-9 * np.linalg.norm(s.b)
        its[nu] = solver.stats.iterations
    assert all(v < 100 for v in its.values()), its
    assert its[0.3] <= its[0.499]


def test_krylov_without_nullspace_and_rho_scaling(models):
    """No near_nullspace (constant modes per component) and a stiff augmentation rho."""
    s = MS.model_contact_system(models[0.3], rho_factor=1e3, seed=3)
    xref = spla.spsolve(s.A.tocsc(), s.b)
    solver = L.make_linear_solver("krylov", rtol=1e-12)
    x = solver.solve(s.A, s.b, s.block_offsets)
    assert _relerr(x, xref) < 1e-8


def test_krylov_byNODES_ordering(contact_system):
    s, xref = contact_system
    n_u = s.block_offsets[1]
    nn = n_u // 3
    # byNODES index comp*nn + node <- byVDIM index 3*node + comp
    p_u = (3 * np.arange(nn)[None, :] + np.arange(3)[:, None]).ravel()
    p = np.concatenate([p_u, np.arange(n_u, s.A.shape[0])])
    Ap = s.A[p][:, p].tocsr()
    solver = L.make_linear_solver("krylov", rtol=1e-12, ordering="byNODES")
    x = solver.solve(Ap, s.b[p], s.block_offsets, rigid_body_modes(s.coords, "byNODES"))
    assert _relerr(x, xref[p]) < 1e-8


def test_dirichlet_identity_rows(models):
    """MFEM-style elimination (identity rows/cols kept) instead of removed DOFs."""
    m = models[0.3]
    K = m.K.tolil()
    fixed = np.flatnonzero(np.abs(m.coords[:, 2]) < 1e-12)
    dofs = (3 * fixed[:, None] + np.arange(3)).ravel()
    K[dofs, :] = 0.0
    K[:, dofs] = 0.0
    K[dofs, dofs] = 1.0
    K = K.tocsr()
    b = np.random.default_rng(2).standard_normal(K.shape[0])
    xref = spla.spsolve(K.tocsc(), b)
    for kind in ("direct", "krylov"):
        solver = make_solver(kind, rtol=1e-12)
        x = solver.solve(K, b, near_nullspace=rigid_body_modes(m.coords))
        assert _relerr(x, xref) < 1e-8, kind


def test_direct_reuses_symbolic_factorization(contact_system):
    s, xref = contact_system
    solver = make_solver("direct")
    x = solver.solve(s.A, s.b)
    assert solver.stats.reuse == "none"
    assert _relerr(x, xref) < 1e-8
    # same matrix, new right-hand side: no refactorisation
    b2 = np.roll(s.b, 7)
    x2 = solver.solve(s.A, b2)
    assert solver.stats.reuse == "factorization"
    assert np.linalg.norm(s.A @ x2 - b2) < 1e-10 * np.linalg.norm(b2)
    # same pattern, new values (next Newton iteration): analysis reused
    A3 = s.A.copy()
    n_u = s.block_offsets[1]
    A3.data = A3.data * (1.0 + 0.1 * np.random.default_rng(5).random(A3.nnz))
    x3 = solver.solve(A3, s.b)
    assert solver.stats.reuse in ("symbolic", "none")
    assert solver.stats.reuse == "symbolic" or solver.stats.extra["reanalysed"]
    assert _relerr(x3, spla.spsolve(A3.tocsc(), s.b)) < 1e-8
    assert not np.allclose(x3[:n_u], xref[:n_u])
    # a new pattern: fresh analysis
    A4 = (s.A + sp.eye(s.A.shape[0], k=5, format="csr") * 1e-3).tocsr()
    x4 = solver.solve(A4, s.b)
    assert solver.stats.reuse == "none"
    assert _relerr(x4, spla.spsolve(A4.tocsc(), s.b)) < 1e-8
    assert solver.stats.memory_mb > 0


def test_krylov_reuse_preconditioner(contact_system):
    s, xref = contact_system
    solver = L.make_linear_solver("krylov", rtol=1e-12, reuse_preconditioner=True)
    solver.solve(s.A, s.b, s.block_offsets, s.near_nullspace)
    assert solver.stats.reuse == "none"
    A2 = s.A.copy()
    A2.data = A2.data * (1.0 + 0.01 * np.random.default_rng(6).random(A2.nnz))
    x2 = solver.solve(A2, s.b, s.block_offsets, s.near_nullspace)
    assert solver.stats.reuse == "preconditioner"
    assert _relerr(x2, spla.spsolve(A2.tocsc(), s.b)) < 1e-8


def test_krylov_stale_preconditioner_is_rebuilt(contact_system):
    """A kept preconditioner from a very different matrix (same pattern) is rebuilt."""
    s, _ = contact_system
    solver = L.make_linear_solver("krylov", rtol=1e-12, reuse_preconditioner=True,
                                  stale_maxiter=3)
    solver.solve(s.A, s.b, s.block_offsets, s.near_nullspace)
    scale = np.exp(2.0 * np.random.default_rng(4).random(s.A.shape[0]))
    A2 = (sp.diags(scale) @ s.A @ sp.diags(scale)).tocsr()  # same pattern, other values
    x = solver.solve(A2, s.b, s.block_offsets, s.near_nullspace)
    assert solver.stats.reuse == "none"
    assert solver.stats.extra["stale_preconditioner_iterations"] == 3
    assert _relerr(x, spla.spsolve(A2.tocsc(), s.b)) < 1e-8


def test_auto_kind(contact_system):
    s, xref = contact_system
    small = L.make_linear_solver("auto")
    x = small.solve(s.A, s.b, s.block_offsets, s.near_nullspace)
    assert small.stats.kind in ("direct", "scipy") and _relerr(x, xref) < 1e-8
    large = L.make_linear_solver("auto", max_direct=100, krylov={"rtol": 1e-12})
    x = large.solve(s.A, s.b, s.block_offsets, s.near_nullspace)
    assert large.stats.kind == "krylov" and _relerr(x, xref) < 1e-8
    assert large.stats.extra["cholesky_mtype"] in (0, 2)


def test_krylov_failure_raises(contact_system):
    s, _ = contact_system
    solver = L.make_linear_solver("krylov", maxiter=2, rtol=1e-14)
    with pytest.raises(L.LinearSolverError):
        solver.solve(s.A, s.b, s.block_offsets, s.near_nullspace)
    quiet = L.make_linear_solver("krylov", maxiter=2, rtol=1e-14, raise_on_failure=False)
    quiet.solve(s.A, s.b, s.block_offsets, s.near_nullspace)
    assert not quiet.stats.converged and quiet.stats.iterations == 2


@pytest.mark.parametrize("kind", ["scipy", "direct"])
def test_singular_matrix_raises(kind):
    A = sp.csr_matrix(np.array([[1.0, 2.0, 0.0], [2.0, 4.0, 0.0], [0.0, 0.0, 1.0]]))
    with pytest.raises(L.LinearSolverError):
        make_solver(kind).solve(A, np.array([1.0, 0.0, 1.0]))


def test_factory_errors_and_fallback(monkeypatch):
    with pytest.raises(InputError):
        L.make_linear_solver("cholesky")
    monkeypatch.setattr(L, "_pypardiso", None)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        solver = L.make_linear_solver("direct")
    assert isinstance(solver, L.ScipySolver)
    assert any("splu" in str(x.message) for x in w)
    with pytest.raises(ValueError):
        solver.solve(sp.eye(3, format="csr"), np.ones(4))
