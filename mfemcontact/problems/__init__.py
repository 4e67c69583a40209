"""Boundary-value problems built on a body (theory.md sections 3-5, 7).

- :mod:`.contact_problem`  ``ContactProblem``: force-controlled contact with a rigid plane and friction
- :mod:`.surface`          candidate contact surface, rigid plane, nodal tributary areas
- :mod:`.traction`         surface loads: uniform tangential traction (dead or follower)
- :mod:`.halfspace`        the half-space under a tangential traction on a disc
- :mod:`.adapt`            adaptive refinement between steps: indicator, target levels, state transfer
- :mod:`.friction_bound`   the step solve of a pressure-dependent slip threshold (bound iteration fallback)

May import :mod:`mfemcontact.fem`, :mod:`mfemcontact.solvers`, :mod:`mfemcontact.physics`
and :mod:`mfemcontact.errors`; not the scenes, the outputs or the runner.
"""
