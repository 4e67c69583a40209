"""The algebra of a step: matrices, vectors and a problem protocol, no mesh (theory.md section 5).

- :mod:`.linalg`     linear solvers of the Newton system: the kinds and :func:`~.linalg.make_linear_solver`
- :mod:`.direct`     SuperLU, MKL PARDISO, one PARDISO factorisation kept over Newton iterations and steps
- :mod:`.krylov`     MFEM FGMRES with the augmented-Lagrangian block preconditioner, the rigid-body modes
- :mod:`.linear_base`  what the linear solvers share: protocol, statistics, PARDISO handle, MFEM wrappers
- :mod:`.condensed`  the condensed Newton system (displacements and w only) and its sparse patterns
- :mod:`.newton`     semi-smooth Newton with backtracking line search and watchdog
- :mod:`.stepping`   adaptive step-size control (cut back, grow, refuse below a minimum)

May import :mod:`mfemcontact.physics` and :mod:`mfemcontact.errors`; not the finite
elements, the problems, the scenes or the runner (MFEM only as a linear-algebra library).
"""
