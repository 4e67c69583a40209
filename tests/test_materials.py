"""Pointwise laws: finite-difference derivatives, zero stress, objectivity, small-strain limit."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mfemcontact.physics.materials import MaterialLaw, evaluate, linear_elastic_tensor

MU, KAPPA = 0.6e6, 30e6
LAWS = {
    "neo-hookean": MaterialLaw.neo_hookean(MU, KAPPA),
    "mooney-rivlin": MaterialLaw.mooney_rivlin(MU, KAPPA),
    "mooney-rivlin-0.3": MaterialLaw.mooney_rivlin(MU, KAPPA, mu2_fraction=0.3),
    "neo-hookean-quadratic": MaterialLaw.neo_hookean(MU, KAPPA, "quadratic"),
    "linear": MaterialLaw.linear(MU, KAPPA),
}


def random_F(rng, n, scale=0.35):
    F = np.eye(3) + scale * rng.standard_normal((n, 3, 3))
    flip = np.linalg.det(F) < 0.2
    F[flip] = np.eye(3) + 0.1 * rng.standard_normal((flip.sum(), 3, 3))
    assert (np.linalg.det(F) > 0).all()
    return F


@pytest.mark.parametrize("name", LAWS)
def test_stress_is_energy_gradient_and_tangent_is_stress_gradient(name, rng):
    law = LAWS[name]
    F = random_F(rng, 20)
    W, P, A = evaluate(law, F)
    h = 1e-6
    for k in range(3):
        for l in range(3):
            E = np.zeros((3, 3))
            E[k, l] = h
            Wp, Pp, _ = evaluate(law, F + E, tangent=False)
            Wm, Pm, _ = evaluate(law, F - E, tangent=False)
            dW = (Wp - Wm) / (2 * h)
            dP = (Pp - Pm) / (2 * h)
            np.testing.assert_allclose(P[:, k, l], dW, rtol=1e-6, atol=1e-6 * np.abs(P).max())
            np.testing.assert_allclose(A[:, :, :, k, l], dP, rtol=1e-6, atol=1e-6 * np.abs(A).max())


@pytest.mark.parametrize("name", LAWS)
def test_zero_stress_and_energy_in_reference_state(name):
    W, P, _ = evaluate(LAWS[name], np.eye(3)[None])
    assert abs(W[0]) < 1e-9 * MU
    assert np.abs(P).max() < 1e-9 * MU


@pytest.mark.parametrize("name", [n for n in LAWS if n != "linear"])
def test_objectivity(name, rng):
    law = LAWS[name]
    F = random_F(rng, 10)
    Q = Rotation.random(10, random_state=7).as_matrix()
    W, P, _ = evaluate(law, F, tangent=False)
    W2, P2, _ = evaluate(law, Q @ F, tangent=False)
    np.testing.assert_allclose(W2, W, rtol=1e-10, atol=1e-10 * MU)
    np.testing.assert_allclose(P2, Q @ P, rtol=1e-9, atol=1e-9 * MU)


@pytest.mark.parametrize("name", LAWS)
def test_small_strain_tangent_is_isotropic_elasticity(name):
    """At F = I (stress free) every law's tangent equals the isotropic elasticity tensor."""
    law = LAWS[name]
    _, _, A = evaluate(law, np.eye(3)[None])
    C = linear_elastic_tensor(law.mu, law.kappa)
    np.testing.assert_allclose(A[0], C, atol=1e-8 * KAPPA)


def test_linear_elastic_tensor_is_independent_of_laws():
    """lambda/mu from E, nu: the tensor reproduces sigma = E/(1+nu) (eps + nu/(1-2nu) tr eps I)."""
    E, nu = 1.8e6, 0.3
    mu, kappa = E / (2 * (1 + nu)), E / (3 * (1 - 2 * nu))
    eps = np.array([[1e-3, 2e-4, 0], [2e-4, -5e-4, 1e-4], [0, 1e-4, 3e-4]])
    sig = np.einsum("ijkl,kl->ij", linear_elastic_tensor(mu, kappa), eps)
    expected = E / (1 + nu) * (eps + nu / (1 - 2 * nu) * np.trace(eps) * np.eye(3))
    np.testing.assert_allclose(sig, expected, rtol=1e-12)


@pytest.mark.parametrize("name", [n for n in LAWS if n != "linear"])
def test_inverted_point_is_reported_as_nan(name):
    F = np.diag([1.0, 1.0, -0.5])[None]
    W, P, _ = evaluate(LAWS[name], F)
    assert np.isnan(W[0]) and np.isnan(P).all()


