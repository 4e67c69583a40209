"""Contact-area bookkeeping of theory.md section 6: mechanism split and contact sizes.

Pure functions of node sets and nodal tributary areas (no MFEM):

- :func:`mechanism_split`: with S_0 the nodes in contact at d = 0 (areas
  A^i_0) and S_d those in contact now (areas A^i),
  lifting = -a_0(S_0 \\ S_d)/A_0, laying = a(S_d \\ S_0)/A_0, dilation and
  compression = (a - a_0)/A_0 over the nodes in both with A^i > A^i_0 and
  A^i < A^i_0, total = (A - A_0)/A_0.  The four shares add up to the total
  exactly (it is a partition of A - A_0).
- :func:`surface_adjacency`: which contact nodes share a surface face (hanging
  nodes are replaced by their master nodes).
- :func:`enclosed_separations`: the separated nodes enclosed by the contact (spots inside
  the contact line), whose areas make the contact area the area within the contact line.
- :func:`candidate_edge`: the nodes at the edge of the candidate surface (outside any contact).
- :func:`contact_centre`: the in-plane centre of the contact (on the symmetry plane of a half
  model), the origin of the r/R the diagnostics report.
- :func:`contact_sizes`: extents along and across the shear direction of the
  main connected contact region (separated spots excluded); the rim is placed
  at the midpoint of every edge between a contact node and a separated one.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

MECHANISMS = ("lift", "lay", "dil", "comp", "total")


def mechanism_split(in0: np.ndarray, A0: np.ndarray, in_d: np.ndarray, A: np.ndarray) -> dict:
    """Lifting, laying, dilation, compression and total area change as fractions of A_0.

    ``in0``, ``in_d``: bool (n,) contact at d = 0 / now; ``A0``, ``A``: nodal
    tributary areas (m^2) at d = 0 / now.  The area of the full body cancels
    in the ratios, so a half model may pass its own areas.
    """
    in0 = np.asarray(in0, bool)
    in_d = np.asarray(in_d, bool)
    A0 = np.asarray(A0, float)
    A = np.asarray(A, float)
    total0 = float(A0[in0].sum())
    if total0 <= 0.0:
        raise ValueError("no contact at d = 0: the mechanism split needs A_0 > 0")
    lifted = in0 & ~in_d
    laid = in_d & ~in0
    both = in0 & in_d
    dil = both & (A > A0)
    comp = both & (A < A0)
    return dict(
        lift=-float(A0[lifted].sum()) / total0,
        lay=float(A[laid].sum()) / total0,
        dil=float((A[dil] - A0[dil]).sum()) / total0,
        comp=float((A[comp] - A0[comp]).sum()) / total0,
        total=(float(A[in_d].sum()) - total0) / total0,
    )


def surface_adjacency(face_nodes: np.ndarray, lump: sp.spmatrix | None, n: int) -> sp.csr_matrix:
    """Symmetric node graph (n, n) of the contact nodes.

    ``face_nodes`` (nf, m): face-local indices into the surface's node list
    (before lumping).  Bilinear faces (m = 4, vertices counter-clockwise in
    MFEM's order): i ~ j when they share a face edge; higher order: all nodes
    of a face are neighbours.  With ``lump`` (n, n_all) the hanging nodes are
    replaced by their masters.
    """
    f = np.asarray(face_nodes)
    if f.shape[1] == 4:
        a = f.ravel()
        b = np.roll(f, -1, axis=1).ravel()
    else:
        m = f.shape[1]
        a = np.repeat(f, m, axis=1).ravel()
        b = np.tile(f, (1, m)).ravel()
    if lump is None:
        G = sp.csr_matrix((np.ones(a.size), (a, b)), shape=(n, n))
    else:
        L = sp.csr_matrix(lump)
        n_all = L.shape[1]
        E = sp.csr_matrix((np.ones(a.size), (a, b)), shape=(n_all, n_all))
        Lb = L.copy()
        Lb.data[:] = 1.0
        G = (Lb @ E @ Lb.T).tocsr()
    G = G + G.T
    G.setdiag(0.0)
    G.eliminate_zeros()
    G.data[:] = 1.0
    return G.tocsr()


def main_region(adjacency: sp.csr_matrix, in_contact: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Bool mask of the connected contact region with the largest total weight (area)."""
    in_contact = np.asarray(in_contact, bool)
    out = np.zeros(in_contact.size, bool)
    idx = np.flatnonzero(in_contact)
    if idx.size == 0:
        return out
    sub = adjacency[idx][:, idx]
    _, labels = connected_components(sub, directed=False)
    w = np.bincount(labels, weights=np.asarray(weights, float)[idx])
    out[idx[labels == int(np.argmax(w))]] = True
    return out


def contact_centre(xy: np.ndarray, in_contact: np.ndarray) -> np.ndarray:
    """In-plane centre (m) of the contact nodes ``xy[in_contact]`` (xy: (n, 2) or (n, 3), all
    candidate nodes): their centroid, with y = 0 when every candidate node lies at y >= 0 (a half
    model: the symmetry plane y = 0 halves the contact, whose centre lies on it; the centroid
    of the half would sit 4R/(3 pi) off it)."""
    xy = np.asarray(xy, float)[:, :2]
    c = xy[np.asarray(in_contact, bool)].mean(axis=0)
    scale = float(np.abs(xy).max()) if xy.size else 1.0
    if xy[:, 1].min() >= -1e-9 * scale:
        c[1] = 0.0
    return c


def candidate_edge(X: np.ndarray) -> np.ndarray:
    """Bool mask of the nodes at the edge of the candidate surface (reference positions ``X``,
    (n, 2) or (n, 3), centred on the axis): beyond 0.98 of its largest radius, far outside any
    contact; the ``outer`` nodes of :func:`enclosed_separations`."""
    r = np.hypot(X[:, 0], X[:, 1])
    return r >= 0.98 * r.max()


def enclosed_separations(adjacency: sp.csr_matrix, in_contact: np.ndarray, outer: np.ndarray) -> np.ndarray:
    """Bool mask of the separated nodes enclosed by the contact: the open nodes whose
    connected set of open nodes (through ``adjacency``) holds none of the ``outer`` nodes (the
    edge of the candidate surface, far outside the contact).  Their tributary area added to
    the contact area gives the area within the contact line."""
    open_ = ~np.asarray(in_contact, bool)
    out = np.zeros(open_.size, bool)
    idx = np.flatnonzero(open_)
    if idx.size == 0:
        return out
    _, labels = connected_components(adjacency[idx][:, idx], directed=False)
    reach = np.unique(labels[np.asarray(outer, bool)[idx]])
    out[idx[~np.isin(labels, reach)]] = True
    return out


def contact_sizes(x: np.ndarray, adjacency: sp.csr_matrix, in_contact: np.ndarray,
                  weights: np.ndarray, half_y: bool) -> tuple[float, float]:
    """(l_par, l_perp) in m: extent in x and in y of the main contact region.

    ``x`` (n, 2 or 3): current positions; the rim points are the midpoints of
    the edges joining the region to separated nodes (or the region's own nodes
    when it has no separated neighbour).  ``half_y``: the model is the half
    y >= 0 and l_perp = 2 max y.
    """
    region = main_region(adjacency, in_contact, weights)
    if not region.any():
        return 0.0, 0.0
    A = adjacency.tocoo()
    rim = region[A.row] & ~np.asarray(in_contact, bool)[A.col]
    if rim.any():
        pts = 0.5 * (x[A.row[rim], :2] + x[A.col[rim], :2])
    else:
        pts = x[region, :2]
    l_par = float(pts[:, 0].max() - pts[:, 0].min())
    l_perp = float(2.0 * pts[:, 1].max()) if half_y else float(pts[:, 1].max() - pts[:, 1].min())
    return l_par, l_perp
