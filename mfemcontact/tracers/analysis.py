"""Lifted/laid tracers, bounded Voronoi areas and Delaunay in-plane area change.

Mechanism split (theory.md sections 6 and 9), all against the plate displacement d
and normalised by the measured contact area A_0 of frame 0:

- lifting(d)  = -(sum of frame-0 Voronoi areas of tracers lifted by d) / A_0
- laying(d)   = +(sum of peak-frame Voronoi areas of tracers laid by d) / A_0
- in_plane_relative(d) = (T(d) - T_0) / T_0, the relative area change of the
  fixed Delaunay triangulation (frame-0 connectivity) of the tracers that
  survive from frame 0 to the peak; compression / dilation: the same sum
  restricted to shrinking / growing triangles
- in_plane(d) = in_plane_relative(d) (1 + lifting(d)): that relative change
  applied to the frame-0 area still in contact, so that
  total = (A - A_0)/A_0 = lifting + laying + in_plane + residual, with a
  residual that vanishes for an affine in-plane field.

Voronoi cells are bounded by the contact contour of their frame (frame 0 for
lifted, the peak frame for laid tracers), and seeded with all tracers
detected in that frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
import shapely.affinity
from scipy.spatial import Delaunay
from shapely.geometry import MultiPoint, Polygon

from .pipeline import TracerRun, Tracks


def contour_polygon(contour_xy: np.ndarray) -> Polygon:
    """Valid shapely polygon from a closed contour (M, 2) px (largest part if it self-touches)."""
    if len(contour_xy) < 4:
        return Polygon()
    polygon = shapely.make_valid(Polygon(contour_xy))
    if polygon.geom_type != "Polygon":
        parts = [g for g in getattr(polygon, "geoms", []) if g.geom_type == "Polygon"]
        polygon = max(parts, key=lambda g: g.area) if parts else Polygon()
    return polygon


def bounded_voronoi(points_xy: np.ndarray, boundary: Polygon) -> tuple[list, np.ndarray]:
    """Voronoi cells of ``points_xy`` (N, 2) clipped to ``boundary``: (cells, areas (N,)) in px units."""
    points_xy = np.asarray(points_xy, dtype=float)
    if len(points_xy) == 0 or boundary.is_empty:
        return [Polygon()] * len(points_xy), np.zeros(len(points_xy))
    if len(points_xy) == 1:
        cells = [boundary]
    else:
        diagram = shapely.voronoi_polygons(MultiPoint(points_xy), extend_to=boundary, ordered=True)
        cells = [cell.intersection(boundary) for cell in diagram.geoms]
    return cells, np.array([cell.area for cell in cells])


@dataclass
class TracerEvents:
    """Lifted (or laid) tracers of one tracking run.

    ``tracer``: indices into the run's Tracks; ``frame``: event frame (first
    frame without the tracer for lifted, first frame with it for laid);
    ``displacement_m``: d = V t at that frame; ``xy``: glass-frame (x, y) px
    in the tessellation frame; ``cell_area_m2`` and ``cells`` (glass frame, px)
    from the bounded Voronoi tessellation.
    """

    tracer: np.ndarray
    frame: np.ndarray
    displacement_m: np.ndarray
    xy: np.ndarray
    cell_area_m2: np.ndarray
    cells: list


@dataclass
class DelaunayChange:
    """Fixed Delaunay triangulation of the surviving tracers.

    ``tracer`` indices into forward Tracks; ``xy`` (F, M, 2) glass-frame px;
    ``triangles`` (T, 3) indices into the M survivors; ``area_px`` (F, T).
    """

    tracer: np.ndarray
    xy: np.ndarray
    triangles: np.ndarray
    area_px: np.ndarray

    @property
    def relative_change(self) -> np.ndarray:
        """(F, T) per-triangle (A_t - A_t0) / A_t0."""
        return self.area_px / self.area_px[:1] - 1.0


@dataclass
class MechanismCurves:
    """Mechanism split against d, frames 0 .. peak (all dimensionless but d)."""

    frame: np.ndarray
    displacement_m: np.ndarray
    total: np.ndarray
    lifting: np.ndarray
    laying: np.ndarray
    in_plane_relative: np.ndarray
    in_plane: np.ndarray
    compression: np.ndarray
    dilation: np.ndarray

    @property
    def residual(self) -> np.ndarray:
        return self.total - self.lifting - self.laying - self.in_plane

    def columns(self) -> dict[str, np.ndarray]:
        return {"frame": self.frame, "d_m": self.displacement_m, "total": self.total, "lifting": self.lifting,
                "laying": self.laying, "in_plane_relative": self.in_plane_relative, "in_plane": self.in_plane,
                "compression": self.compression, "dilation": self.dilation, "residual": self.residual}


@dataclass
class TracerAnalysis:
    """Lifted/laid tracers, Delaunay change and mechanism curves of a TracerRun."""

    lifted: TracerEvents
    laid: TracerEvents
    lost_forward: np.ndarray  # forward tracers ending away from the periphery
    lost_backward: np.ndarray
    delaunay: DelaunayChange
    curves: MechanismCurves
    start_cells: list  # frame-0 Voronoi cells of all frame-0 tracers (glass px)
    peak_cells: list  # peak-frame cells of all peak-frame tracers (glass px)


def ending_tracers(run: TracerRun, tracks: Tracks) -> tuple[np.ndarray, np.ndarray]:
    """(at periphery, lost) index arrays of kept trajectories that end early.

    A trajectory at the periphery ends within ``periphery_px`` of the contact
    edge of its last frame; the others are tracking losses.
    """
    candidates = np.flatnonzero(tracks.kept & tracks.ended)
    last = tracks.last_frame[candidates]
    near = np.zeros(len(candidates), dtype=bool)
    for frame in np.unique(last):
        sel = last == frame
        xy = tracks.xy[frame, candidates[sel]]
        near[sel] = run.edge_distance(int(frame), xy) <= run.settings.periphery_px
    return candidates[near], candidates[~near]


def _events(run: TracerRun, tracks: Tracks, tracer: np.ndarray, frame: int, a_scale: float):
    """Events of ``tracer`` with Voronoi cells of all tracks' seeds in ``frame``."""
    seeds_index = np.flatnonzero(tracks.present[frame])
    seeds = tracks.xy[frame, seeds_index]
    cells, areas = bounded_voronoi(seeds, contour_polygon(run.contours[frame]))
    shift = run.glass_shift[frame]
    cells = [shapely.affinity.translate(c, -shift[0], -shift[1]) for c in cells]
    where = np.searchsorted(seeds_index, tracer)
    # forward: first frame without the tracer; backward: first (forward-time) frame with it
    event_frame = tracks.last_frame[tracer] + (1 if tracks.direction > 0 else 0)
    events = TracerEvents(tracer=tracer, frame=event_frame, displacement_m=run.displacement[event_frame],
                          xy=seeds[where] - shift, cell_area_m2=areas[where] * a_scale,
                          cells=[cells[i] for i in where])
    return events, cells


