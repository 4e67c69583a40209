"""Run a scene: compose the problem from what the scene asks for, step it, write the outputs.

``run_scene(scene, out_dir)`` dispatches on ``scene.kind``:

- ``contact``: force-controlled normal loading to P, then shear of the plane
  at V with P constant (theory.md section 5), adaptive steps;
- ``block``: a body under a prescribed top displacement (no contact at all);
- ``halfspace``: the auxiliary half-space problem (:mod:`mfemcontact.problems.halfspace`).

Only the unknowns the scene needs are built: no contact multipliers without
contact, no tangential multipliers without friction.  A contact run advances through
:class:`mfemcontact.stepper.Stepper` and writes through :class:`mfemcontact.recorder.ContactRecorder`.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import mfem.ser as mfem
import numpy as np

from .fem import meshing, refinement
from .solvers import newton
from .fem.body import ElasticBody, StaticProblem
from .costs import memory_check
from .problems.surface import RigidPlane
from .errors import InputError
from .physics.friction import FrictionLaw
from .physics.materials import MaterialLaw
from .io.output import HistoryWriter, write_run_json
from .problems.contact_problem import ContactProblem
from .recorder import ContactRecorder, history_rows
from .solvers.stepping import SteppingError
from .stepper import NormalLoading, RimFollowing, RunState, Shear, Stepper, step_controller


@dataclass
class Result:
    """What a run returns: the history rows, DOF counts, wall time and final state."""

    history: list = field(default_factory=list)
    info: dict = field(default_factory=dict)
    problem: object = None
    status: str = "ok"
    static_u: object = None  # vdof displacement at the static point (contact runs)


def material_law(scene) -> MaterialLaw:
    """The law of the scene's (first) material."""
    return law_of(scene.material)


def law_of(m) -> MaterialLaw:
    """The :class:`MaterialLaw` of one ``scene.Material``."""
    if m.model == "neo-hookean":
        return MaterialLaw.neo_hookean(m.mu, m.kappa)
    if m.model == "mooney-rivlin":
        return MaterialLaw.mooney_rivlin(m.mu, m.kappa, m.mu2_fraction)
    return MaterialLaw.linear(m.mu, m.kappa)


def material_laws(scene, mesh):
    """(laws, material_index per element or None): the materials bound to the mesh's regions.

    One material without ``regions`` fills the whole body (index None: exactly the
    one-material path).  Otherwise every ``regions`` name must be a physical volume
    of the gmsh body and every physical volume must have a material.
    """
    from .fem.gmsh_body import mesh_regions

    mats = scene.materials
    laws = tuple(law_of(m) for m in mats)
    if len(mats) == 1 and not mats[0].regions:
        return laws, None
    regions = mesh_regions(mesh) or {}
    where = f"physical volumes of {Path(scene.geometry.file).name}"
    attr_law = {}
    for i, m in enumerate(mats):
        label = f"material[{i}].regions" if len(mats) > 1 else "material.regions"
        for r in m.regions:
            if r not in regions:
                raise InputError(label, list(m.regions), f"no physical volume {r!r}; the {where} "
                                 "are: " + ", ".join(sorted(regions)))
            attr_law[regions[r]] = i
    unbound = sorted(n for n, a in regions.items() if a not in attr_law)
    if unbound:
        raise InputError("material", f"physical volume {unbound[0]!r}",
                         "has no material: name it in the regions of a [[material]] entry")
    attrs = np.array([mesh.GetAttribute(e) for e in range(mesh.GetNE())])
    index = np.array([attr_law[a] for a in attrs], dtype=np.int64)
    return laws, index


def make_body(scene, mesh) -> ElasticBody:
    """The elastic body of a scene on ``mesh`` (its materials bound to the mesh's regions)."""
    laws, index = material_laws(scene, mesh)
    d = scene.discretisation
    return ElasticBody(mesh, d.order, laws[0] if index is None else laws, d.locking,
                       d.quadrature_order or None, material_index=index)


