"""The ellipsoidal cap against Hertz's elliptic contact under refinement.

scenes/gmsh_ellipsoidal_cap.toml made linear elastic and frictionless, P = 0.1 N (a small
normal load: a = 0.745 mm, b = 0.469 mm): semi-axes from the second moments of the nodal
contact forces, a^2 = 5 <x^2>_f, b^2 = 5 <y^2>_f (exact for the Hertz pressure), on the
structured mesh (meshes/pdms_cap.geo with Ry) at rim sizes h = 0.2, 0.1, 0.05 mm (0, 1, 2
hanging-node bisections of the 0.2 mm grid within 1.5 a_H) and on the old unstructured mesh
(meshes/ellipsoidal_cap_unstructured.geo, bisected to about h).  The observed rate p of
|b(h) - b_Hertz| is fitted with numpy.polyfit on log-log.  Writes
results/gmsh/ellipse_convergence.csv and .png:

    python results/gmsh/ellipse_convergence.py
"""

import math
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from mfemcontact import runner  # noqa: E402
from mfemcontact.io.output import write_table  # noqa: E402
from mfemcontact.physics import analytic  # noqa: E402
from mfemcontact.io.scene import load_scene  # noqa: E402

P, RX, RY = 0.1, 9.42e-3, 4.7e-3
BASE = {"material.model": "linear", "effects.friction": "none", "loading.normal_load": P,
        "loading.normal_steps": 2, "loading.shear_distance": 0.0, "output.checkpoint": False,
        "discretisation.rim_refine_factor": 1.5}
STRUCTURED = {"geometry.parameters": {"R": RX, "Ry": RY, "lc": 3e-3, "lc_contact": 0.2e-3, "b": 1.5e-3}}
UNSTRUCTURED = {"geometry.file": str(ROOT / "meshes" / "ellipsoidal_cap_unstructured.geo"),
                "geometry.parameters": {"Rx": RX, "Ry": RY, "lc": 3e-3, "lc_contact": 1.2e-3,
                                        "r_contact": 2.5e-3}}
CASES = [("structured", 0.2e-3, 0), ("structured", 0.1e-3, 1), ("structured", 0.05e-3, 2),
         ("unstructured", 0.2e-3, 0), ("unstructured", 0.1e-3, 0)]


def semi_axes(overrides, out):
    """(a, b, unknowns) of the converged normal contact of the ellipsoidal-cap scene."""
    scene = load_scene(ROOT / "scenes" / "gmsh_ellipsoidal_cap.toml", {**BASE, **overrides})
    seen = {}
    res = runner.run_contact(scene, out, progress=False,
                             on_step=lambda prob, ev, row: seen.update(prob=prob, ev=ev))
    assert res.status == "ok", res.status
    prob, ev = seen["prob"], seen["ev"]
    s = prob.surface
    X = prob.body.X[s.nodes] + ev["u_full"].reshape(-1, 3)[s.nodes]
    f = np.where(ev["active"], ev["areas"] * np.maximum(-ev["lam_N"], 0.0), 0.0)
    a = math.sqrt(5.0 * np.sum(f * X[:, 0] ** 2) / f.sum())
    b = math.sqrt(5.0 * np.sum(f * X[:, 1] ** 2) / f.sum())
    return a, b, prob.size


def main():
    aH, bH = analytic.hertz_elliptic_semi_axes(P, RX, RY, 1.8e6, 0.49)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for k, (mesh, h, levels) in enumerate(CASES):
            over = dict(STRUCTURED if mesh == "structured" else UNSTRUCTURED)
            over.update({"discretisation.rim_element_size": h, "discretisation.rim_nc_levels": levels})
            a, b, n = semi_axes(over, Path(tmp) / f"case{k}")
            rows.append(dict(mesh=mesh, rim_element_mm=1e3 * h, nc_levels=levels, unknowns=n,
                             a_mm=1e3 * a, b_mm=1e3 * b, a_err=a / aH - 1, b_err=b / bH - 1))
            print(rows[-1], flush=True)
    st = [r for r in rows if r["mesh"] == "structured"]
    h = np.array([r["rim_element_mm"] for r in st])
    fits = {}
    for q in ("a_err", "b_err"):
        e = np.abs([r[q] for r in st])
        fits[q] = np.polyfit(np.log(h), np.log(e), 1)[0]
    for r in rows:
        r.update(a_rate=fits["a_err"] if r["mesh"] == "structured" else "",
                 b_rate=fits["b_err"] if r["mesh"] == "structured" else "",
                 a_hertz_mm=1e3 * aH, b_hertz_mm=1e3 * bH)
    out = ROOT / "results" / "gmsh" / "ellipse_convergence.csv"
    write_table(out, rows, list(rows[0]))
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.6))
    for q, m, lab in (("a_err", "o-", "a"), ("b_err", "s-", "b")):
        ax.loglog(h, np.abs([r[q] for r in st]), m, label=f"{lab}, structured (rate {fits[q]:.2f})")
    un = [r for r in rows if r["mesh"] == "unstructured"]
    ax.loglog([r["rim_element_mm"] for r in un], np.abs([r["b_err"] for r in un]), "x--",
              label="b, unstructured")
    ax.set_xlabel("rim element size h [mm]")
    ax.set_ylabel("|semi-axis / Hertz - 1|")
    ax.set_title("ellipsoidal cap, P = 0.1 N, linear, frictionless", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out.with_suffix(".png"), dpi=120)
    print(f"rates: a {fits['a_err']:.2f}, b {fits['b_err']:.2f}; wrote {out}")


if __name__ == "__main__":
    main()
