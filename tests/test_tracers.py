"""Tracer analysis (theory.md section 9) against synthetic sequences with known answers."""

from __future__ import annotations

import csv

import numpy as np
import pytest
from scipy.spatial import cKDTree
from shapely.geometry import Polygon, box

from mfemcontact.errors import InputError
from mfemcontact.tracers import Box, TracerSettings, analyse, open_frames, run_pipeline
from mfemcontact.tracers.analysis import bounded_voronoi
from mfemcontact.tracers.cli import main
from mfemcontact.tracers.io import write_frame_folder, write_multipage_tiff
from mfemcontact.tracers.pipeline import detect_tracers, jump_filter, segment_frame, track_tracers
from mfemcontact.tracers.synthetic import (contact_coverage, ellipse_polygon, render_sequence,
                                           shrinking_disc_experiment, tracer_visibility)


# --------------------------------------------------------------------------- shared synthetic run


@pytest.fixture(scope="module")
def experiment():
    return shrinking_disc_experiment()  # 240x240 px, 30 frames, noise, salt and pepper


@pytest.fixture(scope="module")
def run(experiment):
    settings = TracerSettings(pixel_size=experiment.pixel_size, fps=experiment.fps, velocity=experiment.velocity,
                              crop=experiment.crop, marker=experiment.marker_box)
    return run_pipeline(experiment.frames, settings)


@pytest.fixture(scope="module")
def analysis(run):
    return analyse(run)


def _match(detected_xy, true_xy, visible):
    """Indices of the true tracers nearest to each detection (and the distances)."""
    candidates = np.flatnonzero(visible)
    distance, nearest = cKDTree(true_xy[candidates]).query(detected_xy)
    return candidates[nearest], distance


def test_scene_has_all_event_kinds(experiment):
    """The known answer is non-trivial: tracers are lifted, laid and survive, each at most once."""
    vis = experiment.visible
    assert (vis[0] & ~vis[-1]).sum() >= 10 and (~vis[0] & vis[-1]).sum() >= 5 and vis.all(axis=0).sum() >= 30
    changes = np.abs(np.diff(vis.astype(int), axis=0)).sum(axis=0)
    assert changes.max() == 1


def test_contact_area_within_one_percent(experiment, run):
    exact_px = experiment.area_px  # ellipse areas
    assert np.all(np.abs(run.area_px / exact_px - 1.0) < 0.01)
    assert np.allclose(run.area_m2, exact_px * experiment.pixel_size**2, rtol=0.01)
    assert abs(run.area_px[-1] / run.area_px[0] - 1.0 - (-0.25)) < 0.01  # pi 75 64 / (pi 80^2) - 1
    # contour polygon encloses nearly the same area, in full-frame coordinates
    for k in (0, run.n_frames - 1):
        polygon = Polygon(run.contours[k])
        assert polygon.symmetric_difference(experiment.contacts[k]).area < 0.01 * exact_px[k]


def test_marker_gives_the_glass_frame(experiment, run):
    assert np.abs(run.marker_xy - experiment.marker_xy).max() < 0.2
    slope = np.polyfit(run.time, run.glass_shift[:, 0] * experiment.pixel_size, 1)[0]
    assert slope == pytest.approx(experiment.velocity, rel=0.02)
    assert run.displacement[-1] == pytest.approx(experiment.velocity * (run.n_frames - 1) / experiment.fps)


@pytest.mark.parametrize("direction", ["forward", "backward"])
def test_every_trajectory_recovered(experiment, run, direction):
    tracks = getattr(run, direction)
    start = 0 if direction == "forward" else run.peak_frame
    true_ids, distance = _match(tracks.xy[start], experiment.tracer_xy[start], experiment.visible[start])
    assert len(true_ids) == experiment.visible[start].sum() == len(set(true_ids))  # one-to-one
    assert distance.max() < 0.5
    assert tracks.kept.all()
    # present exactly in the frames where the tracer is visible, and where it is, within 0.5 px
    assert np.array_equal(tracks.present, experiment.visible[:, true_ids])
    error = np.linalg.norm(tracks.xy - experiment.tracer_xy[:, true_ids], axis=2)
    assert np.nanmax(error) < 0.6 and np.sqrt(np.nanmean(error**2)) < 0.25
    glass_true = experiment.tracer_xy[:, true_ids] - experiment.glass_shift[:, None]
    glass_error = np.linalg.norm(run.to_glass(tracks.xy) - glass_true, axis=2)
    assert np.nanmax(glass_error) < 0.6 and np.sqrt(np.nanmean(glass_error**2)) < 0.25


