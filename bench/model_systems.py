"""Model systems of the Newton-step linear solvers: the benchmark's and the solver tests' inputs.

:func:`model_elasticity` assembles MFEM's ``ElasticityIntegrator`` stiffness on a hexahedral
box; :func:`model_contact_system` adds contact-like rows (multipliers of a patch of nodes, the
scalar w) with the structure of the contact Newton system (theory.md section 5.2).  Used by
``bench/linear_solvers.py`` and ``tests/test_linalg.py``.
"""

from __future__ import annotations

import dataclasses

import mfem.ser as mfem
import numpy as np
import scipy.sparse as sp

from mfemcontact.solvers.krylov import rigid_body_modes


@dataclasses.dataclass
class ElasticityModel:
    """A linear elasticity stiffness on a hexahedral box [0,Lx]x[0,Ly]x[0,Lz].

    ``K`` is the full stiffness (byVDIM, 3 DOFs per node), ``coords`` the node coordinates
    (n_nodes, 3), ``h`` the element size, ``order`` the polynomial order.
    """

    K: sp.csr_matrix
    coords: np.ndarray
    h: float
    order: int
    nu: float
    E: float
    lengths: tuple

    @property
    def ndof(self) -> int:
        return self.K.shape[0]


def model_dofs(nx: int, order: int) -> int:
    """DOFs of :func:`model_elasticity` with nx elements along x (ny = nx, nz = nx/2)."""
    nz = max(1, round(nx / 2))
    return 3 * (order * nx + 1) ** 2 * (order * nz + 1)


def model_nx_for(ndof: int, order: int) -> int:
    """The nx of :func:`model_elasticity` whose DOF count is closest to ``ndof``."""
    best = min(range(1, 400), key=lambda k: abs(model_dofs(k, order) - ndof))
    return best


def model_elasticity(nx: int, order: int = 1, nu: float = 0.49, E: float = 1.0,
                     lengths=(2.0, 2.0, 1.0)) -> ElasticityModel:
    """Assemble ``ElasticityIntegrator`` on an nx x nx x nx/2 hex mesh of order ``order``
    with MFEM (``BilinearForm``, byVDIM ordering, no boundary conditions)."""
    nz = max(1, round(nx / 2))
    Lx, Ly, Lz = lengths
    mesh = mfem.Mesh.MakeCartesian3D(nx, nx, nz, mfem.Element.HEXAHEDRON, Lx, Ly, Lz)
    # high-order nodes: the node GridFunction's space is our H1^3 space (byVDIM)
    mesh.SetCurvature(order, False, 3, mfem.Ordering.byVDIM)
    nodes = mesh.GetNodes()
    fes = nodes.FESpace()
    coords = nodes.GetDataArray().reshape(-1, 3).copy()
    lam = E * nu / ((1 + nu) * (1 - 2 * nu))
    mu = E / (2 * (1 + nu))
    lam_c, mu_c = mfem.ConstantCoefficient(lam), mfem.ConstantCoefficient(mu)
    a = mfem.BilinearForm(fes)
    a.AddDomainIntegrator(mfem.ElasticityIntegrator(lam_c, mu_c))
    a.Assemble()
    a.Finalize()
    M = a.SpMat()
    K = sp.csr_matrix((M.GetDataArray().copy(), M.GetJArray().copy(), M.GetIArray().copy()),
                      shape=(M.Height(), M.Width()))
    K.sort_indices()
    return ElasticityModel(K=K, coords=coords, h=Lx / nx, order=order, nu=nu, E=E,
                           lengths=tuple(lengths))


@dataclasses.dataclass
class ContactModelSystem:
    """A contact-like Newton system built by :func:`model_contact_system`."""

    A: sp.csr_matrix
    b: np.ndarray
    block_offsets: list
    near_nullspace: np.ndarray
    coords: np.ndarray  # coordinates of the free nodes
    info: dict


