#!/usr/bin/env python
"""Node-to-node roughness of the contact pressure in a run's surface snapshots.

    python tools/pressure_roughness.py runs/resolution/P0.27_p1_h9.1um runs/resolution/P0.27_p1_h26um_dt0.15
    python tools/pressure_roughness.py RUN ... --d 0.12 0.24 --out results/resolution/pressure_roughness.csv
    python tools/pressure_roughness.py runs/resolution/P0.27_p1_h9.1um --map results/resolution/pressure_roughness.png

Does the pressure field inside the contact resolve a smooth field, or does it carry a
node-scale part?  At each node i of the contact interior (in contact with all its surface
neighbours, r/R in 0.5-0.9 (``--band``) of the largest contact radius R about the contact's centre) the
deviation from its neighbours' mean, c_i = p_i - mean_j p_j, is read, and per snapshot

- ``roughness`` = rms(c) / median(p) over those nodes.  A smooth field gives O(h^2)
  (-h^2 laplacian(p) / 4 on a square grid): it falls 4x per halving of h (more slowly towards
  the rim, where p goes like the square root of the distance to it).  A node-scale part gives a
  value that does not fall with h;
- ``neighbour_corr`` = mean over neighbour pairs of c_i c_j / mean(c^2): positive for a smooth
  field (c follows p''), about -0.4 for uncorrelated node-to-node noise on a square grid of
  4 neighbours (c_i = e_i - (e_j1 + ... + e_j4) / 4);
- ``roughness_T_stick``: the same roughness of the tangential traction |lambda_T| over the
  interior nodes that stick (``n_stick`` of them; at a slipping node |lambda_T| = sigma);
- ``spots_pct``: the separated spots inside the contact line (physics.mechanisms.
  enclosed_separations), % of the nodal contact area.

Read at the end of the normal loading (d = 0), at the given travels ``--d`` (mm, nearest
snapshot) and at the static point's step (the first shear step past summary.stick_zone_point's
``d_hi``).  Neighbours are the surface graph of physics.mechanisms.surface_adjacency (edge
neighbours on bilinear faces, all nodes of a face at higher order: at p = 2 the stencil is the
face, so compare p = 2 with p = 2).  Snapshots: ``surface/step_*.npz`` (io.output.SurfaceSnapshots).
"""

from __future__ import annotations

import argparse
import csv
import glob
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

COLUMNS = ["run", "point", "band", "d_mm", "n_nodes", "roughness", "neighbour_corr", "n_stick", "roughness_T_stick",
           "spots_pct"]


def _unit_graph(adjacency):
    """The neighbour graph of ``adjacency`` (symmetric, (n, n)) as a CSR of ones without its
    diagonal."""
    G = adjacency.tocsr().astype(float)
    G.setdiag(0.0)
    G.eliminate_zeros()
    G.data[:] = 1.0
    return G


def neighbour_mean(G, p: np.ndarray) -> np.ndarray:
    """Mean of ``p`` over the neighbours of each node in the unit graph ``G`` (p itself where a
    node has none)."""
    deg = np.diff(G.indptr)
    return np.where(deg > 0, np.asarray(G @ p).ravel() / np.maximum(deg, 1), p)


def roughness(adjacency, p: np.ndarray, mask: np.ndarray) -> tuple[float, float]:
    """(rms(c) / median(p), neighbour correlation of c) over the nodes of ``mask``, with
    c_i = p_i - mean of p over the neighbours of i in ``adjacency`` (symmetric, (n, n); its
    diagonal and values are ignored)."""
    G = _unit_graph(adjacency)
    p = np.asarray(p, float)
    c = p - neighbour_mean(G, p)
    idx = np.flatnonzero(np.asarray(mask, bool) & (np.diff(G.indptr) > 0))
    if idx.size < 2:
        return float("nan"), float("nan")
    ci = c[idx]
    pairs = G[idx][:, idx].tocoo()
    corr = float(np.sum(ci[pairs.row] * ci[pairs.col]) / max(pairs.nnz, 1) / np.mean(ci ** 2))
    return float(np.sqrt(np.mean(ci ** 2)) / np.median(p[idx])), corr


