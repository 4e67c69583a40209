"""Sample geometries as serial MFEM hexahedral meshes (SI units, metres).

Every mesh is built the same way (see ``docs/meshing.md``): a straight-sided
*logical* hex mesh with a structured "butterfly" (O-grid) topology of the disc
-- an inner square surrounded by rings, no degenerate elements on the axis --
extruded in layers, whose nodes are then moved by an exact, element-wise smooth
analytic map onto the physical body.  The map is applied to the vertices and
to every high-order node of ``mesh.SetCurvature(order)``, so order >= 2 meshes
are curved and their boundary nodes lie exactly on the sphere / cylinder.

All meshes carry a nodal ``GridFunction`` (``mesh.GetNodes()``, H1, ordering
``byVDIM``), also at order 1: MFEM's nonconforming refinement takes the new
node positions from it (without Nodes it uses a private vertex copy inside the
NCMesh and silently discards vertex edits), so :func:`mfemcontact.fem.refinement.snap_to_geometry` can
move boundary nodes back onto the exact surfaces after refinement.

Boundary attributes, the same numbers for every geometry:

====  ==========================================================
1     bottom (clamped, or the rigid translation w)
2     symmetry plane y = 0 (half models only)
3     candidate contact surface (cap, loaded disc, box top)
4     other free surface
5     truncation boundary of the half-space (lateral + bottom)
====  ==========================================================

Element attribute is 1 everywhere.
"""

from __future__ import annotations

import hashlib
import inspect
import json
import math
import os
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import mfem.ser as mfem

from ..errors import InputError

BOTTOM = 1
SYMMETRY = 2
CONTACT = 3
FREE = 4
TRUNCATION = 5

#: sha256 of this module's source: part of the :func:`cached_mesh` key, so any change of the
#: mesher invalidates the cached files (no version constant to bump by hand)
MESHER_SOURCE_DIGEST = hashlib.sha256(Path(__file__).read_bytes()).hexdigest()

_GEOM_ATTR = "_mfemcontact_geometry"

# PyMFEM quirk: a rule obtained from a temporary IntegrationRules dies with it
# (GetNPoints() -> 0, garbage points), so keep the Gauss-Lobatto table alive.
_LOBATTO = mfem.IntegrationRules(0, mfem.Quadrature1D.GaussLobatto)

# surface tags used by the snapping (bit flags per boundary node)
_SPHERE, _CYLINDER, _PLANE_EDGE_OUT, _PLANE_EDGE_IN = 1, 2, 4, 8


# --------------------------------------------------------------------------
# exact geometries
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class SphereCapGeometry:
    """Cylinder (radius, height) topped by a spherical cap; summit at the origin.

    Frame: summit at z = 0, the rigid plane is z = 0 with the body below it;
    cylinder top face (shoulder) at z = -cap_height, bottom face at
    z = -(cylinder_height + cap_height).  The sphere centre is (0, 0, -R).
    Lengths in m.
    """

    cylinder_radius: float
    cylinder_height: float
    cap_radius: float
    cap_height: float
    half: bool = True
    kind: str = "sphere_cap"

    @property
    def cap_base_radius(self) -> float:
        """Radius of the cap/shoulder circle sqrt(2 R h - h^2) (m)."""
        R, h = self.cap_radius, self.cap_height
        return math.sqrt(2.0 * R * h - h * h)

    @property
    def z_summit(self) -> float:
        return 0.0

    @property
    def z_shoulder(self) -> float:
        return -self.cap_height

    @property
    def z_bottom(self) -> float:
        return -(self.cylinder_height + self.cap_height)

    @property
    def sphere_center(self) -> np.ndarray:
        return np.array([0.0, 0.0, -self.cap_radius])

    def top_height(self, rho):
        """z of the top surface at distance rho from the axis (m)."""
        rho = np.asarray(rho, dtype=float)
        R, a = self.cap_radius, self.cap_base_radius
        cap = np.sqrt(np.maximum(R * R - np.minimum(rho, a) ** 2, 0.0)) - R
        return np.where(rho < a, cap, -self.cap_height)

    def exact_volume(self) -> float:
        Rc, H, R, h = self.cylinder_radius, self.cylinder_height, self.cap_radius, self.cap_height
        v = math.pi * Rc**2 * H + math.pi * h * h * (3.0 * R - h) / 3.0
        return 0.5 * v if self.half else v

    def exact_boundary_areas(self) -> dict:
        """{boundary attribute: exact area (m^2)}."""
        Rc, H, R, h = self.cylinder_radius, self.cylinder_height, self.cap_radius, self.cap_height
        a = self.cap_base_radius
        f = 0.5 if self.half else 1.0
        areas = {
            BOTTOM: f * math.pi * Rc**2,
            CONTACT: f * 2.0 * math.pi * R * h,
            FREE: f * (math.pi * (Rc**2 - a**2) + 2.0 * math.pi * Rc * H),
        }
        if self.half:
            segment = R * R * math.acos((R - h) / R) - (R - h) * a
            areas[SYMMETRY] = 2.0 * Rc * H + segment
        return areas

    def surface_tags(self, attr: int, pts: np.ndarray) -> int:
        """Curved-surface tag of a boundary face from its attribute and node coordinates."""
        if attr == CONTACT:
            return _SPHERE
        if attr == FREE:
            if np.all(np.abs(pts[:, 2] - self.z_shoulder) < 1e-9 * self.cylinder_height):
                return _PLANE_EDGE_OUT  # shoulder: flat, but borders the cap circle
            return _CYLINDER
        return 0

    def project(self, tags: np.ndarray, X: np.ndarray) -> np.ndarray:
        """Move points carrying curved-surface tags onto the exact surfaces."""
        X = X.copy()
        C = self.sphere_center
        R, a, Rc = self.cap_radius, self.cap_base_radius, self.cylinder_radius
        sph = (tags & _SPHERE) != 0
        edge = sph & ((tags & _PLANE_EDGE_OUT) != 0)
        sph &= ~edge
        if sph.any():
            d = X[sph] - C
            X[sph] = C + R * d / np.linalg.norm(d, axis=1)[:, None]
        if edge.any():
            _to_circle(X, edge, a, self.z_shoulder)
        cyl = (tags & _CYLINDER) != 0
        if cyl.any():
            _to_cylinder(X, cyl, Rc)
        return X