def model_contact_system(model: ElasticityModel, *, friction: bool = True,
                         with_w: bool = True, radius=(0.6, 0.45, 0.25), rho_factor: float = 1.0,
                         seed: int = 0) -> ContactModelSystem:
    """A representative semi-smooth Newton system on ``model``.

    The bottom face (z = 0) is clamped and translated by the scalar unknown w (so the u
    rows get the column ``K_fb 1`` coupling all DOFs next to the bottom); the top face
    nodes within ``radius[0]`` of the face centre are contact candidates with one
    lambda_N (and two lambda_T with ``friction``) each; nodes within ``radius[1]`` are in
    contact (rows ``-rho_N du_z``, zero lambda diagonal), the others separated
    (``lambda = 0``).  With friction, contact nodes within ``radius[2]`` stick
    (``-rho_T du_t``), the others slip (``C_T = (I - s Q) dlambda_T - s rho_T Q du_t``,
    ``Q = I - t t^T``, random direction t and ``s = sigma/|lhat|`` in (0.2, 0.95)).  The
    contact forces ``A_i lambda`` enter the u rows, the w row is the force balance
    ``sum A_i lambda_N,i``.  Unknown order: [u | lambda_N | lambda_T | w]; the right-hand
    side is random (seeded).
    """
    rng = np.random.default_rng(seed)
    K, X = model.K, model.coords
    nn = X.shape[0]
    Lx, Ly, Lz = model.lengths
    tol = 1e-9 * max(model.lengths)
    bottom = np.flatnonzero(np.abs(X[:, 2]) < tol)
    free_nodes = np.setdiff1d(np.arange(nn), bottom)
    fdofs = (3 * free_nodes[:, None] + np.arange(3)[None, :]).ravel()
    Kff = K[fdofs][:, fdofs].tocsr()
    kw = np.asarray(K[fdofs][:, 3 * bottom + 2].sum(axis=1)).ravel()
    n_u = fdofs.size
    gpos = -np.ones(nn, dtype=np.int64)
    gpos[free_nodes] = np.arange(free_nodes.size)
    Xf = X[free_nodes]
    top = np.flatnonzero(np.abs(Xf[:, 2] - Lz) < tol)
    r = np.hypot(Xf[top, 0] - Lx / 2, Xf[top, 1] - Ly / 2)
    cand = top[r < radius[0]]
    rc = r[r < radius[0]]
    nc = cand.size
    hn = model.h / model.order
    area = np.full(nc, hn * hn)
    rho = rho_factor * model.E / hn
    active = rc < radius[1]
    rows, cols, vals = [], [], []

    def add(i, j, v):
        i, j, v = np.broadcast_arrays(np.atleast_1d(i), np.atleast_1d(j),
                                      np.atleast_1d(np.asarray(v, dtype=float)))
        rows.append(i.ravel()), cols.append(j.ravel()), vals.append(v.astype(float).ravel())

    # u-u block
    Kc = Kff.tocoo()
    add(Kc.row, Kc.col, Kc.data)
    oN = n_u
    oT = oN + nc
    nT = 2 * nc if friction else 0
    ow = oT + nT
    n = ow + (1 if with_w else 0)
    uz = 3 * cand + 2
    # contact forces A_i lambda_N on u_z
    add(uz, oN + np.arange(nc), area)
    ia = np.flatnonzero(active)
    ii = np.flatnonzero(~active)
    add(oN + ia, uz[ia], -rho)  # active: -rho_N du_z
    add(oN + ii, oN + ii, 1.0)  # separated: lambda_N = 0
    n_stick = n_slip = 0
    if friction:
        for c in range(2):
            add(3 * cand + c, oT + 2 * np.arange(nc) + c, area)
        stick = active & (rc < radius[2])
        slip = active & ~stick
        n_stick, n_slip = int(stick.sum()), int(slip.sum())
        for c in range(2):
            add(oT + 2 * np.flatnonzero(stick) + c, 3 * cand[stick] + c, -rho)
            add(oT + 2 * ii + c, oT + 2 * ii + c, 1.0)
        js = np.flatnonzero(slip)
        th = rng.uniform(0, 2 * np.pi, js.size)
        s = rng.uniform(0.2, 0.95, js.size)
        t = np.stack([np.cos(th), np.sin(th)], axis=1)
        for a in range(2):
            for c in range(2):
                Q = (1.0 if a == c else 0.0) - t[:, a] * t[:, c]
                add(oT + 2 * js + a, oT + 2 * js + c, (1.0 if a == c else 0.0) - s * Q)
                add(oT + 2 * js + a, 3 * cand[js] + c, -s * rho * Q)
    if with_w:
        add(np.arange(n_u), ow, kw)
        add(ow, oN + np.arange(nc), area)
    A = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(n, n))
    A.sum_duplicates()
    A.eliminate_zeros()
    A.sort_indices()
    offsets = [0, n_u, oT]
    if friction:
        offsets.append(ow)
    if with_w:
        offsets.append(n)
    if offsets[-1] != n:
        offsets.append(n)
    b = rng.standard_normal(n)
    modes = rigid_body_modes(Xf)
    info = dict(n_u=n_u, n_candidates=int(nc), n_active=int(active.sum()), n_stick=n_stick,
                n_slip=n_slip, rho=rho, nu=model.nu, order=model.order, friction=friction,
                with_w=with_w)
    return ContactModelSystem(A=A, b=b, block_offsets=offsets, near_nullspace=modes,
                              coords=Xf, info=info)
