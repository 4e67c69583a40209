"""Pointwise material laws: energy W(F), first Piola stress P = dW/dF, tangent A = dP/dF.

Every law is written in terms of the deformation gradient F (3x3).  The
hyperelastic laws use the invariants of theory.md section 2:

    W = mu1/2 (I1bar - 3) + mu2/2 (I2bar - 3) + W_vol(J)

with I1bar = J^(-2/3) I1, I2bar = J^(-4/3) I2, I1 = tr C, I2 = (I1^2 - tr C^2)/2,
C = F^T F, and two volumetric terms:

- ``VOL_LOG``: W_vol = kappa/4 ((J - 1)^2 + (ln J)^2)   (the project default)
- ``VOL_QUADRATIC``: W_vol = kappa/2 (J - 1)^2           (MFEM's ``NeoHookeanModel``)

Neo-Hookean is mu2 = 0, the "Mooney-Rivlin" case of theory.md section 2 is mu1 = mu2 = mu/2.  The
small-strain linear law uses H = F - I: W = mu eps:eps + lambda/2 (tr eps)^2
with lambda = kappa - 2 mu / 3.

Stress and tangent come from the invariant derivatives (chain rule):

    P = W_1 dI1 + W_2 dI2 + W_J dJ
    A = W_1 d2I1 + W_2 d2I2 + W_J d2J + W_1J (dI1 x dJ + dJ x dI1)
        + W_2J (dI2 x dJ + dJ x dI2) + W_JJ dJ x dJ

All kernels are numba-compiled.  ``point_law`` evaluates one point (and is
inlined in the element kernels of :mod:`mfemcontact.fem.assembly`); ``evaluate``
is the vectorised entry point over many points.  Units: moduli in Pa, W in
J/m^3 (Pa), P in Pa, A in Pa.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numba as nb
import numpy as np

MODEL_NEO_HOOKEAN = 0
MODEL_MOONEY_RIVLIN = 1
MODEL_LINEAR = 2

VOL_LOG = 0
VOL_QUADRATIC = 1


class Model(enum.Enum):
    """Constitutive model."""

    NEO_HOOKEAN = "neo-hookean"
    MOONEY_RIVLIN = "mooney-rivlin"
    LINEAR = "linear"


@dataclass(frozen=True)
class MaterialLaw:
    """Parameters of a material law, in Pa.

    ``mu1`` and ``mu2`` are the I1bar and I2bar moduli (mu = mu1 + mu2 is the
    shear modulus), ``kappa`` the bulk modulus; ``volumetric`` selects the
    volumetric energy (``"spec"`` or MFEM's ``"quadratic"``).
    """

    model: Model
    mu1: float
    mu2: float
    kappa: float
    volumetric: str = "spec"

    @classmethod
    def neo_hookean(cls, mu: float, kappa: float, volumetric: str = "spec") -> "MaterialLaw":
        return cls(Model.NEO_HOOKEAN, mu, 0.0, kappa, volumetric)

    @classmethod
    def mooney_rivlin(cls, mu: float, kappa: float, mu2_fraction: float = 0.5,
                      volumetric: str = "spec") -> "MaterialLaw":
        return cls(Model.MOONEY_RIVLIN, (1.0 - mu2_fraction) * mu, mu2_fraction * mu, kappa, volumetric)

    @classmethod
    def linear(cls, mu: float, kappa: float) -> "MaterialLaw":
        return cls(Model.LINEAR, mu, 0.0, kappa)

    @property
    def mu(self) -> float:
        """Shear modulus at small strain, Pa."""
        return self.mu1 + self.mu2

    @property
    def codes(self) -> tuple[int, float, float, float, int]:
        """Arguments of :func:`point_law`: (model code, mu1, mu2, kappa, volumetric code)."""
        model = {Model.NEO_HOOKEAN: MODEL_NEO_HOOKEAN, Model.MOONEY_RIVLIN: MODEL_MOONEY_RIVLIN,
                 Model.LINEAR: MODEL_LINEAR}[self.model]
        vol = {"spec": VOL_LOG, "quadratic": VOL_QUADRATIC}[self.volumetric]
        return model, float(self.mu1), float(self.mu2), float(self.kappa), vol

    @property
    def is_linear(self) -> bool:
        return self.model is Model.LINEAR


@nb.njit(cache=True, inline="always")
def _det3(F):
    return (F[0, 0] * (F[1, 1] * F[2, 2] - F[1, 2] * F[2, 1])
            - F[0, 1] * (F[1, 0] * F[2, 2] - F[1, 2] * F[2, 0])
            + F[0, 2] * (F[1, 0] * F[2, 1] - F[1, 1] * F[2, 0]))


@nb.njit(cache=True, inline="always")
def _inv3(F, J, out):
    """out = F^{-1} given J = det F."""
    out[0, 0] = (F[1, 1] * F[2, 2] - F[1, 2] * F[2, 1]) / J
    out[0, 1] = (F[0, 2] * F[2, 1] - F[0, 1] * F[2, 2]) / J
    out[0, 2] = (F[0, 1] * F[1, 2] - F[0, 2] * F[1, 1]) / J
    out[1, 0] = (F[1, 2] * F[2, 0] - F[1, 0] * F[2, 2]) / J
    out[1, 1] = (F[0, 0] * F[2, 2] - F[0, 2] * F[2, 0]) / J
    out[1, 2] = (F[0, 2] * F[1, 0] - F[0, 0] * F[1, 2]) / J
    out[2, 0] = (F[1, 0] * F[2, 1] - F[1, 1] * F[2, 0]) / J
    out[2, 1] = (F[0, 1] * F[2, 0] - F[0, 0] * F[2, 1]) / J
    out[2, 2] = (F[0, 0] * F[1, 1] - F[0, 1] * F[1, 0]) / J


@nb.njit(cache=True)
def _linear_law(F, mu, kappa, P, A, want_tangent):
    lam = kappa - 2.0 * mu / 3.0
    tr = F[0, 0] + F[1, 1] + F[2, 2] - 3.0
    W = 0.5 * lam * tr * tr
    for i in range(3):
        for j in range(3):
            eij = 0.5 * (F[i, j] + F[j, i]) - (1.0 if i == j else 0.0)
            W += mu * eij * eij
            P[i, j] = 2.0 * mu * eij + (lam * tr if i == j else 0.0)
    if want_tangent:
        for i in range(3):
            for j in range(3):
                for k in range(3):
                    for l in range(3):
                        v = 0.0
                        if i == j and k == l:
                            v += lam
                        if i == k and j == l:
                            v += mu
                        if i == l and j == k:
                            v += mu
                        A[i, j, k, l] = v
    return W


@nb.njit(cache=True, inline="always")
def _inv3w(F, J, out):
    """out[0] = F^{-1} given J = det F (out is the (6, 3, 3) scratch of point_law)."""
    out[0, 0, 0] = (F[1, 1] * F[2, 2] - F[1, 2] * F[2, 1]) / J
    out[0, 0, 1] = (F[0, 2] * F[2, 1] - F[0, 1] * F[2, 2]) / J
    out[0, 0, 2] = (F[0, 1] * F[1, 2] - F[0, 2] * F[1, 1]) / J
    out[0, 1, 0] = (F[1, 2] * F[2, 0] - F[1, 0] * F[2, 2]) / J
    out[0, 1, 1] = (F[0, 0] * F[2, 2] - F[0, 2] * F[2, 0]) / J
    out[0, 1, 2] = (F[0, 2] * F[1, 0] - F[0, 0] * F[1, 2]) / J
    out[0, 2, 0] = (F[1, 0] * F[2, 1] - F[1, 1] * F[2, 0]) / J
    out[0, 2, 1] = (F[0, 1] * F[2, 0] - F[0, 0] * F[2, 1]) / J
    out[0, 2, 2] = (F[0, 0] * F[1, 1] - F[0, 1] * F[1, 0]) / J


@nb.njit(cache=True)
def point_law(F, model, mu1, mu2, kappa, vol, P, A, want_tangent, wk):
    """Energy density W(F); fills P (3,3) and, if ``want_tangent``, A (3,3,3,3).

    A[i, J, k, L] = dP[i, J] / dF[k, L].  Returns NaN when det F <= 0
    (hyperelastic models), so callers can detect inverted points.  ``wk`` is a
    scratch array of shape (6, 3, 3) (no allocation in the hot loop).
    """
    if model == MODEL_LINEAR:
        return _linear_law(F, mu1 + mu2, kappa, P, A, want_tangent)
    J = _det3(F)
    if not (J > 0.0):
        for i in range(3):
            for j in range(3):
                P[i, j] = np.nan
        return np.nan
    # scratch (no views: index wk directly): 0 Fi, 1 C, 2 B, 3 dI1, 4 dI2, 5 dJ
    _inv3w(F, J, wk)
    has_i2 = mu2 != 0.0
    for i in range(3):
        for j in range(3):
            wk[1, i, j] = F[0, i] * F[0, j] + F[1, i] * F[1, j] + F[2, i] * F[2, j]
    I1 = wk[1, 0, 0] + wk[1, 1, 1] + wk[1, 2, 2]
    I2 = 0.0
    if has_i2:
        trC2 = 0.0
        for i in range(3):
            for j in range(3):
                trC2 += wk[1, i, j] * wk[1, j, i]
        I2 = 0.5 * (I1 * I1 - trC2)
        for i in range(3):
            for j in range(3):
                wk[2, i, j] = F[i, 0] * F[j, 0] + F[i, 1] * F[j, 1] + F[i, 2] * F[j, 2]
    lnJ = math.log(J)
    Jm23 = J ** (-2.0 / 3.0)
    Jm43 = Jm23 * Jm23
    # partial derivatives of W(I1, I2, J)
    W1 = 0.5 * mu1 * Jm23
    W2 = 0.5 * mu2 * Jm43
    if vol == VOL_LOG:
        Wv = 0.25 * kappa * ((J - 1.0) ** 2 + lnJ * lnJ)
        WvJ = 0.5 * kappa * ((J - 1.0) + lnJ / J)
        WvJJ = 0.5 * kappa * (1.0 + (1.0 - lnJ) / (J * J))
    else:
        Wv = 0.5 * kappa * (J - 1.0) ** 2
        WvJ = kappa * (J - 1.0)
        WvJJ = kappa
    W = 0.5 * mu1 * (Jm23 * I1 - 3.0) + 0.5 * mu2 * (Jm43 * I2 - 3.0) + Wv
    WJ = -mu1 / 3.0 * Jm23 / J * I1 - 2.0 * mu2 / 3.0 * Jm43 / J * I2 + WvJ
    W1J = -mu1 / 3.0 * Jm23 / J
    W2J = -2.0 * mu2 / 3.0 * Jm43 / J
    WJJ = 5.0 * mu1 / 9.0 * Jm23 / (J * J) * I1 + 14.0 * mu2 / 9.0 * Jm43 / (J * J) * I2 + WvJJ
    # first derivatives of the invariants: dI1 = wk[3], dI2 = wk[4], dJ = wk[5]
    for i in range(3):
        for j in range(3):
            wk[3, i, j] = 2.0 * F[i, j]
            wk[5, i, j] = J * wk[0, j, i]
            if has_i2:
                FC = F[i, 0] * wk[1, 0, j] + F[i, 1] * wk[1, 1, j] + F[i, 2] * wk[1, 2, j]
                wk[4, i, j] = 2.0 * (I1 * F[i, j] - FC)
                P[i, j] = W1 * wk[3, i, j] + W2 * wk[4, i, j] + WJ * wk[5, i, j]
            else:
                wk[4, i, j] = 0.0
                P[i, j] = W1 * wk[3, i, j] + WJ * wk[5, i, j]
    if want_tangent and not has_i2:
        # A is major-symmetric; every term is written so that (iJ) <-> (kL) gives the same bits
        for i in range(3):
            for j in range(3):
                fji = wk[0, j, i]
                a1 = wk[3, i, j]
                aJ = wk[5, i, j]
                for k in range(3):
                    for l in range(3):
                        v = (WJ * J * (wk[0, l, k] * fji - wk[0, j, k] * wk[0, l, i])
                             + W1J * (a1 * wk[5, k, l] + aJ * wk[3, k, l])
                             + WJJ * (aJ * wk[5, k, l]))
                        if i == k and j == l:
                            v += 2.0 * W1
                        A[i, j, k, l] = v
    elif want_tangent:
        # A is major-symmetric (A[iJkL] = A[kLiJ]): compute one half, mirror
        for i in range(3):
            for j in range(3):
                for k in range(3):
                    for l in range(3):
                        if k * 3 + l < i * 3 + j:
                            continue
                        dik = 1.0 if i == k else 0.0
                        djl = 1.0 if j == l else 0.0
                        d2J = J * (wk[0, l, k] * wk[0, j, i] - wk[0, j, k] * wk[0, l, i])
                        v = (W1 * 2.0 * dik * djl + WJ * d2J
                             + W1J * (wk[3, i, j] * wk[5, k, l] + wk[5, i, j] * wk[3, k, l])
                             + WJJ * wk[5, i, j] * wk[5, k, l])
                        if has_i2:
                            d2I2 = 2.0 * (2.0 * F[i, j] * F[k, l] + I1 * dik * djl - dik * wk[1, l, j]
                                          - F[i, l] * F[k, j] - wk[2, i, k] * djl)
                            v += W2 * d2I2 + W2J * (wk[4, i, j] * wk[5, k, l] + wk[5, i, j] * wk[4, k, l])
                        A[i, j, k, l] = v
                        A[k, l, i, j] = v
    return W


@nb.njit(cache=True, parallel=True)
def _evaluate(F, model, mu1, mu2, kappa, vol, W, P, A, want_tangent):
    for n in nb.prange(F.shape[0]):
        wk = np.empty((6, 3, 3))
        W[n] = point_law(F[n], model, mu1, mu2, kappa, vol, P[n], A[n], want_tangent, wk)


def evaluate(law: MaterialLaw, F: np.ndarray, tangent: bool = True):
    """Vectorised W, P, A at deformation gradients ``F`` of shape (..., 3, 3).

    Returns ``(W, P, A)`` with shapes (...), (..., 3, 3), (..., 3, 3, 3, 3)
    (A is None when ``tangent`` is False).
    """
    F = np.ascontiguousarray(F, dtype=float)
    shape = F.shape[:-2]
    Fn = F.reshape(-1, 3, 3)
    n = Fn.shape[0]
    W = np.empty(n)
    P = np.empty((n, 3, 3))
    A = np.empty((n, 3, 3, 3, 3) if tangent else (n, 1, 1, 1, 1))
    _evaluate(Fn, *law.codes, W, P, A, tangent)
    return (W.reshape(shape), P.reshape(shape + (3, 3)),
            A.reshape(shape + (3, 3, 3, 3)) if tangent else None)


def linear_elastic_tensor(mu: float, kappa: float) -> np.ndarray:
    """Isotropic small-strain elasticity tensor C[i,j,k,l] in Pa (lambda = kappa - 2 mu / 3)."""
    d = np.eye(3)
    lam = kappa - 2.0 * mu / 3.0
    return (lam * np.einsum("ij,kl->ijkl", d, d)
            + mu * (np.einsum("ik,jl->ijkl", d, d) + np.einsum("il,jk->ijkl", d, d)))
