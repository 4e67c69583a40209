"""Virtual experiment: tracer images rendered from a simulated shear run.

A run folder written by the contact runner (``surface/reference.npz``,
``surface/step_NNNN.npz``, ``history.csv``; see
:class:`mfemcontact.io.output.SurfaceSnapshots`) is turned into the image
sequence a camera looking through the glass would record, the tracer pipeline
(:mod:`.pipeline`, :mod:`.analysis`) is run on it, and its lifting, laying and
in-plane estimates are compared with the node-set mechanism split of the same
simulation (theory.md section 6).

Choices (all documented in the README, section "Virtual experiment"):

- Full body: the half model y >= 0 is mirrored (y -> -y); nodes on y = 0 are
  duplicated, which is harmless.
- Contact field: ``criterion="active"`` (default) interpolates the nodal
  contact flags bilinearly on each face (hanging nodes take the lumped
  average of their masters) and calls a point in contact where the field is
  >= 1/2. The contact edge then runs through the midpoints of the edges
  between active and open nodes, i.e. it encloses approximately the nodes'
  tributary areas, the quantity the node-set split sums. ``criterion="gap"``
  (in contact where z_plane - z <= ``gap_tol``) is available; in the sphere
  run examined the active nodes have zero gap and the first open ones gaps of
  0.2-2 um, so a small tolerance puts the edge next to the last active nodes
  and loses about half a rim element of area.
- The contact region of a frame is the union, over faces, of the part of the
  face where the field reaches the level: faces entirely in contact are taken
  whole (their straight-edged projection), faces crossed by the level set are
  subdivided ``subdivision`` x ``subdivision`` and the piecewise-linear
  level set is clipped exactly per sub-triangle.
- Camera: fixed to the lab (the support of the sample) as in the experiment;
  the glass and its marker move by the plate offset. The pipeline moves the
  tracers to the glass frame with the marker (theory.md section 9 step 6). Frames are the
  converged steps from d = 0 (end of the normal loading) to the peak frame
  d_s (first shear step without stick), optionally with frames interpolated
  linearly in time between steps (:meth:`SimulatedRun.interpolated`) so that
  the glass moves less than the pipeline's 3 px jump limit per frame, as in a
  real video (0.1 um per frame at 100 fps).
- Tracers: seeded at random, uniformly per reference (undeformed, 3-D) area,
  on the faces that are in contact in some frame; ``count`` is the number of
  tracers whose material point is in contact at d = 0 (the seeding continues
  outside that region at the same density, for laying). Optional hard-core
  spacing (``min_spacing_m``, random sequential addition). A tracer follows
  its material point (bilinear interpolation of the face's current
  coordinates) and is visible while that point is in contact; its disc is
  drawn through the contact coverage only (clipped at the contact edge).
- Frames: contact dark, background lighter, tracers bright, a dark marker disc
  on the glass in a band above the contact; Gaussian blur, Gaussian noise,
  8-bit (:func:`.synthetic.camera_sequence`).
- Three estimates per sample: ``image`` (pipeline on the rendered frames),
  ``ideal`` (the same analysis code on the exact tracer positions, visibility
  and contact contour: sampling error only) and the ``continuum`` split
  (quadrature of the contact field over the faces: the limit of infinitely
  many tracers; its difference to the node set is the interpolation of the
  contact rim, not a tracer error).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import shapely
import shapely.affinity
from shapely.geometry import Polygon

from ..errors import InputError
from ..io.output import snapshot_lump
from .analysis import TracerAnalysis, analyse
from .pipeline import Box, TracerRun, TracerSettings, Tracks, jump_filter, run_pipeline
from .synthetic import ImageLevels, camera_sequence, sampled_coverage

MECHANISMS = ("lift", "lay", "in_plane")
NODE_SET_COLUMNS = ("lift", "lay", "dil", "comp", "total")


# --------------------------------------------------------------------------- bilinear faces


def bilinear(xi: np.ndarray, eta: np.ndarray) -> np.ndarray:
    """Shape functions (..., 4) of the bilinear quad, vertices (0,0), (1,0), (1,1), (0,1)."""
    xi, eta = np.asarray(xi, float), np.asarray(eta, float)
    return np.stack([(1 - xi) * (1 - eta), xi * (1 - eta), xi * eta, (1 - xi) * eta], axis=-1)


def bilinear_gradients(xi: np.ndarray, eta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(dN/dxi, dN/deta), each (..., 4)."""
    xi, eta = np.asarray(xi, float), np.asarray(eta, float)
    d_xi = np.stack([-(1 - eta), 1 - eta, eta, -eta], axis=-1)
    d_eta = np.stack([-(1 - xi), -xi, xi, 1 - xi], axis=-1)
    return d_xi, d_eta


def _clip_triangle(points: np.ndarray, values: np.ndarray, level: float) -> np.ndarray | None:
    """Part (k, 2) of a triangle where the linear field is >= level (None if degenerate)."""
    out = []
    for i in range(3):
        j = (i + 1) % 3
        if values[i] >= level:
            out.append(points[i])
        if (values[i] >= level) != (values[j] >= level):
            s = (level - values[i]) / (values[j] - values[i])
            out.append(points[i] + s * (points[j] - points[i]))
    return np.array(out) if len(out) >= 3 else None