def interior(adjacency, active: np.ndarray, xy: np.ndarray, band=(0.5, 0.9)) -> np.ndarray:
    """The contact nodes all of whose neighbours are in contact, at r/R in ``band`` (r from the
    contact's centre, physics.mechanisms.contact_centre; R the largest r of a contact node)."""
    from mfemcontact.physics.mechanisms import contact_centre

    G = _unit_graph(adjacency)
    on = np.asarray(active, bool)
    nb_on = np.asarray(G @ on.astype(float)).ravel()
    r = np.hypot(*(xy - contact_centre(xy, on)).T)
    R = r[on].max()
    return on & (nb_on == np.diff(G.indptr)) & (r >= band[0] * R) & (r < band[1] * R)


def _open_run(run: Path) -> dict:
    """A run folder's surface: the unit neighbour graph ``G`` of its contact nodes, their
    reference positions ``xy``, the candidate surface's edge ``outer``, the snapshot ``files``,
    their travels ``d`` (m), the history ``rows`` and ``static``, the index of the static
    point's snapshot (the first shear row past the stick zone's release; None without one)."""
    from mfemcontact.io.output import read_history, snapshot_lump
    from mfemcontact.io.summary import stick_zone_point, zone_end_row
    from mfemcontact.physics.mechanisms import candidate_edge, surface_adjacency

    ref = np.load(run / "surface" / "reference.npz")
    prim, X = ref["primary"], ref["X_all"]
    files = sorted(glob.glob(str(run / "surface" / "step_*.npz")))
    rows = read_history(run / "history.csv")
    released = stick_zone_point(rows, run / "surface") is not None
    return dict(G=_unit_graph(surface_adjacency(ref["face_nodes"], snapshot_lump(ref), prim.size)),
                xy=X[prim, :2], outer=candidate_edge(X[prim]), files=files,
                d=np.array([float(np.load(f)["d"]) for f in files]), rows=rows,
                normal_end=max(i for i, r in enumerate(rows) if r.get("phase") != "shear"),
                static=zone_end_row(rows, run / "surface") if released else None)


def run_rows(run: Path, d_mm=(), band=(0.5, 0.9)) -> list[dict]:
    """The rows of one run folder: d = 0, the travels ``d_mm`` and the static point, over the
    interior contact nodes at r/R in ``band``."""
    from mfemcontact.physics.mechanisms import enclosed_separations

    o = _open_run(run)
    G, xy, d = o["G"], o["xy"], o["d"]
    picks = [("d = 0", o["normal_end"])]
    picks += [(f"d = {v:g} mm", int(np.argmin(np.abs(d - v * 1e-3)))) for v in d_mm]
    if o["static"] is not None:
        picks.append(("static point", o["static"]))
    out = []
    for point, k in picks:
        with np.load(o["files"][k]) as s:
            on, p, A, state = s["active"] > 0.5, np.abs(s["lam_N"]), s["A"], s["state"]
            t = np.linalg.norm(s["lam_T"], axis=1)
        inner = interior(G, on, xy, band)
        rough, corr = roughness(G, p, inner)
        stick = inner & (state == 1)
        rough_t = roughness(G, t, stick)[0] if stick.sum() >= 2 else float("nan")
        spots = enclosed_separations(G, on, o["outer"])
        out.append(dict(run=f"{run.parent.name}/{run.name}", point=point, band=f"{band[0]:g}-{band[1]:g}",
                        d_mm=round(d[k] * 1e3, 5), n_nodes=int(inner.sum()), roughness=round(rough, 5),
                        neighbour_corr=round(corr, 3), n_stick=int(stick.sum()), roughness_T_stick=round(rough_t, 5),
                        spots_pct=round(100 * A[spots].sum() / A[on].sum(), 3)))
    return out


