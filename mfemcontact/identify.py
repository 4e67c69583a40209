"""Parameter identification (theory.md section 8).

``identify_mu(scene, load, area)``
    the shear modulus mu for which the model's contact area under the pure
    normal load P = ``load`` equals the measured ``area`` A_0. nu is held fixed
    (E = 2 mu (1 + nu), kappa = E / (3 (1 - 2 nu)) follow); the material model is
    the scene's (neo-Hookean for ``scenes/identify_mu.toml``).
``identify_sigma(table, model=None)``
    the contact shear strength sigma as the slope of the best linear fit of the
    static friction Q_s against the concurrent area A_s (a CSV with columns
    ``As, Qs``, e.g. ``results/summary.csv``).

How identify_mu works
---------------------
Every evaluation is one run of :func:`mfemcontact.runner.run_contact` on a copy
of the scene with ``loading.normal_load = load``, ``loading.shear_distance = 0``
and the material's mu changed (nu kept). A(mu) decreases monotonically, about
as mu^(-2/3) (Hertz), so the equation ln A(mu) = ln A_0 is solved for ln mu by a
safeguarded secant: the first step uses the Hertz exponent -2/3, later steps
the secant of the last two evaluations, and once the root is bracketed a step
that leaves the bracket (or stalls) is replaced by bisection. The start is the
Hertz estimate of mu from A_0 (``mu0`` overrides it). Converged when
|A/A_0 - 1| <= ``rtol`` (default 1e-4).

The mesh is built once and used for every evaluation: the refined rim region
(``discretisation.rim_refine_factor`` a_H) is sized with the scene's own mu
(``mesh_mu`` overrides it), i.e. it is the mesh ``mfemcontact run`` would use
for that scene. Re-sizing it with each trial mu would make A(mu) jump from
one mesh to the next. The mesh goes to a work directory as an MFEM mesh file
and the evaluations read it back (``geometry.type = "mesh_file"``), which gives
bit-identical results to the generated mesh.

Which area is matched (``area_measure``)
----------------------------------------
- ``"pressure"`` (default): A_p = pi (5/2) <r^2>_f, where <r^2>_f =
  sum f_i r_i^2 / sum f_i is the second moment of the nodal contact forces
  f_i = A^i |lambda_N^i| about the centre of the contact, with r_i measured in
  the deformed configuration. For a Hertzian (elliptical) pressure
  p0 sqrt(1 - r^2/a^2), <r^2> = (2/5) a^2, so A_p = pi a^2 exactly; finite
  strain changes the pressure shape only slightly at a/R <= 0.2. A_p varies
  continuously with mu and does not depend on the augmentation parameters.
- ``"nodal"``: the theory.md section 6 area A (the sum of the tributary areas of the
  nodes in contact, the ``A`` of ``history.csv``). It changes only when a node
  enters contact and is almost constant in between, so on any practical mesh
  A(mu) is a staircase: a whole range of mu gives the same A and an area that
  falls into a step is met by no mu. With it the identification stops at the
  step (``converged = False``) unless the target lies on a plateau value.

Measured on the theory.md section 1 cap at P = 0.27 N, mu = 0.6 MPa (element size
3 mm; rim element size 0.4 / 0.2 / 0.1 mm): A_p = 3.10 / 2.79 / 2.77 mm^2,
nodal A = 3.37 / 3.24 / 2.93 mm^2, Hertz (nu = 0.49) 2.73 mm^2. On the coarse
mesh the nodal A changes by less than 0.1 % between mu = 0.55 and 1.2 MPa.

identify_sigma: through the origin or not
-----------------------------------------
Tresca friction at gross sliding gives Q_s = sigma A_s, a line through the
origin. theory.md section 8 asks for "the slope of the best linear fit", so ``sigma`` is
the slope of the free least-squares fit Q_s = sigma A_s + c; the intercept c,
the slope through the origin and both R^2 (about the mean, so they are
comparable) are reported as well: a large intercept says the data are not
Tresca-like (or mix experiments that should not be fitted together).
"""