@dataclass(frozen=True)
class HalfspaceGeometry:
    """Truncated half-space: cylinder of radius, height; top face z = 0, body z <= 0.

    The loaded disc r <= load_radius on z = 0 is attribute 3.  Lengths in m.
    """

    load_radius: float
    radius: float
    height: float
    half: bool = True
    kind: str = "halfspace_cylinder"

    def exact_volume(self) -> float:
        v = math.pi * self.radius**2 * self.height
        return 0.5 * v if self.half else v

    def exact_boundary_areas(self) -> dict:
        r, Rt, Ht = self.load_radius, self.radius, self.height
        f = 0.5 if self.half else 1.0
        areas = {
            CONTACT: f * math.pi * r * r,
            FREE: f * math.pi * (Rt * Rt - r * r),
            TRUNCATION: f * (2.0 * math.pi * Rt * Ht + math.pi * Rt * Rt),
        }
        if self.half:
            areas[SYMMETRY] = 2.0 * Rt * Ht
        return areas

    def surface_tags(self, attr: int, pts: np.ndarray) -> int:
        if attr == CONTACT:
            return _PLANE_EDGE_IN
        if attr == FREE:
            return _PLANE_EDGE_OUT
        if attr == TRUNCATION:
            if np.all(np.abs(pts[:, 2] + self.height) < 1e-9 * self.height):
                return 0
            return _CYLINDER
        return 0

    def project(self, tags: np.ndarray, X: np.ndarray) -> np.ndarray:
        X = X.copy()
        edge = ((tags & _PLANE_EDGE_IN) != 0) & ((tags & _PLANE_EDGE_OUT) != 0)
        if edge.any():
            _to_circle(X, edge, self.load_radius, 0.0)
        cyl = (tags & _CYLINDER) != 0
        if cyl.any():
            _to_cylinder(X, cyl, self.radius)
        return X


@dataclass(frozen=True)
class BoxGeometry:
    """Box 0 <= x <= lx, 0 <= y <= ly, 0 <= z <= lz (m); all faces flat."""

    lx: float
    ly: float
    lz: float
    kind: str = "box"

    def exact_volume(self) -> float:
        return self.lx * self.ly * self.lz

    def exact_boundary_areas(self) -> dict:
        lx, ly, lz = self.lx, self.ly, self.lz
        return {BOTTOM: lx * ly, CONTACT: lx * ly, FREE: 2.0 * (lx + ly) * lz}

    def surface_tags(self, attr: int, pts: np.ndarray) -> int:
        return 0

    def project(self, tags: np.ndarray, X: np.ndarray) -> np.ndarray:
        return X.copy()


def _to_circle(X, mask, radius, z):
    rho = np.hypot(X[mask, 0], X[mask, 1])
    X[mask, 0] *= radius / rho
    X[mask, 1] *= radius / rho
    X[mask, 2] = z


def _to_cylinder(X, mask, radius):
    rho = np.hypot(X[mask, 0], X[mask, 1])
    X[mask, 0] *= radius / rho
    X[mask, 1] *= radius / rho


def mesh_geometry(mesh: mfem.Mesh):
    """The exact geometry attached to a mesh by the builders (or None)."""
    return getattr(mesh, _GEOM_ATTR, None)


