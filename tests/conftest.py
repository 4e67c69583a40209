"""Shared fixtures: small MFEM meshes, random smooth displacement fields, tiny shear scenes,
and the project's scripts (drivers/, tools/) as modules."""

import os
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")

import mfem.ser as mfem  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from mfemcontact.io.output import read_history  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def script_module(relpath: str):
    """A script of the repository (e.g. ``"drivers/amr_study.py"``) imported as a module under
    its file name (registered in sys.modules, so that the drivers can import each other)."""
    import importlib.util
    import sys

    path = ROOT / relpath
    spec = importlib.util.spec_from_file_location(path.stem, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[path.stem] = mod
    spec.loader.exec_module(mod)
    return mod


class _Distortion(mfem.VectorPyCoefficient):
    """A smooth non-affine map of the unit box (curved elements at p >= 2)."""

    def EvalValue(self, x):
        return [x[0] + 0.08 * x[1] * x[2], x[1] + 0.05 * x[0] ** 2, x[2] * (1.0 + 0.1 * x[0])]


def distorted_box(nx=3, ny=2, nz=2, curvature=2):
    mesh = mfem.Mesh.MakeCartesian3D(nx, ny, nz, mfem.Element.HEXAHEDRON, 1.0, 1.0, 1.0)
    mesh.SetCurvature(curvature, False, 3, mfem.Ordering.byVDIM)
    mesh.Transform(_Distortion(3))
    return mesh


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def demo_scene_toml(name: str, overrides: dict) -> str:
    """scenes/demo_shear.toml renamed and with ``overrides`` (dotted keys) as TOML text: the
    tiny sphere/plane shear runs of the resume and sweep tests.  Only the file's own keys and
    the overrides are written, so model-dependent defaults stay derived (a sweep may change
    the material model)."""
    import tomllib

    from mfemcontact.io.toml_text import dict_to_toml

    root = Path(__file__).resolve().parents[1]
    d = tomllib.loads((root / "scenes" / "demo_shear.toml").read_text())
    for key, value in {"scene.name": name, **overrides}.items():
        sec, k = key.split(".")
        d.setdefault(sec, {})[k] = value
    return dict_to_toml(d)


def demo_scene(folder: Path, name: str, overrides: dict):
    """:func:`demo_scene_toml` written to ``folder/scene.toml`` and loaded (a ``Scene``)."""
    from mfemcontact.io.scene import load_scene

    p = Path(folder) / "scene.toml"
    p.write_text(demo_scene_toml(name, overrides))
    return load_scene(p)


def coarse_demo_scene(folder: Path, name: str, rim_element_size: float, rim_nc_levels: int, **overrides):
    """:func:`demo_scene` on the 4 mm base mesh with a refined rim, no checkpoints."""
    return demo_scene(folder, name, {"discretisation.element_size": 4e-3,
                                     "discretisation.rim_element_size": rim_element_size,
                                     "discretisation.rim_nc_levels": rim_nc_levels,
                                     "output.checkpoint": False, **overrides})


def assert_same_history(a: Path, b: Path, rtol: float = 1e-10, ignore: tuple = ()) -> None:
    """Every column but the costs (wall_time, the linear solver's LINEAR_COST_COLUMNS: a
    resumed solver factorises afresh) equal: numbers to rtol of the column's largest magnitude
    (Q_y, round-off around zero, to rtol of Q's; area fractions also to 1e-12 absolute)."""
    from mfemcontact.io.output import LINEAR_COST_COLUMNS

    ra, rb = read_history(a), read_history(b)
    assert len(ra) == len(rb) > 0
    for k in ra[0]:
        if k == "wall_time" or k in LINEAR_COST_COLUMNS or k in ignore:
            continue
        x, y = [r[k] for r in ra], [r[k] for r in rb]
        if isinstance(x[0], str):
            assert x == y, k
            continue
        x, y = np.array(x, float), np.array(y, float)
        assert np.array_equal(np.isnan(x), np.isnan(y)), k
        ok = ~np.isnan(x)
        scale = np.max(np.abs(x[ok]), initial=0.0)
        if k in ("Q", "Q_y"):  # round-off around zero (Q_y by symmetry, Q before the shear;
            # the iterative solver and thread counts differ): against the force scale P
            scale = max(scale, np.max(np.abs([r["Q"] for r in ra] + [r["P"] for r in ra]), initial=0.0))
        # area fractions (order 0.1) that may stay at round-off level in a tiny case
        atol = 1e-12 if k in ("lift", "lay", "dil", "comp", "total") else 0.0
        if k == "global_lift":  # (w - w0) / w0 of two Newton solutions, each w to the Newton
            atol = 1e-9  # rtol 1e-9 of itself (mpiexec against serial measured 4.6e-10 once)
        assert np.max(np.abs(x[ok] - y[ok]), initial=0.0) <= rtol * scale + atol, k
