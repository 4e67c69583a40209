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

The solvers are in :mod:`.direct` (SuperLU, PARDISO, the kept factorisation) and
:mod:`.krylov` (FGMRES, the block preconditioner, the rigid-body modes); what they share
(protocol, statistics, the PARDISO handle, MFEM wrappers) in :mod:`.linear_base`.  The model
systems of the tests and the benchmark are in ``bench/model_systems.py``.
"""

from __future__ import annotations

import time
import warnings
from typing import Any

from ..errors import LinearSolverError  # noqa: F401  (re-exported: raised by every solver)
from .direct import DirectSolver, ReusedFactorSolver, ScipySolver
from .krylov import KrylovSolver
from .linear_base import _PARDISO_IMPORT_ERROR, LinearSolver, SolveStats, _pypardiso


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


def newton_linear_solve(problem=None, kind: str = "condensed", **opts):
    """``solve(K, r)`` for Newton with the linear solver ``kind`` (options ``opts`` of
    :func:`mfemcontact.solvers.linalg.make_linear_solver`).

    ``problem`` is the Newton system (its ``block_offsets``; a ContactProblem, a StaticProblem,
    or None for a bare matrix).  ``condensed`` (the default) switches a contact problem to the condensed Newton matrix
    (:meth:`ContactProblem.use_condensed`) and solves it with the kept factorisation
    (:class:`.direct.ReusedFactorSolver`); ``solve`` then expands the reduced
    solution to the full increment, so Newton sees the same step as with ``direct``; for a
    system without contact it is the kept factorisation on the matrix itself.
    ``solve.totals`` accumulates over the calls: ``linear_s`` (seconds in the solve, with the
    condensation), ``factor_s`` (of it in factorisations), ``factorisations`` and
    ``krylov_its`` (the history columns of :class:`mfemcontact.recorder.ContactRecorder`).
    """
    from .condensed import CondensedJacobian
    from .krylov import rigid_body_modes

    if kind == "condensed" and problem is not None and hasattr(problem, "use_condensed") \
            and problem.condensed is None:
        problem.use_condensed(True)
    solver = make_linear_solver("reuse" if kind == "condensed" else kind, **opts)
    offsets = getattr(problem, "block_offsets", None)
    modes = None
    if kind == "krylov" and problem is not None:
        X = problem.body.true_coordinates().reshape(-1, 3)
        modes = rigid_body_modes(X)[problem.free]

    totals = dict(linear_s=0.0, factor_s=0.0, factorisations=0, krylov_its=0)

    def solve(K, r):
        t0 = time.perf_counter()
        n_f, before = getattr(solver, "factorisations", None), solver.stats
        try:
            if isinstance(K, CondensedJacobian):
                return -K.expand(solver.solve(K.matrix, K.rhs(r)), r)
            return solver.solve(K, r, block_offsets=offsets, near_nullspace=modes)
        finally:
            totals["linear_s"] += time.perf_counter() - t0
            st = solver.stats
            if st is not before:  # (a solve that raised before its statistics keeps the last ones)
                totals["factor_s"] += float(st.setup_time)
                totals["krylov_its"] += int(st.iterations)
            totals["factorisations"] += (solver.factorisations - n_f if n_f is not None
                                         else int(st is not before and st.reuse != "factorization"))

    solve.solver = solver
    solve.totals = totals  # accumulated over the solves: seconds, factorisations, Krylov iterations
    if hasattr(solver, "set_forcing"):  # inexact Newton (solver.newton_forcing)
        solve.set_forcing = solver.set_forcing
    return solve
