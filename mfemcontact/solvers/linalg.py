"""Linear solvers for the semi-smooth Newton step of the contact problem.

The Newton system is the block system (theory.md section 5)

    [ K   B^T ] [u]   [r_u]        u : displacements (3 per node, Dirichlet rows eliminated)
    [ C   D   ] [z] = [r_z]        z : [lambda_N, lambda_T, w] (multipliers and the scalar w)

with K the (finite-strain, nearly incompressible) elasticity tangent, B^T the nodal
contact forces (area times multiplier), C the linearised complementarity rows
(``-rho dg/du`` for active/stick nodes, zero for inactive ones, a mix for slip nodes) and
D their multiplier part (0 for active/stick rows, identity for inactive rows, ``I - s Q``
for slip rows).  The system is not symmetric.

Every solver follows the :class:`LinearSolver` protocol::

    solver = make_linear_solver("direct")          # or "scipy", "krylov"
    x = solver.solve(A, b, block_offsets=None, near_nullspace=None)
    solver.stats                                   # SolveStats of the last solve

Kinds
-----
``"direct"``  MKL PARDISO through pypardiso (real unsymmetric, mtype 11).  The symbolic
              analysis (reordering) is kept while the sparsity pattern does not change
              between Newton iterations: only the numerical factorisation is redone
              (phase 23 instead of 13); an identical matrix is not refactorised at all
              (phase 33).  Falls back to ``splu`` when pypardiso cannot be imported.
``"scipy"``   ``scipy.sparse.linalg.splu`` (SuperLU), for reference and small systems.
``"krylov"``  MFEM FGMRES (or GMRES) on an ``mfem.BlockOperator`` holding the blocks of
              ``A`` as ``mfem.SparseMatrix``, right-preconditioned by an augmented-
              Lagrangian block-triangular preconditioner (see :class:`ALBlockPreconditioner`):
              pyamg smoothed aggregation with the rigid-body modes for the displacement
              block and a sparse LU of an approximate Schur complement for the
              multiplier block.

Model problems used by the tests and the benchmark (``bench/linear_solvers.py``) are at the
end of the module: :func:`model_elasticity` assembles an MFEM ``ElasticityIntegrator``
stiffness on a hexahedral box, :func:`model_contact_system` adds contact-like rows.
"""

from __future__ import annotations

import dataclasses
import os
import time
import warnings
from typing import Any, Protocol, Sequence, runtime_checkable

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

__all__ = [
    "LinearSolver",
    "SolveStats",
    "make_linear_solver",
    "available_kinds",
    "rigid_body_modes",
    "DirectSolver",
    "ScipySolver",
    "KrylovSolver",
    "AutoSolver",
    "ReusedFactorSolver",
    "PardisoFactor",
    "ALBlockPreconditioner",
    "LinearSolverError",
    "model_elasticity",
    "model_contact_system",
    "model_dofs",
    "model_nx_for",
]


from ..errors import LinearSolverError  # noqa: E402  (re-exported: raised by every solver here)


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


# --------------------------------------------------------------------------------------
# Direct solvers
# --------------------------------------------------------------------------------------


class ScipySolver:
    """SuperLU (``scipy.sparse.linalg.splu``), reusing the factorisation of an identical matrix."""

    kind = "scipy"

    def __init__(self, permc_spec: str = "COLAMD", **_ignored):
        self.permc_spec = permc_spec
        self.stats = SolveStats(kind=self.kind, backend="superlu")
        self._lu = None
        self._key = None

    def solve(self, A, b, block_offsets=None, near_nullspace=None):
        t0 = time.perf_counter()
        A = _as_csr(A)
        b = _check_b(A, b)
        key = (A.shape, A.nnz, A.indptr.tobytes(), A.indices.tobytes(), A.data.tobytes())
        reuse = "none"
        if self._lu is not None and key == self._key:
            reuse = "factorization"
        else:
            self._lu = None
            try:
                self._lu = spla.splu(A.tocsc(), permc_spec=self.permc_spec)
            except RuntimeError as exc:  # "Factor is exactly singular"
                raise LinearSolverError(f"splu failed: {exc}") from exc
            self._key = key
        t1 = time.perf_counter()
        x = self._lu.solve(b)
        t2 = time.perf_counter()
        mem = (self._lu.L.nnz + self._lu.U.nnz) * 12 / 2**20
        self.stats = SolveStats(
            kind=self.kind, backend="superlu", n=A.shape[0], nnz=A.nnz, wall_time=t2 - t0,
            setup_time=t1 - t0, solve_time=t2 - t1, iterations=1, converged=True,
            residual=_relres(A, x, b), reuse=reuse, memory_mb=mem,
            extra={"factor_nnz": int(self._lu.L.nnz + self._lu.U.nnz)},
        )
        return x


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