#: hanging-node passes near the summit of a gmsh body when rim_nc_levels = 0 (until the size is met)
GMSH_RIM_PASSES = 6


def _gmsh_mesh(scene) -> "mfem.Mesh":
    """Mesh of a gmsh body with the rim refinement and uniform refinements of the scene.

    The rim refinement of the sphere cap, with the gmsh model as the exact surface:
    hanging-node bisection of the elements meeting the ball of radius
    rim_refine_factor * a_H around the summit (the highest contact node) while they are
    larger than sqrt(2) * rim_element_size, i.e. to the size nearest rim_element_size
    on a log scale (at most rim_nc_levels passes, or GMSH_RIM_PASSES if 0), the new
    contact nodes projected onto the model's surface.  A .geo meshed at
    rim_element_size * 2^L there gets exactly L bisections, as the built-in cap does
    with rim_nc_levels = L (none for L = 0: curved faces make its edges a little
    longer than their nominal size, which a bare size test would bisect once more).
    """
    from .fem.gmsh_body import open_body

    g, d = scene.geometry, scene.discretisation
    # "contact" is the candidate contact surface, or the displaced top face of a block
    with open_body(g.file, dict(g.parameters), order=d.order, symmetry=g.symmetry == "half_y",
                   contact=True) as gb:
        mesh = gb.mesh
        if d.rim_element_size > 0 and scene.rim_radius:
            refinement.refine_near(mesh, gb.summit, d.rim_refine_factor * scene.rim_radius,
                                math.sqrt(2.0) * d.rim_element_size, nonconforming=True,
                                geometry=gb.geometry,
                                max_passes=d.rim_nc_levels or GMSH_RIM_PASSES)
        for _ in range(d.refine_uniform):
            mesh.UniformRefinement()
            if gb.geometry is not None:
                refinement.snap_to_geometry(mesh, gb.geometry)
        mesh.NodesUpdated()
    return mesh


def build_mesh(scene) -> "mfem.Mesh":
    g, d = scene.geometry, scene.discretisation
    half = g.symmetry == "half_y"
    if g.type == "gmsh":
        return _gmsh_mesh(scene)
    if g.type == "sphere_cap":
        params = dict(cylinder_radius=g.cylinder_radius, cylinder_height=g.cylinder_height,
                      cap_radius=g.cap_radius, cap_height=g.cap_height, element_size=d.element_size,
                      half=half, order=d.order)
        nc_levels = d.rim_nc_levels if d.rim_element_size > 0 else 0
        if d.rim_element_size > 0:
            params["contact_element_size"] = min(d.element_size, d.rim_element_size * 2 ** nc_levels)
        region = d.rim_refine_factor * scene.rim_radius if scene.rim_radius else None
        if region and region >= g.cylinder_radius:
            raise InputError(
                "loading.normal_load", scene.loading.normal_load,
                f"too large for this sample: the refined contact region, rim_refine_factor x "
                f"Hertz radius = {d.rim_refine_factor:g} x {scene.rim_radius:.3g} m = {region:.3g} m, "
                f"must be smaller than geometry.cylinder_radius = {g.cylinder_radius:g} m; lower "
                f"loading.normal_load or discretisation.rim_refine_factor (or raise material.E)")
        if region:
            params["contact_region_radius"] = region
        mesh = meshing.cached_mesh("sphere_cap", **params)
        if nc_levels and d.rim_following:
            # rim following: the static layer one level short; the adaptions add the last one
            refinement.refine_surface_layer(mesh, 2.0 * d.rim_element_size, nc_levels - 1, region,
                                         d.rim_depth_layers,
                                         bulk_levels=min(d.rim_bulk_levels, nc_levels - 1))
        elif nc_levels and d.rim_depth_layers > 0:
            # the same levels confined to a surface layer graded into the depth
            a = scene.hertz_radius
            band = (a * (1.0 - d.rim_band), a * (1.0 + d.rim_band)) if d.rim_band > 0 else None
            refinement.refine_surface_layer(mesh, d.rim_element_size, nc_levels, region,
                                         d.rim_depth_layers, band=band, bulk_levels=d.rim_bulk_levels)
        elif nc_levels:
            # nc_levels hanging-node bisections of every element meeting the ball of radius
            # rim_refine_factor * a_H around the summit: rim_element_size * 2^L -> rim_element_size;
            # with a rim band, the ball stops one level earlier and the band gets the last one
            band = d.rim_band > 0
            refinement.refine_near(mesh, (0.0, 0.0, 0.0), region, 1e-3 * d.rim_element_size,
                                nonconforming=True, max_passes=nc_levels - 1 if band else nc_levels)
            if band:
                refinement.refine_towards_circle(mesh, scene.hertz_radius, d.rim_element_size,
                                              d.rim_band * scene.hertz_radius, graded=False,
                                              max_passes=1)
    elif g.type == "box":
        n = [max(1, int(round(L / d.element_size))) for L in (g.lx, g.ly, g.lz)]
        mesh = meshing.box_mesh(g.lx, g.ly, g.lz, *n, order=d.order)
    elif g.type == "mesh_file":
        mesh = mfem.Mesh(str(Path(scene.base_dir or ".") / g.file), 1, 1)
    else:
        raise InputError("geometry.type", g.type, f"not supported for kind {scene.kind!r}")
    for _ in range(d.refine_uniform):
        mesh.UniformRefinement()
        if g.type == "sphere_cap":
            refinement.snap_to_geometry(mesh)
    return mesh


