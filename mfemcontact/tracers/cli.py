"""``mfemcontact tracers``: tracer analysis of a contact image sequence (theory.md section 9).

Example::

    mfemcontact tracers frames/ --pixel-size 7.7e-6 --fps 100 --out results/tracers \
        --crop 100 80 900 700 --marker 20 20 120 90 --velocity 1e-4
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..errors import InputError
from .analysis import analyse
from .pipeline import Box, TracerSettings, run_pipeline
from .plots import default_contour_frames, write_figures
from .tables import write_tables


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mfemcontact tracers",
        description="Contact area, tracer trajectories, lifted/laid tracers and the mechanism split "
                    "from a grey-scale image sequence of the contact seen through the glass.")
    parser.add_argument("frames", metavar="FRAMES", help="folder of PNG/TIFF frames or a (multi-page) TIFF file")
    parser.add_argument("--pixel-size", type=float, required=True, help="pixel size, m (reference setup 7.7e-6)")
    parser.add_argument("--fps", type=float, required=True, help="frame rate, 1/s")
    parser.add_argument("--out", required=True, help="output folder for CSVs and PNGs")
    parser.add_argument("--crop", nargs=4, metavar=("X0", "Y0", "X1", "Y1"),
                        help="crop box in px of the full frame, columns X0..X1-1, rows Y0..Y1-1 (default: whole frame)")
    parser.add_argument("--marker", nargs=4, metavar=("X0", "Y0", "X1", "Y1"),
                        help="glass-marker box in px of the full frame (default: no marker, glass moves V t along +x)")
    parser.add_argument("--velocity", type=float, default=1.0e-4, help="plate velocity V, m/s (default 1e-4)")
    parser.add_argument("--peak-frame", type=int, help="frame index of the static friction peak (default: last frame)")
    parser.add_argument("--contour-frames", type=int, nargs="+", metavar="K",
                        help="frames whose contours are plotted (default: 5 from 0 to the peak)")
    parser.add_argument("--max-jump", type=float, default=3.0, help="largest accepted step between frames, px (default 3)")
    parser.add_argument("--on-jump", choices=("drop", "truncate"), default="drop",
                        help="drop trajectories that jump (default, theory.md section 9) or cut them before the jump")
    parser.add_argument("--periphery", type=float, default=20.0,
                        help="trajectories ending this close to the contact edge are lifted/laid, px (default 20)")
    parser.add_argument("--no-figures", action="store_true", help="write the CSVs only")
    return parser


def _settings(args) -> TracerSettings:
    return TracerSettings(
        pixel_size=args.pixel_size, fps=args.fps, velocity=args.velocity,
        crop=None if args.crop is None else Box.from_values(args.crop, "--crop"),
        marker=None if args.marker is None else Box.from_values(args.marker, "--marker"),
        peak_frame=args.peak_frame, max_jump_px=args.max_jump, periphery_px=args.periphery, on_jump=args.on_jump)


def _print_options(args, settings: TracerSettings) -> None:
    def box(b):
        return "whole frame" if b is None else f"{b.x0} {b.y0} {b.x1} {b.y1} px"
    lines = [
        ("frames", args.frames), ("output folder", args.out), ("pixel size", f"{settings.pixel_size:g} m"),
        ("frame rate", f"{settings.fps:g} 1/s"), ("plate velocity V", f"{settings.velocity:g} m/s"),
        ("crop", box(settings.crop)),
        ("marker box", box(settings.marker) if settings.marker else "none (glass shift = V t along +x)"),
        ("peak frame", "last frame" if settings.peak_frame is None else settings.peak_frame),
        ("max jump", f"{settings.max_jump_px:g} px ({settings.on_jump})"),
        ("periphery distance", f"{settings.periphery_px:g} px"),
        ("tracers", f"objects >= {settings.min_tracer_px} px, search margin {settings.search_margin_px} px"),
    ]
    print("mfemcontact tracers: options in effect")
    for name, value in lines:
        print(f"  {name:<20} {value}")


def main(argv: list[str] | None = None) -> int:
    """Run the tracer analysis; returns 0 on success, 2 on bad input."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exit_:
        return int(exit_.code or 0)
    try:
        settings = _settings(args)
        _print_options(args, settings)
        run = run_pipeline(args.frames, settings)
        frames = args.contour_frames
        if frames is not None:
            bad = [k for k in frames if not 0 <= k < run.n_frames]
            if bad:
                raise InputError("--contour-frames", bad, f"frame indices from 0 to {run.n_frames - 1}")
        analysis = analyse(run)
        out = Path(args.out)
        written = write_tables(run, analysis, out)
        if not args.no_figures:
            written += write_figures(run, analysis, out, frames or default_contour_frames(run))
    except InputError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    c = analysis.curves
    print(f"  {run.n_frames} frames, peak frame {run.peak_frame}; A0 = {run.area_m2[0]:.4g} m^2, "
          f"A(peak) = {run.area_m2[run.peak_frame]:.4g} m^2")
    print(f"  tracers: {run.forward.xy.shape[1]} at frame 0 ({int(run.forward.kept.sum())} kept), "
          f"{len(analysis.lifted.tracer)} lifted, {len(analysis.laid.tracer)} laid, "
          f"{len(analysis.delaunay.tracer)} surviving")
    print(f"  at the peak: total {c.total[-1]:+.4f}, lifting {c.lifting[-1]:+.4f}, laying {c.laying[-1]:+.4f}, "
          f"in-plane {c.in_plane[-1]:+.4f} (relative {c.in_plane_relative[-1]:+.4f})")
    print("  wrote " + ", ".join(p.name for p in written) + f" to {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