from __future__ import annotations

import csv
import math
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from .errors import InputError

__all__ = [
    "AREA_MEASURES", "HERTZ_EXPONENT", "IdentificationError", "Evaluation", "IdentifyResult",
    "SigmaFit", "identify_mu", "identify_sigma", "fit_sigma", "read_sigma_table",
    "normal_load_scene", "scene_with_mu", "hertz_mu_estimate", "pressure_moment_area",
]

AREA_MEASURES = ("pressure", "nodal")
#: d ln A / d ln mu of a Hertz contact at fixed load
HERTZ_EXPONENT = -2.0 / 3.0
#: largest change of ln mu in one step before the root is bracketed (a factor 4 in mu)
_MAX_LOG_STEP = math.log(4.0)
#: the search stays within this factor of the start
_MAX_RANGE = 1.0e3
#: a bracket narrower than this in ln mu with no mu meeting the tolerance: A(mu) jumps
_JUMP_WIDTH = 1e-6


class IdentificationError(RuntimeError):
    """A model evaluation failed (the contact run did not converge, no contact, ...)."""


# --------------------------------------------------------------------------- scenes


def normal_load_scene(scene, load: float):
    """The scene under the pure normal load P = ``load``: no shear, no snapshots."""
    return scene.with_overrides({"loading.normal_load": float(load),
                                 "loading.shear_distance": 0.0,
                                 "output.snapshots_d": None})


def scene_with_mu(scene, mu: float):
    """The scene with the shear modulus ``mu`` and the same Poisson's ratio.

    E = 2 mu (1 + nu) and kappa = E / (3 (1 - 2 nu)) follow; the Mooney-Rivlin split
    ``mu2_fraction`` is kept.
    """
    nu = scene.material.nu
    return scene.with_overrides({"material.E": None, "material.kappa": None,
                                 "material.mu": float(mu), "material.nu": nu})


def hertz_mu_estimate(scene, load: float, area: float) -> float | None:
    """mu for which the Hertz area pi a_H^2 at ``load`` equals ``area`` (sphere caps; else None).

    Uses :func:`mfemcontact.physics.analytic.hertz_contact_radius` with the scene's nu and R.
    """
    from .physics.analytic import hertz_contact_radius

    if scene.geometry.type != "sphere_cap":
        return None
    m = scene.material
    a_ref = float(hertz_contact_radius(load, scene.geometry.cap_radius, m.E, m.nu))
    a = math.sqrt(area / math.pi)
    return m.mu * (a_ref / a) ** 3  # a_H ~ mu^(-1/3) at fixed nu


def pressure_moment_area(prob, ev, symmetric: bool) -> float:
    """A_p = pi (5/2) sum f r^2 / sum f over the nodes in contact (see the module docstring).

    ``prob``, ``ev``: the contact problem and its evaluation (``on_step`` of the runner).
    ``symmetric``: half model with the symmetry plane y = 0 (the centre lies on it).
    """
    s = prob.surface
    coords = prob.body.X + prob.body.prolong(ev["u_true"]).reshape(-1, 3)
    xc = coords[s.nodes]
    f = np.where(ev["active"], ev["areas"] * np.maximum(-ev["lam_N"], 0.0), 0.0)
    total = float(f.sum())
    if not total > 0:
        return 0.0
    cx = float(np.dot(f, xc[:, 0]) / total)
    cy = 0.0 if symmetric else float(np.dot(f, xc[:, 1]) / total)
    r2 = (xc[:, 0] - cx) ** 2 + (xc[:, 1] - cy) ** 2
    return math.pi * 2.5 * float(np.dot(f, r2)) / total


# --------------------------------------------------------------------------- results


@dataclass
class Evaluation:
    """One model evaluation of identify_mu."""

    mu: float           # [Pa]
    area: float         # the matched area (area_measure) [m^2]
    area_nodal: float   # theory.md section 6 nodal area A [m^2]
    area_pressure: float  # pressure-moment area A_p [m^2]
    n_contact: int
    wall_time: float    # [s]