def linear_solver(scene, problem=None):
    """``solve(K, r)`` for Newton from the scene's linear solver choice (``solver.linear_solver``
    and its options): :func:`newton_linear_solve`."""
    kind = scene.solver.linear_solver
    opts = {}
    if kind == "krylov":
        opts = dict(rtol=scene.solver.krylov_rtol, maxiter=scene.solver.krylov_max_iterations)
    if kind == "condensed":
        opts = dict(precision=scene.solver.factor_precision,
                    refresh_iterations=scene.solver.factor_refresh_iterations)
    from .solvers.linalg import newton_linear_solve

    return newton_linear_solve(problem, kind, **opts)


def newton_options(scene) -> newton.NewtonOptions:
    s = scene.solver
    return newton.NewtonOptions(max_iterations=s.newton_max_iterations, rtol=s.newton_rtol,
                                atol=s.newton_atol, line_search=s.line_search,
                                watchdog=s.watchdog if scene.needs_contact else 0,
                                forcing=s.newton_forcing)


def build_contact_problem(scene, mesh=None) -> ContactProblem:
    """The contact problem of a scene: body, plane, friction law, only the unknowns it needs;
    on ``mesh`` when given (an adapted mesh), else on the scene's mesh."""
    if scene.discretisation.rim_following and scene.geometry.type != "sphere_cap":
        raise InputError("discretisation.rim_following", True,
                         f"only for geometry.type = 'sphere_cap' (given {scene.geometry.type!r}); "
                         "use the static refinement (rim_element_size, rim_nc_levels) or false")
    mesh = build_mesh(scene) if mesh is None else mesh
    body = make_body(scene, mesh)
    e = scene.effects
    law = FrictionLaw(e.friction) if scene.needs_friction else FrictionLaw.FRICTIONLESS
    top = float(np.max(body.X[:, 2]))
    plane = RigidPlane(z0=top, velocity=(scene.loading.shear_velocity, 0.0))
    return ContactProblem(body, plane, law, shear_strength=e.shear_strength,
                          friction_coefficient=e.friction_coefficient,
                          regularisation_time=e.regularisation_time if scene.needs_regularisation else None,
                          rho_N=scene.solver.rho_normal, rho_T=scene.solver.rho_tangential,
                          symmetry=scene.geometry.symmetry == "half_y")


