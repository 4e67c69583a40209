"""The deformable body: displacement space, stored energy, Dirichlet data, external loads.

``ElasticBody`` owns the MFEM mesh and H1 vector space of the displacement u
(m), the batched hyperelastic assembly and the map between *true* dofs (the
unknowns: conforming dofs, which differ from the vdofs on a nonconforming,
hanging-node mesh) and the full vdof vector used by the element kernels.

``StaticProblem`` is the Newton system of a body under Dirichlet data and dead
loads (no contact): unknowns are the free true dofs.
"""

from __future__ import annotations

import mfem.ser as mfem
import numpy as np
import scipy.sparse as sp

from .assembly import BatchedHyperelasticity
from .spaces import node_coordinates, vector_space
from ..physics.materials import MaterialLaw


class ElasticBody:
    """A hyperelastic (or linear elastic) body discretised with H1 elements of ``order``."""

    def __init__(self, mesh: "mfem.Mesh", order: int, law, locking: str = "none",
                 int_order: int | None = None, material_index=None):
        """``law``: one :class:`MaterialLaw`, or a sequence of laws with ``material_index``
        (ne,) the law of each element (``law[0]`` is the reference: ``self.law``)."""
        self.mesh = mesh
        self.order = order
        self.fec, self.fes = vector_space(mesh, order)
        self.hyper = BatchedHyperelasticity(self.fes, law, locking, int_order, material_index)
        self.law = self.hyper.law
        self.laws = self.hyper.laws
        self.material_index = self.hyper.material_index
        self.P = self.hyper.P  # None on conforming meshes
        self.n_vdofs = self.fes.GetVSize()
        self.n_true = self.fes.GetTrueVSize()
        self.X = node_coordinates(self.fes)  # reference coordinates per scalar dof, (ndofs, 3)
        self._R = None

    # -- true dofs <-> vdofs ------------------------------------------------------------
    def prolong(self, ut: np.ndarray) -> np.ndarray:
        """Full vdof vector from true dofs."""
        return ut if self.P is None else self.P @ ut

    def restrict_forces(self, r: np.ndarray) -> np.ndarray:
        """Forces on vdofs -> forces on true dofs (P^T r)."""
        return r if self.P is None else self.P.T @ r

    def true_to_vdof_index(self) -> np.ndarray:
        """For each true dof, one vdof it equals (identity on conforming meshes)."""
        if self.P is None:
            return np.arange(self.n_vdofs)
        if self._R is None:
            R = self.fes.GetConformingRestriction()
            from .spaces import to_scipy
            Rs = to_scipy(R).tocsr()
            self._R = Rs.indices[Rs.indptr[:-1]]
        return self._R

    def true_coordinates(self) -> np.ndarray:
        """Reference coordinates of the true dofs, (n_true, 3) rows in dof order x, y, z interleaved."""
        Xv = self.X.reshape(-1)
        return Xv[self.true_to_vdof_index()]

    # -- boundary data ------------------------------------------------------------------
    def essential_true_dofs(self, attributes, component: int = -1) -> np.ndarray:
        """True dofs on boundary faces with the given attributes (component -1 = all three)."""
        nb = self.mesh.bdr_attributes.Max() if self.mesh.bdr_attributes.Size() else 0
        marker = mfem.intArray([1 if (a + 1) in set(attributes) else 0 for a in range(nb)])
        lst = mfem.intArray()
        self.fes.GetEssentialTrueDofs(marker, lst, component)
        return np.array(lst.ToList(), dtype=np.int64)

    def boundary_vdofs(self, attributes) -> np.ndarray:
        """Scalar dofs (node indices) on boundary faces with the given attributes."""
        attrs = set(attributes)
        out = set()
        for be in range(self.mesh.GetNBE()):
            if self.mesh.GetBdrAttribute(be) in attrs:
                vd = self.fes.GetBdrElementVDofs(be)
                nd = len(vd) // 3
                out.update(v // 3 for v in vd[:nd])
        return np.array(sorted(out), dtype=np.int64)

    def body_force(self, fn) -> np.ndarray:
        """Consistent nodal forces (N, true dofs) of a body force density fn(X) -> (3,) in N/m^3."""

        class _Coef(mfem.VectorPyCoefficient):
            def EvalValue(self, x):
                return list(fn(np.array(x)))

        coef = _Coef(3)
        lf = mfem.LinearForm(self.fes)
        lf.AddDomainIntegrator(mfem.VectorDomainLFIntegrator(coef))
        lf.Assemble()
        return self.restrict_forces(np.array(lf.GetDataArray(), copy=True))

    def project(self, fn) -> np.ndarray:
        """Interpolate a displacement field fn(X) -> (3,) (m) onto the true dofs."""

        class _Coef(mfem.VectorPyCoefficient):
            def EvalValue(self, x):
                return list(fn(np.array(x)))

        gf = mfem.GridFunction(self.fes)
        gf.ProjectCoefficient(_Coef(3))
        v = np.array(gf.GetDataArray(), copy=True)
        return v[self.true_to_vdof_index()] if self.P is not None else v

    # -- energy -------------------------------------------------------------------------
    def internal(self, ut: np.ndarray, tangent: bool = True):
        """(energy, residual, tangent) on true dofs at the true-dof displacement ``ut``."""
        u = self.prolong(ut)
        if tangent:
            E, r, K = self.hyper.residual_and_tangent(u)
            r, K = self.hyper.conforming(r, K)
            return E, r, K
        r = self.hyper.residual(u)
        return None, self.restrict_forces(r), None


class StaticProblem:
    """Newton system of a body under Dirichlet data u = g on ``fixed`` true dofs and dead loads f."""

    def __init__(self, body: ElasticBody, fixed: np.ndarray, prescribed: np.ndarray,
                 external: np.ndarray | None = None):
        """``prescribed``: true-dof vector whose entries on ``fixed`` are the Dirichlet values (m)."""
        self.body = body
        self.fixed = np.unique(fixed)
        mask = np.ones(body.n_true, dtype=bool)
        mask[self.fixed] = False
        self.free = np.flatnonzero(mask)
        self.g = np.asarray(prescribed, dtype=float)
        self.f = np.zeros(body.n_true) if external is None else np.asarray(external, dtype=float)
        self.scale = float(np.linalg.norm(self.f))

    def full(self, x: np.ndarray) -> np.ndarray:
        ut = np.empty(self.body.n_true)
        ut[self.fixed] = self.g[self.fixed]
        ut[self.free] = x
        return ut

    # the residual r(u) - f and its tangent on all true dofs: subclasses with other loads
    # (e.g. follower tractions) override these two and inherit the rest
    def _forces(self, ut):
        _, r, _ = self.body.internal(ut, tangent=False)
        return r - self.f

    def _forces_and_tangent(self, ut):
        _, r, K = self.body.internal(ut)
        return r - self.f, K

    def _linearise_reduced(self, x):
        """The base loads' (r_f, K_ff) with K_ff filled in place on a pattern made once
        (:class:`mfemcontact.solvers.condensed.ReducedMatrix`): no sparse products per iteration."""
        body = self.body
        if getattr(self, "_reduced", None) is None:
            from ..solvers.condensed import ReducedMatrix

            sel = sp.csr_matrix((np.ones(self.free.size), (self.free, np.arange(self.free.size))),
                                shape=(body.n_true, self.free.size))
            self._reduced = ReducedMatrix(body.hyper, sel if body.P is None else (body.P @ sel).tocsr())
        _, r, data = body.hyper.residual_and_tangent_data(body.prolong(self.full(x)))
        r = body.restrict_forces(r) - self.f
        if self.scale == 0.0:
            self.scale = float(np.linalg.norm(r[self.fixed]))
        return r[self.free], self._reduced.matrix_with(self._reduced.fill(data))

    def linearise(self, x):
        if type(self)._forces_and_tangent is StaticProblem._forces_and_tangent:
            return self._linearise_reduced(x)
        r, K = self._forces_and_tangent(self.full(x))
        Kff = K[self.free][:, self.free].tocsr()
        if self.scale == 0.0:  # pure Dirichlet loading: use the reaction scale as reference
            self.scale = float(np.linalg.norm(r[self.fixed]))
        return r[self.free], Kff

    def residual(self, x):
        return self._forces(self.full(x))[self.free]

    def energy(self, x) -> float:
        """Potential energy (J): stored energy minus the work of the dead loads."""
        ut = self.full(x)
        return self.body.hyper.energy(self.body.prolong(ut)) - float(self.f @ ut)

    def predictor(self, ut_prev: np.ndarray, linear_solve=None) -> np.ndarray:
        """Consistent first guess for the free dofs after the Dirichlet data changed.

        Linearises at the previous converged state ``ut_prev`` (true dofs, with
        the old Dirichlet values) and applies the increment of the prescribed
        values through the tangent: K_ff dx = -(r_f + K_fd dg).  Without it a
        large prescribed increment concentrated in the boundary layer of
        elements can invert them.  ``linear_solve`` defaults to :func:`direct_solve`.
        """
        linear_solve = linear_solve or direct_solve
        r, K = self._forces_and_tangent(ut_prev)
        dg = self.g[self.fixed] - ut_prev[self.fixed]
        rhs = r[self.free] + K[self.free][:, self.fixed] @ dg
        return ut_prev[self.free] - linear_solve(K[self.free][:, self.free].tocsr(), rhs)

    def reactions(self, x) -> np.ndarray:
        """Reaction forces (N) on the fixed true dofs."""
        return self._forces(self.full(x))[self.fixed]


def direct_solve(K: sp.spmatrix, r: np.ndarray) -> np.ndarray:
    """Sparse direct solve (MKL PARDISO through pypardiso, scipy SuperLU fallback)."""
    try:
        import pypardiso
        return pypardiso.spsolve(K.tocsr(), r)
    except ImportError:  # pragma: no cover - pypardiso is a dependency
        import scipy.sparse.linalg as spla
        return spla.spsolve(K.tocsc(), r)