def test_lifted_and_laid_sets_exact(experiment, run, analysis):
    vis = experiment.visible
    fwd_ids, _ = _match(run.forward.xy[0], experiment.tracer_xy[0], vis[0])
    lifted = fwd_ids[analysis.lifted.tracer]
    assert set(lifted) == set(np.flatnonzero(vis[0] & ~vis[-1]))
    assert np.array_equal(analysis.lifted.frame, np.argmin(vis[:, lifted], axis=0))  # first frame without
    bwd_ids, _ = _match(run.backward.xy[-1], experiment.tracer_xy[-1], vis[-1])
    laid = bwd_ids[analysis.laid.tracer]
    assert set(laid) == set(np.flatnonzero(~vis[0] & vis[-1]))
    assert np.array_equal(analysis.laid.frame, np.argmax(vis[:, laid], axis=0))  # first frame with
    assert np.allclose(analysis.laid.displacement_m, experiment.velocity * analysis.laid.frame / experiment.fps)
    assert len(analysis.lost_forward) == len(analysis.lost_backward) == 0


def test_lifted_and_laid_areas(experiment, run, analysis):
    """Voronoi areas from the images equal those of the true tracers in the true contact, and the
    lifted area approaches the exact lifted material area within the tessellation error."""
    vis, a0 = experiment.visible, experiment.contacts[0].area
    _, true_cells0 = bounded_voronoi(experiment.tracer_xy[0, vis[0]], experiment.contacts[0])
    lifted_true = (vis[0] & ~vis)[:, vis[0]]  # (F, n0): lifted by frame k
    lifting_true = -(lifted_true * true_cells0).sum(axis=1) / a0
    assert np.abs(analysis.curves.lifting - lifting_true).max() < 0.006
    _, true_cells_peak = bounded_voronoi(experiment.tracer_xy[-1, vis[-1]], experiment.contacts[-1])
    laid_true = (~vis[0] & vis)[:, vis[-1]]
    laying_true = (laid_true * true_cells_peak).sum(axis=1) / a0
    assert np.abs(analysis.curves.laying - laying_true).max() < 0.006
    # exact lifted material: frame-0 contact minus the pull-back of the last contact
    last = run.n_frames - 1
    lifting_exact = -experiment.contacts[0].difference(experiment.pull_back(experiment.contacts[-1], last)).area / a0
    assert analysis.curves.lifting[-1] == pytest.approx(lifting_exact, abs=0.02)
    assert analysis.lifted.cell_area_m2.sum() / experiment.pixel_size**2 == pytest.approx(
        -analysis.curves.lifting[-1] * run.area_px[0])


def test_in_plane_area_change(experiment, analysis):
    """Affine tracer motion: every Delaunay triangle changes area by det(I + s E) - 1."""
    sx, sy = experiment.strain
    exact = (1 + sx * experiment.ramp) * (1 + sy * experiment.ramp) - 1  # -0.145 at the end
    curves = analysis.curves
    assert np.abs(curves.in_plane_relative - exact).max() < 0.005
    assert len(analysis.delaunay.tracer) == experiment.visible.all(axis=0).sum()
    # per triangle: first-order bound of vertex errors <= 0.5 px in both frames, 2 * 0.5 * perimeter / area
    tri = analysis.delaunay
    corners = tri.xy[0][tri.triangles]
    perimeter = np.linalg.norm(corners - np.roll(corners, 1, axis=1), axis=2).sum(axis=1)
    error = np.abs(tri.relative_change[-1] - exact[-1])
    assert np.all(error <= perimeter / tri.area_px[0]) and np.median(error) < 0.02
    assert np.allclose(curves.compression + curves.dilation, curves.in_plane_relative * (1 + curves.lifting))
    assert curves.compression[-1] < -0.1 and curves.dilation[-1] < 0.005


