"""Scenes: TOML files read into frozen, validated dataclasses.

A scene describes one computation: a body (``[geometry]``), its material
(``[material]``), which physical effects are on (``[effects]``), how it is
loaded (``[loading]``), how it is discretised (``[discretisation]``), solved
(``[solver]``) and what is written (``[output]``). All quantities are SI.

Entry points
------------
- ``load_scene(path)``                 read a TOML file
- ``scene_from_dict(d, base_dir=None)`` the same from a nested dict
- ``Scene.with_overrides({"material.nu": 0.499})`` / ``Scene.replace(material__nu=0.499)``
- ``Scene.to_dict()``, ``Scene.to_toml()``      (round-trip exactly; :mod:`.scene_text`)
- ``parse_override("material.nu=0.499")``       command-line style ``section.key=value``
- ``scene_text.schema_markdown()``              the field reference of ``scenes/README.md``

Every bad field raises ONE ``InputError`` whose message names the field as
``section.key``, the value and what is allowed. Fields not given take defaults
that depend on ``scene.kind`` (and on a few other fields, e.g. ``locking`` on
``order``); fields that do not apply to the chosen options (e.g. ``geometry.lx``
for a sphere cap) are accepted and ignored, and reported by ``Scene.warnings()``
when they were given explicitly.
"""

from __future__ import annotations

import math
import os
import re
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, ClassVar, Iterator, Mapping, NamedTuple

from ..errors import InputError
from .keys import Interval, KeySpec, _coerce, _spec, _suggest
from .toml_text import _toml_value

__all__ = [
    "Scene", "SceneInfo", "Geometry", "Material", "Effects", "Loading",
    "Discretisation", "Solver", "Output", "Option",
    "load_scene", "scene_from_dict", "default_scene",
    "parse_override", "section_keys",
    "SECTION_NAMES", "KINDS", "GEOMETRY_TYPES", "GEOMETRY_FOR_KIND", "MODELS",
    "FRICTION_LAWS", "ELASTIC_CONSTANTS", "MESH_SUFFIXES",
]

# --------------------------------------------------------------------------- choices

KINDS = ("contact", "halfspace", "block")
GEOMETRY_TYPES = ("sphere_cap", "halfspace_cylinder", "box", "mesh_file", "gmsh")
#: geometry types allowed for each scene kind
GEOMETRY_FOR_KIND = {
    "contact": ("sphere_cap", "box", "mesh_file", "gmsh"),
    "halfspace": ("halfspace_cylinder",),
    "block": ("box", "mesh_file", "gmsh"),
}
SYMMETRIES = ("none", "half_y")
MODELS = ("neo-hookean", "mooney-rivlin", "linear")
FRICTION_LAWS = ("none", "tresca", "coulomb-orowan", "coulomb")
APPROACHES = ("frictionless", "stick")
#: what marks gross sliding during the shear (loading.gross_sliding)
GROSS_SLIDING_RULES = ("stick_count", "stick_zone")
TRACTION_LOADS = ("follower", "dead")
LOCKING = ("none", "fbar")
LINEAR_SOLVERS = ("direct", "krylov", "auto", "condensed")
FACTOR_PRECISIONS = ("double", "single")
NORMAL_STARTS = ("approach", "rest")
ELASTIC_CONSTANTS = ("E", "nu", "mu", "kappa")
#: mesh formats MFEM reads
MESH_SUFFIXES = (".mesh", ".msh", ".vtk", ".vtu")
#: files of geometry.type = "gmsh": a script meshed at run time, or a gmsh mesh
GMSH_SUFFIXES = (".geo", ".msh")
DEFAULT_ELASTIC = (("E", 1.8e6), ("nu", 0.49))

_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._+-]{0,199}$")

# --------------------------------------------------------------------------- sections


@dataclass(frozen=True)
class _Section:
    """Base of the section dataclasses: validates every field in ``__post_init__``."""

    SECTION: ClassVar[str] = ""

    def __post_init__(self):
        for f in fields(self):
            spec = _field_keyspecs.get((self.SECTION, f.name))
            if spec is not None:
                object.__setattr__(self, f.name, _coerce(spec, getattr(self, f.name)))
        self._check()

    def _check(self) -> None:
        """Consistency checks between fields of this section."""

    def to_dict(self) -> dict[str, Any]:
        return {f.name: _plain(getattr(self, f.name)) for f in fields(self)}


def _plain(v):
    return list(v) if isinstance(v, tuple) else v


@dataclass(frozen=True)
class SceneInfo(_Section):
    """``[scene]``: name and kind of the computation."""

    SECTION: ClassVar[str] = "scene"
    name: str = _spec("scene", "identifier of the scene, used for output directories; "
                      "letters, digits and . _ + - (default: the file name)", type="str",
                      default_doc="file stem")
    kind: str = _spec("contact", "contact: body pressed and sheared on the rigid plane; "
                      "halfspace: truncated half-space under a tangential surface traction "
                      "(theory.md section 7); block: generic body, bottom fixed, top displaced, no contact",
                      type="str", choices=KINDS)
    description: str = _spec("", "free text", type="str")

    def _check(self):
        if not _NAME_RE.match(self.name):
            raise InputError("scene.name", self.name,
                             "expected 1-200 characters: letters, digits and . _ + -, "
                             "starting with a letter or digit")


def _is(gtype):
    return lambda s: s.geometry.type == gtype


