"""Mechanism split, contact sizes, Cauchy stress and static point, against independent answers."""

import math

import numpy as np
import pytest
import scipy.sparse as sp

from mfemcontact.fem.fields import cauchy_stress
from mfemcontact.physics.materials import MaterialLaw
from mfemcontact.physics.mechanisms import contact_sizes, main_region, mechanism_split, surface_adjacency
from mfemcontact.io.summary import static_point, summary_row


def test_split_is_a_partition_of_the_area_change():
    rng = np.random.default_rng(3)
    n = 400
    in0 = rng.random(n) < 0.6
    in_d = rng.random(n) < 0.5
    A0 = rng.uniform(0.5, 1.5, n)
    A = A0 * rng.uniform(0.7, 1.3, n)
    m = mechanism_split(in0, A0, in_d, A)
    assert m["lift"] + m["lay"] + m["dil"] + m["comp"] == pytest.approx(m["total"], abs=1e-14)
    assert m["total"] == pytest.approx((A[in_d].sum() - A0[in0].sum()) / A0[in0].sum())
    assert m["lift"] <= 0 <= m["lay"] and m["comp"] <= 0 <= m["dil"]


def test_split_of_hand_made_sets():
    # nodes: 0 lifted, 1 laid, 2 dilated, 3 compressed, 4 unchanged, 5 never in contact
    in0 = np.array([1, 0, 1, 1, 1, 0], bool)
    in_d = np.array([0, 1, 1, 1, 1, 0], bool)
    A0 = np.array([1.0, 9.0, 2.0, 3.0, 4.0, 7.0])
    A = np.array([5.0, 0.5, 2.5, 2.0, 4.0, 7.0])
    m = mechanism_split(in0, A0, in_d, A)
    A0t = 1 + 2 + 3 + 4
    assert m == pytest.approx(dict(lift=-1 / A0t, lay=0.5 / A0t, dil=0.5 / A0t, comp=-1 / A0t,
                                   total=(0.5 + 2.5 + 2 + 4 - A0t) / A0t))
    with pytest.raises(ValueError, match="A_0"):
        mechanism_split(np.zeros(3, bool), np.ones(3), np.ones(3, bool), np.ones(3))


def _grid(n, h):
    """Structured quad surface on [-L, L]^2 (node k = i + (n+1) j), faces counter-clockwise."""
    xs = (np.arange(n + 1) - n / 2) * h
    X, Y = np.meshgrid(xs, xs, indexing="xy")
    pts = np.c_[X.ravel(), Y.ravel()]
    faces = []
    for j in range(n):
        for i in range(n):
            k = i + (n + 1) * j
            faces.append([k, k + 1, k + n + 2, k + n + 1])
    return pts, np.array(faces)


def test_adjacency_of_a_grid_is_the_edge_graph():
    pts, faces = _grid(4, 1.0)
    G = surface_adjacency(faces, None, len(pts))
    deg = np.asarray(G.sum(axis=1)).ravel()
    assert deg.min() == 2 and deg.max() == 4  # corners 2, interior 4 (no diagonals)
    assert G.nnz == 2 * 2 * 4 * 5              # 40 edges, both directions


def test_sizes_of_an_ellipse_and_main_region():
    h = 0.01
    pts, faces = _grid(200, h)
    G = surface_adjacency(faces, None, len(pts))
    a, b = 0.6, 0.4
    inside = (pts[:, 0] / a) ** 2 + (pts[:, 1] / b) ** 2 <= 1
    spot = np.hypot(pts[:, 0] - 0.9, pts[:, 1] - 0.0) < 0.05  # a separated spot, excluded
    lpar, lperp = contact_sizes(pts, G, inside | spot, np.ones(len(pts)), half_y=False)
    assert lpar == pytest.approx(2 * a, abs=1.001 * h) and lperp == pytest.approx(2 * b, abs=1.001 * h)  # rim within h/2
    region = main_region(G, inside | spot, np.ones(len(pts)))
    assert region.sum() == inside.sum()
    # half model: the y >= 0 half gives the same sizes
    half = pts[:, 1] >= -1e-12
    idx = np.flatnonzero(half)
    Gh = G[idx][:, idx]
    lp2, lq2 = contact_sizes(pts[idx], sp.csr_matrix(Gh), inside[idx], np.ones(idx.size), half_y=True)
    assert lp2 == pytest.approx(lpar) and lq2 == pytest.approx(lperp, abs=1.001 * h)


