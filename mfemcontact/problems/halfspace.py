"""Half-space under a uniform tangential traction on a disc (theory.md section 7).

A nearly incompressible body occupying z <= 0, truncated to the cylinder of
radius ``radius_factor`` r and height ``height_factor`` r (half model y >= 0),
carries a uniform tangential traction q_x over the disc rho <= r of its
surface z = 0 (boundary attribute 3).  Boundary conditions:

- attribute 5 (lateral + bottom truncation boundary): u = the linear-elastic
  Cerruti point-force displacement of the total force Q = q_x pi r^2 (theory.md section 7:
  also for the hyperelastic models; at 20 r it is about 1 % of the disc
  displacement), scaled with q_x at every load level;
- attribute 2 (symmetry plane y = 0): u_y = 0;
- attributes 3 (disc) and 4 (rest of the top): traction q_x on 3, free on 4.

q_x/mu is ramped through ``scene.loading.traction_ratios`` with
``load_steps`` initial increments per level, grown after easy steps and cut
back on Newton failure.  At every level the normal surface displacement u_z
of the top-surface nodes is recorded, in particular along the symmetry line
y = 0, normalised as uz_bar = u_z mu / (q_x r) (u_z > 0 out of the body,
towards where a plate would be).

The load (``scene.loading.traction_load``, see :mod:`mfemcontact.problems.traction`):
"follower" = q_x per current area, along the current surface (the analogue
of a friction traction sigma on the current contact area); "dead" = q_x per
reference area along e_x.  Linear elasticity (small strain) always uses the
dead load: there is no current configuration.

Mesh from the scene (``meshing.halfspace_cylinder_mesh``):
``discretisation.rim_element_size`` = element size on the loaded disc
(0: r/8), ``discretisation.element_size`` = largest (far-field) element
size, ``discretisation.refine_uniform`` = n divides every size by 2^n (the
builder's ``refinement``; the geometry stays exact).  With
``discretisation.rim_nc_levels`` = L > 0 the disc is meshed at
rim_element_size 2^L and then refined with hanging nodes towards the disc
edge, where the traction jumps, to rim_element_size within
(``rim_refine_factor`` - 1) r of the edge (:func:`refinement.refine_towards_circle`, graded).

Accuracy (linear, nu = 0.49, README): the surface u_z is a (1 - 2 nu) = 0.02
effect, about 1/50 of |u|, so 2 % of u_z needs the whole displacement to
about 4e-4 of |u| pointwise out to a few r.  The study's discretisation is
p = 3 (no locking treatment needed at nu = 0.49) on the mesh r/2 on the disc,
growth 1.25, 5 r far, refined towards the edge to r/4 within r/2 of it
(rim_element_size = r/4, rim_nc_levels = 1, rim_refine_factor = 1.5); p = 1
F-bar and p = 2 stay at 5-50 % on affordable meshes.

API: ``run(scene, out_dir=None, ...) -> HalfspaceResult``.
"""

from __future__ import annotations

import csv
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..physics import analytic
from ..solvers import newton
from ..fem.body import ElasticBody, StaticProblem
from ..solvers.linalg import newton_linear_solve
from ..physics.materials import MaterialLaw
from ..fem.meshing import halfspace_cylinder_mesh
from ..fem.refinement import refine_towards_circle
from .traction import SurfaceTraction

ATTR_SYMMETRY, ATTR_DISC, ATTR_TOP, ATTR_TRUNCATION = 2, 3, 4, 5


# --------------------------------------------------------------------------- results
@dataclass
class LevelResult:
    """Converged state at one traction level q_x/mu (all lengths in m unless ``_over_r``)."""

    q_over_mu: float
    q: float                      # traction magnitude, Pa
    X: np.ndarray                 # (n, 3) reference coordinates of the top-surface nodes
    u: np.ndarray                 # (n, 3) their displacement
    profile: np.ndarray           # indices into X of the nodes on y = 0, sorted by X
    loaded_area_ratio: float      # current / reference area of the loaded disc (half model)
    steps: int                    # load increments used to reach this level from the previous one
    newton_iterations: int

    @property
    def uz_bar(self) -> np.ndarray:
        """u_z mu / (q_x r) at every top-surface node (set by ``HalfspaceResult``)."""
        return self.u[:, 2] / self._scale

    _scale: float = field(default=1.0, repr=False)

    def profile_table(self, r: float) -> dict[str, np.ndarray]:
        """Profile along y = 0: x_over_r (reference), x_current_over_r, uz_bar, ux_bar."""
        i = self.profile
        return {"x_over_r": self.X[i, 0] / r,
                "x_current_over_r": (self.X[i, 0] + self.u[i, 0]) / r,
                "uz_bar": self.u[i, 2] / self._scale,
                "ux_bar": self.u[i, 0] / self._scale}