@dataclass(frozen=True)
class Geometry(_Section):
    """``[geometry]``: the body. z is up, the body lies below the plane, its bottom is supported."""

    SECTION: ClassVar[str] = "geometry"
    type: str = _spec("sphere_cap", "sphere_cap: cylinder topped by a spherical cap (theory.md section 1); "
                      "halfspace_cylinder: truncated half-space; box; mesh_file: a mesh read "
                      "from file (contact surface = top, support = bottom); gmsh: a gmsh .geo "
                      "script (meshed at run time) or .msh mesh with named physical groups "
                      "(README: Bring your own body)", type="str",
                      choices=GEOMETRY_TYPES,
                      default_doc="sphere_cap (contact), halfspace_cylinder (halfspace), "
                                  "box (block)")
    symmetry: str = _spec("half_y", "half_y: only y >= 0 is modelled, with u_y = 0 on y = 0",
                          type="str", choices=SYMMETRIES,
                          default_doc="half_y (contact, halfspace), none (block)")
    cylinder_radius: float = _spec(15e-3, "sphere_cap: radius of the cylinder", "m",
                                   interval="(0, inf)", used=_is("sphere_cap"))
    cylinder_height: float = _spec(6e-3, "sphere_cap: height of the cylinder", "m",
                                   interval="(0, inf)", used=_is("sphere_cap"))
    cap_radius: float = _spec(9.42e-3, "sphere_cap: radius of curvature R of the cap; gmsh: "
                              "radius of curvature at the summit (sqrt(R1 R2) for an "
                              "ellipsoid), sets the Hertz radius a_H of the rim refinement",
                              "m", interval="(0, inf)",
                              used=lambda s: s.geometry.type in ("sphere_cap", "gmsh"))
    cap_height: float = _spec(2e-3, "sphere_cap: height h of the summit above the cylinder "
                              "top; h <= R and the cap base radius sqrt(2Rh - h^2) <= "
                              "cylinder_radius", "m", interval="(0, inf)",
                              used=_is("sphere_cap"))
    load_radius: float = _spec(1e-3, "halfspace_cylinder: radius r of the loaded circle", "m",
                               interval="(0, inf)", used=_is("halfspace_cylinder"))
    radius_factor: float = _spec(20.0, "halfspace_cylinder: truncation radius / r", "-",
                                 interval="(1, inf)", used=_is("halfspace_cylinder"))
    height_factor: float = _spec(20.0, "halfspace_cylinder: truncation depth / r", "-",
                                 interval="(1, inf)", used=_is("halfspace_cylinder"))
    lx: float = _spec(10e-3, "box: length along x (full body, also with half_y)", "m",
                      interval="(0, inf)", used=_is("box"))
    ly: float = _spec(10e-3, "box: width along y (full body; half_y models y in [0, ly/2])",
                      "m", interval="(0, inf)", used=_is("box"))
    lz: float = _spec(10e-3, "box: height along z", "m", interval="(0, inf)", used=_is("box"))
    file: str = _spec("", "mesh_file: path of the mesh (.mesh, .msh, .vtk, .vtu); gmsh: a "
                      ".geo script or .msh mesh; relative to the scene file; must exist",
                      type="str", used=lambda s: s.geometry.type in ("mesh_file", "gmsh"))
    parameters: tuple = _spec((), "gmsh .geo: values of the script's DefineConstant "
                              "parameters, e.g. {lc = 2e-3}", type="table", default_doc="{}",
                              used=_is("gmsh"))

    @property
    def cap_base_radius(self) -> float:
        """Radius of the circle where the cap meets the cylinder, sqrt(2Rh - h^2) [m]."""
        R, h = self.cap_radius, self.cap_height
        return math.sqrt(max(2.0 * R * h - h * h, 0.0))

    def _check(self):
        if self.type == "sphere_cap":
            if self.cap_height > self.cap_radius:
                raise InputError("geometry.cap_height", self.cap_height,
                                 f"must not exceed geometry.cap_radius = {self.cap_radius!r} "
                                 "(a cap is at most a hemisphere)")
            if self.cap_base_radius > self.cylinder_radius:
                raise InputError("geometry.cylinder_radius", self.cylinder_radius,
                                 f"must be at least the cap base radius sqrt(2Rh - h^2) = "
                                 f"{self.cap_base_radius!r} m (R = geometry.cap_radius, "
                                 "h = geometry.cap_height)")
        if self.type in ("mesh_file", "gmsh"):
            what, suffixes = (("an existing mesh file", MESH_SUFFIXES) if self.type == "mesh_file"
                              else ("a .geo script or .msh mesh", GMSH_SUFFIXES))
            if not self.file:
                raise InputError("geometry.file", self.file,
                                 f"required for geometry.type = {self.type!r}: path of {what}")
            suffix = os.path.splitext(self.file)[1].lower()
            if suffix not in suffixes:
                raise InputError("geometry.file", self.file,
                                 f"expected a {'mesh' if self.type == 'mesh_file' else 'gmsh'} file "
                                 "ending in " + ", ".join(suffixes))
            if not os.path.isfile(self.file):
                raise InputError("geometry.file", self.file,
                                 "no such file (relative paths are relative to the scene file)")
        if self.type == "gmsh":
            if suffix == ".geo":
                from ..fem.geo_safety import check_geo_safe
                check_geo_safe(self.file)
            elif self.parameters:
                raise InputError("geometry.parameters", dict(self.parameters),
                                 "only for a .geo script (a .msh mesh has no parameters)")

    def to_dict(self) -> dict[str, Any]:
        d = super().to_dict()
        if self.parameters:
            d["parameters"] = dict(self.parameters)
        else:  # absent unless given: scenes without it keep their fingerprint
            d.pop("parameters")
        return d


def _elastic_from_pair(c: Mapping[str, float]) -> tuple[float, float]:
    """(mu, kappa) from exactly two of E, nu, mu, kappa (already range-checked)."""
    E, nu, mu, k = (c.get(n) for n in ELASTIC_CONSTANTS)
    if E is not None and nu is not None:
        return E / (2.0 * (1.0 + nu)), E / (3.0 * (1.0 - 2.0 * nu))
    if E is not None and mu is not None:
        if not E < 3.0 * mu:
            raise InputError("material.E", E, f"with material.mu = {mu!r} must be < 3 mu "
                             "(else nu >= 0.5)")
        return mu, E * mu / (3.0 * (3.0 * mu - E))
    if E is not None and k is not None:
        if not E < 9.0 * k:
            raise InputError("material.E", E, f"with material.kappa = {k!r} must be < 9 kappa "
                             "(else nu <= -1)")
        return 3.0 * k * E / (9.0 * k - E), k
    if nu is not None and mu is not None:
        return mu, 2.0 * mu * (1.0 + nu) / (3.0 * (1.0 - 2.0 * nu))
    if nu is not None and k is not None:
        return 3.0 * k * (1.0 - 2.0 * nu) / (2.0 * (1.0 + nu)), k
    return mu, k


_elastic_keyspecs: dict[str, dict] = {
    "E": dict(type="float", doc="Young's modulus", unit="Pa", interval="(0, inf)"),
    "nu": dict(type="float", doc="Poisson's ratio", unit="-", interval="(-1, 0.5)"),
    "mu": dict(type="float", doc="shear modulus", unit="Pa", interval="(0, inf)"),
    "kappa": dict(type="float", doc="bulk modulus", unit="Pa", interval="(0, inf)"),
}


