"""Advance a contact run step by step (theory.md section 5.6).

A phase (:class:`NormalLoading`, :class:`Shear`) proposes the next load and says what its
committed steps change; :class:`Stepper` does what every step of every phase does: solve,
cut back on failure, commit, record, checkpoint.  :meth:`Stepper.after_commit` is where
what changes a committed state before its checkpoint plugs in (adaptive refinement).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .io.progress import StepProgress
from .io.summary import sliding
from .physics.friction import STATE_STICK
from .problems import friction_bound
from .problems.contact_problem import ContactProblem, Step
from .recorder import ContactRecorder
from .solvers import newton
from .solvers.stepping import StepController


def step_controller(scene, h0, h_min, h_max) -> StepController:
    """Step control of one phase: first step h0 in [h_min, h_max] (the phase's unit), growth,
    cut and cut-back limit from ``scene.solver``."""
    s = scene.solver
    return StepController(h=h0, h_min=h_min, h_max=h_max, growth=s.step_growth, cut=s.step_cut,
                          easy_iterations=s.easy_iterations, max_cutbacks=s.max_cutbacks)


@dataclass
class Increment:
    """One proposed step of a phase: the load the Newton solve is for and where it leads."""

    step: Step      # the load: P [N], dt [s], plate position [m]
    size: float     # the controller's step (load fraction in the normal loading, dt [s] in shear)
    t: float        # time after the step [s]
    d: float        # plate travel after the step [m]
    dt: float       # time increment [s] (0 in the normal loading)
    where: str      # names the step when it cannot be cut back further


@dataclass
class RunState:
    """The loop variables of a contact run (every one of them goes into the checkpoint)."""

    x: np.ndarray              # unknowns [u, lambda_N, lambda_T, w] of the last committed step
    ctl: StepController        # step control of the current phase
    phase: str = "normal"      # "normal" or "shear"
    s: float = 0.0             # load fraction of the normal loading
    t: float = 0.0             # time of the shear [s]
    d_gross: float | None = None  # plate travel at the onset of gross sliding [m]
    stopped: bool = False      # the stop after gross sliding was reached
    releasing: bool = False    # dt_release: steps capped from the step that released the stick nodes
    stick_zone: np.ndarray | None = None  # contact nodes stuck at every shear step so far (None: not followed)
    rho_T_scale: float = 1.0   # rho_T scale the step solves start at (friction_bound.solve; < 1 after a retry)
    lagged_area: bool = False  # the last step kept a lagged-area solution: the next starts lagged (friction_bound)


def start_approach(scene, P: float) -> float | None:
    """The translation [m] that starts the first normal step at load P [N] (``solver.normal_start``):
    the Hertz approach a^2 / R with a = a_H (P / P_total)^(1/3); None for ``rest`` or a body
    without a curved summit."""
    aH = scene.hertz_radius
    if scene.solver.normal_start != "approach" or not aH or P <= 0.0:
        return None
    a = aH * (P / scene.loading.normal_load) ** (1.0 / 3.0)
    return a * a / scene.geometry.cap_radius


class NormalLoading:
    """Phase 1: force-controlled normal loading to P, load fraction s from 0 to 1 (theory.md section 5)."""

    name = "normal"

    def __init__(self, scene):
        self.scene, self.P = scene, scene.loading.normal_load
        self.frictional = scene.loading.approach == "stick"

    def controller(self) -> StepController:
        return step_controller(self.scene, 1.0 / self.scene.loading.normal_steps, 1e-6, 1.0)

    def progress(self, state: RunState, enabled: bool) -> StepProgress:
        return StepProgress(1.0, state.s, "normal load", "{l_bar}{bar}| {n:.3f}/{total:.0f}", enabled)

    def done(self, state: RunState) -> bool:
        return state.s >= 1.0 - 1e-12

    def propose(self, state: RunState) -> Increment:
        h = min(state.ctl.h, 1.0 - state.s)
        P = (state.s + h) * self.P
        return Increment(Step(P=P, dt=0.0, frictional=self.frictional), h, 0.0, 0.0, 0.0,
                         f"normal loading at P = {P:.4g} N")

    def start(self, prob: ContactProblem, state: RunState, inc: Increment) -> np.ndarray:
        """Newton's start for ``inc``: the committed state, except for the first step from the
        unloaded body with ``solver.normal_start = "approach"`` on a curved summit: then the body
        translated by the Hertz approach delta = a^2 / R of the step's load P (a = a_H
        (P / P_total)^(1/3)).  From the summit's nodes alone the first force-controlled Newton
        step overshoots: at a_H/52 it pushed 5157 nodes into contact where 906 carry P/4, and
        then crawled back in line-search-shortened steps (README, step benchmark)."""
        delta = start_approach(self.scene, inc.step.P) if state.s == 0.0 else None
        return state.x if delta is None else prob.approach_start(delta)

    def redo(self, prob, res, inc: Increment, state: RunState) -> bool:
        return False

    def committed(self, state: RunState, inc: Increment, ev: dict, rec: "ContactRecorder") -> None:
        state.s += inc.size
        if self.done(state):
            rec.reference_state(ev)

    def line(self, state: RunState, inc: Increment, ev: dict, its: int) -> tuple[float, str]:
        return inc.size, (f"normal load {state.s:.3f}/1: P = {state.s * self.P:.4g} N, "
                          f"{its} Newton its, {ev['n_contact']} contact nodes")


def zone_after(state: RunState, stick: np.ndarray) -> np.ndarray | None:
    """The stick zone after a shear step whose sticking nodes are ``stick``: those nodes at the
    first shear step, then the zone's nodes that stick again; None when it is not followed (the
    mesh changed)."""
    if state.t == 0.0:
        return stick
    zone = state.stick_zone
    return zone & stick if zone is not None and zone.shape == stick.shape else None


def zone_left(state: RunState) -> bool:
    """Does the stick zone of the shear still have nodes (False when it is not followed)?"""
    return state.stick_zone is not None and bool(state.stick_zone.any())


class Shear:
    """Phase 2: the plane moves at V with P constant, until gross sliding and the stop after it.

    ``loading.dt_release`` caps the steps from the one that releases the stick nodes (redone
    at the cap) until gross sliding and until the stick zone, the nodes stuck at every shear
    step, is gone, so that both readings of the static point (``summary.release_point`` and
    ``summary.stick_zone_release``) are bracketed by one capped step.  What counts as gross
    sliding there and for the stop after it is ``loading.gross_sliding`` (:meth:`gross`)."""

    name = "shear"

    def __init__(self, scene):
        self.scene, self.L = scene, scene.loading
        self.V = self.L.shear_velocity
        self.t_end = self.L.shear_distance / self.V

    def controller(self) -> StepController:
        return step_controller(self.scene, self.L.dt_initial, self.L.dt_min, self.L.dt_max)

    def progress(self, state: RunState, enabled: bool) -> StepProgress:
        return StepProgress(self.L.shear_distance * 1e3, self.V * state.t * 1e3, "shear d [mm]",
                            "{l_bar}{bar}| {n:.3f}/{total:.3f}", enabled)

    def done(self, state: RunState) -> bool:
        if state.stopped or state.t >= self.t_end * (1 - 1e-12):
            return True
        # past the end after gross sliding: a run resumed with a shorter stop_after_gross_sliding
        return state.d_gross is not None and \
            self.V * state.t >= (state.d_gross + self.L.stop_after_gross_sliding) * (1 - 1e-9)

    def propose(self, state: RunState) -> Increment:
        L, V = self.L, self.V
        dt = min(state.ctl.h, self.t_end - state.t)
        if state.d_gross is not None:
            dt = min(dt, (state.d_gross + L.stop_after_gross_sliding) / V - state.t)
        if state.releasing and (state.d_gross is None or zone_left(state)):
            dt = min(dt, L.dt_release)  # until gross sliding and until the stick zone is gone
        t = state.t + dt
        return Increment(Step(P=L.normal_load, dt=dt, plate=(V * t, 0.0), frictional=True), dt, t, V * t,
                         dt, f"shear at d = {V * t * 1e3:.4g} mm (dt = {dt:.3g} s)")

    def gross(self, state: RunState, ev: dict) -> bool:
        """Is ``ev`` (the evaluation of the step after the committed ``state``) gross sliding?
        ``loading.gross_sliding``: stick_count, at most static_stick_fraction of the contact
        nodes stick; stick_zone, the stick zone would be empty after this step (where the zone
        is not followed, the count)."""
        if self.L.gross_sliding == "stick_zone":
            after = zone_after(state, np.asarray(ev["state"]) == STATE_STICK)
            if after is not None:
                return ev["n_contact"] > 0 and not after.any()
        return sliding(ev["n_contact"], ev["n_stick"], self.L.static_stick_fraction)

    def start(self, prob: ContactProblem, state: RunState, inc: Increment) -> np.ndarray:
        """Newton's start for ``inc``: the committed state."""
        return state.x

    def redo(self, prob, res, inc: Increment, state: RunState) -> bool:
        """A converged step that releases the last sticking nodes is redone at dt_release."""
        L = self.L
        if L.dt_release > 0 and state.d_gross is None and not state.releasing \
                and inc.dt > L.dt_release * (1 + 1e-9):
            if self.gross(state, prob.evaluate(res.x)):
                state.releasing = True
                return True
        return False

    def committed(self, state: RunState, inc: Increment, ev: dict, rec: "ContactRecorder") -> None:
        gross = state.d_gross is None and self.gross(state, ev)  # (before the zone is updated)
        # the stick zone: the nodes that stick at every shear step (summary.stick_zone_release)
        state.stick_zone = zone_after(state, np.asarray(ev["state"]) == STATE_STICK)
        state.t = inc.t
        if gross:
            state.d_gross = inc.d
        elif state.d_gross is not None and \
                inc.d >= state.d_gross + self.L.stop_after_gross_sliding * (1 - 1e-9):
            state.stopped = True

    def line(self, state: RunState, inc: Increment, ev: dict, its: int) -> tuple[float, str]:
        return self.V * inc.dt * 1e3, (f"shear d = {inc.d * 1e3:.4g} mm: Q = {ev['Q']:.4g} N, "
                                       f"A = {ev['A'] * 1e6:.4g} mm^2, {its} Newton its, "
                                       f"stick/slip {ev['n_stick']}/{ev['n_slip']}")