def _attach(mesh, geometry):
    setattr(mesh, _GEOM_ATTR, geometry)
    return mesh


# --------------------------------------------------------------------------
# structured butterfly construction
# --------------------------------------------------------------------------


def _equidistribute(r0: float, r1: float, spacing: Callable, n_min: int = 1) -> np.ndarray:
    """Points r0 < ... < r1 whose gaps follow the spacing function (n >= n_min gaps)."""
    rr = np.linspace(r0, r1, 4001)
    dens = 1.0 / spacing(rr)
    phi = np.concatenate([[0.0], np.cumsum(0.5 * (dens[1:] + dens[:-1]) * np.diff(rr))])
    n = max(n_min, int(math.ceil(phi[-1] - 1e-6)))  # gaps never exceed spacing()
    pts = np.interp(np.linspace(0.0, phi[-1], n + 1), phi, rr)
    pts[0], pts[-1] = r0, r1
    return pts


@dataclass
class _Butterfly:
    """Logical butterfly mesh of the (half) disc and its map to the physical disc.

    Logical plane: inner square max(|xi|, |eta|) <= 1 (eta >= 0 for the half
    model), ring k (k = 0..M) on the square of "square radius" s = 1 + k.
    Physical: the inner square is scaled by b = radii[0]; rings 1..n_blend
    are transfinite blends along straight lines from the square edge point
    b q to the circle point radii[n_blend] (cos th, sin th) (equal-angle
    parametrisation th(q)), placed so that the ring crosses the axes at
    radii[k]; rings from n_blend on are exact circles of radius radii[k].
    """

    N: int
    half: bool
    radii: np.ndarray  # radii[0] = b (inner square half-width), top face
    n_blend: int
    radii_deep: np.ndarray | None = None  # same count, used at depth (coarser core)

    def with_deep_core(self) -> "_Butterfly":
        """Deep radii: core, transition and outer rings of about equal spacing."""
        M, N, k, Ro = self.M, self.N, self.n_blend, self.radii[-1]
        bd = Ro / (1.8 + 2.0 * (M - k) / N)
        bd = max(bd, self.radii[0])
        rk = max(1.8 * bd, self.radii[k])
        self.radii_deep = np.concatenate([np.linspace(bd, rk, k + 1), np.linspace(rk, Ro, M - k + 1)[1:]])
        return self

    @property
    def M(self) -> int:
        return len(self.radii) - 1

    def logical(self):
        """Vertices (nv, 2), CCW quads (nq, 4), quad ring index (nq,), boundary edges."""
        N, M, half = self.N, self.M, self.half
        ny = N // 2 if half else N
        gi, gj = np.meshgrid(np.arange(N + 1), np.arange(ny + 1), indexing="xy")
        xi = -1.0 + 2.0 * gi / N
        eta = (2.0 * gj / N) if half else (-1.0 + 2.0 * gj / N)
        pts = [np.column_stack([xi.ravel(), eta.ravel()])]

        def vid(i, j):
            return j * (N + 1) + i

        quads = [
            [vid(i, j), vid(i + 1, j), vid(i + 1, j + 1), vid(i, j + 1)]
            for j in range(ny)
            for i in range(N)
        ]
        ring = [0] * len(quads)
        # inner-square perimeter, CCW
        if half:
            per = (
                [vid(N, j) for j in range(0, ny + 1)]
                + [vid(i, ny) for i in range(N - 1, -1, -1)]
                + [vid(0, j) for j in range(ny - 1, -1, -1)]
            )
        else:
            per = (
                [vid(N, j) for j in range(0, N)]
                + [vid(i, N) for i in range(N, 0, -1)]
                + [vid(0, j) for j in range(N, 0, -1)]
                + [vid(i, 0) for i in range(0, N)]
            )
        per = np.array(per)
        q = pts[0][per]
        nv = len(pts[0])
        nper = len(per)
        nseg = nper - 1 if half else nper
        ring_ids = [per]
        for k in range(1, M + 1):
            pts.append((1.0 + k) * q)
            ring_ids.append(nv + np.arange(nper))
            nv += nper
        for k in range(1, M + 1):
            a, c = ring_ids[k - 1], ring_ids[k]
            for j in range(nseg):
                jn = (j + 1) % nper
                quads.append([a[j], c[j], c[jn], a[jn]])
                ring.append(k)
        pts = np.vstack(pts)
        quads = np.array(quads, dtype=np.int64)
        # orientation check (CCW)
        p = pts[quads]
        area = 0.5 * np.sum(p[:, :, 0] * np.roll(p[:, :, 1], -1, 1) - np.roll(p[:, :, 0], -1, 1) * p[:, :, 1], 1)
        quads[area < 0] = quads[area < 0][:, ::-1]
        # boundary edges: outer ring, symmetry plane
        outer = [(ring_ids[M][j], ring_ids[M][(j + 1) % nper]) for j in range(nseg)]
        sym = []
        if half:
            sym += [(vid(i, 0), vid(i + 1, 0)) for i in range(N)]
            for k in range(1, M + 1):
                sym.append((ring_ids[k - 1][0], ring_ids[k][0]))
                sym.append((ring_ids[k - 1][-1], ring_ids[k][-1]))
        return pts, quads, np.array(ring), outer, sym

    def map(self, xi, eta, beta=0.0):
        """Physical (x, y) of logical points (arrays); beta in [0, 1] per point
        blends the ring radii from ``radii`` (0) to ``radii_deep`` (1)."""
        xi = np.asarray(xi, float)
        eta = np.asarray(eta, float)
        beta = np.broadcast_to(np.asarray(beta, float), xi.shape)
        knots = 1.0 + np.arange(self.M + 1)
        deep = self.radii if self.radii_deep is None else self.radii_deep
        b = (1.0 - beta) * self.radii[0] + beta * deep[0]
        s = np.maximum(np.abs(xi), np.abs(eta))
        X = b * xi
        Y = b * eta
        out = s > 1.0
        if np.any(out):
            so, xo, yo, bo, bb = s[out], xi[out], eta[out], beta[out], b[out]
            qx, qy = xo / so, yo / so
            horiz = np.abs(xo) >= np.abs(yo)
            th = np.where(
                horiz,
                np.where(xo > 0, 0.25 * np.pi * qy, np.pi - 0.25 * np.pi * qy),
                np.where(yo > 0, 0.5 * np.pi - 0.25 * np.pi * qx, -0.5 * np.pi + 0.25 * np.pi * qx),
            )
            cx, cy = np.cos(th), np.sin(th)
            r = (1.0 - bo) * np.interp(so, knots, self.radii) + bo * np.interp(so, knots, deep)
            k = self.n_blend
            rk = (1.0 - bo) * self.radii[k] + bo * deep[k]
            t = np.clip((r - bb) / (rk - bb), 0.0, 1.0)
            blend = so < 1.0 + k
            X[out] = np.where(blend, (1.0 - t) * bb * qx + t * rk * cx, r * cx)
            Y[out] = np.where(blend, (1.0 - t) * bb * qy + t * rk * cy, r * cy)
            if self.half:
                Y[out] = np.where(np.abs(yo) < 1e-14, 0.0, Y[out])
        return X, Y


