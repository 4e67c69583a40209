"""When does the finite cylinder reach a static point (a shear step with no sticking node)?

scenes/gmsh_finite_cylinder.toml (R = 5 mm, L = 10 mm, neo-Hookean, Tresca 0.41 MPa with
regularisation) sheared to d = 0.8 mm for the body height Hb (the half cylinder, Hb = R, or the
2 mm cylindrical cap), the normal load P and the mesh near the contact (r_contact: the radius of
the 0.08 mm quadrangles around the top line; lc_y: the layer thickness along the axis).  Per
run: the peak of Q, the fewest sticking nodes after it and the first static point, if any.
Writes results/gmsh/cylinder_static_point.csv:

    python results/gmsh/cylinder_static_point.py
"""

import math
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from mfemcontact import runner  # noqa: E402
from mfemcontact.io.output import write_table  # noqa: E402
from mfemcontact.io.scene import load_scene  # noqa: E402

BASE = dict(R=5e-3, L=10e-3, lc=1.5e-3, lc_contact=0.08e-3)
CASES = [  # (Hb, P, r_contact, lc_y)
    (5e-3, 0.27, 0.6e-3, 0.5e-3), (2e-3, 0.27, 0.6e-3, 0.5e-3), (5e-3, 1.0, 0.6e-3, 0.5e-3),
    (2e-3, 1.0, 0.6e-3, 0.5e-3), (2e-3, 1.0, 0.8e-3, 0.5e-3), (2e-3, 1.0, 0.6e-3, 0.25e-3),
]
E_STAR = 1.8e6 / (1 - 0.49 ** 2)


def run(Hb, P, r_contact, lc_y, out):
    over = {"geometry.parameters": dict(BASE, Hb=Hb, r_contact=r_contact, lc_y=lc_y),
            "loading.normal_load": P, "loading.shear_distance": 0.8e-3, "output.checkpoint": False}
    scene = load_scene(ROOT / "scenes" / "gmsh_finite_cylinder.toml", over)
    rows = []
    res = runner.run_contact(scene, out, progress=False,
                             on_step=lambda prob, ev, row: rows.append(dict(row, n_u=prob.size)))
    shear = [r for r in rows if r["phase"] != "normal"]
    k = max(range(len(shear)), key=lambda i: shear[i]["Q"])
    after = shear[k:]
    static = [r for r in shear if r["n_stick"] == 0 and r["n_contact"] > 0]
    return dict(Hb_mm=1e3 * Hb, P_N=P, r_contact_mm=1e3 * r_contact, lc_y_mm=1e3 * lc_y,
                status=res.status, unknowns=rows[0]["n_u"],
                strip_half_width_mm=1e3 * math.sqrt(4 * P * BASE["R"] / (math.pi * BASE["L"] * E_STAR)),
                A0_mm2=1e6 * [r for r in rows if r["phase"] == "normal"][-1]["A"],
                Q_peak_N=shear[k]["Q"], d_peak_mm=1e3 * shear[k]["d"],
                fewest_stick_after_peak=min(r["n_stick"] for r in after),
                contact_nodes_then=min(after, key=lambda r: r["n_stick"])["n_contact"],
                d_static_mm=1e3 * static[0]["d"] if static else "",
                Q_static_N=static[0]["Q"] if static else "")


def main():
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for k, case in enumerate(CASES):
            rows.append(run(*case, Path(tmp) / f"case{k}"))
            print(rows[-1], flush=True)
    out = ROOT / "results" / "gmsh" / "cylinder_static_point.csv"
    write_table(out, rows, list(rows[0]))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