@dataclass
class IdentifyResult:
    """What identify_mu returns (SI units)."""

    mu: float                   # identified shear modulus [Pa]
    E: float                    # 2 mu (1 + nu) [Pa]
    nu: float                   # held fixed [-]
    kappa: float                # E / (3 (1 - 2 nu)) [Pa]
    area: float                 # model area at mu, by area_measure [m^2]
    target_area: float          # the measured A_0 [m^2]
    load: float                 # P [N]
    evaluations: int            # number of model runs
    history: list               # [(mu, A)] in evaluation order [Pa, m^2]
    converged: bool             # |area / target_area - 1| <= rtol
    rtol: float
    area_measure: str
    model: str
    mu0: float                  # start [Pa]
    mesh_mu: float              # mu the refined region was sized with [Pa]
    refined_radius: float | None  # radius of the refined rim region [m] (None: no refinement)
    area_nodal: float           # theory.md section 6 nodal area at mu [m^2]
    message: str = ""
    warnings: list = field(default_factory=list)
    runs: list = field(default_factory=list)   # [Evaluation]
    scene: object = None        # the input scene with mu (nu kept) and loading.normal_load = P
    wall_time: float = 0.0      # [s]

    @property
    def relative_error(self) -> float:
        """area / target_area - 1."""
        return self.area / self.target_area - 1.0

    @property
    def contact_radius(self) -> float:
        """sqrt(area / pi) [m]."""
        return math.sqrt(self.area / math.pi)

    def __str__(self) -> str:
        status = "converged" if self.converged else "NOT converged"
        lines = [
            f"identify-mu: {status} after {self.evaluations} model evaluations "
            f"({self.wall_time:.1f} s): {self.message}",
            f"   mu    = {self.mu:.6g} Pa   (E = {self.E:.6g} Pa, nu = {self.nu:.6g} held fixed, "
            f"kappa = {self.kappa:.6g} Pa, {self.model})",
            f"   A0    = {self.area:.6g} m^2 ({self.area_measure} area) against the measured "
            f"{self.target_area:.6g} m^2: relative error {self.relative_error:+.2e} "
            f"(tolerance {self.rtol:.1e})",
            f"   nodal area (theory.md section 6, history.csv A) at this mu = {self.area_nodal:.6g} m^2",
            f"   P     = {self.load:.6g} N, contact radius sqrt(A0/pi) = "
            f"{self.contact_radius:.6g} m",
        ]
        if self.refined_radius is not None:
            lines.append(f"   mesh: refined region radius {self.refined_radius:.6g} m "
                         f"(sized with mu = {self.mesh_mu:.6g} Pa)")
        lines.append(f"   start mu0 = {self.mu0:.6g} Pa")
        lines.append("   evaluation        mu [Pa]        A [m^2]   A/A0_measured - 1")
        for k, (mu, a) in enumerate(self.history, 1):
            lines.append(f"   {k:10d}  {mu:13.7g}  {a:13.7g}  {a / self.target_area - 1:+14.3e}")
        lines += [f"warning: {w}" for w in self.warnings]
        return "\n".join(lines)


# --------------------------------------------------------------------------- checks


