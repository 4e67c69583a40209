"""Geometry snapping and local refinement of the generated meshes (theory.md section 3.3).

- :func:`snap_to_geometry`: boundary nodes back onto the exact surfaces after MFEM refines;
- :func:`refine_near`, :func:`refine_towards_circle`: hanging-node refinement of a ball, or
  of a band around a circle (the loaded disc's edge, the Hertz rim);
- :class:`SurfaceLayer`, :func:`refine_surface_layer`: levels confined to a surface layer
  graded into the depth; :func:`element_levels`, :func:`refine_to_levels`: refinement to
  target levels (what adaptive refinement re-targets, problems/adapt.py);
- :func:`element_sizes`: the longest corner-to-corner edge of each hex.

May import :mod:`mfemcontact.fem.meshing` (the exact geometries) and the errors.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import mfem.ser as mfem

from ..errors import InputError
from .meshing import _LOBATTO, _positive, mesh_geometry

# --------------------------------------------------------------------------
# geometry snapping and local refinement
# --------------------------------------------------------------------------


def _node_view(mesh):
    nodes = mesh.GetNodes()
    if nodes is None:
        mesh.SetCurvature(1, False, 3, mfem.Ordering.byVDIM)
        nodes = mesh.GetNodes()
    fes = nodes.FESpace()
    data = nodes.GetDataArray()
    nd = fes.GetNDofs()
    if fes.GetOrdering() == mfem.Ordering.byVDIM:
        return nodes, fes, data.reshape(nd, 3), False
    return nodes, fes, data.reshape(3, nd).T, True


def snap_to_geometry(mesh: mfem.Mesh, geometry=None) -> float:
    """Project the nodes of curved boundary surfaces back onto the exact geometry.

    Call after ``UniformRefinement`` / ``GeneralRefinement`` (new nodes are
    interpolated from the parent elements, i.e. slightly inside the sphere).
    Cap nodes go radially onto the sphere, lateral nodes onto the cylinder,
    nodes on the cap/shoulder (or loaded-disc) circle onto that circle; flat
    faces stay flat.  On nonconforming meshes the hanging (slave) nodes are
    then reset to the interpolation of their masters (x <- P R x) so the
    geometry stays watertight.  ``geometry`` defaults to the one attached by
    the builder.  Returns the largest node displacement (m).
    """
    geometry = geometry if geometry is not None else mesh_geometry(mesh)
    if geometry is None:
        raise InputError("geometry", None, "a geometry object (the mesh carries none)")
    nodes, fes, X, _ = _node_view(mesh)
    tags = np.zeros(len(X), dtype=np.int64)
    for i in range(mesh.GetNBE()):
        dofs = fes.GetBdrElementDofs(i)
        t = geometry.surface_tags(mesh.GetBdrAttribute(i), X[dofs])
        if t:
            tags[dofs] |= t
    moved = tags != 0
    if not moved.any():
        return 0.0
    old = X.copy()
    X[moved] = geometry.project(tags[moved], X[moved])
    P = fes.GetConformingProlongation()
    if P is not None:
        Rm = fes.GetConformingRestriction()
        xc = mfem.Vector(Rm.Height())
        Rm.Mult(nodes, xc)
        P.Mult(xc, nodes)
    _sync_vertices(mesh, X)
    mesh.NodesUpdated()
    return float(np.max(np.linalg.norm(X - old, axis=1)))


def _sync_vertices(mesh, X):
    """Vertex dofs of an H1 nodal space come first, numbered like the vertices."""
    for i in range(mesh.GetNV()):
        mesh.GetVertexArray(i)[:] = X[i]


def _element_corners(mesh) -> np.ndarray:
    """Physical coordinates (NE, 8, 3) of the hex corners, MFEM tensor order x-fastest."""
    ir = _LOBATTO.Get(mfem.Geometry.CUBE, 1)
    gf = mesh.GetGeometricFactors(ir, mfem.GeometricFactors.COORDINATES)
    ne = mesh.GetNE()
    return gf.X.GetDataArray().copy().reshape(ne, 3, ir.GetNPoints()).transpose(0, 2, 1)


_HEX_EDGES = [(0, 1), (2, 3), (4, 5), (6, 7), (0, 2), (1, 3), (4, 6), (5, 7), (0, 4), (1, 5), (2, 6), (3, 7)]


def element_sizes(mesh) -> np.ndarray:
    """Largest corner-to-corner edge length of each hex (m)."""
    C = _element_corners(mesh)
    e = np.array(_HEX_EDGES)
    return np.linalg.norm(C[:, e[:, 1]] - C[:, e[:, 0]], axis=2).max(axis=1)


def refine_near(
    mesh: mfem.Mesh,
    center,
    radius: float,
    target_size: float,
    nonconforming: bool = True,
    geometry=None,
    nc_limit: int = 1,
    max_passes: int = 10,
) -> int:
    """Refine (in place) elements meeting the ball (center, radius) until their size <= target_size.

    Size = longest corner-to-corner edge (m).  ``nonconforming``: MFEM
    hanging-node refinement (``EnsureNCMesh`` + ``GeneralRefinement``, at most
    ``nc_limit`` levels between neighbours); otherwise conforming uniform
    refinement of the whole mesh (MFEM cannot refine hexes locally and
    conformingly).  Boundary nodes are re-snapped to the exact geometry after
    each pass.  Returns the number of passes made.
    """
    center = np.asarray(center, float).reshape(3)
    radius = _positive("radius", radius)
    target = _positive("target_size", target_size)
    geometry = geometry if geometry is not None else mesh_geometry(mesh)
    if nonconforming:
        mesh.EnsureNCMesh()
    passes = 0
    for _ in range(max_passes):
        mesh.NodesUpdated()
        C = _element_corners(mesh)
        lo, hi = C.min(axis=1), C.max(axis=1)
        dist = np.linalg.norm(np.maximum(0.0, np.maximum(lo - center, center - hi)), axis=1)
        size = element_sizes(mesh)
        marked = np.nonzero((dist <= radius) & (size > target * (1.0 + 1e-9)))[0]
        if len(marked) == 0:
            break
        if nonconforming:
            mesh.GeneralRefinement(mfem.intArray([int(i) for i in marked]), 1, int(nc_limit))
        else:
            mesh.UniformRefinement()
        passes += 1
        if geometry is not None:
            snap_to_geometry(mesh, geometry)
    mesh.NodesUpdated()
    return passes


def refine_towards_circle(mesh, radius: float, size: float, band: float, graded: bool = True,
                          max_passes: int = 8) -> int:
    """Hanging-node refinement (in place) of the elements near the circle rho = radius, z = 0.

    The distance of an element to the circle is the smallest distance of its
    corners minus half its size (longest corner-to-corner edge).  Each pass
    refines (isotropically, at most one level between neighbours) every
    element within ``band`` of the circle whose size exceeds ``size``
    (``graded = False``: a band of uniform size, for a rim that moves inside
    it) or max(``size``, its distance) (``graded = True``: towards a fixed
    singular edge).  Elements cut from a parent of about ``size`` can stay
    slightly above it and are cut once more, so the elements touching the
    circle end at about ``size``/2 or ``size``.  Boundary nodes are snapped
    back onto the exact geometry after every pass.  Returns the number of
    passes.  Used for the loaded disc's edge of the half-space and the Hertz
    rim band of the sphere (``discretisation.rim_band``).
    """
    radius, size = _positive("radius", radius), _positive("size", size)
    geom = mesh_geometry(mesh)
    mesh.EnsureNCMesh()
    passes = 0
    for _ in range(max_passes):
        mesh.NodesUpdated()
        C = _element_corners(mesh)
        h = element_sizes(mesh)
        d = np.hypot(np.hypot(C[..., 0], C[..., 1]) - radius, C[..., 2]).min(axis=1)
        d = np.maximum(0.0, d - 0.5 * h)
        limit = np.maximum(size, d) if graded else size
        marked = np.flatnonzero((d <= band) & (h > limit * (1.0 + 1e-9)))
        if marked.size == 0:
            break
        mesh.GeneralRefinement(mfem.intArray([int(i) for i in marked]), 1, 1)
        passes += 1
        if geom is not None:
            snap_to_geometry(mesh, geom)
    mesh.NodesUpdated()
    return passes


@dataclass(frozen=True)
class SurfaceLayer:
    """Target refinement levels of a surface layer graded into the depth (lengths in m).

    Level k = 1..``levels`` is wanted on the zone Z_k: the elements whose corners
    reach the cylinder rho <= ``region`` and whose shallowest corner lies less
    than (``depth_layers`` - 1/2) s_k below the top surface (depth =
    top_height(rho) - z), with s_k = ``size`` 2^(levels - k) the size level k
    makes from a base of ``size`` 2^levels.  The last level is wanted, instead
    of the whole cylinder, on the band ``band`` = (rho_in, rho_out) (cut at
    ``region``) when given.  The zones are nested, so an element's target level
    is the number of zones it meets: ``depth_layers`` (rounded up to even)
    layers of the finest size under the surface, then half as many of each
    coarser size (below the finest layer an element's size is about
    2 / ``depth_layers`` times its depth).  The refined volume grows as the
    refined area (h^-2), where the refined ball of :func:`refine_near` grows as
    its volume (h^-3).  The first ``bulk_levels`` levels are not confined to the
    layer: they refine everything under the disc down to the depth ``region``, so
    that the bulk under the contact (the Hertz field, with its subsurface stress peak
    at about half the contact radius) is resolved at size 2^(levels - bulk_levels) h
    whatever the layer does.
    """

    size: float
    levels: int
    region: float
    depth_layers: int
    band: tuple[float, float] | None = None
    bulk_levels: int = 0

    def __post_init__(self):
        _positive("size", self.size)
        _positive("region", self.region)
        if int(self.depth_layers) < 1:
            raise InputError("depth_layers", self.depth_layers, "an integer >= 1")
        if not 0 <= int(self.bulk_levels) <= int(self.levels):
            raise InputError("bulk_levels", self.bulk_levels, f"an integer in [0, levels = {self.levels}]")

    def zone(self, k: int, extent: tuple, band=None) -> np.ndarray:
        """Elements meeting Z_k, from their :func:`radial_extent_and_depth`; ``band``
        replaces the cylinder if given."""
        lo, hi, depth = extent
        inside = lo <= self.region
        if band is not None:
            inside &= (hi >= band[0]) & (lo <= min(band[1], self.region))
        if k <= int(self.bulk_levels):  # the bulk under the contact: as deep as the region is wide
            return inside & (depth < self.region)
        return inside & (depth < self.layer_depth(self.size * 2.0 ** (int(self.levels) - k)))

    def layer_depth(self, size: float) -> float:
        """Depth (m) of the zone of the level that makes elements of ``size``."""
        return (int(self.depth_layers) - 0.5) * size

    def target_levels(self, corners: np.ndarray, geometry) -> np.ndarray:
        """Wanted level of each element (0 = the base mesh)."""
        L = int(self.levels)
        extent = radial_extent_and_depth(corners, geometry)
        t = np.zeros(len(corners), dtype=np.int64)
        for k in range(1, L + 1):
            t += self.zone(k, extent, self.band if k == L else None)
        return t


def radial_extent_and_depth(corners: np.ndarray, geometry) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per element (corners (NE, 8, 3)): the smallest and largest corner distance from the
    axis and the depth of the shallowest corner below the top surface (m)."""
    rho = np.hypot(corners[..., 0], corners[..., 1])
    depth = (geometry.top_height(rho) - corners[..., 2]).min(axis=1)
    return rho.min(axis=1), rho.max(axis=1), depth