def _layers(height: float, spacing: Callable) -> np.ndarray:
    """Layer fractions G_k (k = 0..n_z, bottom 0 to top 1) with depth spacing(d)."""
    depth = _equidistribute(0.0, height, spacing, n_min=1)
    return np.sort(1.0 - depth / height)


def _build(
    *,
    bfly: _Butterfly,
    fractions: np.ndarray,
    weight: Callable,
    z_top: Callable,
    z_bottom: float,
    contact_ring: int,
    lateral_attr: int,
    bottom_attr: int,
    order: int,
    deep_profile: str = "linear",
) -> mfem.Mesh:
    """Extrude the logical butterfly, set attributes, map vertices and nodes."""
    pts2, quads, qring, outer, sym = bfly.logical()
    nz = len(fractions) - 1
    nv2 = len(pts2)
    zeta = np.arange(nz + 1) / nz

    nv, ne = nv2 * (nz + 1), len(quads) * nz
    bdr = []
    for qd, k in zip(quads, qring):
        bdr.append(([qd[0], qd[3], qd[2], qd[1]], 0, bottom_attr))
        bdr.append((list(qd), nz, CONTACT if k <= contact_ring else FREE))
    for edges, attr in ((outer, lateral_attr), (sym, SYMMETRY)):
        for v0, v1 in edges:
            for layer in range(nz):
                bdr.append(([v0, v1, v1 + nv2, v0 + nv2], layer, attr))

    mesh = mfem.Mesh(3, nv, ne, len(bdr), 3)
    for layer in range(nz + 1):
        for x, y in pts2:
            mesh.AddVertex(float(x), float(y), float(zeta[layer]))
    for layer in range(nz):
        off, up = layer * nv2, (layer + 1) * nv2
        for qd in quads:
            a, b, c, d = (int(v) for v in qd)
            mesh.AddHex(a + off, b + off, c + off, d + off, a + up, b + up, c + up, d + up, 1)
    for vs, layer, attr in bdr:
        off = layer * nv2
        mesh.AddBdrQuad(*(int(v) + off for v in vs), attr)
    mesh.FinalizeHexMesh(1, 0, True)

    # lateral coarsening with depth: the ring radii move from the graded top
    # radii to the deep (uniform) radii at the bottom as beta(x), x the depth
    # fraction on the axis; beta(0) = 0 keeps the top face exact.  "linear"
    # suits the squat cap with a large contact region, "quadratic" (fans out
    # faster below the top) the deep half-space (chosen by measured aspect
    # ratios); "none" keeps vertical columns.
    def beta(zl):
        x = 1.0 - np.interp(zl, zeta, fractions)
        if deep_profile == "linear":
            return x
        if deep_profile == "quadratic":
            return x * (2.0 - x)
        return np.zeros_like(x)

    def phys(L):
        X, Y = bfly.map(L[:, 0], L[:, 1], beta(L[:, 2]))
        # the vertical distribution is a function of the column (its top-face
        # radius), never of the depth-dependent radius: keeps z monotone in zeta
        X0, Y0 = bfly.map(L[:, 0], L[:, 1], 0.0)
        rho0 = np.hypot(X0, Y0)
        G = np.interp(L[:, 2], zeta, fractions)
        w = weight(rho0)
        F = (1.0 - w) * G + w * L[:, 2]
        Z = z_bottom + (z_top(rho0) - z_bottom) * F
        return np.column_stack([X, Y, Z])

    mesh.SetCurvature(order, False, 3, mfem.Ordering.byVDIM)
    nodes = mesh.GetNodes().GetDataArray()
    L = nodes.reshape(-1, 3).copy()
    nodes[:] = phys(L).ravel()
    nvm = mesh.GetNV()
    V = phys(np.array([mesh.GetVertexArray(i) for i in range(nvm)]))
    for i in range(nvm):  # keep vertices consistent with the nodes
        mesh.GetVertexArray(i)[:] = V[i]
    mesh.NodesUpdated()
    return mesh


