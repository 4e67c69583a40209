"""Restart checkpoints of contact runs (``out/checkpoint.npz``), for ``run --resume``.

A contact run (:func:`mfemcontact.runner.run_contact`) with ``output.checkpoint = true``
(the default) ends every committed step by appending its row to ``history.csv`` and
then replacing ``checkpoint.npz`` atomically (written to a temporary file, fsynced,
``os.replace``d).  A kill can land between the two writes; the checkpoint therefore
counts the history rows it belongs to and a resume cuts ``history.csv`` back to them.

The file is a plain ``.npz`` (no pickles; ``np.load(..., allow_pickle=False)``), one
entry per value, scalars as 0-d arrays:

============================  =========================================================
``format``                    :data:`FORMAT` (an int)
``scene_hash``, ``scene``     :func:`scene_hash` and the JSON of :func:`scene_fingerprint`
``n_unknowns``                size of the unknown vector (a check that the mesh is the same)
``x``                         the unknown vector [u, lambda_N, lambda_T, w] of the last
                              committed step
``state.*``                   the committed :class:`~mfemcontact.problems.contact_problem.ContactState`:
                              ``u, w, lam_N, lam_T, in_contact, t, plate``
``phase, s, t, d_gross,       loop variables: ``normal`` (load fraction s) or ``shear``
stopped, releasing,           (time t, the plate travel at gross sliding d_gross or
stick_zone, rho_T_scale,``    none, stopped = the stop after gross sliding was reached,
``lagged_area``               releasing = the steps are capped at dt_release, stick_zone =
                              the contact nodes stuck at every shear step, or none,
                              rho_T_scale = the rho_T scale the step solves start at,
                              lagged_area = the next step starts with lagged areas)
``ctl.*``                     every field of the current phase's
                              :class:`~mfemcontact.solvers.stepping.StepController` (h, bounds,
                              factors, consecutive and total cut-backs)
``rec.*``                     the recorder's reference state at d = 0 (``in0, A0_nodes,
                              w0, u0``), the static-point displacement ``static_u``, the
                              step counter ``step`` and the snapshots' ``mesh_version``
``mesh``, ``adaptions``       rim following only: the adapted mesh (:func:`mesh_text`) and
                              the number of adaptions so far
``n_rows``                    the number of history rows this state belongs to
``wall_time``                 run time (s) up to this step, carried over by a resume
``none_keys``                 names of the entries whose value is None
============================  =========================================================

The scene hash covers every field that changes the computed history: all sections
except ``[output]``, and not ``scene.description``.  Resuming with another scene is
refused (:func:`check_scene` raises ``InputError`` naming the fields that differ).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import time
from pathlib import Path

import numpy as np

from ..errors import InputError

FILENAME = "checkpoint.npz"
#: the last failed step of a run that stopped on it (Stepper.write_failure), beside the checkpoint
FAILED_STEP = "failed_step.npz"
FORMAT = 1
#: the sections and fields of a scene that do not change the computed history
_IGNORED = {"output": None, "scene": ("description",)}


def scene_fingerprint(scene) -> dict:
    """The scene as a plain dict without the fields that cannot change the history."""
    return fingerprint_of_dict(scene.to_dict())


def fingerprint_of_dict(scene_dict: dict) -> dict:
    """:func:`scene_fingerprint` of a scene given as ``Scene.to_dict()`` (e.g. from run.json)."""
    d = json.loads(json.dumps(scene_dict, default=str))
    for sec, keys in _IGNORED.items():
        if keys is None:
            d.pop(sec, None)
        else:
            for k in keys:
                d.get(sec, {}).pop(k, None)
    return d


def same_scene(scene_dict: dict, scene) -> bool:
    """Whether a finished run's scene (``run.json``'s ``scene``) is ``scene``, for skipping
    finished cases: read with today's defaults for the keys it lacks (a field added since
    the run keeps its default), compared by :func:`scene_fingerprint`."""
    from .scene import scene_from_dict

    try:
        return scene_fingerprint(scene_from_dict(scene_dict)) == scene_fingerprint(scene)
    except (InputError, TypeError, ValueError):
        return False


def scene_hash(scene) -> str:
    """sha256 of :func:`scene_fingerprint` (canonical JSON, floats by repr: exact)."""
    text = json.dumps(scene_fingerprint(scene), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def write(path: Path, data: dict) -> float:
    """Write ``data`` (names to arrays, numbers, bools, strings or None) atomically.

    Returns the seconds it took.  The temporary file is ``.<name>.<pid>.tmp`` next to
    ``path``; it is fsynced before it replaces ``path``.
    """
    t0 = time.perf_counter()
    path = Path(path)
    arrays, none = {}, []
    for k, v in data.items():
        if v is None:
            none.append(k)
        else:
            arrays[k] = np.asarray(v)
    arrays["none_keys"] = np.array(none, dtype=str)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as fh:
        np.savez(fh, **arrays)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    return time.perf_counter() - t0


def mesh_text(mesh) -> str:
    """An MFEM mesh as text (the NC format keeps the refinement tree, so that a resumed run
    can derefine what it refined)."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "mesh.mesh"
        mesh.Print(str(path), 17)
        return path.read_text()


def mesh_of(text: str):
    """The MFEM mesh of :func:`mesh_text`."""
    import tempfile

    import mfem.ser as mfem

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "mesh.mesh"
        path.write_text(text)
        return mfem.Mesh(str(path), 1, 1)