def level_set_region(xy: np.ndarray, values: np.ndarray, faces: np.ndarray, level: float,
                     subdivision: int = 8):
    """Shapely region {field >= level} of a bilinear field on quads, in the plane of ``xy``.

    ``xy`` (n, 2) node positions, ``values`` (n,) the nodal field, ``faces``
    (nf, 4) node indices. Faces with all corners >= level are taken whole;
    faces crossed by the level set are cut on a ``subdivision``^2 grid of
    sub-quads, each split into two triangles on which the field is linear.
    """
    corner = values[faces]
    inside = corner >= level
    full = inside.all(axis=1)
    mixed = inside.any(axis=1) & ~full
    pieces = list(shapely.polygons(xy[faces[full]]))
    if mixed.any():
        u = np.linspace(0.0, 1.0, subdivision + 1)
        shape = bilinear(u[:, None], u[None, :])  # (s+1, s+1, 4)
        pts = np.einsum("abc,fcd->fabd", shape, xy[faces[mixed]])  # (m, s+1, s+1, 2)
        val = np.einsum("abc,fc->fab", shape, corner[mixed])
        quad_pts = np.stack([pts[:, :-1, :-1], pts[:, 1:, :-1], pts[:, 1:, 1:], pts[:, :-1, 1:]], axis=3)
        quad_val = np.stack([val[:, :-1, :-1], val[:, 1:, :-1], val[:, 1:, 1:], val[:, :-1, 1:]], axis=3)
        whole_grid = (quad_val >= level).all(axis=3)  # (m, s, s) sub-quads entirely in contact
        # runs of whole sub-quads along xi (fixed eta row) as one polygon each: fewer pieces to union
        for f, j in zip(*np.nonzero(whole_grid.any(axis=1))):
            row = np.concatenate([[False], whole_grid[f, :, j], [False]])
            edges = np.flatnonzero(np.diff(row.astype(int)))
            for a, b in zip(edges[::2], edges[1::2]):  # sub-quads a .. b-1
                ring = np.concatenate([pts[f, a:b + 1, j], pts[f, a:b + 1, j + 1][::-1]])
                pieces.append(Polygon(ring))
        quad_pts, quad_val = quad_pts.reshape(-1, 4, 2), quad_val.reshape(-1, 4)
        quad_in = quad_val >= level
        whole = quad_in.all(axis=1)
        for q in np.flatnonzero(quad_in.any(axis=1) & ~whole):
            for tri in ((0, 1, 2), (0, 2, 3)):
                ring = _clip_triangle(quad_pts[q, tri], quad_val[q, tri], level)
                if ring is not None:
                    pieces.append(Polygon(ring))
    if not pieces:
        return Polygon()
    return shapely.make_valid(shapely.union_all(pieces, grid_size=None))


def _largest_part(geometry) -> Polygon:
    parts = [g for g in getattr(geometry, "geoms", [geometry]) if g.geom_type == "Polygon" and not g.is_empty]
    return max(parts, key=lambda g: g.area) if parts else Polygon()


# --------------------------------------------------------------------------- the simulated run


@dataclass
class SimulatedRun:
    """A shear run mirrored to the full body, restricted to the frames d = 0 .. end.

    ``X`` (n, 3) reference and ``x`` (F, n, 3) current coordinates of all
    surface nodes (both halves), ``faces`` (nf, 4), ``field`` (F, n) the nodal
    contact field and ``level`` its contact threshold, ``steps`` the step
    numbers of the frames, ``d`` (F,) and ``plate`` (F, 2) the plate
    displacement and in-plane offset (m), ``ds_frame`` the first shear frame
    without any stick node (onset of gross sliding), ``node_set`` the
    history.csv mechanism columns at the frames (fractions of A_0).
    """

    folder: Path
    X: np.ndarray
    faces: np.ndarray
    x: np.ndarray
    field: np.ndarray
    level: float
    criterion: str
    steps: np.ndarray
    t: np.ndarray
    d: np.ndarray
    plate: np.ndarray
    ds_frame: int
    node_set: dict
    history_area: np.ndarray  # history A (as written, full body)
    z_plane: float
    at_step: np.ndarray | None = None  # (F,) frame is a converged step (False: interpolated)

    @property
    def n_frames(self) -> int:
        return len(self.d)

    @property
    def d_s(self) -> float:
        return float(self.d[self.ds_frame])

    @property
    def step_frames(self) -> np.ndarray:
        """Indices of the frames that are converged steps."""
        return np.flatnonzero(self.at_step) if self.at_step is not None else np.arange(self.n_frames)

    def interpolated(self, substeps: int) -> "SimulatedRun":
        """The run with ``substeps - 1`` frames inserted between consecutive steps.

        Coordinates, the nodal contact field, t, d and the plate offset are
        interpolated linearly in time between the converged steps (the contact
        edge then sweeps across an element between two steps instead of
        jumping); the node-set columns are NaN at the inserted frames.
        """
        if substeps < 1:
            raise InputError("substeps", substeps, "an integer >= 1")
        if substeps == 1:
            return self
        s = np.arange(substeps) / substeps
        k = np.arange(self.n_frames - 1)
        lo = np.concatenate([np.repeat(k, substeps), [self.n_frames - 1]])
        frac = np.concatenate([np.tile(s, self.n_frames - 1), [0.0]])
        hi = np.minimum(lo + 1, self.n_frames - 1)

        def lerp(a):
            shape = (-1,) + (1,) * (a.ndim - 1)
            return a[lo] * (1 - frac.reshape(shape)) + a[hi] * frac.reshape(shape)

        exact = frac == 0.0
        node_set = {c: np.where(exact, v[lo], np.nan) for c, v in self.node_set.items()}
        return SimulatedRun(folder=self.folder, X=self.X, faces=self.faces, x=lerp(self.x), field=lerp(self.field),
                            level=self.level, criterion=self.criterion, steps=self.steps[lo], t=lerp(self.t),
                            d=lerp(self.d), plate=lerp(self.plate), ds_frame=self.ds_frame * substeps,
                            node_set=node_set, history_area=np.where(exact, self.history_area[lo], np.nan),
                            z_plane=self.z_plane, at_step=exact)

    def face_values(self, face: np.ndarray, xi: np.ndarray, eta: np.ndarray, frame: int | None = None):
        """(positions (..., 3), field (...)) of points (face, xi, eta) at ``frame`` (None: reference)."""
        shape = bilinear(xi, eta)
        nodes = self.faces[face]
        coords = self.X if frame is None else self.x[frame]
        pos = np.einsum("...c,...cd->...d", shape, coords[nodes])
        val = None if frame is None else np.einsum("...c,...c->...", shape, self.field[frame][nodes])
        return pos, val

    def region(self, frame: int, subdivision: int = 8, reference: bool = False):
        """Contact region of ``frame`` projected on the glass plane (m, lab frame).

        ``reference``: the same material region in the reference coordinates.
        """
        coords = self.X if reference else self.x[frame]
        return level_set_region(coords[:, :2], self.field[frame], self.faces, self.level, subdivision)