def _grading_weight(r0: float, r1: float) -> Callable:
    """Blend weight w(rho) of the uniform layers: smoothstep from 0 at r0 to 1 at r1.

    Spreading the blend over the whole radius keeps the layer surfaces gently
    sloped (|dz/drho| < 0.5 or so); a quick blend shears the elements badly.
    """

    def w(rho):
        t = np.clip((np.asarray(rho, float) - r0) / (r1 - r0), 0.0, 1.0)
        return t * t * (3.0 - 2.0 * t)

    return w


def _positive(name, value):
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise InputError(name, value, "a positive finite number (m)")
    return float(value)


def _check_order(order):
    if not (isinstance(order, (int, np.integer)) and 1 <= int(order) <= 8):
        raise InputError("order", order, "an integer from 1 to 8")
    return int(order)


def _even(n: float) -> int:
    n = max(4, int(math.ceil(n - 1e-9)))
    return n + (n % 2)


# --------------------------------------------------------------------------
# public builders
# --------------------------------------------------------------------------


def sphere_cap_mesh(
    cylinder_radius: float = 15e-3,
    cylinder_height: float = 6e-3,
    cap_radius: float = 9.42e-3,
    cap_height: float = 2e-3,
    element_size: float = 1.5e-3,
    contact_element_size: float | None = None,
    contact_region_radius: float | None = None,
    half: bool = True,
    order: int = 1,
    growth: float = 1.25,
) -> mfem.Mesh:
    """Hex mesh of the PDMS sample (theory.md section 1): cylinder topped by a spherical cap.

    Frame: summit at the origin, body in z <= 0 (the rigid plane is z = 0),
    shoulder (cylinder top) at z = -cap_height, bottom at
    z = -(cylinder_height + cap_height); half model y >= 0 when ``half``.
    Attributes: 1 bottom, 2 y = 0, 3 the whole cap surface (rho <= cap base
    radius), 4 shoulder + lateral surface.

    Sizes (m): ``contact_element_size`` (default element_size / 4) for
    rho <= ``contact_region_radius`` (default 2.5 mm, covers
    candidate_contact_region_radius for all loads of theory.md section 1) both in plane and in
    the top layer, growing by ``growth`` per element to ``element_size``.
    ``order`` >= 2 gives curved elements with nodes on the exact surfaces.
    The exact geometry is attached (see :func:`mesh_geometry`).
    """
    Rc = _positive("cylinder_radius", cylinder_radius)
    H = _positive("cylinder_height", cylinder_height)
    R = _positive("cap_radius", cap_radius)
    h = _positive("cap_height", cap_height)
    hc = _positive("element_size", element_size)
    hf = _positive("contact_element_size", element_size / 4.0 if contact_element_size is None else contact_element_size)
    c = _positive("contact_region_radius", 2.5e-3 if contact_region_radius is None else contact_region_radius)
    order = _check_order(order)
    if not (isinstance(growth, (int, float)) and 1.0 < growth <= 2.0):
        raise InputError("growth", growth, "a number in (1, 2]")
    if h >= R:
        raise InputError("cap_height", cap_height, f"less than cap_radius = {R} (a cap, not more than a hemisphere)")
    geom = SphereCapGeometry(Rc, H, R, h, bool(half))
    a = geom.cap_base_radius
    if a >= 0.95 * Rc:
        raise InputError("cylinder_radius", cylinder_radius, f"larger than the cap base radius {a:.6g} m / 0.95")
    hf = min(hf, hc)
    if c >= Rc:
        raise InputError("contact_region_radius", contact_region_radius, f"less than cylinder_radius = {Rc}")

    # Either (a) the contact region fits in the inner square of uniform
    # spacing <= hf, which blends into the cap circle a: vertical columns, no
    # lateral coarsening with depth (best elements, the default); or (b) for
    # a large region the inner square blends into the exact circle c, rings
    # of spacing hf follow, and the core widens linearly with depth.
    Nc = math.pi * Rc / (2.0 * hc)  # circumferential spacing <= hc on the rim
    if c <= a / 1.8:
        N = _even(max(2.0 * c / hf, Nc))
        b = min(N * hf / 2.0, a / 1.8)
        k1, profile = a, "none"
    else:
        N = _even(max(math.pi * c / (2.0 * hf), Nc))
        k1, profile = min(c, a), "linear"
        b = min(N * hf / 2.0, k1 / 1.8)

    def spacing(r):
        r = np.asarray(r, float)
        d = np.where(r <= c, hf, np.minimum(hc, hf + (growth - 1.0) * (r - c)))
        return np.minimum(d, 2.0 * math.pi * np.maximum(r, b) / (2.0 * N))

    knots = [b, k1] + ([a] if a > k1 * (1.0 + 1e-9) else []) + [Rc]
    radii = [np.array([b])]
    for lo, hi in zip(knots[:-1], knots[1:]):
        radii.append(_equidistribute(lo, hi, spacing, n_min=2 if lo == b else 1)[1:])
    radii = np.concatenate(radii)
    n_blend = len(radii[radii <= k1 * (1.0 + 1e-12)]) - 1
    k_cap = int(np.argmin(np.abs(radii - a)))
    bfly = _Butterfly(N, bool(half), radii, n_blend=n_blend).with_deep_core()

    Htot = H + h

    # layers: hf at the top (plateau over the first hf), growing to at most
    # min(hc, 4 hf) -- the columns under the contact stay hf wide to the bottom
    hz = min(hc, 4.0 * hf)

    def depth_spacing(d):
        return np.minimum(hz, hf + (growth - 1.0) * np.maximum(np.asarray(d, float) - hf, 0.0))

    fractions = _layers(Htot, depth_spacing)
    mesh = _build(
        bfly=bfly,
        fractions=fractions,
        weight=_grading_weight(c, Rc),
        z_top=geom.top_height,
        z_bottom=geom.z_bottom,
        contact_ring=k_cap,
        lateral_attr=FREE,
        bottom_attr=BOTTOM,
        order=order,
        deep_profile=profile,
    )
    return _attach(mesh, geom)


