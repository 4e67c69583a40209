"""The contact area read with the rim placed inside its faces (theory.md section 3.2).

The nodal area (the sum of the tributary areas of the nodes in contact) moves in whole
nodes: as the rim crosses a row of nodes during sliding it jumps by a quarter face per node,
and its sampling error on a mesh of spacing h is a staircase of O(h) amplitude whose phase
changes from mesh to mesh.  Near the edge of a smooth (non-adhesive) contact the pressure
goes like the square root of the distance to the rim (Hertz: p^2 = p_0^2 (1 - r^2/a^2)), so
p^2 is smooth up to the rim and its zero is the rim.  :func:`rim_fitted_area` fits p^2 by a
quadratic (or a plane) through the contact nodes around each face that has nodes in and out of
contact and counts the part of that face on the positive side of the fit's zero line; faces with all nodes in contact
count fully, faces with none not at all.  For a Hertz field sampled on a mesh the error is
O(h^2) (the chord of the rim within a face), against the nodal sum's O(h) sampling noise
(tests/test_contact_area.py).

Pure numpy/scipy: arrays of in-plane positions (m), face corner indices and nodal pressures.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def polygon_areas(xy: np.ndarray) -> np.ndarray:
    """Areas (m^2) of polygons ``xy`` (nf, k, 2), vertices in order (shoelace, unsigned)."""
    x, y = xy[..., 0], xy[..., 1]
    return 0.5 * np.abs(np.sum(x * np.roll(y, -1, axis=-1) - np.roll(x, -1, axis=-1) * y, axis=-1))


def clipped_area(poly: np.ndarray, c0: float, g: np.ndarray) -> float:
    """Area (m^2) of the part of the convex polygon ``poly`` (k, 2) where
    c0 + g . x >= 0 (Sutherland-Hodgman against one half-plane)."""
    v = c0 + poly @ g
    out = []
    k = len(poly)
    for i in range(k):
        a, b, va, vb = poly[i], poly[(i + 1) % k], v[i], v[(i + 1) % k]
        if va >= 0.0:
            out.append(a)
        if (va >= 0.0) != (vb >= 0.0):
            out.append(a + (va / (va - vb)) * (b - a))
    if len(out) < 3:
        return 0.0
    return float(polygon_areas(np.asarray(out)[None])[0])


def rim_fitted_area(xy: np.ndarray, corners: np.ndarray, faces: np.ndarray, active: np.ndarray,
                    p: np.ndarray, radius: float = 3.5, min_points: int = 4, quadratic: bool = True) -> dict:
    """The contact area with the rim fitted inside the faces it crosses.

    ``xy`` (n, 2): in-plane positions of the surface nodes (m; current, on the plane);
    ``corners`` (nf, 4): the corner nodes of each face in order around it; ``faces``
    (nf, m): all nodes of each face (the corners at p = 1); ``active`` (n,): in contact;
    ``p`` (n,): contact pressure (Pa, >= 0 where active).  A face with some but not all of
    its nodes in contact (a rim face) counts the part of its corner polygon where the plane
    fitted by least squares to p^2 at the contact nodes within ``radius`` face sizes of its
    centre is positive; with fewer than ``min_points`` such nodes it counts the nodal
    fraction of its nodes in contact.  With ``quadratic`` (and at least 12 nodes) p^2 is
    fitted by a quadratic, exact for a Hertz field, and the face is cut by the tangent of its
    zero line at the point nearest the face centre (:func:`_zero_line`).  Returns ``A`` (m^2), ``A_full`` (the faces wholly in
    contact), ``n_rim`` (rim faces) and ``n_fallback`` (rim faces counted nodally)."""
    xy = np.asarray(xy, float)
    corners = np.asarray(corners)
    faces = np.asarray(faces)
    active = np.asarray(active, bool)
    q = np.where(active, np.asarray(p, float), 0.0) ** 2
    poly = xy[corners]                       # (nf, 4, 2)
    area = polygon_areas(poly)
    on = active[faces]
    full = on.all(axis=1)
    rim = np.flatnonzero(on.any(axis=1) & ~full)
    out = dict(A_full=float(area[full].sum()), n_rim=int(rim.size), n_fallback=0)
    A = out["A_full"]
    idx = np.flatnonzero(active)
    if rim.size and idx.size:
        tree = cKDTree(xy[idx])
        centre = poly[rim].mean(axis=1)
        size = np.sqrt(area[rim])
        for f, c, s in zip(rim, centre, size):
            near = idx[tree.query_ball_point(c, radius * s)]
            if near.size < min_points:
                A += area[f] * on[f].mean()
                out["n_fallback"] += 1
                continue
            c0, g = _zero_line(q[near], (xy[near] - c) / s, quadratic and near.size >= 12)
            A += clipped_area((poly[f] - c) / s, c0, g) * s * s
    out["A"] = float(A)
    return out


def _zero_line(q: np.ndarray, x: np.ndarray, quadratic: bool) -> tuple[float, np.ndarray]:
    """The line c0 + g . x = 0 (scaled coordinates, face centre at 0) along which the face is
    cut: the zero of the least-squares plane through (x, q), or with ``quadratic`` the tangent
    of the fitted quadratic's zero line at the point nearest 0 (two Newton steps along the
    gradient); q > 0 on the side c0 + g . x > 0."""
    one = np.ones(len(q))
    if not quadratic:
        coef, *_ = np.linalg.lstsq(np.column_stack([one, x]), q, rcond=None)
        return float(coef[0]), coef[1:]
    X = np.column_stack([one, x, x[:, 0] ** 2, x[:, 0] * x[:, 1], x[:, 1] ** 2])
    c, *_ = np.linalg.lstsq(X, q, rcond=None)
    H = np.array([[2 * c[3], c[4]], [c[4], 2 * c[5]]])

    def value_grad(y):
        return c[0] + c[1:3] @ y + c[3] * y[0] ** 2 + c[4] * y[0] * y[1] + c[5] * y[1] ** 2, c[1:3] + H @ y

    y = np.zeros(2)
    for _ in range(2):
        v, gr = value_grad(y)
        nn = float(gr @ gr)
        if nn == 0.0:
            break
        y = y - v * gr / nn
    v, gr = value_grad(y)
    return float(v - gr @ y), gr
