"""Direct solvers of the Newton system (theory.md section 5.2).

SuperLU (:class:`ScipySolver`), MKL PARDISO on the full block system
(:class:`DirectSolver`), and one PARDISO factorisation kept over Newton iterations and
load steps as the preconditioner of MFEM's FGMRES (:class:`PardisoFactor`,
:class:`ReusedFactorSolver`, the solver of the condensed system).
"""

from __future__ import annotations

import math
import time
import warnings

import numpy as np
import scipy.sparse.linalg as spla

from ..errors import LinearSolverError
from .linear_base import (_PARDISO_IMPORT_ERROR, SolveStats, _as_csr, _check_b, _get_mfem, _make_py_solver,
                          _mfem_sparse, _new_pardiso_handle, _pypardiso, _relres, _vec_view)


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

    def __del__(self):  # pragma: no cover - best effort: MKL frees the factors only on phase -1
        self.release()

    def release(self) -> None:
        if getattr(self, "a", None) is not None:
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
    - when it did not converge in ``try_iterations`` (default 1.25 x ``refresh_iterations``:
      a try that needs more would be followed by a refresh anyway; refactorise and solve
      again, to ``max_iterations``, default 2.5 x ``refresh_iterations``).  With ``backoff``
      (default) the next solves then factorise before they solve, without a try on the kept
      factors: 1 solve after the first failure, doubling with every failure in a row up to
      ``max_backoff``, none again after a try that converged.  In the shear, where the
      stick/slip states change the matrix at every Newton iteration, a try on factors one
      iteration old fails more often than not; without the backoff every such iteration paid
      that failed try and a factorisation (``bench/factor_reuse.py --shear``).

    A new pattern starts afresh (new analysis).  ``precision="single"`` (default)
    factorises in float32: half the memory and factorisation time; if FGMRES does not
    converge even with fresh single-precision factors (an ill-conditioned matrix, e.g.
    nu -> 0.5), the solver switches to double precision for good and solves again.  The
    analysis is kept as long as the pattern: if fresh factors on a kept analysis still do
    not converge, a new analysis from the current values is tried before the solve fails
    (PARDISO's scaling and matching come from the values of the analysis; ``reanalyses``
    counts them).  ``rtol``: relative tolerance of the true residual.
    """

    kind = "reuse"

    def __init__(self, rtol: float = 1e-10, refresh_iterations: int = 20, max_iterations: int | None = None,
                 precision: str = "single", kdim: int = 50, threads: int | None = None, backoff: bool = True,
                 max_backoff: int = 8, try_iterations: int | None = None, **_ignored):
        self.rtol = float(rtol)
        self.refresh_iterations = int(refresh_iterations)
        # default: 2.5 x the refresh threshold (docs/linear_solvers.md)
        self.max_iterations = int(max_iterations) if max_iterations else int(2.5 * self.refresh_iterations)
        self.try_iterations = min(int(try_iterations) if try_iterations else
                                  int(math.ceil(1.25 * self.refresh_iterations)), self.max_iterations)
        self.precision = precision
        self.kdim = int(kdim)
        self.threads = threads
        self._factor = None
        self._pattern = None
        self._refresh = False
        self.backoff = bool(backoff)
        self.max_backoff = int(max_backoff)
        self._skip = 0  # solves left that factorise first (after a failed try on kept factors)
        self._skip_next = 1  # the skip after the next failure (doubles per failure in a row)
        self.factorisations = 0
        self.failed_tries = 0  # tries on kept factors that did not converge in try_iterations
        self.reanalyses = 0  # new analyses after fresh factors on a kept analysis did not converge
        self.forcing = None  # inexact Newton: this solve's relative tolerance (set_forcing), once
        self.stats = SolveStats(kind=self.kind, backend="pardiso+fgmres")

    def set_forcing(self, eta: float) -> None:
        """The next solve only to the relative residual max(eta, rtol) (inexact Newton)."""
        self.forcing = float(eta)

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

    def _fgmres(self, A, b, maxiter, rtol):
        mfem = _get_mfem()
        n = A.shape[0]
        M = _mfem_sparse(A)
        f = self._factor
        prec = _make_py_solver(n, f.solve, "KeptLU")
        solver = mfem.FGMRESSolver()
        solver.SetOperator(M)
        solver.SetPreconditioner(prec)
        solver.SetRelTol(rtol)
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
        fresh_analysis = not self._factor.analysed  # the analysis is made from this matrix's values
        t_setup = 0.0
        refactored = False
        if not self._factor.analysed or self._refresh or self._skip > 0:
            t_setup += self._factorise(A)
            refactored = True
            self._refresh = False
            self._skip = max(self._skip - 1, 0)
        rtol = self.rtol if self.forcing is None else max(self.rtol, self.forcing)
        self.forcing = None
        x, its, conv = self._fgmres(A, b, self.max_iterations if refactored else self.try_iterations, rtol)
        total_its = its
        if not refactored:  # a try on kept factors
            if conv:
                self._skip_next = 1
            else:
                self.failed_tries += 1
                if self.backoff:
                    self._skip = self._skip_next
                    self._skip_next = min(2 * self._skip_next, self.max_backoff)
        for fallback in ("refactorise", "double precision", "reanalyse"):
            if conv:
                break
            if fallback == "refactorise" and refactored:
                continue
            if fallback == "double precision":
                if self.precision != "single":
                    continue
                self.precision = "double"  # fresh float32 factors were not enough: for good
                self._new_factor(A)
                fresh_analysis = True
            if fallback == "reanalyse":
                if fresh_analysis:
                    break
                # PARDISO makes its scaling and matching (iparm 11, 13) in the analysis, from the
                # values of that time; a refactorisation keeps them.  Before giving up: a new
                # analysis from these values (the hard case at a_H/74 failed three fresh
                # factorisations at d = 1.108 mm; a new process solved the same step at once)
                self._new_factor(A)
                fresh_analysis = True
                self.reanalyses += 1
            t_setup += self._factorise(A)
            refactored = True
            x, its, conv = self._fgmres(A, b, self.max_iterations, rtol)
            total_its += its
        t_solve = time.perf_counter() - t0 - t_setup
        res = _relres(A, x, b)
        # the quality of the kept factors: the iterations this solve's contraction rate would
        # need for the full tolerance rtol (= its when the solve was asked for rtol)
        equivalent = its if rtol <= self.rtol or its == 0 else \
            its * math.log(self.rtol) / math.log(max(min(res, rtol), 1e-300))
        if conv and equivalent > self.refresh_iterations and not refactored:
            self._refresh = True
        self.stats = SolveStats(
            kind=self.kind, backend="pardiso+fgmres", n=A.shape[0], nnz=A.nnz,
            wall_time=time.perf_counter() - t0, setup_time=t_setup, solve_time=t_solve,
            iterations=total_its, converged=conv, residual=res,
            reuse="factorization" if not refactored else ("symbolic" if same else "none"),
            memory_mb=self._factor.memory_mb,
            extra={"refactorised": refactored, "factorisations": self.factorisations, "rtol": rtol,
                   "failed_tries": self.failed_tries, "reanalyses": self.reanalyses,
                   "perturbed_pivots": self._factor.perturbed_pivots, "precision": self.precision})
        if not conv or not np.all(np.isfinite(x)):
            raise LinearSolverError(f"FGMRES with a fresh factorisation did not converge in {its} "
                                    f"iterations (relative residual {res:.2e})")
        return x