def halfspace_cylinder_mesh(
    load_radius: float = 1.0e-3,
    radius_factor: float = 20.0,
    height_factor: float = 20.0,
    element_size_at_load: float | None = None,
    growth: float = 1.25,
    half: bool = True,
    order: int = 1,
    refinement: float = 1.0,
    element_size_far: float | None = None,
) -> mfem.Mesh:
    """Hex mesh of the truncated half-space of theory.md section 7.

    Cylinder of radius radius_factor * r and height height_factor * r, top
    face z = 0, body z <= 0, half model y >= 0 when ``half``.  Attributes:
    2 y = 0, 3 loaded disc rho <= load_radius on z = 0, 4 rest of the top face,
    5 lateral + bottom (truncation).  Size ``element_size_at_load`` (default
    r / 8) on the disc and in the top layer, growing by ``growth`` per element
    away from the disc (radially and in depth).  ``refinement`` divides every
    size (2 -> about 8x the elements).  Sizes stop growing at
    ``element_size_far`` (default 2.5 r).
    """
    r = _positive("load_radius", load_radius)
    Rt = r * _positive("radius_factor", radius_factor)
    Ht = r * _positive("height_factor", height_factor)
    ref = _positive("refinement", refinement)
    h0 = _positive("element_size_at_load", r / 8.0 if element_size_at_load is None else element_size_at_load) / ref
    order = _check_order(order)
    if not (isinstance(growth, (int, float)) and 1.0 < growth <= 2.0):
        raise InputError("growth", growth, "a number in (1, 2]")
    if Rt <= 2.0 * r:
        raise InputError("radius_factor", radius_factor, "larger than 2")
    hmax = _positive("element_size_far", 2.5 * r if element_size_far is None else element_size_far) / ref
    slope = (growth - 1.0) / ref
    geom = HalfspaceGeometry(r, Rt, Ht, bool(half))

    N = _even(math.pi * r / (2.0 * h0))
    b = min(N * h0 / 2.0, r / 1.8)

    def spacing(rho):
        rho = np.asarray(rho, float)
        d = np.where(rho <= r, h0, np.minimum(hmax, h0 + slope * (rho - r)))
        return np.minimum(d, 2.0 * math.pi * np.maximum(rho, b) / (2.0 * N))

    r1 = _equidistribute(b, r, spacing, n_min=2)
    r2 = _equidistribute(r, Rt, spacing, n_min=1)
    radii = np.concatenate([r1, r2[1:]])
    k_load = len(r1) - 1
    bfly = _Butterfly(N, bool(half), radii, n_blend=k_load).with_deep_core()

    def depth_spacing(d):
        return np.minimum(hmax, h0 + slope * np.maximum(np.asarray(d, float) - h0, 0.0))

    fractions = _layers(Ht, depth_spacing)
    mesh = _build(
        bfly=bfly,
        fractions=fractions,
        weight=_grading_weight(r, Rt),
        z_top=lambda rho: np.zeros_like(rho),
        z_bottom=-Ht,
        contact_ring=k_load,
        lateral_attr=TRUNCATION,
        bottom_attr=TRUNCATION,
        order=order,
        deep_profile="quadratic",
    )
    return _attach(mesh, geom)


