"""Synthetic tracer image sequences with known answers.

The renderer draws, per frame, an arbitrary contact region (shapely polygon,
vertex array or mask) dark on a lighter background, bright tracer discs
seen only through the contact, and a dark glass marker, with optional
Gaussian and impulse noise. It is meant both for tests and for "virtual
experiments" that render frames from simulated contact regions and tracer
positions.

Conventions as in :mod:`.pipeline`: (x, y) = (column, row) px, pixel centres
at integers. A tracer is visible only while its whole disc is in contact
(centre at least ``radius + margin`` inside the contact boundary), so it
appears and disappears at a well-defined frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import shapely
import shapely.affinity
from scipy import ndimage as ndi
from scipy.stats import qmc
from shapely.geometry import Polygon
from skimage.util import img_as_ubyte, img_as_uint

from ..errors import InputError
from .pipeline import SQUARE_3x3, Box


@dataclass(frozen=True)
class ImageLevels:
    """Grey levels in [0, 1] of the rendered phases."""

    contact: float = 0.25
    background: float = 0.6
    tracer: float = 0.9
    marker: float = 0.05


def _as_polygonal(contact):
    """Shapely geometry from a polygon or an (M, 2) vertex array; masks are returned as arrays."""
    if isinstance(contact, shapely.Geometry):
        return contact
    array = np.asarray(contact)
    if array.ndim == 2 and array.shape[1] == 2 and array.dtype != bool and len(array) >= 3:
        return Polygon(array)
    return array


def contact_coverage(contact, shape: tuple[int, int]) -> np.ndarray:
    """Fraction (rows, cols) of each pixel's square covered by ``contact``.

    ``contact``: shapely (Multi)Polygon or (M, 2) vertices, in (x, y) px
    (coverage exact: pixel squares along the boundary are intersected with
    the polygon); or a bool/float mask of ``shape`` (returned as float).
    """
    contact = _as_polygonal(contact)
    if not isinstance(contact, shapely.Geometry):
        if contact.shape != tuple(shape):
            raise InputError("contact mask", f"shape {contact.shape}", f"the frame shape {tuple(shape)}")
        return np.clip(contact.astype(float), 0.0, 1.0)
    contact = shapely.make_valid(contact)
    shapely.prepare(contact)
    rows, cols = np.indices(shape)
    inside = shapely.contains_xy(contact, cols.ravel(), rows.ravel()).reshape(shape)
    band = ndi.binary_dilation(inside, SQUARE_3x3) & ~ndi.binary_erosion(inside, SQUARE_3x3, border_value=1)
    coverage = inside.astype(float)
    x, y = cols[band], rows[band]
    squares = shapely.box(x - 0.5, y - 0.5, x + 0.5, y + 0.5)
    coverage[band] = shapely.area(shapely.intersection(squares, contact))
    return coverage


def disc_coverage(shape: tuple[int, int], centres_xy: np.ndarray, radius_px: float) -> np.ndarray:
    """Anti-aliased coverage (rows, cols) of discs of ``radius_px`` at ``centres_xy`` (N, 2).

    Per-pixel coverage clip(radius + 1/2 - distance, 0, 1); overlaps take the maximum.
    """
    coverage = np.zeros(shape)
    half = int(np.ceil(radius_px)) + 2
    offsets = np.arange(-half, half + 1)
    for x, y in np.asarray(centres_xy, dtype=float).reshape(-1, 2):
        if not (np.isfinite(x) and np.isfinite(y)):
            continue
        cols = int(round(x)) + offsets
        rows = int(round(y)) + offsets
        cols, rows = cols[(cols >= 0) & (cols < shape[1])], rows[(rows >= 0) & (rows < shape[0])]
        if not len(cols) or not len(rows):
            continue
        dist = np.hypot(cols[None, :] - x, rows[:, None] - y)
        patch = np.clip(radius_px + 0.5 - dist, 0.0, 1.0)
        block = (slice(rows[0], rows[-1] + 1), slice(cols[0], cols[-1] + 1))
        coverage[block] = np.maximum(coverage[block], patch)
    return coverage


def tracer_visibility(contact, tracer_xy: np.ndarray, radius_px: float, margin_px: float = 1.5) -> np.ndarray:
    """(N,) bool: tracer centre at least ``radius_px + margin_px`` inside the contact."""
    tracer_xy = np.asarray(tracer_xy, dtype=float).reshape(-1, 2)
    finite = np.isfinite(tracer_xy).all(axis=1)
    visible = np.zeros(len(tracer_xy), dtype=bool)
    contact = _as_polygonal(contact)
    pts = tracer_xy[finite]
    if isinstance(contact, shapely.Geometry):
        inside = shapely.contains_xy(contact, pts[:, 0], pts[:, 1])
        depth = shapely.distance(contact.boundary, shapely.points(pts))
    else:
        mask = np.asarray(contact) > 0.5
        depth_map = ndi.distance_transform_edt(np.pad(mask, 1))[1:-1, 1:-1]
        cols = np.clip(np.rint(pts[:, 0]).astype(int), 0, mask.shape[1] - 1)
        rows = np.clip(np.rint(pts[:, 1]).astype(int), 0, mask.shape[0] - 1)
        depth = depth_map[rows, cols] - 0.5
        inside = depth > 0
    visible[finite] = inside & (depth >= radius_px + margin_px)
    return visible


def _as_image_dtype(frames: np.ndarray, dtype) -> np.ndarray:
    """Frames in [0, 1] as ``dtype``: 8/16-bit integer images (skimage scaling) or floats."""
    if dtype == np.uint8:
        return img_as_ubyte(frames)
    if dtype == np.uint16:
        return img_as_uint(frames)
    return frames.astype(dtype)


def render_frame(shape: tuple[int, int], contact, tracer_xy: np.ndarray, *, tracer_radius_px: float = 2.0,
                 visible: np.ndarray | None = None, marker_xy=None, marker_radius_px: float = 5.0,
                 levels: ImageLevels = ImageLevels(), noise_sigma: float = 0.0, impulse_fraction: float = 0.0,
                 rng: np.random.Generator | None = None,
                 visibility_margin_px: float = 1.5) -> np.ndarray:
    """One grey frame (rows, cols) in [0, 1].

    ``contact`` as in :func:`contact_coverage`; ``tracer_xy`` (N, 2) px (NaN =
    absent); ``visible`` (N,) overrides :func:`tracer_visibility`; tracers are
    drawn through the contact only. ``impulse_fraction`` of the pixels are set
    to 0 or 1 (salt and pepper) after the Gaussian noise of ``noise_sigma``.
    """
    tracer_xy = np.asarray(tracer_xy, dtype=float).reshape(-1, 2)
    in_contact = contact_coverage(contact, shape)
    if visible is None:
        visible = tracer_visibility(contact, tracer_xy, tracer_radius_px, visibility_margin_px)
    return camera_frame(in_contact, tracer_xy, visible, tracer_radius_px=tracer_radius_px, marker_xy=marker_xy,
                        marker_radius_px=marker_radius_px, levels=levels, noise_sigma=noise_sigma,
                        impulse_fraction=impulse_fraction, rng=rng)


def sequence_visibility(contacts, tracer_xy: np.ndarray, radius_px: float, margin_px: float = 1.5) -> np.ndarray:
    """(F, N) visibility of tracers ``tracer_xy`` (F, N, 2) through per-frame ``contacts``."""
    return np.array([tracer_visibility(c, xy, radius_px, margin_px) for c, xy in zip(contacts, tracer_xy)])


def render_sequence(shape: tuple[int, int], contacts, tracer_xy: np.ndarray, *, marker_xy: np.ndarray | None = None,
                    visible: np.ndarray | None = None, tracer_radius_px: float = 2.0, marker_radius_px: float = 5.0,
                    levels: ImageLevels = ImageLevels(), noise_sigma: float = 0.0, impulse_fraction: float = 0.0,
                    seed: int | None = 0, visibility_margin_px: float = 1.5,
                    dtype=np.uint8) -> np.ndarray:
    """Frames (F, rows, cols) from per-frame contacts, tracer positions (F, N, 2) and marker positions (F, 2).

    ``dtype``: np.uint8, np.uint16 or float (in [0, 1]).
    """
    tracer_xy = np.asarray(tracer_xy, dtype=float)
    n_frames = len(contacts)
    if tracer_xy.shape[0] != n_frames or (marker_xy is not None and len(marker_xy) != n_frames):
        raise InputError("tracer_xy/marker_xy", f"{tracer_xy.shape[0]} frames", f"one entry per contact ({n_frames})")
    rng = np.random.default_rng(seed)
    frames = np.stack([
        render_frame(shape, contacts[k], tracer_xy[k], tracer_radius_px=tracer_radius_px,
                     visible=None if visible is None else visible[k],
                     marker_xy=None if marker_xy is None else marker_xy[k], marker_radius_px=marker_radius_px,
                     levels=levels, noise_sigma=noise_sigma, impulse_fraction=impulse_fraction, rng=rng,
                     visibility_margin_px=visibility_margin_px)
        for k in range(n_frames)])
    return _as_image_dtype(frames, dtype)


def ellipse_polygon(centre_xy, semi_axes_px, n_vertices: int = 720) -> Polygon:
    """Axis-aligned ellipse polygon (x, y px)."""
    angle = np.linspace(0.0, 2 * np.pi, n_vertices, endpoint=False)
    return Polygon(np.column_stack([centre_xy[0] + semi_axes_px[0] * np.cos(angle),
                                    centre_xy[1] + semi_axes_px[1] * np.sin(angle)]))


@dataclass
class SyntheticExperiment:
    """A rendered sequence with its known answers (all image-frame px unless stated).

    Material (tracer) motion is affine: x = A_k X + b_k with
    A_k = I + s_k diag(strain), b_k = s_k (translation, 0) - s_k diag(strain) centre,
    s_k = k / (F - 1). Contact k is ``contacts[k]``; the marker moves at
    ``velocity`` along +x.
    """

    frames: np.ndarray  # (F, rows, cols) uint8
    contacts: list  # shapely polygons per frame
    tracer_xy: np.ndarray  # (F, N, 2) true tracer positions
    visible: np.ndarray  # (F, N) true visibility
    marker_xy: np.ndarray  # (F, 2)
    pixel_size: float  # m
    fps: float  # 1/s
    velocity: float  # m/s
    crop: Box
    marker_box: Box
    tracer_radius_px: float
    centre_xy: tuple[float, float]
    translation_px: float
    strain: tuple[float, float]
    ramp: np.ndarray = field(repr=False)  # (F,) s_k

    @property
    def glass_shift(self) -> np.ndarray:
        return self.marker_xy - self.marker_xy[0]

    @property
    def area_px(self) -> np.ndarray:
        return np.array([c.area for c in self.contacts])

    def material_map(self, frame: int) -> tuple[np.ndarray, np.ndarray]:
        """(A (2, 2), b (2,)) with x = A X + b from frame 0 to ``frame``."""
        s = self.ramp[frame]
        strain = np.diag(self.strain)
        matrix = np.eye(2) + s * strain
        offset = s * np.array([self.translation_px, 0.0]) - s * strain @ np.asarray(self.centre_xy)
        return matrix, offset

    def pull_back(self, geometry, frame: int):
        """Geometry of ``frame`` mapped back to frame-0 (material) positions."""
        matrix, offset = self.material_map(frame)
        inverse = np.linalg.inv(matrix)
        shift = -inverse @ offset
        return shapely.affinity.affine_transform(
            geometry, [inverse[0, 0], inverse[0, 1], inverse[1, 0], inverse[1, 1], shift[0], shift[1]])


def shrinking_disc_experiment(shape: tuple[int, int] = (240, 240), n_frames: int = 30, *, radius_px: float = 80.0,
                              final_semi_axes_px: tuple[float, float] = (75.0, 64.0), centre_shift_px: float = -5.0,
                              translation_px: float = 12.0, strain: tuple[float, float] = (-0.05, -0.10),
                              tracer_spacing_px: float = 13.0, tracer_radius_px: float = 2.0,
                              pixel_size: float = 7.7e-6, fps: float = 25.0, velocity: float = 1.0e-4,
                              noise_sigma: float = 0.03, impulse_fraction: float = 5e-4,
                              seed: int = 0) -> SyntheticExperiment:
    """A dark disc shrinking (linearly in time) to an ellipse while its tracers move affinely.

    The contact's centre moves by ``centre_shift_px`` along x; tracers
    translate by ``translation_px`` along x and strain by ``strain`` about the
    initial centre, so tracers leave the contact at the +x and +-y edges
    (lifted) and enter it at the -x edge (laid). The marker (radius 5 px)
    starts at (15, 16) px and moves at ``velocity``; its box is rows 0-29, so
    the contact must stay below row 32. The crop is the contacts' bounding
    box padded by 10 px.
    """
    rows, cols = shape
    centre = (cols / 2 + 5.0, rows / 2 + 5.0)
    ramp = np.linspace(0.0, 1.0, n_frames)
    semi_axes = np.column_stack([radius_px + ramp * (final_semi_axes_px[0] - radius_px),
                                 radius_px + ramp * (final_semi_axes_px[1] - radius_px)])
    contacts = [ellipse_polygon((centre[0] + s * centre_shift_px, centre[1]), ab) for s, ab in zip(ramp, semi_axes)]

    rng = np.random.default_rng(seed)
    side = 2 * (radius_px + 30.0)
    sampler = qmc.PoissonDisk(d=2, radius=tracer_spacing_px / side, seed=rng)
    seeds = (sampler.fill_space() - 0.5) * side + np.asarray(centre)
    seeds = seeds[np.hypot(*(seeds - centre).T) < radius_px + 25.0]

    x0, y0, x1, y1 = shapely.union_all(contacts).bounds
    crop = Box(max(0, int(x0) - 10), max(0, int(y0) - 10), min(cols, int(np.ceil(x1)) + 11),
               min(rows, int(np.ceil(y1)) + 11))
    step = velocity / (pixel_size * fps)  # marker px per frame
    marker_start = (15.0, 16.0)
    marker_box = Box(0, 0, min(cols, int(marker_start[0] + step * (n_frames - 1)) + 12), 30)
    experiment = SyntheticExperiment(
        frames=np.empty(0), contacts=contacts, tracer_xy=np.empty(0), visible=np.empty(0), marker_xy=np.empty(0),
        pixel_size=pixel_size, fps=fps, velocity=velocity, crop=crop,
        marker_box=marker_box, tracer_radius_px=tracer_radius_px, centre_xy=centre,
        translation_px=translation_px, strain=tuple(strain), ramp=ramp)
    maps = [experiment.material_map(k) for k in range(n_frames)]
    experiment.tracer_xy = np.stack([seeds @ matrix.T + offset for matrix, offset in maps])
    experiment.visible = sequence_visibility(contacts, experiment.tracer_xy, tracer_radius_px)
    experiment.marker_xy = np.column_stack([marker_start[0] + step * np.arange(n_frames),
                                            np.full(n_frames, marker_start[1])])
    experiment.frames = render_sequence(shape, contacts, experiment.tracer_xy, marker_xy=experiment.marker_xy,
                                        visible=experiment.visible, tracer_radius_px=tracer_radius_px,
                                        noise_sigma=noise_sigma, impulse_fraction=impulse_fraction,
                                        seed=seed + 1)
    return experiment


def camera_frame(in_contact: np.ndarray, tracer_xy: np.ndarray, visible: np.ndarray, *,
                 tracer_radius_px: float = 2.0, marker_xy=None, marker_radius_px: float = 5.0,
                 levels: ImageLevels = ImageLevels(), blur_sigma_px: float = 0.0, noise_sigma: float = 0.0,
                 impulse_fraction: float = 0.0, rng: np.random.Generator | None = None) -> np.ndarray:
    """One grey frame in [0, 1] from a precomputed contact coverage, with optical blur.

    As :func:`render_frame`, but ``in_contact`` is the (rows, cols) coverage
    (e.g. from :func:`contact_coverage`, computed once and reused for many
    tracer sets), ``visible`` (N,) is required, and the clean image is blurred
    with a Gaussian of ``blur_sigma_px`` before the noise is added.
    """
    rng = np.random.default_rng() if rng is None else rng
    shape = in_contact.shape
    tracer_xy = np.asarray(tracer_xy, dtype=float).reshape(-1, 2)
    image = levels.background * (1 - in_contact) + levels.contact * in_contact
    tracers = disc_coverage(shape, tracer_xy[np.asarray(visible, dtype=bool)], tracer_radius_px) * in_contact
    image = image * (1 - tracers) + levels.tracer * tracers
    if marker_xy is not None:
        marker = disc_coverage(shape, np.asarray(marker_xy, dtype=float), marker_radius_px)
        image = image * (1 - marker) + levels.marker * marker
    if blur_sigma_px > 0:
        image = ndi.gaussian_filter(image, blur_sigma_px, mode="nearest")
    if noise_sigma > 0:
        image = image + rng.normal(0.0, noise_sigma, shape)
    if impulse_fraction > 0:
        hit = rng.random(shape) < impulse_fraction
        image[hit] = rng.integers(0, 2, np.count_nonzero(hit)).astype(float)
    return np.clip(image, 0.0, 1.0)


def camera_sequence(coverages: np.ndarray, tracer_xy: np.ndarray, visible: np.ndarray, *,
                    marker_xy: np.ndarray | None = None, tracer_radius_px: float = 2.0,
                    marker_radius_px: float = 5.0, levels: ImageLevels = ImageLevels(),
                    blur_sigma_px: float = 0.0, noise_sigma: float = 0.0, impulse_fraction: float = 0.0,
                    seed: int | None = 0, dtype=np.uint8) -> np.ndarray:
    """Frames (F, rows, cols) from coverages (F, rows, cols), tracers (F, N, 2), visibility (F, N).

    :func:`camera_frame` per frame; ``dtype`` np.uint8, np.uint16 or float.
    """
    coverages = np.asarray(coverages, dtype=float)
    tracer_xy = np.asarray(tracer_xy, dtype=float)
    n_frames = len(coverages)
    if tracer_xy.shape[0] != n_frames or len(visible) != n_frames or (marker_xy is not None and len(marker_xy) != n_frames):
        raise InputError("tracer_xy/visible/marker_xy", f"{tracer_xy.shape[0]} frames",
                         f"one entry per coverage ({n_frames})")
    rng = np.random.default_rng(seed)
    frames = np.stack([
        camera_frame(coverages[k], tracer_xy[k], visible[k], tracer_radius_px=tracer_radius_px,
                     marker_xy=None if marker_xy is None else marker_xy[k], marker_radius_px=marker_radius_px,
                     levels=levels, blur_sigma_px=blur_sigma_px, noise_sigma=noise_sigma,
                     impulse_fraction=impulse_fraction, rng=rng)
        for k in range(n_frames)])
    return _as_image_dtype(frames, dtype)


def sampled_coverage(contact, shape: tuple[int, int], samples: int = 8) -> np.ndarray:
    """Fraction (rows, cols) of each pixel covered by ``contact``, by point sampling near the boundary.

    Same result as :func:`contact_coverage` within 1 / ``samples``^2 per
    boundary pixel, but fast for polygons with many vertices: pixels whose
    centre is inside and whose 3x3 neighbourhood is too are 1, those outside
    likewise 0, and the boundary band is sampled on a ``samples`` x
    ``samples`` grid of points (prepared ``contains_xy``).
    """
    contact = _as_polygonal(contact)
    if not isinstance(contact, shapely.Geometry):
        return contact_coverage(contact, shape)
    contact = shapely.make_valid(contact)
    shapely.prepare(contact)
    rows, cols = np.indices(shape)
    inside = shapely.contains_xy(contact, cols.ravel(), rows.ravel()).reshape(shape)
    band = ndi.binary_dilation(inside, SQUARE_3x3) & ~ndi.binary_erosion(inside, SQUARE_3x3, border_value=1)
    coverage = inside.astype(float)
    offsets = (np.arange(samples) + 0.5) / samples - 0.5
    ox, oy = (a.ravel() for a in np.meshgrid(offsets, offsets))
    x = (cols[band][:, None] + ox[None, :]).ravel()
    y = (rows[band][:, None] + oy[None, :]).ravel()
    coverage[band] = shapely.contains_xy(contact, x, y).reshape(-1, samples * samples).mean(axis=1)
    return coverage
