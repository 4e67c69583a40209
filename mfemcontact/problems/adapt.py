"""Adaptive hanging-node refinement between steps: where the mesh must be fine, and the
committed state carried onto the adapted mesh (theory.md section 3.3).

Where (the indicator, from a converged state):

- the contact front: faces of the candidate contact surface whose nodes disagree on
  contact (the rim) or, among nodes in contact, on stick and slip (the stick/slip front);
- the normal-traction jump: faces over which lambda_N changes by more than
  ``traction_jump`` times its largest magnitude;
- the bulk: MFEM's Zienkiewicz-Zhu estimator (``ZienkiewiczZhuEstimator`` with the
  flux of ``ElasticityIntegrator``, lambda = 0, mu = 1: the smoothed-strain error of
  the displacement): elements above ``bulk_fraction`` times the largest error.

The flagged faces and elements are widened to every element whose corners come
within ``margin`` (m) of them, laterally, because the rim moves between adaptions.
The target level of an element (:class:`FrontRule`) is the static surface layer's
(:class:`mfemcontact.fem.refinement.SurfaceLayer`) plus one on the front zone, near the
surface (the same depth rule as the layer's finest level).  Elements below their
target are bisected (``Mesh.GeneralRefinement``), groups of siblings all above it
are merged (``Mesh.DerefineByError``), never below the static layer.

The state (:func:`adapt`): every field the next step needs is a nodal field of the
H1 vector space (the displacement, the tractions (lambda_T, lambda_N), and any
caller field such as the displacement at d = 0, the reference of the mechanism split) held as
MFEM ``GridFunction``s that follow each refinement and derefinement
(``FiniteElementSpace.Update``, ``GridFunction.Update``): a new node gets the
interpolation of its parent element (exact for fields the coarse space represents),
a merged element keeps the values at its remaining nodes.  The contact flag of a new
node is its interpolated normal traction < 0; its d = 0 reference is
:func:`reference_on`.

May import: physics, solvers, fem (the layers below problems) and the contact problem.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import mfem.ser as mfem

from ..errors import InputError
from ..fem.meshing import mesh_geometry
from ..fem.refinement import (SurfaceLayer, _element_corners, element_levels, radial_extent_and_depth,
                               refine_to_levels, snap_to_geometry)
from ..fem.spaces import vector_space
from ..physics.friction import STATE_OPEN, STATE_STICK


# ------------------------------------------------------------------------ indicator


def front_faces(face_nodes: np.ndarray, node_state: np.ndarray) -> np.ndarray:
    """Faces (indices into the surface's faces) whose nodes disagree on contact or on stick/slip.

    ``face_nodes``: (nf, m) surface-node indices; ``node_state``: friction state of every
    surface node (STATE_OPEN, STATE_STICK, ...)."""
    s = node_state[face_nodes]
    contact = s != STATE_OPEN
    stick = s == STATE_STICK
    mixed_contact = contact.any(axis=1) & ~contact.all(axis=1)
    mixed_stick = stick.any(axis=1) & (contact & ~stick).any(axis=1)
    return np.flatnonzero(mixed_contact | mixed_stick)


def surface_node_states(surface, state: np.ndarray) -> np.ndarray:
    """The friction state of every surface node (``surface.face_nodes`` numbering) from that
    of the contact nodes: a hanging node takes the state of its heaviest master."""
    if surface.lump is None:
        return np.asarray(state)
    master = np.asarray(surface.lump.argmax(axis=0)).ravel()
    return np.asarray(state)[master]


def front_points(prob, node_state: np.ndarray) -> np.ndarray:
    """Reference coordinates (k, 3) of the surface nodes of the front faces (m)."""
    s = prob.surface
    faces = front_faces(s.face_nodes, surface_node_states(s, node_state))
    return prob.body.X[s.all_nodes[np.unique(s.face_nodes[faces])]]


def traction_jump_faces(face_nodes: np.ndarray, lam_N: np.ndarray, jump: float) -> np.ndarray:
    """Faces over which lambda_N varies by more than ``jump`` times max |lambda_N|."""
    scale = float(np.max(np.abs(lam_N))) if lam_N.size else 0.0
    if scale == 0.0:
        return np.zeros(0, dtype=np.int64)
    v = lam_N[face_nodes]
    return np.flatnonzero(v.max(axis=1) - v.min(axis=1) > jump * scale)


def bulk_errors(fes: "mfem.FiniteElementSpace", u_vdofs: np.ndarray) -> np.ndarray:
    """Zienkiewicz-Zhu error of each element (MFEM), for the strain of the displacement."""
    u = mfem.GridFunction(fes)
    u.Assign(np.ascontiguousarray(u_vdofs, dtype=float))
    zero, one = mfem.ConstantCoefficient(0.0), mfem.ConstantCoefficient(1.0)
    integ = mfem.ElasticityIntegrator(zero, one)
    mesh = fes.GetMesh()
    order = fes.GetMaxElementOrder()
    fec = mfem.H1_FECollection(order, mesh.Dimension())
    flux = mfem.FiniteElementSpace(mesh, fec, 6)
    est = mfem.ZienkiewiczZhuEstimator(integ, u, flux, False)
    return np.array(est.GetLocalErrors().GetDataArray(), copy=True)


# ------------------------------------------------------------------------ target levels


@dataclass(frozen=True)
class FrontRule:
    """Target levels: the static ``layer`` plus one level within ``margin`` (m, laterally) of
    the points ``front`` (k, 3) and as shallow as a level of half the layer's finest size
    would be (:meth:`SurfaceLayer.layer_depth`); lengths in m."""

    layer: SurfaceLayer
    front: np.ndarray
    margin: float

    def target_levels(self, corners: np.ndarray, geometry) -> np.ndarray:
        t = self.layer.target_levels(corners, geometry)
        if len(self.front) == 0:
            return t
        from scipy.spatial import cKDTree

        tree = cKDTree(np.asarray(self.front)[:, :2])
        centre = corners.mean(axis=1)[:, :2]
        half = 0.5 * np.linalg.norm(corners.max(axis=1)[:, :2] - corners.min(axis=1)[:, :2], axis=1)
        d, _ = tree.query(centre)
        near = d - half <= self.margin
        _, _, depth = radial_extent_and_depth(corners, geometry)
        shallow = depth < self.layer.layer_depth(0.5 * self.layer.size)
        return t + (near & shallow)


# ------------------------------------------------------------------------ transfer


class NodalFields:
    """Nodal fields (vdof arrays of the H1 vector space of ``order``) that follow the
    refinements and derefinements of ``mesh`` (one MFEM GridFunction each)."""

    def __init__(self, mesh: "mfem.Mesh", order: int, fields: dict[str, np.ndarray]):
        self.fec, self.fes = vector_space(mesh, order)
        self.gf = {}
        for name, values in fields.items():
            values = np.ascontiguousarray(values, dtype=float).ravel()
            if values.size != self.fes.GetVSize():
                raise InputError(f"fields[{name!r}]", values.size,
                                 f"{self.fes.GetVSize()} values (one per vdof)")
            g = mfem.GridFunction(self.fes)
            g.Assign(values)
            self.gf[name] = g

    def update(self) -> None:
        """Follow the last change of the mesh (call after every refinement or derefinement)."""
        self.fes.Update()
        for g in self.gf.values():
            g.Update()
        self.fes.UpdatesFinished()

    def __getitem__(self, name: str) -> np.ndarray:
        return np.array(self.gf[name].GetDataArray(), copy=True)


def adapt_mesh(mesh: "mfem.Mesh", target: Callable, fields: NodalFields, geometry=None,
               coarsen: bool = True) -> dict:
    """Refine the elements below ``target(corners)`` and merge sibling groups all above it,
    the ``fields`` following every change; boundary nodes snapped to the exact geometry.
    Returns {"refined": marks per pass, "derefined": bool, "elements": NE}."""
    geom = geometry if geometry is not None else mesh_geometry(mesh)
    derefined = False
    if coarsen and mesh.ncmesh is not None:
        mesh.NodesUpdated()
        keep = (element_levels(mesh) <= target(_element_corners(mesh))).astype(float)
        # op 2 = max over the children: a group merges only if none of its elements is kept
        derefined = bool(mesh.DerefineByError(mfem.Vector(keep), 0.5, 1, 2))
        if derefined:
            fields.update()
            if geom is not None:
                snap_to_geometry(mesh, geom)
    refined = refine_to_levels(mesh, target, geom, after_pass=fields.update)
    return {"refined": refined, "derefined": derefined, "elements": mesh.GetNE()}


def _surface_to_vdofs(prob, values: np.ndarray) -> np.ndarray:
    """Per-contact-node values (n_c, k <= 3) as a conforming vdof array: component j of
    node i at its vdof j, zero elsewhere, hanging surface nodes interpolated (P)."""
    body = prob.body
    R = body.true_to_vdof_index()
    t_of_v = np.full(body.n_vdofs, -1, dtype=np.int64)
    t_of_v[R] = np.arange(R.size)
    values = np.asarray(values, dtype=float).reshape(prob.n_c, -1)
    vd = prob.surface.vdofs[:, :values.shape[1]]
    true = np.zeros(body.n_true)
    true[t_of_v[vd]] = values
    return body.prolong(true)


def carried_state(u: np.ndarray, w: float, lam_TN: np.ndarray, t: float, plate: np.ndarray):
    """A ContactState from carried fields: true-dof displacement ``u``, tractions ``lam_TN``
    (n_c, 3: lambda_T x, y and lambda_N; Pa); a node is in contact when its carried
    lambda_N < 0 (to 1e-9 of the largest)."""
    from .contact_problem import ContactState

    lam_TN = np.asarray(lam_TN, float)
    lam_N = lam_TN[:, 2].copy()
    return ContactState(u=u, w=w, lam_N=lam_N, lam_T=lam_TN[:, :2].copy(),
                        in_contact=lam_N < -1e-9 * max(float(np.abs(lam_N).max(initial=0.0)), 1e-300),
                        t=t, plate=np.array(plate, float))


def adapt(prob, state, target: Callable, rebuild: Callable, true_fields: dict | None = None,
          surface_fields: dict | None = None, coarsen: bool = True, release: Callable | None = None):
    """Adapt ``prob``'s mesh in place and carry the committed ``state`` onto it.

    ``target(corners)``: the target level of each element (e.g. a :class:`FrontRule`'s
    ``target_levels`` bound to the geometry, :meth:`AdaptSettings.target`);
    ``rebuild(mesh)`` builds the contact problem of the adapted mesh.
    ``true_fields``: true-dof arrays (e.g. the displacement at d = 0); ``surface_fields``:
    per-contact-node arrays (n_c, k <= 3) (e.g. lambda_N at d = 0).  ``release()``: frees the
    old mesh's linear solver once the mesh has changed (before the rebuild).  Returns (new problem
    with the transferred state, {name: transferred field}, adapt_mesh info), or None when
    the mesh is already at its targets (no element to refine, no sibling group to merge:
    ``prob`` stays valid).  Otherwise the old problem must not be used afterwards (its
    mesh changed)."""
    body, mesh = prob.body, prob.body.mesh
    fields = {"u": body.prolong(state.u),
              "lam": _surface_to_vdofs(prob, np.column_stack([state.lam_T, state.lam_N]))}
    for k, v in (true_fields or {}).items():
        fields["t:" + k] = body.prolong(np.asarray(v, float))
    shapes = {}
    for k, v in (surface_fields or {}).items():
        v = np.asarray(v, float)
        shapes[k] = v.shape[1:] if v.ndim > 1 else ()
        fields["s:" + k] = _surface_to_vdofs(prob, v)
    carried = NodalFields(mesh, body.order, fields)
    info = adapt_mesh(mesh, target, carried, coarsen=coarsen)
    if not info["refined"] and not info["derefined"]:
        return None
    if release is not None:
        release()  # the old mesh's factors: not alive while the new problem is built
    if hasattr(prob, "release"):  # nor its condensed maps (its mesh has changed: it is done)
        prob.release()
    new = rebuild(mesh)
    nb = new.body
    if nb.n_vdofs != carried.fes.GetVSize():
        raise RuntimeError("the rebuilt body's space differs from the transfer space")
    R = nb.true_to_vdof_index()
    vd = new.surface.vdofs
    lam = carried["lam"]
    new.state = carried_state(carried["u"][R], state.w, np.column_stack([lam[vd[:, j]] for j in range(3)]),
                              state.t, state.plate)
    out = {}
    for k in (true_fields or {}):
        out[k] = carried["t:" + k][R]
    for k, shape in shapes.items():
        v = carried["s:" + k]
        n = int(np.prod(shape)) if shape else 1
        out[k] = np.column_stack([v[vd[:, j]] for j in range(n)]).reshape((new.n_c,) + shape)
    return new, out, info


# ------------------------------------------------------------------------ a run's adaption


@dataclass(frozen=True)
class AdaptSettings:
    """The scene's adaptive-refinement settings (``discretisation.amr_*``; lengths in m).

    ``margin``: flagged points widen to elements within this many finest element sizes;
    ``traction_jump``: fraction of max |lambda_N| (0 = off); ``bulk_fraction``: fraction of
    the largest Zienkiewicz-Zhu error (0 = off); ``coarsen``: merge where the front left."""

    size: float
    levels: int
    region: float
    depth_layers: int
    margin: float = 2.0
    buffer: float = 0.0
    traction_jump: float = 0.0
    bulk_fraction: float = 0.0
    coarsen: bool = True
    bulk_levels: int = 0

    @classmethod
    def of_scene(cls, scene) -> "AdaptSettings":
        d = scene.discretisation
        return cls(size=d.rim_element_size, levels=d.rim_nc_levels,
                   region=d.rim_refine_factor * scene.rim_radius, depth_layers=d.rim_depth_layers,
                   margin=d.amr_margin, buffer=d.amr_buffer, traction_jump=d.amr_traction_jump, bulk_fraction=d.amr_bulk_fraction,
                   coarsen=d.amr_coarsen, bulk_levels=d.rim_bulk_levels)

    @property
    def base(self) -> SurfaceLayer:
        """The static part: the surface layer one level short of the finest (size 2 h)."""
        base = max(0, self.levels - 1)
        return SurfaceLayer(2.0 * self.size, base, self.region, self.depth_layers,
                            bulk_levels=min(self.bulk_levels, base))

    def flagged_points(self, prob, node_state, u_vdofs=None) -> np.ndarray:
        """Reference points (k, 3) the finest level must cover: the contact front, the
        traction jumps and the elements of large bulk error (m)."""
        pts = [front_points(prob, node_state)]
        s = prob.surface
        if self.traction_jump > 0:
            lam_all = np.asarray(prob.state.lam_N)
            if s.lump is not None:
                lam_all = s.lump.T @ lam_all
            faces = traction_jump_faces(s.face_nodes, lam_all, self.traction_jump)
            pts.append(prob.body.X[s.all_nodes[np.unique(s.face_nodes[faces])]])
        if self.bulk_fraction > 0 and u_vdofs is not None:
            err = bulk_errors(prob.body.fes, u_vdofs)
            big = np.flatnonzero(err > self.bulk_fraction * err.max())
            pts.append(_element_corners(prob.body.mesh)[big].mean(axis=1))
        return np.concatenate(pts)

    def target(self, prob, node_state, u_vdofs=None) -> Callable | None:
        """The target levels of an adaption, or None when the mesh is to be kept because the
        flagged points are covered within ``margin`` (hysteresis: an adaption refines to
        ``margin + buffer`` and merges what lies beyond, so the front can move by about
        ``buffer`` before the next)."""
        geom = mesh_geometry(prob.body.mesh)
        pts = self.flagged_points(prob, node_state, u_vdofs)
        h = self.size

        def rule(margin):
            r = FrontRule(self.base, pts, margin=margin * h)
            return lambda C: r.target_levels(C, geom)

        if self.buffer > 0:
            levels = element_levels(prob.body.mesh)
            if (levels >= rule(self.margin)(_element_corners(prob.body.mesh))).all():
                return None  # covered: keep the mesh (what the front left merges at the next adaption)
        return rule(self.margin + self.buffer)


def reference_on(prob, u0_true: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The mechanism split's reference on ``prob``'s mesh from the transferred displacement at
    d = 0: (contact at d = 0: the gap at X + u_0 closed, g_N <= 0; tributary areas A_0^i at
    X + u_0).  A new node inside the contact zone comes out at or below the plane (the
    snapped reference lies on the exact surface, above the chord); one between a contact
    node and an open one lies above it unless the gap there is smaller than h^2 / (8 R)."""
    u0 = prob.body.prolong(np.asarray(u0_true, float)).reshape(-1, 3)
    x0 = prob.body.X + u0
    A0 = prob.surface.areas(x0)
    g0 = prob.plane.gap(x0[prob.surface.nodes, 2])
    return g0 <= 1e-12 * max(float(np.abs(u0[:, 2]).max(initial=0.0)), 1e-300), A0
