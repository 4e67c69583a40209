"""Candidate contact surface, rigid plane and nodal tributary areas.

Nodal quadrature (theory.md section 3): the contact virtual work is
sum_i A^i (t_N^i dg_N^i + t_T^i . dg_T^i), with A^i the *current* tributary
area of node i.  Each candidate face contributes to each of its nodes

    A_f^i = w_i |x_xi x x_eta| (xi_i),

the weight w_i of node i in the nodal (Gauss-Lobatto) rule of the face times
the surface Jacobian of the deformed face at that node.  At p = 1 this is the
formula of theory.md section 3.2 exactly: w_i = 1/4 on the unit square and x_xi, x_eta at a
corner are the two edge vectors leaving it, so A_f^i = 1/4 |(x_next - x_i) x
(x_prev - x_i)|.  At p >= 2 MFEM's H1 nodes are Gauss-Lobatto points and w_i =
int N_i (exact, all positive), i.e. the Gauss-Lobatto weights of the face.

The kernel is face-local, batched over faces like the bulk kernel, and also
returns dA_f^i / dx_b for the exact linearisation.
"""

from __future__ import annotations

from dataclasses import dataclass

import mfem.ser as mfem
import numba as nb
import numpy as np
import scipy.sparse as sp


@nb.njit(cache=True, parallel=True)
def face_areas(x, dN, w, want_derivative, A, dA):
    """Tributary-area contributions of all faces.

    x (nf, m, 3) current face node coordinates, dN (m, m, 2) with dN[i, b, :] =
    dN_b/dxi at node i, w (m) nodal weights.  Fills A (nf, m) and, if
    ``want_derivative``, dA (nf, m, m, 3) = dA_f^i / dx_b.
    """
    nf, m = x.shape[0], x.shape[1]
    for f in nb.prange(nf):
        t1 = np.empty(3)
        t2 = np.empty(3)
        for i in range(m):
            for c in range(3):
                s1 = 0.0
                s2 = 0.0
                for b in range(m):
                    s1 += x[f, b, c] * dN[i, b, 0]
                    s2 += x[f, b, c] * dN[i, b, 1]
                t1[c] = s1
                t2[c] = s2
            n0 = t1[1] * t2[2] - t1[2] * t2[1]
            n1 = t1[2] * t2[0] - t1[0] * t2[2]
            n2 = t1[0] * t2[1] - t1[1] * t2[0]
            J = np.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
            A[f, i] = w[i] * J
            if want_derivative:
                n0 /= J
                n1 /= J
                n2 /= J
                # dJ/dx_b = dN_b/dxi (t2 x n) + dN_b/deta (n x t1)
                a0 = t2[1] * n2 - t2[2] * n1
                a1 = t2[2] * n0 - t2[0] * n2
                a2 = t2[0] * n1 - t2[1] * n0
                b0 = n1 * t1[2] - n2 * t1[1]
                b1 = n2 * t1[0] - n0 * t1[2]
                b2 = n0 * t1[1] - n1 * t1[0]
                for b in range(m):
                    d0 = dN[i, b, 0]
                    d1 = dN[i, b, 1]
                    dA[f, i, b, 0] = w[i] * (d0 * a0 + d1 * b0)
                    dA[f, i, b, 1] = w[i] * (d0 * a1 + d1 * b1)
                    dA[f, i, b, 2] = w[i] * (d0 * a2 + d1 * b2)


@dataclass(frozen=True)
class RigidPlane:
    """Flat rigid plane z = z0 above the body, outward normal n = -e_z, translating in x, y.

    ``position(t)`` gives the in-plane offset (m) of the plane at time t (s).
    """

    z0: float = 0.0
    velocity: tuple = (0.0, 0.0)  # m/s
    normal: tuple = (0.0, 0.0, -1.0)

    def gap(self, z: np.ndarray) -> np.ndarray:
        """Normal gap g_N = (x - x_R) . n = z0 - z (m)."""
        return self.z0 - z