@dataclass
class HalfspaceResult:
    """Outcome of :func:`run`: one ``LevelResult`` per reached traction level."""

    name: str
    model: str
    load: str                     # "follower" | "dead" (what was actually applied)
    r: float
    mu: float
    nu: float
    levels: list = field(default_factory=list)
    history: list = field(default_factory=list)   # one dict per attempted increment
    completed: bool = False
    reason: str = ""
    n_elements: int = 0
    n_dofs: int = 0
    wall_time: float = 0.0
    mesh_time: float = 0.0
    order: int = 1
    nc_levels: int = 0            # rim_nc_levels (edge refinement with hanging nodes)

    def level(self, q_over_mu: float) -> LevelResult:
        for lv in self.levels:
            if math.isclose(lv.q_over_mu, q_over_mu, rel_tol=1e-9):
                return lv
        raise KeyError(f"level q/mu = {q_over_mu} not reached (have "
                       f"{[lv.q_over_mu for lv in self.levels]})")

    def profile_rows(self):
        """Rows (model, q_over_mu, x_over_r, uz_bar, x_current_over_r, ux_bar) of all levels."""
        for lv in self.levels:
            t = lv.profile_table(self.r)
            for k in range(t["x_over_r"].size):
                yield (self.model, lv.q_over_mu, t["x_over_r"][k], t["uz_bar"][k],
                       t["x_current_over_r"][k], t["ux_bar"][k])

    def summary(self) -> dict:
        out = {"name": self.name, "model": self.model, "load": self.load, "r": self.r,
               "mu": self.mu, "nu": self.nu, "completed": self.completed, "reason": self.reason,
               "n_elements": self.n_elements, "n_dofs": self.n_dofs, "order": self.order,
               "nc_levels": self.nc_levels,
               "wall_time_s": round(self.wall_time, 2), "levels": []}
        for lv in self.levels:
            uz = lv.uz_bar
            out["levels"].append({
                "q_over_mu": lv.q_over_mu, "uz_bar_min": float(uz.min()),
                "uz_bar_max": float(uz.max()), "x_at_min_over_r": float(lv.X[np.argmin(uz), 0] / self.r),
                "x_at_max_over_r": float(lv.X[np.argmax(uz), 0] / self.r),
                "loaded_area_ratio": lv.loaded_area_ratio, "steps": lv.steps,
                "newton_iterations": lv.newton_iterations})
        return out


# --------------------------------------------------------------------------- building blocks
def material_law(material) -> MaterialLaw:
    """MaterialLaw of a scene's ``[material]`` section."""
    if material.model == "neo-hookean":
        return MaterialLaw.neo_hookean(material.mu, material.kappa)
    if material.model == "mooney-rivlin":
        return MaterialLaw.mooney_rivlin(material.mu, material.kappa, material.mu2_fraction)
    if material.model == "linear":
        return MaterialLaw.linear(material.mu, material.kappa)
    raise ValueError(f"material.model = {material.model!r}")


def mesh_parameters(scene) -> dict:
    """Keyword arguments of ``halfspace_cylinder_mesh`` for a half-space scene.

    The disc is meshed at rim_element_size * 2^rim_nc_levels (r/8 if rim_element_size = 0).
    """
    g, d = scene.geometry, scene.discretisation
    r = g.load_radius
    h_disc = d.rim_element_size * 2 ** d.rim_nc_levels if d.rim_element_size > 0 else r / 8.0
    return dict(load_radius=r, radius_factor=g.radius_factor, height_factor=g.height_factor,
                element_size_at_load=h_disc,
                element_size_far=d.element_size, refinement=float(2 ** d.refine_uniform),
                half=g.symmetry == "half_y", order=d.order)


def build_mesh(scene, growth: float = 1.25):
    """The scene's graded mesh; with ``rim_nc_levels`` > 0 refined towards the disc edge.

    Edge refinement (:func:`refinement.refine_towards_circle`, graded): to ``rim_element_size`` (divided by
    2^refine_uniform) within (``rim_refine_factor`` - 1) r of the edge circle.
    """
    mesh = halfspace_cylinder_mesh(growth=growth, **mesh_parameters(scene))
    d = scene.discretisation
    if d.rim_nc_levels > 0 and d.rim_element_size > 0:
        r = scene.geometry.load_radius
        refine_towards_circle(mesh, r, d.rim_element_size / 2 ** d.refine_uniform,
                              (d.rim_refine_factor - 1.0) * r, graded=True)
    return mesh