@dataclass(frozen=True)
class Material(_Section):
    """``[material]``: hyperelastic law and its constants.

    Exactly two of E, nu, mu, kappa are given (default E = 1.8 MPa, nu = 0.49);
    they are stored in ``constants`` (a tuple of (name, value) pairs in the order
    E, nu, mu, kappa) and all four are available as properties, as are the
    Mooney-Rivlin moduli ``mu1``, ``mu2`` (mu1 = mu, mu2 = 0 unless the model is
    mooney-rivlin) and the Lame constant ``lame_lambda``.
    """

    SECTION: ClassVar[str] = "material"
    model: str = _spec("neo-hookean", "neo-hookean | mooney-rivlin | linear (small strain)",
                       type="str", choices=MODELS)
    constants: tuple = field(default=DEFAULT_ELASTIC)
    mu2_fraction: float = _spec(0.5, "mooney-rivlin: mu2 = mu2_fraction mu, mu1 = mu - mu2",
                                interval="[0, 1)",
                                used=lambda s: s.material.model == "mooney-rivlin")
    regions: tuple = _spec((), "gmsh: the physical volumes this material fills; with several "
                           "[[material]] entries each names its own (a region in two entries "
                           "or in none is an error); the first entry sets a_H and the "
                           "augmentation", type="strs", default_doc="[] (every region)",
                           used=_is("gmsh"))

    @classmethod
    def from_constants(cls, model: str = "neo-hookean", mu2_fraction: float = 0.5,
                       **constants: float) -> "Material":
        """``Material.from_constants("neo-hookean", E=1.8e6, nu=0.49)``."""
        return cls(model=model, constants=tuple(constants.items()), mu2_fraction=mu2_fraction)

    def __post_init__(self):
        super().__post_init__()          # model, mu2_fraction
        c = self.constants
        if isinstance(c, Mapping):
            c = tuple(c.items())
        if not isinstance(c, (tuple, list)) or not all(
                isinstance(p, (tuple, list)) and len(p) == 2 for p in c):
            raise InputError("material.constants", c,
                             "expected (name, value) pairs of two of E, nu, mu, kappa")
        given: dict[str, float] = {}
        for name, value in c:
            if name not in ELASTIC_CONSTANTS:
                raise InputError(f"material.{name}", value,
                                 "unknown elastic constant; expected two of E, nu, mu, kappa"
                                 + _suggest(name, ELASTIC_CONSTANTS))
            if name in given:
                raise InputError(f"material.{name}", value, "given twice")
            given[name] = _coerce(_material_keyspecs[name], value)
        if len(given) != 2:
            names = ", ".join(given) or "none"
            last = list(given)[-1] if given else "E"
            raise InputError(f"material.{last}", given.get(last),
                             f"give exactly two of material.E, material.nu, material.mu, "
                             f"material.kappa (got {names}); "
                             "when overriding a constant the scene does not give, remove "
                             "one of the given ones (--unset material.KEY)")
        order = {n: i for i, n in enumerate(ELASTIC_CONSTANTS)}
        object.__setattr__(self, "constants",
                           tuple(sorted(given.items(), key=lambda p: order[p[0]])))
        mu, kappa = _elastic_from_pair(given)
        first = next(iter(self.constants))
        if not (math.isfinite(mu) and math.isfinite(kappa) and mu > 0 and kappa > 0
                and math.isfinite(9.0 * kappa * mu / (3.0 * kappa + mu))):
            raise InputError(f"material.{first[0]}", first[1],
                             f"the constants {dict(self.constants)} give mu = {mu!r}, "
                             f"kappa = {kappa!r}; both must be finite and > 0")
        object.__setattr__(self, "_mu_kappa", (mu, kappa))

    @property
    def given(self) -> tuple[str, str]:
        """Names of the two constants given in the scene."""
        return tuple(n for n, _ in self.constants)

    def _given(self, name):
        for n, v in self.constants:
            if n == name:
                return v
        return None

    @property
    def mu(self) -> float:
        """Shear modulus [Pa]."""
        v = self._given("mu")
        return self._mu_kappa[0] if v is None else v

    @property
    def kappa(self) -> float:
        """Bulk modulus [Pa]."""
        v = self._given("kappa")
        return self._mu_kappa[1] if v is None else v

    @property
    def E(self) -> float:
        """Young's modulus [Pa]."""
        v = self._given("E")
        if v is not None:
            return v
        mu, k = self._mu_kappa
        return 9.0 * k * mu / (3.0 * k + mu)

    @property
    def nu(self) -> float:
        """Poisson's ratio [-]."""
        v = self._given("nu")
        if v is not None:
            return v
        mu, k = self._mu_kappa
        return (3.0 * k - 2.0 * mu) / (2.0 * (3.0 * k + mu))

    @property
    def lame_lambda(self) -> float:
        """First Lame constant kappa - 2 mu / 3 [Pa]."""
        return self.kappa - 2.0 * self.mu / 3.0

    @property
    def mu2(self) -> float:
        """Mooney-Rivlin second modulus [Pa] (0 unless model = mooney-rivlin)."""
        return self.mu2_fraction * self.mu if self.model == "mooney-rivlin" else 0.0

    @property
    def mu1(self) -> float:
        """Mooney-Rivlin first modulus mu - mu2 [Pa]."""
        return self.mu - self.mu2

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"model": self.model}
        d.update(self.constants)
        d["mu2_fraction"] = self.mu2_fraction
        if self.regions:  # absent unless given: scenes without it keep their fingerprint
            d["regions"] = list(self.regions)
        return d


def _friction(*laws):
    return lambda s: s.needs_friction and s.effects.friction in laws


@dataclass(frozen=True)
class Effects(_Section):
    """``[effects]``: which physics is on. Composable: see ``Scene.needs_*``."""

    SECTION: ClassVar[str] = "effects"
    finite_strain: bool = _spec(True, "false: small-strain kinematics; must be false exactly "
                                "when material.model = 'linear'", type="bool",
                                default_doc="true (false for model = linear)")
    contact: bool = _spec(True, "contact with the rigid plane (false: no contact unknowns at "
                          "all); true exactly for scene.kind = 'contact'", type="bool",
                          default_doc="true (contact), false (halfspace, block)")
    friction: str = _spec("tresca", "friction law: none | tresca (limit sigma) | "
                          "coulomb-orowan (limit min(f |t_N|, sigma)) | coulomb (limit "
                          "f |t_N|); needs contact = true", type="str", choices=FRICTION_LAWS,
                          default_doc="tresca (contact), none (halfspace, block)")
    shear_strength: float = _spec(0.41e6, "sigma, contact shear strength (tresca, "
                                  "coulomb-orowan)", "Pa", interval="(0, inf)",
                                  used=_friction("tresca", "coulomb-orowan"))
    friction_coefficient: float = _spec(10.0, "f (coulomb-orowan, coulomb)", "-",
                                        interval="(0, inf)",
                                        used=_friction("coulomb-orowan", "coulomb"))
    regularisation: bool = _spec(True, "Prakash-Clifton decay of the tangential traction "
                                 "after separation (ignored without friction)", type="bool",
                                 used=lambda s: s.needs_friction)
    regularisation_time: float = _spec(0.2, "tau: the traction decays at rate sigma/tau "
                                       "after separation", "s", interval="(0, inf)",
                                       used=lambda s: s.needs_regularisation)

    def _check(self):
        if self.friction != "none" and not self.contact:
            raise InputError("effects.friction", self.friction,
                             "friction needs effects.contact = true; use 'none' without "
                             "contact")


def _kind(*kinds):
    return lambda s: s.kind in kinds


