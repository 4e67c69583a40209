#!/usr/bin/env python
"""How far the free surface around the contact is compressed in its plane (a run's surface snapshots).

    python tools/surface_stretch.py runs/stability/hard_experiment_fine
    python tools/surface_stretch.py runs/resolution/P0.27_p1_h6.5um --csv stretch.csv
    python tools/surface_stretch.py runs/stability/hard_experiment runs/stability/reference_P2.12 \
        --csv-dir results/stability --png results/stability/surface_stretch.png

Per snapshot (plate travel d in mm): the smallest in-plane principal stretch lambda_1 of the
surface faces (mfemcontact.physics.surface_stretch, at face centres) among those in contact
(all four corners) and among the open ones within 1.5 contact radii, where the smallest lies
(r/R from the contact's centre, physics.mechanisms.contact_centre, over the largest contact
radius, x/R with the plate moving in +x: x > 0 is the leading side), and the area of open faces
below the creasing stretch 0.65 of
a compressed neo-Hookean half-space (Hong, Zhao & Suo 2009; Biot's wrinkling at 0.544). A
free surface that approaches those stretches can fold, and the quasi-static Newton matrix
becomes singular where it does. Reads ``surface/reference.npz`` (X_all, face_nodes, primary)
and ``surface/step_*.npz`` (x_all, state); snapshots of another mesh (rim following) are
skipped; hanging nodes count as in contact where one of their masters is.
"""

from __future__ import annotations

import argparse
import csv
import glob
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from mfemcontact.io.output import snapshot_lump  # noqa: E402
from mfemcontact.physics.mechanisms import contact_centre  # noqa: E402
from mfemcontact.physics.surface_stretch import CREASE_STRETCH, face_centres, face_stretches  # noqa: E402


def stretch_history(run: Path) -> list[dict]:
    ref = np.load(run / "surface" / "reference.npz")
    X, faces, prim = ref["X_all"], ref["face_nodes"], ref["primary"]
    # the lumping (primary x all nodes): a hanging node is in contact where a master is
    lump = snapshot_lump(ref)
    lump.data[:] = 1.0
    a0 = np.linalg.norm(np.cross(X[faces[:, 2]] - X[faces[:, 0]], X[faces[:, 3]] - X[faces[:, 1]]), axis=1) / 2
    rows = []
    for f in sorted(glob.glob(str(run / "surface" / "step_*.npz"))):
        z = np.load(f)
        x, st = z["x_all"], z["state"]
        if x.shape != X.shape or st.size != prim.size:
            continue
        contact_all = (lump.T @ (st > 0).astype(float)) > 0
        if not contact_all.any():
            continue
        lam = face_stretches(X, x, faces)[:, 0]
        c = face_centres(x, faces)
        pts = x[contact_all]
        centre = contact_centre(x, contact_all)
        R = float(np.hypot(*(pts[:, :2] - centre).T).max())
        r = np.hypot(*(c[:, :2] - centre).T) / R
        s = (c[:, 0] - centre[0]) / R
        in_c = contact_all[faces[:, :4]].all(axis=1)
        near_open = (~contact_all[faces[:, :4]].any(axis=1)) & (r < 1.5)
        row = {"d_mm": float(z["d"]) * 1e3}
        for name, m in (("contact", in_c), ("open", near_open)):
            if m.any():
                k = np.flatnonzero(m)[np.argmin(lam[m])]
                row.update({f"lam1_{name}": lam[k], f"r_{name}": r[k], f"x_{name}": s[k]})
        row["open_area_below_crease_mm2"] = float(a0[near_open & (lam < CREASE_STRETCH)].sum() * 1e6)
        rows.append(row)
    return rows


def _write_csv(path: Path, rows: list[dict]) -> None:
    keys = sorted({k for r in rows for k in r}, key=lambda k: (k != "d_mm", k))
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)


def _plot(histories: dict, png: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mfemcontact.physics.surface_stretch import BIOT_STRETCH
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for name, rows in histories.items():
        d = [r["d_mm"] for r in rows]
        line, = ax.plot(d, [r.get("lam1_open", np.nan) for r in rows], label=f"{name}: open, within 1.5 R")
        ax.plot(d, [r.get("lam1_contact", np.nan) for r in rows], "--", color=line.get_color(),
                label=f"{name}: in contact")
    ax.axhline(CREASE_STRETCH, color="k", lw=0.8, ls=":")
    ax.axhline(BIOT_STRETCH, color="k", lw=0.8, ls="-.")
    ax.text(0.0, CREASE_STRETCH + 0.005, "creasing (plane strain)", fontsize=8)
    ax.text(0.0, BIOT_STRETCH + 0.005, "Biot wrinkling (plane strain)", fontsize=8)
    ax.set_xlabel("plate travel d [mm]")
    ax.set_ylabel("smallest in-plane stretch of the surface")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(png, dpi=120)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", type=Path, nargs="+")
    ap.add_argument("--csv", type=Path, help="write the rows of the (one) run here")
    ap.add_argument("--csv-dir", type=Path, help="write surface_stretch_<run>.csv of every run here")
    ap.add_argument("--png", type=Path, help="plot the smallest stretches against d here")
    a = ap.parse_args(argv)
    histories = {}
    for run in a.runs:
        if not (run / "surface" / "reference.npz").exists():
            print(f"error: {run}/surface/reference.npz not found (a run with surface snapshots)", file=sys.stderr)
            return 2
        rows = stretch_history(run)
        histories[run.name] = rows
        print(run.name)
        for r in rows:
            print(f"  d = {r['d_mm']:.4f} mm: in contact lambda_1 min {r.get('lam1_contact', np.nan):.3f} "
                  f"(r/R {r.get('r_contact', np.nan):.2f}, x/R {r.get('x_contact', np.nan):+.2f}); open within 1.5 R "
                  f"{r.get('lam1_open', np.nan):.3f} (r/R {r.get('r_open', np.nan):.2f}, x/R {r.get('x_open', np.nan):+.2f}); "
                  f"open area below {CREASE_STRETCH} {r['open_area_below_crease_mm2']:.4f} mm^2")
        if rows and a.csv_dir:
            a.csv_dir.mkdir(parents=True, exist_ok=True)
            _write_csv(a.csv_dir / f"surface_stretch_{run.name}.csv", rows)
    if a.csv and len(a.runs) == 1 and histories[a.runs[0].name]:
        _write_csv(a.csv, histories[a.runs[0].name])
    if a.png:
        _plot(histories, a.png)
    return 0


if __name__ == "__main__":
    sys.exit(main())
