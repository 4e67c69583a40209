"""The model's equations at a point and in closed form, with no mesh (theory.md sections 2, 4, 6, 10).

- :mod:`.materials`   material laws: energy W(F), Piola stress, tangent (numba kernels)
- :mod:`.friction`    nodal contact and friction laws in Alart-Curnier form
- :mod:`.energy`      energy bookkeeping of a quasi-static contact run
- :mod:`.mechanisms`  the contact-area outputs: mechanism split, contact sizes
- :mod:`.contact_area` the contact area with the rim fitted inside its faces (a diagnostic)
- :mod:`.surface_stretch` in-plane principal stretches of a deformed surface mesh
- :mod:`.analytic`    closed-form linear-elastic contact solutions (Hertz, Cattaneo-Mindlin,
                      Cerruti, ...), the references of the tests

The lowest layer: it may import only numpy, scipy, numba and :mod:`mfemcontact.errors`.
"""
