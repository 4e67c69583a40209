"""What a contact run writes at each converged step (theory.md section 6).

:class:`ContactRecorder` turns a committed state into its history row (forces, area,
counts, contact sizes, mechanism split), the surface snapshot and the field files;
:func:`history_rows` reads a history back for a resumed run.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .fem.fields import VTUSeries
from .io.output import LINEAR_COST_COLUMNS, HistoryWriter, SurfaceSnapshots
from .physics.mechanisms import MECHANISMS, contact_sizes, mechanism_split, surface_adjacency
from .problems.contact_problem import ContactProblem

if TYPE_CHECKING:
    from .runner import Result


class ContactRecorder:
    """Turns converged states into history rows and field outputs (theory.md section 6).

    Per row: forces, area and counts from :meth:`ContactProblem.evaluate`, the
    contact sizes of the main region, and in shear the mechanism split against
    the state at d = 0 and the global lifting (w - w_0)/w_0.  Writes
    ``history.csv`` (flushed per row), ``surface/step_NNNN.npz`` and, when
    ``output.vtu``, ``fields/step_NNNN.vtu`` every ``output.every`` steps.
    """

    def __init__(self, scene, prob: ContactProblem, out_dir: Path, t_start: float,
                 result: Result, on_step=None, append: bool = False):
        self.scene, self.prob, self.result, self.on_step = scene, prob, result, on_step
        self.t_start = t_start
        s = prob.surface
        self.adjacency = surface_adjacency(s.face_nodes, s.lump, s.n)
        self.half = scene.geometry.symmetry == "half_y"
        self.writer = HistoryWriter(out_dir, append=append)
        self.snapshots = SurfaceSnapshots(out_dir, s, prob.plane.z0)
        self.vtu = VTUSeries(out_dir, prob.body) if scene.output.vtu else None
        self.out_dir = Path(out_dir)
        self.in0 = None      # contact at d = 0
        self.A0_nodes = None  # tributary areas at d = 0
        self.u0 = None       # true-dof displacement at d = 0 (the reference of an adapted mesh)
        self.w0 = None
        self.static_u = None
        self._last = None
        self.step = len(result.history)

    def reference_state(self, ev: dict) -> None:
        """The state at d = 0 (end of the normal loading): S_0, A^i_0, w_0."""
        self.in0 = ev["active"].copy()
        self.A0_nodes = ev["areas"].copy()
        self.w0 = float(ev["w"])
        self.u0 = ev["u_true"].copy()
        self._set_snapshot_reference()  # an adapted mesh's snapshots carry it from this step on

    def rebind(self, prob: ContactProblem, in0, A0_nodes, u0, static_u=None) -> None:
        """Record on the adapted problem ``prob`` from now on, with the d = 0 reference
        (contact, areas, displacement) and the static-point displacement on its mesh."""
        self.prob = prob
        s = prob.surface
        self.adjacency = surface_adjacency(s.face_nodes, s.lump, s.n)
        version = self.snapshots.version + 1
        self.snapshots = SurfaceSnapshots(self.out_dir, s, prob.plane.z0, version)
        if self.vtu is not None:
            entries, self.vtu = self.vtu.entries, VTUSeries(self.out_dir, prob.body)
            self.vtu.entries = entries
        self.in0, self.A0_nodes, self.u0, self.static_u = in0, A0_nodes, u0, static_u
        self._set_snapshot_reference()

    def _set_snapshot_reference(self) -> None:
        """The per-step arrays an adapted mesh's snapshots carry (SurfaceSnapshots)."""
        snap, prob = self.snapshots, self.prob
        if not snap.version:
            return
        s = prob.surface
        snap.extra = dict(primary=s.primary)
        if self.u0 is not None:
            u0 = prob.body.prolong(self.u0).reshape(-1, 3)
            snap.extra.update(x0_all=prob.body.X[s.all_nodes] + u0[s.all_nodes], A0=self.A0_nodes)

    def record(self, ev: dict, t: float, d: float, its: int, phase: str, dt: float, cut: int,
               n_zone: int | None = None, cost: dict | None = None, area_lag: float = 0.0,
               q_lag: float = 0.0) -> dict:
        """Write the history row of a committed step (``n_zone``: the stick zone's node count,
        None where it is not followed; ``cost``: the linear solver's share of the step,
        columns LINEAR_COST_COLUMNS; ``area_lag``: the model error of a step solved with lagged
        tributary areas, 0 for an exact one, problems.friction_bound.area_lag, and ``q_lag`` its
        part in Q, friction_bound.q_lag) and its snapshot;
        returns the row."""
        prob, body = self.prob, self.prob.body
        x = body.X[prob.surface.nodes] + ev["u_full"].reshape(-1, 3)[prob.surface.nodes]
        l_par, l_perp = contact_sizes(x, self.adjacency, ev["active"], ev["areas"], self.half)
        row = dict(t=t, d=d, Q=ev["Q"], P=prob.step.P, w=ev["w"], A=ev["A"], n_contact=ev["n_contact"],
                   n_stick=ev["n_stick"], n_slip=ev["n_slip"], newton_its=its, phase=phase, dt=dt,
                   cutbacks=cut, P_contact=ev["P_contact"], Q_y=ev["Q_y"], l_par=l_par, l_perp=l_perp)
        if self.in0 is not None and self.in0.any():
            row.update(mechanism_split(self.in0, self.A0_nodes, ev["active"], ev["areas"]))
            row["global_lift"] = (float(ev["w"]) - self.w0) / self.w0 if self.w0 else float("nan")
        else:
            row.update({k: float("nan") for k in MECHANISMS + ("global_lift",)})
        row["wall_time"] = time.perf_counter() - self.t_start
        row["n_zone"] = float("nan") if n_zone is None else int(n_zone)
        row.update({k: (cost or {}).get(k, float("nan")) for k in LINEAR_COST_COLUMNS})
        row["area_lag"] = float(area_lag)
        row["Q_lag"] = float(q_lag)
        self.writer.write(row)
        self.result.history.append(row)
        self.step += 1
        if phase == "shear" and self.static_u is None and ev["n_contact"] > 0 and ev["n_stick"] == 0:
            self.static_u = ev["u_full"].copy()  # the static point (onset of gross sliding)
        self.snapshots.write(self.step, body.X, ev["u_full"], ev, t, d, prob.step.plate, self.in0)
        every = self.scene.output.every
        if self.vtu is not None and self.step % every == 0:
            self.write_fields(ev, t)
        self._last = (ev, t)
        if self.on_step is not None:
            self.on_step(prob, ev, row)
        return row

    def checkpoint_entries(self) -> dict:
        """``rec.*`` entries of a checkpoint: the state at d = 0, the static point, the step."""
        return {"rec.in0": self.in0, "rec.A0_nodes": self.A0_nodes, "rec.w0": self.w0,
                "rec.static_u": self.static_u, "rec.step": self.step, "rec.u0": self.u0,
                "rec.mesh_version": self.snapshots.version}

    def restore(self, ck: dict) -> None:
        """Continue from a checkpoint (``result.history`` already holds its rows)."""
        self.in0 = None if ck["rec.in0"] is None else np.asarray(ck["rec.in0"], dtype=bool)
        self.A0_nodes = None if ck["rec.A0_nodes"] is None else np.array(ck["rec.A0_nodes"], float)
        self.w0 = None if ck["rec.w0"] is None else float(ck["rec.w0"])
        self.static_u = None if ck["rec.static_u"] is None else np.array(ck["rec.static_u"], float)
        self.step = int(ck["rec.step"])
        self.u0 = None if ck.get("rec.u0") is None else np.array(ck["rec.u0"], float)
        version = int(ck.get("rec.mesh_version") or 0)
        if version:  # an adapted mesh: its snapshots go on under its version
            self.snapshots = SurfaceSnapshots(self.out_dir, self.prob.surface, self.prob.plane.z0, version)
            self._set_snapshot_reference()
        self.t_start -= float(ck["wall_time"])  # wall_time continues from the checkpoint
        if self.vtu is not None:  # the pvd lists the field files already written
            rows = self.result.history
            for k in range(self.scene.output.every, self.step + 1, self.scene.output.every):
                name = f"step_{k:04d}.vtu"
                if (self.vtu.folder / name).exists():
                    self.vtu.entries.append((float(rows[k - 1]["t"]), name))

    def write_fields(self, ev: dict, t: float) -> None:
        state = np.zeros(self.prob.body.X.shape[0])
        state[self.prob.surface.nodes] = ev["state"]
        self.vtu.write(self.step, t, ev["u_full"], point_data={"contact_state": state})

    def close(self):
        """Close the history; the last step's fields are written if ``output.every`` skipped it."""
        self.writer.close()
        if self.vtu is not None and self._last is not None and self.step % self.scene.output.every:
            self.write_fields(*self._last)


_INT_COLUMNS = ("n_contact", "n_stick", "n_slip", "newton_its", "cutbacks", "n_zone", "factorisations",
                "krylov_its")


def history_rows(path: Path) -> list[dict]:
    """History rows read back from a file, the integer columns as ints."""
    from .io.output import read_history

    rows = read_history(path)
    for r in rows:
        for k in _INT_COLUMNS:
            if isinstance(r.get(k), float) and math.isfinite(r[k]):
                r[k] = int(r[k])
    return rows