def problem_at_checkpoint(scene, ck: dict, ck_path: Path) -> ContactProblem:
    """The contact problem of ``scene`` at the checkpoint ``ck`` (read from ``ck_path``, already
    checked against the scene): on the checkpoint's mesh when the run adapted it (rim following),
    with the checkpoint's contact states.  ``InputError`` if the unknowns differ (another mesh
    or code version).  The displacements, multipliers and the rho_T scale stay in ``ck``: they
    belong to the stepping state."""
    from .io import checkpoint as ckpt

    if ck.get("mesh") is not None:
        # an adapted mesh (rim following): the checkpoint's, with the exact geometry of the scene's
        mesh = ckpt.mesh_of(str(ck["mesh"]))
        meshing._attach(mesh, meshing.mesh_geometry(build_mesh(scene)))
        prob = build_contact_problem(scene, mesh)
    else:
        prob = build_contact_problem(scene)
    if int(ck["n_unknowns"]) != prob.size:
        raise InputError("--resume", str(ck_path),
                         f"the checkpoint has {ck['n_unknowns']} unknowns, this scene builds "
                         f"{prob.size} (a different mesh or code version); start afresh")
    prob.state = ckpt.contact_state(ck)
    return prob


def _say_if_compiling(progress: bool) -> None:
    """Tell the user why the first run after an install waits before its first step."""
    from .warmup import cache_is_warm

    if progress and not cache_is_warm():
        print("compiling the numba kernels (once after an install, about 25 s; "
              "`make install` or `python -m mfemcontact.warmup` does it ahead) ...",
              file=sys.stderr, flush=True)


