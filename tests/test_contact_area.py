"""The rim-fitted contact area against closed forms: a Hertz (elliptic) pressure field
sampled at the nodes of quad meshes, the area pi a b known exactly.  The fit converges at
O(h^2); the nodal sum (tributary areas of the nodes in contact) does not do better than
its sampling noise."""

import math

import numpy as np
import pytest

from mfemcontact.physics.contact_area import clipped_area, polygon_areas, rim_fitted_area


def grid(h, half, offset=(0.31, 0.17), jitter=0.0, seed=0):
    """Quad mesh of [-half, half]^2 with spacing h, shifted by offset h, nodes moved by up
    to jitter h (a distorted mesh); returns xy (n, 2) and corners (nf, 4)."""
    n = int(math.ceil(2 * half / h)) + 1
    t = (np.arange(n) - (n - 1) / 2) * h
    X, Y = np.meshgrid(t + offset[0] * h, t + offset[1] * h, indexing="ij")
    xy = np.column_stack([X.ravel(), Y.ravel()])
    if jitter:
        xy += np.random.default_rng(seed).uniform(-jitter * h, jitter * h, xy.shape)
    i, j = np.meshgrid(np.arange(n - 1), np.arange(n - 1), indexing="ij")
    k = (i * n + j).ravel()
    corners = np.column_stack([k, k + n, k + n + 1, k + 1])
    return xy, corners


def hertz(xy, a, b, p0=1e5):
    s = 1.0 - (xy[:, 0] / a) ** 2 - (xy[:, 1] / b) ** 2
    return p0 * np.sqrt(np.maximum(s, 0.0))


def nodal_area(xy, corners, active):
    return float((polygon_areas(xy[corners]) * active[corners].mean(axis=1)).sum())


def test_polygon_and_half_plane_clip():
    sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    assert polygon_areas(sq[None])[0] == pytest.approx(1.0)
    assert clipped_area(sq, 0.5, np.array([-1.0, 0.0])) == pytest.approx(0.5)   # x <= 0.5
    assert clipped_area(sq, -1.0, np.array([1.0, 1.0])) == pytest.approx(0.5)    # x + y >= 1
    assert clipped_area(sq, 2.0, np.array([1.0, 1.0])) == pytest.approx(1.0)
    assert clipped_area(sq, -3.0, np.array([1.0, 1.0])) == 0.0


@pytest.mark.parametrize("jitter", [0.0, 0.2])
def test_the_fitted_area_of_a_hertz_ellipse_converges_at_second_order(jitter):
    a, b = 1.0e-3, 0.7e-3  # the sheared contact's l_par / l_perp is about 0.7
    hs = a / np.array([8, 16, 32, 64])
    fit, nod = [], []
    for h in hs:
        xy, corners = grid(h, 1.3 * a, jitter=jitter)
        p = hertz(xy, a, b)
        act = p > 0
        r = rim_fitted_area(xy, corners, corners, act, p)
        assert r["n_fallback"] == 0 and r["n_rim"] > 0
        fit.append(abs(r["A"] / (math.pi * a * b) - 1))
        nod.append(abs(nodal_area(xy, corners, act) / (math.pi * a * b) - 1))
    rate = np.polyfit(np.log(hs[1:]), np.log(fit[1:]), 1)[0]  # (a/8: lucky on the regular grid)
    assert rate > 1.6, (rate, fit)
    assert fit[-1] < 1e-4, fit
    # the nodal sum's error is sampling noise that does not fall steadily (on the regular
    # grid it is 0.18 % at a/16 and 0.23 % at a/32)
    assert max(nod[1:]) > 1e-3 and max(fit[1:]) < 1e-3, (fit, nod)


def test_a_rigid_translation_of_the_mesh_hardly_moves_the_fitted_area():
    """The nodal sum jumps as the rim crosses node rows (the staircase seen during sliding);
    the fitted area does not: over a sweep of offsets its spread is far below the nodal one."""
    a, h = 1.0e-3, 1.0e-3 / 16
    fit, nod = [], []
    for s in np.linspace(0.0, 1.0, 9):
        xy, corners = grid(h, 1.3 * a, offset=(s, 0.37 * s))
        p = hertz(xy, a, a)
        fit.append(rim_fitted_area(xy, corners, corners, p > 0, p)["A"])
        nod.append(nodal_area(xy, corners, p > 0))
    spread = lambda v: (max(v) - min(v)) / (math.pi * a * a)  # noqa: E731
    assert spread(fit) < 2e-3 and spread(fit) < spread(nod) / 5, (spread(fit), spread(nod))


def test_a_face_without_enough_contact_nodes_around_counts_its_nodal_fraction():
    xy, corners = grid(1.0, 1.0, offset=(0.5, 0.5))  # 3 x 3 nodes, 4 faces
    act = np.zeros(len(xy), bool)
    act[0] = True
    p = np.where(act, 1.0, 0.0)
    r = rim_fitted_area(xy, corners, corners, act, p)
    assert r["n_fallback"] == 1 and r["A"] == pytest.approx(0.25)
