"""What the linear solvers of the Newton step share (theory.md section 5.2).

The solver protocol and the statistics of a solve, the checks of A and b, the PARDISO
import and handle with its written-out defaults, and the wrappers that hand scipy
matrices and Python callables to MFEM's Krylov solvers.
"""

from __future__ import annotations

import dataclasses
import time
import warnings
from typing import Protocol, Sequence, runtime_checkable

import numpy as np
import scipy.sparse as sp


# --------------------------------------------------------------------------------------
# Protocol and statistics
# --------------------------------------------------------------------------------------


@dataclasses.dataclass
class SolveStats:
    """What the last ``solve`` did.

    ``setup_time`` is the analysis+factorisation (direct) or preconditioner set-up
    (krylov) time, ``solve_time`` the triangular solves / Krylov iterations, ``wall_time``
    everything inside ``solve``.  ``reuse`` says what was kept from the previous call:
    ``"none"``, ``"symbolic"`` (same pattern: analysis reused, numeric refactorisation),
    ``"factorization"`` (same matrix: nothing refactorised) or ``"preconditioner"``
    (krylov with ``reuse_preconditioner``).
    """

    kind: str = ""
    backend: str = ""
    n: int = 0
    nnz: int = 0
    wall_time: float = 0.0
    setup_time: float = 0.0
    solve_time: float = 0.0
    iterations: int = 0
    converged: bool = True
    residual: float = float("nan")  # ||b - A x|| / ||b|| (true residual, computed)
    reuse: str = "none"
    memory_mb: float = float("nan")  # solver-reported memory (PARDISO iparm 15-17), if known
    extra: dict = dataclasses.field(default_factory=dict)

    def as_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d.update(d.pop("extra"))
        return d


@runtime_checkable
class LinearSolver(Protocol):
    """``solve(A, b, block_offsets=None, near_nullspace=None) -> x`` and ``stats``."""

    stats: SolveStats

    def solve(
        self,
        A: sp.csr_matrix,
        b: np.ndarray,
        block_offsets: Sequence[int] | None = None,
        near_nullspace: np.ndarray | None = None,
    ) -> np.ndarray: ...


def _as_csr(A) -> sp.csr_matrix:
    if not sp.issparse(A):
        raise TypeError(f"A must be a scipy sparse matrix, got {type(A).__name__}")
    A = sp.csr_matrix(A, dtype=np.float64)  # also turns csr_array into csr_matrix
    if A.shape[0] != A.shape[1]:
        raise ValueError(f"A must be square, got shape {A.shape}")
    if not A.has_sorted_indices:
        A = A.sorted_indices()
    return A


def _check_b(A, b) -> np.ndarray:
    b = np.asarray(b, dtype=np.float64)
    if b.ndim != 1 or b.shape[0] != A.shape[0]:
        raise ValueError(f"b must be a vector of length {A.shape[0]}, got shape {b.shape}")
    return b


def _relres(A, x, b) -> float:
    nb = np.linalg.norm(b)
    r = np.linalg.norm(b - A @ x)
    return float(r / nb) if nb > 0 else float(r)


try:  # pragma: no cover - import guard
    import pypardiso as _pypardiso

    _PARDISO_IMPORT_ERROR = None
except Exception as _exc:  # pragma: no cover
    _pypardiso = None
    _PARDISO_IMPORT_ERROR = _exc


# PARDISO defaults (1-based iparm) written out: with iparm(1) = 0 MKL would overwrite every
# other entry with its defaults, so user settings (e.g. iparm(28) = 1, single precision)
# need iparm(1) = 1 and the full list.
_PARDISO_IPARM = {
    11: {1: 1, 2: 3, 8: 2, 10: 13, 11: 1, 13: 1, 18: -1, 21: 0, 24: 0, 27: 0, 28: 0, 35: 0},
    2: {1: 1, 2: 3, 8: 2, 10: 8, 11: 0, 13: 0, 18: -1, 21: 0, 24: 0, 27: 0, 28: 0, 35: 0},
}


def _new_pardiso_handle(mtype: int, user_iparm: dict | None = None):
    ps = _pypardiso.PyPardisoSolver(mtype=mtype)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # pypardiso warns on output-only iparm indices
        for i, v in {**_PARDISO_IPARM[mtype], **(user_iparm or {})}.items():
            ps.set_iparm(int(i), int(v))
    return ps

# --------------------------------------------------------------------------------------
# MFEM wrapping helpers
# --------------------------------------------------------------------------------------

_mfem = None


def _get_mfem():
    global _mfem
    if _mfem is None:
        import mfem.ser as mfem  # noqa: PLC0415

        _mfem = mfem
    return _mfem


def _mfem_sparse(M: sp.spmatrix):
    """An ``mfem.SparseMatrix`` that references the CSR arrays of ``M`` (kept alive on it).

    PyMFEM's ``SparseMatrix(csr_matrix)`` constructor wants a ``scipy.sparse.csr_matrix``
    (not ``csr_array``) with int32 indices; it does not copy, so the arrays are stored on
    the Python object.
    """
    mfem = _get_mfem()
    M = sp.csr_matrix(M, dtype=np.float64)
    M.sort_indices()
    M = sp.csr_matrix(
        (np.ascontiguousarray(M.data), np.ascontiguousarray(M.indices, dtype=np.int32),
         np.ascontiguousarray(M.indptr, dtype=np.int32)), shape=M.shape)
    S = mfem.SparseMatrix(M)
    S._scipy_ref = M
    return S


def _vec_view(v) -> np.ndarray:
    """numpy view of an ``mfem.Vector`` (no copy)."""
    return v.GetDataArray()


def _make_py_solver(n: int, apply, name: str = "PySolver"):
    """An ``mfem.Solver`` of size n whose ``Mult(x, y)`` calls ``apply(x_np) -> y_np``."""
    mfem = _get_mfem()

    class _PySolver(mfem.Solver):
        def __init__(self):
            mfem.Solver.__init__(self, n)
            self.calls = 0
            self.time = 0.0

        def Mult(self, x, y):
            t = time.perf_counter()
            self.calls += 1
            _vec_view(y)[:] = apply(_vec_view(x))
            self.time += time.perf_counter() - t

        def SetOperator(self, op):
            pass

    _PySolver.__name__ = name
    return _PySolver()