def run_contact(scene, out_dir: Path, resume: bool = False, progress: bool = True,
                on_step=None) -> Result:
    """Normal loading to P (force control), then shear at V until gross sliding and beyond.

    Both phases advance through one :class:`Stepper`.  Checkpoints
    (:mod:`mfemcontact.io.checkpoint`): with ``output.checkpoint`` every committed
    step writes its history row, then ``out/checkpoint.npz``.  ``resume=True`` continues
    from that file when it exists (``InputError`` if it belongs to another scene): the
    history is cut back to the checkpoint's rows and continued, and the rest of the run is
    the same as without the interruption (same steps, same numbers).  Without a checkpoint
    the run starts afresh.  The checkpoint is kept when the run ends, so resuming a
    finished run only rewrites run.json.
    """
    from .io import checkpoint as ckpt
    from .io.output import truncate_history

    t_start = time.perf_counter()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    ck_path = out_dir / ckpt.FILENAME
    ckpt.remove_stale(out_dir)
    ck = None
    if resume and ck_path.exists():
        ck = ckpt.read(ck_path)
        ckpt.check_scene(ck, scene, ck_path)
    elif ck_path.exists():
        ck_path.unlink()  # a fresh run: an old checkpoint must not be resumed onto its history
    _say_if_compiling(progress)
    prob = build_contact_problem(scene) if ck is None else problem_at_checkpoint(scene, ck, ck_path)
    opts = newton_options(scene)
    L = scene.loading
    size = memory_check(scene, prob)  # refuses, with its estimate, a run that will not fit
    if progress:
        print(f"mesh: {size['n_unknowns']} unknowns, {size['n_contact_nodes']} contact nodes, smallest "
              f"contact element {size['rim_element_um']:.0f} um; estimated peak memory "
              f"{size['estimated_peak_MB'] / 1024:.1f} GB of {size['available_MB'] / 1024:.1f} GB available",
              file=sys.stderr, flush=True)
    info = dict(estimated_peak_MB=size["estimated_peak_MB"], rim_element_um=size["rim_element_um"],
                n_true_dofs=prob.body.n_true, n_displacement_unknowns=prob.n_u, n_contact_nodes=prob.n_c,
                n_unknowns=prob.size, blocks=dict(zip(prob.block_names, np.diff(prob.block_offsets).tolist())),
                n_elements=prob.body.mesh.GetNE(), rho_N=prob.rho_N, rho_T=prob.rho_T)
    solve = linear_solver(scene, prob)
    result = Result(info=info, problem=prob)
    normal = NormalLoading(scene)
    shear = Shear(scene) if L.shear_distance > 0 and scene.needs_friction else None
    if ck is None:
        state = RunState(x=prob.initial_guess(), ctl=normal.controller())
        rec = ContactRecorder(scene, prob, out_dir, t_start, result, on_step)
    else:
        n_rows = int(ck["n_rows"])
        try:
            truncate_history(out_dir / "history.csv", n_rows)
        except (OSError, ValueError) as exc:
            raise InputError("--resume", str(out_dir / "history.csv"),
                             f"cannot continue the history of the checkpoint: {exc}") from None
        result.history = history_rows(out_dir / "history.csv")
        rec = ContactRecorder(scene, prob, out_dir, t_start, result, on_step, append=True)
        rec.restore(ck)
        state = RunState(x=np.array(ck["x"], dtype=float), ctl=ckpt.controller(ck), phase=str(ck["phase"]),
                         s=float(ck["s"]), t=float(ck["t"]), stopped=bool(ck["stopped"]),
                         d_gross=None if ck["d_gross"] is None else float(ck["d_gross"]),
                         # (absent from checkpoints written before they were kept)
                         releasing=bool(ck.get("releasing") or False),
                         stick_zone=None if ck.get("stick_zone") is None else np.asarray(ck["stick_zone"], bool),
                         rho_T_scale=float(ck.get("rho_T_scale") or 1.0),
                         lagged_area=bool(ck.get("lagged_area") or False))
        info["resumed_at_step"] = n_rows
    write_run_json(out_dir, scene.to_dict(), {**info, "status": "running"})
    adaptivity = None
    if scene.discretisation.rim_following:
        adaptivity = RimFollowing(scene, lambda mesh: build_contact_problem(scene, mesh),
                                  lambda p: linear_solver(scene, p))
        if ck is not None:
            adaptivity.adaptions = int(ck.get("adaptions") or 0)
    stepper = Stepper(scene, prob, solve, opts, rec, state, ck_path, adaptivity)
    # the stepper owns the problem and its solver from here: an adaption replaces both, and
    # these names must not keep the first mesh's problem (matrices, maps, factors) alive
    del prob, solve
    try:
        if state.phase == "normal":
            stepper.run(normal, progress)
            if shear is not None:
                state.phase, state.ctl = "shear", shear.controller()
        if shear is not None:
            stepper.run(shear, progress)
            info["d_gross_sliding"] = state.d_gross
    except SteppingError as exc:
        result.status = f"failed: {exc}"
        failed = stepper.write_failure(out_dir / ckpt.FAILED_STEP)
        if failed is not None:
            info["failed_step"] = failed.name
    finally:
        rec.close()
    if result.status == "ok":  # a failure of an earlier attempt of this run, resumed past it
        (out_dir / ckpt.FAILED_STEP).unlink(missing_ok=True)
    result.static_u = rec.static_u
    if result.history:
        from .io.summary import static_point
        k = static_point(result.history, scene.loading.static_stick_fraction)
        if k is not None:
            info["static_point"] = {key: result.history[k][key] for key in
                                    ("d", "Q", "A", "l_par", "l_perp", "lift", "lay", "dil", "comp",
                                     "total", "global_lift")}
    if stepper.ck_count:
        info.update(checkpoints=stepper.ck_count, checkpoint_time=stepper.ck_time)
    if stepper.floor_steps:  # (since the start or the resume)
        info["floor_steps"] = stepper.floor_steps
    if adaptivity is not None:
        p = stepper.prob
        its = adaptivity.adapted_step_its
        info.update(adapted_step_its=dict(count=len(its), mean=float(np.mean(its)) if its else None,
                                           max=max(its) if its else None,
                                           histogram={str(k): its.count(k) for k in sorted(set(its))}))
        info.update(adaptions=adaptivity.adaptions, final_unknowns=p.size, final_contact_nodes=p.n_c,
                    final_elements=p.body.mesh.GetNE(),
                    peak_unknowns=max(adaptivity.peak_unknowns, info["n_unknowns"], p.size))
    result.problem = stepper.prob
    info.update(wall_time=time.perf_counter() - rec.t_start, n_steps=len(result.history),
                status=result.status)
    write_run_json(out_dir, scene.to_dict(), info)
    return result