def plot_map(run: Path, out: Path, d_mm: float | None = None) -> Path:
    """p / pbar - 1 on the contact nodes (pbar the neighbours' mean) at the end of the normal
    load and at the static point (or at ``d_mm``), the separated spots inside the contact line
    in black; reference positions, half model."""
    from mfemcontact.io.plots import plt, save_figure
    from mfemcontact.physics.mechanisms import enclosed_separations

    o = _open_run(run)
    G, xy, d = o["G"], o["xy"], o["d"]
    k1 = o["static"] if d_mm is None else int(np.argmin(np.abs(d - d_mm * 1e-3)))
    if k1 is None:
        raise ValueError(f"{run}: no static point (the stick zone is not released); give d_mm")
    fig, axes = plt.subplots(1, 3, figsize=(12.5, 4.0), gridspec_kw=dict(width_ratios=[1, 1, 0.03]))
    for ax, k in zip(axes[:2], (o["normal_end"], k1)):
        with np.load(o["files"][k]) as s:
            on, p = s["active"] > 0.5, np.abs(s["lam_N"])
        dev = p / np.maximum(neighbour_mean(G, p), 1e-30) - 1.0
        spots = enclosed_separations(G, on, o["outer"])
        sc = ax.scatter(xy[on, 0] * 1e3, xy[on, 1] * 1e3, c=np.clip(dev[on], -0.3, 0.3), s=2, cmap="RdBu_r",
                        vmin=-0.3, vmax=0.3, linewidths=0)
        ax.scatter(xy[spots, 0] * 1e3, xy[spots, 1] * 1e3, c="k", s=4, linewidths=0)
        ax.set_title(f"d = {d[k] * 1e3:.3f} mm: {int(spots.sum())} spot nodes (black)")
        ax.set_aspect("equal")
        ax.set_xlabel("X [mm] (plate moves in +x)")
    axes[0].set_ylabel("Y [mm]")
    fig.colorbar(sc, cax=axes[2], label="p / mean of neighbours - 1")
    fig.suptitle(f"{run.parent.name}/{run.name}: node-to-node part of the contact pressure")
    return save_figure(fig, out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--d", type=float, nargs="*", default=[0.12, 0.24], help="travels to read, mm (nearest snapshot)")
    ap.add_argument("--band", type=float, nargs=2, default=[0.5, 0.9], metavar=("LO", "HI"),
                    help="r/R band of the nodes read (default 0.5 0.9)")
    ap.add_argument("--out", type=Path, help="CSV to write (rows of the same run, point and band replaced)")
    ap.add_argument("--map", type=Path, help="PNG of p / pbar - 1 of the first run at d = 0 and the static point")
    args = ap.parse_args(argv)
    from mfemcontact.io.output import write_table

    if not 0.0 <= args.band[0] < args.band[1] <= 1.0:
        print(f"error: --band {args.band[0]:g} {args.band[1]:g}: need 0 <= LO < HI <= 1", file=sys.stderr)
        return 2
    missing = [str(run) for run in args.runs if not (run / "surface" / "reference.npz").exists()]
    if missing:
        print(f"error: no surface snapshots (surface/reference.npz) in {', '.join(missing)}", file=sys.stderr)
        return 2
    rows = [r for run in args.runs for r in run_rows(run, args.d, tuple(args.band))]
    for r in rows:
        print("  ".join(f"{k} {r[k]}" for k in COLUMNS), flush=True)
    if args.out:
        new = {(q["run"], q["point"], q["band"]) for q in rows}
        old = list(csv.DictReader(args.out.open())) if args.out.exists() else []
        keep = [r for r in old if (r["run"], r["point"], r["band"]) not in new]
        print(f"wrote {write_table(args.out, keep + rows, COLUMNS)}")
    if args.map:
        print(f"wrote {plot_map(args.runs[0], args.map)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