@dataclass(frozen=True)
class Loading(_Section):
    """``[loading]``: load history. contact: normal load P then shear at velocity V;
    halfspace: tangential traction levels; block: prescribed top displacement."""

    SECTION: ClassVar[str] = "loading"
    normal_load: float = _spec(0.27, "P, normal load, constant during shear", "N",
                               interval="(0, inf)", used=_kind("contact"))
    approach: str = _spec("frictionless", "friction during normal loading: frictionless "
                          "(tangential multipliers held at zero) | stick (no slip)", type="str",
                          choices=APPROACHES, used=lambda s: s.needs_friction)
    normal_steps: int = _spec(10, "initial number of increments of the normal loading",
                              type="int", interval="[1, inf)", used=_kind("contact"))
    shear_velocity: float = _spec(1e-4, "V, velocity of the plane in +x", "m/s",
                                  interval="(0, inf)", used=_kind("contact"))
    shear_distance: float = _spec(2e-3, "maximum plane travel d (0: normal loading only)", "m",
                                  interval="[0, inf)", used=_kind("contact"))
    stop_after_gross_sliding: float = _spec(0.1e-3, "plane travel after all contact nodes "
                                            "slip, then stop (>= shear_distance: never stop "
                                            "early)", "m", interval="[0, inf)",
                                            used=_kind("contact"))
    dt_initial: float = _spec(0.2, "initial time step of the shear phase; dt_min <= "
                              "dt_initial <= dt_max", "s", interval="(0, inf)",
                              used=_kind("contact"))
    dt_min: float = _spec(1e-4, "smallest time step before giving up", "s",
                          interval="(0, inf)", used=_kind("contact"))
    dt_max: float = _spec(1.0, "largest time step", "s", interval="(0, inf)",
                          used=_kind("contact"))
    dt_release: float = _spec(0.0, "time step at the release of the last sticking nodes: a "
                              "shear step longer than this that ends in gross sliding (see "
                              "static_stick_fraction) is "
                              "redone at dt_release, and so are the steps after it until gross "
                              "sliding and until the stick zone (the nodes stuck at every shear "
                              "step) is gone (brackets both readings of d_s within V dt_release); "
                              "0 = off", "s",
                              interval="[0, inf)", used=_kind("contact"))
    static_stick_fraction: float = _spec(0.0, "gross sliding (the static point d_s, the stop "
                                         "after it, dt_release) once at most this fraction of the "
                                         "nodes in contact stick; 0 = none.  On fine meshes a few "
                                         "per cent of the nodes near the leading edge re-stick and "
                                         "release again during sliding (README, the published "
                                         "resolution)", "-", interval="[0, 0.5]", used=_kind("contact"))
    gross_sliding: str = _spec("stick_count", "what marks gross sliding for the run (d_gross: "
                               "the stop after it, dt_release): stick_count (at most "
                               "static_stick_fraction of the nodes in contact stick) | stick_zone "
                               "(the stick zone, the nodes stuck at every shear step, is gone; the "
                               "nodes that stick again near the leading edge do not hold it back: "
                               "the rule of fine meshes, where they never all release)", type="str",
                               choices=GROSS_SLIDING_RULES, used=_kind("contact"))
    traction_ratios: tuple = _spec((0.1, 0.2, 0.4, 0.66), "halfspace: levels q_x/mu of the "
                                   "tangential traction, strictly increasing, each reported",
                                   interval="(0, inf)", type="floats", used=_kind("halfspace"))
    traction_load: str = _spec("follower", "halfspace: follower (traction per current area, "
                               "along the current surface) | dead (nominal traction per "
                               "reference area, fixed direction x)", type="str",
                               choices=TRACTION_LOADS, used=_kind("halfspace"))
    top_displacement: tuple = _spec((0.0, 0.0, -1e-3), "block: final displacement [ux, uy, uz] "
                                    "of the top face (bottom fixed); uy = 0 with half_y", "m",
                                    type="vec3", interval="(-inf, inf)", used=_kind("block"))
    load_steps: int = _spec(5, "halfspace, block: initial number of increments to each load "
                            "level (each traction ratio / the full top displacement)",
                            type="int", interval="[1, inf)", used=_kind("halfspace", "block"))

    def _check(self):
        if self.dt_min > self.dt_initial:
            raise InputError("loading.dt_min", self.dt_min,
                             f"must not exceed loading.dt_initial = {self.dt_initial!r}")
        if self.dt_initial > self.dt_max:
            raise InputError("loading.dt_initial", self.dt_initial,
                             f"must not exceed loading.dt_max = {self.dt_max!r}")
        r = self.traction_ratios
        if not r:
            raise InputError("loading.traction_ratios", list(r), "expected at least one level")
        if any(b <= a for a, b in zip(r, r[1:])):
            raise InputError("loading.traction_ratios", list(r), "must be strictly increasing")


@dataclass(frozen=True)
class Discretisation(_Section):
    """``[discretisation]``: finite elements and mesh."""

    SECTION: ClassVar[str] = "discretisation"
    order: int = _spec(1, "polynomial order p of the H1 hexahedra", type="int",
                       interval="[1, 3]")
    locking: str = _spec("fbar", "treatment of volumetric locking: none | fbar (only at "
                         "order 1)", type="str", choices=LOCKING,
                         default_doc="fbar at order 1, none otherwise")
    refine_uniform: int = _spec(0, "uniform refinements of the generated mesh", type="int",
                                interval="[0, inf)")
    rim_element_size: float = _spec(0.0, "target element size near the rim (edge of the "
                                    "contact / of the loaded circle); 0 = no local refinement; "
                                    "<= element_size", "m", interval="[0, inf)",
                                    used=lambda s: s.rim_radius is not None)
    rim_refine_factor: float = _spec(1.3, "radius of the refined region / rim radius (Hertz "
                                     "radius a_H or load radius r)", "-", interval="(1, inf)",
                                     used=lambda s: s.rim_radius is not None
                                     and s.discretisation.rim_element_size > 0)
    element_size: float = _spec(1.5e-3, "base element size of the generated mesh", "m",
                                interval="(0, inf)",
                                used=lambda s: s.geometry.type != "mesh_file")
    rim_nc_levels: int = _spec(0, "hanging-node levels at the rim: the generated mesh is graded "
                               "to rim_element_size * 2^levels in the contact region and MFEM "
                               "refines it nonconformingly to rim_element_size within "
                               "rim_refine_factor * a_H (halfspace: the disc is meshed at "
                               "rim_element_size * 2^levels and refined to rim_element_size "
                               "within (rim_refine_factor - 1) r of its edge); 0 = graded mesh "
                               "only", type="int",
                               interval="[0, 8]", used=lambda s: s.rim_radius is not None
                               and s.discretisation.rim_element_size > 0)
    rim_band: float = _spec(0.0, "sphere: half-width / a_H of a band around the Hertz rim circle "
                            "(rho = a_H on the summit plane) refined with hanging nodes to "
                            "rim_element_size, while the rest of the rim_refine_factor * a_H "
                            "ball stops at 2 rim_element_size (static refinement along the "
                            "rim's path, a cheaper alternative to rim-following); 0 = the whole "
                            "ball at rim_element_size", "-", interval="[0, 1]",
                            used=lambda s: s.geometry.type == "sphere_cap"
                            and s.discretisation.rim_nc_levels > 0
                            and s.discretisation.rim_element_size > 0)
    rim_depth_layers: int = _spec(0, "sphere: hanging-node levels confined to a surface layer "
                                  "graded into the depth: this many layers (rounded up to even) "
                                  "of rim_element_size under the surface, then half as many of "
                                  "each coarser size (refinement.refine_surface_layer); the last "
                                  "level only in the rim band when rim_band > 0; 0 = every level "
                                  "refines the whole rim_refine_factor * a_H ball", type="int",
                                  interval="[0, 16]",
                                  used=lambda s: s.geometry.type == "sphere_cap"
                                  and s.discretisation.rim_nc_levels > 0
                                  and s.discretisation.rim_element_size > 0)
    rim_bulk_levels: int = _spec(0, "sphere, with rim_depth_layers > 0: the first this many "
                                 "hanging-node levels refine the whole bulk under the refined "
                                 "disc (as deep as the disc is wide), the others only the surface "
                                 "layer; <= rim_nc_levels", type="int", interval="[0, 8]",
                                 used=lambda s: s.geometry.type == "sphere_cap"
                                 and s.discretisation.rim_depth_layers > 0
                                 and s.discretisation.rim_nc_levels > 0)
    rim_following: bool = _spec(False, "sphere: adaptive hanging-node refinement that follows the "
                                "moving contact rim: the surface layer is built one level short "
                                "(2 rim_element_size, no band) and after every committed step "
                                "the last level is put where the contact front is now and taken "
                                "away where it left (problems/adapt.py); needs rim_element_size, "
                                "rim_nc_levels >= 1 and rim_depth_layers >= 1; the layer covers "
                                "rim_refine_factor a_H (1.15 halves the unknowns of the band "
                                "design's 1.4: README, rim following)",
                                type="bool", used=_kind("contact"))
    amr_margin: float = _spec(2.0, "rim following: the finest level covers the elements within "
                              "this many rim_element_size of the flagged faces (the rim moves "
                              "between adaptions)", "-", interval="[0, 100]",
                              used=lambda s: s.discretisation.rim_following)
    amr_buffer: float = _spec(2.0, "rim following: an adaption refines this many rim_element_size "
                              "beyond amr_margin (and merges what lies beyond), and the mesh is kept "
                              "while the flagged faces stay covered within amr_margin (0 = adapt "
                              "whenever the target changes)", "-", interval="[0, 100]",
                              used=lambda s: s.discretisation.rim_following)
    amr_traction_jump: float = _spec(0.0, "rim following: also flag the faces over which "
                                     "lambda_N varies by more than this fraction of its "
                                     "maximum; 0 = off", "-", interval="[0, 1]",
                                     used=lambda s: s.discretisation.rim_following)
    amr_bulk_fraction: float = _spec(0.0, "rim following: also flag the elements whose "
                                     "Zienkiewicz-Zhu strain error exceeds this fraction of the "
                                     "largest; 0 = off", "-", interval="[0, 1]",
                                     used=lambda s: s.discretisation.rim_following)
    amr_coarsen: bool = _spec(True, "rim following: merge the finest elements the front left",
                              type="bool", used=lambda s: s.discretisation.rim_following)
    quadrature_order: int = _spec(0, "order of the volume quadrature; 0 = automatic (exact "
                                  "for the element order)", type="int", interval="[0, inf)")

    def _check(self):
        if self.locking == "fbar" and self.order != 1:
            raise InputError("discretisation.locking", self.locking,
                             f"'fbar' is only for order 1 (discretisation.order = "
                             f"{self.order}); use 'none'")
        if self.rim_element_size > self.element_size:
            raise InputError("discretisation.rim_element_size", self.rim_element_size,
                             f"must not exceed discretisation.element_size = "
                             f"{self.element_size!r}")
        if self.rim_bulk_levels > self.rim_nc_levels:
            raise InputError("discretisation.rim_bulk_levels", self.rim_bulk_levels,
                             f"at most rim_nc_levels = {self.rim_nc_levels}")
        if self.rim_following and (self.rim_element_size <= 0 or self.rim_nc_levels < 1
                                   or self.rim_depth_layers < 1):
            raise InputError("discretisation.rim_following", True,
                             f"needs rim_element_size > 0, rim_nc_levels >= 1 and rim_depth_layers "
                             f">= 1 (given {self.rim_element_size:g}, {self.rim_nc_levels}, "
                             f"{self.rim_depth_layers}); set them or rim_following = false")