def box_mesh(lx: float, ly: float, lz: float, nx: int, ny: int, nz: int, order: int = 1) -> mfem.Mesh:
    """Box 0 <= x <= lx, 0 <= y <= ly, 0 <= z <= lz (m) of nx * ny * nz hexes.

    Attributes: 1 bottom z = 0, 3 top z = lz, 4 the four sides.
    """
    lx, ly, lz = (_positive(n, v) for n, v in (("lx", lx), ("ly", ly), ("lz", lz)))
    for name, n in (("nx", nx), ("ny", ny), ("nz", nz)):
        if not (isinstance(n, (int, np.integer)) and n >= 1):
            raise InputError(name, n, "a positive integer")
    order = _check_order(order)
    mesh = mfem.Mesh.MakeCartesian3D(int(nx), int(ny), int(nz), mfem.Element.HEXAHEDRON, lx, ly, lz, False)
    # MakeCartesian3D: 1 z=0, 2 y=0, 3 x=lx, 4 y=ly, 5 x=0, 6 z=lz
    remap = {1: BOTTOM, 6: CONTACT}
    for i in range(mesh.GetNBE()):
        mesh.SetBdrAttribute(i, remap.get(mesh.GetBdrAttribute(i), FREE))
    mesh.SetAttributes()
    mesh.SetCurvature(order, False, 3, mfem.Ordering.byVDIM)
    return _attach(mesh, BoxGeometry(lx, ly, lz))


def candidate_contact_region_radius(P: float, R: float, mu: float, factor: float = 1.3) -> float:
    """factor * Hertz radius (3 P R / (16 mu))^(1/3) (m), P in N, R in m, mu in Pa (nu = 1/2)."""
    return factor * (3.0 * P * R / (16.0 * mu)) ** (1.0 / 3.0)


# --------------------------------------------------------------------------
# quality, measures
# --------------------------------------------------------------------------


def _nodal_order(mesh) -> int:
    nodes = mesh.GetNodes()
    return 1 if nodes is None else max(1, nodes.FESpace().GetMaxElementOrder())


def mesh_volume(mesh: mfem.Mesh) -> float:
    """Volume of the mesh (m^3) by Gauss quadrature of det J."""
    mesh.NodesUpdated()
    p = _nodal_order(mesh)
    ir = mfem.IntRules.Get(mfem.Geometry.CUBE, 3 * p + 1)
    gf = mesh.GetGeometricFactors(ir, mfem.GeometricFactors.DETERMINANTS)
    w = np.array([ir.IntPoint(i).weight for i in range(ir.GetNPoints())])
    det = gf.detJ.GetDataArray().reshape(mesh.GetNE(), -1)
    return float(np.sum(det * w[None, :]))


def boundary_areas(mesh: mfem.Mesh) -> dict:
    """{boundary attribute: area (m^2)} by quadrature over the boundary elements."""
    p = _nodal_order(mesh)
    areas: dict = {}
    for i in range(mesh.GetNBE()):
        T = mesh.GetBdrElementTransformation(i)
        ir = mfem.IntRules.Get(T.GetGeometryType(), 2 * p + 2)
        s = 0.0
        for k in range(ir.GetNPoints()):
            ip = ir.IntPoint(k)
            T.SetIntPoint(ip)
            s += ip.weight * T.Weight()
        attr = mesh.GetBdrAttribute(i)
        areas[attr] = areas.get(attr, 0.0) + s
    return areas


