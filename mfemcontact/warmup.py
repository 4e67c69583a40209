"""Compile the numba kernels once, so that the first run after an install does not wait.

The material, element, contact-area and condensed-system kernels are numba functions cached on disk
(``cache=True``). The first run after an install compiles them (about 25 s on 2 cores)
before its first step. ``python -m mfemcontact.warmup`` (``make install`` runs it) does
that once: it runs a tiny frictional normal-loading contact problem (p = 1, F-bar, coarse
cap mesh, into a temporary folder), which calls every cached kernel with the argument
types a run uses, and evaluates the Cauchy stress (the kernel of the fields and figures). :func:`cache_is_warm` tells the runner whether to say that it is
compiling.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

#: modules with cached numba kernels (paths in the package, without .py)
CACHED_MODULES = ("physics/materials", "fem/assembly", "problems/surface", "solvers/condensed")


def cache_is_warm() -> bool:
    """True when every module of :data:`CACHED_MODULES` has a numba cache index.

    Looks where numba writes it: ``NUMBA_CACHE_DIR`` if set, else the package's
    ``__pycache__``. A stale index (after a code change) still counts as warm; numba
    then recompiles that kernel only.
    """
    here = Path(__file__).resolve().parent
    root = os.environ.get("NUMBA_CACHE_DIR")
    for m in CACHED_MODULES:
        source = here / m
        # numba's user cache: NUMBA_CACHE_DIR/<the source folder's absolute path>
        folder = Path(root) / str(source.parent).lstrip(os.sep) if root else source.parent / "__pycache__"
        if not (folder.is_dir() and any(folder.glob(f"{source.name}.*.nbi"))):
            return False
    return True


def warm() -> float:
    """Compile (or load) every cached kernel; returns the wall time in s."""
    import numpy as np

    from .fem.fields import cauchy_stress, element_centre_F
    from .runner import material_law, run_contact
    from .io.scene import default_scene

    t0 = time.perf_counter()
    scene = default_scene("contact").with_overrides({
        "loading.normal_load": 0.27, "loading.normal_steps": 1, "loading.shear_distance": 0.0,
        "loading.approach": "stick", "discretisation.element_size": 6e-3,
        "discretisation.rim_element_size": 1.5e-3, "output.checkpoint": False})
    with tempfile.TemporaryDirectory(prefix="mfemcontact-warmup-") as tmp:
        res = run_contact(scene, Path(tmp), progress=False)
    body = res.problem.body
    u = body.prolong(np.asarray(res.problem.state.u))
    cauchy_stress(material_law(scene), element_centre_F(body, u))  # the field kernel (figures, VTU)
    return time.perf_counter() - t0


def main() -> int:
    print("mfemcontact: compiling the numba kernels once (about 25 s) ...", flush=True)
    seconds = warm()
    print(f"mfemcontact: numba kernels ready ({seconds:.0f} s)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