def delaunay_change(run: TracerRun) -> DelaunayChange:
    """Fixed Delaunay triangulation of forward tracers present in every frame 0..peak.

    Triangles whose centroid lies outside the frame-0 contact are discarded
    (hull slivers across concave parts of the contour).
    """
    tracks, peak = run.forward, run.peak_frame
    survivors = np.flatnonzero(tracks.kept & tracks.present[: peak + 1].all(axis=0))
    xy = run.to_glass(tracks.xy)[: peak + 1, survivors]
    if len(survivors) < 3:
        return DelaunayChange(survivors, xy, np.empty((0, 3), dtype=int), np.empty((peak + 1, 0)))
    triangles = Delaunay(xy[0]).simplices
    centroids = xy[0][triangles].mean(axis=1)
    inside = shapely.contains_xy(contour_polygon(run.contours[0]), centroids[:, 0], centroids[:, 1])
    triangles = triangles[inside]
    a, b, c = (xy[:, triangles[:, j]] for j in range(3))
    cross = (b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) - (b[..., 1] - a[..., 1]) * (c[..., 0] - a[..., 0])
    return DelaunayChange(survivors, xy, triangles, 0.5 * np.abs(cross))


def analyse(run: TracerRun) -> TracerAnalysis:
    """Lifted/laid tracers, Delaunay in-plane change and the mechanism curves."""
    peak, px2 = run.peak_frame, run.settings.pixel_size**2
    lifted_idx, lost_fwd = ending_tracers(run, run.forward)
    laid_idx, lost_bwd = ending_tracers(run, run.backward)
    lifted, start_cells = _events(run, run.forward, lifted_idx, 0, px2)
    laid, peak_cells = _events(run, run.backward, laid_idx, peak, px2)

    frames = np.arange(peak + 1)
    area0 = run.area_m2[0]
    lifting = 0.0 - np.array([lifted.cell_area_m2[lifted.frame <= k].sum() for k in frames]) / area0
    laying = np.array([laid.cell_area_m2[laid.frame <= k].sum() for k in frames]) / area0
    tri = delaunay_change(run)
    if tri.area_px.shape[1]:
        total0 = tri.area_px[0].sum()
        change = tri.area_px - tri.area_px[0]
        rel = change.sum(axis=1) / total0
        compression = np.where(change < 0, change, 0.0).sum(axis=1) / total0
        dilation = np.where(change > 0, change, 0.0).sum(axis=1) / total0
    else:
        rel = compression = dilation = np.full(peak + 1, np.nan)
    remaining = 1.0 + lifting
    curves = MechanismCurves(frame=frames, displacement_m=run.displacement[: peak + 1],
                             total=run.area_m2[: peak + 1] / area0 - 1.0, lifting=lifting, laying=laying,
                             in_plane_relative=rel, in_plane=rel * remaining,
                             compression=compression * remaining, dilation=dilation * remaining)
    return TracerAnalysis(lifted=lifted, laid=laid, lost_forward=lost_fwd, lost_backward=lost_bwd,
                          delaunay=tri, curves=curves, start_cells=start_cells, peak_cells=peak_cells)
