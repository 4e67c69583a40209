"""Why the gmsh cap missed the built-in cap: each candidate cause measured at P = 0.27 N.

Normal loading only (2 steps to P), neo-Hookean, F-bar, as scenes/demo_shear.toml.  Per mesh:
the contact-surface element sizes near the summit, the candidate contact nodes within
1.3 a_H, the distance of the contact nodes from the sphere, the discrete cap area, and the
answers (approach w, pressure-moment area A_p, nodal area A_0) with their differences from
the built-in cap at the same order and symmetry.  Writes results/gmsh/cap_causes.csv:

    python results/gmsh/cap_causes.py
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
from mfemcontact.fem import refinement  # noqa: E402
from mfemcontact.identify import pressure_moment_area  # noqa: E402
from mfemcontact.io.scene import load_scene  # noqa: E402

R, H_CAP = 9.42e-3, 2e-3
NORMAL = {"loading.shear_distance": 0.0, "loading.normal_steps": 2, "output.checkpoint": False}
UNSTRUCTURED = {"geometry.file": str(ROOT / "meshes" / "pdms_cap_unstructured.geo"),
                "geometry.parameters": {"lc": 3e-3, "lc_contact": 1.2e-3, "r_contact": 2.5e-3}}
RIM = 0.3e-3
# (name, scene, overrides, what it isolates)
CASES = [
    ("builtin", "demo_shear.toml", {}, "reference: built-in cap, rim 0.3 mm"),
    ("unstructured, bisect to <= rim", "gmsh_pdms_cap.toml",
     {**UNSTRUCTURED, "discretisation.rim_element_size": RIM / math.sqrt(2)},
     "the old example: split tetrahedra of 0.6 mm bisected until <= 0.3 mm"),
    ("unstructured, rim 0.3 (sqrt 2 rule)", "gmsh_pdms_cap.toml", UNSTRUCTURED,
     "the same mesh bisected while > sqrt(2) x 0.3 mm"),
    ("unstructured, 0.3 mm hexes", "gmsh_pdms_cap.toml",
     {**UNSTRUCTURED, "geometry.parameters": {"lc": 3e-3, "lc_contact": 0.6e-3, "r_contact": 2.5e-3},
      "discretisation.rim_element_size": 0.0},
     "split tetrahedra of 0.6 mm: hexes of about 0.3 mm, no refinement"),
    ("structured", "gmsh_pdms_cap.toml", {}, "pdms_cap.geo: the built-in's cap nodes"),
    ("builtin L=1", "demo_shear.toml", {"discretisation.rim_nc_levels": 1},
     "reference for hanging nodes: 0.6 mm grid, one bisection within 1.3 a_H"),
    ("structured L=1", "gmsh_pdms_cap.toml",
     {"geometry.parameters": {"lc": 3e-3, "lc_contact": 0.6e-3, "b": 1.5e-3},
      "discretisation.rim_nc_levels": 1}, "the hanging-node refinement of the gmsh path"),
    ("builtin order 2", "demo_shear.toml", {"discretisation.order": 2, "discretisation.locking": "none"},
     "reference at order 2"),
    ("structured order 2", "gmsh_pdms_cap.toml",
     {"discretisation.order": 2, "discretisation.locking": "none"},
     "second-order (curved) gmsh mesh"),
]


def mesh_measures(prob, scene):
    s, X = prob.surface, prob.body.X
    Xc = X[s.nodes]
    rho = np.hypot(Xc[:, 0], Xc[:, 1])
    m = prob.body.mesh
    size = refinement.element_sizes(m)
    centre = refinement._element_corners(m).mean(axis=1)
    near = (np.hypot(centre[:, 0], centre[:, 1]) < 1.2e-3) & (centre[:, 2] > -0.5e-3)
    cap = 2 * math.pi * R * H_CAP / 2
    return dict(n_elements=m.GetNE(), n_unknowns=prob.size,
                contact_nodes_in_ball=int((rho <= 1.3 * scene.rim_radius).sum()),
                top_element_mm_min=1e3 * size[near].min(), top_element_mm_mean=1e3 * size[near].mean(),
                top_element_mm_max=1e3 * size[near].max(),
                sphere_distance_max_m=float(np.abs(np.linalg.norm(Xc - [0, 0, -R], axis=1) - R).max()),
                cap_area_error=float(s.areas(X).sum() / cap - 1))


def normal_contact(scene_file, overrides, out):
    scene = load_scene(ROOT / "scenes" / scene_file, {**NORMAL, **overrides})
    seen = {}
    res = runner.run_contact(scene, out, progress=False,
                             on_step=lambda prob, ev, row: seen.update(prob=prob, ev=ev, row=row))
    assert res.status == "ok", res.status
    prob, ev, row = seen["prob"], seen["ev"], seen["row"]
    return dict(mesh_measures(prob, scene), w_um=1e6 * row["w"],
                A_p_mm2=1e6 * pressure_moment_area(prob, ev, True), A_0_mm2=1e6 * row["A"])


def main():
    rows, ref = [], {}
    with tempfile.TemporaryDirectory() as tmp:
        for k, (name, scene_file, over, what) in enumerate(CASES):
            r = normal_contact(scene_file, over, Path(tmp) / f"case{k}")
            base = "builtin order 2" if "order 2" in name else "builtin L=1" if "L=1" in name else "builtin"
            if name.startswith("builtin"):
                ref[name] = r
            b = ref[base]
            r = dict(case=name, what=what, **r,
                     **{f"{q}_vs_builtin": r[q] / b[q] - 1 for q in ("w_um", "A_p_mm2", "A_0_mm2")})
            print({k: (f"{v:.5g}" if isinstance(v, float) else v) for k, v in r.items()}, flush=True)
            rows.append(r)
    out = ROOT / "results" / "gmsh" / "cap_causes.csv"
    write_table(out, rows, list(rows[0]))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
