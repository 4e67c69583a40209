"""What goes in and what comes out: scenes, histories, checkpoints, figures (theory.md section 6).

- :mod:`.scene`       scenes: TOML files read into frozen, validated dataclasses; the key
  specifications of their fields in :mod:`.keys`; :mod:`.scene_text` writes them for people
  (commented TOML, the options in effect, the field reference), :mod:`.toml_text` plain TOML
- :mod:`.output`      ``history.csv`` (one row per step, flushed), ``run.json``, surface snapshots
- :mod:`.checkpoint`  restart checkpoints of contact runs
- :mod:`.summary`     one-line summaries of shear runs, the static point
- :mod:`.plots`, :mod:`.render`  figures of a run (matplotlib) and 3D renders (pyvista)
- :mod:`.progress`    progress bars on a terminal, one line per step otherwise

May import :mod:`mfemcontact.problems`, :mod:`mfemcontact.fem`, :mod:`mfemcontact.solvers`,
:mod:`mfemcontact.physics` and :mod:`mfemcontact.errors`; not the runner or the commands.
"""