def test_volumetric_response_matches_spec_energy():
    """Pure dilation F = s I: W = kappa/4 ((J-1)^2 + ln(J)^2) exactly (isochoric part vanishes)."""
    law = LAWS["neo-hookean"]
    for s in [0.9, 1.0, 1.05, 1.2]:
        J = s ** 3
        W, _, _ = evaluate(law, s * np.eye(3)[None])
        assert W[0] == pytest.approx(KAPPA / 4 * ((J - 1) ** 2 + np.log(J) ** 2), rel=1e-12, abs=1e-6)


def test_simple_shear_neo_hookean_closed_form():
    """Simple shear F = I + g e1 (x) e2 (J = 1): W = mu g^2 / 2, P_12 = mu g."""
    law = LAWS["neo-hookean"]
    for g in [0.1, 0.5, 1.0]:
        F = np.eye(3)
        F[0, 1] = g
        W, P, _ = evaluate(law, F[None])
        assert W[0] == pytest.approx(MU * g * g / 2, rel=1e-12)
        assert P[0, 0, 1] == pytest.approx(MU * g, rel=1e-12)


def test_simple_shear_mooney_rivlin_closed_form():
    """Simple shear: I1 = I2 = 3 + g^2, so W = (mu1 + mu2) g^2 / 2 for any split."""
    law = LAWS["mooney-rivlin-0.3"]
    g = 0.7
    F = np.eye(3)
    F[0, 1] = g
    W, P, _ = evaluate(law, F[None])
    assert W[0] == pytest.approx(MU * g * g / 2, rel=1e-12)


# -- Mooney-Rivlin closed forms that see the mu1 / mu2 split ------------------------------
# Decoupled law, Cauchy stress (Cayley-Hamilton on bbar, det bbar = 1):
#     sigma = dev(mu1 bbar - mu2 bbar^-1) / J + W_vol'(J) I,
# written here from the invariants, not from the code's chain rule.  Incompressible
# limit (J = 1, lateral faces free): nominal stress against the stretch lam
#     uniaxial     F = diag(lam, lam^-1/2, lam^-1/2):  P_11 = (mu1 + mu2 / lam)   (lam - lam^-2)
#     equibiaxial  F = diag(lam, lam, lam^-2):         P_11 = (mu1 + mu2 lam^2) (lam - lam^-5)
# simple shear F = I + g e1 (x) e2 (J = 1):  sigma_12 = mu g, N1 = sigma_11 - sigma_22 = mu g^2,
# N2 = sigma_22 - sigma_33 = -mu2 g^2 (the split shows in N2 and in the stretch tests).
MR_FRACTIONS = [0.0, 0.25, 0.5, 1.0]
STRETCHES = np.array([0.6, 0.8, 1.25, 1.6, 2.2, 3.0])


def mr_cauchy_closed_form(F, mu1, mu2, kappa):
    J = np.linalg.det(F)
    bbar = J ** (-2.0 / 3.0) * F @ F.T
    S = mu1 * bbar - mu2 * np.linalg.inv(bbar)
    dev = S - np.trace(S) / 3.0 * np.eye(3)
    p = 0.5 * kappa * ((J - 1.0) + np.log(J) / J)  # d/dJ of kappa/4 ((J-1)^2 + ln^2 J)
    return dev / J + p * np.eye(3)


def cauchy(law, F):
    _, P, _ = evaluate(law, F[None], tangent=False)
    return P[0] @ F.T / np.linalg.det(F)


@pytest.mark.parametrize("fraction", MR_FRACTIONS)
def test_mooney_rivlin_cauchy_stress_closed_form_at_random_F(fraction, rng):
    law = MaterialLaw.mooney_rivlin(MU, KAPPA, mu2_fraction=fraction)
    for F in random_F(rng, 10):
        expected = mr_cauchy_closed_form(F, (1 - fraction) * MU, fraction * MU, KAPPA)
        np.testing.assert_allclose(cauchy(law, F), expected, rtol=1e-9, atol=1e-9 * KAPPA)


