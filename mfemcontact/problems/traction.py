"""Surface loads: a uniform tangential traction on a boundary patch (dead or follower).

A traction of magnitude q (Pa) in the direction d (unit, tangent to the
reference surface; default e_x) acts on the boundary faces with attribute
``attribute`` (3: the loaded disc of the half-space cylinder).  Two versions:

``dead``
    nominal traction per *reference* area, fixed direction: f_a = int N_a q d dA.
    A linear form, assembled by MFEM (``VectorBoundaryLFIntegrator`` with a
    ``VectorConstantCoefficient``); no load stiffness; conservative (potential
    -f.u), so the energy line search of :mod:`mfemcontact.solvers.newton` applies.

``follower``
    traction of magnitude q per *current* area, directed along the current
    surface: t = q P_t d / |P_t d| with P_t = I - n n^T and n the current unit
    normal (``direction="tangent"``, the default), or along the fixed d
    (``direction="fixed"``, only the area follows).  With the face
    parametrisation x(xi, eta) = sum_a N_a (X_a + u_a) and the area vector
    a = x_xi x x_eta (da n = a dxi deta):

        tangent:  g(a) = q (|a|^2 d - c a) / sqrt(h),  c = d.a,  h = |a|^2 - c^2
        fixed:    g(a) = q |a| d
        f_a = int_face N_a g(a) dxi deta

    (|g| = q |a|, and g(-a) = g(a): the face orientation does not matter).  The
    load stiffness is exact:

        dg/da (tangent) = q h^(-1/2) [2 d (x) a - a (x) d - c I - m (x) (a - c d) / h],  m = |a|^2 d - c a
        dg/da (fixed)   = q d (x) a / |a|
        da/du_b = N_b,eta [x_xi]_x - N_b,xi [x_eta]_x      ([v]_x w = v x w)
        df_a/du_b = int N_a dg/da da/du_b dxi deta

    It is not symmetric (a follower load has no potential in general).

Everything is vectorised over the faces (numpy); forces and stiffness are on
the true dofs of the body's space (P^T f, P^T K P on nonconforming meshes).
Units: q in Pa, forces in N, stiffness in N/m.
"""

from __future__ import annotations

import mfem.ser as mfem
import numpy as np
import scipy.sparse as sp

KINDS = ("dead", "follower")
DIRECTIONS = ("tangent", "fixed")


def _cross_matrix(v: np.ndarray) -> np.ndarray:
    """[v]_x with [v]_x w = v x w, for v of shape (..., 3): shape (..., 3, 3)."""
    out = np.zeros(v.shape + (3,))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def follower_density(a: np.ndarray, q: float, d: np.ndarray, direction: str = "tangent",
                     jacobian: bool = False):
    """g(a) (force per unit parameter area, shape (..., 3)) and optionally dg/da (..., 3, 3)."""
    d = np.asarray(d, dtype=float)
    if direction == "fixed":
        A = np.linalg.norm(a, axis=-1)
        g = q * A[..., None] * d
        if not jacobian:
            return g
        return g, q * d[:, None] * (a / A[..., None])[..., None, :]
    if direction != "tangent":
        raise ValueError(f"direction = {direction!r}: allowed {DIRECTIONS}")
    A2 = np.einsum("...i,...i->...", a, a)
    c = a @ d
    h = A2 - c * c
    sh = np.sqrt(h)
    m = A2[..., None] * d - c[..., None] * a
    g = q * m / sh[..., None]
    if not jacobian:
        return g
    eye = np.eye(3)
    dm = (2.0 * d[:, None] * a[..., None, :] - a[..., :, None] * d[None, :]
          - c[..., None, None] * eye)
    w = a - c[..., None] * d
    G = q / sh[..., None, None] * (dm - m[..., :, None] * w[..., None, :] / h[..., None, None])
    return g, G


