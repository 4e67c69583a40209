"""Fields for visualisation: Cauchy stress in the deformed configuration, VTU/PVD files.

- :func:`element_centre_F`: deformation gradient at every element centre
  (the F-bar kinematics use exactly this F for the volumetric part);
- :func:`cauchy_stress`: sigma = P F^T / J (Pa) from the pointwise material
  law of :mod:`mfemcontact.physics.materials`;
- :class:`VTUSeries`: one ``.vtu`` per written step (hexahedra at their
  current position, displacement as point data, Cauchy stress components as
  cell data) and a ``.pvd`` collection indexed by time, rewritten after every
  step so a killed run leaves a readable series.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..physics.materials import evaluate

#: component name -> (i, j) of the Cauchy stress
STRESS_COMPONENTS = {"sigma_xx": (0, 0), "sigma_yy": (1, 1), "sigma_zz": (2, 2),
                     "sigma_xz": (0, 2), "sigma_yz": (1, 2), "sigma_xy": (0, 1)}


def element_centre_F(body, u_full: np.ndarray) -> np.ndarray:
    """F (ne, 3, 3) at the element centres for the full vdof displacement ``u_full`` (m)."""
    qd = body.hyper.qd
    vd = qd.vdofs
    nd = vd.shape[1] // 3
    ue = u_full[vd].reshape(-1, 3, nd)                        # (ne, comp, node)
    G = np.einsum("ak,ekj->eaj", qd.dNdxi_c, qd.Jinv_c)      # dN_a/dX_j, (ne, nd, 3)
    return np.eye(3)[None] + np.einsum("eia,eaj->eij", ue, G)


def cauchy_stress(law, F: np.ndarray) -> np.ndarray:
    """Cauchy stress sigma = P F^T / J (Pa), shape (..., 3, 3)."""
    _, P, _ = evaluate(law, F, tangent=False)
    J = np.linalg.det(F)
    return np.einsum("...ik,...jk->...ij", P, F) / J[..., None, None]


def body_cauchy_stress(body, F: np.ndarray) -> np.ndarray:
    """Cauchy stress (Pa) at one F per element (ne, 3, 3), each with its element's law."""
    if len(body.laws) == 1:
        return cauchy_stress(body.law, F)
    S = np.empty(F.shape)
    for k, law in enumerate(body.laws):
        sel = body.material_index == k
        if sel.any():
            S[sel] = cauchy_stress(law, F[sel])
    return S


def element_centres(body, u_full: np.ndarray | None = None) -> np.ndarray:
    """Element centres (ne, 3), m: the mean of the corner nodes, current if ``u_full`` is given."""
    corners = body.hyper.qd.vdofs[:, :8] // 3
    X = body.X if u_full is None else body.X + u_full.reshape(-1, 3)
    return X[corners].mean(axis=1)


class VTUSeries:
    """``out/fields/step_NNNN.vtu`` + ``out/fields.pvd`` (ParaView) written with meshio."""

    def __init__(self, out_dir: Path, body):
        import meshio  # noqa: F401  (fail early if missing)

        self.folder = Path(out_dir) / "fields"
        self.folder.mkdir(parents=True, exist_ok=True)
        self.pvd = Path(out_dir) / "fields.pvd"
        self.body = body
        # hexahedra by their 8 vertex dofs (H1 vertex dofs come first, in MFEM's vertex order,
        # which is VTK's hexahedron order)
        self.cells = body.hyper.qd.vdofs[:, :8] // 3
        self.entries: list[tuple[float, str]] = []

    def write(self, step: int, t: float, u_full: np.ndarray, cell_data: dict | None = None,
              point_data: dict | None = None) -> Path:
        import meshio

        body = self.body
        U = u_full.reshape(-1, 3)
        F = element_centre_F(body, u_full)
        S = body_cauchy_stress(body, F)
        cd = {k: [S[:, i, j]] for k, (i, j) in STRESS_COMPONENTS.items()}
        cd["J"] = [np.linalg.det(F)]
        for k, v in (cell_data or {}).items():
            cd[k] = [np.asarray(v)]
        pd = {"displacement": U}
        pd.update(point_data or {})
        mesh = meshio.Mesh(body.X + U, [("hexahedron", self.cells)], point_data=pd, cell_data=cd)
        name = f"step_{step:04d}.vtu"
        path = self.folder / name
        mesh.write(path)
        self.entries = [e for e in self.entries if e[1] != name] + [(t, name)]
        lines = ['<?xml version="1.0"?>',
                 '<VTKFile type="Collection" version="0.1"><Collection>']
        lines += [f'<DataSet timestep="{tt:.9g}" file="fields/{n}"/>' for tt, n in self.entries]
        lines += ["</Collection></VTKFile>"]
        self.pvd.write_text("\n".join(lines) + "\n")
        return path
