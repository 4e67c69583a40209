"""Tracer analysis of contact images (theory.md section 9).

- :mod:`.io`        frame sequences (folder of PNG/TIFF, multi-page TIFF, array)
- :mod:`.pipeline`  steps 1-6: segmentation, tracer detection and tracking, glass frame
- :mod:`.analysis`  lifted/laid tracers, bounded Voronoi areas, Delaunay in-plane change,
                    mechanism curves
- :mod:`.synthetic` renderer of synthetic sequences with known answers
- :mod:`.tables`, :mod:`.plots`  CSV and PNG outputs; :mod:`.cli` the ``tracers`` command

Image analysis on its own: may import :mod:`mfemcontact.io` (to read a simulated history)
and the layers below it, not the runner or the commands.
"""

from .analysis import TracerAnalysis, analyse  # noqa: F401
from .io import FrameSource, open_frames  # noqa: F401
from .pipeline import Box, TracerRun, TracerSettings, run_pipeline  # noqa: F401
