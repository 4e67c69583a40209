"""MFEM FGMRES on the block Newton system with the augmented-Lagrangian block preconditioner.

The preconditioner (theory.md section 5.2): pyamg smoothed aggregation with the rigid-body
modes (:func:`rigid_body_modes`) or a kept Cholesky factor for the displacement block, and
a sparse LU of an approximate Schur complement for the multiplier block.
"""

from __future__ import annotations

import time
import warnings
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..errors import LinearSolverError
from .linear_base import (SolveStats, _as_csr, _check_b, _get_mfem, _make_py_solver, _mfem_sparse,
                          _new_pardiso_handle, _pypardiso, _relres, _vec_view)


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
