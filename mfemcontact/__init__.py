"""mfemcontact: finite-strain frictional contact of soft solids with a rigid plane, on MFEM.

Layers (one physics concept per module):

- ``materials``   pointwise hyperelastic laws: energy W, stress P = dW/dF, tangent A = dP/dF
- ``kinematics``  reference shape-function gradients at quadrature points (from MFEM)
- ``integrator``  ``HyperelasticIntegrator`` (an ``mfem.PyNonlinearFormIntegrator``, the oracle)
- ``assembly``    batched residual/tangent assembly with a precomputed CSR scatter map
- ``scene``       TOML scene files read into frozen dataclasses, with validation
- ``analytic``    closed forms (Hertz, Tresca partial slip, Cerruti, Boussinesq-Cerruti)
- ``meshing``     sample geometries (sphere cap, half-space cylinder, boxes)
- ``tracers``     image analysis of contact tracer videos
"""

__version__ = "0.1.0"

import os as _os

# numba's OpenMP threads spin at every barrier by default; on a machine shared with other jobs
# that makes 2 threads slower than 1 (measured: bench/assembly.py).  Passive waiting avoids it.
_os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from .errors import InputError  # noqa: F401
