"""One case of the PDMS sphere/plane shear study (theory.md section 1).

Sample runs:
    python drivers/sphere_shear.py --load 0.27 --model neo-hookean
    python drivers/sphere_shear.py --load 2.12 --model linear --out /tmp/P2.12_lin
    python drivers/sphere_shear.py --load 0.27 --model neo-hookean \\
        --set discretisation.rim_element_size=0.154e-3     # a twice coarser rim
    python drivers/sphere_shear.py --scene scenes/demo_shear.toml --out /tmp/demo

Boundary conditions (half model y >= 0):

          rigid plane z = 0 (glass), moves in +x at V = 0.1 mm/s after the normal loading
    ======================================================  ---> V
                        .-~~~~-.      cap: candidate contact surface (Tresca, sigma)
                  _____/        \\_____
                 |                    |   free surface
                 |      PDMS          |   y = 0: symmetry (u_y = 0)
                 |____________________|
                 ^^^^^^^^^^^^^^^^^^^^^^   bottom: clamped, rigid translation w in z,
                          P                sum of reactions = P (force control)

The scene files carry the coarse mesh (rim a_H/8); the study's certified mesh is
drivers/sphere_study.py's (``--mesh``), which alone writes results/sphere.  Writes into
--out (default runs/sphere_shear/P<load>_<model>): history.csv (one row per
converged step, incl. the mechanism split), run.json, surface/ snapshots, and the
figures Q_A_vs_d.png, A_vs_Q.png, mechanisms.png, contact_maps.png,
surface_dilation.png, stress_slices.png; stress fields to ParaView (fields.pvd) at the
static point and their 3D renders render_sigma_xz.png, render_sigma_zz.png (pyvista,
offscreen; skipped with a note where VTK has no offscreen window).  Contact maps are drawn at output.snapshots_d (default: d = 0, d_s / 2, d_s
and the last step).  Prints the summary row (results/summary.csv columns).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MODELS = {"neo-hookean": "neohookean", "mooney-rivlin": "mooneyrivlin", "linear": "linear"}
LOADS = (0.27, 0.55, 1.65, 2.12)


def scene_path(load: float, model: str) -> Path:
    return ROOT / "scenes" / f"sphere_shear_P{load:g}_{MODELS[model]}.toml"


def run(scene, out: Path, progress: bool = True, resume: bool = False):
    """Run one shear case (``resume``: from out/checkpoint.npz) and draw its figures; returns
    (Result, summary row)."""
    from mfemcontact.io import plots
    from mfemcontact.fem.fields import VTUSeries
    from mfemcontact.runner import run_contact
    from mfemcontact.io.summary import static_point, summary_row

    out = Path(out)
    res = run_contact(scene, out, resume=resume, progress=progress)
    rows = res.history
    sigma = scene.effects.shear_strength
    title = scene.name
    plots.plot_history(rows, sigma, out, title=title)
    f = scene.loading.static_stick_fraction
    row = summary_row(rows, scene.loading.normal_load, scene.material.model, f)
    k = static_point(rows, f)
    if any(r.get("phase") == "shear" for r in rows):
        plots.plot_mechanisms(rows, out, title=title)
        ds = rows[k]["d"] if k is not None else rows[-1]["d"]
        chosen = list(scene.output.snapshots_d) or [0.0, 0.5 * ds, ds, rows[-1]["d"]]
        plots.plot_contact_maps(out, chosen, out, title=title)
        plots.plot_surface_dilation(out, ds, out, title=f"{title}: d = d_s")
        plots.plot_surface_mesh(out, ds, out)
    if res.static_u is not None:
        body = res.problem.body
        plots.plot_stress_slices(body, res.static_u, out, title=f"{title}: Cauchy stress at d = d_s")
        VTUSeries(out, body).write(k + 1, rows[k]["t"], res.static_u)
        from mfemcontact.io.render import offscreen_problem, render_run

        problem = offscreen_problem()
        if problem is None:
            for comp in ("sigma_xz", "sigma_zz"):
                render_run(out, k + 1, comp, out / f"render_{comp}.png")
        else:
            print(f"no 3D render: {problem}")
    return res, row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--load", type=float, default=0.27, help=f"normal load P [N], one of {LOADS}")
    ap.add_argument("--model", default="neo-hookean", choices=sorted(MODELS))
    ap.add_argument("--scene", help="a scene file instead of --load/--model")
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                    help="override a scene field (repeatable)")
    ap.add_argument("--out", help="output folder")
    ap.add_argument("--no-progress", action="store_true")
    ap.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.npz if there is one")
    args = ap.parse_args(argv)
    from mfemcontact.errors import InputError
    from mfemcontact.io.scene import load_scene, parse_override
    from mfemcontact.io.scene_text import format_options

    try:
        if args.scene:
            path = Path(args.scene)
        else:
            if not any(abs(args.load - p) < 1e-12 for p in LOADS):
                raise InputError("--load", args.load, f"one of {LOADS} (or pass --scene)")
            path = scene_path(args.load, args.model)
        scene = load_scene(path)
        if args.set:
            scene = scene.with_overrides(dict(parse_override(s) for s in args.set))
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else ROOT / "runs" / "sphere_shear" / scene.name.replace("sphere_shear_", "")
    print(format_options(scene))
    try:  # a run refused before it solves (memory estimate, a checkpoint of another scene)
        res, row = run(scene, out, progress=not args.no_progress,
                       resume=args.resume and (out / "checkpoint.npz").exists())
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"status {res.status}; {len(res.history)} steps, {res.info['n_unknowns']} unknowns, "
          f"wall {res.info['wall_time']:.1f} s")
    print("summary:", ", ".join(f"{k} = {v:.5g}" if isinstance(v, float) else f"{k} = {v}"
                                for k, v in row.items()))
    return 0 if res.status == "ok" else 1


if __name__ == "__main__":
    sys.exit(main())
