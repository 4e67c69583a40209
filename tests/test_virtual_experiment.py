"""Virtual tracer experiment on a synthetic run folder with a known answer.

The run folder is written here, without any FE run: a flat half surface (y >= 0, on the
glass plane z = 0) meshed with square quads, whose material moves with the glass and
contracts uniformly in plane (x = c_k X + plate_k), while the contact, in material
coordinates, is a disc that shrinks and shifts towards -x. The material contact region
therefore loses a crescent at +x (lifting) and gains a thin one at -x (laying), and the
in-plane area change of the surviving region is (c^2 - 1) times its area. history.csv
carries these exact fractions as the "node set".
"""

from __future__ import annotations

import csv

import numpy as np
import pytest
from shapely.geometry import Point

from mfemcontact.tracers import virtual as ve

H = 25e-6  # mesh spacing, m
R0, R_END, SHIFT, C_END = 1.0e-3, 0.85e-3, -0.2e-3, 0.97  # contact disc radius/centre, in-plane factor
N_SHEAR, D_STEP = 10, 4e-6  # shear steps, plate increment per step (m): 0.52 px


def _disc(k):
    s = k / N_SHEAR
    return (SHIFT * s, 0.0), R0 + (R_END - R0) * s


def _exact():
    """Known lift, lay, in-plane at the last step (fractions of A_0), as the node set would give them."""
    d0 = Point(0, 0).buffer(R0, 2048)
    centre, radius = _disc(N_SHEAR)
    dk = Point(*centre).buffer(radius, 2048)
    a0 = d0.area
    return {"lift": -d0.difference(dk).area / a0, "lay": C_END**2 * dk.difference(d0).area / a0,
            "in_plane": (C_END**2 - 1) * d0.intersection(dk).area / a0}


def write_run(folder):
    """reference.npz, step_NNNN.npz (one normal step, the d = 0 step, N_SHEAR shear steps), history.csv."""
    surface = folder / "surface"
    surface.mkdir(parents=True)
    xs = np.arange(-1.2e-3, 1.2e-3 + H / 2, H)
    ys = np.arange(0.0, 1.2e-3 + H / 2, H)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    X = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])
    nx, ny = len(xs), len(ys)
    idx = np.arange(nx * ny).reshape(nx, ny)
    faces = np.column_stack([idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()])
    n = len(X)
    np.savez_compressed(surface / "reference.npz", X_all=X, face_nodes=faces, primary=np.arange(n),
                        lump_rows=np.arange(n), lump_cols=np.arange(n), lump_vals=np.ones(n), z_plane=0.0)
    exact = _exact()
    rows = []
    active0 = np.hypot(X[:, 0], X[:, 1]) <= R0
    for step in range(1, N_SHEAR + 3):
        k = max(step - 2, 0)
        centre, radius = _disc(k)
        active = np.hypot(X[:, 0] - centre[0], X[:, 1] - centre[1]) <= radius
        if step == 1:
            active = np.hypot(X[:, 0], X[:, 1]) <= 0.9 * R0  # normal loading, not yet at d = 0 contact
        c = 1 + (C_END - 1) * k / N_SHEAR
        d = D_STEP * k
        x = X * np.array([c, c, 1.0]) + np.array([d, 0.0, 0.0])
        state = np.where(active, 3 if step <= 2 else (2 if k == N_SHEAR else 1), 0).astype(np.int8)
        np.savez_compressed(surface / f"step_{step:04d}.npz", t=d / 1e-4, d=d, plate=np.array([d, 0.0]), x_all=x,
                            state=state, active=active, A=np.full(n, H * H), lam_N=np.zeros(n),
                            lam_T=np.zeros((n, 2)), in0=active0 if step >= 2 else np.zeros(n, bool))
        s = k / N_SHEAR  # intermediate rows are placeholders; only the last step (d_s) is compared
        rows.append({"t": d / 1e-4, "d": d, "A": 0.0, "lift": exact["lift"] * s, "lay": exact["lay"] * s,
                     "dil": 0.0, "comp": exact["in_plane"] * s, "total": 0.0})
    with (folder / "history.csv").open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    return exact


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    folder = tmp_path_factory.mktemp("run")
    exact = write_run(folder)
    run = ve.load_run(folder)
    geometry = ve.frame_geometry(run, ve.CameraOptions())
    return run, geometry, exact


def _inner_arcs():
    """Lengths (m) of the boundaries that cut tracer cells: the final rim inside D_0 (lift), the
    initial rim inside D_end (lay)."""
    d0 = Point(0, 0).buffer(R0, 2048)
    dk = Point(*_disc(N_SHEAR)[0]).buffer(_disc(N_SHEAR)[1], 2048)
    return {"lift": dk.boundary.intersection(d0).length, "lay": d0.boundary.intersection(dk).length}