def test_dense_tracers_need_truncation_not_drop():
    """Tracers 8 px apart: a vanishing tracer's window latches onto a neighbour (a jump). The standard (theory.md section 9)
    drop rule then loses lifted/laid tracers; cutting the trajectory before the jump keeps all of them."""
    ex = shrinking_disc_experiment((130, 130), 12, radius_px=40.0, final_semi_axes_px=(38.0, 33.0),
                                   centre_shift_px=-3.0, translation_px=6.0, tracer_spacing_px=8.0, seed=3)
    vis = ex.visible
    lifted_true, laid_true = np.flatnonzero(vis[0] & ~vis[-1]), np.flatnonzero(~vis[0] & vis[-1])
    found = {}
    for policy in ("drop", "truncate"):
        settings = TracerSettings(pixel_size=ex.pixel_size, fps=ex.fps, velocity=ex.velocity, crop=ex.crop,
                                  marker=ex.marker_box, on_jump=policy)
        run = run_pipeline(ex.frames, settings)
        result = analyse(run)
        fwd_ids, _ = _match(run.forward.xy[0], ex.tracer_xy[0], vis[0])
        bwd_ids, _ = _match(run.backward.xy[-1], ex.tracer_xy[-1], vis[-1])
        found[policy] = set(fwd_ids[result.lifted.tracer]), set(bwd_ids[result.laid.tracer])
    assert found["truncate"] == (set(lifted_true), set(laid_true))
    assert found["drop"][0] < set(lifted_true) and found["drop"][1] < set(laid_true)  # strict subsets


# --------------------------------------------------------------------------- single steps


def test_segmentation_and_detection_steps():
    image = np.full((40, 40), 0.6)
    rows, cols = np.indices(image.shape)
    disc = np.hypot(rows - 20, cols - 20) <= 15
    image[disc] = 0.2
    image[0, 0] = 0.0  # isolated dark pixel outside: not the largest dark object
    image[14:17, 14:17] = 0.9  # 9-px tracer, bbox 3 x 3
    image[25, 25] = 0.9  # one-pixel object: removed
    image[20:22, 26:28] = 0.9  # 4 px: not a tracer (tracers are > 4 px)
    contact, tracers = segment_frame(image, level=0.4)
    assert contact.sum() == disc.sum()  # holes (tracers) filled
    assert not tracers[25, 25]
    centres, widths = detect_tracers(tracers, min_px=5)
    assert np.allclose(centres, [[15.0, 15.0]]) and widths.tolist() == [[3, 3]]


def test_tracking_follows_ends_and_picks_the_closest():
    masks = np.zeros((6, 30, 30), dtype=bool)
    for k in range(5):  # 3x3 tracer moving +1 px in x per frame, gone in frame 5
        masks[k, 10:13, 5 + k:8 + k] = True
    masks[:, 10:13, 17:20] = True  # fixed neighbour inside the search window
    xy = track_tracers(masks, np.array([[6.0, 11.0], [18.0, 11.0]]), np.array([[3, 3], [3, 3]]))
    assert np.allclose(xy[:5, 0], np.column_stack([6.0 + np.arange(5), np.full(5, 11.0)]))
    assert np.isnan(xy[5, 0]).all()  # no overlap: the trajectory ends
    assert np.allclose(xy[:, 1], [18.0, 11.0])


