"""Energy bookkeeping of a quasi-static contact run: external work, stored energy, dissipation.

Pure functions of two consecutive converged states (no MFEM).  For the
modelled body, quasi-static equilibrium gives dPsi = f . du summed over the
loaded dofs: the bottom translation w carries the load P (force control) and
the contact nodes carry the plate's forces f_i = -A^i t^i (N on the body,
t = (lambda_T, -lambda_N), theory.md section 3).  Splitting the contact nodes'
motion into the plate's motion and the slip against it,

    P dw + f_T . dplate + f_N du_N = dPsi + f_T . (dplate - du_T),

i.e. bottom work + plate work (+ a normal term that vanishes by
complementarity: g_N = 0 on nodes in contact, f = 0 on separated ones) = stored
energy + frictional dissipation (f_T . (dplate - du_T) = A lambda_T . g_T >= 0
with g_T the slip of the step, theory.md section 5).  Over one increment the works use
the trapezoidal rule on the forces at both ends (error O(du^3) per step where
the path is smooth); the backward-Euler dissipation (end-of-step forces, the
return map's own) is returned too, it is >= 0 node by node for Tresca.
Units: J, N, m.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ContactSnapshot:
    """One converged state of the modelled body.

    ``P`` the load carried by the model (N), ``w`` the bottom translation (m),
    ``plate`` the plate's in-plane offset (2,) (m), ``u`` the contact nodes'
    displacements (n, 3) (m), ``A`` their tributary areas (n,) (m^2),
    ``lam_N`` (n,) and ``lam_T`` (n, 2) the multipliers (Pa), ``stored`` the
    stored elastic energy (J).
    """

    P: float
    w: float
    plate: np.ndarray
    u: np.ndarray
    A: np.ndarray
    lam_N: np.ndarray
    lam_T: np.ndarray
    stored: float

    def forces(self) -> np.ndarray:
        """Forces of the plate on the contact nodes, (n, 3) N."""
        f = np.empty((self.A.size, 3))
        f[:, :2] = -self.A[:, None] * self.lam_T
        f[:, 2] = self.A * self.lam_N
        return f


def step_energy(prev: ContactSnapshot, now: ContactSnapshot) -> dict:
    """Energy terms of the increment prev -> now (J).

    ``bottom_work``, ``plate_work``: trapezoidal works of the load P on w and of
    the plate's tangential forces on its own motion; ``stored``: change of the
    stored energy; ``dissipation``: trapezoidal f_T . (dplate - du_T);
    ``dissipation_implicit``: the same with the end-of-step forces only;
    ``normal_work``: f_N du_N (zero by complementarity up to the rim nodes that
    open or close in the step); ``imbalance``: bottom + plate + normal work -
    stored - dissipation (the time-quadrature error of dPsi = f . du).
    """
    f0, f1 = prev.forces(), now.forces()
    fbar = 0.5 * (f0 + f1)
    du = now.u - prev.u
    dplate = np.asarray(now.plate, float) - np.asarray(prev.plate, float)
    slip = dplate[None, :] - du[:, :2]  # plate motion minus the node's (= -g_T)
    bottom = 0.5 * (prev.P + now.P) * (now.w - prev.w)
    plate = float(np.sum(fbar[:, :2] @ dplate))
    dissipation = float(np.sum(fbar[:, :2] * slip))
    implicit = float(np.sum(f1[:, :2] * slip))
    normal = float(np.sum(fbar[:, 2] * du[:, 2]))
    stored = now.stored - prev.stored
    return dict(bottom_work=bottom, plate_work=plate, stored=stored, dissipation=dissipation,
                dissipation_implicit=implicit, normal_work=normal,
                imbalance=bottom + plate + normal - stored - dissipation)


def run_energy(snapshots: list[ContactSnapshot]) -> dict:
    """Sums of :func:`step_energy` over consecutive snapshots (the first one is the start)."""
    keys = ("bottom_work", "plate_work", "stored", "dissipation", "dissipation_implicit",
            "normal_work", "imbalance")
    total = dict.fromkeys(keys, 0.0)
    for a, b in zip(snapshots[:-1], snapshots[1:]):
        for k, v in step_energy(a, b).items():
            total[k] += v
    return total