class ContactSurface:
    """The candidate contact nodes of boundary attribute ``attribute`` and their faces.

    Node indices are scalar dofs of the H1 space (vdof = 3 * node + component,
    ordering byVDIM).  On a nonconforming mesh, pass the conforming prolongation
    ``P`` (vdofs x true dofs) and ``R`` (a vdof for every true dof): hanging
    nodes of the surface then carry no contact unknown; their tributary areas are
    lumped onto their master nodes with the interpolation weights of P (exact for
    the face integral of the conforming basis functions with the nodal rule).
    """

    def __init__(self, fes: "mfem.FiniteElementSpace", X: np.ndarray, attribute: int,
                 P: sp.csr_matrix | None = None, R: np.ndarray | None = None):
        mesh = fes.GetMesh()
        faces = [be for be in range(mesh.GetNBE()) if mesh.GetBdrAttribute(be) == attribute]
        if not faces:
            raise ValueError(f"no boundary faces with attribute {attribute}")
        fe = fes.GetBE(faces[0])
        m = fe.GetDof()
        dofs = np.empty((len(faces), m), dtype=np.int64)
        for k, be in enumerate(faces):
            vd = fes.GetBdrElementVDofs(be)
            dofs[k] = np.asarray(vd[:m]) // 3 if fes.GetOrdering() == mfem.Ordering.byVDIM else vd[:m]
        nodes_ir = fe.GetNodes()
        dN = np.empty((m, m, 2))
        ds = mfem.DenseMatrix(m, 2)
        for i in range(m):
            fe.CalcDShape(nodes_ir.IntPoint(i), ds)
            dN[i] = ds.GetDataArray()
        # nodal weights w_i = int N_i over the reference face (exact Gauss rule)
        ir = mfem.IntRules.Get(fe.GetGeomType(), 2 * fe.GetOrder() + 2)
        shape = mfem.Vector(m)
        w = np.zeros(m)
        for q in range(ir.GetNPoints()):
            ip = ir.IntPoint(q)
            fe.CalcShape(ip, shape)
            w += ip.weight * shape.GetDataArray()
        if (w <= 0).any():
            raise ValueError("non-positive nodal weights: the face basis is not Gauss-Lobatto nodal")
        all_nodes, local = np.unique(dofs, return_inverse=True)
        self.face_nodes = local.reshape(dofs.shape)  # (nf, m) indices into all_nodes
        self.n_all = all_nodes.size
        lump = None
        if P is not None:
            rows = P[3 * all_nodes]
            # a node is its own master when its row of P is one 1 in the column of the true dof
            # whose representative vdof (R) is the node itself; a row with one 1 elsewhere is a
            # copy (at p >= 2 a fine vertex in the middle of a coarse edge equals the coarse
            # edge's midpoint dof): two such nodes would give two identical contact rows
            single = np.diff(rows.indptr) == 1
            first = rows.indptr[:-1].clip(max=max(rows.nnz - 1, 0))
            own = single & (np.abs(rows.data[first] - 1.0) <= 1e-12) & (R[rows.indices[first]] // 3 == all_nodes)
            hanging = ~own
            primary = all_nodes[~hanging]
            index = -np.ones(int(all_nodes.max()) + 1, dtype=np.int64)
            index[primary] = np.arange(primary.size)
            li, lj, lw = list(np.arange(primary.size)), list(np.flatnonzero(~hanging)), [1.0] * primary.size
            for k in np.flatnonzero(hanging):
                r = rows.getrow(k)
                for t, wgt in zip(r.indices, r.data):
                    master = R[t] // 3
                    if master > index.size - 1 or index[master] < 0:
                        raise NotImplementedError("a hanging node of the contact surface has a master "
                                                  "node off the surface")
                    li.append(index[master])
                    lj.append(k)
                    lw.append(wgt)
            lump = sp.csr_matrix((lw, (li, lj)), shape=(primary.size, self.n_all))
            self.nodes = primary
        else:
            self.nodes = all_nodes
        self.all_nodes = all_nodes  # scalar dofs of every surface node, hanging ones included
        self.primary = np.flatnonzero(~hanging) if P is not None else np.arange(self.n_all)
        self.lump = lump  # (n, n_all) or None
        self.face_dofs = dofs
        self.dN = dN
        self.weights = w
        self.X = np.ascontiguousarray(X[self.nodes])  # reference coordinates of the contact nodes
        self.n = self.nodes.size
        self.vdofs = 3 * self.nodes[:, None] + np.arange(3)[None, :]  # (n, 3)
        # sparsity of the area derivative: node i (row) x (face node b, component)
        nf = dofs.shape[0]
        self._rows = np.broadcast_to(self.face_nodes[:, :, None, None], (nf, m, m, 3)).ravel()
        self._cols = (3 * dofs[:, None, :, None] + np.arange(3)[None, None, None, :])
        self._cols = np.broadcast_to(self._cols, (nf, m, m, 3)).ravel()

    def _face_areas(self, x_nodes_full: np.ndarray, derivative: bool):
        """(A (n,) m^2, dA_f^i/dx_b of every face (nf, m, m, 3) or None)."""
        xf = np.ascontiguousarray(x_nodes_full[self.face_dofs])
        nf, m = self.face_dofs.shape
        Af = np.empty((nf, m))
        dAf = np.empty((nf, m, m, 3) if derivative else (1, 1, 1, 1))
        face_areas(xf, self.dN, self.weights, derivative, Af, dAf)
        A = np.bincount(self.face_nodes.ravel(), weights=Af.ravel(), minlength=self.n_all)
        if self.lump is not None:
            A = self.lump @ A
        return A, (dAf if derivative else None)

    def areas_and_face_derivatives(self, x_nodes_full: np.ndarray):
        """(A (n,) m^2, dA_f^i/dx_b of every face (nf, m, m, 3)): the raw face-local derivative,
        before the sum over faces and the lumping of hanging nodes (no sparse matrix)."""
        return self._face_areas(x_nodes_full, True)

    def areas(self, x_nodes_full: np.ndarray, derivative: bool = False):
        """Tributary areas A^i (m^2) of the contact nodes at current coordinates.

        ``x_nodes_full``: current coordinates of all scalar dofs, (ndofs, 3).
        With ``derivative`` also returns dA/du as a sparse (n, n_vdofs) matrix.
        """
        A, dAf = self._face_areas(x_nodes_full, derivative)
        if not derivative:
            return A
        n_vdofs = x_nodes_full.shape[0] * 3
        D = sp.csr_matrix((dAf.ravel(), (self._rows, self._cols)), shape=(self.n_all, n_vdofs))
        if self.lump is not None:
            D = (self.lump @ D).tocsr()
        return A, D