def run_block(scene, out_dir: Path, resume: bool = False, progress: bool = True) -> Result:
    """A body with its bottom clamped and its top face displaced to ``loading.top_displacement``."""
    t_start = time.perf_counter()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    _say_if_compiling(progress)
    mesh = build_mesh(scene)
    body = make_body(scene, mesh)
    bottom = body.essential_true_dofs([meshing.BOTTOM])
    top = [body.essential_true_dofs([meshing.CONTACT], component=c) for c in range(3)]
    fixed = np.unique(np.concatenate([bottom] + top))
    target = np.asarray(scene.loading.top_displacement, dtype=float)
    solve = linear_solver(scene)
    opts = newton_options(scene)
    info = dict(n_true_dofs=body.n_true, n_elements=mesh.GetNE(), n_unknowns=body.n_true - fixed.size,
                blocks={"u": body.n_true - fixed.size})
    write_run_json(out_dir, scene.to_dict(), {**info, "status": "running"})
    writer = HistoryWriter(out_dir, columns=["t", "load_fraction", "ux", "uy", "uz", "Fx", "Fy", "Fz",
                                             "energy", "newton_its", "wall_time"])
    result = Result(info=info)
    ut = np.zeros(body.n_true)
    ctl = step_controller(scene, 1.0 / scene.loading.load_steps, 1e-6, 1.0)
    s = 0.0
    try:
        while s < 1.0 - 1e-12:
            h = min(ctl.h, 1.0 - s)
            g = np.zeros(body.n_true)
            for c in range(3):
                g[top[c]] = (s + h) * target[c]
            prob = StaticProblem(body, fixed, g)
            x0 = prob.predictor(ut, solve)
            res = newton.solve(prob, x0, solve, opts)
            if not res.converged:
                ctl.rejected(f"block load fraction {s + h:.4g}", res.reason)
                continue
            s += h
            ut = prob.full(res.x)
            _, r, _ = body.internal(ut, tangent=False)
            F = [float(r[top[c]].sum()) for c in range(3)]
            row = dict(t=s, load_fraction=s, ux=s * target[0], uy=s * target[1], uz=s * target[2],
                       Fx=F[0], Fy=F[1], Fz=F[2], energy=body.hyper.energy(body.prolong(ut)),
                       newton_its=res.iterations, wall_time=time.perf_counter() - t_start)
            writer.write(row)
            result.history.append(row)
            ctl.accepted(res.iterations)
    except SteppingError as exc:
        result.status = f"failed: {exc}"
    finally:
        writer.close()
    result.problem = body
    result.info["u_final"] = ut
    info.update(wall_time=time.perf_counter() - t_start, status=result.status, n_steps=len(result.history))
    write_run_json(out_dir, scene.to_dict(), {k: v for k, v in info.items() if k != "u_final"})
    return result


def run_scene(scene, out_dir, resume: bool = False, progress: bool = True) -> int:
    """CLI entry: run and return an exit code (0 ok, 1 failed run)."""
    out_dir = Path(out_dir)
    if scene.kind == "contact":
        res = run_contact(scene, out_dir, resume=resume, progress=progress)
    elif scene.kind == "block":
        res = run_block(scene, out_dir, resume=resume, progress=progress)
    elif scene.kind == "halfspace":
        from .problems.halfspace import run as run_halfspace
        res = run_halfspace(scene, out_dir)
    else:  # pragma: no cover - validated by the scene
        raise InputError("scene.kind", scene.kind, "contact | halfspace | block")
    status = getattr(res, "status", "ok")
    print(f"{scene.name}: {status}; outputs in {out_dir}")
    return 0 if status == "ok" else 1