class DirectSolver:
    """MKL PARDISO (real unsymmetric, mtype 11) through ``pypardiso.PyPardisoSolver``.

    Options
    -------
    reuse_symbolic : bool (default True)
        Keep the analysis (phase 11: fill-reducing ordering, symbolic factorisation) while
        the sparsity pattern is unchanged; only phase 22 (numerical factorisation) + 33 is
        run.  PARDISO's default weighted matching / scaling for mtype 11 are computed in
        the analysis from the values of that time, so after a reused analysis the true
        residual is checked and, if it is above ``refactor_tol``, the full phase 13 is redone.
    refactor_tol : float (default 1e-8)
        Relative residual above which a solve with a reused analysis is redone from scratch.
    threads : int or None
        ``mkl_set_num_threads`` for the solver (else MKL_NUM_THREADS / all cores).
    iparm : dict {i: value} (1-based PARDISO indices) set before the first analysis, on
        top of the written-out defaults ``_PARDISO_IPARM[11]`` (iparm(1) = 1).
    max_residual : float (default 1e-6)
        A relative residual above this after the solve (singular or numerically singular
        matrix: PARDISO perturbs zero pivots instead of failing) raises LinearSolverError.
    """

    kind = "direct"

    def __init__(self, reuse_symbolic: bool = True, refactor_tol: float = 1e-8,
                 threads: int | None = None, iparm: dict | None = None, msglvl: int = 0,
                 max_residual: float = 1e-6, **_ignored):
        if _pypardiso is None:
            raise ImportError(f"pypardiso is not available: {_PARDISO_IMPORT_ERROR}")
        self.reuse_symbolic = bool(reuse_symbolic)
        self.refactor_tol = float(refactor_tol)
        self.max_residual = float(max_residual)
        self.threads = threads
        self._user_iparm = dict(iparm or {})
        self._msglvl = msglvl
        self._ps = None
        self._pattern = None  # (indptr, indices) of the analysed matrix
        self._data = None  # data of the factorised matrix
        self.stats = SolveStats(kind=self.kind, backend="pardiso")

    def _new_pardiso(self):
        ps = _new_pardiso_handle(11, self._user_iparm)
        if self._msglvl:
            ps.set_statistical_info_on()
        if self.threads is not None:
            try:
                ps.libmkl.MKL_Set_Num_Threads(int(self.threads))
            except AttributeError:  # pragma: no cover
                warnings.warn("could not set the MKL thread count", RuntimeWarning)
        return ps

    def _call(self, A, b, phase):
        ps = self._ps
        ps.set_phase(phase)
        ps._check_A(A)  # sorts indices, rejects empty rows (PARDISO would segfault)
        bb = ps._check_b(A, b)
        try:
            return ps._call_pardiso(A, bb)
        except _pypardiso.pardiso_wrapper.PyPardisoError as exc:
            raise LinearSolverError(str(exc)) from exc

    def release(self):
        """Free PARDISO's internal memory (factors and analysis)."""
        if self._ps is not None:
            try:
                self._ps.free_memory(everything=True)
            except Exception:  # pragma: no cover
                pass
        self._ps = None
        self._pattern = None
        self._data = None

    def __del__(self):  # pragma: no cover - best effort
        try:
            self.release()
        except Exception:
            pass

    def solve(self, A, b, block_offsets=None, near_nullspace=None):
        t0 = time.perf_counter()
        A = _as_csr(A)
        b = _check_b(A, b)
        same_pattern = (
            self._ps is not None
            and self._pattern is not None
            and self._pattern[0].shape == A.indptr.shape
            and self._pattern[1].shape == A.indices.shape
            and np.array_equal(self._pattern[0], A.indptr)
            and np.array_equal(self._pattern[1], A.indices)
        )
        same_matrix = same_pattern and np.array_equal(self._data, A.data)
        t_setup = 0.0
        redone = False
        if same_matrix:
            reuse = "factorization"
            ts = time.perf_counter()
            x = self._call(A, b, 33)
            t_solve = time.perf_counter() - ts
        elif same_pattern and self.reuse_symbolic:
            reuse = "symbolic"
            ts = time.perf_counter()
            self._call(A, b, 22)
            t_setup = time.perf_counter() - ts
            ts = time.perf_counter()
            x = self._call(A, b, 33)
            t_solve = time.perf_counter() - ts
        else:
            reuse = "none"
            x = None
        if x is not None and reuse == "symbolic":
            if not np.all(np.isfinite(x)) or _relres(A, x, b) > self.refactor_tol:
                x = None  # stale matching/scaling: redo the analysis
                redone = True
        if x is None:
            if self._ps is not None:
                # keep the handle: creating a PyPardisoSolver searches the file system for
                # MKL (~0.3 s); freeing PARDISO's memory is enough before a new analysis
                try:
                    self._ps.free_memory(everything=True)
                except Exception:  # pragma: no cover
                    self._ps = None
            if self._ps is None:
                self._ps = self._new_pardiso()
            ts = time.perf_counter()
            self._call(A, b, 12)
            t_setup = time.perf_counter() - ts
            ts = time.perf_counter()
            x = self._call(A, b, 33)
            t_solve = time.perf_counter() - ts
            self._pattern = (A.indptr.copy(), A.indices.copy())
            if reuse == "symbolic":
                reuse = "none"
        self._data = A.data.copy()
        ip = self._ps.iparm
        mem_kb = max(int(ip[14]), int(ip[15]) + int(ip[16]))  # iparm(15), iparm(16)+(17)
        res = _relres(A, x, b)
        self.stats = SolveStats(
            kind=self.kind, backend="pardiso", n=A.shape[0], nnz=A.nnz,
            wall_time=time.perf_counter() - t0, setup_time=t_setup, solve_time=t_solve,
            iterations=1 + int(ip[6]), converged=bool(res <= self.max_residual), residual=res,
            reuse=reuse, memory_mb=mem_kb / 1024.0,
            extra={"factor_nnz": int(ip[17]), "perturbed_pivots": int(ip[13]),
                   "refinement_steps": int(ip[6]), "reanalysed": redone},
        )
        if not np.all(np.isfinite(x)) or not res <= self.max_residual:
            raise LinearSolverError(
                f"PARDISO solution has relative residual {res:.2e} (singular matrix?)")
        return x


# --------------------------------------------------------------------------------------
# Rigid-body modes
# --------------------------------------------------------------------------------------


def rigid_body_modes(coords: np.ndarray, ordering: str = "byVDIM") -> np.ndarray:
    """The 6 rigid-body modes (3 translations, 3 rotations about the centroid) of 3D nodes.

    ``coords`` is (n_nodes, 3); the result is (3 n_nodes, 6), rows ordered like the
    displacement DOFs: ``"byVDIM"`` (x0 y0 z0 x1 ...) or ``"byNODES"`` (x0 x1 ... y0 ...),
    MFEM's ``Ordering``.  Columns are scaled to unit maximum for conditioning.  For the
    unconstrained elasticity stiffness K, ``K @ rigid_body_modes(X)`` is zero (to round-off).
    """
    X = np.asarray(coords, dtype=np.float64)
    if X.ndim != 2 or X.shape[1] != 3:
        raise ValueError(f"coords must have shape (n_nodes, 3), got {X.shape}")
    n = X.shape[0]
    Xc = X - X.mean(axis=0)
    scale = np.abs(Xc).max() if n else 1.0
    Xc = Xc / (scale if scale > 0 else 1.0)
    x, y, z = Xc[:, 0], Xc[:, 1], Xc[:, 2]
    M = np.zeros((n, 3, 6))
    M[:, 0, 0] = 1.0
    M[:, 1, 1] = 1.0
    M[:, 2, 2] = 1.0
    # rotations: about x (0, -z, y), about y (z, 0, -x), about z (-y, x, 0)
    M[:, 1, 3], M[:, 2, 3] = -z, y
    M[:, 0, 4], M[:, 2, 4] = z, -x
    M[:, 0, 5], M[:, 1, 5] = -y, x
    if ordering == "byVDIM":
        return M.reshape(3 * n, 6)
    if ordering == "byNODES":
        return M.transpose(1, 0, 2).reshape(3 * n, 6)
    raise ValueError(f"ordering = {ordering!r}: 'byVDIM' or 'byNODES'")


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


# --------------------------------------------------------------------------------------
# The augmented-Lagrangian block preconditioner
# --------------------------------------------------------------------------------------


def _block_diag_inverse(K: sp.csr_matrix, bs: int) -> sp.csr_matrix:
    """Inverse of the bs x bs block diagonal of K (bs=1: the diagonal)."""
    n = K.shape[0]
    if bs <= 1 or n % bs:
        d = K.diagonal()
        with np.errstate(divide="ignore"):
            inv = np.where(d != 0, 1.0 / np.where(d != 0, d, 1.0), 0.0)
        return sp.diags(inv, format="csr")
    nb = n // bs
    Kb = sp.bsr_matrix(K, blocksize=(bs, bs))
    blocks = np.zeros((nb, bs, bs))
    # pick the diagonal blocks from the BSR structure
    rows = np.repeat(np.arange(nb), np.diff(Kb.indptr))
    diag = rows == Kb.indices
    blocks[rows[diag]] = Kb.data[diag]
    # guard empty/singular blocks (e.g. identity rows of eliminated DOFs are fine)
    det = np.linalg.det(blocks)
    bad = ~np.isfinite(det) | (np.abs(det) < 1e-300)
    blocks[bad] = np.eye(bs)
    inv = np.linalg.inv(blocks)
    inv[bad] = 0.0
    return sp.bsr_matrix((inv, np.arange(nb), np.arange(nb + 1)), shape=(n, n)).tocsr()


def _small_block_inverse(D: sp.csr_matrix, max_block: int = 16):
    """Exact inverse of D if its graph splits into components of at most ``max_block``
    rows (the case of nodal 1x1 / 2x2 multiplier blocks), else None."""
    m = D.shape[0]
    if m == 0:
        return sp.csr_matrix((0, 0))
    ncomp, lab = sp.csgraph.connected_components(abs(D) + abs(D).T, directed=False)
    sizes = np.bincount(lab, minlength=ncomp)
    if sizes.max() > max_block:
        return None
    Dd = D.tolil() if sizes.max() > 1 else None
    rows, cols, vals = [], [], []
    single = sizes[lab] == 1
    idx1 = np.flatnonzero(single)
    d1 = D.diagonal()[idx1]
    if np.any(d1 == 0):
        return None
    rows.append(idx1), cols.append(idx1), vals.append(1.0 / d1)
    if Dd is not None:
        order = np.argsort(lab, kind="stable")
        starts = np.concatenate([[0], np.cumsum(sizes)])
        Dc = D.tocsr()
        for c in np.flatnonzero(sizes > 1):
            ids = order[starts[c]:starts[c + 1]]
            blk = Dc[ids][:, ids].toarray()
            try:
                inv = np.linalg.inv(blk)
            except np.linalg.LinAlgError:
                return None
            if not np.all(np.isfinite(inv)):
                return None
            ii, jj = np.meshgrid(ids, ids, indexing="ij")
            rows.append(ii.ravel()), cols.append(jj.ravel()), vals.append(inv.ravel())
    W = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(m, m))
    return W


