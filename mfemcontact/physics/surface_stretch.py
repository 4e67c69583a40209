"""In-plane stretches of a deformed surface mesh, face by face.

The surface of a body is a set of quadrilateral faces (corner nodes, reference
positions X and current positions x, m).  At the centre of a face the bilinear map
(xi, eta) -> x has the tangent basis J = [x_,xi  x_,eta] (3 x 2), and J_0 in the
reference.  The in-plane principal stretches lambda_1 <= lambda_2 solve

    J^T J v = lambda^2 J_0^T J_0 v,

the eigenvalues of the surface right Cauchy-Green tensor.  They measure the
in-plane compression of a free surface, the quantity of the surface instabilities
of a compressed neo-Hookean half-space: in plane strain the flat surface wrinkles
(Biot 1963) below lambda = 0.544 and creases (Hong, Zhao & Suo 2009) below
lambda = 0.65 (:data:`BIOT_STRETCH`, :data:`CREASE_STRETCH`).

Pure functions of arrays (numpy only).
"""

from __future__ import annotations

import numpy as np

BIOT_STRETCH = 0.544   # plane-strain wrinkling of an incompressible neo-Hookean half-space
CREASE_STRETCH = 0.65  # plane-strain creasing (the energy of a crease falls below the flat state)


def _tangents(P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centre tangents of bilinear quads with corners P (nf, 4, 3) in counter-clockwise order."""
    t_xi = 0.25 * (-P[:, 0] + P[:, 1] + P[:, 2] - P[:, 3])
    t_eta = 0.25 * (-P[:, 0] - P[:, 1] + P[:, 2] + P[:, 3])
    return t_xi, t_eta


def face_stretches(X: np.ndarray, x: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Principal in-plane stretches (nf, 2), ascending, at the centre of every face.

    ``X``, ``x``: (n, 3) reference and current node positions; ``faces``: (nf, k >= 4)
    node indices whose first four are the corners in cyclic order (the extra nodes of a
    p = 2 face are ignored).
    """
    faces = np.asarray(faces)[:, :4]
    a0, b0 = _tangents(np.asarray(X)[faces])
    a, b = _tangents(np.asarray(x)[faces])
    # 2x2 metrics G (reference) and g (current)
    G = np.stack([np.stack([(a0 * a0).sum(1), (a0 * b0).sum(1)], -1),
                  np.stack([(a0 * b0).sum(1), (b0 * b0).sum(1)], -1)], -2)
    g = np.stack([np.stack([(a * a).sum(1), (a * b).sum(1)], -1),
                  np.stack([(a * b).sum(1), (b * b).sum(1)], -1)], -2)
    # eigenvalues of G^-1 g: with L L^T = G (Cholesky), those of L^-1 g L^-T (symmetric)
    L = np.linalg.cholesky(G)
    Li = np.linalg.inv(L)
    M = Li @ g @ np.swapaxes(Li, -1, -2)
    lam2 = np.linalg.eigvalsh(0.5 * (M + np.swapaxes(M, -1, -2)))
    return np.sqrt(np.clip(lam2, 0.0, None))


def face_centres(X: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Centres (nf, 3) of the faces' corners."""
    return np.asarray(X)[np.asarray(faces)[:, :4]].mean(axis=1)