def test_cauchy_stress_neo_hookean_closed_form():
    """sigma = mu/J dev(bbar) + W_vol'(J) I, W_vol = kappa/4 ((J-1)^2 + ln(J)^2) (theory.md section 2)."""
    mu, kappa = 0.6e6, 30e6
    law = MaterialLaw.neo_hookean(mu, kappa)
    rng = np.random.default_rng(0)
    F = np.eye(3) + 0.3 * rng.standard_normal((5, 3, 3))
    F[np.linalg.det(F) < 0] *= -1
    S = cauchy_stress(law, F)
    for Fk, Sk in zip(F, S):
        J = np.linalg.det(Fk)
        bbar = J ** (-2 / 3) * Fk @ Fk.T
        dev = bbar - np.trace(bbar) / 3 * np.eye(3)
        p = kappa / 2 * ((J - 1) + math.log(J) / J)
        np.testing.assert_allclose(Sk, mu / J * dev + p * np.eye(3), rtol=1e-9, atol=1e-6 * mu)


def test_static_point_and_summary():
    rows = [dict(phase="normal", A=2.0, n_contact=5, n_stick=0, d=0.0, Q=0.0),
            dict(phase="shear", A=1.9, n_contact=5, n_stick=3, d=1e-4, Q=0.5),
            dict(phase="shear", A=1.5, n_contact=4, n_stick=0, d=2e-4, Q=0.6, l_par=1.0, l_perp=2.0,
                 lift=-0.3, lay=0.1, dil=0.05, comp=-0.1, total=-0.25, global_lift=-0.1),
            dict(phase="shear", A=1.5, n_contact=4, n_stick=0, d=3e-4, Q=0.6)]
    assert static_point(rows) == 2
    s = summary_row(rows, 0.27, "neo-hookean")
    assert s["model"] == "neohookean" and s["As_over_A0"] == pytest.approx(0.75)
    assert s["ds"] == 2e-4 and s["lpar_over_lperp_s"] == 0.5
    assert static_point(rows[:2]) is None
    assert math.isnan(summary_row(rows[:2], 0.27, "linear")["As"])


def _grid_faces(n):
    """n x n nodes, (n-1)^2 quads with corners counter-clockwise."""
    i, j = np.meshgrid(np.arange(n - 1), np.arange(n - 1), indexing="ij")
    k = (i * n + j).ravel()
    return np.column_stack([k, k + n, k + n + 1, k + 1])


def test_enclosed_separations_are_the_open_nodes_the_contact_surrounds():
    """A 7 x 7 grid: contact within |x|, |y| <= 2 except one open node at the centre and an
    open notch on the edge of the contact; only the centre is enclosed (the notch reaches the
    outside through open nodes), and its area closes the contact's hole."""
    from mfemcontact.physics.mechanisms import enclosed_separations

    n = 7
    f = _grid_faces(n)
    G = surface_adjacency(f, None, n * n)
    ij = np.array([(a, b) for a in range(n) for b in range(n)]) - 3
    on = (np.abs(ij) <= 2).all(axis=1)
    centre = np.flatnonzero((ij == 0).all(axis=1))[0]
    notch = np.flatnonzero((ij[:, 0] == 2) & (ij[:, 1] == 0))[0]
    on[centre] = on[notch] = False
    outer = (np.abs(ij) == 3).any(axis=1)
    hole = enclosed_separations(G, on, outer)
    assert np.flatnonzero(hole).tolist() == [centre]
    assert not enclosed_separations(G, np.zeros(n * n, bool), outer).any()  # no contact, no hole


def test_enclosed_areas_read_from_snapshots(tmp_path):
    """The snapshot reader: per step the contact area and the area within the contact line."""
    from mfemcontact.io.summary import enclosed_areas

    n = 7
    f = _grid_faces(n)
    ij = np.array([(a, b) for a in range(n) for b in range(n)], float) - 3
    X = np.column_stack([ij, np.zeros(n * n)]) * 1e-4
    surf = tmp_path / "surface"
    surf.mkdir()
    idx = np.arange(n * n)
    np.savez(surf / "reference.npz", X_all=X, face_nodes=f, primary=idx, lump_rows=idx, lump_cols=idx,
             lump_vals=np.ones(n * n), z_plane=0.0)
    on = (np.abs(ij) <= 2).all(axis=1)
    A = np.full(n * n, 1e-8)
    for k, d in enumerate((0.0, 1e-5)):
        act = on.copy()
        if k:
            act[(ij == 0).all(axis=1)] = False
        np.savez(surf / f"step_{k:04d}.npz", d=d, active=act.astype(float), A=A)
    enc = enclosed_areas(surf)
    assert [e["n_enclosed"] for e in enc] == [0, 1]
    assert enc[1]["A"] == pytest.approx(24e-8) and enc[1]["A_enclosed"] == pytest.approx(25e-8)
    assert enclosed_areas(tmp_path / "nothing") is None
