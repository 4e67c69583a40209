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
