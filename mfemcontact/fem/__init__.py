"""Finite elements on MFEM: meshes, spaces, the body and its energy (theory.md section 2).

- :mod:`.meshing`     sample geometries as hexahedral meshes, their exact geometries, measures, the mesh cache
- :mod:`.refinement`  snapping onto the exact geometry, local hanging-node refinement, the surface layer
- :mod:`.gmsh_body`   bodies from gmsh (``.geo`` / ``.msh``); :mod:`.geo_safety` refuses unsafe ``.geo`` scripts
- :mod:`.spaces`      the thin layer over MFEM: spaces, quadrature data, prolongation, matrices
- :mod:`.assembly`    element kernel and batched assembly of energy, residual and tangent
- :mod:`.integrator`  the same energy as an MFEM nonlinear form integrator (the reference)
- :mod:`.body`        the deformable body: displacement space, stored energy, Dirichlet data
- :mod:`.fields`      Cauchy stress fields and VTU/PVD output

May import :mod:`mfemcontact.physics`, :mod:`mfemcontact.solvers` and
:mod:`mfemcontact.errors`; not the problems, the scenes or the runner.
"""
