"""Half-space under a uniform tangential traction on a disc (theory.md section 7).

Normal surface displacement uz_bar = u_z mu / (q_x r) of a nearly incompressible
(nu = 0.49) half-space under a uniform tangential traction q_x on the disc of
radius r, for neo-Hookean, Mooney-Rivlin (mu1 = mu2 = mu/2) and linear elasticity
at q_x/mu = 0.1, 0.2, 0.4, 0.66.  u_z > 0 points out of the body (towards where a
plate would be).  Linear elasticity: uz_bar = -(1 - 2 nu)(x/r)/4 inside the disc
(-0.005 x/r), i.e. almost nothing; the hyperelastic models show the
finite-deformation normal/tangential coupling.

Sample runs:
    python drivers/halfspace_cerruti.py                              # the study -> results/halfspace
    python drivers/halfspace_cerruti.py --models neo-hookean --ratios 0.1 0.66
    python drivers/halfspace_cerruti.py --load dead --out /tmp/hs_dead  # nominal (dead) traction
    python drivers/halfspace_cerruti.py --refine 1 --out /tmp/hs_fine   # all element sizes / 2
    python drivers/halfspace_cerruti.py --radius-factor 30 --out /tmp/hs30  # truncation check

Boundary conditions (half model y >= 0; cylinder of radius 20 r, height 20 r):

                 q_x -->  loaded disc rho <= r (attribute 3)
      free (4)    ___________              free (4)
    +------------|===========|------------+  z = 0
    |             \\ fine mesh /           |
    |                                     |   lateral + bottom (attribute 5):
    |        body z <= 0, nu = 0.49       |   u = linear Cerruti point-force
    |                                     |   solution of Q = q_x pi r^2
    |                                     |   (scaled with q_x at every level)
    +-------------------------------------+  z = -20 r
    symmetry plane y = 0 (attribute 2): u_y = 0

Load: "follower" (default, hyperelastic models) = q_x per current area along the
current surface, the analogue of the friction traction sigma on the current
contact area; "dead" = q_x per reference area along e_x.  Linear elasticity
always uses the dead load.  See docs/halfspace.md.

Outputs (--out, default results/halfspace): profiles.csv (model, q_over_mu,
x_over_r, uz_bar, x_current_over_r, ux_bar along y = 0), summary.csv,
profiles.png, map_<model>.png (uz_bar over the current (x, y) at the largest
level, mirrored to the full disc), README.md; with --runs DIR also the run files
of mfemcontact.problems.halfspace.write (surface field at every level) under DIR/<model>.
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SCENES = {"neo-hookean": "halfspace_neohookean.toml", "mooney-rivlin": "halfspace_mooneyrivlin.toml",
          "linear": "halfspace_linear.toml"}
COLOURS = {"neo-hookean": "C0", "mooney-rivlin": "C3", "linear": "k"}


def parse(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=str(ROOT / "results" / "halfspace"), help="output directory")
    ap.add_argument("--models", nargs="+", default=list(SCENES), choices=list(SCENES))
    ap.add_argument("--ratios", nargs="+", type=float, default=[0.1, 0.2, 0.4, 0.66],
                    help="traction levels q_x/mu")
    ap.add_argument("--nu", type=float, default=0.49, help="Poisson's ratio (E = 1.8 MPa)")
    ap.add_argument("--load", choices=("follower", "dead"), default="follower",
                    help="traction of the hyperelastic models")
    ap.add_argument("--direction", choices=("tangent", "fixed"), default="tangent",
                    help="follower direction: along the current surface, or fixed e_x")
    ap.add_argument("--order", type=int, default=None,
                    help="element order (F-bar at 1, none above); default: the scene's")
    ap.add_argument("--refine", type=int, default=0, help="divide every element size by 2^refine")
    ap.add_argument("--rim-size", type=float, default=None,
                    help="element size at the disc edge / r (on the whole disc if --nc-levels "
                         "is 0); default: the scene's")
    ap.add_argument("--far-size", type=float, default=None,
                    help="largest element size / r; default: the scene's")
    ap.add_argument("--growth", type=float, default=1.25, help="mesh grading factor per element")
    ap.add_argument("--nc-levels", type=int, default=None,
                    help="rim_nc_levels: mesh the disc at rim-size * 2^levels, then refine "
                         "with hanging nodes to rim-size towards the disc edge; default: the scene's")
    ap.add_argument("--rim-factor", type=float, default=None,
                    help="rim_refine_factor: the edge refinement reaches (factor - 1) r from "
                         "the edge; default: the scene's")
    ap.add_argument("--radius-factor", type=float, default=20.0, help="truncation radius and depth / r")
    ap.add_argument("--boundary-data", choices=("point", "disc"), default="point",
                    help="truncation data: Cerruti point force (theory.md section 7) or the disc load")
    ap.add_argument("--load-steps", type=int, default=1, help="initial increments per level")
    ap.add_argument("--map-extent", type=float, default=3.0, help="half width of the maps / r")
    ap.add_argument("--runs", default="", help="also write each model's run files "
                    "(mfemcontact.problems.halfspace.write) under RUNS/<model>")
    ap.add_argument("--no-plots", action="store_true")
    ap.add_argument("--verbose", action="store_true", help="print Newton iterations")
    return ap.parse_args(argv)


def scene_for(model: str, args):
    from mfemcontact.io.scene import load_scene

    base = load_scene(ROOT / "scenes" / SCENES[model])
    r = base.geometry.load_radius
    over = {"material.nu": args.nu, "loading.traction_ratios": list(args.ratios),
            "loading.load_steps": args.load_steps,
            "discretisation.refine_uniform": args.refine,
            "geometry.radius_factor": args.radius_factor,
            "geometry.height_factor": args.radius_factor}
    if args.order is not None:
        over["discretisation.order"] = args.order
        over["discretisation.locking"] = "fbar" if args.order == 1 else "none"
    if args.rim_size is not None:
        over["discretisation.rim_element_size"] = args.rim_size * r
    if args.nc_levels is not None:
        over["discretisation.rim_nc_levels"] = args.nc_levels
    if args.rim_factor is not None:
        over["discretisation.rim_refine_factor"] = args.rim_factor
    if args.far_size is not None:
        over["discretisation.element_size"] = args.far_size * r
        if args.rim_size is None and base.discretisation.rim_element_size > args.far_size * r:
            over["discretisation.rim_element_size"] = args.far_size * r
    if model != "linear":
        over["loading.traction_load"] = args.load
    return base.with_overrides(over)


def write_profiles(results, out: Path) -> Path:
    path = out / "profiles.csv"
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["model", "q_over_mu", "x_over_r", "uz_bar", "x_current_over_r", "ux_bar"])
        for res in results:
            for row in res.profile_rows():
                w.writerow([row[0], f"{row[1]:.6g}"] + [f"{v:.6g}" for v in row[2:]])
    return path


def write_summary(results, out: Path) -> Path:
    path = out / "summary.csv"
    keys = ["model", "load", "q_over_mu", "uz_bar_min", "x_at_min_over_r", "uz_bar_max",
            "x_at_max_over_r", "uz_bar_centre", "uz_bar_side", "loaded_area_ratio", "steps",
            "newton_iterations", "n_dofs", "wall_time_s"]
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(keys)
        for res in results:
            s = res.summary()
            for lv, d in zip(res.levels, s["levels"]):
                R = np.hypot(lv.X[:, 0], lv.X[:, 1]) / res.r
                centre = lv.uz_bar[np.argmin(R)]
                side = lv.uz_bar[np.argmin(np.hypot(lv.X[:, 0] / res.r, lv.X[:, 1] / res.r - 1.0))]
                w.writerow([res.model, res.load, f"{lv.q_over_mu:g}", f"{d['uz_bar_min']:.5f}",
                            f"{d['x_at_min_over_r']:.3f}", f"{d['uz_bar_max']:.5f}",
                            f"{d['x_at_max_over_r']:.3f}", f"{centre:.5f}", f"{side:.5f}",
                            f"{d['loaded_area_ratio']:.5f}", d["steps"], d["newton_iterations"],
                            res.n_dofs, f"{res.wall_time:.1f}"])
    return path


def plot_profiles(results, out: Path, nu: float) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    from mfemcontact.physics.analytic import cerruti_disc_surface_uz

    fig, axes = plt.subplots(1, 2, figsize=(12, 5.4), sharey=True)
    xs = np.linspace(-3, 3, 601)
    closed = cerruti_disc_surface_uz(xs, 0.0 * xs, 1.0, 1.0, 1.0, nu)  # q = G = r = 1: uz_bar
    styles = [":", "-.", "--", "-"]
    levels = sorted({lv.q_over_mu for res in results for lv in res.levels})
    for res in results:
        c = COLOURS.get(res.model, None)
        for lv in res.levels:
            k = levels.index(lv.q_over_mu)
            t = lv.profile_table(res.r)
            keep = np.abs(t["x_over_r"]) <= 3.0
            axes[0].plot(t["x_over_r"][keep], t["uz_bar"][keep], styles[(k - len(levels)) % 4],
                         color=c, lw=1.3)
        lv = res.levels[-1]
        t = lv.profile_table(res.r)
        # linear elasticity has no current configuration: plotted at the reference x
        x = t["x_over_r"] if res.model == "linear" else t["x_current_over_r"]
        keep = np.abs(x) <= 3.0
        axes[1].plot(x[keep], t["uz_bar"][keep], "o-", ms=3, color=c,
                     label=f"{res.model} ({res.load})")
    for ax in axes:
        ax.plot(xs, closed, color="0.5", lw=3, alpha=0.45, zorder=0)
        ax.axhline(0, color="0.8", lw=0.8, zorder=0)
        for xv in (-1, 1):
            ax.axvline(xv, color="0.85", lw=0.8, zorder=0)
        ax.set_xlim(-3, 3)
        ax.grid(alpha=0.3)
    axes[0].set_xlabel("reference x / r  (y = 0; traction along +x; disc |x| < r)")
    axes[1].set_xlabel("current x / r  (y = 0; linear: reference x)")
    axes[0].set_ylabel("uz_bar = u_z mu / (q_x r)   (> 0: out of the body, towards a plate)")
    axes[0].set_title("all levels, reference position")
    axes[1].set_title(f"q/mu = {levels[-1]:g}, current position")
    handles = [Line2D([], [], color=COLOURS.get(res.model), lw=2, label=res.model) for res in results]
    handles += [Line2D([], [], color="0.3", ls=styles[(k - len(levels)) % 4], label=f"q/mu = {q:g}")
                for k, q in enumerate(levels)]
    handles.append(Line2D([], [], color="0.5", lw=3, alpha=0.45, label="linear closed form"))
    axes[0].legend(handles=handles, fontsize=8, loc="upper right", ncol=2)
    axes[1].plot([], [], color="0.5", lw=3, alpha=0.45, label="linear closed form")
    axes[1].legend(fontsize=8, loc="upper right")
    fig.suptitle(f"Half-space under a uniform tangential traction q_x on a disc of radius r, nu = {nu:g}")
    fig.tight_layout()
    path = out / "profiles.png"
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def plot_map(res, out: Path, extent: float, vmax: float | None = None) -> Path:
    """uz_bar over the current (x, y) at the largest level, mirrored to y < 0."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.tri as mtri

    lv = res.levels[-1]
    r = res.r
    X, u, uz = lv.X / r, lv.u / r, lv.uz_bar
    keep = (np.abs(X[:, 0]) <= 2 * extent) & (X[:, 1] <= 2 * extent)
    X, u, uz = X[keep], u[keep], uz[keep]
    mirror = X[:, 1] > 1e-9
    Xf = np.concatenate([X[:, :2], X[mirror, :2] * [1, -1]])
    small_strain = res.model == "linear"  # no current configuration: reference positions
    xf = Xf + (0.0 if small_strain else np.concatenate([u[:, :2], u[mirror, :2] * [1, -1]]))
    zf = np.concatenate([uz, uz[mirror]])
    tri_ref = mtri.Triangulation(Xf[:, 0], Xf[:, 1])
    tri = mtri.Triangulation(xf[:, 0], xf[:, 1], tri_ref.triangles)
    vmax = float(np.abs(zf).max()) if vmax is None else vmax
    fig, ax = plt.subplots(figsize=(6.4, 5.4))
    levels = np.linspace(-vmax, vmax, 41)
    cs = ax.tricontourf(tri, np.clip(zf, -vmax, vmax), levels=levels, cmap="RdBu_r")
    fig.colorbar(cs, ax=ax, label="uz_bar = u_z mu / (q_x r)", format="%.3f")
    # loaded disc edge, current configuration
    rim = np.abs(np.hypot(Xf[:, 0], Xf[:, 1]) - 1.0) < 1e-6
    ang = np.arctan2(Xf[rim, 1], Xf[rim, 0])
    o = np.argsort(ang)
    if not small_strain:
        ax.plot(np.r_[xf[rim, 0][o], xf[rim, 0][o][:1]], np.r_[xf[rim, 1][o], xf[rim, 1][o][:1]],
                "k--", lw=1, label="loaded disc edge (current)")
    th = np.linspace(0, 2 * np.pi, 200)
    ax.plot(np.cos(th), np.sin(th), ":", color="0.4", lw=0.8, label="disc edge (reference)")
    ax.set_xlim(-extent, extent)
    ax.set_ylim(-extent, extent)
    ax.set_aspect("equal")
    where = "reference (small strain)" if small_strain else "current"
    ax.set_xlabel(f"{where} x / r   (traction along +x)")
    ax.set_ylabel(f"{where} y / r")
    ax.legend(fontsize=7, loc="lower left")
    ax.set_title(f"{res.model} ({res.load}), q/mu = {lv.q_over_mu:g}: "
                 f"uz_bar in [{uz.min():.4f}, {uz.max():.4f}]", fontsize=9)
    fig.tight_layout()
    path = out / f"map_{res.model.replace('-', '')}.png"
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def write_readme(results, out: Path, argv, wall: float) -> Path:
    cmd = "python drivers/halfspace_cerruti.py" + ("" if not argv else " " + " ".join(argv))
    lines = ["# Half-space under a tangential traction (docs/theory.md section 7)", "",
             "Made by", "", "```sh", ". .venv/bin/activate", cmd, "```", "",
             f"({wall:.0f} s wall in total on the 2 shared cores of the build machine). "
             "Files: `profiles.csv` (model, q_over_mu, x_over_r [reference], uz_bar, "
             "x_current_over_r, ux_bar, along y = 0 on z = 0, uz_bar = u_z mu / (q_x r), "
             "u_z > 0 out of the body), `summary.csv` (extremes per model and level; "
             "uz_bar_centre at the disc centre, uz_bar_side at (0, r)), `profiles.png`, "
             "`map_<model>.png` (uz_bar over the current (x, y) at the largest level, "
             "mirrored to y < 0). Discussion and the linear accuracy table: the half-space section of the top-level "
             "`README.md`; more in `docs/halfspace.md`.", "",
             "| model | load | q/mu | uz_bar min (x/r) | uz_bar max (x/r) | centre | side (0, r) | p | hexes | n dofs | wall (s) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for res in results:
        s = res.summary()
        lv, d = res.levels[-1], s["levels"][-1]
        R = np.hypot(lv.X[:, 0], lv.X[:, 1]) / res.r
        centre = lv.uz_bar[np.argmin(R)]
        side = lv.uz_bar[np.argmin(np.hypot(lv.X[:, 0] / res.r, lv.X[:, 1] / res.r - 1.0))]
        lines.append(f"| {res.model} | {res.load} | {lv.q_over_mu:g} | {d['uz_bar_min']:.4f} "
                     f"({d['x_at_min_over_r']:.2f}) | {d['uz_bar_max']:.4f} ({d['x_at_max_over_r']:.2f}) "
                     f"| {centre:.4f} | {side:.4f} | {res.order} | {res.n_elements} | {res.n_dofs} "
                     f"| {res.wall_time:.0f} |")
    path = out / "README.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parse(argv)
    from mfemcontact.problems import halfspace

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print("options in effect:")
    for k, v in sorted(vars(args).items()):
        print(f"  --{k.replace('_', '-'):<16} {v}")
    t0 = time.perf_counter()
    results = []
    for model in args.models:
        scene = scene_for(model, args)
        print(f"\n== {model}: scene {SCENES[model]} (load {scene.loading.traction_load if model != 'linear' else 'dead'}, "
              f"p = {scene.discretisation.order})")
        runs = Path(args.runs) / model.replace("-", "") if args.runs else None
        res = halfspace.run(scene, runs, boundary_data=args.boundary_data,
                            verbose=args.verbose, direction=args.direction, growth=args.growth)
        for e in res.history:
            print(f"  q/mu {e['q_over_mu']:.4f}: {'ok' if e['converged'] else 'FAILED'}, "
                  f"{e['iterations']} Newton iterations, {e['wall_time']:.1f} s {e['reason']}")
        print(f"  {res.n_elements} hexes, {res.n_dofs} dofs, {res.wall_time:.1f} s"
              + ("" if res.completed else f"; INCOMPLETE: {res.reason}"))
        for lv in res.levels:
            uz = lv.uz_bar
            print(f"  q/mu = {lv.q_over_mu:<5g} uz_bar in [{uz.min():+.5f}, {uz.max():+.5f}], "
                  f"loaded area ratio {lv.loaded_area_ratio:.4f}")
        results.append(res)
    wall = time.perf_counter() - t0
    files = [write_profiles(results, out), write_summary(results, out)]
    if not args.no_plots:
        files.append(plot_profiles(results, out, args.nu))
        hyper = [res for res in results if res.model != "linear"]
        vmax = max((float(np.abs(res.levels[-1].uz_bar[np.hypot(*res.levels[-1].X[:, :2].T)
                                                         <= 3 * args.map_extent * res.r]).max())
                    for res in hyper), default=None)
        for res in results:
            files.append(plot_map(res, out, args.map_extent, None if res.model == "linear" else vmax))
    files.append(write_readme(results, out, argv, wall))
    print(f"\ntotal {wall:.1f} s; wrote " + ", ".join(str(p) for p in files))
    return 0 if all(res.completed for res in results) else 1


if __name__ == "__main__":
    sys.exit(main())
