"""Bodies brought by the user: a gmsh ``.geo`` script (meshed at run time) or a ``.msh`` mesh.

``open_body(path, parameters, order, ...)`` is a context manager: inside it the
gmsh model is loaded (a ``.geo`` script is first checked by :func:`check_geo_safe`,
its ``DefineConstant`` parameters set from the scene, then meshed), the mesh is
read by MFEM, and its physical groups are mapped **by name** to the code's
attributes:

============  ====  =========================================================
surface name  attr  meaning
============  ====  =========================================================
``bottom``    1     support: clamped / the rigid translation w (required)
``symmetry``  2     symmetry plane y = 0 (required exactly with ``half_y``)
``contact``   3     candidate contact surface; a block's displaced top (required)
``free``      4     other free surface (optional; faces in no group are free)
============  ====  =========================================================

Physical *volumes* name material regions (any names; a body without physical
volumes is one region ``body``); the element attribute of region k (in the
order of the gmsh tags) is k + 1, and ``mesh_regions(mesh)`` gives the
``{name: attribute}`` map.  Any other surface name is an ``InputError``.

Only hexahedral meshes are accepted (transfinite/recombined volumes, or any
geometry with ``Mesh.SubdivisionAlgorithm = 2``, which splits every tetrahedron
into four hexahedra).  Second-order (curved) meshes stay curved: MFEM keeps the
high-order nodes.  While the context is open, ``body.geometry`` projects nodes
onto the gmsh model's contact surfaces (``gmsh.model.getClosestPoint``), so the
hanging-node refinement of :mod:`mfemcontact.fem.meshing` puts new contact nodes on
the exact surface of a ``.geo`` body (a ``.msh`` file has no exact surface: the
refined nodes stay on its facets).  Lengths in m.

gmsh writes its mesh in its own MSH 4.1 format, which MFEM reads, so no
conversion (meshio) is needed on this path: any MSH version gmsh reads works.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import mfem.ser as mfem
import numpy as np

from . import meshing
from ..errors import InputError
from .geo_safety import check_geo_safe

SURFACE_GROUPS = {"bottom": meshing.BOTTOM, "symmetry": meshing.SYMMETRY,
                  "contact": meshing.CONTACT, "free": meshing.FREE}
DEFAULT_REGION = "body"
GMSH_SUFFIXES = (".geo", ".msh")

_REGIONS_ATTR = "_mfemcontact_regions"

def mesh_regions(mesh) -> dict:
    """``{region name: element attribute}`` of a gmsh body (None for other meshes)."""
    return getattr(mesh, _REGIONS_ATTR, None)


class GmshSurfaceGeometry:
    """Exact contact surface of a gmsh model, for :func:`refinement.snap_to_geometry`.

    Valid only while the gmsh model is loaded (inside :func:`open_body`).
    """

    _TAG = 1

    def __init__(self, entities: list[int]):
        self.entities = list(entities)

    def surface_tags(self, attr: int, pts: np.ndarray) -> int:
        return self._TAG if attr == meshing.CONTACT else 0

    def project(self, tags: np.ndarray, X: np.ndarray) -> np.ndarray:
        import gmsh

        X = np.asarray(X, float)
        best = X.copy()
        dist = np.full(len(X), np.inf)
        flat = X.ravel().tolist()
        for tag in self.entities:
            Y = np.asarray(gmsh.model.getClosestPoint(2, tag, flat)[0]).reshape(-1, 3)
            d = np.linalg.norm(Y - X, axis=1)
            closer = d < dist
            best[closer], dist[closer] = Y[closer], d[closer]
        return best


@dataclass
class GmshBody:
    """What :func:`open_body` yields: the MFEM mesh and what was read from gmsh."""

    mesh: "mfem.Mesh"
    regions: dict                  # {name: element attribute}
    surfaces: dict                 # {group name: code attribute}
    geometry: GmshSurfaceGeometry | None  # None for a .msh file
    summit: np.ndarray             # highest point of the contact surface (m)
    parameters: dict = field(default_factory=dict)  # DefineConstant values in effect


def _gmsh_call(field_name, path, fn, *args):
    try:
        return fn(*args)
    except InputError:
        raise
    except Exception as exc:  # gmsh raises a bare Exception with its last error message
        msg = str(exc).strip().splitlines()[-1] if str(exc).strip() else type(exc).__name__
        raise InputError(field_name, str(path), f"gmsh: {msg}") from None


def _declared_parameters() -> dict:
    """{onelab name: value} of the DefineConstant parameters of the loaded model."""
    import gmsh

    out = {}
    for name in gmsh.onelab.getNames():
        if name.startswith(("Gmsh/", "ONELAB/")):
            continue
        v = gmsh.onelab.getNumber(name)
        if len(v):
            out[name] = float(v[0])
    return out


@contextlib.contextmanager
def open_body(path: str | os.PathLike, parameters: dict | None = None, order: int = 1,
              symmetry: bool = True, contact: bool = True, field_name: str = "geometry.file"):
    """Load a ``.geo``/``.msh`` body into MFEM; yields a :class:`GmshBody` (gmsh open inside).

    ``parameters``: ``{name: number}`` for the script's ``DefineConstant`` entries
    (an unknown name is an ``InputError`` listing the script's parameters);
    ``order``: element order of a meshed ``.geo`` (a ``.msh`` keeps its own);
    ``symmetry``: the scene models y >= 0 (a ``symmetry`` group is then required,
    and refused otherwise); ``contact``: a ``contact`` group is required.
    """
    import gmsh

    path = Path(path)
    parameters = dict(parameters or {})
    suffix = path.suffix.lower()
    if suffix not in GMSH_SUFFIXES:
        raise InputError(field_name, str(path), "expected a gmsh file ending in "
                         + ", ".join(GMSH_SUFFIXES))
    if not path.is_file():
        raise InputError(field_name, str(path),
                         "no such file (relative paths are relative to the scene file)")
    if suffix == ".geo":
        check_geo_safe(path, field_name)
    elif parameters:
        raise InputError("geometry.parameters", parameters,
                         "only for a .geo script (a .msh file has no parameters)")
    if gmsh.isInitialized():
        gmsh.finalize()
    gmsh.initialize(readConfigFiles=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        if suffix == ".geo":
            _gmsh_call(field_name, path, gmsh.open, str(path))
            declared = _declared_parameters()
            unknown = sorted(set(parameters) - set(declared))
            if unknown:
                raise InputError(f"geometry.parameters.{unknown[0]}", parameters[unknown[0]],
                                 f"not a DefineConstant parameter of {path.name}; it has: "
                                 + (", ".join(sorted(declared)) or "none"))
            if parameters:
                gmsh.clear()
                for k, v in parameters.items():
                    gmsh.onelab.setNumber(k, [float(v)])
                _gmsh_call(field_name, path, gmsh.open, str(path))
            declared = _declared_parameters()
            _gmsh_call(field_name, path, gmsh.model.mesh.generate, 3)
            if order > 1:
                _gmsh_call(field_name, path, gmsh.model.mesh.setOrder, int(order))
        else:
            _gmsh_call(field_name, path, gmsh.open, str(path))
            declared = {}
        surfaces, regions, contact_entities = _physical_groups(path, symmetry, contact, field_name)
        mesh = _to_mfem(path, field_name)
        _map_attributes(mesh, surfaces, regions)
        _check_mesh(mesh, path, field_name)
        geometry = None
        if suffix == ".geo" and contact_entities:
            geometry = GmshSurfaceGeometry(contact_entities)
        summit = _summit(mesh)
        yield GmshBody(mesh, {n: a for n, (_, a) in regions.items()},
                       {n: SURFACE_GROUPS[n] for n in surfaces}, geometry, summit, declared)
    finally:
        gmsh.finalize()


def _physical_groups(path, symmetry, contact, field_name):
    """Name the physical groups; returns ({surface name: [tags]}, {region: (tag, attr)}, contact entities)."""
    import gmsh

    types = {gmsh.model.mesh.getElementProperties(t)[0] for t in gmsh.model.mesh.getElementTypes(3)}
    if not types:
        raise InputError(field_name, str(path), "the mesh has no volume elements")
    bad = sorted(t for t in types if not t.startswith("Hexahedron"))
    if bad:
        raise InputError(field_name, str(path),
                         f"has {', '.join(bad)} elements; only hexahedra are supported (mesh "
                         "with Recombine + Transfinite, or set Mesh.SubdivisionAlgorithm = 2)")
    surfaces: dict[str, list[int]] = {}
    contact_entities: list[int] = []
    for dim, tag in gmsh.model.getPhysicalGroups(2):
        name = gmsh.model.getPhysicalName(dim, tag) or f"#{tag}"
        if name not in SURFACE_GROUPS:
            raise InputError(f"physical surface {name!r}", str(path),
                             "unknown group name; allowed: " + ", ".join(SURFACE_GROUPS)
                             + " (see mfemcontact.fem.gmsh_body)")
        surfaces.setdefault(name, []).append(tag)
        if name == "contact":
            contact_entities += [int(e) for e in gmsh.model.getEntitiesForPhysicalGroup(dim, tag)]
    required = ["bottom"] + (["contact"] if contact else []) + (["symmetry"] if symmetry else [])
    for name in required:
        if name not in surfaces:
            why = {"bottom": "the supported face", "contact": "the candidate contact surface",
                   "symmetry": "the plane y = 0 of the half model (geometry.symmetry = 'half_y')"}
            raise InputError(f"physical surface {name!r}", str(path),
                             f"missing: the mesh needs a physical surface named '{name}' "
                             f"({why[name]})")
    if "symmetry" in surfaces and not symmetry:
        raise InputError("physical surface 'symmetry'", str(path),
                         "present, but geometry.symmetry = 'none': set 'half_y' or remove it")
    regions: dict[str, tuple[int, int]] = {}
    vols = sorted(gmsh.model.getPhysicalGroups(3), key=lambda p: p[1])
    if not vols:
        tag = gmsh.model.addPhysicalGroup(3, [t for _, t in gmsh.model.getEntities(3)],
                                          name=DEFAULT_REGION)
        vols = [(3, tag)]
    for k, (dim, tag) in enumerate(vols):
        name = gmsh.model.getPhysicalName(dim, tag) or f"#{tag}"
        if name in regions:
            raise InputError(f"physical volume {name!r}", str(path), "name used twice")
        regions[name] = (tag, k + 1)
    # an element in two physical volumes would get one attribute silently
    seen: dict[int, str] = {}
    for name, (tag, _) in regions.items():
        for ent in gmsh.model.getEntitiesForPhysicalGroup(3, tag):
            if int(ent) in seen:
                raise InputError(f"physical volume {name!r}", str(path),
                                 f"shares volume {ent} with {seen[int(ent)]!r}; each volume "
                                 "must be in one region")
            seen[int(ent)] = name
    return surfaces, regions, contact_entities


def _to_mfem(path, field_name):
    """Write the gmsh model's mesh (MSH 4.1) and read it with MFEM."""
    import gmsh

    gmsh.option.setNumber("Mesh.MshFileVersion", 4.1)
    gmsh.option.setNumber("Mesh.Binary", 0)
    gmsh.option.setNumber("Mesh.SaveAll", 0)
    with tempfile.TemporaryDirectory(prefix="mfemcontact-gmsh-") as tmp:
        out = os.path.join(tmp, "body.msh")
        _gmsh_call(field_name, path, gmsh.write, out)
        mesh = mfem.Mesh(out, 1, 1, True)
    return mesh


def _map_attributes(mesh, surfaces, regions):
    """Element attribute gmsh tag -> region number; boundary attribute gmsh tag -> code number."""
    bdr = {}
    for name, tags in surfaces.items():
        for t in tags:
            bdr[t] = SURFACE_GROUPS[name]
    for i in range(mesh.GetNBE()):
        mesh.SetBdrAttribute(i, bdr.get(mesh.GetBdrAttribute(i), meshing.FREE))
    vol = {tag: attr for tag, attr in regions.values()}
    for i in range(mesh.GetNE()):
        mesh.SetAttribute(i, vol.get(mesh.GetAttribute(i), 1))
    mesh.SetAttributes()
    if mesh.GetNodes() is None:
        mesh.SetCurvature(1, False, 3, mfem.Ordering.byVDIM)
    setattr(mesh, _REGIONS_ATTR, {n: a for n, (_, a) in regions.items()})


def _check_mesh(mesh, path, field_name):
    q = meshing.mesh_quality(mesh)
    if not q["min_detJ"] > 0.0:
        ir = mfem.IntRules.Get(mfem.Geometry.CUBE, 1)
        gf = mesh.GetGeometricFactors(ir, mfem.GeometricFactors.DETERMINANTS)
        det = gf.detJ.GetDataArray().reshape(mesh.GetNE(), -1).min(axis=1)
        bad = np.flatnonzero(det <= 0.0)
        which = f"element {int(bad[0])}" if bad.size else "an element"
        raise InputError(field_name, str(path),
                         f"{which} is inverted or degenerate (det J = {q['min_detJ']:.3g} <= 0); "
                         "fix the node order / geometry of the mesh")


def _summit(mesh) -> np.ndarray:
    """Highest node of the contact surface (m); the origin if there is none."""
    nodes = mesh.GetNodes()
    fes = nodes.FESpace()
    data = nodes.GetDataArray()
    nd = fes.GetNDofs()
    X = data.reshape(nd, 3) if fes.GetOrdering() == mfem.Ordering.byVDIM else data.reshape(3, nd).T
    ids = set()
    for i in range(mesh.GetNBE()):
        if mesh.GetBdrAttribute(i) == meshing.CONTACT:
            ids.update(fes.GetBdrElementDofs(i))
    if not ids:
        return np.zeros(3)
    P = X[sorted(ids)]
    return P[np.argmax(P[:, 2])].copy()