@dataclass(frozen=True)
class Solver(_Section):
    """``[solver]``: Newton, linear solver, augmentation and step control."""

    SECTION: ClassVar[str] = "solver"
    linear_solver: str = _spec("condensed", "direct (sparse LU of the full block system, PARDISO) | "
                               "condensed (default: multipliers eliminated node by node; a PARDISO LU of the "
                               "displacement system kept over Newton iterations and steps as the "
                               "FGMRES preconditioner) | krylov (preconditioned iterative, MFEM "
                               "FGMRES) | auto (direct up to 150k unknowns)", type="str",
                               choices=LINEAR_SOLVERS)
    factor_precision: str = _spec("single", "condensed: precision of the kept factorisation "
                                  "(single: half its memory; switches to double by itself if "
                                  "FGMRES does not converge with fresh single factors)", type="str", choices=FACTOR_PRECISIONS,
                                  used=lambda s: s.solver.linear_solver == "condensed")
    factor_refresh_iterations: int = _spec(20, "condensed: FGMRES iterations above which the "
                                           "factorisation is refreshed for the next solve", type="int",
                                           interval="[1, 200]",
                                           used=lambda s: s.solver.linear_solver == "condensed")
    newton_forcing: float = _spec(0.01, "inexact Newton: the k-th linear solve only to the relative "
                                  "residual min(newton_forcing, |r_k| / |r_ref|) (0 = to the solver's "
                                  "own tolerance); for the kept factorisation (condensed)", "-",
                                  interval="[0, 0.5]",
                                  used=lambda s: s.solver.linear_solver == "condensed")
    normal_start: str = _spec("approach", "start of the first normal step: approach (the body "
                              "translated toward the plane by the Hertz approach a^2/R of the "
                              "step's load, so that Newton starts from a contact disc about "
                              "sqrt(2) a wide; sphere_cap and gmsh bodies) | rest (the unloaded "
                              "body touching the plane at its summit)", type="str",
                              choices=NORMAL_STARTS)
    newton_max_iterations: int = _spec(25, "Newton iterations before a step counts as failed",
                                       type="int", interval="[1, inf)")
    newton_rtol: float = _spec(1e-9, "relative tolerance on the residual norm", "-",
                               interval="[0, 1)")
    newton_atol: float = _spec(1e-12, "absolute tolerance on the residual norm; not both "
                               "tolerances 0", "N", interval="[0, inf)")
    line_search: bool = _spec(True, "backtracking line search on the residual norm",
                              type="bool")
    watchdog: int = _spec(3, "contact runs: full Newton steps that may raise the residual "
                          "norm, in a row, before the line search returns to the last verified "
                          "iterate and backtracks (watchdog line search); 0 = monotone "
                          "backtracking", type="int", interval="[0, 10]",
                          used=lambda s: s.needs_contact and s.solver.line_search)
    rho_normal: float = _spec(0.0, "rho_N, normal augmentation parameter; 0 = automatic from "
                              "the material stiffness", "Pa/m", interval="[0, inf)",
                              used=lambda s: s.needs_contact)
    rho_tangential: float = _spec(0.0, "rho_T, tangential augmentation parameter; 0 = "
                                  "automatic", "Pa/m", interval="[0, inf)",
                                  used=lambda s: s.needs_friction)
    step_growth: float = _spec(1.5, "factor on the step after an easy step", "-",
                               interval="[1, inf)")
    step_cut: float = _spec(0.5, "factor on the step after a failed step", "-",
                            interval="(0, 1)")
    easy_iterations: int = _spec(5, "a step converged within this many Newton iterations is "
                                 "easy (the next step grows)", type="int", interval="[0, inf)")
    max_cutbacks: int = _spec(12, "consecutive cut-backs before the run stops", type="int",
                              interval="[0, inf)")
    krylov_rtol: float = _spec(1e-8, "krylov: relative tolerance of the linear solve", "-",
                               interval="(0, 1)",
                               used=lambda s: s.solver.linear_solver == "krylov")
    krylov_max_iterations: int = _spec(1000, "krylov: maximum linear iterations", type="int",
                                       interval="[1, inf)",
                                       used=lambda s: s.solver.linear_solver == "krylov")

    def _check(self):
        if self.newton_rtol == 0.0 and self.newton_atol == 0.0:
            raise InputError("solver.newton_atol", self.newton_atol,
                             "newton_rtol and newton_atol cannot both be 0")