def boundary_displacement(X: np.ndarray, q: float, r: float, G: float, nu: float,
                          data: str = "point") -> np.ndarray:
    """Truncation-boundary displacement (n, 3) at points X (n, 3) for traction q (Pa).

    ``data = "point"``: Cerruti point force Q = q pi r^2 at the origin (theory.md section 7);
    ``"disc"``: the uniform disc load by quadrature (differs by O((r/R)^2)).
    """
    if data == "point":
        return analytic.cerruti_displacement(X[:, 0], X[:, 1], X[:, 2], q * math.pi * r * r, G, nu)
    if data == "disc":
        return analytic.cerruti_disc_displacement(X[:, 0], X[:, 1], X[:, 2], q, r, G, nu)
    raise ValueError(f"boundary data {data!r}: allowed 'point' or 'disc'")


class TractionSystem(StaticProblem):
    """Newton system: hyperelastic body + surface traction q, Dirichlet data q * g_unit.

    Unknowns: the free true dofs.  No ``energy`` (a follower load has no
    potential): the Newton line search works on the residual norm.
    """

    energy = None  # not a potential (see DeadTractionSystem)

    def __init__(self, body: ElasticBody, fixed: np.ndarray, g_unit: np.ndarray,
                 traction: SurfaceTraction, q: float = 0.0):
        super().__init__(body, fixed, np.zeros(body.n_true))
        self.traction = traction
        self.g_unit = np.asarray(g_unit, dtype=float)
        self.set_load(q)

    def set_load(self, q: float):
        self.q = float(q)
        self.g = self.q * self.g_unit
        self.scale = abs(self.q) * float(np.linalg.norm(self.traction.dead_force_unit()))

    def _forces(self, ut):
        _, r, _ = self.body.internal(ut, tangent=False)
        return r - self.traction.force(ut, self.q)

    def _forces_and_tangent(self, ut):
        _, r, K = self.body.internal(ut)
        f, Kl = self.traction.force_and_stiffness(ut, self.q)
        return r - f, (K - Kl).tocsr() if Kl.nnz else K


class DeadTractionSystem(TractionSystem):
    """Dead load: conservative, potential = stored energy - q f_unit . u (energy line search)."""

    def energy(self, x) -> float:
        ut = self.full(x)
        return self.body.hyper.energy(self.body.prolong(ut)) - self.q * float(
            self.traction.dead_force_unit() @ ut)