def read(path: Path) -> dict:
    """The entries of a checkpoint: 0-d arrays as Python scalars, None entries restored."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            raw = {k: z[k] for k in z.files}
    except Exception as exc:  # truncated or foreign file
        raise InputError("checkpoint", str(path), f"not a readable checkpoint ({exc})") from None
    out = {}
    for k, v in raw.items():
        if k == "none_keys":
            continue
        out[k] = v.item() if v.ndim == 0 else v
    for k in raw.get("none_keys", np.array([], dtype=str)).tolist():
        out[str(k)] = None
    if out.get("format") != FORMAT:
        raise InputError("checkpoint", str(path),
                         f"format {out.get('format')!r}, this version reads format {FORMAT}")
    return out


def remove_stale(out_dir: Path) -> None:
    """Remove temporary checkpoint files left by a killed writer."""
    for p in Path(out_dir).glob(f".{FILENAME}.*.tmp"):
        p.unlink(missing_ok=True)


def _differences(a: dict, b: dict, prefix: str = "") -> list[str]:
    out = []
    for k in sorted(set(a) | set(b)):
        va, vb = a.get(k), b.get(k)
        if isinstance(va, dict) and isinstance(vb, dict):
            out += _differences(va, vb, f"{prefix}{k}.")
        elif va != vb:
            out.append(f"{prefix}{k} = {va!r} (checkpoint: {vb!r})")
    return out


def _added_at_default(current: dict, written: dict) -> list[str]:
    """Fields of ``current`` the checkpoint's scene does not have (added to the schema since)
    whose value is their schema default, as section.key."""
    from .scene import _keyspec

    out = []
    for sec, fields in current.items():
        if not isinstance(fields, dict) or not isinstance(written.get(sec), dict):
            continue
        for key, value in fields.items():
            if key in written[sec]:
                continue
            try:
                default = _keyspec(f"{sec}.{key}").default
            except InputError:
                continue
            if default is not None and json.loads(json.dumps(default, default=str)) == value:
                out.append(f"{sec}.{key}")
    return out


#: fields that only say where a run ends: no step before the end depends on them (the last
#: step is clipped to the end), so a run may be resumed with them changed; one already past
#: its new end stops at once (:meth:`mfemcontact.stepper.Shear.done`)
RUN_END_FIELDS = ("loading.shear_distance", "loading.stop_after_gross_sliding")
#: fields that decide where gross sliding is found (and so the stop after it and the step cap
#: near it): a run may be resumed with them changed while it has not found gross sliding yet
#: (no committed step depended on them); after that, refused like any other change
GROSS_RULE_FIELDS = ("loading.gross_sliding",)


def _without(fp: dict, fields) -> dict:
    """The fingerprint ``fp`` without the section.key ``fields``."""
    return {sec: ({k: v for k, v in f.items() if f"{sec}.{k}" not in fields} if isinstance(f, dict) else f)
            for sec, f in fp.items()}


def check_scene(ck: dict, scene, path: Path) -> None:
    """Refuse (``InputError``) a checkpoint written for another scene.

    A field added to the scene schema after the checkpoint was written is no difference
    when the scene has it at its default (the resumed run goes on with that default,
    which is reported); nor is a changed RUN_END_FIELDS field (reported)."""
    if ck.get("scene_hash") == scene_hash(scene):
        return
    try:
        current, written = scene_fingerprint(scene), json.loads(ck.get("scene", "{}"))
        added = _added_at_default(current, written)
        diff = _differences(current, written)
        free = list(RUN_END_FIELDS)
        if ck.get("d_gross") is None:
            free += GROSS_RULE_FIELDS  # gross sliding not found yet: its rule may change
        ends = [d for d in diff if d.split(" = ")[0] in free]
        if not _differences(_without(current, added + free), _without(written, free)):
            if added:
                print("resume: fields added since the checkpoint, at their defaults: " + ", ".join(added))
            if ends:
                print("resume: the run ends elsewhere now (no step before the end depends on it): "
                      + "; ".join(ends))
            return
    except ValueError:
        diff = []
    detail = "; ".join(diff[:6]) + (" ..." if len(diff) > 6 else "") if diff else "scene hash differs"
    raise InputError("--resume", str(path),
                     f"the checkpoint belongs to a different scene ({detail}); resume with the "
                     "scene it was written for, or start afresh without --resume (or in "
                     "another --out folder)")


# ----------------------------------------------------------------------- parts of the state


def state_entries(state) -> dict:
    """``state.*`` entries of a ContactState."""
    return {f"state.{f.name}": getattr(state, f.name) for f in dataclasses.fields(state)}


def contact_state(ck: dict):
    """The ContactState stored in a checkpoint."""
    from ..problems.contact_problem import ContactState

    kw = {f.name: ck[f"state.{f.name}"] for f in dataclasses.fields(ContactState)}
    kw["w"] = float(kw["w"])
    kw["t"] = float(kw["t"])
    kw["in_contact"] = np.asarray(kw["in_contact"], dtype=bool)
    for k in ("u", "lam_N", "lam_T", "plate"):
        kw[k] = np.array(kw[k], dtype=float)
    return ContactState(**kw)


def controller_entries(ctl) -> dict:
    """``ctl.*`` entries: every field of a StepController."""
    return {f"ctl.{k}": v for k, v in dataclasses.asdict(ctl).items()}


def controller(ck: dict):
    """The StepController stored in a checkpoint, exactly (same h, same counters)."""
    from ..solvers.stepping import StepController

    kw = {f.name: ck[f"ctl.{f.name}"] for f in dataclasses.fields(StepController)}
    for f in dataclasses.fields(StepController):
        kw[f.name] = (int if f.type in ("int", int) else float)(kw[f.name])
    return StepController(**kw)