@dataclass(frozen=True)
class Output(_Section):
    """``[output]``: what is written. history.csv is written every converged step."""

    SECTION: ClassVar[str] = "output"
    every: int = _spec(1, "write fields every N converged steps", type="int",
                       interval="[1, inf)")
    vtu: bool = _spec(False, "write ParaView .vtu fields (displacement, Cauchy stress, "
                      "contact state)", type="bool")
    snapshots_d: tuple = _spec((), "plane displacements d at which contact maps are drawn "
                               "(sorted, duplicates removed); each <= loading.shear_distance",
                               "m", type="floats", interval="[0, inf)", used=_kind("contact"))
    checkpoint: bool = _spec(True, "write restart checkpoints (for run --resume)", type="bool")

    def _check(self):
        object.__setattr__(self, "snapshots_d", tuple(sorted(set(self.snapshots_d))))


SECTIONS: dict[str, type[_Section]] = {
    "scene": SceneInfo, "geometry": Geometry, "material": Material, "effects": Effects,
    "loading": Loading, "discretisation": Discretisation, "solver": Solver, "output": Output,
}
SECTION_NAMES = tuple(SECTIONS)

# Build the KeySpec tables (after the classes exist).
_field_keyspecs: dict[tuple[str, str], KeySpec] = {}
_SECTION_KEYS: dict[str, tuple[KeySpec, ...]] = {}
_material_keyspecs: dict[str, KeySpec] = {}


def _register():
    for sec, cls in SECTIONS.items():
        specs = []
        for f in fields(cls):
            if sec == "material" and f.name == "constants":
                for n in ELASTIC_CONSTANTS:
                    md = _elastic_keyspecs[n]
                    dflt = dict(DEFAULT_ELASTIC).get(n)
                    ks = KeySpec(sec, n, md["type"], dflt, md["doc"] + "; give exactly two "
                                 "of E, nu, mu, kappa", md["unit"], Interval(md["interval"]),
                                 default_doc=("1.8e6" if n == "E" else "0.49" if n == "nu"
                                              else "derived"))
                    _material_keyspecs[n] = ks
                    specs.append(ks)
                continue
            md = f.metadata["spec"]
            ks = KeySpec(sec, f.name, md["type"], f.default, md["doc"], md["unit"],
                         md["interval"], md["choices"], md["used"], md["default_doc"])
            _field_keyspecs[(sec, f.name)] = ks
            specs.append(ks)
        _SECTION_KEYS[sec] = tuple(specs)


_register()


def section_keys(section: str) -> tuple[KeySpec, ...]:
    """The KeySpecs of the TOML keys of a section, in file order."""
    return _SECTION_KEYS[section]


def _keyspec(dotted: str) -> KeySpec:
    """KeySpec of ``section.key``; InputError with a suggestion if unknown."""
    if not isinstance(dotted, str) or dotted.count(".") != 1:
        raise InputError(str(dotted), None, "expected section.key, e.g. material.nu; "
                         "sections: " + ", ".join(SECTION_NAMES))
    sec, key = dotted.split(".")
    if sec not in SECTIONS:
        raise InputError(dotted, None, "unknown section; expected one of "
                         + ", ".join(SECTION_NAMES) + _suggest(sec, SECTION_NAMES))
    for ks in _SECTION_KEYS[sec]:
        if ks.name == key:
            return ks
    raise InputError(dotted, None, _unknown_key_text(sec, key))


def _unknown_key_text(sec: str, key) -> str:
    names = [ks.name for ks in _SECTION_KEYS[sec]]
    hint = _suggest(key, names)
    if not hint:
        other = [f"{s}.{ks.name}" for s in SECTIONS for ks in _SECTION_KEYS[s]
                 if isinstance(key, str) and ks.name.lower() == key.lower()]
        if other:
            hint = f" (it belongs in another section: {other[0]})"
    return f"unknown key in [{sec}]{hint}; allowed: " + ", ".join(names)


# --------------------------------------------------------------------------- scene


class Option(NamedTuple):
    """One line of the options in effect."""

    key: str          # section.key
    value: Any
    explicit: bool    # given in the scene (or an override), not a default
    used: bool        # relevant for the chosen options
    derived: bool     # computed (material constants not given)