def _read_history(path: Path) -> list[dict]:
    from ..io.output import read_history
    return read_history(path)


def load_run(folder, criterion: str = "active", gap_tol: float = 1e-8, peak: str = "ds") -> SimulatedRun:
    """Read a run folder (``surface/`` snapshots and ``history.csv``).

    ``criterion``: "active" (bilinear nodal contact flags >= 1/2) or "gap"
    (z_plane - z <= ``gap_tol`` m). Frames: the last step with d = 0 whose
    ``in0`` is set (end of the normal loading) and all later steps; ``peak``
    "ds" truncates the frames at the onset of gross sliding, "all" keeps them.
    """
    folder = Path(folder)
    surface = folder / "surface"
    if not (surface / "reference.npz").is_file():
        raise InputError("run folder", str(folder), "a run folder with surface/reference.npz (SurfaceSnapshots)")
    if criterion not in ("active", "gap"):
        raise InputError("criterion", criterion, "'active' or 'gap'")
    if peak not in ("ds", "all"):
        raise InputError("peak", peak, "'ds' or 'all'")
    ref = np.load(surface / "reference.npz")
    X_half, faces_half = ref["X_all"], np.asarray(ref["face_nodes"])
    if faces_half.shape[1] != 4:
        raise InputError("face_nodes", f"shape {faces_half.shape}", "bilinear quads (nf, 4)")
    n_half = len(X_half)
    lump = snapshot_lump(ref)
    weight = np.asarray(lump.sum(axis=0)).ravel()
    weight[weight == 0] = 1.0
    z_plane = float(ref["z_plane"])

    files = sorted(surface.glob("step_*.npz"))
    snaps = [(int(p.stem.split("_")[1]), np.load(p)) for p in files]
    start = [i for i, (_, s) in enumerate(snaps) if float(s["d"]) == 0.0 and s["in0"].any()]
    if not start:
        raise InputError("run folder", str(folder), "snapshots with a d = 0 step whose in0 is set (a shear run)")
    snaps = snaps[start[-1]:]
    ds_frame = None
    for k, (_, s) in enumerate(snaps):
        if k and not np.any(s["state"][s["active"]] == 1):
            ds_frame = k
            break
    if ds_frame is None:
        ds_frame = len(snaps) - 1
    if peak == "ds":
        snaps = snaps[: ds_frame + 1]

    mirror = np.array([1.0, -1.0, 1.0])
    X = np.concatenate([X_half, X_half * mirror])
    faces = np.concatenate([faces_half, faces_half[:, ::-1] + n_half])
    xs, fields = [], []
    for _, s in snaps:
        x_half = s["x_all"]
        xs.append(np.concatenate([x_half, x_half * mirror]))
        if criterion == "active":
            value = (lump.T @ s["active"].astype(float)) / weight
            level = 0.5
        else:
            value = -(z_plane - x_half[:, 2])  # -gap: contact where -gap >= -tol
            level = -gap_tol
        fields.append(np.concatenate([value, value]))

    history = _read_history(folder / "history.csv") if (folder / "history.csv").is_file() else []
    steps = np.array([n for n, _ in snaps])
    d = np.array([float(s["d"]) for _, s in snaps])
    node_set = {c: np.full(len(snaps), np.nan) for c in NODE_SET_COLUMNS}
    area = np.full(len(snaps), np.nan)
    for k, n in enumerate(steps):
        if 1 <= n <= len(history):
            row = history[n - 1]
            if abs(float(row["d"]) - d[k]) > 1e-12 * max(1.0, abs(d[k])) + 1e-15:
                raise InputError("history.csv", f"row {n} d = {row['d']}", f"d = {d[k]} of step_{n:04d}.npz")
            for c in NODE_SET_COLUMNS:
                node_set[c][k] = float(row[c])
            area[k] = float(row["A"])
    node_set["in_plane"] = node_set["dil"] + node_set["comp"]
    return SimulatedRun(folder=folder, X=X, faces=faces, x=np.array(xs), field=np.array(fields), level=level,
                        criterion=criterion, steps=steps, t=np.array([float(s["t"]) for _, s in snaps]), d=d,
                        plate=np.array([np.asarray(s["plate"], float)[:2] for _, s in snaps]),
                        ds_frame=min(ds_frame, len(snaps) - 1), node_set=node_set, history_area=area,
                        z_plane=z_plane, at_step=np.ones(len(snaps), bool))


# --------------------------------------------------------------------------- continuum split


