"""Picture of the two static refinements of the contact region (accuracy against cost).

Sample run:
    python drivers/rim_band_mesh.py --load 0.27          # results/accuracy_cost/rim_band_mesh.png

Left: the study refinement, every element meeting the ball 1.4 a_H around the
summit refined with hanging nodes to a_H/8.  Right: the ball at a_H/8 and a band
0.35 a_H on either side of the Hertz circle (dashed) at a_H/16
(``discretisation.rim_band``), the path the contact rim sweeps while the contact
shrinks under shear.  The candidate contact faces are drawn in the reference
configuration, seen from the plane (x, y in units of a_H); the titles give the
unknowns of each problem.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--load", type=float, default=0.27)
    ap.add_argument("--band", type=float, default=0.35)
    ap.add_argument("--out", default=str(ROOT / "results" / "accuracy_cost" / "rim_band_mesh.png"))
    args = ap.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection

    from mfemcontact.io.plots import save_figure
    from mfemcontact.runner import build_contact_problem
    from mfemcontact.io.scene import load_scene

    scene = load_scene(ROOT / "scenes" / f"sphere_shear_P{args.load:g}_neohookean.toml")
    aH = scene.hertz_radius
    cases = [("ball 1.4 a_H at a_H/8 (study)", {"discretisation.rim_element_size": round(aH / 8 * 1e7) * 1e-7}),
             (f"ball at a_H/8, band {args.band:g} a_H at a_H/16",
              {"discretisation.rim_element_size": round(aH / 16 * 1e7) * 1e-7, "discretisation.rim_band": args.band})]
    fig, axes = plt.subplots(1, 2, figsize=(9, 4.6))
    for ax, (title, over) in zip(axes, cases):
        prob = build_contact_problem(scene.with_overrides(over))
        s = prob.surface
        X = prob.body.X[s.all_nodes] / aH
        corners = s.face_nodes[:, :4] if s.face_nodes.shape[1] in (4, 9) else s.face_nodes
        quads = X[corners][:, [0, 1, 2, 3], :2]
        keep = np.abs(quads).max(axis=(1, 2)) < 1.8
        ax.add_collection(PolyCollection(quads[keep], facecolors="none", edgecolors="k", linewidths=0.3))
        t = np.linspace(0, 2 * np.pi, 200)
        ax.plot(np.cos(t), np.sin(t), "r--", lw=0.8)
        ax.set_xlim(-1.7, 1.7)
        ax.set_ylim(0, 1.7)
        ax.set_aspect("equal")
        ax.set_xlabel("x / a_H")
        ax.set_ylabel("y / a_H")
        ax.set_title(f"{title}\n{prob.size} unknowns", fontsize=9)
    fig.suptitle(f"P = {args.load:g} N, neo-Hookean: candidate contact faces (half model y >= 0)", fontsize=10)
    fig.tight_layout()
    print(f"wrote {save_figure(fig, Path(args.out))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