class SurfaceTraction:
    """Uniform tangential traction q d on the boundary faces with attribute ``attribute``.

    ``kind`` "dead" or "follower" (see the module docstring); ``direction`` (follower
    only) "tangent" or "fixed".  Call :meth:`force` / :meth:`force_and_stiffness`
    with the true-dof displacement and the magnitude q (Pa).
    """

    def __init__(self, body, attribute: int = 3, d=(1.0, 0.0, 0.0), kind: str = "follower",
                 direction: str = "tangent", int_order: int | None = None):
        if kind not in KINDS:
            raise ValueError(f"kind = {kind!r}: allowed {KINDS}")
        if direction not in DIRECTIONS:
            raise ValueError(f"direction = {direction!r}: allowed {DIRECTIONS}")
        self.body, self.attribute, self.kind, self.direction = body, int(attribute), kind, direction
        self.d = np.asarray(d, dtype=float) / np.linalg.norm(d)
        fes, mesh = body.fes, body.mesh
        faces = [i for i in range(mesh.GetNBE()) if mesh.GetBdrAttribute(i) == self.attribute]
        if not faces:
            raise ValueError(f"no boundary faces with attribute {attribute}")
        self.faces = np.array(faces, dtype=np.int64)
        fe = fes.GetBE(faces[0])
        self.nd = fe.GetDof()
        order = fe.GetOrder()
        self.int_order = 2 * order + 3 if int_order is None else int(int_order)
        ir = mfem.IntRules.Get(fe.GetGeomType(), self.int_order)
        nq = ir.GetNPoints()
        self.w = np.array([ir.IntPoint(k).weight for k in range(nq)])
        self.N = np.empty((nq, self.nd))
        self.dN = np.empty((nq, self.nd, 2))
        s, ds = mfem.Vector(self.nd), mfem.DenseMatrix(self.nd, 2)
        for k in range(nq):
            fe.CalcShape(ir.IntPoint(k), s)
            fe.CalcDShape(ir.IntPoint(k), ds)
            self.N[k] = s.GetDataArray()
            self.dN[k] = ds.GetDataArray()
        vd = np.array([fes.GetBdrElementVDofs(int(i)) for i in faces], dtype=np.int64)
        if (vd < 0).any():
            raise RuntimeError("orientation-flipped boundary vdofs are not supported")
        # vdofs component-major: vd[e, c * nd + a]; -> (ne, nd, 3)
        self.vdofs = vd.reshape(len(faces), 3, self.nd).transpose(0, 2, 1).copy()
        self.Xe = body.X.reshape(-1)[self.vdofs]  # reference face node coordinates (ne, nd, 3)
        self._dead_unit = None
        ne, m = len(faces), 3 * self.nd
        flat = self.vdofs.reshape(ne, m)
        self._rows = np.repeat(flat, m, axis=1).ravel()
        self._cols = np.tile(flat, (1, m)).ravel()

    # -- geometry ---------------------------------------------------------------------
    def _tangents(self, ut):
        u = self.body.prolong(np.asarray(ut, dtype=float))
        xe = self.Xe + u[self.vdofs]
        xxi = np.einsum("qa,eai->eqi", self.dN[:, :, 0], xe)
        xeta = np.einsum("qa,eai->eqi", self.dN[:, :, 1], xe)
        return xxi, xeta

    def reference_area(self) -> float:
        """Area (m^2) of the loaded faces in the reference configuration."""
        xxi, xeta = self._tangents(np.zeros(self.body.n_true))
        return float(np.einsum("q,eq->", self.w, np.linalg.norm(np.cross(xxi, xeta), axis=-1)))

    def current_area(self, ut) -> float:
        """Area (m^2) of the loaded faces in the current configuration."""
        xxi, xeta = self._tangents(ut)
        return float(np.einsum("q,eq->", self.w, np.linalg.norm(np.cross(xxi, xeta), axis=-1)))

    # -- loads --------------------------------------------------------------------------
    def dead_force_unit(self) -> np.ndarray:
        """MFEM linear form int N d dA (q = 1 Pa) on true dofs (N/Pa)."""
        if self._dead_unit is None:
            body = self.body
            nb = body.mesh.bdr_attributes.Max()
            marker = mfem.intArray([1 if a + 1 == self.attribute else 0 for a in range(nb)])
            coef = mfem.VectorConstantCoefficient(mfem.Vector(list(self.d)))
            lf = mfem.LinearForm(body.fes)
            integ = mfem.VectorBoundaryLFIntegrator(coef)
            lf.AddBoundaryIntegrator(integ, marker)
            lf.Assemble()
            self._keep = (coef, integ, marker)
            self._dead_unit = body.restrict_forces(np.array(lf.GetDataArray(), copy=True))
        return self._dead_unit

    def _assemble_vector(self, fe_local):
        f = np.zeros(self.body.n_vdofs)
        np.add.at(f, self.vdofs.ravel(), fe_local.ravel())
        return self.body.restrict_forces(f)

    def force(self, ut, q: float) -> np.ndarray:
        """External nodal forces (N) on true dofs at displacement ``ut``."""
        if self.kind == "dead":
            return q * self.dead_force_unit()
        xxi, xeta = self._tangents(ut)
        g = follower_density(np.cross(xxi, xeta), q, self.d, self.direction)
        fe = np.einsum("q,qa,eqi->eai", self.w, self.N, g)
        return self._assemble_vector(fe)

    def force_and_stiffness(self, ut, q: float):
        """(f, df/du) on true dofs: forces (N) and load stiffness (N/m, CSR, zero if dead)."""
        n = self.body.n_true
        if self.kind == "dead":
            return q * self.dead_force_unit(), sp.csr_matrix((n, n))
        xxi, xeta = self._tangents(ut)
        g, G = follower_density(np.cross(xxi, xeta), q, self.d, self.direction, jacobian=True)
        fe = np.einsum("q,qa,eqi->eai", self.w, self.N, g)
        # da/du_b = N_b,eta [x_xi]_x - N_b,xi [x_eta]_x : (e, q, b, 3, 3)
        Cxi, Ceta = _cross_matrix(xxi), _cross_matrix(xeta)
        GCxi = np.einsum("eqij,eqjk->eqik", G, Cxi)
        GCeta = np.einsum("eqij,eqjk->eqik", G, Ceta)
        wN = self.w[:, None] * self.N  # (q, a)
        Ke = (np.einsum("qa,qb,eqik->eaibk", wN, self.dN[:, :, 1], GCxi)
              - np.einsum("qa,qb,eqik->eaibk", wN, self.dN[:, :, 0], GCeta))
        ne, m = len(self.faces), 3 * self.nd
        Kv = sp.csr_matrix((Ke.reshape(ne, m * m).ravel(), (self._rows, self._cols)),
                           shape=(self.body.n_vdofs, self.body.n_vdofs))
        f = self._assemble_vector(fe)
        if self.body.P is not None:
            P = self.body.P
            Kv = (P.T @ Kv @ P).tocsr()
        return f, Kv