def continuum_split(run: SimulatedRun, quadrature: int = 12) -> dict:
    """Mechanism split (F,) of the continuous contact field (the infinite-tracer limit).

    Midpoint quadrature (``quadrature``^2 points per face) of the projected
    area elements of frame 0 and frame k over the sets {in contact at 0 and
    not at k} (lift), {at k and not at 0} (lay) and {both} (in-plane), as in
    theory.md section 6 with the material points in place of the nodes.
    """
    u = (np.arange(quadrature) + 0.5) / quadrature
    xi, eta = np.meshgrid(u, u, indexing="ij")
    xi, eta = xi.ravel(), eta.ravel()
    shape = bilinear(xi, eta)
    d_xi, d_eta = bilinear_gradients(xi, eta)
    faces = run.faces[(run.field[:, run.faces] >= run.level).any(axis=(0, 2))]

    def jacobian(frame):
        c = run.x[frame][faces][..., :2]  # (nf, 4, 2)
        a = np.einsum("qc,fcd->fqd", d_xi, c)
        b = np.einsum("qc,fcd->fqd", d_eta, c)
        return np.abs(a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]) / quadrature**2

    w0 = jacobian(0)
    g0 = np.einsum("qc,fc->fq", shape, run.field[0][faces]) >= run.level
    a0 = float((w0 * g0).sum())
    out = {k: np.zeros(run.n_frames) for k in ("lift", "lay", "in_plane", "dil", "comp", "total")}
    out["A0_m2"] = a0
    for k in range(run.n_frames):
        wk = jacobian(k)
        gk = np.einsum("qc,fc->fq", shape, run.field[k][faces]) >= run.level
        both = g0 & gk
        change = np.where(both, wk - w0, 0.0)
        out["lift"][k] = -float((w0 * (g0 & ~gk)).sum()) / a0
        out["lay"][k] = float((wk * (gk & ~g0)).sum()) / a0
        out["in_plane"][k] = float(change.sum()) / a0
        out["dil"][k] = float(change[change > 0].sum()) / a0
        out["comp"][k] = float(change[change < 0].sum()) / a0
        out["total"][k] = float((wk * gk).sum()) / a0 - 1.0
    return out


# --------------------------------------------------------------------------- camera geometry


@dataclass(frozen=True)
class CameraOptions:
    """How the frames are drawn (px unless stated)."""

    pixel_size: float = 7.7e-6  # m
    tracer_radius_px: float = 2.0
    blur_sigma_px: float = 0.7
    noise_sigma: float = 0.02  # grey levels in [0, 1] (about 5 of 255)
    impulse_fraction: float = 0.0
    margin_px: int = 15  # around the contact
    marker_radius_px: float = 5.0
    levels: ImageLevels = ImageLevels()
    subdivision: int = 8


@dataclass
class FrameGeometry:
    """Per-frame contact of a run drawn in the camera's pixels (lab frame).

    Pixel (x, y) = ((x_m - origin_m[0]) / p, (y_m - origin_m[1]) / p), pixel
    centres at integers. ``regions_px`` the (Multi)Polygons, ``contours`` the
    exterior ring (M, 2) of the largest part, ``coverage`` (F, rows, cols),
    ``marker_xy`` (F, 2) the glass marker's centre, ``glass_shift`` (F, 2) px.
    """

    run: SimulatedRun
    options: CameraOptions
    origin_m: np.ndarray
    shape: tuple[int, int]
    crop: Box
    marker_box: Box
    regions_px: list
    contours: list
    coverage: np.ndarray
    marker_xy: np.ndarray

    @property
    def glass_shift(self) -> np.ndarray:
        return self.run.plate / self.options.pixel_size

    def to_px(self, xy_m: np.ndarray) -> np.ndarray:
        return (np.asarray(xy_m)[..., :2] - self.origin_m) / self.options.pixel_size

    @property
    def area_px(self) -> np.ndarray:
        return np.array([r.area for r in self.regions_px])