def element_levels(mesh) -> np.ndarray:
    """Refinement level of each element below its root in the base mesh (0 if conforming)."""
    nc = mesh.ncmesh
    if nc is None:
        return np.zeros(mesh.GetNE(), dtype=np.int64)
    return np.array([nc.GetElementDepth(i) for i in range(mesh.GetNE())], dtype=np.int64)


def refine_to_levels(mesh, target: Callable, geometry=None, max_passes: int = 16,
                     after_pass: Callable | None = None) -> list[int]:
    """Hanging-node refinement (in place) until every element reaches ``target(corners)``.

    Each pass bisects (isotropically, at most one level between neighbours) the
    elements whose level (:func:`element_levels`) is below the target of the
    element, calls ``after_pass()`` (fields that follow the mesh update there), and
    snaps the boundary nodes to the exact geometry.  Returns the number of elements
    marked in each pass.
    """
    geom = geometry if geometry is not None else mesh_geometry(mesh)
    mesh.EnsureNCMesh()
    marked_per_pass = []
    for _ in range(max_passes):
        mesh.NodesUpdated()
        marked = np.flatnonzero(element_levels(mesh) < target(_element_corners(mesh)))
        if marked.size == 0:
            break
        marked_per_pass.append(int(marked.size))
        mesh.GeneralRefinement(mfem.intArray([int(i) for i in marked]), 1, 1)
        if after_pass is not None:
            after_pass()
        if geom is not None:
            snap_to_geometry(mesh, geom)
    mesh.NodesUpdated()
    return marked_per_pass


def refine_surface_layer(mesh, size: float, levels: int, region: float, depth_layers: int,
                         band: tuple[float, float] | None = None, geometry=None,
                         bulk_levels: int = 0) -> list[int]:
    """Hanging-node refinement (in place) to the :class:`SurfaceLayer` of these parameters,
    from a base mesh of ``size`` 2^levels near the axis; returns the elements marked per pass."""
    rule = SurfaceLayer(size, int(levels), region, int(depth_layers), band, int(bulk_levels))
    geom = geometry if geometry is not None else mesh_geometry(mesh)
    if geom is None or not hasattr(geom, "top_height"):
        raise InputError("geometry", geom, "a body with a top surface (sphere cap)")
    return refine_to_levels(mesh, lambda C: rule.target_levels(C, geom), geom)