@dataclass(frozen=True)
class Scene:
    """A validated scene: one frozen dataclass per TOML section.

    ``base_dir`` (the scene file's directory) and ``explicit`` (the
    ``section.key`` names given in the input) do not take part in equality.
    """

    scene: SceneInfo = field(default_factory=SceneInfo)
    geometry: Geometry = field(default_factory=Geometry)
    material: Material = field(default_factory=Material)
    effects: Effects = field(default_factory=Effects)
    loading: Loading = field(default_factory=Loading)
    discretisation: Discretisation = field(default_factory=Discretisation)
    solver: Solver = field(default_factory=Solver)
    output: Output = field(default_factory=Output)
    #: the further [[material]] entries (regions of their own material), after ``material``
    more_materials: tuple = ()
    base_dir: str | None = field(default=None, compare=False, repr=False)
    explicit: frozenset = field(default=frozenset(), compare=False, repr=False)

    def __post_init__(self):
        for sec, cls in SECTIONS.items():
            if not isinstance(getattr(self, sec), cls):
                raise TypeError(f"Scene.{sec} must be a {cls.__name__}")
        kind = self.kind
        g, e = self.geometry, self.effects
        self._check_materials()
        if g.type not in GEOMETRY_FOR_KIND[kind]:
            raise InputError("geometry.type", g.type,
                             f"scene.kind = {kind!r} allows "
                             + ", ".join(repr(t) for t in GEOMETRY_FOR_KIND[kind]))
        if e.contact != (kind == "contact"):
            raise InputError("effects.contact", e.contact,
                             f"must be {str(kind == 'contact').lower()} for scene.kind = "
                             f"{kind!r} (only contact scenes have contact)")
        linear = self.material.model == "linear"
        for i, m in enumerate(self.more_materials, start=1):
            if (m.model == "linear") != linear:
                raise InputError(f"material[{i}].model", m.model,
                                 f"must be {'linear' if linear else 'hyperelastic'} like "
                                 f"material[0].model = {self.material.model!r} (one kinematics "
                                 "for the whole body)")
        if e.finite_strain == linear:
            raise InputError("effects.finite_strain", e.finite_strain,
                             "material.model = 'linear' needs finite_strain = false" if linear
                             else f"finite_strain = false needs material.model = 'linear' "
                                  f"(got {self.material.model!r})")
        if (kind == "block" and g.symmetry == "half_y"
                and self.loading.top_displacement[1] != 0.0):
            raise InputError("loading.top_displacement", list(self.loading.top_displacement),
                             "uy must be 0 with geometry.symmetry = 'half_y'")
        if kind == "contact" and self.output.snapshots_d and (
                self.output.snapshots_d[-1] > self.loading.shear_distance):
            raise InputError("output.snapshots_d", list(self.output.snapshots_d),
                             f"each must be <= loading.shear_distance = "
                             f"{self.loading.shear_distance!r} m")

    def _check_materials(self):
        mats = self.materials
        if len(mats) == 1:
            return
        if self.geometry.type != "gmsh":
            raise InputError("material", f"[[material]] x {len(mats)}",
                             "several materials need geometry.type = 'gmsh' (regions are its "
                             "physical volumes)")
        owner: dict[str, int] = {}
        for i, m in enumerate(mats):
            if not m.regions:
                raise InputError(f"material[{i}].regions", [],
                                 "with several [[material]] entries each names its gmsh "
                                 "physical volumes, e.g. regions = [\"coating\"]")
            for r in m.regions:
                if r in owner:
                    raise InputError(f"material[{i}].regions", list(m.regions),
                                     f"physical volume {r!r} is already bound to "
                                     f"material[{owner[r]}]; each region has one material")
                owner[r] = i

    @property
    def materials(self) -> tuple:
        """Every material, the first (``material``) included."""
        return (self.material,) + tuple(self.more_materials)

    # ---- composable effects
    @property
    def name(self) -> str:
        return self.scene.name

    @property
    def kind(self) -> str:
        return self.scene.kind

    @property
    def needs_contact(self) -> bool:
        """Contact unknowns (normal multipliers, the rigid-body w) are needed."""
        return self.effects.contact

    @property
    def needs_friction(self) -> bool:
        """Tangential multipliers are needed."""
        return self.needs_contact and self.effects.friction != "none"

    @property
    def needs_regularisation(self) -> bool:
        """The tangential traction decays after separation (needs friction)."""
        return self.needs_friction and self.effects.regularisation

    @property
    def hertz_radius(self) -> float | None:
        """a_H = (3 P R / (16 mu))^(1/3) [m] for a sphere-cap contact, else None."""
        if self.kind != "contact" or self.geometry.type not in ("sphere_cap", "gmsh"):
            return None
        return (3.0 * self.loading.normal_load * self.geometry.cap_radius
                / (16.0 * self.material.mu)) ** (1.0 / 3.0)

    @property
    def rim_radius(self) -> float | None:
        """Radius of the rim refined by rim_element_size: a_H (contact) or r (halfspace)."""
        if self.kind == "halfspace":
            return self.geometry.load_radius
        return self.hertz_radius

    # ---- dict / overrides
    def to_dict(self) -> dict[str, dict[str, Any]]:
        """Nested plain dict (lists, not tuples) that ``scene_from_dict`` reads back."""
        d = {sec: getattr(self, sec).to_dict() for sec in SECTIONS}
        if self.more_materials:
            d["material"] = [m.to_dict() for m in self.materials]
        return d

    def to_toml(self, comments: bool = False) -> str:
        from .scene_text import scene_to_toml

        return scene_to_toml(self, comments=comments)

    def get(self, dotted: str):
        """Value of ``section.key`` (material: any of E, nu, mu, kappa, mu1, mu2)."""
        if isinstance(dotted, str) and dotted.count(".") == 1:
            sec, key = dotted.split(".")
            if sec == "material" and key in ("mu1", "mu2", "lame_lambda"):
                return getattr(self.material, key)
        ks = _keyspec(dotted)
        v = getattr(getattr(self, ks.section), ks.name)
        return dict(v) if ks.type == "table" else v

    def _explicit_dict(self) -> dict[str, dict[str, Any]]:
        full = self.to_dict()
        if not self.explicit:
            return full
        d: dict[str, dict[str, Any]] = {}
        for sec, body in full.items():
            if isinstance(body, list):  # [[material]] entries: kept whole
                d[sec] = body
                continue
            for key, value in body.items():
                if f"{sec}.{key}" in self.explicit or (
                        sec == "material" and key in ELASTIC_CONSTANTS):
                    d.setdefault(sec, {})[key] = value
        return d

    def with_overrides(self, overrides: Mapping[str, Any]) -> "Scene":
        """A new, re-validated scene with ``{"section.key": value}`` changed.

        A value None removes the key (back to its default). Fields that were not
        given take their defaults again for the new values (e.g. a new
        ``discretisation.order`` gets its matching ``locking``).
        """
        d = self._explicit_dict()
        for dotted, value in overrides.items():
            ks = _keyspec(dotted)
            if ks.section == "material" and self.more_materials:
                raise InputError(dotted, value, f"the scene has {len(self.materials)} "
                                 "[[material]] entries; change them in the scene file")
            if value is None:
                d.get(ks.section, {}).pop(ks.name, None)
            else:
                d.setdefault(ks.section, {})[ks.name] = value
        return scene_from_dict(d, base_dir=self.base_dir)

    def replace(self, **dotted: Any) -> "Scene":
        """``scene.replace(material__nu=0.499)`` == ``with_overrides({"material.nu": 0.499})``."""
        return self.with_overrides({k.replace("__", ".", 1): v for k, v in dotted.items()})

    # ---- reporting
    def options(self) -> Iterator[Option]:
        """Every field with its value, whether given, used, derived."""
        for sec in SECTIONS:
            for ks in _SECTION_KEYS[sec]:
                explicit = ks.key in self.explicit
                if sec == "material" and ks.name in ELASTIC_CONSTANTS:
                    derived = ks.name not in self.material.given
                    yield Option(ks.key, getattr(self.material, ks.name),
                                 explicit and not derived, True, derived)
                    continue
                used = ks.used(self) if ks.used is not None else True
                yield Option(ks.key, getattr(getattr(self, sec), ks.name), explicit, used, False)
            if sec == "material":
                yield Option("material.mu1", self.material.mu1, False, True, True)
                yield Option("material.mu2", self.material.mu2, False, True, True)

    def warnings(self) -> list[str]:
        """Non-fatal remarks: explicit fields that are ignored, suspicious sizes."""
        out = [f"{o.key} = {_toml_value(_plain(o.value))} is ignored with these options"
               for o in self.options() if o.explicit and not o.used]
        m = self.material
        if m.kappa / m.mu > 1e5:
            out.append(f"kappa/mu = {m.kappa / m.mu:.3g}: nearly exactly incompressible, "
                       "expect ill-conditioning")
        if self.geometry.type == "sphere_cap" and self.hertz_radius is not None:
            aH = self.hertz_radius
            if aH > self.geometry.cap_base_radius:
                out.append(f"Hertz radius {aH:.3g} m exceeds the cap base radius "
                           f"{self.geometry.cap_base_radius:.3g} m")
            h = self.discretisation.element_size / 2 ** self.discretisation.refine_uniform
            if self.discretisation.rim_element_size > 0:
                h = min(h, self.discretisation.rim_element_size)
            if aH / h < 4:
                out.append(f"the Hertz radius {aH:.3g} m spans only {aH / h:.2g} elements of "
                           f"size {h:.3g} m; refine (rim_element_size or refine_uniform)")
        return out


# --------------------------------------------------------------------------- reading