# --------------------------------------------------------------------------- run
def run(scene, out_dir=None, *, mesh=None, boundary_data: str = "point", verbose: bool = False,
        direction: str = "tangent", growth: float = 1.25) -> HalfspaceResult:
    """Solve the half-space scene (``scene.kind == "halfspace"``) through all traction levels.

    ``mesh``: use this mesh instead of building one from the scene; ``boundary_data``:
    "point" (theory.md section 7) or "disc" truncation data; ``direction``: follower direction
    ("tangent" along the current surface, or "fixed" e_x); ``growth``: mesh grading.
    Writes ``profile.csv``, ``surface.csv``, ``history.csv``, ``summary.json`` to
    ``out_dir`` when given.
    """
    if scene.kind != "halfspace":
        raise ValueError(f"scene.kind = {scene.kind!r}, expected 'halfspace'")
    t0 = time.perf_counter()
    mat, disc, load, sol = scene.material, scene.discretisation, scene.loading, scene.solver
    r, G, nu = scene.geometry.load_radius, mat.mu, mat.nu
    law = material_law(mat)
    kind = "dead" if law.is_linear else load.traction_load
    if mesh is None:
        mesh = build_mesh(scene, growth)
    t_mesh = time.perf_counter() - t0
    body = ElasticBody(mesh, disc.order, law, disc.locking,
                       disc.quadrature_order if disc.quadrature_order > 0 else None)
    traction = SurfaceTraction(body, ATTR_DISC, (1.0, 0.0, 0.0), kind, direction)

    X = body.true_coordinates().reshape(-1, 3)
    trunc = body.essential_true_dofs([ATTR_TRUNCATION])
    sym = body.essential_true_dofs([ATTR_SYMMETRY], component=1)
    g_unit = np.zeros(body.n_true)
    nodes = np.unique(trunc // 3)
    g_unit.reshape(-1, 3)[nodes] = boundary_displacement(X[nodes], 1.0, r, G, nu, boundary_data)
    g_unit[sym] = 0.0
    cls = DeadTractionSystem if kind == "dead" else TractionSystem
    system = cls(body, np.concatenate([trunc, sym]), g_unit, traction)
    opts = newton.NewtonOptions(max_iterations=sol.newton_max_iterations, rtol=sol.newton_rtol,
                                atol=sol.newton_atol, line_search=sol.line_search)

    # top-surface nodes (vdof level, so that hanging nodes are included)
    Xv = body.X
    top = np.flatnonzero(np.abs(Xv[:, 2]) <= 1e-9 * r)
    on_line = np.abs(Xv[top, 1]) <= 1e-9 * r
    profile = np.flatnonzero(on_line)[np.argsort(Xv[top[on_line], 0], kind="stable")]
    A0 = traction.reference_area()

    result = HalfspaceResult(name=scene.name, model=mat.model, load=kind, r=r, mu=G, nu=nu,
                             n_elements=mesh.GetNE(), n_dofs=body.n_true, mesh_time=t_mesh,
                             order=disc.order, nc_levels=disc.rim_nc_levels)
    solve = newton_linear_solve(system, sol.linear_solver)  # the kept factorisation by default
    ut = np.zeros(body.n_true)
    lam = 0.0  # current q/mu
    prev_level = 0.0
    cutbacks = 0
    for target in load.traction_ratios:
        n_steps = 1 if law.is_linear else load.load_steps
        h = (target - prev_level) / n_steps
        steps = iters = 0
        while lam < target * (1.0 - 1e-12):
            lam_new = min(target, lam + h)
            if target - lam_new < 1e-6 * h:
                lam_new = target
            ts = time.perf_counter()
            system.set_load(lam_new * G)
            try:
                x0 = system.predictor(ut)
            except Exception:  # pragma: no cover - singular tangent
                x0 = ut[system.free]
            res = newton.solve(system, x0, solve, opts, verbose=verbose)
            entry = {"q_over_mu": lam_new, "increment": lam_new - lam, "converged": res.converged,
                     "iterations": res.iterations, "residual": res.residual_norms[-1],
                     "wall_time": round(time.perf_counter() - ts, 3), "reason": res.reason}
            result.history.append(entry)
            if verbose:
                print(f"  q/mu {lam_new:.4f} (+{lam_new - lam:.4f}): "
                      f"{'ok' if res.converged else 'FAILED'} in {res.iterations} it, "
                      f"{entry['wall_time']:.1f} s {res.reason}")
            if res.converged:
                ut = system.full(res.x)
                lam = lam_new
                steps += 1
                iters += res.iterations
                cutbacks = 0
                if res.iterations <= sol.easy_iterations:
                    h *= sol.step_growth
            else:
                cutbacks += 1
                h *= sol.step_cut
                if cutbacks > sol.max_cutbacks:
                    result.reason = (f"gave up at q/mu = {lam:.4g} after {cutbacks - 1} cut-backs: "
                                     f"{res.reason}")
                    break
        if lam < target * (1.0 - 1e-12):
            break
        u = body.prolong(ut).reshape(-1, 3)
        lv = LevelResult(q_over_mu=float(target), q=float(target * G), X=Xv[top].copy(),
                         u=u[top].copy(), profile=profile,
                         loaded_area_ratio=traction.current_area(ut) / A0, steps=steps,
                         newton_iterations=iters, _scale=target * G * r / G)
        result.levels.append(lv)
        prev_level = target
    else:
        result.completed = True
    result.wall_time = time.perf_counter() - t0
    if out_dir is not None:
        write(result, out_dir)
    return result


# --------------------------------------------------------------------------- output
def write(result: HalfspaceResult, out_dir) -> Path:
    """profile.csv, surface.csv, history.csv and summary.json of a result."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    r = result.r
    with open(out / "profile.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["model", "q_over_mu", "x_over_r", "uz_bar", "x_current_over_r", "ux_bar"])
        for row in result.profile_rows():
            w.writerow([row[0], f"{row[1]:.6g}"] + [f"{v:.8g}" for v in row[2:]])
    with open(out / "surface.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["q_over_mu", "X_over_r", "Y_over_r", "x_over_r", "y_over_r",
                    "ux_bar", "uy_bar", "uz_bar"])
        for lv in result.levels:
            s = lv._scale
            for Xn, un in zip(lv.X, lv.u):
                w.writerow([f"{lv.q_over_mu:.6g}", f"{Xn[0] / r:.8g}", f"{Xn[1] / r:.8g}",
                            f"{(Xn[0] + un[0]) / r:.8g}", f"{(Xn[1] + un[1]) / r:.8g}",
                            f"{un[0] / s:.8g}", f"{un[1] / s:.8g}", f"{un[2] / s:.8g}"])
    with open(out / "history.csv", "w", newline="") as fh:
        keys = ["q_over_mu", "increment", "converged", "iterations", "residual", "wall_time",
                "reason"]
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        for e in result.history:
            w.writerow(e)
    (out / "summary.json").write_text(json.dumps(result.summary(), indent=1))
    return out
