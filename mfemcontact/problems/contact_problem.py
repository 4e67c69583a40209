"""``ContactProblem``: a body pressed by force control on a rigid plane, with friction.

Unknowns, in this block order (``block_offsets``):

- u: free displacement dofs (m); the bottom face (attribute 1) is clamped
  except a rigid translation w in z, the symmetry plane y = 0 (attribute 2)
  has u_y = 0;
- lambda_N: normal traction of every candidate contact node (Pa);
- lambda_T: tangential traction (x, y) of every candidate node (Pa), only
  when the scene has friction (a frictionless problem has no such block);
- w: the rigid translation of the bottom (m); its equation is the force
  balance sum of bottom reactions = P.

Equations: internal + contact forces = 0 (u rows), Alart-Curnier
complementarity (lambda rows, scaled by the reference tributary area so every
row is a force in N), force balance (w row).  ``linearise`` fixes the active
and stick/slip sets from the augmented multipliers at the iterate
(semi-smooth Newton); the tangential branch (Tresca or decay after
separation) comes from the last *committed* (converged) state.  History is
committed only by :meth:`commit` after a converged step, so a failed step is
rolled back by simply not committing it.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import scipy.sparse as sp

from ..fem.body import ElasticBody
from .surface import ContactSurface, RigidPlane
from ..physics.friction import (STATE_DECAY, STATE_OPEN, STATE_SLIP, STATE_STICK, FrictionLaw,
                       decayed_traction, normal_law, slip_limit, tangential_law)

BOTTOM, SYMMETRY, CONTACT = 1, 2, 3


@dataclass
class ContactState:
    """Committed (converged) history: displacement, multipliers, contact flags, time."""

    u: np.ndarray          # true-dof displacement (m)
    w: float               # rigid translation of the bottom (m)
    lam_N: np.ndarray      # (n_c,) Pa
    lam_T: np.ndarray      # (n_c, 2) Pa
    in_contact: np.ndarray  # (n_c,) bool
    t: float = 0.0         # s
    plate: np.ndarray = field(default_factory=lambda: np.zeros(2))  # in-plane plate offset (m)

    def copy(self) -> "ContactState":
        return replace(self, u=self.u.copy(), lam_N=self.lam_N.copy(), lam_T=self.lam_T.copy(),
                       in_contact=self.in_contact.copy(), plate=self.plate.copy())


@dataclass(frozen=True)
class Step:
    """What changes over one increment: load P (N), time step (s), plate offset, friction mode."""

    P: float
    dt: float
    plate: tuple = (0.0, 0.0)
    frictional: bool = True  # False: tangential tractions held at zero (frictionless approach)


class ContactProblem:
    """Newton system of the force-controlled frictional contact problem."""

    def __init__(self, body: ElasticBody, plane: RigidPlane, law: FrictionLaw,
                 shear_strength: float = 0.0, friction_coefficient: float = 0.0,
                 regularisation_time: float | None = None, rho_N: float = 0.0, rho_T: float = 0.0,
                 symmetry: bool = True, contact_attribute: int = CONTACT, bottom: str = "clamped",
                 zero_components: tuple = (), body_fraction: float | None = None):
        """``bottom``: "clamped" (u_x = u_y = 0, u_z = w) or "roller" (only u_z = w);
        ``symmetry``: u_y = 0 on attribute 2; ``zero_components``: extra (attribute,
        component) pairs held at zero (e.g. further symmetry planes); ``body_fraction``:
        the modelled part of the full body (default 1/2 with symmetry, else 1): loads
        are scaled by it, reported forces and areas divided by it."""
        self.body = body
        self.plane = plane
        self.law = law
        self.sigma = float(shear_strength)
        self.f = float(friction_coefficient)
        self.tau = regularisation_time
        #: slip threshold per node (Pa) held fixed instead of the law's min(f |t_N|, sigma), or None
        self.frozen_limit = None
        #: (n_c,) stick/slip branch held per node (physics.friction.tangential_law ``held``), or None
        self.held_branch = None
        self.surface = ContactSurface(body.fes, body.X, contact_attribute, body.P,
                                      body.true_to_vdof_index() if body.P is not None else None)
        n_true = body.n_true
        # -- displacement map: u_true = S x_u + e w ------------------------------------
        if bottom not in ("clamped", "roller"):
            raise ValueError(f"bottom = {bottom!r}: allowed 'clamped' or 'roller'")
        bottom_z = body.essential_true_dofs([BOTTOM], component=2)
        fixed = set((body.essential_true_dofs([BOTTOM]) if bottom == "clamped" else bottom_z).tolist())
        zero = list(zero_components) + ([(SYMMETRY, 1)] if symmetry else [])
        for attr, comp in zero:
            fixed.update(body.essential_true_dofs([attr], component=comp).tolist())
        fixed = np.array(sorted(fixed), dtype=np.int64)
        free = np.setdiff1d(np.arange(n_true), fixed)
        self.free = free
        self.bottom_z = bottom_z
        n_u = free.size
        S = sp.csr_matrix((np.ones(n_u), (free, np.arange(n_u))), shape=(n_true, n_u))
        e = sp.csr_matrix((np.ones(bottom_z.size), (bottom_z, np.zeros(bottom_z.size, dtype=np.int64))),
                          shape=(n_true, 1))
        self.M_true = sp.hstack([S, e]).tocsr()             # true dofs <- [x_u, w]
        self.M_full = self.M_true if body.P is None else (body.P @ self.M_true).tocsr()  # vdofs <- [x_u, w]
        self.M_full_T = self.M_full.T.tocsr()
        self.M_true_T = self.M_true.T.tocsr()
        # -- contact bookkeeping ---------------------------------------------------------
        s = self.surface
        self.n_c = s.n
        # tangential components whose displacement is constrained (symmetry planes): the
        # tangential traction there is zero by symmetry and imposed instead of the law
        nnz = np.diff(self.M_full.indptr)
        self.constrained_T = nnz[s.vdofs[:, :2]] == 0  # (n_c, 2)
        self.A0 = s.areas(body.X)
        h = float(np.sqrt(np.median(self.A0[self.A0 > 0])))
        mu = body.law.mu
        self.rho_N = rho_N if rho_N > 0 else mu / h
        self.rho_T = rho_T if rho_T > 0 else mu / h
        self.has_T = law.has_tangential_unknowns
        # a half model (symmetry plane y = 0) carries half of every load; all forces and areas
        # are reported for the full body
        if body_fraction is None:
            body_fraction = 0.5 if symmetry else 1.0
        self.symmetry_factor = 1.0 / body_fraction
        self.n_u = n_u
        sizes = [n_u, self.n_c, 2 * self.n_c if self.has_T else 0, 1]
        self.block_offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        self.block_names = ["u", "lambda_N", "lambda_T", "w"]
        self.state = ContactState(u=np.zeros(n_true), w=0.0, lam_N=np.zeros(self.n_c),
                                  lam_T=np.zeros((self.n_c, 2)), in_contact=np.zeros(self.n_c, bool))
        self.step = Step(P=0.0, dt=0.0)
        self.scale = 1.0
        self._last = {}
        self.condensed = None  # CondensedSystem when the Newton matrix is condensed
        self._cached = None  # (x, step, state, R, J) of a speculative linearisation
        self._speculate = False
        self._described = None  # node state codes of the last described iterate (describe)
        #: False: the Newton matrix leaves out the tributary-area term t dA/du of the contact
        #: forces (a modified Newton method; the residual is unchanged; friction_bound.solve)
        self.area_tangent = True
        #: True: the contact forces act on the tributary areas of the committed state A^i(u_n),
        #: not the current ones (use_lagged_area); (state, areas) of that state once computed
        self.lagged_area = False
        self._lagged = None

    def use_condensed(self, on: bool = True) -> None:
        """Return the condensed Newton matrix (displacements and w, multipliers eliminated
        node by node; :mod:`mfemcontact.solvers.condensed`) from :meth:`linearise` instead of the
        full block matrix.  The maps are built once, here."""
        from ..solvers.condensed import CondensedSystem

        self.condensed = CondensedSystem(self) if on else None

    def set_augmentation(self, rho_T: float | None = None, rho_N: float | None = None) -> None:
        """Change the augmentation parameters (Pa/m).  The solution of the contact equations
        does not depend on them, only Newton's path does (friction_bound.RHO_T_RETRIES)."""
        if rho_T is not None:
            self.rho_T = float(rho_T)
        if rho_N is not None:
            self.rho_N = float(rho_N)
        self._cached = None  # a speculative linearisation holds the old parameters

    def hold_branches(self, nodes=(), states=()) -> None:
        """Hold contact nodes ``nodes`` on the stick/slip branch ``states`` (STATE_STICK or
        STATE_SLIP each) whatever the iterate says; no arguments: the law decides everywhere
        again.  A diagnosis of semi-smooth Newton cycling (tools/held_branches.py): with the
        cycling nodes held the system is smooth and Newton converges, and the true law at
        that solution says whether the held branches are consistent."""
        nodes = np.asarray(nodes, dtype=np.int64)
        if nodes.size == 0:
            self.held_branch = None
        else:
            held = np.zeros(self.n_c, dtype=np.int8)
            held[nodes] = np.asarray(states, dtype=np.int8)
            self.held_branch = held
        self._cached = None

    def use_lagged_area(self, on: bool = True) -> None:
        """Nodal forces A^i(u_n) lambda^i on the tributary areas of the last committed state
        (True) instead of the current A^i(u) (False, the model of theory.md section 5.1).
        Lagged, the areas are constants of the step: no dA/du feedback in the residual or
        the matrix (which stays exact for that system).  The step solve's last fallback
        (problems.friction_bound.solve, ``lagged``): the step of the harder experiment at
        a_H/74 that has no solution with current areas converges so in 12 iterations, with a
        stated model error (``area_lag``; README, the hard cases at the published size)."""
        self.lagged_area = bool(on)
        self._cached = None

    def _committed_areas(self) -> np.ndarray:
        """Tributary areas (m^2) of the committed state, computed once per state."""
        if self._lagged is None or self._lagged[0] is not self.state:
            coords = self.body.X + self.body.prolong(self.state.u).reshape(-1, 3)
            self._lagged = (self.state, self.surface.areas(coords))
        return self._lagged[1]

    @property
    def _area_term(self) -> bool:
        """Does the Newton matrix carry the tributary-area term t dA/du?"""
        return self.area_tangent and not self.lagged_area

    def use_area_tangent(self, on: bool = True) -> None:
        """Keep (True, exact Newton) or leave out (False) the tributary-area term of the
        contact forces in the Newton matrix (``area_tangent``)."""
        self.area_tangent = bool(on)
        self._cached = None

    def release(self) -> None:
        """Drop what only a solve on this mesh needs (the condensed maps, about 5 kB per
        unknown, and the cached linearisations): after an adaption, before the new mesh's
        problem is built (:func:`mfemcontact.problems.adapt.adapt`).  The problem must not be
        solved again afterwards."""
        self.condensed, self._cached, self._last, self._lagged = None, None, {}, None

    # -- unknown vector ----------------------------------------------------------------
    @property
    def size(self) -> int:
        return int(self.block_offsets[-1])

    def split(self, x):
        o = self.block_offsets
        lam_T = x[o[2]:o[3]].reshape(-1, 2) if self.has_T else np.zeros((self.n_c, 2))
        return x[o[0]:o[1]], x[o[1]:o[2]], lam_T, float(x[o[3]])

    def pack(self, u_true, lam_N, lam_T, w):
        parts = [u_true[self.free], lam_N]
        if self.has_T:
            parts.append(lam_T.ravel())
        parts.append([w])
        return np.concatenate(parts)

    def initial_guess(self) -> np.ndarray:
        s = self.state
        return self.pack(s.u, s.lam_N, s.lam_T, s.w)

    def approach_start(self, delta: float) -> np.ndarray:
        """The committed state translated rigidly by delta [m] toward the plane (+z), as a
        Newton start: every displacement z-component and w are raised by delta, so the nodes
        within sqrt(2 R delta) of the summit start pushed into the plane (and active) rather
        than the contact starting from the summit's nodes (stepper.NormalLoading.start)."""
        s = self.state
        u = s.u.copy()
        u[self.body.true_to_vdof_index() % 3 == 2] += float(delta)
        return self.pack(u, s.lam_N, s.lam_T, s.w + float(delta))

    def displacement(self, x) -> np.ndarray:
        """True-dof displacement (m) of the unknown vector x."""
        return self.M_true @ np.concatenate([x[:self.n_u], [x[self.block_offsets[3]]]])

    def set_step(self, step: Step):
        self.step = step
        self.scale = max(step.P / self.symmetry_factor, 1e-30)

    # -- contact quantities ---------------------------------------------------------------
    def _contact(self, x, derivatives: bool):
        body, s, st = self.body, self.surface, self.state
        x_u, lam_N, lam_T, w = self.split(x)
        u_true = self.M_true @ np.concatenate([x_u, [w]])
        u_full = body.prolong(u_true)
        coords = body.X + u_full.reshape(-1, 3)
        xc = coords[s.nodes]
        dAf = None
        if derivatives == "faces":
            (A, dAf), dA = s.areas_and_face_derivatives(coords), None
        elif derivatives:
            A, dA = s.areas(coords, derivative=True)
        else:
            A, dA = s.areas(coords), None
        if self.lagged_area:
            A = self._committed_areas()
        g_N = self.plane.gap(xc[:, 2])
        C_N, active, dCN_dlam, dCN_dg = normal_law(lam_N, g_N, self.rho_N)
        out = dict(u_true=u_true, u_full=u_full, A=A, dA=dA, dAf=dAf, g_N=g_N, C_N=C_N, active=active,
                   dCN_dlam=dCN_dlam, dCN_dg=dCN_dg, lam_N=lam_N, lam_T=lam_T)
        if self.has_T:
            u_prev = body.prolong(st.u).reshape(-1, 3)[s.nodes]
            dplate = np.asarray(self.step.plate) - st.plate
            g_T = (xc[:, :2] - s.X[:, :2] - u_prev[:, :2]) - dplate[None, :]
            if self.step.frictional:
                branch = st.in_contact.copy()
                lam_decay = decayed_traction(st.lam_T, self.sigma, self.step.dt, self.tau)
            else:
                branch = np.zeros(self.n_c, bool)
                lam_decay = np.zeros((self.n_c, 2))
            if self.frozen_limit is not None:  # a slip threshold given per node (bound iteration)
                lim, dlim = self.frozen_limit, np.zeros(self.n_c)
            else:
                lim, dlim = slip_limit(self.law, lam_N, self.sigma, self.f)
            C_T, tstate, dCT_dlam, dCT_dg, dCT_ds = tangential_law(lam_T, g_T, lim, self.rho_T,
                                                                    branch, lam_decay, self.held_branch)
            for comp in (0, 1):
                sym = self.constrained_T[:, comp]
                if sym.any():  # u_comp = 0 there: lambda_T,comp = 0 is imposed instead of the law
                    C_T[sym, comp] = lam_T[sym, comp]
                    dCT_dlam[sym, comp, :] = 0.0
                    dCT_dlam[sym, comp, comp] = 1.0
                    dCT_dg[sym, comp, :] = 0.0
                    dCT_ds[sym, comp] = 0.0
            out.update(g_T=g_T, C_T=C_T, tstate=tstate, dCT_dlam=dCT_dlam, dCT_dg=dCT_dg,
                       dCT_ds=dCT_ds, dlim=dlim)
        return out

    def _residual_from(self, c, r_int_true):
        s = self.surface
        A = c["A"]
        n_full = self.body.n_vdofs
        t = np.zeros((self.n_c, 3))
        t[:, 2] = -c["lam_N"]
        if self.has_T:
            t[:, :2] = c["lam_T"]
        r_c = np.zeros(n_full)
        np.add.at(r_c, s.vdofs.ravel(), (A[:, None] * t).ravel())
        R_u = self.M_true_T @ r_int_true + self.M_full_T @ r_c
        R_u[-1] -= self.step.P / self.symmetry_factor
        parts = [R_u[:-1], self.A0 * c["C_N"]]
        if self.has_T:
            parts.append((self.A0[:, None] * c["C_T"]).ravel())
        parts.append(R_u[-1:])
        return np.concatenate(parts), t

    def residual(self, x) -> np.ndarray:
        # condensed path: the first residual after a linearisation is Newton's full-step trial,
        # nearly always accepted and linearised next; compute its tangent now (one kernel pass
        # instead of two) and keep it for linearise(x).  Later trials (backtracking) do not.
        if self.condensed is not None and self._speculate:
            self._speculate = False
            R, J = self._linearise_condensed(x)
            self._cached = (np.array(x, copy=True), self.step, self.state, R, J)
            return R
        c = self._contact(x, derivatives=False)
        _, r_int, _ = self.body.internal(c["u_true"], tangent=False)
        return self._residual_from(c, r_int)[0]

    def _linearise_condensed(self, x):
        c = self._contact(x, derivatives="faces")
        _, r_vdof, K_data = self.body.hyper.residual_and_tangent_data(c["u_full"])
        R, t = self._residual_from(c, self.body.restrict_forces(r_vdof))
        n = self.n_c
        E = np.zeros((n, 3, 3))
        G = np.zeros((n, 3, 3))
        # multipliers tau = (lambda_T,x, lambda_T,y, -lambda_N): E = dC/dtau, G = dC/du_node
        E[:, 2, 2] = -c["dCN_dlam"]
        G[:, 2, 2] = -c["dCN_dg"]  # g_N = z0 - z
        if self.has_T:
            E[:, :2, :2] = c["dCT_dlam"]
            E[:, :2, 2] = -c["dCT_ds"] * c["dlim"][:, None]
            G[:, :2, :2] = c["dCT_dg"]
        dAf = c["dAf"].reshape(-1) if self._area_term else np.zeros(c["dAf"].size)
        J = self.condensed.jacobian(K_data, t, dAf, E, G, c["A"])
        self._last = c
        return R, J

    def linearise(self, x):
        """(residual, Newton matrix) at x: the full block matrix (scipy CSR), or a
        :class:`~mfemcontact.solvers.condensed.CondensedJacobian` after :meth:`use_condensed`."""
        if self.condensed is not None:
            cached, self._cached = self._cached, None
            self._speculate = True
            if (cached is not None and cached[1] is self.step and cached[2] is self.state
                    and np.array_equal(cached[0], x)):
                return cached[3], cached[4]
            return self._linearise_condensed(x)
        c = self._contact(x, derivatives=True)
        _, r_int, K_int = self.body.internal(c["u_true"])
        R, t = self._residual_from(c, r_int)
        s = self.surface
        n_c, n_full = self.n_c, self.body.n_vdofs
        A, A0 = c["A"], self.A0
        idx = np.arange(n_c)
        # contact force derivative w.r.t. u through the tributary areas: K_c = T dA
        T = sp.csr_matrix((t.ravel(), (s.vdofs.ravel(), np.repeat(idx, 3))), shape=(n_full, n_c))
        J_uu = self.M_true_T @ K_int @ self.M_true
        if self._area_term:
            J_uu = J_uu + self.M_full_T @ (T @ c["dA"]) @ self.M_full
        J_uu = J_uu.tocsr()
        # d r_c / d lambda
        D_uN = sp.csr_matrix((-A, (s.vdofs[:, 2], idx)), shape=(n_full, n_c))
        # normal rows: A0 C_N
        zcol = s.vdofs[:, 2]
        G_N = sp.csr_matrix((A0 * c["dCN_dg"] * -1.0, (idx, zcol)), shape=(n_c, n_full))
        J_NN = sp.diags(A0 * c["dCN_dlam"])
        blocks_u = [J_uu, self.M_full_T @ D_uN]
        rows_N = [G_N @ self.M_full, J_NN]
        if self.has_T:
            cols2 = np.arange(2 * n_c)
            D_uT = sp.csr_matrix((np.repeat(A, 2), (s.vdofs[:, :2].ravel(), cols2)), shape=(n_full, 2 * n_c))
            blocks_u.append(self.M_full_T @ D_uT)
            # tangential rows: A0 C_T; dC/dg (2x2 per node) acting on u_x, u_y of the node
            rr = np.repeat(2 * idx[:, None] + np.arange(2)[None, :], 2, axis=1).ravel()
            ccu = np.tile(s.vdofs[:, :2], (1, 2)).ravel()
            G_T = sp.csr_matrix(((A0[:, None, None] * c["dCT_dg"]).ravel(), (rr, ccu)), shape=(2 * n_c, n_full))
            ccl = np.tile(2 * idx[:, None] + np.arange(2)[None, :], (1, 2)).ravel()
            J_TT = sp.csr_matrix(((A0[:, None, None] * c["dCT_dlam"]).ravel(), (rr, ccl)), shape=(2 * n_c, 2 * n_c))
            dsl = (A0[:, None] * c["dCT_ds"] * c["dlim"][:, None]).ravel()
            J_TN = sp.csr_matrix((dsl, (cols2, np.repeat(idx, 2))), shape=(2 * n_c, n_c))
            rows_N.append(None)
            rows_T = [G_T @ self.M_full, J_TN, J_TT]
        # split the w column/row out of the u block (w is the last column of M)
        n_u = self.n_u

        def cut(B):
            B = B.tocsc()
            return B[:, :n_u], B[:, n_u:]

        Juu, Juw = cut(J_uu)
        rows = []
        Juu_r, Jwu_r = Juu[:n_u], Juu[n_u:]
        Juw_r, Jww_r = Juw[:n_u], Juw[n_u:]
        others_u = [b.tocsr() for b in blocks_u[1:]]
        rows.append([Juu_r] + [o[:n_u] for o in others_u] + [Juw_r])
        GN_u, GN_w = cut(rows_N[0])
        rows.append([GN_u, rows_N[1]] + ([None] if self.has_T else []) + [GN_w])
        if self.has_T:
            GT_u, GT_w = cut(rows_T[0])
            rows.append([GT_u, rows_T[1], rows_T[2], GT_w])
        rows.append([Jwu_r] + [o[n_u:] for o in others_u] + [Jww_r])
        J = sp.bmat(rows, format="csr")
        self._last = c
        return R, J

    # -- reporting ----------------------------------------------------------------------
    def block_norms(self, r) -> dict:
        o = self.block_offsets
        return {f"|r_{name}|": float(np.linalg.norm(r[o[k]:o[k + 1]]))
                for k, name in enumerate(self.block_names) if o[k + 1] > o[k]}

    def describe(self, x) -> dict:
        c = self._last
        if not c:
            return {}
        d = {"active": int(c["active"].sum())}
        code = c["active"].astype(np.int8)
        if self.has_T:
            ts = c["tstate"]
            d["stick"] = int(((ts == STATE_STICK) & c["active"]).sum())
            d["slip"] = int(((ts == STATE_SLIP) & c["active"]).sum())
            code = code + 2 * ts.astype(np.int8)
        # nodes whose contact or stick/slip state differs from the last described iterate: the
        # set changes that semi-smooth Newton makes per iteration (cycling shows here)
        # (the first described iterate counts its changes from the open state: code 0 everywhere)
        prev, self._described = self._described, code
        if prev is None or prev.shape != code.shape:
            prev = np.zeros_like(code)
        d["changed"] = int(np.count_nonzero(prev != code))
        return d

    def evaluate(self, x) -> dict:
        """Contact quantities at x: forces (N) and area (m^2) of the full body, counts, node states."""
        c = self._contact(x, derivatives=False)
        x_u, lam_N, lam_T, w = self.split(x)
        A = c["A"]
        active = c["active"]
        if self.has_T:
            tstate = np.where(active, c["tstate"], STATE_OPEN)
        else:
            tstate = np.where(active, STATE_SLIP, STATE_OPEN)
        k = self.symmetry_factor
        return dict(
            P_contact=k * float(np.sum(A * -lam_N)),
            Q=k * float(np.sum(A * -lam_T[:, 0])),
            Q_y=k * float(np.sum(A * -lam_T[:, 1])),
            A=k * float(A[active].sum()),
            areas=A, active=active, state=tstate, w=w, lam_N=lam_N, lam_T=lam_T,
            g_N=c["g_N"], u_true=c["u_true"], u_full=c["u_full"],
            n_contact=int(active.sum()),
            n_stick=int((tstate == STATE_STICK).sum()),
            n_slip=int((tstate == STATE_SLIP).sum()),
        )

    def commit(self, x, t: float) -> dict:
        """Accept x as the converged state of the current step; returns its evaluation."""
        ev = self.evaluate(x)
        x_u, lam_N, lam_T, w = self.split(x)
        self.state = ContactState(u=ev["u_true"].copy(), w=w, lam_N=lam_N.copy(), lam_T=lam_T.copy(),
                                  in_contact=ev["active"].copy(), t=t,
                                  plate=np.asarray(self.step.plate, dtype=float).copy())
        return ev