def _tessellation_sigma(count, mech):
    """Standard error of a Voronoi area sum cut by a curve of length L, tracer spacing s = sqrt(A_0/N):
    about L/s cells straddle the curve, each wrong by (1[seed inside] - f) s^2 with f its covered
    fraction, of variance s^4/6 for f uniform: sigma = sqrt(L/s) s^2 / sqrt(6) / A_0."""
    a0 = np.pi * R0**2
    s = np.sqrt(a0 / count)
    return np.sqrt(_inner_arcs()[mech] / s) * s**2 / np.sqrt(6) / a0


def _rim_band(geometry, frame):
    """Area fraction of the band of width (tracer radius + 1.5 px) inside the contact edge of ``frame``,
    where a tracer whose material point is in contact is clipped in the image and may go undetected."""
    o = geometry.options
    width = (o.tracer_radius_px + 1.5) * o.pixel_size
    radius = _disc(frame)[1]
    return 2 * np.pi * radius * width / (np.pi * R0**2)


def test_run_folder_and_continuum_limit(setup):
    run, geometry, exact = setup
    assert run.n_frames == N_SHEAR + 1 and run.ds_frame == N_SHEAR and run.d_s == pytest.approx(N_SHEAR * D_STEP)
    assert run.faces.shape[1] == 4 and np.allclose(run.X[len(run.X) // 2:, 1], -run.X[: len(run.X) // 2, 1])
    # the rendered contact (mid-edge level set of the nodal flags) is the disc within the mesh rim error
    a0_px = np.pi * R0**2 / geometry.options.pixel_size**2
    assert geometry.area_px[0] == pytest.approx(a0_px, rel=0.2 * H / R0)
    assert np.allclose(geometry.glass_shift[:, 0] * geometry.options.pixel_size, run.plate[:, 0])
    continuum = ve.continuum_split(run)
    for mech in ve.MECHANISMS:  # a tenth of a mesh cell along the rim
        assert continuum[mech][-1] == pytest.approx(exact[mech], abs=0.1 * H / R0), mech
    assert np.allclose(run.node_set["lift"][-1], exact["lift"])
    fine = run.interpolated(3)  # frames between the steps, linear in time
    assert fine.n_frames == 3 * N_SHEAR + 1 and fine.ds_frame == fine.n_frames - 1
    assert np.allclose(fine.d[::3], run.d) and np.allclose(fine.x[1], (2 * run.x[0] + run.x[1]) / 3)
    assert np.array_equal(fine.step_frames, np.arange(0, fine.n_frames, 3))
    assert np.isnan(fine.node_set["lift"][1]) and fine.node_set["lift"][3] == run.node_set["lift"][1]


def test_exact_tracers_converge(setup):
    """Sampling part of the virtual experiment: exact tracer positions and contact states give the
    known lifted and laid fractions within the tessellation error, and the errors shrink with N."""
    run, geometry, exact = setup
    continuum = ve.continuum_split(run)
    settings = ve.pipeline_settings(geometry)
    rms = {}
    for count in (100, 3000):
        errors = []
        for seed in range(3):
            face, xi, eta, _ = ve.seed_tracers(run, count, np.random.default_rng(seed))
            sample = ve.follow_tracers(geometry, face, xi, eta)
            assert sample.n_initial == count
            est = ve.estimates_at(ve.analyse(ve.ideal_run(geometry, sample, settings)), run.n_frames - 1)
            errors.append([est[m] - exact[m] for m in ve.MECHANISMS])
            for i, mech in enumerate(("lift", "lay")):
                mesh = abs(continuum[mech][-1] - exact[mech])
                assert abs(errors[-1][i]) <= 4 * _tessellation_sigma(count, mech) + mesh, (count, mech, errors[-1])
        rms[count] = np.sqrt(np.mean(np.square(errors), axis=0))
    assert np.all(rms[3000] < rms[100])
    assert rms[3000][2] < 0.002  # in-plane: the Delaunay change of an affine field is exact


def test_rendered_images_recover_the_lifted_fraction(setup):
    """Full chain (rendered 8-bit frames, theory.md section 9 pipeline with its jump filter): with resolvable
    (hard-core) tracers, the lifted fraction is within the tessellation error plus the rim band
    where image and material disagree about visibility, and its error shrinks from 60 to 300 tracers."""
    run, geometry, exact = setup
    spacing = 10 * geometry.options.pixel_size
    band0, band = _rim_band(geometry, 0), _rim_band(geometry, N_SHEAR)
    rms = {}
    for count in (60, 300):
        errors = []
        for seed in range(3):
            result = ve.run_sample(geometry, count, seed, min_spacing_m=spacing)
            image, ideal = result.estimates["image"], result.estimates["ideal"]
            errors.append(image["lift"] - exact["lift"])
            assert abs(errors[-1]) <= 4 * _tessellation_sigma(count, "lift") + band, (count, seed, errors[-1])
            assert abs(image["lift"] - ideal["lift"]) <= band + 2 * _tessellation_sigma(count, "lift")
            assert result.tracers["image"]["frame0"] >= (1 - 2 * band0) * count
            assert abs(image["in_plane"] - exact["in_plane"]) < 0.01
        rms[count] = float(np.sqrt(np.mean(np.square(errors))))
    assert rms[300] < rms[60]
