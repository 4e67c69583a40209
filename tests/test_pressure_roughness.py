"""tools/pressure_roughness.py: the node-to-node roughness of a nodal field on a surface grid.

A smooth field sampled on a square grid has roughness h^2 |p''| / 4 / median p (falls 4x per
halving of h) and a positive neighbour correlation; uncorrelated node-to-node noise of rms s has
roughness s sqrt(5/4) / median p and neighbour correlation -2/5 (c_i = e_i - mean of 4 neighbours:
var 5/4 s^2, covariance of neighbours -1/2 s^2), whatever h."""

import numpy as np
import pytest

from conftest import script_module


def _grid(n: int, L: float = 1.0):
    """Bilinear faces of an n x n node grid on [0, L]^2 and its node graph (edge neighbours)."""
    from mfemcontact.physics.mechanisms import surface_adjacency

    ij = np.arange(n * n).reshape(n, n)
    faces = np.stack([ij[:-1, :-1], ij[1:, :-1], ij[1:, 1:], ij[:-1, 1:]], axis=-1).reshape(-1, 4)
    x = np.linspace(0.0, L, n)
    X, Y = np.meshgrid(x, x, indexing="ij")
    return surface_adjacency(faces, None, n * n), np.column_stack([X.ravel(), Y.ravel()]), x[1] - x[0]


def test_smooth_field_roughness_falls_as_h_squared():
    tool = script_module("tools/pressure_roughness.py")
    values = []
    for n in (41, 81):
        G, xy, h = _grid(n)
        p = 1.0 + 0.5 * (xy[:, 0] ** 2 + xy[:, 1] ** 2)  # laplacian 2: c = -h^2 / 4 * 2 / 2 per direction pair
        inner = (xy.min(axis=1) > 0.1) & (xy.max(axis=1) < 0.9)
        rough, corr = tool.roughness(G, p, inner)
        assert rough == pytest.approx(0.5 * h ** 2 / np.median(p[inner]), rel=1e-9)
        assert corr == pytest.approx(1.0, abs=1e-9)  # c is constant for a quadratic
        values.append(rough)
    assert np.log2(values[0] / values[1]) == pytest.approx(2.0, abs=0.05)


def test_white_noise_roughness_and_negative_neighbour_correlation():
    tool = script_module("tools/pressure_roughness.py")
    rng = np.random.default_rng(1)
    G, xy, h = _grid(201)
    s = 0.05
    p = 1.0 + s * rng.standard_normal(xy.shape[0])
    inner = (xy.min(axis=1) > 0.05) & (xy.max(axis=1) < 0.95)
    rough, corr = tool.roughness(G, p, inner)
    assert rough == pytest.approx(s * np.sqrt(1.25), rel=0.03)
    assert corr == pytest.approx(-0.4, abs=0.02)


def test_interior_excludes_nodes_next_to_an_open_node_and_outside_the_band():
    tool = script_module("tools/pressure_roughness.py")
    G, xy, h = _grid(21, L=2.0)
    xy = xy - 1.0
    on = np.hypot(*xy.T) <= 1.0
    hole = int(np.argmin(np.hypot(xy[:, 0] - 0.7, xy[:, 1])))
    on[hole] = False
    m = tool.interior(G, on, xy)
    r = np.hypot(*(xy - xy[on].mean(axis=0)).T)  # about the contact's centroid
    assert not m[hole] and not m[G[hole].indices].any()  # the hole and its neighbours
    assert np.all((r[m] >= 0.5 * r[on].max() - 1e-12) & (r[m] < 0.9 * r[on].max()))
    assert m.sum() > 50