def test_jump_filter_drop_or_truncate():
    xy = np.zeros((5, 2, 2))
    xy[:, 0, 0] = [0, 1, 2, 7, 8]  # jump of 5 px between frames 2 and 3
    xy[:, 1, 0] = [0, 1, 2, 3, 4]
    kept_xy, kept = jump_filter(xy, 3.0, "drop")
    assert kept.tolist() == [False, True]
    cut_xy, kept = jump_filter(xy, 3.0, "truncate")
    assert kept.all() and np.isnan(cut_xy[3:, 0]).all() and np.allclose(cut_xy[:3, 0, 0], [0, 1, 2])


def test_bounded_voronoi_known_cells():
    square = box(-2, -2, 2, 2)
    cells, areas = bounded_voronoi(np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]]), square)
    assert np.allclose(areas, 4.0)
    assert cells[0].equals(box(0, 0, 2, 2)) and cells[2].equals(box(-2, -2, 0, 0))  # ordered like the points
    _, areas = bounded_voronoi(np.array([[-1.0, 0.0], [1.5, 0.0]]), square)
    assert np.allclose(areas, [4 * 2.25, 4 * 1.75])  # bisector at x = 0.25


def test_renderer_known_coverage_and_visibility():
    ellipse = ellipse_polygon((30.3, 25.7), (18.0, 11.0))
    coverage = contact_coverage(ellipse, (50, 60))
    assert coverage.sum() == pytest.approx(ellipse.area, rel=1e-9)
    mask = coverage > 0.5
    assert np.array_equal(contact_coverage(mask, (50, 60)), mask.astype(float))
    tracers = np.array([[30.0, 25.0], [46.0, 25.7], [44.0, 25.7], [np.nan, np.nan]])
    assert tracer_visibility(ellipse, tracers, radius_px=2.0).tolist() == [True, False, True, False]
    assert tracer_visibility(mask, tracers, radius_px=2.0).tolist() == [True, False, True, False]
    frames = render_sequence((50, 60), [ellipse, mask], np.stack([tracers, tracers]), dtype=float)
    assert frames.shape == (2, 50, 60) and frames[0, 25, 30] == pytest.approx(0.9, abs=0.02)
    assert frames[0, 0, 0] == pytest.approx(0.6) and frames[1, 25, 20] == pytest.approx(0.25)


# --------------------------------------------------------------------------- input and CLI


@pytest.fixture(scope="module")
def small_experiment():
    return shrinking_disc_experiment((130, 130), 12, radius_px=40.0, final_semi_axes_px=(38.0, 33.0),
                                     centre_shift_px=-3.0, translation_px=6.0, tracer_spacing_px=12.0, seed=3)


def _box_args(b: Box) -> list[str]:
    return [str(v) for v in (b.x0, b.y0, b.x1, b.y1)]


def test_cli_end_to_end(small_experiment, tmp_path, capsys):
    ex = small_experiment
    write_frame_folder(ex.frames, tmp_path / "frames")
    out = tmp_path / "out"
    code = main([str(tmp_path / "frames"), "--pixel-size", str(ex.pixel_size), "--fps", str(ex.fps),
                 "--out", str(out), "--crop", *_box_args(ex.crop), "--marker", *_box_args(ex.marker_box)])
    assert code == 0
    printed = capsys.readouterr().out
    assert "options in effect" in printed and "7.7e-06 m" in printed and "0.0001 m/s" in printed
    for name in ("areas.csv", "contours.csv", "trajectories.csv", "lifted.csv", "laid.csv", "mechanisms.csv",
                 "delaunay.csv", "contours.png", "lifted_laid.png", "delaunay.png", "mechanisms.png"):
        assert (out / name).stat().st_size > 0
    with (out / "areas.csv").open() as handle:
        areas = np.array([float(row["area_m2"]) for row in csv.DictReader(handle)])
    assert np.allclose(areas, ex.area_px * ex.pixel_size**2, rtol=0.01)
    with (out / "lifted.csv").open() as handle:
        lifted = list(csv.DictReader(handle))
    assert len(lifted) == (ex.visible[0] & ~ex.visible[-1]).sum()
    with (out / "trajectories.csv").open() as handle:
        rows = [r for r in csv.DictReader(handle) if r["direction"] == "forward"]
    assert len(rows) == ex.visible[:, ex.visible[0]].sum()  # every visible (tracer, frame) of frame-0 tracers


