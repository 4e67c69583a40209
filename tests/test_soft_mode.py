"""tools/soft_mode.py: inverse iteration finds the eigenvalue of smallest modulus and its vector."""

import numpy as np
import scipy.sparse as sp

from conftest import script_module


def test_softest_mode_of_a_nonsymmetric_matrix():
    rng = np.random.default_rng(1)
    n = 60
    lam = np.concatenate([[0.003], rng.uniform(1.0, 50.0, n - 1)])
    Q = np.linalg.qr(rng.standard_normal((n, n)))[0]
    S = np.eye(n) + 0.1 * np.triu(rng.standard_normal((n, n)), 1)  # not normal: J = Q S L S^-1 Q^T
    J = Q @ S @ np.diag(lam) @ np.linalg.inv(S) @ Q.T
    value, v = script_module("tools/soft_mode.py").softest_mode(sp.csr_matrix(J), iterations=20)
    assert abs(value - 0.003) < 1e-9
    np.testing.assert_allclose(np.linalg.norm(J @ v), 0.003, rtol=1e-6)


def test_jacobi_scaling_removes_the_units_of_the_rows():
    """J u = lambda |diag J| u: a diagonal matrix in any units has all eigenvalues 1, and a
    row scaled by 1e9 (another unit) leaves the scaled eigenvalues of a 2 x 2 system unchanged."""
    tool = script_module("tools/soft_mode.py")
    S, d = tool.jacobi_scaled(sp.diags([1e-9, 3.0, 7e6]).tocsr())
    np.testing.assert_allclose(S.diagonal(), 1.0)
    K = np.array([[2.0, -1.0], [-1.0, 2.0]])
    lam = np.sort(np.linalg.eigvals(tool.jacobi_scaled(sp.csr_matrix(K))[0].toarray()).real)
    K2 = np.diag([1e9, 1.0]) @ K
    lam2 = np.sort(np.linalg.eigvals(tool.jacobi_scaled(sp.csr_matrix(K2))[0].toarray()).real)
    np.testing.assert_allclose(lam2, lam, rtol=1e-12)


def test_the_scaled_factorisation_solves_the_unscaled_system():
    """newton_step solves J du = b with the factors of D J D: du = D (D J D)^-1 D b."""
    import scipy.sparse.linalg as spla

    rng = np.random.default_rng(2)
    J = sp.csr_matrix(np.diag(rng.uniform(1e-3, 1e6, 30)) + 0.01 * rng.standard_normal((30, 30)))
    S, d = script_module("tools/soft_mode.py").jacobi_scaled(J)
    b = rng.standard_normal(30)
    np.testing.assert_allclose(d * spla.splu(S.tocsc()).solve(d * b), spla.spsolve(J.tocsc(), b), rtol=1e-9)