class _SPDFactor:
    """PARDISO Cholesky (mtype 2, upper triangle) of a symmetric matrix; LU (mtype 11) if
    it is not positive definite.  Half the memory and time of the unsymmetric LU."""

    def __init__(self, K: sp.csr_matrix):
        if _pypardiso is None:
            self._lu = spla.splu(K.tocsc())
            self.mtype, self.memory_mb = 0, (self._lu.L.nnz + self._lu.U.nnz) * 12 / 2**20
            return
        self._lu = None
        for mtype in (2, 11):
            M = sp.triu(K, format="csr") if mtype == 2 else K.tocsr()
            M.sort_indices()
            ps = _new_pardiso_handle(mtype)
            try:
                ps.set_phase(12)
                ps._check_A(M)
                ps._call_pardiso(M, np.zeros((K.shape[0], 1), order="F"))
            except _pypardiso.pardiso_wrapper.PyPardisoError:
                ps.free_memory(everything=True)
                continue
            self.ps, self.M, self.mtype = ps, M, mtype
            ip = ps.iparm
            self.memory_mb = max(int(ip[14]), int(ip[15]) + int(ip[16])) / 1024.0
            return
        raise LinearSolverError("PARDISO could not factorise the displacement block")

    def solve(self, r: np.ndarray) -> np.ndarray:
        if self._lu is not None:
            return self._lu.solve(r)
        self.ps.set_phase(33)
        return self.ps._call_pardiso(self.M, np.asfortranarray(r[:, None])).ravel()

    def __del__(self):  # pragma: no cover - best effort
        try:
            if self._lu is None:
                self.ps.free_memory(everything=True)
        except Exception:
            pass


