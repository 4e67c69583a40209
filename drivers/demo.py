"""make demo: the P = 0.27 N neo-Hookean sphere/plane shear run on a coarse mesh.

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
    return 0 if res.status == "ok" else 1


if __name__ == "__main__":
    sys.exit(main())
