#!/usr/bin/env python
"""The softest mode of a run's Newton matrix at its last checkpoint: where a step that fails on a
(nearly) singular matrix would buckle.

    python tools/soft_mode.py scenes/stability/hard_experiment_fine.toml runs/stability/hard_experiment_fine
    python tools/soft_mode.py scenes/stability/hard_experiment.toml runs/stability/hard_experiment --dt 0.01
    python tools/soft_mode.py scenes/stability/hard_experiment_fine.toml runs/stability/hard_experiment_fine --failed

Rebuilds the scene's contact problem, restores the checkpoint's state (displacements,
multipliers, contact states, rho_T scale), sets the next shear step (``--dt``, default the
step controller's next step) and linearises at the committed iterate: the condensed Newton
matrix J (the multipliers eliminated node by node, the matrix the linear solver factorises,
on the displacements and the approach w), Jacobi-scaled: the eigenproblem J u = lambda |diag J| u,
whose eigenvalues do not depend on the units of the rows. Inverse iteration with a sparse LU of J
(``--iterations``) gives the eigenvalue of smallest modulus and its vector v. Printed: that
eigenvalue (near round-off for a matrix near singular), the
share of the displacement part of v on the contact surface, and where on the surface it is
largest (r/R and x/R from the contact centroid over the largest contact radius; the plate
moves in +x, x > 0 is the leading side), with the contact states there. ``--npz`` writes the
surface nodes' reference positions and |v| there for plotting; ``--no-area-tangent`` leaves
the load stiffness of the slip forces (t dA/du, theory.md section 5.1) out of the matrix.
``--failed [K]`` linearises instead where attempt K (default 0, the first) of the run's last
failed step stopped, e.g. where its linear solve failed, with that step and that attempt's
rho_T scale and matrix (``failed_step.npz``, written beside the checkpoint by a run that stops
on a failed step; the checkpoint is the state that step started from).  ``--what-if`` lets
``--set`` change the run's physics (the checkpoint's state under another scene, e.g. a shorter
``effects.regularisation_time``; the differences are printed); the same arguments serve
tools/newton_trace.py and tools/held_branches.py.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mfemcontact.errors import InputError  # noqa: E402
from mfemcontact.fem.fields import element_centre_F  # noqa: E402
from mfemcontact.io import checkpoint as ckpt  # noqa: E402
from mfemcontact.physics.mechanisms import contact_centre  # noqa: E402
from mfemcontact.io.scene import load_scene, parse_override  # noqa: E402
from mfemcontact.physics.friction import STATE_DECAY, STATE_OPEN, STATE_SLIP, STATE_STICK  # noqa: E402
from mfemcontact.problems.contact_problem import Step  # noqa: E402
from mfemcontact.runner import problem_at_checkpoint  # noqa: E402


#: the contact node states of ``ContactProblem.evaluate()["state"]`` by name
STATE_NAMES = {STATE_OPEN: "open", STATE_STICK: "stick", STATE_SLIP: "slip", STATE_DECAY: "decay"}


def restore(scene, run: Path, what_if: bool = False):
    """The contact problem of ``scene`` at the checkpoint of ``run``: (problem, checkpoint).
    ``what_if``: a scene that differs from the run's is allowed (the checkpoint's state under
    other physics, a diagnostic experiment), the differences printed."""
    path = run / ckpt.FILENAME
    if not path.exists():
        raise InputError("run", str(run), f"no {ckpt.FILENAME} there")
    ck = ckpt.read(path)
    try:
        ckpt.check_scene(ck, scene, path)
    except InputError as exc:
        if not what_if:
            raise
        print(f"what-if: the checkpoint's state under another scene ({exc})")
    prob = problem_at_checkpoint(scene, ck, path)
    scale = float(ck.get("rho_T_scale") or 1.0)
    if scale != 1.0:
        prob.set_augmentation(rho_T=scale * prob.rho_T)
    return prob, ck


def restore_shear(scene_path: Path, overrides: list[str], run: Path, dt: float | None, what_if: bool = False):
    """(scene, problem, checkpoint, t, dt) of a run's last checkpoint in the shear: the scene
    file with its ``key=value`` overrides, the state restored (:func:`restore`, ``what_if``),
    the time t (s) and the step dt (s; None: the step controller's next).  InputError for a bad
    scene, a missing checkpoint or one that is not in the shear phase."""
    scene = load_scene(scene_path).with_overrides(dict(parse_override(s) for s in overrides))
    prob, ck = restore(scene, run, what_if)
    if str(ck["phase"]) != "shear":
        raise InputError("run", str(run), "its checkpoint is not in the shear phase")
    return scene, prob, ck, float(ck["t"]), (dt if dt is not None else float(ckpt.controller(ck).h))


def run_arguments(ap, dt_help: str) -> None:
    """The arguments naming a run and its next step: scene, run folder, --set, --dt."""
    ap.add_argument("scene", type=Path)
    ap.add_argument("run", type=Path)
    ap.add_argument("--set", action="append", default=[], help="scene overrides of the run (key=value)")
    ap.add_argument("--dt", type=float, help=f"the step to {dt_help}, s (default: the controller's next)")
    ap.add_argument("--what-if", action="store_true",
                    help="allow --set to change the run's physics (e.g. effects.regularisation_time): the "
                         "checkpoint's state under another scene, a diagnostic experiment")


def open_run(a):
    """:func:`restore_shear` of the parsed :func:`run_arguments`, or None after one error line."""
    try:
        return restore_shear(a.scene, a.set, a.run, a.dt, a.what_if)
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return None


def set_shear_step(prob, scene, t: float, dt: float) -> None:
    """The shear step from time t (s) to t + dt: the plate at V (t + dt), the normal load P."""
    L = scene.loading
    prob.set_step(Step(P=L.normal_load, dt=dt, plate=(L.shear_velocity * (t + dt), 0.0), frictional=True))


def open_step(a):
    """(scene, problem, checkpoint, t, dt, x0) of the parsed :func:`run_arguments`: the run's
    next shear step set on the condensed problem, x0 the checkpoint's unknowns; or None after
    one error line (:func:`open_run`)."""
    if (opened := open_run(a)) is None:
        return None
    scene, prob, ck, t, dt = opened
    set_shear_step(prob, scene, t, dt)
    prob.use_condensed(True)
    return scene, prob, ck, t, dt, np.asarray(ck["x"], dtype=float)


def failed_attempt(run: Path, k: int, t: float):
    """(dt, iterate, rho_T scale, area tangent, lagged areas, description) of attempt ``k`` of the
    last failed step of ``run`` (its ``failed_step.npz``), checked to start from the checkpoint's
    time t."""
    path = run / ckpt.FAILED_STEP
    if not path.exists():
        raise InputError("--failed", str(run), f"no {ckpt.FAILED_STEP} there (the run did not stop on a failed step)")
    f = ckpt.read(path)
    n = int(f["attempts"])
    if not 0 <= k < n:
        raise InputError("--failed", k, f"an attempt in [0, {n - 1}] of the failed step")
    dt = float(f["dt"])
    if abs(float(f["t"]) - dt - t) > 1e-9 * max(1.0, t):
        raise InputError("--failed", str(path), f"its step starts at t = {float(f['t']) - dt:.6g} s, the checkpoint "
                                                f"is at t = {t:.6g} s")
    what = (f"{f['where']}, rho_T x {float(f[f'rho_T_scale_{k}']):g}"
            f"{'' if bool(f[f'area_tangent_{k}']) else ', matrix without dA/du'}"
            f"{', lagged areas' if bool(f.get(f'lagged_area_{k}', False)) else ''}: {f[f'reason_{k}']}")
    return (dt, np.asarray(f[f"x_{k}"], float), float(f[f"rho_T_scale_{k}"]), bool(f[f"area_tangent_{k}"]),
            bool(f.get(f"lagged_area_{k}", False)), what)


def newton_step(prob, jac, R, lu, d) -> dict:
    """The Newton step of the condensed matrix J in double precision (the step the linear
    solver's factorisation approximates), from ``lu``, the SuperLU factors of D J D with
    D = diag(d) (:func:`jacobi_scaled`): |du|_inf (m), the surface node where it is largest,
    the share of |du|^2 on the contact surface, |d lambda|_inf (Pa)."""
    du = d * lu.solve(d * jac.rhs(R))
    dx = jac.expand(du, R)
    full = prob.M_full @ du
    surf = np.linalg.norm(full[prob.surface.vdofs], axis=1)
    o = prob.block_offsets
    return dict(du_inf=float(np.abs(full).max()), du_node=int(surf.argmax()),
                du_surface_share=float((surf ** 2).sum() / max((full ** 2).sum(), 1e-300)),
                dlam_inf=float(np.abs(dx[o[1]:o[3]]).max()) if o[3] > o[1] else 0.0)


def jacobi_scaled(J):
    """(D J D, D) with D = |diag J|^(-1/2): the eigenproblem J u = lambda |diag J| u, whose
    eigenvalues do not depend on the units of the rows (forces, or the contact laws' rows)."""
    d = np.abs(J.diagonal())
    d = 1.0 / np.sqrt(np.where(d > 0, d, d[d > 0].min() if (d > 0).any() else 1.0))
    D = sp.diags(d)
    return (D @ J @ D).tocsr(), d


def softest_mode(J, iterations: int = 30, seed: int = 0, lu=None):
    """(eigenvalue of smallest modulus, its unit vector) of the sparse matrix J by inverse
    iteration (``lu``: J's SuperLU factorisation, made here when not given)."""
    lu = spla.splu(J.tocsc()) if lu is None else lu
    v = np.random.default_rng(seed).standard_normal(J.shape[0])
    v /= np.linalg.norm(v)
    lam = np.nan
    for _ in range(iterations):
        w = lu.solve(v)
        lam = float(v @ w)  # Rayleigh quotient of J^-1
        v = w / np.linalg.norm(w)
    return (1.0 / lam if lam else np.inf), v


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    run_arguments(ap, "linearise for")
    ap.add_argument("--iterations", type=int, default=30)
    ap.add_argument("--top", type=int, default=10, help="surface nodes to list")
    ap.add_argument("--npz", type=Path)
    ap.add_argument("--failed", type=int, nargs="?", const=0, default=None, metavar="K",
                    help="at the iterate where attempt K (default 0) of the last failed step stopped "
                         f"({ckpt.FAILED_STEP} in the run folder)")
    ap.add_argument("--no-area-tangent", action="store_true",
                    help="leave the tributary-area term t dA/du out of the matrix (the load stiffness of the slip forces)")
    a = ap.parse_args(argv)
    opened = open_run(a)
    if opened is None:
        return 2
    scene, prob, ck, t, dt = opened
    L = scene.loading
    x = np.asarray(ck["x"], dtype=float)
    area_tangent, lagged = not a.no_area_tangent, False
    if a.failed is not None:
        try:
            dt, x, scale, area_tangent, lagged, what = failed_attempt(a.run, a.failed, t)
        except InputError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        # (restore set the checkpoint's scale; the attempt's replaces it)
        prob.set_augmentation(rho_T=scale * prob.rho_T / float(ck.get("rho_T_scale") or 1.0))
        area_tangent = area_tangent and not a.no_area_tangent
        print(f"the failed step's attempt {a.failed}: {what}")
    set_shear_step(prob, scene, t, dt)
    prob.use_condensed(True)
    prob.use_area_tangent(area_tangent)
    prob.use_lagged_area(lagged)
    R, jac = prob.linearise(x)
    J = jac.matrix
    S, dscale = jacobi_scaled(J)
    try:
        lu = spla.splu(S.tocsc())
    except RuntimeError as exc:  # "Factor is exactly singular"
        print(f"{a.run}: the Jacobi-scaled Newton matrix is singular to SuperLU ({exc})")
        return 1
    lam, y = softest_mode(S, a.iterations, lu=lu)
    step = newton_step(prob, jac, R, lu, dscale)
    v = dscale * y
    v /= np.linalg.norm(v)
    full = prob.M_full @ v  # (the condensed unknowns are those of M: true displacements, then w)
    surf = prob.surface
    mode = np.linalg.norm(full[surf.vdofs], axis=1)
    share = float((mode ** 2).sum() / max((full ** 2).sum(), 1e-300))
    state = np.asarray(prob.evaluate(x)["state"])
    u_full = prob.M_full @ np.concatenate([x[:prob.n_u], [x[prob.block_offsets[3]]]])
    Xc = surf.X + u_full[surf.vdofs]
    inc = state > 0
    centre = contact_centre(Xc, inc)
    Rmax = float(np.hypot(*(Xc[inc][:, :2] - centre).T).max())
    print(f"{a.run}: d = {L.shear_velocity * t * 1e3:.4f} mm, next step dt = {dt:.3g} s; {J.shape[0]} unknowns")
    print(f"  smallest |eigenvalue| of J u = lambda |diag J| u: {abs(lam):.3e} (1 for a diagonal matrix); "
          f"{share:.0%} of the mode's displacement on the contact surface, w share {abs(v[-1]):.2e}; |r| = {np.abs(R).max():.2e}")
    Jel = np.linalg.det(element_centre_F(prob.body, prob.body.prolong(prob.displacement(x))))
    print(f"  smallest element-centre J {Jel.min():.4f} (element {int(Jel.argmin())}); Newton step from a double "
          f"LU: |du|_inf = {step['du_inf']:.3e} m at surface node {step['du_node']} "
          f"({step['du_surface_share']:.0%} of |du|^2 on the contact surface), |dlambda|_inf = {step['dlam_inf']:.3e} Pa")
    for k in np.argsort(mode)[::-1][:a.top]:
        p = Xc[k, :2] - centre
        st = STATE_NAMES.get(int(state[k]), "?")
        print(f"  node {k:7d}: |v| {mode[k] / mode.max():.3f}  r/R {np.hypot(*p) / Rmax:.2f}  x/R {p[0] / Rmax:+.2f}  {st}")
    if a.npz:
        np.savez(a.npz, X=surf.X, mode=mode, state=state, eigenvalue=lam)
    return 0


if __name__ == "__main__":
    sys.exit(main())