def test_multipage_tiff_and_no_marker(small_experiment, tmp_path):
    ex = small_experiment
    path = write_multipage_tiff(ex.frames, tmp_path / "stack.tif")
    frames = open_frames(path)
    assert len(frames) == len(ex.frames) and np.allclose(frames[3], ex.frames[3] / 255.0)
    settings = TracerSettings(pixel_size=ex.pixel_size, fps=ex.fps, crop=ex.crop, peak_frame=8)
    run = run_pipeline(path, settings)
    assert run.marker_xy is None and run.peak_frame == 8
    assert np.allclose(run.glass_shift[:, 0], settings.velocity_px_per_frame * np.arange(len(ex.frames)))


def _write_good_frames(tmp_path, experiment, count=3):
    return write_frame_folder(experiment.frames[:count], tmp_path)


def test_bad_frames_name_the_frame(small_experiment, tmp_path):
    settings = TracerSettings(pixel_size=7.7e-6, fps=25.0)
    paths = _write_good_frames(tmp_path / "size", small_experiment)
    write_frame_folder(small_experiment.frames[:1, :100, :], tmp_path / "size", stem="frame_z")
    with pytest.raises(InputError, match=r"frame frame_z_0000\.png.*size 130x100 px.*130x130"):
        run_pipeline(tmp_path / "size", settings)

    paths = _write_good_frames(tmp_path / "empty", small_experiment)
    paths[1].write_bytes(b"")
    with pytest.raises(InputError, match=r"frame frame_0001\.png.*empty"):
        run_pipeline(tmp_path / "empty", settings)

    paths = _write_good_frames(tmp_path / "corrupt", small_experiment)
    paths[2].write_bytes(b"\x89PNG\r\n\x1a\n not really a png")
    with pytest.raises(InputError, match=r"frame frame_0002\.png.*unreadable"):
        run_pipeline(tmp_path / "corrupt", settings)

    blank = small_experiment.frames[:3].copy()
    blank[1] = 255
    with pytest.raises(InputError, match=r"frame #1.*blank"):
        run_pipeline(blank, settings)

    (tmp_path / "none").mkdir()
    with pytest.raises(InputError, match=r"frames = .*none.*frames with suffix .png"):
        run_pipeline(tmp_path / "none", settings)


def test_bad_settings_and_cli_errors(small_experiment, tmp_path, capsys):
    with pytest.raises(InputError, match="pixel_size"):
        TracerSettings(pixel_size=-1.0, fps=25.0)
    with pytest.raises(InputError, match="on_jump"):
        TracerSettings(pixel_size=1e-6, fps=25.0, on_jump="ignore")
    with pytest.raises(InputError, match="--crop"):
        Box.from_values(["10", "10", "5", "20"], "--crop")
    settings = TracerSettings(pixel_size=1e-6, fps=25.0, crop=Box(0, 0, 500, 50))
    with pytest.raises(InputError, match="crop.*inside the 130x130 px frame"):
        run_pipeline(small_experiment.frames[:3], settings)
    settings = TracerSettings(pixel_size=1e-6, fps=25.0, marker=Box(0, 60, 30, 90))  # box without a marker
    frames = small_experiment.frames[:3].copy()
    frames[:, 60:90, 0:30] = 150
    with pytest.raises(InputError, match="marker box"):
        run_pipeline(frames, settings)

    paths = _write_good_frames(tmp_path / "frames", small_experiment)
    paths[1].write_bytes(b"")
    code = main([str(tmp_path / "frames"), "--pixel-size", "7.7e-6", "--fps", "25", "--out", str(tmp_path / "o")])
    assert code == 2
    assert "error: frame frame_0001.png" in capsys.readouterr().err
    assert main([str(tmp_path / "frames"), "--pixel-size", "0", "--fps", "25", "--out", "o"]) == 2
    assert main(["--fps", "25"]) == 2  # argparse usage error, no traceback
