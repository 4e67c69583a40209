"""Closed-form linear-elastic contact solutions (reference solutions and boundary data).

All quantities are SI (m, Pa, N). Every function accepts scalars or numpy arrays
(broadcast against each other) and is vectorised.

Sign conventions (project convention, see ``docs/analytic.md``)
----------------------------------------------------------------
* The elastic body (half-space) occupies ``z <= 0``; its surface is ``z = 0`` with
  outward unit normal ``+e_z``.  The rigid plate is above (``z > 0``).
* Point forces ``Fx``, ``Fz`` are the Cartesian components of the force vector applied
  *to the body* at the surface origin.  A compressive normal load (plate pressing
  down) is therefore ``Fz < 0``.  A positive displacement ``u_z`` points out of the
  body (towards the plate).
* Johnson (Contact Mechanics, 1985) uses the opposite orientation (body in ``z >= 0``,
  ``z`` into the body, compressive ``P > 0``).  His formulas are mapped with
  ``z_J = -z``, ``u_zJ = -u_z``, ``P = -Fz``; ``x``, ``y``, ``u_x``, ``u_y`` unchanged.
* Hertz pressures ``p`` are compressive magnitudes (``p >= 0``); the traction they exert
  on the body is ``t_z = -p``.
* Tangential (Tresca) quantities: ``Q >= 0`` is the tangential force transmitted to the
  body in ``+x``; ``delta >= 0`` is the rigid tangential displacement of the stick zone
  (the plate) relative to the distant body in the same direction.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import brentq

__all__ = [
    "mu_from_E_nu",
    "kappa_from_E_nu",
    "effective_modulus",
    "hertz_contact_radius",
    "hertz_approach",
    "hertz_load_from_approach",
    "hertz_max_pressure",
    "hertz_pressure",
    "tresca_partial_slip_traction",
    "tresca_partial_slip_force",
    "tresca_partial_slip_displacement",
    "tresca_stick_radius_from_force",
    "tresca_force_from_displacement",
    "tresca_force_displacement_curve",
    "tresca_partial_slip_axis_displacement",
    "boussinesq_displacement",
    "cerruti_displacement",
    "cerruti_disc_surface_uz",
    "cerruti_disc_displacement",
]


# ---------------------------------------------------------------------------
# elastic constants
# ---------------------------------------------------------------------------
def mu_from_E_nu(E, nu):
    """Shear modulus mu = G = E / (2 (1 + nu))  [Pa]."""
    return np.asarray(E, dtype=float) / (2.0 * (1.0 + np.asarray(nu, dtype=float)))


def kappa_from_E_nu(E, nu):
    """Bulk modulus kappa = E / (3 (1 - 2 nu))  [Pa] (infinite at nu = 0.5)."""
    nu = np.asarray(nu, dtype=float)
    with np.errstate(divide="ignore"):
        return np.asarray(E, dtype=float) / (3.0 * (1.0 - 2.0 * nu))


def effective_modulus(E, nu):
    """Contact modulus against a rigid counter-body, E* = E / (1 - nu^2)  [Pa].

    Johnson (1985) section 4.2, 1/E* = (1-nu1^2)/E1 + (1-nu2^2)/E2 with E2 -> infinity.
    """
    nu = np.asarray(nu, dtype=float)
    return np.asarray(E, dtype=float) / (1.0 - nu * nu)


# ---------------------------------------------------------------------------
# Hertz: elastic sphere (radius R) on a rigid frictionless flat
# Johnson (1985) ch. 4 section 4.2, eqs. (4.22)-(4.24).
# ---------------------------------------------------------------------------
def hertz_contact_radius(P, R, E, nu):
    """Hertz contact radius a = (3 P R / (4 E*))^(1/3)  [m], Johnson eq. (4.22).

    P >= 0 compressive normal load [N], R sphere radius [m]. At nu = 0.5,
    E* = 4 mu and a = (3 P R / (16 mu))^(1/3) (theory.md section 1).
    """
    Es = effective_modulus(E, nu)
    return np.cbrt(3.0 * np.asarray(P, dtype=float) * np.asarray(R, dtype=float) / (4.0 * Es))


def hertz_approach(P, R, E, nu):
    """Hertz approach delta = a^2 / R = (9 P^2 / (16 R E*^2))^(1/3)  [m], Johnson eq. (4.23).

    delta >= 0 is the distance by which the rigid flat moves into the undeformed sphere.
    """
    a = hertz_contact_radius(P, R, E, nu)
    return a * a / np.asarray(R, dtype=float)


def hertz_load_from_approach(delta, R, E, nu):
    """Hertz load P = (4/3) E* R^(1/2) delta^(3/2)  [N] (inverse of ``hertz_approach``)."""
    Es = effective_modulus(E, nu)
    d = np.asarray(delta, dtype=float)
    return 4.0 / 3.0 * Es * np.sqrt(np.asarray(R, dtype=float)) * d * np.sqrt(d)


def hertz_max_pressure(P, R, E, nu):
    """Peak Hertz pressure p0 = 3 P / (2 pi a^2)  [Pa], Johnson eq. (4.24)."""
    a = hertz_contact_radius(P, R, E, nu)
    return 3.0 * np.asarray(P, dtype=float) / (2.0 * np.pi * a * a)


def hertz_elliptic_semi_axes(P, R1, R2, E, nu):
    """Semi-axes (a, b) [m] of the Hertz elliptic contact of a body with principal radii of
    curvature R1 >= R2 [m] on a rigid frictionless flat under the load P [N].

    Johnson (1985) section 4.2, eqs. (4.39)-(4.40): with A = 1/(2 R1), B = 1/(2 R2),
    k = b/a, e^2 = 1 - k^2 and the complete elliptic integrals K(e), E(e),
    B/A = (E/k^2 - K)/(K - E) fixes e, and A = 3 P (K - E) / (2 pi E* a^3 e^2) gives a;
    a lies along the direction of R1.  R1 = R2 is the circle (``hertz_contact_radius``).
    """
    from scipy.optimize import brentq
    from scipy.special import ellipe, ellipk

    R1, R2, P = float(R1), float(R2), float(P)
    if R2 > R1:
        raise ValueError("R1 >= R2 expected")
    Es = float(effective_modulus(E, nu))
    if R1 == R2:
        a = float(hertz_contact_radius(P, R1, E, nu))
        return a, a
    ratio = R1 / R2

    def f(m):  # m = e^2
        K, Ee = ellipk(m), ellipe(m)
        return (Ee / (1.0 - m) - K) / (K - Ee) - ratio

    m = brentq(f, 1e-12, 1.0 - 1e-15, xtol=1e-15, rtol=1e-15)
    K, Ee = ellipk(m), ellipe(m)
    a = (3.0 * P * (K - Ee) * 2.0 * R1 / (2.0 * np.pi * Es * m)) ** (1.0 / 3.0)
    return float(a), float(a * np.sqrt(1.0 - m))


def hertz_pressure(r, P, R, E, nu):
    """Hertz pressure p(r) = p0 sqrt(1 - r^2/a^2) for r < a, 0 outside  [Pa].

    Johnson section 4.2 (pressure of the form of section 3.4, n = 1/2); compressive magnitude (traction t_z = -p).
    """
    a = hertz_contact_radius(P, R, E, nu)
    p0 = hertz_max_pressure(P, R, E, nu)
    s = 1.0 - (np.asarray(r, dtype=float) / a) ** 2
    return p0 * np.sqrt(np.clip(s, 0.0, None))


# ---------------------------------------------------------------------------
# Tresca partial slip of a circular contact of fixed radius a under a tangential
# force Q, constant shear strength sigma (no coupling of normal and tangential
# problems, as in Cattaneo-Mindlin, Johnson ch. 7 section 7.2).
#
# Derivation (Ciavarella 1998 / Jaeger 1998 superposition, written with the
# method of dimensionality reduction, Popov & Hess 2015): full sliding traction
# sigma on r < a, minus a corrector on r < c equal to the "pressure" an indenter of
# the same profile would exert at contact radius c.  The 1D line load of the
# uniform traction is 2 sigma sqrt(a^2 - x^2); the corrector's is
# 2 sigma [sqrt(a^2 - x^2) - sqrt(a^2 - c^2)] on |x| < c, so the stick zone carries
# the constant line load 2 sigma sqrt(a^2 - c^2) and translates rigidly by
# delta = 2 sigma sqrt(a^2 - c^2) / G*, G* = 4 G / (2 - nu).  Abel inversion of the
# corrector gives the traction below.  Although the Cerruti surface kernel is
# anisotropic for nu > 0, its cos(2 theta) part is (d_yy - d_xx) of the potential
# Psi = int q |x - x'| dA', and Laplacian(Psi) = int q / |x - x'| dA' is constant
# in the stick zone, so that part vanishes there: u_x = delta and u_y = 0 hold
# exactly in r < c for every nu (verified by quadrature in the tests).  The only
# approximations are the usual Cattaneo-Mindlin ones: the normal-tangential
# coupling is neglected (it vanishes at nu = 0.5 against a rigid plate) and the
# slip in the annulus is not exactly parallel to x (u_y != 0 there).
# ---------------------------------------------------------------------------
def tresca_partial_slip_traction(r, c, a, sigma):
    """Tangential traction q_x(r) [Pa] of the Tresca partial-slip solution (in +x).

    q = sigma                                           for c <= r < a (slip annulus)
    q = (2 sigma / pi) arccos(sqrt((c^2 - r^2) / (a^2 - r^2)))   for r < c (stick zone)
    q = 0                                               for r >= a.
    Continuous at r = c; 0 <= q <= sigma everywhere (Tresca admissible).
    """
    r = np.abs(np.asarray(r, dtype=float))
    c = np.asarray(c, dtype=float)
    a = np.asarray(a, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.sqrt(np.clip((c * c - r * r) / (a * a - r * r), 0.0, 1.0))
        stick = 2.0 * sigma / np.pi * np.arccos(s)
    q = np.where(r < c, stick, sigma)
    return np.where(r < a, q, 0.0) * np.ones_like(stick)


def tresca_partial_slip_force(c, a, sigma):
    """Tangential force Q(c) = 2 sigma [a^2 arccos(c/a) + c sqrt(a^2 - c^2)]  [N].

    c in [0, a] stick radius [m]; Q(a) = 0, Q(0) = sigma pi a^2 (gross sliding).
    """
    c = np.asarray(c, dtype=float)
    a = np.asarray(a, dtype=float)
    rho = np.clip(c / a, 0.0, 1.0)
    return 2.0 * sigma * a * a * (np.arccos(rho) + rho * np.sqrt(1.0 - rho * rho))


def tresca_partial_slip_displacement(c, a, sigma, G, nu):
    """Tangential displacement delta(c) = (2 - nu) sigma sqrt(a^2 - c^2) / (2 G)  [m].

    Rigid displacement of the stick zone r < c relative to the distant half-space.
    delta(a) = 0; delta(0) = (2 - nu) sigma a / (2 G) at the onset of gross sliding.
    Initial stiffness dQ/d delta at c = a equals Mindlin's 8 G a / (2 - nu), the
    tangential stiffness of a bonded rigid circular punch (Johnson section 3.6 / 7.2).
    """
    c = np.asarray(c, dtype=float)
    a = np.asarray(a, dtype=float)
    return (2.0 - nu) * sigma * np.sqrt(np.clip(a * a - c * c, 0.0, None)) / (2.0 * G)


def tresca_stick_radius_from_force(Q, a, sigma):
    """Stick radius c [m] with tresca_partial_slip_force(c, a, sigma) = |Q| (brentq).

    |Q| must lie in [0, sigma pi a^2] (up to a relative 1e-12); raises ValueError otherwise.
    Q and a broadcast; scalar in, scalar out.
    """
    Qa, aa, sa = np.broadcast_arrays(np.abs(np.asarray(Q, dtype=float)),
                                     np.asarray(a, dtype=float),
                                     np.asarray(sigma, dtype=float))
    out = np.empty(Qa.shape)
    for idx in np.ndindex(Qa.shape):
        q, ai, si = float(Qa[idx]), float(aa[idx]), float(sa[idx])
        qmax = si * np.pi * ai * ai
        if q > qmax * (1.0 + 1e-12):
            raise ValueError(f"|Q| = {q!r} N exceeds sigma pi a^2 = {qmax!r} N (gross sliding)")
        if q >= qmax:
            out[idx] = 0.0
        elif q <= 0.0:
            out[idx] = ai
        else:
            out[idx] = brentq(lambda c: float(tresca_partial_slip_force(c, ai, si)) - q,
                              0.0, ai, xtol=1e-15 * ai, rtol=4 * np.finfo(float).eps)
    return out[()] if out.ndim == 0 else out


def tresca_force_from_displacement(delta, a, sigma, G, nu):
    """Q(delta) [N] for delta >= 0 [m]: partial slip, then Q = sigma pi a^2 (gross sliding).

    Explicit: s = sqrt(a^2 - c^2) = 2 G delta / ((2 - nu) sigma), c = sqrt(a^2 - s^2).
    Odd in delta.
    """
    d = np.asarray(delta, dtype=float)
    a = np.asarray(a, dtype=float)
    s = np.clip(2.0 * G * np.abs(d) / ((2.0 - nu) * sigma), 0.0, a)
    c = np.sqrt(np.clip(a * a - s * s, 0.0, None))
    return np.sign(d) * tresca_partial_slip_force(c, a, sigma)


def tresca_force_displacement_curve(a, sigma, G, nu, n=101):
    """(delta, Q) arrays [m], [N] of the partial-slip branch from c = a to c = 0.

    n points equally spaced in delta from 0 to (2 - nu) sigma a / (2 G).
    """
    s = np.linspace(0.0, a, int(n))
    c = np.sqrt(np.clip(a * a - s * s, 0.0, None))
    return tresca_partial_slip_displacement(c, a, sigma, G, nu), tresca_partial_slip_force(c, a, sigma)


def tresca_partial_slip_axis_displacement(depth, c, a, sigma, G, nu):
    """Half-space displacement u_x(0, 0, -depth) [m] on the axis under the partial-slip traction.

    depth >= 0 [m] below the contact centre; c, a [m], sigma, G [Pa].  The traction of
    ``tresca_partial_slip_traction`` (along +x on r < a) integrated against the Cerruti
    kernel (``cerruti_displacement``).  On the axis the angular integral is analytic
    (x^2 averages to r^2 / 2), leaving one radial integral, done by adaptive quadrature
    (scipy ``quad``, break at r = c):
        u_x = 1/(4 pi G) int_0^a q(r) 2 pi r [1/rho + r^2/(2 rho^3)
              + (1 - 2 nu)(1/s - r^2/(2 rho s^2))] dr,   rho = sqrt(r^2 + D^2), s = rho + D.
    u_y = u_z = 0 there by symmetry.  Limits: at depth 0 the axis point is in the stick zone
    and u_x = delta(c) (``tresca_partial_slip_displacement``; the kernel then reduces to
    (2 - nu) / (2 G) int_0^a q dr and int_0^a q dr = sigma sqrt(a^2 - c^2)); for depth >> a
    it tends to the Cerruti point force Q(c) (1 + (1 - 2 nu)/2) / (4 pi G depth), with a
    relative correction O((a / depth)^2).  The displacement of the stick zone relative to
    the axis point at that depth is therefore delta(c) minus this value: the reference
    for a finite body whose far field is not a half-space's.  Relative accuracy ~1e-10.
    Vectorised over depth (loop); c, a, sigma, G, nu scalars.
    """
    from scipy.integrate import quad

    D = np.asarray(depth, dtype=float)
    c, a, G, nu = float(c), float(a), float(G), float(nu)
    b = 1.0 - 2.0 * nu
    pts = [c] if 0.0 < c < a else None

    def one(d):
        def f(r):
            rho = np.hypot(r, d)
            if rho == 0.0:
                return float(tresca_partial_slip_traction(r, c, a, sigma)) * 2.0 * np.pi * (1.5 + 0.5 * b)
            s = rho + d
            k = r / rho + r ** 3 / (2.0 * rho ** 3) + b * (r / s - r ** 3 / (2.0 * rho * s * s))
            return float(tresca_partial_slip_traction(r, c, a, sigma)) * 2.0 * np.pi * k
        return quad(f, 0.0, a, points=pts, epsabs=0.0, epsrel=1e-11, limit=200)[0] / (4.0 * np.pi * G)

    out = np.array([one(float(d)) for d in D.ravel()]).reshape(D.shape)
    return out[()] if out.ndim == 0 else out


# ---------------------------------------------------------------------------
# Point-force solutions on the half-space z <= 0
# Boussinesq: Johnson eq. (3.18a-c); Cerruti: Johnson eq. (3.19a-c); both from
# Love's potentials (Love, Treatise, 1927, sections 166-167).
# ---------------------------------------------------------------------------
def _rho_and_rho_minus_z(x, y, z):
    r2 = x * x + y * y
    rho = np.sqrt(r2 + z * z)
    # rho - z without cancellation (z > 0 is outside the body: analytic continuation)
    with np.errstate(divide="ignore", invalid="ignore"):
        rmz = np.where(z <= 0.0, rho - z, r2 / (rho + z))
    return rho, rmz


def boussinesq_displacement(x, y, z, Fz, G, nu):
    """Displacement u(x, y, z) [m], shape (..., 3), of a normal point force at the origin.

    Fz [N]: z-component of the force applied to the body at the surface origin
    (compression: Fz < 0).  Body z <= 0, u_z > 0 out of the body.  With
    rho = |x| and s = rho - z (> 0 in the body):
        u_x = Fz/(4 pi G) [ x z / rho^3 + (1 - 2 nu) x / (rho s) ]
        u_y = Fz/(4 pi G) [ y z / rho^3 + (1 - 2 nu) y / (rho s) ]
        u_z = Fz/(4 pi G) [ z^2 / rho^3 + 2 (1 - nu) / rho ]
    (Johnson eq. (3.18) with z_J = -z, P = -Fz, u_zJ = -u_z). Singular at the origin
    (non-finite values there); u ~ 1/rho.
    """
    x, y, z = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (x, y, z)))
    rho, s = _rho_and_rho_minus_z(x, y, z)
    k = np.asarray(Fz, dtype=float) / (4.0 * np.pi * G)
    with np.errstate(divide="ignore", invalid="ignore"):
        r3 = rho ** 3
        h = (1.0 - 2.0 * nu) / (rho * s)
        ux = k * (x * z / r3 + x * h)
        uy = k * (y * z / r3 + y * h)
        uz = k * (z * z / r3 + 2.0 * (1.0 - nu) / rho)
    return np.stack(np.broadcast_arrays(ux, uy, uz), axis=-1)


def cerruti_displacement(x, y, z, Fx, G, nu):
    """Displacement u(x, y, z) [m], shape (..., 3), of a tangential point force at the origin.

    Fx [N]: force applied to the body at the surface origin, along +x.  Body z <= 0,
    u_z > 0 out of the body.  With rho = |x|, s = rho - z:
        u_x = Fx/(4 pi G) [ 1/rho + x^2/rho^3 + (1 - 2 nu) (1/s - x^2/(rho s^2)) ]
        u_y = Fx/(4 pi G) [ x y/rho^3 - (1 - 2 nu) x y/(rho s^2) ]
        u_z = Fx/(4 pi G) [ x z/rho^3 - (1 - 2 nu) x/(rho s) ]
    (Johnson eq. (3.19) with z_J = -z, u_zJ = -u_z).  On the surface
    u_z = -(1 - 2 nu) Fx x / (4 pi G r^2): the surface ahead of the force (x > 0) sinks
    into the body, the surface behind it rises.  Singular at the origin.
    """
    x, y, z = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (x, y, z)))
    rho, s = _rho_and_rho_minus_z(x, y, z)
    k = np.asarray(Fx, dtype=float) / (4.0 * np.pi * G)
    b = 1.0 - 2.0 * nu
    with np.errstate(divide="ignore", invalid="ignore"):
        r3 = rho ** 3
        ux = k * (1.0 / rho + x * x / r3 + b * (1.0 / s - x * x / (rho * s * s)))
        uy = k * (x * y / r3 - b * x * y / (rho * s * s))
        uz = k * (x * z / r3 - b * x / (rho * s))
    return np.stack(np.broadcast_arrays(ux, uy, uz), axis=-1)


# ---------------------------------------------------------------------------
# Uniform tangential traction q (along +x) on the disc r <= a of the surface z = 0
# ---------------------------------------------------------------------------
def cerruti_disc_surface_uz(x, y, q, a, G, nu):
    """Surface normal displacement u_z(x, y, 0) [m] under a uniform traction q [Pa] in +x on r <= a.

        u_z = -(1 - 2 nu) q r cos(theta) / (4 G)          r <= a
        u_z = -(1 - 2 nu) q a^2 cos(theta) / (4 G r)      r >= a
    (theory.md section 7, Johnson section 3.6 (tangential loading of a circular region) with the sign of our convention): obtained by
    integrating the surface Cerruti u_z over the disc (the 2D logarithmic potential of a
    uniform disc).  The leading half (x > 0) sinks into the body, the trailing half rises.
    """
    x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
    r2 = x * x + y * y
    k = -(1.0 - 2.0 * nu) * q / (4.0 * G)
    a2 = np.asarray(a, dtype=float) ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        outside = k * a2 * x / r2
    return np.where(r2 <= a2, k * x, outside)


def _disc_rule(a, n_r, n_theta):
    t, w = np.polynomial.legendre.leggauss(int(n_r))
    r = 0.5 * a * (1.0 + t)
    wr = 0.5 * a * w * r
    th = 2.0 * np.pi * (np.arange(int(n_theta)) + 0.5) / int(n_theta)
    wt = 2.0 * np.pi / int(n_theta)
    xi = (r[:, None] * np.cos(th)[None, :]).ravel()
    eta = (r[:, None] * np.sin(th)[None, :]).ravel()
    wq = (wr[:, None] * wt * np.ones_like(th)[None, :]).ravel()
    return xi, eta, wq


def cerruti_disc_displacement(x, y, z, q, a, G, nu, n_r=8, n_theta=32, chunk=4096):
    """Displacement [m], shape (..., 3), of a uniform traction q [Pa] in +x on the disc r <= a.

    Numerical quadrature of ``cerruti_displacement`` over the disc: Gauss-Legendre
    (n_r points, weight r dr) in radius times the periodic trapezoidal rule (n_theta
    points) in angle.  Meant for points away from the loaded disc (boundary data of a
    truncated half-space).  Measured relative error with the defaults (n_r=8,
    n_theta=32) against adaptive scipy quadrature: 2e-4 at 1.2 a from the disc centre,
    5e-9 at 1.6 a, 2e-11 at 2 a, < 1e-15 at >= 3 a (tests/test_analytic.py checks
    1e-9 at 2 a and 1e-13 beyond 3 a).  Error decays geometrically with distance and
    with n_r, n_theta.  Not accurate near or inside the loaded disc (the kernel is
    singular there); on the surface use ``cerruti_disc_surface_uz`` for u_z.
    """
    x, y, z = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (x, y, z)))
    shape = x.shape
    X, Y, Z = x.ravel(), y.ravel(), z.ravel()
    xi, eta, wq = _disc_rule(float(a), n_r, n_theta)
    out = np.empty((X.size, 3))
    step = max(1, int(chunk))
    for i0 in range(0, X.size, step):
        sl = slice(i0, i0 + step)
        u = cerruti_displacement(X[sl, None] - xi, Y[sl, None] - eta, Z[sl, None], 1.0, G, nu)
        out[sl] = np.einsum("pqk,q->pk", u, wq) * q
    return out.reshape(shape + (3,))