def _kind_defaults(kind: str, d: Mapping[str, Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """Defaults that depend on the kind and on other given fields."""
    def given(sec, key, default=None):
        body = d.get(sec, {})
        if isinstance(body, (list, tuple)) and body:  # [[material]]: the first entry
            body = body[0]
        return body.get(key, default) if isinstance(body, Mapping) else default

    contact = given("effects", "contact", kind == "contact")
    if not isinstance(contact, bool):
        contact = kind == "contact"
    friction = given("effects", "friction", "tresca" if contact else "none")
    return {
        "geometry": {"type": {"contact": "sphere_cap", "halfspace": "halfspace_cylinder",
                              "block": "box"}[kind],
                     "symmetry": "none" if kind == "block" else "half_y"},
        "effects": {"contact": kind == "contact",
                    "friction": "tresca" if contact else "none",
                    "finite_strain": given("material", "model") != "linear",
                    "regularisation": friction != "none"},
        "discretisation": {"locking": "fbar" if given("discretisation", "order", 1) == 1
                           else "none"},
    }


def scene_from_dict(d: Mapping[str, Any], base_dir: str | os.PathLike | None = None) -> Scene:
    """Validate a nested ``{section: {key: value}}`` dict into a Scene.

    ``base_dir``: directory that relative ``geometry.file`` paths refer to
    (default: the current directory). Raises ``InputError`` only.
    """
    if not isinstance(d, Mapping):
        raise InputError("scene", d, "expected a table of sections "
                         + ", ".join(f"[{s}]" for s in SECTION_NAMES))
    explicit = set()
    for sec, body in d.items():
        if sec not in SECTIONS:
            label = sec if isinstance(sec, str) and sec.strip() else repr(sec)
            loose = [f"{s}.{ks.name}" for s in SECTIONS for ks in _SECTION_KEYS[s]
                     if isinstance(sec, str) and ks.name == sec]
            if loose and not isinstance(body, Mapping):
                raise InputError(label, body, f"keys must be inside a section; did you "
                                 f"mean {loose[0]} (key {sec} in [{loose[0].split('.')[0]}])?")
            raise InputError(label, body if not isinstance(body, Mapping) else "{...}",
                             "unknown section; expected one of " + ", ".join(SECTION_NAMES)
                             + _suggest(sec, SECTION_NAMES))
        if sec == "material" and isinstance(body, (list, tuple)):
            if not body or not all(isinstance(b, Mapping) for b in body):
                raise InputError(sec, body, "expected [material] or [[material]] tables")
            bodies = list(body)
        elif not isinstance(body, Mapping):
            raise InputError(sec, body, f"expected a table [{sec}] of key = value pairs")
        else:
            bodies = [body]
        names = {ks.name for ks in _SECTION_KEYS[sec]}
        for i, b in enumerate(bodies):
            label = f"{sec}[{i}]" if len(bodies) > 1 else sec
            for key in b:
                if key not in names:
                    raise InputError(f"{label}.{key}", b[key], _unknown_key_text(sec, key))
                explicit.add(f"{sec}.{key}")

    info = SceneInfo(**d.get("scene", {}))
    defaults = _kind_defaults(info.kind, d)
    kw: dict[str, Any] = {"scene": info}
    for sec, cls in SECTIONS.items():
        if sec == "scene":
            continue
        args = dict(defaults.get(sec, {}))
        if sec == "material":
            body = d.get(sec, {})
            entries = list(body) if isinstance(body, (list, tuple)) else [body]
            mats = [_material_entry(i, e, len(entries)) for i, e in enumerate(entries)]
            kw[sec] = mats[0]
            kw["more_materials"] = tuple(mats[1:])
            continue
        args.update(d.get(sec, {}))
        if sec == "geometry" and isinstance(args.get("file"), str) and args["file"]:
            p = os.path.expanduser(args["file"])
            if base_dir is not None and not os.path.isabs(p):
                p = os.path.join(os.fspath(base_dir), p)
            args["file"] = os.path.abspath(p)
        kw[sec] = cls(**args)
    return Scene(**kw, base_dir=None if base_dir is None else os.fspath(base_dir),
                 explicit=frozenset(explicit))


def _material_entry(i: int, body: Mapping[str, Any], n: int) -> Material:
    """One [material] / [[material]] table; errors name ``material[i].key`` when n > 1."""
    args = dict(body)
    consts = tuple((k, args.pop(k)) for k in ELASTIC_CONSTANTS if k in args)
    args["constants"] = consts or DEFAULT_ELASTIC
    try:
        return Material(**args)
    except InputError as exc:
        if n == 1:
            raise
        raise InputError(exc.field.replace("material.", f"material[{i}].", 1), exc.value,
                         exc.allowed) from None


def _sanitise_name(stem: str) -> str:
    s = re.sub(r"[^A-Za-z0-9._+-]", "_", stem).lstrip("._+-")[:200]
    return s or "scene"


def load_scene(path: str | os.PathLike,
               overrides: Mapping[str, Any] | None = None) -> Scene:
    """Read and validate a scene file; ``scene.name`` defaults to the file stem.

    ``overrides``: ``{"section.key": value}`` applied on top of the file.
    """
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise InputError("scene file", str(path), "no such file") from None
    except IsADirectoryError:
        raise InputError("scene file", str(path), "is a directory, expected a .toml file") \
            from None
    except UnicodeDecodeError as exc:
        raise InputError("scene file", str(path), f"not UTF-8 text ({exc.reason})") from None
    except OSError as exc:
        raise InputError("scene file", str(path), f"cannot be read ({exc.strerror})") from None
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError("scene file", str(path), f"invalid TOML: {exc}") from None
    scene_body = d.get("scene")
    if isinstance(scene_body, dict) and "name" not in scene_body:
        scene_body["name"] = _sanitise_name(path.stem)
    elif "scene" not in d:
        d["scene"] = {"name": _sanitise_name(path.stem)}
    base = path.resolve().parent
    scene = scene_from_dict(d, base_dir=base)
    if overrides:
        scene = scene.with_overrides(overrides)
    return scene


def default_scene(kind: str = "contact") -> Scene:
    """The default scene of a kind (contact: the theory.md section 1 reference)."""
    return scene_from_dict({"scene": {"kind": kind, "name": f"default_{kind}"}})


def parse_override(text: str) -> tuple[str, Any]:
    """``"material.nu=0.499"`` -> ``("material.nu", 0.499)``.

    The value is read as a TOML value (numbers, true/false, [lists], "strings");
    for string fields an unquoted value is taken as is. An empty value means
    None (remove the key, back to its default).
    """
    if not isinstance(text, str) or "=" not in text:
        raise InputError("--set", text, "expected section.key=value, e.g. material.nu=0.499")
    key, raw = text.split("=", 1)
    key, raw = key.strip(), raw.strip()
    ks = _keyspec(key)
    if raw == "":
        return key, None
    if ks.type == "str" and not (len(raw) >= 2 and raw[0] == raw[-1] and raw[0] in "\"'"):
        return key, raw
    try:
        parsed = tomllib.loads(f"v = {raw}")
        if len(parsed) != 1 or "\n" in raw:
            raise tomllib.TOMLDecodeError("one value expected")
        return key, parsed["v"]
    except tomllib.TOMLDecodeError:
        raise InputError(key, raw, f"cannot read the value; expected {ks.allowed()} "
                         "(TOML syntax: 1e-3, true, [0, 1], \"text\")") from None