def test_a_folder_without_snapshots_is_one_clear_error(tmp_path, capsys):
    tool = script_module("tools/pressure_roughness.py")
    assert tool.main([str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "no surface snapshots" in err and str(tmp_path) in err and "Traceback" not in err
    assert tool.main([str(tmp_path), "--band", "0.9", "0.5"]) == 2
    assert "--band 0.9 0.5: need 0 <= LO < HI <= 1" in capsys.readouterr().err


def _synthetic_run(folder, n=21):
    """A run folder with a flat n x n node contact surface (no hanging nodes), a normal-load
    snapshot with a smooth pressure and a shear snapshot with a checkerboard on it and one open
    node inside the contact."""
    from mfemcontact.io.output import write_table

    G, xy, h = _grid(n, L=2.0e-3)
    xy = xy - 1.0e-3
    ij = np.arange(n * n).reshape(n, n)
    faces = np.stack([ij[:-1, :-1], ij[1:, :-1], ij[1:, 1:], ij[:-1, 1:]], axis=-1).reshape(-1, 4)
    surf = folder / "surface"
    surf.mkdir(parents=True)
    N = n * n
    np.savez(surf / "reference.npz", primary=np.arange(N), face_nodes=faces, X_all=np.column_stack([xy, np.zeros(N)]),
             lump_rows=np.arange(N), lump_cols=np.arange(N), lump_vals=np.ones(N))
    r = np.hypot(*xy.T)
    on = r <= 0.9e-3
    p0 = np.where(on, 1e5 * (1 - (r / 1e-3) ** 2), 0.0)
    I, J = np.divmod(np.arange(N), n)
    p1 = np.where(on, p0 * (1 + 0.2 * (-1.0) ** (I + J)), 0.0)
    hole = int(np.argmin(np.hypot(xy[:, 0] - 0.5e-3, xy[:, 1])))
    on1 = on.copy()
    on1[hole] = False
    p1[hole] = 0.0
    for k, (d, act, p) in enumerate(((0.0, on, p0), (0.1e-3, on1, p1))):
        np.savez(surf / f"step_{k + 1:04d}.npz", d=d, active=act.astype(float), lam_N=-p, A=np.full(N, h * h),
                 state=np.where(act, 2, 0).astype(np.int8), lam_T=np.zeros((N, 2)))
    write_table(folder / "history.csv", [dict(t=0.0, d=0.0, phase="normal"), dict(t=1.0, d=0.1e-3, phase="shear")],
                ["t", "d", "phase"])
    return int(on1.sum())


def test_run_rows_read_a_smooth_and_a_checkerboarded_snapshot_and_the_spot(tmp_path):
    tool = script_module("tools/pressure_roughness.py")
    n_on = _synthetic_run(tmp_path)
    rows = tool.run_rows(tmp_path, [0.1])
    assert [r["point"] for r in rows] == ["d = 0", "d = 0.1 mm"]  # no stick zone: no static point
    assert rows[0]["band"] == "0.5-0.9"
    inner = tool.run_rows(tmp_path, [0.1], band=(0.0, 0.3))[1]
    assert inner["band"] == "0-0.3" and inner["n_nodes"] < rows[1]["n_nodes"] and inner["spots_pct"] == rows[1]["spots_pct"]
    smooth, rough = rows
    assert smooth["roughness"] < 0.05 and smooth["neighbour_corr"] > 0.5 and smooth["spots_pct"] == 0
    assert rough["roughness"] > 0.3 and rough["neighbour_corr"] < -0.5  # the checkerboard
    assert rough["spots_pct"] == pytest.approx(100.0 / n_on, abs=1e-3)  # the one open node, equal areas
    assert smooth["n_stick"] == 0 and rough["n_stick"] == 0


def test_map_is_written(tmp_path):
    tool = script_module("tools/pressure_roughness.py")
    _synthetic_run(tmp_path / "run")
    out = tool.plot_map(tmp_path / "run", tmp_path / "map.png", d_mm=0.1)
    assert out.exists() and out.stat().st_size > 10_000


def test_contact_centre_lies_on_the_symmetry_plane_of_a_half_model():
    from mfemcontact.physics.mechanisms import contact_centre

    t = np.linspace(0.0, np.pi, 181)
    r = np.linspace(0.0, 1e-3, 21)
    T, Rr = np.meshgrid(t, r)
    half = np.column_stack([0.2e-3 + (Rr * np.cos(T)).ravel(), (Rr * np.sin(T)).ravel()])  # y >= 0
    on = np.ones(len(half), bool)
    assert contact_centre(half, on) == pytest.approx([0.2e-3, 0.0], abs=1e-9)
    assert half[:, 1].mean() > 0.3e-3  # the centroid of the half is well off the plane
    full = np.vstack([half, half * [1, -1]]) + [0.0, 0.5e-3]  # a whole disc off the origin
    assert contact_centre(full, np.ones(len(full), bool)) == pytest.approx([0.2e-3, 0.5e-3], abs=1e-9)