def mesh_quality(mesh: mfem.Mesh) -> dict:
    """Quality summary: min_detJ, max_aspect, n_elements, h_min, h_max.

    det J and the singular values of J (map from the unit reference cube) are
    sampled at Gauss points and at Gauss-Lobatto points (corners included).
    max_aspect = max sigma_max / sigma_min; h_min = smallest sigma_min,
    h_max = largest sigma_max over all elements (local edge lengths, m).
    """
    mesh.NodesUpdated()
    p = _nodal_order(mesh)
    rules = [
        mfem.IntRules.Get(mfem.Geometry.CUBE, 2 * p + 1),
        _LOBATTO.Get(mfem.Geometry.CUBE, 2 * p - 1),
    ]
    ne = mesh.GetNE()
    dets, sig = [], []
    for ir in rules:
        gf = mesh.GetGeometricFactors(ir, mfem.GeometricFactors.JACOBIANS | mfem.GeometricFactors.DETERMINANTS)
        nq = ir.GetNPoints()
        dets.append(gf.detJ.GetDataArray().copy().reshape(ne, nq))
        J = gf.J.GetDataArray().copy().reshape(ne, 3, 3, nq).transpose(0, 3, 1, 2)
        sig.append(np.linalg.svd(J, compute_uv=False))  # (ne, nq, 3), descending
    det = np.concatenate(dets, axis=1)
    s = np.concatenate(sig, axis=1)
    with np.errstate(divide="ignore"):
        aspect = s[..., 0] / s[..., 2]
    return dict(
        min_detJ=float(det.min()),
        max_aspect=float(aspect.max()),
        n_elements=int(ne),
        h_min=float(s[..., 2].min()),
        h_max=float(s[..., 0].max()),
    )


# --------------------------------------------------------------------------
# cache
# --------------------------------------------------------------------------

_BUILDERS = {
    "sphere_cap": sphere_cap_mesh,
    "halfspace_cylinder": halfspace_cylinder_mesh,
    "box": box_mesh,
}

_GEOMETRY_OF = {
    "sphere_cap": lambda p: SphereCapGeometry(
        float(p["cylinder_radius"]), float(p["cylinder_height"]), float(p["cap_radius"]), float(p["cap_height"]), bool(p["half"])
    ),
    "halfspace_cylinder": lambda p: HalfspaceGeometry(
        float(p["load_radius"]),
        float(p["load_radius"]) * float(p["radius_factor"]),
        float(p["load_radius"]) * float(p["height_factor"]),
        bool(p["half"]),
    ),
    "box": lambda p: BoxGeometry(float(p["lx"]), float(p["ly"]), float(p["lz"])),
}


def default_cache_dir() -> Path:
    """``$MFEMCONTACT_MESH_CACHE`` or ``<repo>/meshes/cache``."""
    env = os.environ.get("MFEMCONTACT_MESH_CACHE")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[2] / "meshes" / "cache"


def cached_mesh(kind: str, cache_dir: str | os.PathLike | None = None, **params) -> mfem.Mesh:
    """Build a mesh of ``kind`` ("sphere_cap", "halfspace_cylinder", "box") or reload it.

    Files: ``<cache_dir>/<kind>-<hash>.mesh`` (MFEM format with nodes, 17
    digits) plus a ``.json`` with the parameters; the hash covers kind, all
    parameters (defaults filled in) and the mesher's source (MESHER_SOURCE_DIGEST).  The exact geometry
    is re-attached on load.
    """
    if kind not in _BUILDERS:
        raise InputError("kind", kind, f"one of {sorted(_BUILDERS)}")
    builder = _BUILDERS[kind]
    try:
        bound = inspect.signature(builder).bind(**params)
    except TypeError as exc:
        raise InputError("params", params, f"parameters of {builder.__name__}: {exc}") from None
    bound.apply_defaults()
    args = {k: (float(v) if isinstance(v, float) else v) for k, v in bound.arguments.items()}
    key = json.dumps({"kind": kind, "source": MESHER_SOURCE_DIGEST, "params": args}, sort_keys=True)
    digest = hashlib.sha256(key.encode()).hexdigest()[:16]
    folder = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    path = folder / f"{kind}-{digest}.mesh"
    if path.exists():
        mesh = mfem.Mesh(str(path), 1, 1, True)
        return _attach(mesh, _GEOMETRY_OF[kind](args))
    mesh = builder(**args)
    folder.mkdir(parents=True, exist_ok=True)
    tmp = folder / f".{path.name}.{os.getpid()}.tmp"
    mesh.Print(str(tmp), 17)
    os.replace(tmp, path)
    meta = dict(kind=kind, source=MESHER_SOURCE_DIGEST, params=args, geometry=asdict(mesh_geometry(mesh)))
    path.with_suffix(".json").write_text(json.dumps(meta, indent=1, sort_keys=True))
    return mesh