class ALBlockPreconditioner:
    """Augmented-Lagrangian block upper-triangular preconditioner for

        A = [K  B^T]      (u: n_u rows, z: m multiplier/scalar rows)
            [C  D  ]

    1. A (never formed) left transform ``T = [I, -B^T W; 0, I]`` with a block-diagonal
       weight ``W`` chosen row by row of the z-block:
       - rows with a usable diagonal (inactive ``lambda = 0`` rows, slip rows, i.e.
         ``|c_i . b_i| / (kappa_i |d_ii|) <= gamma``): ``W = D_nc^{-1}`` (exact inverse of
         the small nodal blocks).  This statically condenses them: their columns of
         ``B^T - B^T W D`` vanish and slip rows become a symmetric penalty in K.
       - constraint rows (active normal / stick, ``D = 0``): ``W_ii = -gamma kappa_i /
         (c_i . b_i)``, which adds the penalty ``gamma kappa_i`` on the constrained
         direction (``kappa_i`` = stiffness diagonal at the node);
       - rows without coupling (``c_i . b_i = 0``, e.g. the force balance row of w): 0.
       ``T A = [K_g, B_g^T; C, D]`` with ``K_g = K - B^T W C``, ``B_g^T = B^T - B^T W D``;
       because ``T`` is exact, the solution is unchanged whatever ``W``.
    2. ``K_g`` (symmetrised) is approximated by one pyamg smoothed-aggregation V-cycle
       built with the rigid-body modes; with the penalty the Schur complement
       ``S = D - C K_g^{-1} B_g^T`` is well approximated by ``D - C Dinv B_g^T``
       (``Dinv`` = inverse of the 3x3 nodal blocks of ``K_g``), error O(1/gamma) for the
       constraint rows, exact for the condensed rows.  Columns of ``B_g^T`` with many
       entries (a global unknown such as w, coupled to a whole face) are instead computed
       with an accurate ``K_g^{-1}`` (AMG-preconditioned CG).  S is factorised by splu.
    3. ``M^{-1} r``: ``z = S^{-1} r_z``;  ``u = AMG(r_u - B^T W r_z - B_g^T z)`` (upper
       triangular, the right choice for right-preconditioned FGMRES: with exact blocks
       ``A M^{-1}`` is unipotent and GMRES converges in 2 iterations).
       ``variant="lower"`` uses ``mfem.BlockLowerTriangularPreconditioner`` instead
       (u first, ``z = S^{-1}(r_z - C u)``), ``"diag"`` ``mfem.BlockDiagonalPreconditioner``.
    """

    def __init__(self, A: sp.csr_matrix, n_u: int, near_nullspace=None, *, gamma: float = 100.0,
                 blocksize: int = 3, amg: dict | None = None, cycles: int = 1,
                 global_threshold: int | None = None, global_rtol: float = 1e-3,
                 variant: str = "upper", u_solver: str = "amg"):
        import pyamg  # noqa: PLC0415

        t0 = time.perf_counter()
        self.n = n = A.shape[0]
        self.n_u = n_u
        self.m = m = n - n_u
        self.gamma = float(gamma)
        self.variant = variant
        if blocksize > 1 and n_u % blocksize:
            blocksize = 1
        self.blocksize = blocksize
        K = A[:n_u, :n_u].tocsr()
        info: dict[str, Any] = {}
        if m > 0:
            Bt = A[:n_u, n_u:].tocsr()
            C = A[n_u:, :n_u].tocsr()
            D = A[n_u:, n_u:].tocsr()
            W = self._weights(K, Bt, C, D, info)
            BtW = (Bt @ W).tocsr()
            Kg = (K - BtW @ C).tocsr()
            Bgt = (Bt - BtW @ D).tocsr()
            Bgt.eliminate_zeros()
            self.BtW, self.Bgt, self.C, self.D = BtW, Bgt, C, D
        else:
            Kg = K
        Kg_sym = ((Kg + Kg.T) * 0.5).tocsr()
        Kg_sym.sort_indices()
        self.Kg = Kg
        self.u_solver = u_solver
        self._chol = None
        if u_solver not in ("amg", "cholesky"):
            raise ValueError(f"u_solver = {u_solver!r}: 'amg' or 'cholesky'")
        if u_solver == "cholesky":
            tc = time.perf_counter()
            self._chol = _SPDFactor(Kg_sym)
            info["cholesky_time"] = time.perf_counter() - tc
            info["cholesky_memory_mb"] = self._chol.memory_mb
            info["cholesky_mtype"] = self._chol.mtype
        # -- AMG on the displacement block
        ta = time.perf_counter()
        amg_opts = dict(
            strength=("symmetric", {"theta": 0.0}),
            aggregate="naive",  # smaller aggregates: ~2x fewer iterations at nu -> 0.5
            smooth=("jacobi", {"omega": 4.0 / 3.0}),
            presmoother=("block_gauss_seidel", {"sweep": "symmetric", "iterations": 1}),
            postsmoother=("block_gauss_seidel", {"sweep": "symmetric", "iterations": 1}),
            improve_candidates=None,
            max_coarse=300,
            max_levels=12,
            coarse_solver="splu",
        )
        amg_opts.update(amg or {})
        Bnn = None
        if near_nullspace is not None:
            Bnn = np.asarray(near_nullspace, dtype=np.float64)
            if Bnn.ndim == 1:
                Bnn = Bnn[:, None]
            if Bnn.shape[0] != n_u:
                raise ValueError(f"near_nullspace has {Bnn.shape[0]} rows, the u block {n_u}")
        elif blocksize > 1:
            Bnn = np.kron(np.ones((n_u // blocksize, 1)), np.eye(blocksize))
        self.cycles = int(cycles)
        self.ml = None
        if self._chol is None:
            Kamg = (sp.bsr_matrix(Kg_sym, blocksize=(blocksize, blocksize)) if blocksize > 1
                    else Kg_sym)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", sp.SparseEfficiencyWarning)
                self.ml = pyamg.smoothed_aggregation_solver(Kamg, B=Bnn, symmetry="symmetric",
                                                           **amg_opts)
            info["amg_setup_time"] = time.perf_counter() - ta
            info["amg_levels"] = len(self.ml.levels)
            info["amg_operator_complexity"] = float(self.ml.operator_complexity())
        self._Kamg = Kg_sym
        # -- Schur complement approximation
        if m > 0:
            ts = time.perf_counter()
            Dinv = _block_diag_inverse(Kg_sym, blocksize)
            S = (D - C @ (Dinv @ Bgt)).tolil()
            colnnz = np.diff(Bgt.tocsc().indptr)
            if global_threshold is None:
                typical = np.median(colnnz[colnnz > 0]) if np.any(colnnz > 0) else 1
                global_threshold = int(max(64, 16 * typical))
            gcols = np.flatnonzero(colnnz > global_threshold)
            info["global_columns"] = int(gcols.size)
            cg_its = []
            if gcols.size:
                Bgc = Bgt.tocsc()
                for j in gcols:
                    rhs = Bgc[:, j].toarray().ravel()
                    if self._chol is not None:
                        y, its = self._chol.solve(rhs), 0
                    else:
                        y, its = self._pcg(Kg_sym, rhs, global_rtol)
                    cg_its.append(its)
                    col = D[:, j].toarray().ravel() - C @ y
                    S[:, j] = col[:, None]
            info["global_cg_iterations"] = cg_its
            S = S.tocsc()
            S.eliminate_zeros()
            try:
                self.S_lu = spla.splu(S)
            except RuntimeError as exc:
                raise LinearSolverError(f"Schur complement approximation is singular: {exc}") from exc
            self.S = S
            info["schur_time"] = time.perf_counter() - ts
            info["schur_nnz"] = int(S.nnz)
        self.info = info
        self.setup_time = time.perf_counter() - t0

    # --- set-up helpers
    def _weights(self, K, Bt, C, D, info) -> sp.csr_matrix:
        m = D.shape[0]
        diagK = np.abs(K.diagonal())
        absC = abs(C)
        rs = np.asarray(absC.sum(axis=1)).ravel()
        with np.errstate(invalid="ignore", divide="ignore"):
            kappa = np.where(rs > 0, (absC @ diagK) / np.where(rs > 0, rs, 1.0), 0.0)
        cb = np.asarray(C.multiply(Bt.T.tocsr()).sum(axis=1)).ravel()
        cn = np.sqrt(np.asarray(C.multiply(C).sum(axis=1)).ravel())
        bn = np.sqrt(np.asarray(Bt.multiply(Bt).sum(axis=0)).ravel())
        d = D.diagonal()
        coupled = np.abs(cb) > 1e-8 * cn * bn
        coupled &= cn > 0
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = np.where(d != 0, np.abs(cb) / (kappa * np.abs(d)), np.inf)
        ratio = np.where(coupled, ratio, 0.0)
        nc = (d != 0) & (ratio <= self.gamma)
        con = coupled & ~nc
        info["rows_condensed"] = int(nc.sum())
        info["rows_constraint"] = int(con.sum())
        info["rows_free"] = int(m - nc.sum() - con.sum())
        idx_nc = np.flatnonzero(nc)
        Wnc = None
        if idx_nc.size:
            Dnc = D[idx_nc][:, idx_nc].tocsr()
            Wnc = _small_block_inverse(Dnc)
            if Wnc is None:  # large coupled blocks: fall back to the diagonal
                Wnc = sp.diags(1.0 / d[idx_nc], format="csr")
            Wnc = Wnc.tocoo()
        wc = np.zeros(m)
        wc[con] = -self.gamma * kappa[con] / cb[con]
        rows, cols, vals = [np.flatnonzero(con)], [np.flatnonzero(con)], [wc[con]]
        if Wnc is not None:
            rows.append(idx_nc[Wnc.row]), cols.append(idx_nc[Wnc.col]), vals.append(Wnc.data)
        return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                             shape=(m, m))

    def _pcg(self, K, rhs, rtol, maxiter=300):
        M = self.ml.aspreconditioner(cycle="V")
        its = [0]

        def cb(_xk):
            its[0] += 1

        y, info = spla.cg(K, rhs, rtol=rtol, atol=0.0, maxiter=maxiter, M=M, callback=cb)
        if info != 0:
            warnings.warn(f"global-column CG did not converge ({its[0]} its)", RuntimeWarning)
        return y, its[0]

    # --- application
    def amg_apply(self, r: np.ndarray) -> np.ndarray:
        """Approximate ``K_g^{-1} r`` with ``cycles`` AMG V-cycles (or the Cholesky factor)."""
        if self._chol is not None:
            return self._chol.solve(r)
        x = np.zeros_like(r)
        for _ in range(self.cycles):
            x = self.ml.solve(r, x0=x, maxiter=1, cycle="V", tol=1e-300)
        return x

    def schur_apply(self, r: np.ndarray) -> np.ndarray:
        return self.S_lu.solve(r)

    def transform(self, r: np.ndarray) -> np.ndarray:
        """``T r`` (the augmented-Lagrangian left transform)."""
        if self.m == 0:
            return r
        out = r.copy()
        out[: self.n_u] -= self.BtW @ r[self.n_u:]
        return out

    def apply(self, r: np.ndarray) -> np.ndarray:
        """``M^{-1} r`` for the block upper-triangular variant."""
        n_u = self.n_u
        if self.m == 0:
            return self.amg_apply(r)
        rz = r[n_u:]
        z = self.schur_apply(rz)
        ru = r[:n_u] - self.BtW @ rz - self.Bgt @ z
        out = np.empty_like(r)
        out[:n_u] = self.amg_apply(ru)
        out[n_u:] = z
        return out


# --------------------------------------------------------------------------------------
# Krylov solver (MFEM FGMRES on a BlockOperator)
# --------------------------------------------------------------------------------------


class KrylovSolver:
    """MFEM (F)GMRES with the :class:`ALBlockPreconditioner`.

    Options
    -------
    method : "fgmres" (default; right preconditioning, true residual) or "gmres"
        (MFEM's GMRES is left-preconditioned: it stops on ``||M^{-1} r||``).
    rtol, atol, maxiter, kdim : Krylov tolerances (relative to ``||b||``), restart length.
    gamma : augmentation factor of the constraint rows (default 100).
    variant : "upper" (default), "lower" (mfem.BlockLowerTriangularPreconditioner),
        "diag" (mfem.BlockDiagonalPreconditioner).
    cycles : AMG V-cycles per preconditioner application (default 1).
    amg : dict of extra ``pyamg.smoothed_aggregation_solver`` options.
    blocksize : nodal block size of the u block (3; 1 if the u block is not whole nodes).
    ordering : "byVDIM" (default) or "byNODES": DOF ordering of the u block; byNODES is
        permuted to nodal blocks internally for the AMG.
    reuse_preconditioner : bool (default False) keep the previous preconditioner when the
        pattern is unchanged (cheaper Newton iterations, more Krylov iterations); if it
        does not converge within ``stale_maxiter`` (60) iterations the preconditioner is
        rebuilt and the solve redone.
    raise_on_failure : bool (default True) raise LinearSolverError on no convergence.
    backend : "mfem" (default) or "scipy" (scipy.sparse.linalg.gmres with the same
        preconditioner, for comparison / when MFEM is missing).
    print_level : MFEM print level (-1 silent).
    global_rtol : CG tolerance for the Schur columns of global unknowns (w), default 1e-3.
    u_solver : "amg" (default) or "cholesky": the displacement block by a PARDISO Cholesky
        factorisation (mtype 2) of the augmented K instead of AMG; with
        ``reuse_preconditioner`` the factor is kept over Newton iterations.
    """

    kind = "krylov"

    def __init__(self, method: str = "fgmres", rtol: float = 1e-10, atol: float = 0.0,
                 maxiter: int = 500, kdim: int = 100, gamma: float = 100.0,
                 variant: str = "upper", cycles: int = 1, amg: dict | None = None,
                 blocksize: int = 3, ordering: str = "byVDIM",
                 reuse_preconditioner: bool = False, raise_on_failure: bool = True,
                 backend: str = "mfem", print_level: int = -1, global_rtol: float = 1e-3,
                 u_solver: str = "amg", stale_maxiter: int = 60, **_ignored):
        if method not in ("fgmres", "gmres"):
            raise ValueError(f"method = {method!r}: 'fgmres' or 'gmres'")
        if variant not in ("upper", "lower", "diag"):
            raise ValueError(f"variant = {variant!r}: 'upper', 'lower' or 'diag'")
        if ordering not in ("byVDIM", "byNODES"):
            raise ValueError(f"ordering = {ordering!r}: 'byVDIM' or 'byNODES'")
        if backend not in ("mfem", "scipy"):
            raise ValueError(f"backend = {backend!r}: 'mfem' or 'scipy'")
        self.method, self.rtol, self.atol = method, float(rtol), float(atol)
        self.maxiter, self.kdim = int(maxiter), int(kdim)
        self.gamma, self.variant, self.cycles = float(gamma), variant, int(cycles)
        self.amg, self.blocksize, self.ordering = amg, int(blocksize), ordering
        self.reuse_preconditioner = bool(reuse_preconditioner)
        self.raise_on_failure = bool(raise_on_failure)
        self.backend, self.print_level = backend, int(print_level)
        self.global_rtol = float(global_rtol)
        if u_solver not in ("amg", "cholesky"):
            raise ValueError(f"u_solver = {u_solver!r}: 'amg' or 'cholesky'")
        self.u_solver = u_solver
        self.stale_maxiter = int(stale_maxiter)
        self.prec: ALBlockPreconditioner | None = None
        self._pattern = None
        self.stats = SolveStats(kind=self.kind, backend=backend)

    # permutation byNODES -> byVDIM for the u block
    def _perm(self, n_u):
        if self.ordering == "byVDIM" or n_u % 3:
            return None
        nn = n_u // 3
        # new index k = 3*node + comp  <- old index comp*nn + node
        return (np.arange(3)[None, :] * nn + np.arange(nn)[:, None]).ravel()

    def solve(self, A, b, block_offsets=None, near_nullspace=None):
        t0 = time.perf_counter()
        A = _as_csr(A)
        b = _check_b(A, b)
        n = A.shape[0]
        offsets = [0, n] if block_offsets is None else [int(o) for o in block_offsets]
        if offsets[0] != 0 or offsets[-1] != n or np.any(np.diff(offsets) < 0):
            raise ValueError(f"block_offsets = {offsets}: must go from 0 to {n}, nondecreasing")
        n_u = offsets[1]
        perm = self._perm(n_u)
        if perm is not None:
            full = np.concatenate([perm, np.arange(n_u, n)])
            Ap = A[full][:, full].tocsr()
            bp = b[full]
            nn = near_nullspace[perm] if near_nullspace is not None else None
        else:
            full, Ap, bp, nn = None, A, b, near_nullspace
        same_pattern = (self._pattern is not None and self._pattern[0].shape == Ap.indptr.shape
                        and self._pattern[1].shape == Ap.indices.shape
                        and np.array_equal(self._pattern[0], Ap.indptr)
                        and np.array_equal(self._pattern[1], Ap.indices)
                        and self._pattern[2] == n_u)
        reuse_ok = self.reuse_preconditioner and same_pattern and self.prec is not None
        t_setup = t_solve = 0.0
        its_total = stale_its = 0
        for attempt in (0, 1):
            if reuse_ok and attempt == 0:
                reuse = "preconditioner"
            else:
                reuse = "none"
                ts = time.perf_counter()
                self.prec = None  # free the old factors/hierarchy first
                self.prec = ALBlockPreconditioner(
                    Ap, n_u, nn, gamma=self.gamma, blocksize=self.blocksize, amg=self.amg,
                    cycles=self.cycles, variant=self.variant, global_rtol=self.global_rtol,
                    u_solver=self.u_solver)
                t_setup += time.perf_counter() - ts
                self._pattern = (Ap.indptr.copy(), Ap.indices.copy(), n_u)
            ts = time.perf_counter()
            maxiter = min(self.maxiter, self.stale_maxiter) if reuse != "none" else self.maxiter
            if self.backend == "mfem":
                xp, its, conv, extra = self._solve_mfem(Ap, bp, offsets, maxiter)
            else:
                xp, its, conv, extra = self._solve_scipy(Ap, bp, maxiter)
            t_solve += time.perf_counter() - ts
            its_total += its
            if conv or reuse != "preconditioner":
                break
            # the kept preconditioner was too stale: rebuild it and solve again
            stale_its = its
        if stale_its:
            extra["stale_preconditioner_iterations"] = stale_its
        its = its_total
        if full is not None:
            x = np.empty_like(xp)
            x[full] = xp
        else:
            x = xp
        res = _relres(A, x, b)
        extra.update(self.prec.info)
        self.stats = SolveStats(
            kind=self.kind, backend=self.backend, n=n, nnz=A.nnz,
            wall_time=time.perf_counter() - t0, setup_time=t_setup, solve_time=t_solve,
            iterations=its, converged=conv, residual=res, reuse=reuse, extra=extra)
        if not conv and self.raise_on_failure:
            raise LinearSolverError(
                f"{self.method} did not converge in {its} iterations (relative residual {res:.2e})")
        return x

    def _solve_mfem(self, A, b, offsets, maxiter):
        mfem = _get_mfem()
        P = self.prec
        n = A.shape[0]
        # system operator: an mfem.BlockOperator of the nonzero sub-blocks
        offs = mfem.intArray(list(offsets))
        op = mfem.BlockOperator(offs)
        nb = len(offsets) - 1
        keep = []
        for i in range(nb):
            for j in range(nb):
                blk = A[offsets[i]:offsets[i + 1], offsets[j]:offsets[j + 1]]
                if blk.nnz == 0 or blk.shape[0] == 0 or blk.shape[1] == 0:
                    continue
                M = _mfem_sparse(blk)
                keep.append(M)
                op.SetBlock(i, j, M)
        # preconditioner: a Python mfem.Solver (upper) or MFEM block preconditioners
        extra: dict[str, Any] = {}
        if self.variant == "upper" or P.m == 0:
            prec = _make_py_solver(n, P.apply, "ALUpperTriangular")
        else:
            n_u = P.n_u
            offs2 = mfem.intArray([0, n_u, n])
            amg_s = _make_py_solver(n_u, P.amg_apply, "AMG")
            sch_s = _make_py_solver(n - n_u, P.schur_apply, "Schur")
            if self.variant == "lower":
                inner = mfem.BlockLowerTriangularPreconditioner(offs2)
                inner.SetDiagonalBlock(0, amg_s)
                inner.SetDiagonalBlock(1, sch_s)
                Cm = _mfem_sparse(P.C)
                inner.SetBlock(1, 0, Cm)
                keep.append(Cm)
            else:
                inner = mfem.BlockDiagonalPreconditioner(offs2)
                inner.SetDiagonalBlock(0, amg_s)
                inner.SetDiagonalBlock(1, sch_s)
            keep += [amg_s, sch_s, inner, offs2]
            tmp_in = mfem.Vector(n)
            tmp_out = mfem.Vector(n)

            def apply(r, inner=inner, tmp_in=tmp_in, tmp_out=tmp_out):
                _vec_view(tmp_in)[:] = P.transform(r)
                inner.Mult(tmp_in, tmp_out)
                return _vec_view(tmp_out).copy()

            prec = _make_py_solver(n, apply, f"AL{self.variant.capitalize()}")
        solver = mfem.FGMRESSolver() if self.method == "fgmres" else mfem.GMRESSolver()
        solver.SetOperator(op)
        solver.SetPreconditioner(prec)
        solver.SetRelTol(self.rtol)
        solver.SetAbsTol(self.atol)
        solver.SetMaxIter(int(maxiter))
        solver.SetKDim(self.kdim)
        solver.SetPrintLevel(self.print_level)
        bv = mfem.Vector(np.ascontiguousarray(b))
        xv = mfem.Vector(n)
        xv.Assign(0.0)
        solver.Mult(bv, xv)
        x = _vec_view(xv).copy()
        its = int(solver.GetNumIterations())
        conv = bool(solver.GetConverged())
        extra["prec_applications"] = prec.calls
        extra["prec_time"] = prec.time
        extra["final_norm"] = float(solver.GetFinalNorm())
        del keep
        return x, its, conv, extra

    def _solve_scipy(self, A, b, maxiter):
        P = self.prec
        n = A.shape[0]
        M = spla.LinearOperator((n, n), matvec=P.apply, dtype=np.float64)
        its = [0]

        def cb(_):
            its[0] += 1

        x, info = spla.gmres(A, b, M=M, rtol=self.rtol, atol=self.atol, restart=self.kdim,
                             maxiter=max(1, int(maxiter) // self.kdim + 1), callback=cb,
                             callback_type="pr_norm")
        return x, its[0], info == 0, {}


# --------------------------------------------------------------------------------------
# Factory
# --------------------------------------------------------------------------------------


class AutoSolver:
    """``"auto"``: PARDISO up to ``max_direct`` unknowns (default 150 000), above that
    krylov with the Cholesky-factorised displacement block kept over Newton iterations
    (``u_solver="cholesky", reuse_preconditioner=True``): less memory, and the following
    Newton iterations cost a few triangular solves instead of a refactorisation."""

    kind = "auto"

    def __init__(self, max_direct: int = 150_000, direct: dict | None = None,
                 krylov: dict | None = None):
        self.max_direct = int(max_direct)
        self._direct_opts = dict(direct or {})
        self._krylov_opts = {"u_solver": "cholesky", "reuse_preconditioner": True,
                             "rtol": 1e-10, **(krylov or {})}
        self._solvers: dict[str, Any] = {}
        self.stats = SolveStats(kind=self.kind)

    def solve(self, A, b, block_offsets=None, near_nullspace=None):
        which = "direct" if A.shape[0] <= self.max_direct else "krylov"
        if which not in self._solvers:
            opts = self._direct_opts if which == "direct" else self._krylov_opts
            self._solvers[which] = make_linear_solver(which, **opts)
        solver = self._solvers[which]
        x = solver.solve(A, b, block_offsets, near_nullspace)
        self.stats = solver.stats
        return x


# --------------------------------------------------------------------------------------
# A factorisation kept over Newton iterations and load steps (the condensed system)
# --------------------------------------------------------------------------------------


class PardisoFactor:
    """One MKL PARDISO factorisation, called through ctypes on pypardiso's MKL handle.

    Unlike ``pypardiso.spsolve`` it keeps the 1-based index arrays of the pattern
    (no O(nnz) copies per call) and takes float32 values for a single-precision
    factorisation (iparm(28) = 1): half the memory and time of the triangular
    solves; used as a preconditioner, its 1e-7 accuracy costs a few more Krylov
    iterations.  ``mtype`` 11 (real unsymmetric) by default.
    """

    def __init__(self, indptr, indices, n: int, precision: str = "double", mtype: int = 11,
                 iparm: dict | None = None):
        import ctypes  # noqa: PLC0415

        if _pypardiso is None:
            raise ImportError(f"pypardiso is not available: {_PARDISO_IMPORT_ERROR}")
        if precision not in ("double", "single"):
            raise ValueError(f"precision = {precision!r}: 'double' or 'single'")
        self._ct = ctypes
        self._ps = _new_pardiso_handle(11 if mtype == 11 else 2, {28: 1 if precision == "single" else 0,
                                                                  8: 0, **(iparm or {})})
        self._ps.mtype = mtype
        self.n = int(n)
        self.dtype = np.float32 if precision == "single" else np.float64
        self.ia = np.ascontiguousarray(indptr, dtype=np.int32) + 1
        self.ja = np.ascontiguousarray(indices, dtype=np.int32) + 1
        self.a = None
        self.analysed = False

    def _call(self, phase: int, b=None):
        ct, ps = self._ct, self._ps
        i32 = ct.POINTER(ct.c_int32)
        err = ct.c_int32(0)
        if b is None:
            b = np.zeros(self.n, dtype=self.dtype)
        x = np.zeros_like(b)
        ps._mkl_pardiso(ps.pt.ctypes.data_as(ct.POINTER(ps._pt_type[0])), ct.byref(ct.c_int32(1)),
                        ct.byref(ct.c_int32(1)), ct.byref(ct.c_int32(ps.mtype)), ct.byref(ct.c_int32(phase)),
                        ct.byref(ct.c_int32(self.n)), self.a.ctypes.data_as(ct.c_void_p),
                        self.ia.ctypes.data_as(i32), self.ja.ctypes.data_as(i32), ps.perm.ctypes.data_as(i32),
                        ct.byref(ct.c_int32(1)), ps.iparm.ctypes.data_as(i32), ct.byref(ct.c_int32(0)),
                        b.ctypes.data_as(ct.c_void_p), x.ctypes.data_as(ct.c_void_p), ct.byref(err))
        if err.value != 0:
            raise LinearSolverError(f"PARDISO phase {phase} failed with error {err.value}")
        return x

    def factorise(self, data) -> None:
        """Numerical factorisation of the matrix with these values (analysis the first time)."""
        self.a = np.ascontiguousarray(data, dtype=self.dtype)
        self._call(22 if self.analysed else 12)
        self.analysed = True

    def solve(self, b) -> np.ndarray:
        """Solve with the kept factors (phase 33)."""
        return self._call(33, np.ascontiguousarray(b, dtype=self.dtype)).astype(np.float64, copy=False)

    @property
    def memory_mb(self) -> float:
        ip = self._ps.iparm
        return max(int(ip[14]), int(ip[15]) + int(ip[16])) / 1024.0

    @property
    def perturbed_pivots(self) -> int:
        return int(self._ps.iparm[13])

    def release(self) -> None:
        if self.a is not None:
            try:
                self._call(-1)
            except Exception:  # pragma: no cover
                pass
        self.a = None
        self.analysed = False


class ReusedFactorSolver:
    """``"reuse"``: FGMRES preconditioned by a PARDISO LU kept over Newton iterations and steps.

    For a matrix whose pattern does not change (the condensed Newton matrix of
    :mod:`mfemcontact.solvers.condensed`): the first solve factorises; every later solve runs
    MFEM's FGMRES (right preconditioned: it stops on the true residual) with the
    kept factors as preconditioner, and the matrix is refactorised only

    - when FGMRES needed more than ``refresh_iterations`` iterations (the factors are
      refreshed for the next solve; this one has converged), or
    - when it did not converge in ``max_iterations`` (default 2.5 x ``refresh_iterations``;
      refactorise and solve again).

    A new pattern starts afresh (new analysis).  ``precision="single"`` (default)
    factorises in float32: half the memory and factorisation time; if FGMRES does not
    converge even with fresh single-precision factors (an ill-conditioned matrix, e.g.
    nu -> 0.5), the solver switches to double precision for good and solves again.
    ``rtol``: relative tolerance of the true residual.
    """

    kind = "reuse"

    def __init__(self, rtol: float = 1e-10, refresh_iterations: int = 20, max_iterations: int | None = None,
                 precision: str = "single", kdim: int = 50, threads: int | None = None, **_ignored):
        self.rtol = float(rtol)
        self.refresh_iterations = int(refresh_iterations)
        # default: 2.5 x the refresh threshold (docs/linear_solvers.md)
        self.max_iterations = int(max_iterations) if max_iterations else int(2.5 * self.refresh_iterations)
        self.precision = precision
        self.kdim = int(kdim)
        self.threads = threads
        self._factor = None
        self._pattern = None
        self._refresh = False
        self.factorisations = 0
        self.stats = SolveStats(kind=self.kind, backend="pardiso+fgmres")

    def release(self):
        if self._factor is not None:
            self._factor.release()
        self._factor = None
        self._pattern = None

    def _new_factor(self, A):
        """A new PARDISO handle for the pattern of A (the old factors freed)."""
        self.release()
        self._factor = PardisoFactor(A.indptr, A.indices, A.shape[0], self.precision)
        self._pattern = (A.indptr.copy(), A.indices.copy())
        if self.threads is not None:
            self._factor._ps.libmkl.MKL_Set_Num_Threads(int(self.threads))

    def _factorise(self, A) -> float:
        """Factorise A with the kept handle; returns the seconds it took."""
        ts = time.perf_counter()
        self._factor.factorise(A.data)
        self.factorisations += 1
        return time.perf_counter() - ts

    def _fgmres(self, A, b, maxiter):
        mfem = _get_mfem()
        n = A.shape[0]
        M = _mfem_sparse(A)
        f = self._factor
        prec = _make_py_solver(n, f.solve, "KeptLU")
        solver = mfem.FGMRESSolver()
        solver.SetOperator(M)
        solver.SetPreconditioner(prec)
        solver.SetRelTol(self.rtol)
        solver.SetAbsTol(0.0)
        solver.SetMaxIter(int(maxiter))
        solver.SetKDim(self.kdim)
        solver.SetPrintLevel(-1)
        bv = mfem.Vector(np.ascontiguousarray(b))
        xv = mfem.Vector(n)
        xv.Assign(0.0)
        solver.Mult(bv, xv)
        x = _vec_view(xv).copy()
        return x, int(solver.GetNumIterations()), bool(solver.GetConverged())

    def solve(self, A, b, block_offsets=None, near_nullspace=None):
        t0 = time.perf_counter()
        A = _as_csr(A)
        b = _check_b(A, b)
        same = (self._factor is not None and self._pattern is not None
                and self._pattern[0].shape == A.indptr.shape and self._pattern[1].shape == A.indices.shape
                and np.array_equal(self._pattern[0], A.indptr) and np.array_equal(self._pattern[1], A.indices))
        if not same:
            self._new_factor(A)
        t_setup = 0.0
        refactored = False
        if not self._factor.analysed or self._refresh:
            t_setup += self._factorise(A)
            refactored = True
            self._refresh = False
        x, its, conv = self._fgmres(A, b, self.max_iterations)
        total_its = its
        for fallback in ("refactorise", "double precision"):
            if conv:
                break
            if fallback == "refactorise" and refactored:
                continue
            if fallback == "double precision":
                if self.precision != "single":
                    break
                self.precision = "double"  # fresh float32 factors were not enough: for good
                self._new_factor(A)
            t_setup += self._factorise(A)
            refactored = True
            x, its, conv = self._fgmres(A, b, self.max_iterations)
            total_its += its
        if conv and its > self.refresh_iterations and not refactored:
            self._refresh = True
        t_solve = time.perf_counter() - t0 - t_setup
        res = _relres(A, x, b)
        self.stats = SolveStats(
            kind=self.kind, backend="pardiso+fgmres", n=A.shape[0], nnz=A.nnz,
            wall_time=time.perf_counter() - t0, setup_time=t_setup, solve_time=t_solve,
            iterations=total_its, converged=conv, residual=res,
            reuse="factorization" if not refactored else ("symbolic" if same else "none"),
            memory_mb=self._factor.memory_mb,
            extra={"refactorised": refactored, "factorisations": self.factorisations,
                   "perturbed_pivots": self._factor.perturbed_pivots, "precision": self.precision})
        if not conv or not np.all(np.isfinite(x)):
            raise LinearSolverError(f"FGMRES with a fresh factorisation did not converge in {its} "
                                    f"iterations (relative residual {res:.2e})")
        return x


def available_kinds() -> list[str]:
    return ["direct", "scipy", "krylov", "auto", "reuse"]


def make_linear_solver(kind: str = "direct", **options) -> LinearSolver:
    """Build a linear solver: ``"direct"`` (PARDISO, falls back to splu), ``"scipy"``
    (splu) or ``"krylov"`` (MFEM FGMRES + AL block preconditioner).  ``options`` go to the
    solver class (see :class:`DirectSolver`, :class:`ScipySolver`, :class:`KrylovSolver`)."""
    k = str(kind).lower()
    if k in ("direct", "pardiso"):
        if _pypardiso is None:
            warnings.warn(f"pypardiso unavailable ({_PARDISO_IMPORT_ERROR}); using splu",
                          RuntimeWarning)
            return ScipySolver(**options)
        return DirectSolver(**options)
    if k in ("scipy", "splu", "superlu"):
        return ScipySolver(**options)
    if k == "auto":
        return AutoSolver(**options)
    if k == "reuse":
        return ReusedFactorSolver(**options)
    if k in ("krylov", "gmres", "fgmres", "iterative"):
        if k in ("gmres", "fgmres"):
            options.setdefault("method", k)
        return KrylovSolver(**options)
    from ..errors import InputError  # noqa: PLC0415

    raise InputError("linear_solver.kind", kind, "one of 'direct', 'scipy', 'krylov', 'auto', 'reuse'")


# --------------------------------------------------------------------------------------
# Model problems (tests and bench/linear_solvers.py)
# --------------------------------------------------------------------------------------


@dataclasses.dataclass
class ElasticityModel:
    """A linear elasticity stiffness on a hexahedral box [0,Lx]x[0,Ly]x[0,Lz].

    ``K`` is the full stiffness (byVDIM, 3 DOFs per node), ``coords`` the node coordinates
    (n_nodes, 3), ``h`` the element size, ``order`` the polynomial order.
    """

    K: sp.csr_matrix
    coords: np.ndarray
    h: float
    order: int
    nu: float
    E: float
    lengths: tuple

    @property
    def ndof(self) -> int:
        return self.K.shape[0]


def model_dofs(nx: int, order: int) -> int:
    """DOFs of :func:`model_elasticity` with nx elements along x (ny = nx, nz = nx/2)."""
    nz = max(1, round(nx / 2))
    return 3 * (order * nx + 1) ** 2 * (order * nz + 1)


def model_nx_for(ndof: int, order: int) -> int:
    """The nx of :func:`model_elasticity` whose DOF count is closest to ``ndof``."""
    best = min(range(1, 400), key=lambda k: abs(model_dofs(k, order) - ndof))
    return best


def model_elasticity(nx: int, order: int = 1, nu: float = 0.49, E: float = 1.0,
                     lengths=(2.0, 2.0, 1.0)) -> ElasticityModel:
    """Assemble ``ElasticityIntegrator`` on an nx x nx x nx/2 hex mesh of order ``order``
    with MFEM (``BilinearForm``, byVDIM ordering, no boundary conditions)."""
    mfem = _get_mfem()
    nz = max(1, round(nx / 2))
    Lx, Ly, Lz = lengths
    mesh = mfem.Mesh.MakeCartesian3D(nx, nx, nz, mfem.Element.HEXAHEDRON, Lx, Ly, Lz)
    # high-order nodes: the node GridFunction's space is our H1^3 space (byVDIM)
    mesh.SetCurvature(order, False, 3, mfem.Ordering.byVDIM)
    nodes = mesh.GetNodes()
    fes = nodes.FESpace()
    coords = nodes.GetDataArray().reshape(-1, 3).copy()
    lam = E * nu / ((1 + nu) * (1 - 2 * nu))
    mu = E / (2 * (1 + nu))
    lam_c, mu_c = mfem.ConstantCoefficient(lam), mfem.ConstantCoefficient(mu)
    a = mfem.BilinearForm(fes)
    a.AddDomainIntegrator(mfem.ElasticityIntegrator(lam_c, mu_c))
    a.Assemble()
    a.Finalize()
    M = a.SpMat()
    K = sp.csr_matrix((M.GetDataArray().copy(), M.GetJArray().copy(), M.GetIArray().copy()),
                      shape=(M.Height(), M.Width()))
    K.sort_indices()
    return ElasticityModel(K=K, coords=coords, h=Lx / nx, order=order, nu=nu, E=E,
                           lengths=tuple(lengths))


@dataclasses.dataclass
class ContactModelSystem:
    """A contact-like Newton system built by :func:`model_contact_system`."""

    A: sp.csr_matrix
    b: np.ndarray
    block_offsets: list
    near_nullspace: np.ndarray
    coords: np.ndarray  # coordinates of the free nodes
    info: dict


def model_contact_system(model: ElasticityModel, *, friction: bool = True,
                         with_w: bool = True, radius=(0.6, 0.45, 0.25), rho_factor: float = 1.0,
                         seed: int = 0) -> ContactModelSystem:
    """A representative semi-smooth Newton system on ``model``.

    The bottom face (z = 0) is clamped and translated by the scalar unknown w (so the u
    rows get the column ``K_fb 1`` coupling all DOFs next to the bottom); the top face
    nodes within ``radius[0]`` of the face centre are contact candidates with one
    lambda_N (and two lambda_T with ``friction``) each; nodes within ``radius[1]`` are in
    contact (rows ``-rho_N du_z``, zero lambda diagonal), the others separated
    (``lambda = 0``).  With friction, contact nodes within ``radius[2]`` stick
    (``-rho_T du_t``), the others slip (``C_T = (I - s Q) dlambda_T - s rho_T Q du_t``,
    ``Q = I - t t^T``, random direction t and ``s = sigma/|lhat|`` in (0.2, 0.95)).  The
    contact forces ``A_i lambda`` enter the u rows, the w row is the force balance
    ``sum A_i lambda_N,i``.  Unknown order: [u | lambda_N | lambda_T | w]; the right-hand
    side is random (seeded).
    """
    rng = np.random.default_rng(seed)
    K, X = model.K, model.coords
    nn = X.shape[0]
    Lx, Ly, Lz = model.lengths
    tol = 1e-9 * max(model.lengths)
    bottom = np.flatnonzero(np.abs(X[:, 2]) < tol)
    free_nodes = np.setdiff1d(np.arange(nn), bottom)
    fdofs = (3 * free_nodes[:, None] + np.arange(3)[None, :]).ravel()
    Kff = K[fdofs][:, fdofs].tocsr()
    kw = np.asarray(K[fdofs][:, 3 * bottom + 2].sum(axis=1)).ravel()
    n_u = fdofs.size
    gpos = -np.ones(nn, dtype=np.int64)
    gpos[free_nodes] = np.arange(free_nodes.size)
    Xf = X[free_nodes]
    top = np.flatnonzero(np.abs(Xf[:, 2] - Lz) < tol)
    r = np.hypot(Xf[top, 0] - Lx / 2, Xf[top, 1] - Ly / 2)
    cand = top[r < radius[0]]
    rc = r[r < radius[0]]
    nc = cand.size
    hn = model.h / model.order
    area = np.full(nc, hn * hn)
    rho = rho_factor * model.E / hn
    active = rc < radius[1]
    rows, cols, vals = [], [], []

    def add(i, j, v):
        i, j, v = np.broadcast_arrays(np.atleast_1d(i), np.atleast_1d(j),
                                      np.atleast_1d(np.asarray(v, dtype=float)))
        rows.append(i.ravel()), cols.append(j.ravel()), vals.append(v.astype(float).ravel())

    # u-u block
    Kc = Kff.tocoo()
    add(Kc.row, Kc.col, Kc.data)
    oN = n_u
    oT = oN + nc
    nT = 2 * nc if friction else 0
    ow = oT + nT
    n = ow + (1 if with_w else 0)
    uz = 3 * cand + 2
    # contact forces A_i lambda_N on u_z
    add(uz, oN + np.arange(nc), area)
    ia = np.flatnonzero(active)
    ii = np.flatnonzero(~active)
    add(oN + ia, uz[ia], -rho)  # active: -rho_N du_z
    add(oN + ii, oN + ii, 1.0)  # separated: lambda_N = 0
    n_stick = n_slip = 0
    if friction:
        for c in range(2):
            add(3 * cand + c, oT + 2 * np.arange(nc) + c, area)
        stick = active & (rc < radius[2])
        slip = active & ~stick
        n_stick, n_slip = int(stick.sum()), int(slip.sum())
        for c in range(2):
            add(oT + 2 * np.flatnonzero(stick) + c, 3 * cand[stick] + c, -rho)
            add(oT + 2 * ii + c, oT + 2 * ii + c, 1.0)
        js = np.flatnonzero(slip)
        th = rng.uniform(0, 2 * np.pi, js.size)
        s = rng.uniform(0.2, 0.95, js.size)
        t = np.stack([np.cos(th), np.sin(th)], axis=1)
        for a in range(2):
            for c in range(2):
                Q = (1.0 if a == c else 0.0) - t[:, a] * t[:, c]
                add(oT + 2 * js + a, oT + 2 * js + c, (1.0 if a == c else 0.0) - s * Q)
                add(oT + 2 * js + a, 3 * cand[js] + c, -s * rho * Q)
    if with_w:
        add(np.arange(n_u), ow, kw)
        add(ow, oN + np.arange(nc), area)
    A = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(n, n))
    A.sum_duplicates()
    A.eliminate_zeros()
    A.sort_indices()
    offsets = [0, n_u, oT]
    if friction:
        offsets.append(ow)
    if with_w:
        offsets.append(n)
    if offsets[-1] != n:
        offsets.append(n)
    b = rng.standard_normal(n)
    modes = rigid_body_modes(Xf)
    info = dict(n_u=n_u, n_candidates=int(nc), n_active=int(active.sum()), n_stick=n_stick,
                n_slip=n_slip, rho=rho, nu=model.nu, order=model.order, friction=friction,
                with_w=with_w)
    return ContactModelSystem(A=A, b=b, block_offsets=offsets, near_nullspace=modes,
                              coords=Xf, info=info)
