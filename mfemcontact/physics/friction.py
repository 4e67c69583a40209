"""Nodal contact and friction laws in Alart-Curnier (augmented Lagrangian) form.

Pure, vectorised functions over the candidate contact nodes.  Conventions
(theory.md sections 3-5): lambda_N <= 0 is the normal traction (compression
negative), lambda_T the tangential traction (Pa), g_N >= 0 the normal gap (m),
g_T the tangential relative displacement of the node against the plate over
the current step (m), rho_N, rho_T > 0 the augmentation parameters (Pa/m).

Each law returns the complementarity function C (Pa) and its derivatives; the
semi-smooth Newton method fixes the branch (contact/separation, stick/slip)
from the augmented multipliers at each iterate.
"""

from __future__ import annotations

import enum

import numpy as np

STATE_OPEN = 0
STATE_STICK = 1
STATE_SLIP = 2
STATE_DECAY = 3  # separated at the last converged step: traction decays at sigma/tau


class FrictionLaw(enum.Enum):
    """Tangential law of the contact interface."""

    FRICTIONLESS = "none"
    TRESCA = "tresca"                # |t_T| <= sigma
    COULOMB_OROWAN = "coulomb-orowan"  # |t_T| <= min(f |t_N|, sigma)
    COULOMB = "coulomb"              # |t_T| <= f |t_N|

    @property
    def has_tangential_unknowns(self) -> bool:
        return self is not FrictionLaw.FRICTIONLESS


def normal_law(lam_N: np.ndarray, g_N: np.ndarray, rho_N: float):
    """C_N = lambda_N - min(0, lambda_N + rho_N g_N).

    Returns (C, active, dC/dlambda_N, dC/dg_N).  A node whose augmented
    multiplier is exactly zero (the first touching point at the start of a run)
    counts as active, which fixes the rigid mode of a force-controlled body.
    """
    lhat = lam_N + rho_N * g_N
    active = lhat <= 0.0
    C = np.where(active, -rho_N * g_N, lam_N)
    dC_dlam = np.where(active, 0.0, 1.0)
    dC_dg = np.where(active, -rho_N, 0.0)
    return C, active, dC_dlam, dC_dg


def slip_limit(law: FrictionLaw, lam_N: np.ndarray, sigma: float, f: float):
    """Slip threshold s (Pa) and ds/dlambda_N for each node."""
    p = np.maximum(-lam_N, 0.0)
    if law is FrictionLaw.TRESCA:
        return np.full_like(lam_N, sigma), np.zeros_like(lam_N)
    if law is FrictionLaw.COULOMB:
        return f * p, np.where(lam_N < 0.0, -f, 0.0)
    if law is FrictionLaw.COULOMB_OROWAN:
        coul = f * p
        return np.minimum(coul, sigma), np.where((lam_N < 0.0) & (coul < sigma), -f, 0.0)
    raise ValueError(f"no slip limit for {law}")


def tangential_law(lam_T: np.ndarray, g_T: np.ndarray, s: np.ndarray, rho_T: float,
                   tresca_branch: np.ndarray, lam_decay: np.ndarray, held: np.ndarray | None = None):
    """Tangential complementarity for all nodes (2 components each).

    lam_T, g_T, lam_decay: (n, 2); s: (n,) slip threshold; tresca_branch: (n,)
    bool, True where the node was in contact at the last converged step (Tresca
    stick/slip), False where it was separated (the traction is the prescribed
    decayed value ``lam_decay``).  ``held``: (n,) state codes, :data:`STATE_STICK` or
    :data:`STATE_SLIP` where a Tresca-branch node is held on that branch whatever
    |lhat| <= s says, 0 where the law decides (a diagnosis of semi-smooth Newton cycling:
    tools/held_branches.py); a held slip node with lhat = 0 slips along lambda_T, and one
    with lhat = lambda_T = 0 has no slip direction and is held on stick instead.

    Returns (C (n,2), state (n,), dC/dlam_T (n,2,2), dC/dg_T (n,2,2), dC/ds (n,2)).
    """
    n = lam_T.shape[0]
    lhat = lam_T + rho_T * g_T
    norm = np.linalg.norm(lhat, axis=1)
    stick = tresca_branch & (norm <= s)
    if held is not None:
        stick = np.where(held == STATE_STICK, tresca_branch, np.where(held == STATE_SLIP, False, stick))
        lhat = np.where(((held == STATE_SLIP) & (norm == 0.0))[:, None], lam_T, lhat)
        norm = np.linalg.norm(lhat, axis=1)
        stick = np.where((held == STATE_SLIP) & (norm == 0.0), tresca_branch, stick)
    slip = tresca_branch & ~stick
    eye = np.broadcast_to(np.eye(2), (n, 2, 2))
    C = np.where(tresca_branch[:, None], -rho_T * g_T, lam_T - lam_decay)
    dC_dlam = np.where(tresca_branch[:, None, None], 0.0, eye).copy()
    dC_dg = np.where(tresca_branch[:, None, None], -rho_T * eye, 0.0).copy()
    dC_ds = np.zeros((n, 2))
    if slip.any():
        t = lhat[slip] / norm[slip, None]
        ss = s[slip]
        P = np.eye(2)[None] - t[:, :, None] * t[:, None, :]
        C[slip] = lam_T[slip] - ss[:, None] * t
        k = (ss / norm[slip])[:, None, None]
        dC_dlam[slip] = np.eye(2)[None] - k * P
        dC_dg[slip] = -rho_T * k * P
        dC_ds[slip] = -t
    state = np.where(tresca_branch, np.where(stick, STATE_STICK, STATE_SLIP), STATE_DECAY)
    return C, state, dC_dlam, dC_dg, dC_ds


def decayed_traction(lam_T_prev: np.ndarray, sigma: float, dt: float, tau: float | None) -> np.ndarray:
    """Prakash-Clifton decay after separation: |t_T| drops at sigma/tau, direction kept.

    ``tau = None`` (no regularisation) gives zero traction at once.
    """
    if tau is None or tau <= 0.0:
        return np.zeros_like(lam_T_prev)
    norm = np.linalg.norm(lam_T_prev, axis=1)
    new = np.maximum(0.0, norm - sigma * dt / tau)
    scale = np.divide(new, norm, out=np.zeros_like(norm), where=norm > 0.0)
    return lam_T_prev * scale[:, None]
