"""The thin layer over MFEM: spaces, quadrature data, prolongation, matrix conversion.

All calls into ``mfem.ser`` that the numerical kernels need live here, so that a
parallel MFEM build could be swapped in at one place.  Vector spaces use
``Ordering.byVDIM`` (the three displacement components of a node are adjacent).
Element vectors follow MFEM's convention: component-major, ``v[c * nd + a]``
for component c of element dof a.
"""

from __future__ import annotations

from dataclasses import dataclass

import mfem.ser as mfem
import numpy as np
import scipy.sparse as sp


def vector_space(mesh: "mfem.Mesh", order: int, vdim: int = 3):
    """H1 vector space of ``order`` on ``mesh``; returns (fec, fes) (keep both alive)."""
    fec = mfem.H1_FECollection(order, mesh.Dimension())
    fes = mfem.FiniteElementSpace(mesh, fec, vdim, mfem.Ordering.byVDIM)
    return fec, fes


def integration_rule(fes: "mfem.FiniteElementSpace", int_order: int | None = None):
    """Gauss rule on the element geometry, exact to ``int_order`` (default 2p + 1)."""
    fe = fes.GetFE(0)
    if int_order is None:
        int_order = 2 * fe.GetOrder() + 1
    return mfem.IntRules.Get(fe.GetGeomType(), int_order)


def reference_gradients(fe: "mfem.FiniteElement", ir) -> np.ndarray:
    """dN_a/dxi at the points of ``ir``: array (nq, nd, dim)."""
    nd, dim = fe.GetDof(), fe.GetDim()
    out = np.empty((ir.GetNPoints(), nd, dim))
    ds = mfem.DenseMatrix(nd, dim)
    for q in range(ir.GetNPoints()):
        fe.CalcDShape(ir.IntPoint(q), ds)
        out[q] = ds.GetDataArray()
    return out


def reference_shapes(fe: "mfem.FiniteElement", ir) -> np.ndarray:
    """N_a at the points of ``ir``: array (nq, nd)."""
    nd = fe.GetDof()
    out = np.empty((ir.GetNPoints(), nd))
    s = mfem.Vector(nd)
    for q in range(ir.GetNPoints()):
        fe.CalcShape(ir.IntPoint(q), s)
        out[q] = s.GetDataArray()
    return out


def jacobians(mesh: "mfem.Mesh", ir) -> np.ndarray:
    """dx/dxi of every element at every point of ``ir``: array (ne, nq, 3, 3).

    Uses MFEM's ``GeometricFactors`` (one call for the whole mesh).
    """
    gf = mesh.GetGeometricFactors(ir, mfem.GeometricFactors.JACOBIANS)
    ne, nq, dim = mesh.GetNE(), ir.GetNPoints(), mesh.Dimension()
    J = gf.J.GetDataArray().reshape(ne, dim, dim, nq)  # MFEM layout (nq, dim, dim, ne), column-major
    return np.ascontiguousarray(J.transpose(0, 3, 2, 1))


def centre_rule(geom: int):
    """One-point rule at the element centre (used by F-bar)."""
    return mfem.IntRules.Get(geom, 1)


def _table_arrays(table: "mfem.Table") -> tuple[np.ndarray, np.ndarray]:
    """Copies of an ``mfem.Table``'s CSR arrays (I, J) (PyMFEM hands out raw pointers only)."""
    import ctypes

    n, nnz = table.Size(), table.Size_of_connections()
    I = np.ctypeslib.as_array((ctypes.c_int * (n + 1)).from_address(int(table.GetI()))).astype(np.int64)
    J = np.ctypeslib.as_array((ctypes.c_int * max(nnz, 1)).from_address(int(table.GetJ())))[:nnz].astype(np.int64)
    return I, J


def element_vdofs(fes: "mfem.FiniteElementSpace") -> np.ndarray:
    """Vector dofs of every element, component-major: int array (ne, vdim * nd).

    From the element-to-dof table at once (a Python call per element took 0.2 ms, 30 s at
    150k elements); checked against ``GetElementVDofs`` on the first and the last element."""
    ne, vdim = fes.GetNE(), fes.GetVDim()
    I, J = _table_arrays(fes.GetElementToDofTable())
    nd = int(I[1] - I[0]) if ne else 0
    if ne == 0 or not np.all(np.diff(I) == nd) or (J < 0).any():
        out = np.array([list(fes.GetElementVDofs(e)) for e in range(ne)], dtype=np.int64)
    else:
        dofs = J.reshape(ne, nd)
        comp = np.arange(vdim)
        if fes.GetOrdering() == mfem.Ordering.byVDIM:
            out = (vdim * dofs[:, None, :] + comp[None, :, None]).reshape(ne, vdim * nd)
        else:
            out = (dofs[:, None, :] + fes.GetNDofs() * comp[None, :, None]).reshape(ne, vdim * nd)
        for e in (0, ne - 1):
            if not np.array_equal(out[e], np.asarray(list(fes.GetElementVDofs(e)))):
                raise RuntimeError("the element-to-dof table and GetElementVDofs disagree")
    if (out < 0).any():  # MFEM encodes orientation flips as -1 - dof (not for H1 vertices/edges of hexes)
        raise RuntimeError("negative (orientation-flipped) vdofs are not supported")
    return out


