"""Virtual tracer experiment on a sphere shear run (theory.md sections 6 and 9).

Seeds N random tracers on the reference contact surface of a finished run, renders the
frames the camera would record through the glass (7.7 um pixels, blur, noise, 8-bit, a
marker on the glass), runs the tracer pipeline on them and compares its lifting, laying
and in-plane estimates at the onset of gross sliding d_s with the run's node-set
mechanism split (history.csv). The logic is in mfemcontact/tracers/virtual.py.

Sample runs:
    python drivers/virtual_experiment.py results/sphere/P0.27_neohookean
    python drivers/virtual_experiment.py /tmp/s027 --counts 250 500 1000 2500 5000 --seeds 8 \\
        --out results/virtual_experiment
    python drivers/virtual_experiment.py /tmp/s027 --counts 250 --seeds 8 --min-spacing-px 9 \\
        --out /tmp/ve_hardcore --tag hardcore9px          # resolvable (hard-core) tracers
    python drivers/virtual_experiment.py /tmp/s027 --counts 250 --seeds 2 --substeps 1   # frames at steps only

Writes into --out: bias.csv (per count, method, mechanism: mean, std, bias against the node
set at d_s, continuum limit), samples.csv (every seed), bias_vs_density.png,
frames_example.png; prints the bias at the count closest to 250.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run", help="run folder with surface/ snapshots and history.csv")
    ap.add_argument("--out", default=str(ROOT / "results" / "virtual_experiment"), help="output folder")
    ap.add_argument("--counts", type=int, nargs="+", default=[250, 500, 1000, 2500, 5000],
                    help="tracers seeded in the d = 0 contact (both halves)")
    ap.add_argument("--seeds", type=int, default=8, help="random seeds per count")
    ap.add_argument("--criterion", choices=("active", "gap"), default="active",
                    help="contact of a material point: bilinear nodal contact flags >= 1/2, or gap <= --gap-tol")
    ap.add_argument("--gap-tol", type=float, default=1e-8, help="gap tolerance, m (criterion gap)")
    ap.add_argument("--substeps", type=int, default=0,
                    help="frames per step interval (interpolated in time); 0: enough for <= 1 px glass motion per frame")
    ap.add_argument("--pixel-size", type=float, default=7.7e-6, help="camera pixel, m")
    ap.add_argument("--tracer-radius", type=float, default=2.0, help="tracer disc radius, px")
    ap.add_argument("--blur", type=float, default=0.7, help="Gaussian blur sigma, px")
    ap.add_argument("--noise", type=float, default=0.02, help="Gaussian noise sigma, grey levels in [0, 1]")
    ap.add_argument("--min-spacing-px", type=float, default=0.0,
                    help="hard-core spacing of the tracers in the reference configuration, px (0: Poisson)")
    ap.add_argument("--max-jump", type=float, default=3.0, help="pipeline jump filter, px (theory.md section 9: 3)")
    ap.add_argument("--example-count", type=int, default=250, help="count shown in frames_example.png")
    ap.add_argument("--tag", default="", help="label added to the CSV rows (e.g. the seeding variant)")
    ap.add_argument("--no-figures", action="store_true", help="write the CSVs only")
    return ap


def main(argv=None) -> int:
    import numpy as np

    from mfemcontact.errors import InputError
    from mfemcontact.tracers import virtual as ve
    from mfemcontact.tracers.tables import write_csv

    args = build_parser().parse_args(argv)
    t_start = time.time()
    try:
        run = ve.load_run(args.run, criterion=args.criterion, gap_tol=args.gap_tol)
    except InputError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    step_px = float(np.abs(np.diff(run.plate[:, 0])).max()) / args.pixel_size
    substeps = args.substeps or max(1, math.ceil(step_px / 1.0))
    fine = run.interpolated(substeps)
    options = ve.CameraOptions(pixel_size=args.pixel_size, tracer_radius_px=args.tracer_radius,
                               blur_sigma_px=args.blur, noise_sigma=args.noise)
    lines = [("run", args.run), ("output folder", args.out), ("counts", " ".join(map(str, args.counts))),
             ("seeds per count", args.seeds), ("contact criterion", args.criterion
                                               + (f" (gap <= {args.gap_tol:g} m)" if args.criterion == "gap" else
                                                  " (bilinear nodal flags >= 1/2)")),
             ("frames", f"steps {run.steps[0]}..{run.steps[-1]} (d = 0 .. d_s = {run.d_s * 1e3:.4g} mm), "
                        f"{substeps} frame(s) per step -> {fine.n_frames} frames"),
             ("glass motion", f"<= {step_px:.2f} px per step, {step_px / substeps:.2f} px per frame"),
             ("camera", f"pixel {args.pixel_size:g} m, tracer radius {args.tracer_radius:g} px, blur "
                        f"{args.blur:g} px, noise {args.noise:g}, 8-bit, lab frame + glass marker"),
             ("seeding", "Poisson (uniform per reference area)" if args.min_spacing_px <= 0 else
              f"hard-core, {args.min_spacing_px:g} px in the reference configuration"),
             ("pipeline", f"theory.md section 9: jumps > {args.max_jump:g} px dropped (and, separately, truncated); "
                          "periphery 20 px; peak frame = d_s")]
    print("virtual experiment: options in effect")
    for name, value in lines:
        print(f"  {name:<18} {value}")

    continuum = ve.continuum_split(fine)
    geometry = ve.frame_geometry(fine, options)
    a0 = continuum["A0_m2"]
    peak = fine.n_frames - 1
    print(f"  A_0 = {a0 * 1e6:.4f} mm^2 (continuum), history A_0 = {run.history_area[0] * 1e6:.4f} mm^2; "
          f"{geometry.shape[1]}x{geometry.shape[0]} px frames; geometry in {time.time() - t_start:.0f} s")
    print("  node set at d_s:  " + ", ".join(f"{m} {fine.node_set[m][peak]:+.4f}" for m in ve.MECHANISMS)
          + ";  continuum: " + ", ".join(f"{m} {continuum[m][peak]:+.4f}" for m in ve.MECHANISMS))

    results, example = [], None
    spacing = args.min_spacing_px * args.pixel_size
    for count in args.counts:
        t0 = time.time()
        for seed in range(args.seeds):
            keep = count == args.example_count and seed == 0
            try:
                result = ve.run_sample(geometry, count, seed, min_spacing_m=spacing, max_jump_px=args.max_jump,
                                       keep_frames=keep, a0_m2=a0)
            except InputError as error:
                print(f"error: {error}", file=sys.stderr)
                return 2
            results.append(result)
            if keep:
                example = result
        group = [r for r in results if r.count == count]
        mean = {m: {k: np.mean([r.estimates[m][k] for r in group]) for k in ve.MECHANISMS} for m in ve.METHODS}
        print(f"  N = {count:5d}: {(time.time() - t0) / args.seeds:5.1f} s/sample; detected "
              f"{np.mean([r.tracers['image']['frame0'] for r in group]):.0f}; mean image "
              + " ".join(f"{k} {mean['image'][k]:+.4f}" for k in ve.MECHANISMS) + "; exact "
              + " ".join(f"{k} {mean['ideal'][k]:+.4f}" for k in ve.MECHANISMS))

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = ve.summarise(results, fine, continuum)
    for r in rows:
        r["tag"] = args.tag
    write_csv(out / "bias.csv", {k: [r[k] for r in rows] for k in rows[0]})
    samples = {k: [] for k in ("tag", "count", "seed", "method", "density_per_mm2", "lift", "lay", "in_plane",
                               "dil", "comp", "total", "tracers_frame0", "kept", "lifted", "laid", "survivors")}
    for r in results:
        for m in ve.METHODS:
            values = dict(tag=args.tag, count=r.count, seed=r.seed, method=m, density_per_mm2=r.density_mm2,
                          **r.estimates[m], tracers_frame0=r.tracers[m]["frame0"], kept=r.tracers[m]["kept"],
                          lifted=r.tracers[m]["lifted"], laid=r.tracers[m]["laid"],
                          survivors=r.tracers[m]["survivors"])
            for k in samples:
                samples[k].append(values[k])
    write_csv(out / "samples.csv", samples)
    name = Path(args.run).name
    try:
        import json
        name = json.loads((Path(args.run) / "run.json").read_text())["scene"]["scene"]["name"]
    except (OSError, KeyError, ValueError):
        pass
    title = (f"{name}: virtual tracer experiment, {args.seeds} seeds per count, "
             f"d$_s$ = {fine.d_s * 1e3:.3f} mm")
    figures = []
    if not args.no_figures:
        ve.plot_bias(rows, out / "bias_vs_density.png", title=title)
        figures.append("bias_vs_density.png")
        if example is not None:
            ve.plot_frames_example(geometry, example, out / "frames_example.png", title=title)
            figures.append("frames_example.png")

    closest = min(args.counts, key=lambda c: abs(c - 250))
    print(f"  bias at N = {closest} (mean - node set at d_s, +- std over {args.seeds} seeds):")
    for m in ve.METHODS:
        sel = {r["mechanism"]: r for r in rows if r["count"] == closest and r["method"] == m}
        print(f"    {ve.METHODS[m]:<38} " + "  ".join(
            f"{k} {sel[k]['bias']:+.4f} +- {sel[k]['std']:.4f}" for k in ve.MECHANISMS))
    print(f"  wrote {', '.join(['bias.csv', 'samples.csv'] + figures)} to {out}; {time.time() - t_start:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
