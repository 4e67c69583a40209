"""theory.md section 9, steps 1-6: contact segmentation and tracer tracking.

Conventions: pixel coordinates are (x, y) = (column, row) of the full frame
(the crop offset is added back), with pixel centres at integers; lengths in
px unless the name says ``_m`` (metres). The glass frame is the image frame
shifted by the glass marker's displacement since frame 0, so at frame 0 both
coincide. d = V t is the plate displacement (m), t = k / fps.

Steps (theory.md section 9):
1. crop; threshold at one Otsu level of the first image; contact = largest
   dark object with holes filled (its pixel count is the contact area);
2. tracer image = bright pixels inside the contact, with one-pixel objects
   removed, then one dilation and one erosion with a 3x3 square;
3. tracers = objects of the first image larger than 4 px, with their
   bounding-box widths W_x, W_y;
4. tracking between consecutive images in sub-images of the bounding box
   enlarged by 5 px per side: dilate the first (3x3), multiply with the
   second, label, keep the component whose centre of mass is closest to the
   current position (that centre is the new position); none = end;
5. trajectories jumping more than 3 px between two images are dropped
   (``on_jump="drop"``, theory.md section 9) or cut before the jump (``"truncate"``);
6. positions are moved to the glass frame with the marker's centroid.
The same tracking is run backwards from the peak frame (for laid tracers).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np
from scipy import ndimage as ndi
from skimage.filters import threshold_otsu
from skimage.measure import find_contours, label, regionprops
from skimage.morphology import remove_small_objects

from ..errors import InputError
from .io import FrameSource, open_frames

SQUARE_3x3 = np.ones((3, 3), dtype=bool)


@dataclass(frozen=True)
class Box:
    """Pixel rectangle of the full frame: columns x0 <= x < x1, rows y0 <= y < y1."""

    x0: int
    y0: int
    x1: int
    y1: int

    @classmethod
    def from_values(cls, values, field_name: str) -> "Box":
        """Box from four numbers (x0, y0, x1, y1); InputError if malformed."""
        try:
            numbers = [float(v) for v in values]
        except (TypeError, ValueError):
            raise InputError(field_name, values, "four integers X0 Y0 X1 Y1 (pixels)") from None
        if len(numbers) != 4 or not all(n.is_integer() for n in numbers):
            raise InputError(field_name, values, "four integers X0 Y0 X1 Y1 (pixels)")
        x0, y0, x1, y1 = (int(n) for n in numbers)
        if x0 < 0 or y0 < 0 or x1 <= x0 or y1 <= y0:
            raise InputError(field_name, values, "0 <= X0 < X1 and 0 <= Y0 < Y1 (pixels)")
        return cls(x0, y0, x1, y1)

    def check_inside(self, shape: tuple[int, int], field_name: str) -> None:
        """InputError unless the box lies inside an image of ``shape`` (rows, cols)."""
        rows, cols = shape
        if self.x1 > cols or self.y1 > rows:
            raise InputError(field_name, (self.x0, self.y0, self.x1, self.y1),
                             f"a box inside the {cols}x{rows} px frame (X1 <= {cols}, Y1 <= {rows})")

    @property
    def slices(self) -> tuple[slice, slice]:
        return slice(self.y0, self.y1), slice(self.x0, self.x1)


@dataclass(frozen=True)
class TracerSettings:
    """Options of the tracer analysis (SI units; pixel quantities in px)."""

    pixel_size: float  # m per px
    fps: float  # frames per second, 1/s
    velocity: float = 1.0e-4  # plate velocity V, m/s
    crop: Box | None = None
    marker: Box | None = None  # glass-marker region; None: glass shift = V t along +x
    peak_frame: int | None = None  # static-friction peak; None: last frame
    min_tracer_px: int = 5  # tracers are objects larger than 4 px
    search_margin_px: int = 5
    max_jump_px: float = 3.0
    periphery_px: float = 20.0
    on_jump: str = "drop"  # "drop" (theory.md section 9) or "truncate"

    def __post_init__(self):
        real = (numbers.Real,)
        positive = {"pixel_size": (self.pixel_size, "m"), "fps": (self.fps, "1/s"),
                    "max_jump_px": (self.max_jump_px, "px"), "periphery_px": (self.periphery_px, "px")}
        for name, (value, unit) in positive.items():
            if not (isinstance(value, real) and math.isfinite(value) and value > 0):
                raise InputError(name, value, f"a finite number > 0 ({unit})")
        if not (isinstance(self.velocity, real) and math.isfinite(self.velocity)):
            raise InputError("velocity", self.velocity, "a finite number (m/s)")
        for name in ("min_tracer_px", "search_margin_px"):
            value = getattr(self, name)
            if not (isinstance(value, numbers.Integral) and value >= 1):
                raise InputError(name, value, "an integer >= 1 (px)")
        if self.peak_frame is not None and not (isinstance(self.peak_frame, numbers.Integral) and self.peak_frame >= 1):
            raise InputError("peak_frame", self.peak_frame, "an integer >= 1 (frame index)")
        if self.on_jump not in ("drop", "truncate"):
            raise InputError("on_jump", self.on_jump, "'drop' or 'truncate'")

    @property
    def velocity_px_per_frame(self) -> float:
        return self.velocity / (self.pixel_size * self.fps)


# --------------------------------------------------------------------------- steps 1-3


def otsu_level(image: np.ndarray, name: str = "first frame") -> float:
    """Otsu threshold of a grey image; InputError if the image is uniform."""
    if float(image.max()) <= float(image.min()):
        raise InputError(f"frame {name}", "uniform intensity", "an image with a dark contact and a lighter background")
    return float(threshold_otsu(image))


def segment_frame(image: np.ndarray, level: float, name: str = "") -> tuple[np.ndarray, np.ndarray]:
    """Steps 1-2: (contact mask, denoised tracer mask) of a cropped grey image.

    Contact = largest dark (<= level) 4-connected object with its holes
    filled; tracers = bright pixels of the contact, one-pixel objects removed,
    then one 3x3 dilation and one 3x3 erosion.
    """
    if float(image.max()) - float(image.min()) < 1e-6:
        raise InputError(f"frame {name}", "blank (uniform intensity)", "a frame showing the dark contact")
    dark = image <= level
    labels, count = ndi.label(dark)
    if count == 0:
        raise InputError(f"frame {name}", "no dark pixel below the Otsu level", "a frame showing the dark contact")
    sizes = np.bincount(labels.ravel())[1:]
    contact = ndi.binary_fill_holes(labels == (1 + int(np.argmax(sizes))))
    bright = contact & ~dark
    bright = remove_small_objects(bright, max_size=1, connectivity=2)
    tracers = ndi.binary_erosion(ndi.binary_dilation(bright, SQUARE_3x3), SQUARE_3x3)
    return contact, tracers


def detect_tracers(tracer_mask: np.ndarray, min_px: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """Step 3: centroids (N, 2) as (x, y) px and bounding-box widths (N, 2) px
    of the 8-connected objects of at least ``min_px`` pixels."""
    regions = [r for r in regionprops(label(tracer_mask, connectivity=2)) if r.area >= min_px]
    if not regions:
        return np.empty((0, 2)), np.empty((0, 2), dtype=int)
    centroids = np.array([(r.centroid[1], r.centroid[0]) for r in regions])
    widths = np.array([(r.bbox[3] - r.bbox[1], r.bbox[2] - r.bbox[0]) for r in regions], dtype=int)
    return centroids, widths


def contact_contour(contact_mask: np.ndarray) -> np.ndarray:
    """Outer contour (M, 2) as (x, y) px of a filled contact mask (closed, last = first)."""
    contours = find_contours(np.pad(contact_mask.astype(float), 1), 0.5)
    if not contours:
        return np.empty((0, 2))
    outer = max(contours, key=len)
    return outer[:, ::-1] - 1.0


# --------------------------------------------------------------------------- steps 4-5


def track_tracers(masks, start_xy: np.ndarray, widths: np.ndarray, margin_px: int = 5) -> np.ndarray:
    """Step 4: follow tracers through ``masks`` (tracer masks in tracking order).

    Returns positions (len(masks), N, 2) as (x, y) px; NaN once a trajectory
    has ended (no overlapping component found).
    """
    n_steps, n_tracers = len(masks), len(start_xy)
    xy = np.full((n_steps, n_tracers, 2), np.nan)
    xy[0] = start_xy
    rows, cols = masks[0].shape
    for step in range(1, n_steps):
        first, second = masks[step - 1], masks[step]
        for i in np.flatnonzero(np.isfinite(xy[step - 1, :, 0])):
            x, y = xy[step - 1, i]
            wx, wy = widths[i]
            c0 = int(round(x - (wx - 1) / 2)) - margin_px
            r0 = int(round(y - (wy - 1) / 2)) - margin_px
            c0c, r0c = max(c0, 0), max(r0, 0)
            c1, r1 = min(c0 + wx + 2 * margin_px, cols), min(r0 + wy + 2 * margin_px, rows)
            window = (slice(r0c, r1), slice(c0c, c1))
            overlap = ndi.binary_dilation(first[window], SQUARE_3x3) & second[window]
            labels, count = ndi.label(overlap, SQUARE_3x3)
            if count == 0:
                continue
            centres = np.array(ndi.center_of_mass(overlap, labels, range(1, count + 1)))  # (row, col)
            centres = centres[:, ::-1] + (c0c, r0c)
            best = np.argmin(np.hypot(centres[:, 0] - x, centres[:, 1] - y))
            xy[step, i] = centres[best]
    return xy


def jump_filter(xy: np.ndarray, max_jump_px: float, on_jump: str = "drop") -> tuple[np.ndarray, np.ndarray]:
    """Step 5: (positions, kept) after removing jumps larger than ``max_jump_px``.

    ``drop`` marks jumping trajectories as not kept; ``truncate`` keeps them but
    ends them before their first jump.
    """
    steps = np.linalg.norm(np.diff(xy, axis=0), axis=2)  # NaN after the end
    jumps = np.nan_to_num(steps, nan=0.0) > max_jump_px
    has_jump = jumps.any(axis=0)
    xy = xy.copy()
    if on_jump == "drop":
        return xy, ~has_jump
    for i in np.flatnonzero(has_jump):
        xy[1 + int(np.argmax(jumps[:, i])):, i] = np.nan
    return xy, np.ones(xy.shape[1], dtype=bool)


# --------------------------------------------------------------------------- step 6


def marker_centroids(frames: FrameSource, box: Box, n_frames: int) -> np.ndarray:
    """Glass-marker centroid (n_frames, 2) as (x, y) px of the full frame.

    The marker is the largest object of the minority Otsu class (dark or
    bright) of the box, with the first frame's level. Its centroid is weighted
    by the contrast to the background, (I - I_bg) / (I_marker - I_bg) clipped
    to [0, 1], over the object dilated by 2 px, so that anti-aliased edge
    pixels count fractionally (sub-pixel accuracy).
    """
    first = frames[0][box.slices]
    level = otsu_level(first, f"{frames.name(0)} (marker box)")
    marker_is_dark = np.count_nonzero(first <= level) < first.size / 2
    marker_class = first <= level if marker_is_dark else first > level
    marker_level, background_level = float(first[marker_class].mean()), float(first[~marker_class].mean())
    rows, cols = np.indices(first.shape)
    centres = np.empty((n_frames, 2))
    for k in range(n_frames):
        sub = frames[k][box.slices]
        labels, count = ndi.label(sub <= level if marker_is_dark else sub > level, SQUARE_3x3)
        if count == 0:
            raise InputError(f"frame {frames.name(k)}", "no marker in the marker box",
                             f"a marker visible in the box {box.x0} {box.y0} {box.x1} {box.y1} in every frame")
        largest = labels == 1 + int(np.argmax(np.bincount(labels.ravel())[1:]))
        region = ndi.binary_dilation(largest, SQUARE_3x3, iterations=2)
        weight = np.clip((sub - background_level) / (marker_level - background_level), 0.0, 1.0) * region
        centres[k] = (weight * cols).sum() / weight.sum() + box.x0, (weight * rows).sum() / weight.sum() + box.y0
    return centres


# --------------------------------------------------------------------------- results


@dataclass
class Tracks:
    """Tracer trajectories of one tracking run, indexed by absolute frame.

    ``xy`` (n_frames, N, 2) image-frame (x, y) px of the full frame, NaN where
    absent; ``widths`` (N, 2) bounding boxes in the start frame (px);
    ``kept`` after the jump filter; ``direction`` +1 forward from frame 0,
    -1 backward from the peak frame.
    """

    xy: np.ndarray
    widths: np.ndarray
    kept: np.ndarray
    start_frame: int
    end_frame: int
    direction: int

    @property
    def present(self) -> np.ndarray:
        """(n_frames, N) bool: tracer found in that frame."""
        return np.isfinite(self.xy[..., 0])

    @property
    def last_frame(self) -> np.ndarray:
        """(N,) last frame (in tracking direction) where each tracer was found."""
        present = self.present
        frames = np.arange(present.shape[0])[:, None]
        if self.direction > 0:
            return np.where(present, frames, -1).max(axis=0)
        return np.where(present, frames, present.shape[0]).min(axis=0)

    @property
    def ended(self) -> np.ndarray:
        """(N,) bool: trajectory ended before the end of the tracking range."""
        return self.last_frame != self.end_frame


@dataclass
class TracerRun:
    """Everything measured from an image sequence (steps 1-6)."""

    settings: TracerSettings
    frame_names: list[str]
    level: float  # Otsu level of the first cropped frame
    origin: tuple[int, int]  # (x, y) px of the crop's top-left pixel
    contact_masks: np.ndarray  # (F, h, w) bool, cropped
    area_px: np.ndarray  # (F,) contact area, px^2
    contours: list[np.ndarray]  # per frame (M, 2) image-frame (x, y) px
    glass_shift: np.ndarray  # (F, 2) px, image minus glass coordinates
    marker_xy: np.ndarray | None  # (F, 2) px or None
    forward: Tracks
    backward: Tracks
    peak_frame: int

    @property
    def n_frames(self) -> int:
        return len(self.area_px)

    @property
    def time(self) -> np.ndarray:
        """(F,) time since frame 0, s."""
        return np.arange(self.n_frames) / self.settings.fps

    @property
    def displacement(self) -> np.ndarray:
        """(F,) plate displacement d = V t, m."""
        return self.settings.velocity * self.time

    @property
    def area_m2(self) -> np.ndarray:
        return self.area_px * self.settings.pixel_size**2

    def to_glass(self, xy: np.ndarray) -> np.ndarray:
        """Image-frame positions (F, ..., 2) px -> glass frame."""
        shift = self.glass_shift.reshape((self.n_frames,) + (1,) * (xy.ndim - 2) + (2,))
        return xy - shift

    def edge_distance(self, frame: int, xy: np.ndarray) -> np.ndarray:
        """Distance (px) from image-frame points (n, 2) to the contact periphery of ``frame``."""
        distance = ndi.distance_transform_edt(np.pad(self.contact_masks[frame], 1))[1:-1, 1:-1]
        cols = np.clip(np.rint(xy[:, 0] - self.origin[0]).astype(int), 0, distance.shape[1] - 1)
        rows = np.clip(np.rint(xy[:, 1] - self.origin[1]).astype(int), 0, distance.shape[0] - 1)
        return distance[rows, cols]


def _track_run(masks, start: int, stop: int, origin, settings: TracerSettings) -> Tracks:
    """Detect tracers in frame ``start`` and track them to ``stop`` (inclusive)."""
    n_frames = len(masks)
    step = 1 if stop >= start else -1
    order = list(range(start, stop + step, step))
    centres, widths = detect_tracers(masks[start], settings.min_tracer_px)
    xy_local = track_tracers([masks[k] for k in order], centres, widths, settings.search_margin_px)
    xy_local, kept = jump_filter(xy_local, settings.max_jump_px, settings.on_jump)
    xy = np.full((n_frames, len(centres), 2), np.nan)
    xy[order] = xy_local + np.asarray(origin, dtype=float)
    return Tracks(xy=xy, widths=widths, kept=kept, start_frame=start, end_frame=stop, direction=step)


def run_pipeline(frames, settings: TracerSettings, progress=None) -> TracerRun:
    """Run theory.md section 9, steps 1-6 on ``frames`` (folder, TIFF file, array or FrameSource).

    ``progress``: optional callable wrapping an iterable (e.g. tqdm).
    """
    source = open_frames(frames)
    n_frames = len(source)
    if n_frames < 2:
        raise InputError("frames", f"{n_frames} frame", "a sequence of at least 2 frames")
    peak = n_frames - 1 if settings.peak_frame is None else settings.peak_frame
    if peak >= n_frames:
        raise InputError("peak_frame", peak, f"a frame index from 1 to {n_frames - 1}")
    crop = settings.crop or Box(0, 0, source.shape[1], source.shape[0])
    crop.check_inside(source.shape, "crop")
    if settings.marker is not None:
        settings.marker.check_inside(source.shape, "marker")
    origin = (crop.x0, crop.y0)

    level = otsu_level(source[0][crop.slices], source.name(0))
    shape = (crop.y1 - crop.y0, crop.x1 - crop.x0)
    contact_masks = np.empty((n_frames,) + shape, dtype=bool)
    tracer_masks = np.empty_like(contact_masks)
    indices = range(n_frames) if progress is None else progress(range(n_frames))
    for k in indices:
        contact_masks[k], tracer_masks[k] = segment_frame(source[k][crop.slices], level, source.name(k))
    area_px = contact_masks.reshape(n_frames, -1).sum(axis=1).astype(float)
    contours = [contact_contour(m) + np.asarray(origin, dtype=float) for m in contact_masks]

    if settings.marker is not None:
        marker_xy = marker_centroids(source, settings.marker, n_frames)
        glass_shift = marker_xy - marker_xy[0]
    else:
        marker_xy = None
        glass_shift = np.zeros((n_frames, 2))
        glass_shift[:, 0] = settings.velocity_px_per_frame * np.arange(n_frames)

    forward = _track_run(tracer_masks, 0, peak, origin, settings)
    backward = _track_run(tracer_masks, peak, 0, origin, settings)
    return TracerRun(settings=settings, frame_names=[source.name(k) for k in range(n_frames)], level=level,
                     origin=origin, contact_masks=contact_masks, area_px=area_px, contours=contours,
                     glass_shift=glass_shift, marker_xy=marker_xy, forward=forward, backward=backward,
                     peak_frame=peak)