@pytest.mark.parametrize("fraction", MR_FRACTIONS)
def test_mooney_rivlin_simple_shear_normal_stress_differences(fraction):
    """N1 = mu g^2 for every split, N2 = -mu2 g^2: N2 measures mu2 alone."""
    law = MaterialLaw.mooney_rivlin(MU, KAPPA, mu2_fraction=fraction)
    mu2 = fraction * MU
    for g in [0.2, 0.7, 1.5]:
        F = np.eye(3)
        F[0, 1] = g
        s = cauchy(law, F)
        assert s[0, 1] == pytest.approx(MU * g, rel=1e-10)
        assert s[0, 0] - s[1, 1] == pytest.approx(MU * g * g, rel=1e-10)
        assert s[1, 1] - s[2, 2] == pytest.approx(-mu2 * g * g, rel=1e-10, abs=1e-10 * MU)


def _free_lateral(law, F_of):
    """Stretch s of the stress-free directions: root of the code's lateral P in a bracket."""
    from scipy.optimize import brentq

    def lateral(s):
        _, P, _ = evaluate(law, F_of(s)[None], tangent=False)
        return P[0, 2, 2]
    return brentq(lateral, 0.02, 5.0, xtol=1e-15, rtol=1e-15)


UNIAXIAL = (lambda lam: lambda s: np.diag([lam, s, s]),
            lambda lam, m1, m2: (m1 + m2 / lam) * (lam - lam ** -2))
EQUIBIAXIAL = (lambda lam: lambda s: np.diag([lam, lam, s]),
               lambda lam, m1, m2: (m1 + m2 * lam ** 2) * (lam - lam ** -5))


@pytest.mark.parametrize("test", ["uniaxial", "equibiaxial"])
@pytest.mark.parametrize("fraction", MR_FRACTIONS)
def test_mooney_rivlin_nominal_stress_compressible_law(test, fraction):
    """Compressible law (kappa/mu = 50): lateral stretch from the closed form's sigma = 0,
    then the code's P_11 (and its zero lateral stress) at that F."""
    from scipy.optimize import brentq

    kappa = 50 * MU
    mu1, mu2 = (1 - fraction) * MU, fraction * MU
    law = MaterialLaw.mooney_rivlin(MU, kappa, mu2_fraction=fraction)
    F_of = (UNIAXIAL if test == "uniaxial" else EQUIBIAXIAL)[0]
    for lam in STRETCHES:
        s = brentq(lambda s: mr_cauchy_closed_form(F_of(lam)(s), mu1, mu2, kappa)[2, 2], 0.02, 5.0,
                   xtol=1e-15, rtol=1e-15)
        F = F_of(lam)(s)
        sig = mr_cauchy_closed_form(F, mu1, mu2, kappa)
        _, P, _ = evaluate(law, F[None], tangent=False)
        assert P[0, 0, 0] == pytest.approx(np.linalg.det(F) * sig[0, 0] / lam, rel=1e-9)
        assert abs(P[0, 2, 2]) < 1e-9 * MU and abs(P[0, 1, 1] - P[0, 0, 0] * (test == "equibiaxial")) < 1e-9 * MU


@pytest.mark.parametrize("test", ["uniaxial", "equibiaxial"])
@pytest.mark.parametrize("fraction", MR_FRACTIONS)
def test_mooney_rivlin_nominal_stress_incompressible_limit(test, fraction):
    """kappa/mu = 1e4 and 1e5, lateral faces free (root of the code's own lateral stress):
    P_11 tends to the incompressible closed form at the rate of the volumetric penalty.
    First order: J - 1 ~ sigma/kappa, so the relative error is below |sigma_11|/kappa up to
    an O(1) factor (bound 2 |sigma_11|/kappa, sigma_11 = lam P_11), and it falls tenfold with
    kappa (measured 0.26..72 mu/kappa, the largest at lam = 3 equibiaxial, mu2 = mu)."""
    mu1, mu2 = (1 - fraction) * MU, fraction * MU
    F_of, closed = UNIAXIAL if test == "uniaxial" else EQUIBIAXIAL
    worst = []
    for kappa in (1e4 * MU, 1e5 * MU):
        law = MaterialLaw.mooney_rivlin(MU, kappa, mu2_fraction=fraction)
        rel = []
        for lam in STRETCHES:
            F = F_of(lam)(_free_lateral(law, F_of(lam)))
            _, P, _ = evaluate(law, F[None], tangent=False)
            c = closed(lam, mu1, mu2)
            rel.append(abs(P[0, 0, 0] - c) / abs(c))
            assert rel[-1] < 2.0 * abs(lam * c) / kappa, (lam, kappa, rel[-1])
        worst.append(max(rel))
    assert 8.0 < worst[0] / worst[1] < 12.0, worst
