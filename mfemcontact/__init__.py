"""mfemcontact: finite-strain frictional contact of soft solids with a rigid plane, on MFEM.

The model and the numerics, equation by equation: ``docs/theory.md``.  The module map is
in the README ("How the code is organised").  The subpackages are layers, lowest first:
``physics`` (pointwise laws, closed forms), ``solvers`` (the algebra of a step), ``fem``
(meshes, spaces, the body), ``problems`` (contact, half-space), ``io`` (scenes, outputs),
``tracers`` (image analysis); the runner and the commands sit on top.  A layer imports only
from itself and the layers before it (``tests/test_layout.py``).  Public entry points,
importable from here:

- ``load_scene(path)``: a TOML scene file as a validated ``Scene``;
- ``run_contact(scene, out_dir)``: normal loading to P, then shear until gross sliding;
  returns a ``Result`` (history rows, DOF counts, the final problem).

They are imported on first use, so ``import mfemcontact`` stays light.
"""

__version__ = "0.1.0"

import os as _os

# numba's OpenMP threads spin at every barrier by default; on a machine shared with other jobs
# that makes 2 threads slower than 1 (measured: bench/assembly.py).  Passive waiting avoids it.
_os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from .errors import InputError  # noqa: F401

_LAZY = {"run_contact": "runner", "load_scene": "io.scene"}
__all__ = ["InputError", "load_scene", "run_contact"]


def __getattr__(name):
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
