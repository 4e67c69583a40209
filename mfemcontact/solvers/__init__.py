"""The algebra of a step: matrices, vectors and a problem protocol, no mesh (theory.md section 5).

- :mod:`.linalg`     linear solvers of the Newton system (direct, Krylov, the kept factorisation)
- :mod:`.condensed`  the condensed Newton system (displacements and w only) and its sparse patterns
- :mod:`.newton`     semi-smooth Newton with backtracking line search and watchdog
- :mod:`.stepping`   adaptive step-size control (cut back, grow, refuse below a minimum)

May import :mod:`mfemcontact.physics` and :mod:`mfemcontact.errors`; not the finite
elements, the problems, the scenes or the runner (MFEM only as a linear-algebra library).
"""
