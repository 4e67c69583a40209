"""In-plane stretches of a deformed surface mesh against homogeneous deformations."""

import numpy as np
import pytest

from mfemcontact.physics.surface_stretch import face_centres, face_stretches


def _grid(n=6, distort=0.2, seed=0):
    """A distorted n x n quad grid on the plane z = 0 (corners counter-clockwise)."""
    rng = np.random.default_rng(seed)
    i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
    X = np.stack([i.ravel(), j.ravel(), np.zeros(i.size)], 1).astype(float) / n
    inner = (i.ravel() > 0) & (i.ravel() < n) & (j.ravel() > 0) & (j.ravel() < n)
    X[inner, :2] += distort / n * rng.uniform(-1, 1, (inner.sum(), 2))
    idx = lambda a, b: a * (n + 1) + b  # noqa: E731
    faces = np.array([[idx(a, b), idx(a + 1, b), idx(a + 1, b + 1), idx(a, b + 1)]
                      for a in range(n) for b in range(n)])
    return X, faces


def _rotation(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def test_in_plane_stretch_then_rotation_is_read_exactly():
    X, faces = _grid()
    Q = _rotation([0, 0, 1], 0.4)  # principal axes at 0.4 rad in the plane
    Fs = Q @ np.diag([0.7, 1.3, 1.0]) @ Q.T
    F = _rotation([1, 2, 0.5], 1.1) @ Fs  # then a rigid rotation out of the plane
    lam = face_stretches(X, X @ F.T, faces)
    np.testing.assert_allclose(lam, np.tile([0.7, 1.3], (len(faces), 1)), atol=1e-12)


def test_shear_out_of_the_plane_leaves_the_surface_unstretched():
    X, faces = _grid()
    F = np.eye(3)
    F[0, 2] = 1.5  # x += 1.5 z: the plane z = 0 does not move
    F[1, 2] = -0.3
    np.testing.assert_allclose(face_stretches(X, X @ F.T, faces), 1.0, atol=1e-12)


def test_simple_shear_in_the_plane():
    X, faces = _grid()
    g = 1.0
    F = np.eye(3)
    F[0, 1] = g
    lam = face_stretches(X, X @ F.T, faces)
    expected = [np.sqrt(1 + g * g / 4) - g / 2, np.sqrt(1 + g * g / 4) + g / 2]  # 0.618, 1.618
    np.testing.assert_allclose(lam, np.tile(expected, (len(faces), 1)), atol=1e-12)


def test_scaled_sphere_cap_converges_to_the_scale():
    X, faces = _grid(n=16, distort=0.0)
    # map the unit square onto a cap of a sphere of radius 1 (polar angle <= 0.5 rad)
    u, v = (X[:, 0] - 0.5), (X[:, 1] - 0.5)
    th, ph = 0.5 * np.hypot(u, v) * np.sqrt(2), np.arctan2(v, u)
    S = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), -np.cos(th)], 1)
    lam = face_stretches(S, 0.8 * S, faces)
    assert lam == pytest.approx(0.8, abs=1e-12)
    assert face_centres(S, faces).shape == (len(faces), 3)


def test_stretch_history_of_snapshots(tmp_path):
    """tools/surface_stretch.py on synthetic snapshots: a compressed open strip ahead of the contact."""
    from conftest import script_module

    X, faces = _grid(n=16, distort=0.0)
    X = (X - [0.5, 0.5, 0.0]) * 2e-3  # a 2 mm square centred on the contact
    n = X.shape[0]
    surf = tmp_path / "surface"
    surf.mkdir()
    np.savez(surf / "reference.npz", X_all=X, face_nodes=faces, primary=np.arange(n),
             lump_rows=np.arange(n), lump_cols=np.arange(n), lump_vals=np.ones(n))
    r = np.hypot(X[:, 0], X[:, 1])
    state = np.where(r < 0.45e-3, 2, 0).astype(np.int8)
    x = X.copy()
    ahead = X[:, 0] > 0.5e-3 - 1e-12  # the faces beyond x = 0.5 mm compressed to 0.6 of their width
    x[ahead, 0] = 0.5e-3 + 0.6 * (X[ahead, 0] - 0.5e-3)
    np.savez(surf / "step_0001.npz", d=0.2e-3, state=state, x_all=x)
    rows = script_module("tools/surface_stretch.py").stretch_history(tmp_path)
    assert len(rows) == 1
    row = rows[0]
    assert row["d_mm"] == pytest.approx(0.2)
    assert row["lam1_open"] == pytest.approx(0.6, abs=1e-12)
    assert row["x_open"] > 0  # on the leading side
    assert row["lam1_contact"] == pytest.approx(1.0, abs=1e-12)
    assert row["open_area_below_crease_mm2"] > 0