def frame_geometry(run: SimulatedRun, options: CameraOptions = CameraOptions()) -> FrameGeometry:
    """Contact regions, image size, crop and marker of every frame of ``run``."""
    p = options.pixel_size
    regions = [run.region(k, options.subdivision) for k in range(run.n_frames)]
    if regions[0].is_empty:
        raise InputError("run", str(run.folder), "a contact at d = 0 (no node in contact in the first frame)")
    x0, y0, x1, y1 = shapely.union_all(regions).bounds
    band = int(2 * options.marker_radius_px + 20)  # marker band above the contact
    m = options.margin_px
    origin = np.array([x0 - m * p, y0 - (m + band) * p])
    travel = float(np.abs(run.plate[:, 0]).max()) / p
    cols = max(int(math.ceil((x1 - x0) / p)) + 2 * m + 1, int(travel + 4 * options.marker_radius_px + 12))
    rows = int(math.ceil((y1 - y0) / p)) + 2 * m + band + 1
    transform = [1 / p, 0.0, 0.0, 1 / p, -origin[0] / p, -origin[1] / p]
    regions_px = [shapely.affinity.affine_transform(r, transform) for r in regions]
    coverage = np.array([sampled_coverage(r, (rows, cols)) for r in regions_px])
    contours = [np.asarray(_largest_part(r).exterior.coords) if not r.is_empty else np.empty((0, 2))
                for r in regions_px]
    crop = Box(max(0, m // 2), band, cols - m // 2, rows)
    direction = 1.0 if run.plate[-1, 0] >= 0 else -1.0
    start_x = 2 * options.marker_radius_px + 3 if direction > 0 else cols - 2 * options.marker_radius_px - 4
    marker_xy = np.column_stack([start_x + run.plate[:, 0] / p, np.full(run.n_frames, band / 2 - 1.0)])
    marker_box = Box(0, 0, cols, band - 4)
    return FrameGeometry(run=run, options=options, origin_m=origin, shape=(rows, cols), crop=crop,
                         marker_box=marker_box, regions_px=regions_px, contours=contours, coverage=coverage,
                         marker_xy=marker_xy)


# --------------------------------------------------------------------------- tracers


@dataclass
class TracerSample:
    """Tracers as material points (face, xi, eta) with their image positions and contact state."""

    face: np.ndarray
    xi: np.ndarray
    eta: np.ndarray
    xy_px: np.ndarray  # (F, N, 2) lab-frame image positions
    in_contact: np.ndarray  # (F, N) material point in contact
    density_ref: float  # tracers per m^2 of reference area

    @property
    def n_initial(self) -> int:
        return int(self.in_contact[0].sum())


def _face_areas(X: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(3-D reference area (nf,), an upper bound of |X_xi x X_eta| per face (nf,))."""
    g = np.array([0.5 - 0.5 / math.sqrt(3), 0.5 + 0.5 / math.sqrt(3)])
    u = np.linspace(0.0, 1.0, 3)
    xi, eta = (np.meshgrid(g, g, indexing="ij")[i].ravel() for i in range(2))
    xs, es = (np.meshgrid(u, u, indexing="ij")[i].ravel() for i in range(2))

    def jac(a, b):
        d_xi, d_eta = bilinear_gradients(a, b)
        t1 = np.einsum("qc,fcd->fqd", d_xi, X[faces])
        t2 = np.einsum("qc,fcd->fqd", d_eta, X[faces])
        return np.linalg.norm(np.cross(t1, t2), axis=2)

    return jac(xi, eta).mean(axis=1), 1.05 * jac(xs, es).max(axis=1)


def seed_tracers(run: SimulatedRun, count: int, rng: np.random.Generator, min_spacing_m: float = 0.0,
                 batch: int = 4096) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """(face, xi, eta, density) of random tracers, uniform per reference area.

    Candidates are drawn on the faces in contact in some frame (face chosen in
    proportion to its 3-D reference area, (xi, eta) by rejection against the
    area element) until exactly ``count`` of them lie in the d = 0 contact; all
    the candidates drawn on the way are kept, so the density is uniform over
    the seeded faces. ``min_spacing_m`` > 0: a candidate closer than that (in
    reference coordinates) to an accepted tracer is rejected (random
    sequential addition; InputError if the spacing cannot be reached).
    """
    if count < 1:
        raise InputError("count", count, "an integer >= 1 (tracers in the initial contact)")
    seeded = np.flatnonzero((run.field[:, run.faces] >= run.level).any(axis=(0, 2)))
    area, bound = _face_areas(run.X, run.faces[seeded])
    prob = area / area.sum()
    faces, xis, etas = [], [], []
    inside = drawn = 0
    cells: dict = {}
    while inside < count:
        f = rng.choice(len(seeded), size=batch, p=prob)
        a, b = rng.random(batch), rng.random(batch)
        d_xi, d_eta = bilinear_gradients(a, b)
        nodes = run.X[run.faces[seeded[f]]]
        jac = np.linalg.norm(np.cross(np.einsum("qc,qcd->qd", d_xi, nodes), np.einsum("qc,qcd->qd", d_eta, nodes)),
                             axis=1)
        keep = rng.random(batch) * bound[f] <= jac
        f, a, b = seeded[f[keep]], a[keep], b[keep]
        pos, _ = run.face_values(f, a, b)
        _, g0 = run.face_values(f, a, b, frame=0)
        in0 = g0 >= run.level
        for i in range(len(f)):
            drawn += 1
            if min_spacing_m > 0:
                key = tuple(np.floor(pos[i] / min_spacing_m).astype(int))
                near = [q for dx in (-1, 0, 1) for dy in (-1, 0, 1) for dz in (-1, 0, 1)
                        for q in cells.get((key[0] + dx, key[1] + dy, key[2] + dz), ())]
                if near and np.min(np.linalg.norm(np.array(near) - pos[i], axis=1)) < min_spacing_m:
                    if drawn > 200 * count:
                        raise InputError("min_spacing_m", min_spacing_m,
                                         f"a spacing that leaves room for {count} tracers in the initial contact")
                    continue
                cells.setdefault(key, []).append(pos[i])
            faces.append(f[i])
            xis.append(a[i])
            etas.append(b[i])
            inside += int(in0[i])
            if inside == count:
                break
    seeded_area = float(area.sum())
    return np.array(faces), np.array(xis), np.array(etas), len(faces) / seeded_area


def follow_tracers(geometry: FrameGeometry, face, xi, eta, density: float = float("nan")) -> TracerSample:
    """Image positions and contact state of the material points through the frames."""
    run = geometry.run
    xy = np.empty((run.n_frames, len(face), 2))
    state = np.empty((run.n_frames, len(face)), dtype=bool)
    for k in range(run.n_frames):
        pos, value = run.face_values(face, xi, eta, frame=k)
        xy[k] = geometry.to_px(pos)
        state[k] = value >= run.level
    return TracerSample(face=np.asarray(face), xi=np.asarray(xi), eta=np.asarray(eta), xy_px=xy,
                        in_contact=state, density_ref=density)


def render(geometry: FrameGeometry, sample: TracerSample, seed: int | None = 0) -> np.ndarray:
    """8-bit frames (F, rows, cols) of the sample as the camera sees it."""
    o = geometry.options
    return camera_sequence(geometry.coverage, sample.xy_px, sample.in_contact, marker_xy=geometry.marker_xy,
                           tracer_radius_px=o.tracer_radius_px, marker_radius_px=o.marker_radius_px,
                           levels=o.levels, blur_sigma_px=o.blur_sigma_px, noise_sigma=o.noise_sigma,
                           impulse_fraction=o.impulse_fraction, seed=seed)


# --------------------------------------------------------------------------- estimates


def pipeline_settings(geometry: FrameGeometry, on_jump: str = "drop", max_jump_px: float = 3.0) -> TracerSettings:
    """Pipeline settings for the rendered frames (peak = last frame; fps from the mean step of d)."""
    run = geometry.run
    step = float(np.mean(np.diff(run.d))) if run.n_frames > 1 else 1.0
    velocity = 1.0e-4
    fps = velocity / step if step > 0 else 1.0
    return TracerSettings(pixel_size=geometry.options.pixel_size, fps=fps, velocity=velocity, crop=geometry.crop,
                          marker=geometry.marker_box, peak_frame=run.n_frames - 1, on_jump=on_jump,
                          max_jump_px=max_jump_px)


def image_estimate(frames: np.ndarray, settings: TracerSettings) -> TracerRun:
    """The pipeline (theory.md section 9, steps 1-6) on rendered frames."""
    return run_pipeline(frames, settings)


def truncated(tracer_run: TracerRun) -> TracerRun:
    """The same TracerRun with the jump filter's ``truncate`` policy instead of ``drop``.

    Tracking does not depend on the policy and ``drop`` leaves the positions
    untouched, so the jumping trajectories are cut before their first jump here.
    """
    settings = tracer_run.settings
    out = []
    for tracks in (tracer_run.forward, tracer_run.backward):
        order = np.arange(tracks.start_frame, tracks.end_frame + tracks.direction, tracks.direction)
        xy = tracks.xy.copy()
        cut, kept = jump_filter(xy[order], settings.max_jump_px, "truncate")
        xy[order] = cut
        out.append(Tracks(xy=xy, widths=tracks.widths, kept=kept, start_frame=tracks.start_frame,
                          end_frame=tracks.end_frame, direction=tracks.direction))
    return dataclasses.replace(tracer_run, forward=out[0], backward=out[1],
                               settings=dataclasses.replace(settings, on_jump="truncate"))


def _exact_tracks(present: np.ndarray, xy: np.ndarray, start: int, stop: int) -> Tracks:
    """Tracks of the tracers visible in ``start``, followed while continuously visible up to ``stop``."""
    n_frames = present.shape[0]
    step = 1 if stop >= start else -1
    order = list(range(start, stop + step, step))
    ids = np.flatnonzero(present[start])
    alive = np.cumprod(present[order][:, ids], axis=0).astype(bool)
    out = np.full((n_frames, len(ids), 2), np.nan)
    out[order] = np.where(alive[..., None], xy[order][:, ids], np.nan)
    return Tracks(xy=out, widths=np.ones((len(ids), 2), dtype=int), kept=np.ones(len(ids), bool),
                  start_frame=start, end_frame=stop, direction=step)


def ideal_run(geometry: FrameGeometry, sample: TracerSample, settings: TracerSettings) -> TracerRun:
    """A TracerRun of the exact tracers (positions, visibility), contours, areas and glass shift."""
    peak = geometry.run.n_frames - 1
    crop = geometry.crop
    masks = geometry.coverage[:, crop.y0:crop.y1, crop.x0:crop.x1] >= 0.5
    return TracerRun(settings=settings, frame_names=[f"#{k}" for k in range(peak + 1)], level=float("nan"),
                     origin=(crop.x0, crop.y0), contact_masks=masks, area_px=geometry.area_px,
                     contours=geometry.contours, glass_shift=geometry.glass_shift, marker_xy=None,
                     forward=_exact_tracks(sample.in_contact, sample.xy_px, 0, peak),
                     backward=_exact_tracks(sample.in_contact, sample.xy_px, peak, 0), peak_frame=peak)


def estimates_at(analysis: TracerAnalysis, frame: int) -> dict:
    """Lift, lay, in-plane (and dil, comp, total) of an analysis at ``frame``."""
    c = analysis.curves
    return {"lift": float(c.lifting[frame]), "lay": float(c.laying[frame]), "in_plane": float(c.in_plane[frame]),
            "dil": float(c.dilation[frame]), "comp": float(c.compression[frame]), "total": float(c.total[frame])}


def max_step_px(sample: TracerSample) -> float:
    """Largest image-frame step (px) of a tracer in contact in two consecutive frames."""
    both = sample.in_contact[1:] & sample.in_contact[:-1]
    steps = np.linalg.norm(np.diff(sample.xy_px, axis=0), axis=2)
    return float(steps[both].max()) if both.any() else 0.0


METHODS = {"image": "images + pipeline (drop jumps)", "image_truncate": "images + pipeline (truncate jumps)",
           "ideal": "exact tracers (sampling only)"}


@dataclass
class SampleResult:
    """One (count, seed) sample: per method the estimates at the peak frame, tracer counts and curves."""

    count: int
    seed: int
    density_mm2: float  # tracers per mm^2 of the d = 0 contact
    estimates: dict  # method -> {lift, lay, in_plane, dil, comp, total}
    tracers: dict  # method -> {frame0, kept, lifted, laid, survivors, lost}
    curves: dict = field(repr=False, default_factory=dict)  # method -> MechanismCurves
    frames: np.ndarray | None = field(repr=False, default=None)
    sample: TracerSample | None = field(repr=False, default=None)


def _tracer_counts(tracer_run: TracerRun, analysis: TracerAnalysis) -> dict:
    return {"frame0": int(tracer_run.forward.xy.shape[1]), "kept": int(tracer_run.forward.kept.sum()),
            "lifted": len(analysis.lifted.tracer), "laid": len(analysis.laid.tracer),
            "survivors": len(analysis.delaunay.tracer), "lost": len(analysis.lost_forward)}


def run_sample(geometry: FrameGeometry, count: int, seed: int, *, min_spacing_m: float = 0.0,
               max_jump_px: float = 3.0, keep_frames: bool = False, a0_m2: float | None = None) -> SampleResult:
    """Seed ``count`` tracers (random ``seed``), render, run the pipeline (both jump policies) and
    the ideal analysis; estimates at the last (peak) frame."""
    rng = np.random.default_rng(seed)
    face, xi, eta, density = seed_tracers(geometry.run, count, rng, min_spacing_m)
    sample = follow_tracers(geometry, face, xi, eta, density)
    frames = render(geometry, sample, seed=seed + 1_000_003)
    settings = pipeline_settings(geometry, "drop", max_jump_px)
    peak = geometry.run.n_frames - 1
    image_run = image_estimate(frames, settings)
    runs = {"image": image_run, "image_truncate": truncated(image_run),
            "ideal": ideal_run(geometry, sample, settings)}
    analyses = {m: analyse(r) for m, r in runs.items()}
    if a0_m2 is None:
        a0_m2 = geometry.area_px[0] * geometry.options.pixel_size**2
    return SampleResult(
        count=count, seed=seed, density_mm2=count / (a0_m2 * 1e6),
        estimates={m: estimates_at(a, peak) for m, a in analyses.items()},
        tracers={m: _tracer_counts(runs[m], a) for m, a in analyses.items()},
        curves={m: a.curves for m, a in analyses.items()},
        frames=frames if keep_frames else None, sample=sample if keep_frames else None)


def summarise(results: list[SampleResult], run: SimulatedRun, continuum: dict) -> list[dict]:
    """Rows per (count, method, mechanism): mean, std over seeds, bias = mean - node set at the
    peak frame (d_s), the continuum (infinite-tracer) value and the mean tracer counts."""
    peak = run.n_frames - 1
    rows = []
    for count in sorted({r.count for r in results}):
        group = [r for r in results if r.count == count]
        for method in METHODS:
            for mech in MECHANISMS + ("dil", "comp", "total"):
                values = np.array([r.estimates[method][mech] for r in group])
                node = float(run.node_set[mech][peak])
                rows.append({
                    "count": count, "density_per_mm2": float(np.mean([r.density_mm2 for r in group])),
                    "method": method, "mechanism": mech, "n_seeds": len(group),
                    "mean": float(values.mean()),
                    "std": float(values.std(ddof=1)) if len(values) > 1 else float("nan"),
                    "node_set": node, "bias": float(values.mean() - node),
                    "continuum": float(continuum[mech][peak]),
                    "tracers_frame0": float(np.mean([r.tracers[method]["frame0"] for r in group])),
                    "tracers_kept": float(np.mean([r.tracers[method]["kept"] for r in group])),
                    "lifted": float(np.mean([r.tracers[method]["lifted"] for r in group])),
                    "survivors": float(np.mean([r.tracers[method]["survivors"] for r in group])),
                    "d_s_m": run.d_s})
    return rows


# --------------------------------------------------------------------------- figures


def plot_bias(rows: list[dict], path, title: str = "", resolved_fraction: float = 0.25) -> Path:
    """Bias (mean - node set at d_s) with +-1 std bars against tracer density, per mechanism.

    Counts where the pipeline detects fewer than ``resolved_fraction`` of the
    seeded tracers in frame 0 (merged into clusters) are shaded; image points
    beyond the axis range are drawn on its edge with their value.
    """
    from matplotlib.figure import Figure
    from matplotlib.ticker import FixedFormatter, FixedLocator, NullLocator

    names = {"lift": "lifting", "lay": "laying", "in_plane": "in-plane (dil. + comp.)"}
    styles = {"image": ("o-", "C3"), "image_truncate": ("^-", "C1"), "ideal": ("s--", "C0")}
    fig = Figure(figsize=(13.5, 8.0), layout="constrained")
    grid = fig.subplots(2, 3, sharex=True, gridspec_kw={"height_ratios": [1.4, 1]})
    axes, std_axes = grid[0], grid[1]
    image_rows = {r["count"]: r for r in rows if r["method"] == "image" and r["mechanism"] == "lift"}
    unresolved = sorted(c for c, r in image_rows.items() if r["tracers_frame0"] < resolved_fraction * c)
    for ax, mech in zip(axes, MECHANISMS):
        sel_all = [r for r in rows if r["mechanism"] == mech]
        if not sel_all:
            continue
        shown = [abs(r["bias"]) + (r["std"] if np.isfinite(r["std"]) else 0.0) for r in sel_all
                 if np.isfinite(r["bias"]) and (r["method"] == "ideal" or r["count"] not in unresolved)]
        limit = 1.25 * max(shown + [abs(sel_all[0]["continuum"] - sel_all[0]["node_set"]), 0.005])
        for method, label in METHODS.items():
            sel = [r for r in sel_all if r["method"] == method
                   and (method == "ideal" or r["count"] not in unresolved)]
            if not sel:
                continue
            style, colour = styles[method]
            dens = np.array([r["density_per_mm2"] for r in sel])
            bias = np.array([r["bias"] for r in sel])
            std = np.array([r["std"] for r in sel])
            ax.errorbar(dens, np.clip(bias, -limit, limit), yerr=np.where(np.abs(bias) > limit, 0.0, std),
                        fmt=style, color=colour, capsize=3, ms=4, label=label)
            if np.any(std > 0):
                std_ax = std_axes[list(MECHANISMS).index(mech)]
                std_ax.plot(dens[std > 0], std[std > 0], style, color=colour, ms=4, label=label)
            for x, y in zip(dens, bias):
                if np.isfinite(y) and abs(y) > limit:
                    ax.annotate(f"{y:+.2f}", (x, np.sign(y) * limit), xytext=(3, -10 * np.sign(y)),
                                textcoords="offset points", fontsize=7, color=colour)
        ref = sel_all[0]
        area_mm2 = ref["count"] / ref["density_per_mm2"]
        ax.set_xscale("log")
        if unresolved:
            ax.axvspan(0.8 * min(unresolved) / area_mm2, 1.25 * max(unresolved) / area_mm2, color="0.9", zorder=0,
                       label=f"images: < {resolved_fraction:.0%} of the tracers resolved (not drawn)")
        ax.axhline(ref["continuum"] - ref["node_set"], color="0.4", ls=":", label="continuum limit - node set")
        top = ax.secondary_xaxis("top", functions=(lambda x, a=area_mm2: x * a, lambda n, a=area_mm2: n / a))
        counts = sorted({r["count"] for r in sel_all})
        top.xaxis.set_major_locator(FixedLocator(counts))
        top.xaxis.set_minor_locator(NullLocator())
        top.xaxis.set_major_formatter(FixedFormatter([str(c) for c in counts]))
        top.set_xlabel("tracers N seeded in the d = 0 contact", fontsize="small")
        ax.set_title(f"{names[mech]}; node set at d$_s$ {ref['node_set']:+.3f}", fontsize="medium")
        ax.set_ylim(-limit, limit)
        ax.axhline(0.0, color="k", lw=0.5)
    for std_ax, mech in zip(std_axes, MECHANISMS):
        sel = [r for r in rows if r["mechanism"] == mech and r["method"] == "ideal" and r["std"] > 0]
        if sel:  # N^-3/4 guide: Voronoi error of a curve, sqrt(L/s) s^2 / A_0 with s ~ N^-1/2
            dens = np.array([r["density_per_mm2"] for r in sel])
            std_ax.plot(dens, sel[0]["std"] * (dens / dens[0]) ** -0.75, ":", color="0.5", label="~ N$^{-3/4}$")
            std_ax.plot(dens, sel[0]["std"] * (dens / dens[0]) ** -0.5, "-.", color="0.7", label="~ N$^{-1/2}$")
        std_ax.set_yscale("log")
        std_ax.set_xlabel("tracer density (1/mm$^2$ of the d = 0 contact)")
        std_ax.grid(True, which="both", lw=0.3, alpha=0.5)
    std_axes[0].set_ylabel("scatter at d$_s$: std over seeds")
    std_axes[0].legend(fontsize="x-small", loc="lower left")
    axes[0].set_ylabel("bias at d$_s$, fraction of A$_0$ (bars: 1 std over seeds)")
    axes[0].legend(fontsize="x-small", loc="best")
    if title:
        fig.suptitle(title)
    fig.savefig(path, dpi=120)
    return Path(path)


def read_bias_csv(path) -> list[dict]:
    """Rows of a bias.csv written by the driver (numbers as floats, count as int)."""
    import csv

    with open(path, newline="") as handle:
        rows = list(csv.DictReader(handle))
    for r in rows:
        for k, v in r.items():
            if k in ("method", "mechanism", "tag"):
                continue
            r[k] = int(v) if k in ("count", "n_seeds") else float(v)
    return rows


def plot_frames_example(geometry: FrameGeometry, result: SampleResult, path, title: str = "") -> Path:
    """Three rendered frames (d = 0, mid, d_s) and the mechanism curves of one sample vs the node set."""
    from matplotlib.figure import Figure

    run = geometry.run
    peak = run.n_frames - 1
    steps = run.step_frames
    frames = [0, int(steps[len(steps) // 2]), peak]
    fig = Figure(figsize=(16, 4.3), layout="constrained")
    axes = fig.subplots(1, 4, gridspec_kw={"width_ratios": [1, 1, 1, 1.35]})
    p_mm = geometry.options.pixel_size * 1e3
    rows, cols = geometry.shape
    extent = [-0.5 * p_mm, (cols - 0.5) * p_mm, (rows - 0.5) * p_mm, -0.5 * p_mm]
    for ax, k in zip(axes[:3], frames):
        ax.imshow(result.frames[k], cmap="gray", vmin=0, vmax=255, extent=extent, interpolation="nearest")
        ax.set_title(f"frame {k}, d = {run.d[k] * 1e3:.3f} mm", fontsize="medium")
        ax.set_xlabel("x (mm, camera fixed to the lab)")
    axes[0].set_ylabel("y (mm)")
    ax = axes[3]
    d_mm = run.d * 1e3
    colours = {"lift": "C0", "lay": "C1", "in_plane": "C2"}
    attr = {"lift": "lifting", "lay": "laying", "in_plane": "in_plane"}
    for mech in MECHANISMS:
        ax.plot(d_mm[steps], run.node_set[mech][steps], "-", color=colours[mech], lw=2.5, alpha=0.6,
                label=f"{mech}: node set")
        ax.plot(d_mm[steps], getattr(result.curves["image"], attr[mech])[steps], "o", color=colours[mech], ms=3,
                label=f"{mech}: images (drop jumps)")
        ax.plot(d_mm, getattr(result.curves["ideal"], attr[mech]), "--", color=colours[mech], lw=1,
                label=f"{mech}: exact tracers")
    ax.axhline(0, color="k", lw=0.5)
    ax.set_xlabel("plate displacement d (mm)")
    ax.set_ylabel("area change / A$_0$")
    ax.legend(fontsize="x-small", ncol=1)
    t = result.tracers["image"]
    ax.set_title(f"N = {result.count} seeded (seed {result.seed}): {t['frame0']} detected, {t['kept']} kept",
                 fontsize="medium")
    if title:
        fig.suptitle(title)
    fig.savefig(path, dpi=80)
    return Path(path)
