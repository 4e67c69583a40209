"""make demo: the P = 0.27 N neo-Hookean sphere/plane shear run on a coarse mesh, then the same
run with rim-following adaptive refinement (``--no-adaptive`` skips it), whose adapted surface
mesh at the static point is ``OUT/rim_following/surface_mesh.png``.

Sample runs:
    python drivers/demo.py --out results/demo
    python drivers/demo.py --scene scenes/demo_shear.toml --out /tmp/demo

Boundary conditions (half model y >= 0, theory.md section 1):

          rigid plane z = 0 (glass), moves in +x at V after the normal loading
    ======================================================  ---> V
                        .-~~~~-.      cap: candidate contact surface
                  _____/        \\_____
                 |                    |   free surface
                 |      PDMS          |   y = 0: symmetry (u_y = 0)
                 |____________________|
                 ^^^^^^^^^^^^^^^^^^^^^^   bottom: clamped, rigid translation w in z,
                          P                with sum of reactions = P (force control)
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scene", default=str(ROOT / "scenes" / "demo_shear.toml"))
    ap.add_argument("--out", default=str(ROOT / "results" / "demo"))
    ap.add_argument("--no-adaptive", action="store_true", help="skip the rim-following run")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT / "drivers"))
    from sphere_shear import run

    from mfemcontact.io.scene import load_scene
    from mfemcontact.io.scene_text import format_options

    scene = load_scene(args.scene)
    print(format_options(scene))
    res, row = run(scene, Path(args.out))
    last = res.history[-1]
    print(f"status {res.status}; {len(res.history)} steps, {res.info['n_unknowns']} unknowns, "
          f"wall {res.info['wall_time']:.1f} s")
    print(f"final: d = {last['d'] * 1e3:.3f} mm, Q = {last['Q']:.4f} N, A = {last['A'] * 1e6:.4f} mm^2, "
          f"Q/(sigma A) = {last['Q'] / (scene.effects.shear_strength * last['A']):.4f}")
    print(f"static point: A_s/A_0 = {row['As_over_A0']:.4f}, d_s = {row['ds'] * 1e3:.3f} mm, "
          f"l_par/l_perp = {row['lpar_over_lperp_s']:.3f}; figures in {args.out}")
    if args.no_adaptive:
        return 0 if res.status == "ok" else 1
    return adaptive_run(scene, Path(args.out)) if res.status == "ok" else 1


def adaptive_run(scene, out: Path) -> int:
    """The demo scene with rim-following refinement into ``out/rim_following``."""
    from sphere_shear import run

    # the same scene with the finest level following the contact front (theory.md 3.3): the
    # surface layer of two rim elements, one level short of the rim size, refined after each
    # committed step within 1 + 1 rim elements (amr_margin, amr_buffer) of the fronts; the
    # finest element a_H/9 (0.1 mm), three hanging-node levels on the graded mesh
    adaptive = scene.with_overrides({"discretisation.rim_following": True, "discretisation.rim_band": 0.0,
                                     "discretisation.rim_element_size": 0.1e-3,
                                     "discretisation.rim_nc_levels": 3, "discretisation.rim_depth_layers": 2,
                                     "discretisation.amr_margin": 1.0, "discretisation.amr_buffer": 1.0})
    print("rim following: " + ", ".join(f"{k} = {v}" for k, v in (
        ("rim_element_size", adaptive.discretisation.rim_element_size),
        ("rim_nc_levels", adaptive.discretisation.rim_nc_levels),
        ("rim_depth_layers", adaptive.discretisation.rim_depth_layers),
        ("amr_margin", adaptive.discretisation.amr_margin))))
    res2, row2 = run(adaptive, out / "rim_following", progress=False)
    from mfemcontact.io import plots

    if row2["ds"] == row2["ds"]:  # early in the shear: the finest level around the rim and the stick zone
        plots.plot_surface_mesh(out / "rim_following", 0.1 * row2["ds"], out / "rim_following",
                                name="surface_mesh_early.png")
    info = res2.info
    print(f"rim following: status {res2.status}; {info.get('adaptions', 0)} adaptions, unknowns "
          f"{info['n_unknowns']} -> {info.get('final_unknowns')} (peak {info.get('peak_unknowns')}); "
          f"A_s/A_0 = {row2['As_over_A0']:.4f}, d_s = {row2['ds'] * 1e3:.3f} mm; adapted mesh in "
          f"{out / 'rim_following' / 'surface_mesh.png'}")
    return 0 if res2.status == "ok" else 1


if __name__ == "__main__":
    sys.exit(main())