class RimFollowing:
    """Adaptive refinement after a committed step (``discretisation.rim_following``;
    theory.md section 3.3): the finest level goes where the contact front is now, the
    states at the start and the end of the step are carried onto the adapted mesh, and the
    step is solved again there before it counts.

    ``rebuild(mesh)`` builds the contact problem on an adapted mesh, ``make_solve(prob)`` its
    linear solver.  If the step fails on the adapted mesh it is cut back and redone there
    from the state it started from with a shorter increment."""

    def __init__(self, scene, rebuild, make_solve):
        from .problems.adapt import AdaptSettings

        self.settings = AdaptSettings.of_scene(scene)
        self.rebuild, self.make_solve = rebuild, make_solve
        self.adaptions = 0
        self.peak_unknowns = 0  # the largest problem the run solved
        self._mesh_text = None  # (adaptions, the mesh as checkpoint text): printed once per mesh
        self.failure = None  # why the last step on an adapted mesh failed (None: it did not)
        self.adapted_step_its = []  # Newton iterations of each step solved again (this process)

    def checkpoint_entries(self, prob) -> dict:
        """The adapted mesh (MFEM's NC format, with its refinement tree) and the adaption count."""
        from .io import checkpoint as ckpt

        if self._mesh_text is None or self._mesh_text[0] != self.adaptions:
            self._mesh_text = (self.adaptions, ckpt.mesh_text(prob.body.mesh))
        return dict(mesh=self._mesh_text[1], adaptions=self.adaptions)

    def __call__(self, stepper: "Stepper", phase, inc: Increment, ev: dict, before) -> dict | None:
        """Adapt around the state just committed at ``inc`` and solve the step again there.

        The step is solved again on the adapted mesh as a whole: from the state it started
        from (``before``: displacement, tractions and plate, the friction history of the
        increment, carried through the adaption), with the committed state carried over as
        the initial guess.  A zero-increment re-solve of the committed state instead would
        leave the new nodes (interpolated tractions below the slip limit) sticking.
        Returns the evaluation to record, or None when that solve failed: the step is then
        cut back and redone from ``before`` on the adapted mesh (``self.failure`` says why)."""
        from .problems import adapt

        prob, rec = stepper.prob, stepper.rec
        u_vd = prob.body.prolong(prob.state.u) if self.settings.bulk_fraction > 0 else None
        target = self.settings.target(prob, ev["state"], u_vd)
        if target is None:  # the front is still covered: keep the mesh
            return ev
        true_fields = {"before_u": before.u}
        if rec.u0 is not None:
            true_fields["u0"] = rec.u0
        if rec.static_u is not None:
            true_fields["static_u"] = rec.static_u[prob.body.true_to_vdof_index()]
        surface_fields = {"before_lam": np.column_stack([before.lam_T, before.lam_N])}
        zone = stepper.state.stick_zone
        if zone is not None and zone.shape == (prob.n_c,):  # a new node is in it if it interpolates to > 1/2
            surface_fields["stick_zone"] = zone.astype(float)
        old = getattr(stepper.solve, "solver", None)  # its factors are MKL memory, not Python's
        adapted = adapt.adapt(prob, prob.state, target, self.rebuild, true_fields=true_fields,
                              surface_fields=surface_fields, coarsen=self.settings.coarsen,
                              release=getattr(old, "release", None))
        if adapted is None:  # the mesh is already at its targets: the step counts as solved
            return ev
        # nothing of the old mesh's problem is to stay alive while the new one solves
        new, out, _ = adapted
        prob = old = adapted = None
        solve = self.make_solve(new)
        guess = new.initial_guess()  # the committed state, carried
        new.state = adapt.carried_state(out["before_u"], before.w, out["before_lam"], before.t, before.plate)
        new.set_step(inc.step)
        res = self.solve_step(new, guess, solve, stepper.opts)
        self.adapted_step_its.append(res.iterations)
        self.failure = None
        if res.converged:
            x = res.x
            ev = new.commit(x, inc.t)
        else:  # redo the step shorter from ``before`` (the state set above)
            self.failure = f"the step on the adapted mesh failed: {res.reason}"
            x = new.initial_guess()
            new.step = stepper.before_step
        stepper.prob, stepper.solve = new, solve
        stepper.state.x = x
        if "stick_zone" in out:
            stepper.state.stick_zone = np.asarray(out["stick_zone"]).reshape(-1) > 0.5
        in0 = A0 = None
        if rec.u0 is not None:
            in0, A0 = adapt.reference_on(new, out["u0"])
        static_u = new.body.prolong(out["static_u"]) if "static_u" in out else None
        rec.rebind(new, in0, A0, out.get("u0"), static_u)
        rec.result.problem = new
        self.adaptions += 1
        self.peak_unknowns = max(self.peak_unknowns, new.size)
        return ev if self.failure is None else None

    @staticmethod
    def solve_step(prob, x0, solve, opts):
        """The problem's current step from ``x0`` (:func:`friction_bound.solve`)."""
        return friction_bound.solve(prob, x0, solve, opts)