def to_scipy(A: "mfem.SparseMatrix") -> sp.csr_matrix:
    """Copy an ``mfem.SparseMatrix`` into a scipy CSR matrix."""
    A.Finalize() if not A.Finalized() else None
    h, w = A.Height(), A.Width()
    indptr = np.array(A.GetIArray(), dtype=np.int64, copy=True)
    indices = np.array(A.GetJArray(), dtype=np.int64, copy=True)
    data = np.array(A.GetDataArray(), dtype=float, copy=True)
    return sp.csr_matrix((data, indices, indptr), shape=(h, w))


def conforming_prolongation(fes: "mfem.FiniteElementSpace") -> sp.csr_matrix | None:
    """P mapping true (conforming) dofs to all vdofs on a nonconforming mesh, None otherwise."""
    P = fes.GetConformingProlongation()
    if P is None:
        return None
    return to_scipy(P)


def vertex_coordinates(mesh: "mfem.Mesh") -> np.ndarray:
    """Mesh vertex coordinates, array (nv, 3), m."""
    return np.array(mesh.GetVertexArray(), dtype=float)


def node_coordinates(fes: "mfem.FiniteElementSpace") -> np.ndarray:
    """Reference coordinates X of every scalar dof of the (vector, byVDIM) space: (ndofs, 3), m.

    Exact for the geometry of the mesh: the mesh's nodes (curved meshes) or, without them, its
    vertices as an order-1 field, projected into the space by ``GridFunction.ProjectGridFunction``
    (element-wise interpolation in C++; an identity coefficient evaluated in Python per node
    took 4 s for 30k nodes).
    """
    mesh = fes.GetMesh()
    gf = mfem.GridFunction(fes)
    nodes = mesh.GetNodes()
    keep = ()
    if nodes is None:  # order-1 geometry: the vertices are the dofs of the order-1 space
        fec1 = mfem.H1_FECollection(1, mesh.Dimension())
        fes1 = mfem.FiniteElementSpace(mesh, fec1, mesh.SpaceDimension(), mfem.Ordering.byVDIM)
        nodes = mfem.GridFunction(fes1)
        nodes.Assign(np.ascontiguousarray(vertex_coordinates(mesh).ravel()))
        keep = (fec1, fes1)
    gf.ProjectGridFunction(nodes)
    del keep
    return np.array(gf.GetDataArray(), copy=True).reshape(-1, fes.GetVDim())


@dataclass
class QuadratureData:
    """Everything the batched kernels need about the reference configuration.

    dNdxi (nq, nd, 3), weights (nq), Jinv = dxi/dX (ne, nq, 3, 3), detJ (ne, nq),
    and the same at the element centre for F-bar: dNdxi_c (nd, 3), Jinv_c (ne, 3, 3).
    """

    dNdxi: np.ndarray
    weights: np.ndarray
    Jinv: np.ndarray
    detJ: np.ndarray
    dNdxi_c: np.ndarray
    Jinv_c: np.ndarray
    vdofs: np.ndarray

    @property
    def n_elements(self) -> int:
        return self.Jinv.shape[0]


def quadrature_data(fes: "mfem.FiniteElementSpace", int_order: int | None = None) -> QuadratureData:
    """Reference-configuration quadrature data of all elements of ``fes`` (one element type)."""
    mesh = fes.GetMesh()
    fe = fes.GetFE(0)
    geom = fe.GetGeomType()
    for e in range(1, fes.GetNE()):
        if fes.GetFE(e).GetGeomType() != geom:
            raise NotImplementedError("batched assembly needs a single element geometry")
        break
    ir = integration_rule(fes, int_order)
    J = jacobians(mesh, ir)
    irc = centre_rule(geom)
    Jc = jacobians(mesh, irc)[:, 0]
    weights = np.array([ir.IntPoint(q).weight for q in range(ir.GetNPoints())])
    return QuadratureData(
        dNdxi=reference_gradients(fe, ir),
        weights=weights,
        Jinv=np.linalg.inv(J),
        detJ=np.linalg.det(J),
        dNdxi_c=reference_gradients(fe, irc)[0],
        Jinv_c=np.linalg.inv(Jc),
        vdofs=element_vdofs(fes),
    )