def _positive(name: str, value, unit: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(name, value, f"expected a number in (0, inf) [{unit}]") from None
    if isinstance(value, bool) or not (math.isfinite(x) and x > 0):
        raise InputError(name, value, f"expected a number in (0, inf) [{unit}]")
    return x


# --------------------------------------------------------------------------- identify_mu


def identify_mu(scene, load: float, area: float, *, mu0: float | None = None,
                rtol: float = 1e-4, area_measure: str = "pressure",
                max_evaluations: int = 20, mesh_mu: float | None = None,
                work_dir: str | Path | None = None,
                log: Callable[[str], None] | None = None) -> IdentifyResult:
    """Solve for mu such that the model's contact area at the normal load ``load`` is ``area``.

    ``scene``: a contact scene (its material model, nu, geometry, mesh and solver
    settings are used; shear and snapshots are switched off). ``load`` P [N] and
    ``area`` A_0 [m^2] > 0. ``mu0``: start [Pa] (default: the Hertz estimate from
    A_0, or the scene's mu for other geometries). ``rtol``: tolerance on
    |A/A_0 - 1|. ``area_measure``: ``"pressure"`` or ``"nodal"`` (module
    docstring). ``mesh_mu``: mu that sizes the refined rim region (default: the
    scene's). ``work_dir``: keep the mesh and each evaluation's run there
    (default: a temporary directory, removed). ``log``: called with one line per
    evaluation.

    Raises ``InputError`` for bad arguments, ``IdentificationError`` when a model
    run fails. Returns an :class:`IdentifyResult` (``converged = False`` when the
    tolerance was not reached within ``max_evaluations`` or A(mu) jumps across A_0).
    """
    from . import runner

    t_start = time.perf_counter()
    load = _positive("load", load, "N")
    area = _positive("area", area, "m^2")
    if mu0 is not None:
        mu0 = _positive("mu0", mu0, "Pa")
    if mesh_mu is not None:
        mesh_mu = _positive("mesh_mu", mesh_mu, "Pa")
    if isinstance(rtol, bool) or not (isinstance(rtol, (int, float)) and 0 < rtol <= 0.1):
        raise InputError("rtol", rtol, "expected a number in (0, 0.1]")
    if area_measure not in AREA_MEASURES:
        raise InputError("area_measure", area_measure,
                         "expected one of " + ", ".join(repr(m) for m in AREA_MEASURES))
    if isinstance(max_evaluations, bool) or not isinstance(max_evaluations, int) \
            or max_evaluations < 1:
        raise InputError("max_evaluations", max_evaluations, "expected an integer >= 1")
    if scene.kind != "contact":
        raise InputError("scene.kind", scene.kind,
                         "identify_mu needs a 'contact' scene (the body pressed on the plane)")
    base = normal_load_scene(scene, load)
    if base.geometry.type == "sphere_cap":
        a_max = base.geometry.cap_base_radius
        if math.sqrt(area / math.pi) >= a_max:
            raise InputError("area", area, f"expected a number in (0, {math.pi * a_max ** 2:.6g}) "
                             f"[m^2]: the contact must fit on the cap (base radius {a_max:.6g} m)")
    if mu0 is None:
        mu0 = hertz_mu_estimate(base, load, area) or base.material.mu
    mesh_scene = base if mesh_mu is None else scene_with_mu(base, mesh_mu)
    mesh_mu = mesh_scene.material.mu
    d = mesh_scene.discretisation
    refined = (d.rim_refine_factor * mesh_scene.rim_radius
               if d.rim_element_size > 0 and mesh_scene.rim_radius else None)
    warnings = list(mesh_scene.warnings())
    symmetric = base.geometry.symmetry == "half_y"

    tmp = None
    if work_dir is None:
        tmp = tempfile.TemporaryDirectory(prefix="identify_mu_")
        work = Path(tmp.name)
    else:
        work = Path(work_dir)
        work.mkdir(parents=True, exist_ok=True)
    runs: list[Evaluation] = []
    try:
        mesh = runner.build_mesh(mesh_scene)
        mesh_path = work / "mesh.mesh"
        mesh.Print(str(mesh_path), 17)
        template = base.with_overrides({"geometry.type": "mesh_file",
                                        "geometry.file": str(mesh_path.resolve()),
                                        "discretisation.refine_uniform": 0})

        def evaluate(mu: float) -> Evaluation:
            sc = scene_with_mu(template, mu)
            seen = {}

            def on_step(prob, ev, row):
                seen["prob"], seen["ev"], seen["row"] = prob, ev, row

            t0 = time.perf_counter()
            res = runner.run_contact(sc, work / f"eval_{len(runs) + 1:02d}", progress=False,
                                     on_step=on_step)
            row = seen.get("row")
            if res.status != "ok" or row is None or not math.isclose(row["P"], load, rel_tol=1e-9):
                raise IdentificationError(
                    f"the normal contact run at mu = {mu:.6g} Pa did not reach P = {load:.6g} N "
                    f"({res.status}); evaluations so far: "
                    + (", ".join(f"mu = {e.mu:.6g} Pa: A = {e.area:.6g} m^2" for e in runs)
                       or "none"))
            ev = seen["ev"]
            a_p = pressure_moment_area(seen["prob"], ev, symmetric)
            a_n = float(ev["A"])
            if not (a_p > 0 and a_n > 0):
                raise IdentificationError(f"no contact at mu = {mu:.6g} Pa, P = {load:.6g} N")
            e = Evaluation(mu=mu, area=a_p if area_measure == "pressure" else a_n,
                           area_nodal=a_n, area_pressure=a_p, n_contact=int(ev["n_contact"]),
                           wall_time=time.perf_counter() - t0)
            runs.append(e)
            if log is not None:
                log(f"evaluation {len(runs)}: mu = {mu:.7g} Pa -> A = {e.area:.7g} m^2 "
                    f"(A/A0 - 1 = {e.area / area - 1:+.3e}, {e.n_contact} contact nodes, "
                    f"{e.wall_time:.1f} s)")
            return e

        best, converged, message, extra = _solve(evaluate, mu0, area, rtol, max_evaluations,
                                                 smooth=area_measure == "pressure")
        warnings += extra
    finally:
        if tmp is not None:
            tmp.cleanup()

    a_best = math.sqrt(best.area / math.pi)
    if refined is not None and a_best > refined:
        warnings.append(f"the contact radius sqrt(A0/pi) = {a_best:.4g} m exceeds the refined "
                        f"region (radius {refined:.4g} m, sized with mu = {mesh_mu:.4g} Pa); "
                        f"size it with mu near the result (mesh_mu / --mesh-mu {best.mu:.4g})")
    final = scene_with_mu(base, best.mu)
    m = final.material
    return IdentifyResult(
        mu=best.mu, E=m.E, nu=m.nu, kappa=m.kappa, area=best.area, target_area=area, load=load,
        evaluations=len(runs), history=[(e.mu, e.area) for e in runs], converged=converged,
        rtol=float(rtol), area_measure=area_measure, model=m.model, mu0=mu0, mesh_mu=mesh_mu,
        refined_radius=refined, area_nodal=best.area_nodal, message=message, warnings=warnings,
        runs=runs, scene=final, wall_time=time.perf_counter() - t_start)


def _solve(evaluate, mu0: float, target: float, rtol: float, max_evaluations: int,
           smooth: bool = True):
    """Safeguarded secant on F(y) = ln(A(e^y) / target) = 0, F decreasing in y = ln mu.

    ``smooth = False`` (a piecewise constant A(mu)): bisection as soon as the root is
    bracketed (a secant through a staircase goes astray). Returns (best evaluation,
    converged, message, warnings).
    """
    pts: list[tuple[float, float, Evaluation]] = []   # (y, F, evaluation)
    warnings: list[str] = []
    y_min, y_max = math.log(mu0 / _MAX_RANGE), math.log(mu0 * _MAX_RANGE)
    y = math.log(mu0)
    widths: list[float] = []
    while True:
        e = evaluate(math.exp(y))
        F = math.log(e.area / target)
        pts.append((y, F, e))
        best = min(pts, key=lambda p: abs(p[1]))[2]
        if abs(e.area / target - 1.0) <= rtol:
            return e, True, f"|A/A0 - 1| <= {rtol:g}", warnings
        if len(pts) >= max_evaluations:
            return best, False, (f"tolerance {rtol:g} not reached within {max_evaluations} "
                                 "evaluations (best shown)"), warnings
        lo = max((p[0] for p in pts if p[1] > 0), default=None)   # area too large: mu above
        hi = min((p[0] for p in pts if p[1] < 0), default=None)   # area too small: mu below
        if lo is not None and hi is not None and lo >= hi:
            if not any("not monotone" in w for w in warnings):
                warnings.append("A(mu) is not monotone decreasing over the evaluations; "
                                "the result is one of several solutions")
            lo, hi = _nearest_sign_change(pts)
        if lo is not None and hi is not None:
            widths.append(hi - lo)
            if hi - lo <= _JUMP_WIDTH:
                below = min((p for p in pts if p[0] == lo), key=lambda p: abs(p[1]))[2]
                above = min((p for p in pts if p[0] == hi), key=lambda p: abs(p[1]))[2]
                edge = min((below, above), key=lambda e: abs(math.log(e.area / target)))
                return edge, False, (
                    f"A(mu) jumps across A0 between mu = {below.mu:.8g} Pa (A = {below.area:.6g} "
                    f"m^2) and mu = {above.mu:.8g} Pa (A = {above.area:.6g} m^2): no mu meets "
                    "the tolerance on this mesh (the closer side shown)"), warnings
        y_new = _secant(pts)
        if lo is not None and hi is not None:
            stalled = len(widths) >= 3 and widths[-1] > 0.5 * widths[-3]
            margin = 1e-3 * (hi - lo)
            if (not smooth or y_new is None or not (lo + margin < y_new < hi - margin)
                    or stalled):
                y_new = 0.5 * (lo + hi)
                widths.clear()
        else:
            y_last = pts[-1][0]
            if y_new is None:  # no usable secant: Hertz exponent from the outermost point
                ye, Fe = (max if lo is not None else min)(pts, key=lambda p: p[0])[:2]
                y_new = ye - Fe / HERTZ_EXPONENT
            y_new = min(max(y_new, y_last - _MAX_LOG_STEP), y_last + _MAX_LOG_STEP)
            if lo is not None and y_new <= lo:      # all areas too large: mu must grow
                y_new = lo + 0.5 * _MAX_LOG_STEP
            if hi is not None and y_new >= hi:      # all areas too small: mu must shrink
                y_new = hi - 0.5 * _MAX_LOG_STEP
        if not (y_min <= y_new <= y_max):
            return best, False, (f"the search left the range mu0 / {_MAX_RANGE:g} .. "
                                 f"mu0 * {_MAX_RANGE:g} (best shown)"), warnings
        if any(abs(y_new - p[0]) < 1e-14 for p in pts):
            return best, False, "the iteration stalled (best shown)", warnings
        y = y_new


def _secant(pts) -> float | None:
    """Root of the line through the last two points (Hertz exponent for the first step)."""
    y1, F1 = pts[-1][:2]
    if len(pts) == 1:
        return y1 - F1 / HERTZ_EXPONENT
    y0, F0 = pts[-2][:2]
    if y1 == y0:
        return None
    slope = (F1 - F0) / (y1 - y0)
    if not slope < 0:  # A(mu) must decrease; a flat or rising pair gives no usable step
        return None
    return y1 - F1 / slope


def _nearest_sign_change(pts):
    """The closest pair (y_lo, y_hi), y_lo < y_hi, with F(y_lo) > 0 > F(y_hi)."""
    s = sorted(pts, key=lambda p: p[0])
    pairs = [(a[0], b[0]) for a, b in zip(s, s[1:]) if a[1] > 0 > b[1]]
    if not pairs:
        return None, None
    return min(pairs, key=lambda ab: ab[1] - ab[0])


# --------------------------------------------------------------------------- identify_sigma

_AS_COLUMNS = ("As", "A_s")
_QS_COLUMNS = ("Qs", "Q_s")


@dataclass(frozen=True)
class SigmaFit:
    """Least-squares line Q_s = sigma A_s + intercept; unpacks as (sigma, intercept, r2, n).

    ``sigma`` [Pa] and ``intercept`` [N]: the free fit (the "best linear fit" of theory.md section 8);
    ``sigma_origin`` [Pa]: the slope of the fit through the origin (Q_s = sigma A_s, what
    Tresca friction predicts); ``r2``, ``r2_origin``: 1 - SS_res / SS_tot with SS_tot about
    the mean for both (so they compare); ``*_stderr``: standard errors (nan for n = 2).
    """

    sigma: float
    intercept: float
    r2: float
    n: int
    sigma_origin: float
    r2_origin: float
    sigma_stderr: float
    intercept_stderr: float
    sigma_origin_stderr: float
    model: str | None = None
    source: str | None = None

    def __iter__(self):
        return iter((self.sigma, self.intercept, self.r2, self.n))

    def __str__(self) -> str:
        what = f"{self.n} rows" + (f" of {self.source}" if self.source else "") \
            + (f" with model = {self.model}" if self.model else "")
        return "\n".join([
            f"identify-sigma: least-squares fit of Q_s against A_s over {what}",
            f"   sigma        = {self.sigma:.6g} Pa (+- {self.sigma_stderr:.3g} Pa)   "
            "free fit Q_s = sigma A_s + c, the value of theory.md section 8",
            f"   intercept c  = {self.intercept:.6g} N (+- {self.intercept_stderr:.3g} N)",
            f"   R^2          = {self.r2:.6f}",
            f"   through the origin: sigma = {self.sigma_origin:.6g} Pa "
            f"(+- {self.sigma_origin_stderr:.3g} Pa), R^2 = {self.r2_origin:.6f}",
        ])


def fit_sigma(As: Sequence[float], Qs: Sequence[float], *, model: str | None = None,
              source: str | None = None) -> SigmaFit:
    """Fit Q_s = sigma A_s + c (and Q_s = sigma A_s) by least squares; A_s [m^2], Q_s [N]."""
    x = np.asarray(As, dtype=float).ravel()
    y = np.asarray(Qs, dtype=float).ravel()
    where = f" of {source}" if source else ""
    if x.size != y.size:
        raise InputError("As, Qs", (x.size, y.size), "expected as many A_s as Q_s values")
    if x.size < 2:
        raise InputError(source or "As, Qs", f"{x.size} row(s)",
                         "need at least 2 rows with As and Qs to fit a line")
    for name, v, unit in (("As", x, "m^2"), ("Qs", y, "N")):
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            raise InputError(f"column {name}{where}", float(v[bad[0]]),
                             f"expected finite numbers [{unit}] (row {bad[0] + 1})")
    if np.any(x < 0):
        i = int(np.flatnonzero(x < 0)[0])
        raise InputError(f"column As{where}", float(x[i]),
                         f"expected areas >= 0 [m^2] (row {i + 1})")
    n = x.size
    xm, ym = x.mean(), y.mean()
    sxx = float(np.sum((x - xm) ** 2))
    if not sxx > 0:
        raise InputError(f"column As{where}", float(x[0]),
                         "all areas are equal: the slope of Q_s against A_s is undefined")
    sxy = float(np.sum((x - xm) * (y - ym)))
    sigma = sxy / sxx
    c = float(ym - sigma * xm)
    ss_tot = float(np.sum((y - ym) ** 2))
    res = y - (sigma * x + c)
    ss_res = float(np.sum(res ** 2))
    sigma0 = float(np.dot(x, y) / np.dot(x, x))
    res0 = y - sigma0 * x
    ss_res0 = float(np.sum(res0 ** 2))

    def r2(ss):
        if ss_tot > 0:
            return 1.0 - ss / ss_tot
        return 1.0 if ss == 0 else -math.inf

    if n > 2:
        s2 = ss_res / (n - 2)
        se_sigma = math.sqrt(s2 / sxx)
        se_c = math.sqrt(s2 * (1.0 / n + xm * xm / sxx))
    else:
        se_sigma = se_c = math.nan
    se_sigma0 = math.sqrt(ss_res0 / (n - 1) / float(np.dot(x, x)))
    return SigmaFit(sigma=float(sigma), intercept=c, r2=r2(ss_res), n=int(n),
                    sigma_origin=sigma0, r2_origin=r2(ss_res0), sigma_stderr=se_sigma,
                    intercept_stderr=se_c, sigma_origin_stderr=se_sigma0, model=model,
                    source=source)


def _norm_model(name: str) -> str:
    return name.strip().lower().replace("-", "").replace("_", "")


def read_sigma_table(table: str | Path, model: str | None = None):
    """(A_s, Q_s, models) from a CSV with columns ``As, Qs`` (``A_s, Q_s`` accepted).

    The summary.csv of the sphere study (``load_N, model, A0, As, Qs, ...``) works
    as is; ``model`` keeps only its rows of that model (``neohookean`` and
    ``neo-hookean`` are the same).
    """
    path = Path(table)
    try:
        with path.open(newline="", encoding="utf-8-sig") as fh:
            reader = csv.reader(fh)
            header = next(reader, None)
            rows = [(reader.line_num, r) for r in reader if any(c.strip() for c in r)]
    except FileNotFoundError:
        raise InputError("table", str(path), "no such file") from None
    except IsADirectoryError:
        raise InputError("table", str(path), "is a directory, expected a .csv file") from None
    except UnicodeDecodeError as exc:
        raise InputError("table", str(path), f"not UTF-8 text ({exc.reason})") from None
    except csv.Error as exc:
        raise InputError("table", str(path), f"not a valid CSV file ({exc})") from None
    if header is None:
        raise InputError("table", str(path), "is empty; expected a header line with As, Qs")
    cols = [h.strip() for h in header]

    def column(names):
        for nm in names:
            if nm in cols:
                return cols.index(nm)
        raise InputError(f"column {names[0]}", None,
                         f"missing in {path}; it has the columns {', '.join(cols) or '(none)'}; "
                         f"expected columns As [m^2] and Qs [N] ({names[0]} or {names[1]}), "
                         "e.g. results/summary.csv")

    ia, iq = column(_AS_COLUMNS), column(_QS_COLUMNS)
    im = cols.index("model") if "model" in cols else None
    if model is not None:
        if im is None:
            raise InputError("model", model, f"{path} has no 'model' column to filter on "
                             f"(columns: {', '.join(cols)})")
        present = sorted({r[im].strip() for _, r in rows if len(r) > im})
        want = _norm_model(model)
        rows = [(ln, r) for ln, r in rows if len(r) > im and _norm_model(r[im]) == want]
        if not rows:
            raise InputError("model", model, f"no rows of {path} have this model; its models: "
                             + (", ".join(present) or "(none)"))
    A, Q, models = [], [], []
    for ln, r in rows:
        vals = []
        for i, name, unit in ((ia, cols[ia], "m^2"), (iq, cols[iq], "N")):
            raw = r[i].strip() if len(r) > i else ""
            try:
                v = float(raw)
            except ValueError:
                raise InputError(f"{path} line {ln} column {name}", raw,
                                 f"expected a finite number [{unit}]") from None
            if not math.isfinite(v):
                raise InputError(f"{path} line {ln} column {name}", raw,
                                 f"expected a finite number [{unit}]")
            vals.append(v)
        A.append(vals[0])
        Q.append(vals[1])
        models.append(r[im].strip() if im is not None and len(r) > im else None)
    if len(A) < 2:
        raise InputError("table", str(path), f"has {len(A)} data row(s)"
                         + (f" with model = {model}" if model else "")
                         + "; need at least 2 rows with As and Qs to fit a line")
    return np.array(A), np.array(Q), models


def identify_sigma(table: str | Path, model: str | None = None) -> SigmaFit:
    """sigma [Pa] as the slope of the least-squares line of Q_s against A_s in ``table``.

    ``table``: a CSV with columns ``As`` [m^2] and ``Qs`` [N] (e.g. the study's
    ``results/summary.csv``); ``model``: keep only rows of that model. Returns a
    :class:`SigmaFit`, which unpacks as ``(sigma, intercept, r2, n)``. Raises
    ``InputError`` naming the file / column for a missing file or column, values
    that are not numbers, or fewer than 2 rows.
    """
    A, Q, _ = read_sigma_table(table, model)
    return fit_sigma(A, Q, model=model, source=str(table))
