#!/usr/bin/env python
"""The nodal contact area against the rim-fitted one, per step of a run (its surface snapshots).

    python tools/rim_fitted_area.py runs/resolution/P0.27_p1_h6.5um --steps 12

Per snapshot: plate travel d (mm), the nodal area (tributary areas of the nodes in contact,
the area every table reports), the rim-fitted area (:func:`mfemcontact.physics.contact_area.
rim_fitted_area`: p^2 fitted around each face the rim crosses, the face cut where the fit is
positive; O(h^2) on a Hertz field), their ratio, the rim faces and how noisy the pressure is
near the rim (the RMS residual of a local quadratic fit of p over 3.5 face sizes, over the
contact nodes in the outer 5 % of the contact radius, as a fraction of p_max).  Areas of the
full body (the half model doubled).  A diagnostic: the fit needs a pressure that is smooth up
to the rim; where separated spots sit near the rim (the detachment zone of the sliding
contact) or the nodal pressures oscillate, it is not (README, the published resolution).
"""

from __future__ import annotations

import argparse
import glob
import sys
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mfemcontact.io.output import snapshot_lump  # noqa: E402
from mfemcontact.physics.mechanisms import contact_centre  # noqa: E402
from mfemcontact.physics.contact_area import polygon_areas, rim_fitted_area  # noqa: E402


def rim_noise(xy: np.ndarray, p: np.ndarray, active: np.ndarray, radius: float) -> float:
    """Median RMS residual of a local quadratic fit of p (within ``radius`` m) at the contact
    nodes in the outer 5 % of the contact radius, over max p."""
    idx = np.flatnonzero(active)
    if idx.size < 12:
        return float("nan")
    centre = contact_centre(xy, active)
    r = np.hypot(*(xy[idx] - centre).T)
    tree = cKDTree(xy[idx])
    out = []
    for i in idx[r >= 0.95 * r.max()]:
        nb = idx[tree.query_ball_point(xy[i], radius)]
        if nb.size < 12:
            continue
        x = (xy[nb] - xy[i]) / radius
        X = np.column_stack([np.ones(nb.size), x, x[:, 0] ** 2, x[:, 0] * x[:, 1], x[:, 1] ** 2])
        c, *_ = np.linalg.lstsq(X, p[nb], rcond=None)
        out.append(np.sqrt(np.mean((X @ c - p[nb]) ** 2)))
    return float(np.median(out) / p[idx].max()) if out else float("nan")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run", help="a run folder with surface/reference.npz and surface/step_*.npz")
    ap.add_argument("--steps", type=int, help="only the first N snapshots")
    ap.add_argument("--symmetry", type=float, default=2.0, help="full body / model (2: half model)")
    args = ap.parse_args(argv)
    surf = Path(args.run) / "surface"
    if not (surf / "reference.npz").exists():
        print(f"error: run: {surf / 'reference.npz'} not found (a run folder with surface snapshots)",
              file=sys.stderr)
        return 2
    ref = np.load(surf / "reference.npz")
    faces, prim = ref["face_nodes"], ref["primary"]
    lump = snapshot_lump(ref)
    print("d [mm]   A nodal [mm^2]  A fitted [mm^2]  fitted/nodal  rim faces  p noise at the rim")
    for f in sorted(glob.glob(str(surf / "step_*.npz")))[: args.steps]:
        z = np.load(f)
        on = z["active"] > 0.5
        p = np.maximum(-z["lam_N"], 0.0)
        act_all = np.asarray(lump.T @ on.astype(float)).ravel() > 0.5 - 1e-12  # hanging: from masters
        p_all = np.asarray(lump.T @ p).ravel()
        xy_all = z["x_all"][:, :2]
        fit = rim_fitted_area(xy_all, faces[:, :4], faces, act_all, p_all)
        nodal = float(z["A"][on].sum())
        touched = act_all[faces].any(axis=1)  # the faces in contact: their median size
        size = float(np.sqrt(np.median(polygon_areas(xy_all[faces[touched, :4]])))) if touched.any() else 0.0
        noise = rim_noise(xy_all[prim], p, on, 3.5 * size)
        s = args.symmetry * 1e6
        print(f"{float(z['d']) * 1e3:7.4f}  {nodal * s:14.5f}  {fit['A'] * s:15.5f}  {fit['A'] / nodal:12.5f}"
              f"  {fit['n_rim']:9d}  {noise:.2e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