class Stepper:
    """Advances a contact run one step of any phase: solve at the phase's next load; on
    failure cut back (:meth:`StepController.rejected`, which raises SteppingError when it
    cannot); on success commit, record the history row and write the checkpoint.

    :meth:`after_commit` is the place for what changes the committed state before it is
    recorded and checkpointed (adaptive refinement: adapt the mesh, transfer the state,
    solve the step again there).
    """

    def __init__(self, scene, prob: ContactProblem, solve, opts, rec: ContactRecorder,
                 state: RunState, ck_path: Path, adaptivity: RimFollowing | None = None):
        from .io import checkpoint as ckpt

        self.scene, self.prob, self.solve, self.opts = scene, prob, solve, opts
        self.adaptivity = adaptivity
        self.rec, self.state, self.ck_path = rec, state, ck_path
        self.ck_scene = dict(scene_hash=ckpt.scene_hash(scene),
                             scene=json.dumps(ckpt.scene_fingerprint(scene), sort_keys=True))
        self.ck_time, self.ck_count = 0.0, 0
        self.before_step = prob.step  # the load of the last committed state (set by advance)
        self.floor_steps = 0  # steps whose Newton ended on contact-state cycling at the floor
        self._cost_mark = self._linear_totals()  # the linear solver's totals at the last commit
        self.last_failure = None  # (increment, NewtonResult) of the last step that failed

    def _linear_totals(self) -> tuple:
        """(solver, its totals) now (``solve.totals`` of solvers.linalg.newton_linear_solve)."""
        totals = getattr(self.solve, "totals", None)
        return self.solve, dict(totals) if totals is not None else None

    def step_cost(self) -> dict:
        """The linear solver's share of the step since the last commit, its cut-back attempts
        included: the history columns LINEAR_COST_COLUMNS (empty for a solver that does not
        count; a solver replaced by an adaption counts from its start)."""
        solve, now = self._linear_totals()
        was_solve, then = self._cost_mark
        self._cost_mark = (solve, now)
        if now is None:
            return {}
        if then is None or was_solve is not solve:
            then = {k: 0 for k in now}
        return {k: now[k] - then[k] for k in now}

    def run(self, phase, progress: bool) -> None:
        """Step ``phase`` until it is done."""
        bar = phase.progress(self.state, progress)
        while not phase.done(self.state):
            done = self.advance(phase)
            if done is not None:
                bar.update(*phase.line(self.state, *done))
        bar.close()

    def advance(self, phase):
        """One step of ``phase``: (increment, evaluation, Newton iterations) when it was
        committed, None when it was cut back or is to be redone."""
        st, prob = self.state, self.prob
        inc = phase.propose(st)
        self.before_step = prob.step  # the load of the committed state the step starts from
        prob.set_step(inc.step)
        res = friction_bound.solve(prob, phase.start(prob, st, inc), self.solve, self.opts, start=st.rho_T_scale,
                                   lagged=st.ctl.cutbacks >= friction_bound.LAGGED_AFTER_CUTBACKS,
                                   lagged_first=st.lagged_area)
        if not res.converged:
            self.last_failure = (inc, res)
            st.ctl.rejected(inc.where, res.reason)
            return None
        st.rho_T_scale = min(st.rho_T_scale, friction_bound.scale_used(res))
        lag = friction_bound.lag_used(res)
        if phase.redo(prob, res, inc, st):
            return None
        st.lagged_area = lag is not None
        self.floor_steps += bool(res.floor)
        before = prob.state.copy() if self.adaptivity is not None else None  # (commit replaces it)
        st.x = res.x
        ev = prob.commit(st.x, inc.t)
        prob = None  # an adaption replaces self.prob: the old one must not stay alive here
        ev = self.after_commit(phase, inc, ev, before)
        if ev is None:  # the step failed on the adapted mesh: redo it, shorter, there
            st.ctl.rejected(inc.where, self.adaptivity.failure)
            return None
        phase.committed(st, inc, ev, self.rec)
        zone = st.stick_zone if phase.name == "shear" else None
        self.rec.record(ev, inc.t, inc.d, res.iterations, phase.name, inc.dt, st.ctl.cutbacks,
                        None if zone is None else int(zone.sum()), cost=self.step_cost(), area_lag=lag or 0.0,
                        q_lag=friction_bound.q_lag_used(res))
        st.ctl.accepted(res.iterations, bool(res.floor))
        self.save()
        return inc, ev, res.iterations

    def write_failure(self, path: Path) -> Path | None:
        """The last failed step for its diagnosis (``tools/soft_mode.py --failed``), written next
        to the checkpoint, which holds the state that step started from: its time, step and
        plate travel (``t``, ``dt``, ``d``; s, s, m), why it failed, and per failed attempt k
        the iterate it stopped at (``x_k``, where e.g. its linear solve failed), its rho_T scale
        (``rho_T_scale_k``), whether its matrix had the tributary-area term
        (``area_tangent_k``) and whether its areas were lagged (``lagged_area_k``).  None
        (nothing written) when no step failed."""
        from .io import checkpoint as ckpt

        if self.last_failure is None:
            return None
        inc, res = self.last_failure  # (friction_bound.solve lists every failed attempt)
        data = dict(format=ckpt.FORMAT, t=float(inc.t), dt=float(inc.dt), d=float(inc.d), where=inc.where,
                    reason=res.reason, attempts=len(res.failures))
        for k, a in enumerate(res.failures):
            data.update({f"x_{k}": np.asarray(a["x"], float), f"rho_T_scale_{k}": float(a["rho_T_scale"]),
                         f"area_tangent_{k}": bool(a["area_tangent"]), f"reason_{k}": a["reason"],
                         f"lagged_area_{k}": bool(a.get("lagged_area", False))})
        ckpt.write(path, data)
        return path

    def after_commit(self, phase, inc: Increment, ev: dict, before) -> dict | None:
        """The hook between a commit and its record: returns the evaluation to record, or
        None when the step is to be redone (cut back) from ``self.state.x``.

        Adaptive refinement plugs in here: adapt the mesh around the committed state,
        transfer it, solve the step again there, set ``self.state.x`` and return the
        new :meth:`ContactProblem.evaluate`; if that fails, carry ``before`` (the state the
        step started from) instead and return None (:class:`RimFollowing`).  Without it the
        committed state, unchanged.
        """
        if self.adaptivity is None:
            return ev
        return self.adaptivity(self, phase, inc, ev, before)

    def save(self) -> None:
        """The checkpoint of the step just committed (after its history row)."""
        from .io import checkpoint as ckpt

        if not self.scene.output.checkpoint:
            return
        st, rec = self.state, self.rec
        t0 = time.perf_counter()
        rec.writer.sync()
        mesh = {} if self.adaptivity is None else self.adaptivity.checkpoint_entries(self.prob)
        data = dict(format=ckpt.FORMAT, **self.ck_scene, n_unknowns=self.prob.size, x=st.x, **mesh,
                    phase=st.phase, s=st.s, t=st.t, d_gross=st.d_gross, stopped=st.stopped,
                    releasing=st.releasing, stick_zone=st.stick_zone, rho_T_scale=st.rho_T_scale,
                    lagged_area=st.lagged_area,
                    n_rows=len(rec.result.history), wall_time=time.perf_counter() - rec.t_start,
                    **ckpt.state_entries(self.prob.state), **ckpt.controller_entries(st.ctl),
                    **rec.checkpoint_entries())
        ckpt.write(self.ck_path, data)
        self.ck_time += time.perf_counter() - t0
        self.ck_count += 1
