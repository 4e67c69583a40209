"""Independent checks of mfemcontact.physics.analytic.

Every closed form is compared with something computed another way:
* point-force fields: Navier's equations (finite differences), traction-free surface,
  force balance on a hemisphere, homogeneity of degree -1, Betti reciprocity;
* Hertz and disc solutions: numerical quadrature of the point-force Green's functions
  over the loaded area (polar coordinates centred at the evaluation point remove the
  1/rho singularity; square-root end points are handled by a cosine map);
* Tresca partial slip: resultant of the traction by scipy quad, stick-zone displacement
  by 2D quadrature of the Cerruti kernel, Mindlin's initial tangential stiffness.
"""

import numpy as np
import pytest
from scipy import integrate

from mfemcontact.physics import analytic as A

G0 = 0.6e6  # Pa
NUS = [0.0, 0.3, 0.49]


# ---------------------------------------------------------------------------
# numerical helpers (independent of the closed forms under test)
# ---------------------------------------------------------------------------
def _fd_grad(fun, p, h):
    """Displacement gradient H[..., i, j] = d u_i / d x_j (4th-order central differences).

    p has shape (..., 3); fun maps (..., 3) points to (..., 3) displacements.
    """
    p = np.asarray(p, dtype=float)
    H = np.empty(p.shape[:-1] + (3, 3))
    for j in range(3):
        e = np.zeros(3)
        e[j] = h
        H[..., :, j] = (-fun(p + 2 * e) + 8 * fun(p + e) - 8 * fun(p - e) + fun(p - 2 * e)) / (12 * h)
    return H


def _stress(fun, p, h, G, nu):
    H = _fd_grad(fun, p, h)
    eps = 0.5 * (H + np.swapaxes(H, -1, -2))
    lam = 2 * G * nu / (1 - 2 * nu)
    return lam * np.trace(eps, axis1=-2, axis2=-1)[..., None, None] * np.eye(3) + 2 * G * eps


def _ray_breaks(x0, y0, ex, ey, radii):
    """Sorted distances along rays x0 + rho e at which circles |x| = R are crossed."""
    b = x0 * ex + y0 * ey
    c0 = x0 * x0 + y0 * y0
    pts = [np.zeros_like(ex)]
    for R in radii:
        disc = b * b - c0 + R * R
        sq = np.sqrt(np.clip(disc, 0.0, None))
        for r in (-b - sq, -b + sq):
            pts.append(np.where(disc > 0, np.clip(r, 0.0, None), 0.0))
    return np.sort(np.stack(pts, axis=-1), axis=-1)


def surface_displacement(x0, y0, traction, radii, G, nu, nphi=256, ng=32):
    """u(x0, y0, 0) of a surface traction field (tx, ty, tz)(x, y) supported in r < max(radii).

    Polar coordinates centred at the evaluation point (the 1/rho kernel times rho dA is
    bounded), periodic trapezoid in angle, Gauss-Legendre with a cosine map on each ray
    segment between crossings of the circles in ``radii`` (integrable square-root end
    behaviour and jumps of the traction are placed at segment ends).
    """
    phi = 2 * np.pi * (np.arange(nphi) + 0.5) / nphi
    ex, ey = np.cos(phi), np.sin(phi)
    br = _ray_breaks(x0, y0, ex, ey, radii)
    t, w = np.polynomial.legendre.leggauss(ng)
    s = 0.5 * (1 + t)
    ws = 0.5 * w
    m = 0.5 * (1 - np.cos(np.pi * s))  # cosine map: rho - lo ~ s^2 at both ends
    dm = 0.5 * np.pi * np.sin(np.pi * s) * ws
    u = np.zeros(3)
    for k in range(br.shape[1] - 1):
        lo, hi = br[:, k : k + 1], br[:, k + 1 : k + 2]
        rho = lo + (hi - lo) * m
        wr = (hi - lo) * dm
        X, Y = x0 + rho * ex[:, None], y0 + rho * ey[:, None]
        tx, ty, tz = traction(X, Y)
        dx, dy = -rho * ex[:, None], -rho * ey[:, None]  # evaluation point minus source
        uc = A.cerruti_displacement(dx, dy, 0.0, 1.0, G, nu)
        # tangential force along y: rotate the Cerruti solution by 90 degrees
        ucy = A.cerruti_displacement(dy, -dx, 0.0, 1.0, G, nu)
        ucy = np.stack([-ucy[..., 1], ucy[..., 0], ucy[..., 2]], axis=-1)
        ub = A.boussinesq_displacement(dx, dy, 0.0, 1.0, G, nu)
        f = tx[..., None] * uc + ty[..., None] * ucy + tz[..., None] * ub
        f = np.where((wr > 0)[..., None], f, 0.0)  # zero-length segments (rho = 0)
        u += np.einsum("pk,pkc->c", wr * rho, f) * (2 * np.pi / nphi)
    return u


# ---------------------------------------------------------------------------
# elastic constants
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("nu", [0.0, 0.25, 0.49, 0.499])
def test_moduli_identities(nu):
    E = 1.8e6
    mu, kappa = A.mu_from_E_nu(E, nu), A.kappa_from_E_nu(E, nu)
    # inverse relations E = 9 kappa mu / (3 kappa + mu), nu = (3 kappa - 2 mu) / (2 (3 kappa + mu))
    assert np.isclose(9 * kappa * mu / (3 * kappa + mu), E, rtol=1e-12)
    assert np.isclose((3 * kappa - 2 * mu) / (2 * (3 * kappa + mu)), nu, rtol=1e-12, atol=1e-15)


def test_moduli_vectorised():
    E = np.array([1.5e6, 1.8e6])
    np.testing.assert_allclose(A.mu_from_E_nu(E, 0.5), E / 3)
    assert A.kappa_from_E_nu(E, np.array([0.3, 0.49])).shape == (2,)


# ---------------------------------------------------------------------------
# Hertz
# ---------------------------------------------------------------------------
R_CAP = 9.42e-3


@pytest.mark.parametrize("P", [0.27, 0.55, 1.65, 2.12])
def test_hertz_spec_radius_incompressible(P):
    mu = 0.6e6
    E = 3 * mu  # nu = 0.5
    a_spec = (3 * P * R_CAP / (16 * mu)) ** (1 / 3)
    assert np.isclose(A.hertz_contact_radius(P, R_CAP, E, 0.5), a_spec, rtol=1e-13)


def test_hertz_consistency_and_equilibrium():
    E, nu = 1.8e6, 0.49
    P = np.array([0.27, 0.55, 1.65, 2.12])
    d = A.hertz_approach(P, R_CAP, E, nu)
    np.testing.assert_allclose(A.hertz_load_from_approach(d, R_CAP, E, nu), P, rtol=1e-13)
    a = A.hertz_contact_radius(P, R_CAP, E, nu)
    for Pi, ai in zip(P, a):
        tot = integrate.quad(lambda r: 2 * np.pi * r * A.hertz_pressure(r, Pi, R_CAP, E, nu),
                             0, ai, epsabs=0, epsrel=1e-12)[0]
        assert abs(tot - Pi) / Pi < 1e-9
        assert A.hertz_pressure(1.0001 * ai, Pi, R_CAP, E, nu) == 0.0
        assert np.isclose(A.hertz_pressure(0.0, Pi, R_CAP, E, nu),
                          A.hertz_max_pressure(Pi, R_CAP, E, nu), rtol=1e-14)


@pytest.mark.parametrize("nu", NUS)
def test_hertz_surface_displacement_from_boussinesq(nu):
    """The Hertz pressure pushed through Boussinesq gives u_z = -(delta - r^2 / 2R) in r < a."""
    E, P = 1.8e6, 1.65
    a = A.hertz_contact_radius(P, R_CAP, E, nu)
    d = A.hertz_approach(P, R_CAP, E, nu)
    G = A.mu_from_E_nu(E, nu)

    def trac(X, Y):
        p = A.hertz_pressure(np.hypot(X, Y), P, R_CAP, E, nu)
        return 0 * p, 0 * p, -p  # pressure pushes the body down (-z)

    for x0, y0 in [(0.0, 0.0), (0.4 * a, 0.1 * a), (-0.2 * a, -0.7 * a), (0.0, 0.95 * a)]:
        u = surface_displacement(x0, y0, trac, [a], G, nu)
        expect = -(d - (x0 * x0 + y0 * y0) / (2 * R_CAP))
        assert abs(u[2] - expect) / d < 1e-9, (x0, y0, u, expect)


# ---------------------------------------------------------------------------
# point forces: Boussinesq and Cerruti
# ---------------------------------------------------------------------------
def _fields(nu, G=G0):
    return {
        "boussinesq": (lambda p: A.boussinesq_displacement(p[..., 0], p[..., 1], p[..., 2], 1.0, G, nu),
                       np.array([0, 0, 1.0])),
        "cerruti": (lambda p: A.cerruti_displacement(p[..., 0], p[..., 1], p[..., 2], 1.0, G, nu),
                    np.array([1.0, 0, 0])),
    }


RNG_POINTS = np.random.default_rng(7).uniform(-1, 1, size=(6, 3)) * [1, 1, 0.5] - [0, 0, 0.55]


@pytest.mark.parametrize("nu", NUS)
@pytest.mark.parametrize("kind", ["boussinesq", "cerruti"])
def test_point_force_navier(kind, nu):
    """Navier: div sigma = 0 at points inside the body (z < 0), by FD of the FD stress."""
    fun, _ = _fields(nu)[kind]
    h = 2e-3
    for p in RNG_POINTS:
        S = lambda q: _stress(fun, q, 1e-4, G0, nu)  # noqa: E731
        div = np.zeros(3)
        for j in range(3):
            e = np.zeros(3)
            e[j] = h
            div += (-S(p + 2 * e)[:, j] + 8 * S(p + e)[:, j] - 8 * S(p - e)[:, j] + S(p - 2 * e)[:, j]) / (12 * h)
        scale = np.abs(S(p)).max() / np.linalg.norm(p)
        assert np.abs(div).max() < 1e-6 * scale, (kind, p, div, scale)


@pytest.mark.parametrize("nu", NUS)
@pytest.mark.parametrize("kind", ["boussinesq", "cerruti"])
def test_point_force_traction_free_surface(kind, nu):
    fun, _ = _fields(nu)[kind]
    for x, y in [(0.3, 0.0), (-0.2, 0.5), (0.0, -1.0), (0.7, 0.7)]:
        p = np.array([x, y, 0.0])
        S = _stress(fun, p, 1e-5, G0, nu)
        assert np.abs(S[:, 2]).max() < 1e-8 * np.abs(S).max(), (kind, p, S)


@pytest.mark.parametrize("nu", NUS)
@pytest.mark.parametrize("kind", ["boussinesq", "cerruti"])
def test_point_force_balance_on_hemisphere(kind, nu):
    """Traction on a hemisphere around the origin balances the applied force: int sigma n = -F."""
    fun, F = _fields(nu)[kind]
    Rh = 0.8
    t, w = np.polynomial.legendre.leggauss(24)
    th = 0.25 * np.pi * (1 + t)  # polar angle from -z axis, [0, pi/2]
    wt = 0.25 * np.pi * w
    nphi = 32
    phis = 2 * np.pi * np.arange(nphi) / nphi
    TH, PH = np.meshgrid(th, phis, indexing="ij")
    n = np.stack([np.sin(TH) * np.cos(PH), np.sin(TH) * np.sin(PH), -np.cos(TH)], axis=-1)
    S = _stress(fun, Rh * n, 1e-5, G0, nu)
    wgt = Rh * Rh * np.sin(TH) * wt[:, None] * (2 * np.pi / nphi)
    tot = np.einsum("abij,abj,ab->i", S, n, wgt)
    np.testing.assert_allclose(tot, -F, atol=1e-7)


@pytest.mark.parametrize("kind", ["boussinesq", "cerruti"])
def test_point_force_homogeneous_and_decaying(kind):
    fun, _ = _fields(0.3)[kind]
    for p in RNG_POINTS:
        np.testing.assert_allclose(fun(5.0 * p), fun(p) / 5.0, rtol=1e-12, atol=1e-30)


def test_point_force_reciprocity_and_signs():
    """Betti: u_z at B due to Fx at O equals u_x at O due to Fz at B (unit forces)."""
    nu, G = 0.3, G0
    for x, y in [(0.3, 0.1), (-0.5, 0.2), (0.1, -0.9)]:
        uz_c = A.cerruti_displacement(x, y, 0.0, 1.0, G, nu)[2]
        ux_b = A.boussinesq_displacement(-x, -y, 0.0, 1.0, G, nu)[0]
        assert np.isclose(uz_c, ux_b, rtol=1e-13)
    # a compressive (downward) force pushes the surface down and pulls it inwards
    u = A.boussinesq_displacement(0.1, 0.0, 0.0, -1.0, G, nu)
    assert u[2] < 0 and u[0] < 0
    # an upward force lifts the surface
    assert A.boussinesq_displacement(0.0, 0.0, -0.1, 1.0, G, nu)[2] > 0
    # a +x force drags everything nearby along +x; the leading side sinks
    u = A.cerruti_displacement(0.1, 0.05, 0.0, 1.0, G, nu)
    assert u[0] > 0 and u[2] < 0
    assert A.cerruti_displacement(-0.1, 0.05, 0.0, 1.0, G, nu)[2] > 0


def test_point_force_shapes_and_axis():
    x = np.linspace(-1, 1, 5)[:, None]
    y = np.linspace(-1, 1, 4)[None, :]
    assert A.boussinesq_displacement(x, y, -0.1, 1.0, G0, 0.3).shape == (5, 4, 3)
    assert A.cerruti_displacement(x, y, -0.1, 1.0, G0, 0.3).shape == (5, 4, 3)
    # finite on the axis below the origin (rho - z = 2|z|)
    assert np.all(np.isfinite(A.cerruti_displacement(0.0, 0.0, -1.0, 1.0, G0, 0.49)))
    assert np.all(np.isfinite(A.boussinesq_displacement(0.0, 0.0, -1.0, 1.0, G0, 0.49)))


# ---------------------------------------------------------------------------
# uniform tangential traction on a disc
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("nu", NUS)
def test_cerruti_disc_surface_uz_inside(nu):
    q, a = 0.3e6, 1e-3

    def trac(X, Y):
        ins = (X * X + Y * Y < a * a).astype(float)
        return q * ins, 0 * ins, 0 * ins

    for x0, y0 in [(0.5 * a, 0.2 * a), (-0.8 * a, 0.1 * a), (0.0, 0.6 * a), (0.3 * a, -0.9 * a)]:
        u = surface_displacement(x0, y0, trac, [a], G0, nu, ng=8)
        uz = A.cerruti_disc_surface_uz(x0, y0, q, a, G0, nu)
        scale = q * a / G0
        assert abs(u[2] - uz) < 1e-11 * scale, (x0, y0, u, uz)


@pytest.mark.parametrize("nu", [0.3, 0.49])
def test_cerruti_disc_surface_uz_outside_scipy(nu):
    """Outside the disc the integrand is regular: scipy dblquad over the disc."""
    q, a = 0.3e6, 1e-3
    for x0, y0 in [(1.5 * a, 0.5 * a), (-3 * a, 2 * a)]:
        f = lambda th, r: r * A.cerruti_displacement(x0 - r * np.cos(th), y0 - r * np.sin(th), 0.0, q, G0, nu)[2]  # noqa: E731
        num = integrate.dblquad(f, 0, a, 0, 2 * np.pi, epsabs=0, epsrel=1e-10)[0]
        uz = A.cerruti_disc_surface_uz(x0, y0, q, a, G0, nu)
        assert abs(num - uz) / abs(uz) < 1e-8
    # explicit sign in our convention: leading half sinks, trailing half rises
    assert A.cerruti_disc_surface_uz(0.5 * a, 0.0, q, a, G0, nu) < 0
    assert A.cerruti_disc_surface_uz(-2 * a, 0.0, q, a, G0, nu) > 0
    # continuity across r = a
    assert np.isclose(A.cerruti_disc_surface_uz(a * (1 - 1e-12), 0, q, a, G0, nu),
                      A.cerruti_disc_surface_uz(a * (1 + 1e-12), 0, q, a, G0, nu), rtol=1e-9)


def test_cerruti_disc_displacement_accuracy():
    """Fixed-rule disc quadrature vs adaptive scipy quadrature, and point-force far field."""
    q, a, nu = 0.3e6, 1e-3, 0.49
    pts = np.array([[2 * a, 0.5 * a, -0.2 * a], [-3 * a, 2 * a, -1 * a], [15 * a, 5 * a, -3 * a]])
    u = A.cerruti_disc_displacement(pts[:, 0], pts[:, 1], pts[:, 2], q, a, G0, nu)
    assert u.shape == (len(pts), 3)
    for p, ui in zip(pts, u):
        dist = np.linalg.norm(p)
        scale = q * a * a / (G0 * dist)
        ref = np.empty(3)
        for k in range(3):
            f = lambda th, r: r * A.cerruti_displacement(p[0] - r * np.cos(th), p[1] - r * np.sin(th), p[2], q, G0, nu)[k]  # noqa: E731
            ref[k] = integrate.dblquad(f, 0, a, 0, 2 * np.pi, epsabs=1e-14 * scale, epsrel=1e-12)[0]
        tol = 1e-9 if dist < 2.9 * a else 1e-13
        assert np.abs(ui - ref).max() < tol * np.abs(ref).max(), (p, ui, ref)
    # far field tends to the point force q pi a^2, with O((a/d)^2) relative correction
    far = np.array([0.0, 40 * a, -30 * a])
    uf = A.cerruti_disc_displacement(*far, q, a, G0, nu)
    up = A.cerruti_displacement(*far, q * np.pi * a * a, G0, nu)
    assert np.abs(uf - up).max() < 1e-3 * np.abs(up).max()
    # consistent with the closed-form surface u_z well outside the disc
    xs = np.array([4 * a, -6 * a, 3 * a])
    ys = np.array([1 * a, 2 * a, -5 * a])
    np.testing.assert_allclose(A.cerruti_disc_displacement(xs, ys, 0.0, q, a, G0, nu)[:, 2],
                               A.cerruti_disc_surface_uz(xs, ys, q, a, G0, nu), rtol=1e-9)


# ---------------------------------------------------------------------------
# Tresca partial slip
# ---------------------------------------------------------------------------
A_T, SIG = 1.2e-3, 0.41e6


@pytest.mark.parametrize("c_over_a", [0.0, 0.2, 0.5, 0.8, 0.97, 1.0])
def test_tresca_force_is_resultant_of_traction(c_over_a):
    c = c_over_a * A_T
    f = lambda r: 2 * np.pi * r * A.tresca_partial_slip_traction(r, c, A_T, SIG)  # noqa: E731
    pts = [c] if 0 < c < A_T else None
    num = integrate.quad(f, 0, A_T, points=pts, epsabs=0, epsrel=1e-12, limit=200)[0]
    Q = A.tresca_partial_slip_force(c, A_T, SIG)
    Qmax = SIG * np.pi * A_T ** 2
    assert abs(num - Q) < 1e-10 * Qmax


def test_tresca_limits_and_traction_bounds():
    Qmax = SIG * np.pi * A_T ** 2
    assert A.tresca_partial_slip_force(A_T, A_T, SIG) == pytest.approx(0.0, abs=1e-15 * Qmax)
    assert A.tresca_partial_slip_force(0.0, A_T, SIG) == pytest.approx(Qmax, rel=1e-14)
    assert A.tresca_partial_slip_force(1e-6 * A_T, A_T, SIG) == pytest.approx(Qmax, rel=1e-5)
    assert A.tresca_partial_slip_force((1 - 1e-12) * A_T, A_T, SIG) < 1e-5 * Qmax
    c = 0.6 * A_T
    r = np.linspace(0, 1.2 * A_T, 2001)
    q = A.tresca_partial_slip_traction(r, c, A_T, SIG)
    assert np.all(q >= 0) and np.all(q <= SIG * (1 + 1e-15))
    assert np.all(q[r >= A_T] == 0) and np.all(q[(r > c) & (r < A_T)] == SIG)
    assert np.all(np.diff(q[r < c]) >= 0)  # increases towards the slip annulus
    qc = A.tresca_partial_slip_traction(c * (1 - 1e-10), c, A_T, SIG)
    assert qc == pytest.approx(SIG, rel=1e-4)  # continuous at r = c
    # monotone Q(c)
    cs = np.linspace(0, A_T, 50)
    assert np.all(np.diff(A.tresca_partial_slip_force(cs, A_T, SIG)) < 0)


@pytest.mark.parametrize("nu", NUS)
@pytest.mark.parametrize("c_over_a", [0.3, 0.6, 0.9])
def test_tresca_stick_zone_displacement_from_cerruti(nu, c_over_a):
    """The traction translates the stick zone rigidly by delta(c): u_x = delta, u_y = 0 in r < c."""
    G = A.mu_from_E_nu(1.8e6, nu)
    c = c_over_a * A_T
    d = A.tresca_partial_slip_displacement(c, A_T, SIG, G, nu)

    def trac(X, Y):
        t = A.tresca_partial_slip_traction(np.hypot(X, Y), c, A_T, SIG)
        return t, 0 * t, 0 * t

    for fx, fy in [(0.0, 0.0), (0.5, 0.0), (0.0, 0.5), (0.9, 0.0), (0.0, -0.9), (-0.6, 0.6)]:
        u = surface_displacement(fx * c, fy * c, trac, [c, A_T], G, nu)
        assert abs(u[0] - d) < 1e-10 * d, (fx, fy, u, d)
        assert abs(u[1]) < 1e-10 * d
    # in the slip annulus the surface lags behind the stick zone (slip opposes the traction)
    for fr in [1.1, 1.05 / c_over_a if c_over_a < 0.9 else 1.08]:
        r0 = min(fr * c, 0.98 * A_T)
        u = surface_displacement(r0 / np.sqrt(2), r0 / np.sqrt(2), trac, [c, A_T], G, nu)
        assert u[0] < d


@pytest.mark.parametrize("nu", [0.3, 0.49])
def test_tresca_curve_stiffness_and_gross_sliding(nu):
    G = A.mu_from_E_nu(1.8e6, nu)
    delta, Q = A.tresca_force_displacement_curve(A_T, SIG, G, nu, n=20001)
    assert delta[0] == 0 and Q[0] == pytest.approx(0, abs=1e-20)
    assert np.all(np.diff(delta) > 0) and np.all(np.diff(Q) > 0)
    # Mindlin: initial tangential stiffness of a circular contact 8 G a / (2 - nu)
    k0 = (Q[1] - Q[0]) / (delta[1] - delta[0])
    assert k0 == pytest.approx(8 * G * A_T / (2 - nu), rel=1e-3)
    # gross sliding at delta = (2 - nu) sigma a / (2 G), with zero slope
    assert delta[-1] == pytest.approx((2 - nu) * SIG * A_T / (2 * G), rel=1e-14)
    assert Q[-1] == pytest.approx(SIG * np.pi * A_T ** 2, rel=1e-14)
    assert (Q[-1] - Q[-2]) / (delta[-1] - delta[-2]) < 1e-2 * k0
    # explicit Q(delta) agrees with the parametric curve and saturates beyond
    np.testing.assert_allclose(A.tresca_force_from_displacement(delta, A_T, SIG, G, nu), Q,
                               rtol=1e-9, atol=1e-12 * Q[-1])
    assert A.tresca_force_from_displacement(2 * delta[-1], A_T, SIG, G, nu) == pytest.approx(Q[-1])
    assert A.tresca_force_from_displacement(-delta[100], A_T, SIG, G, nu) == pytest.approx(-Q[100])


def test_tresca_stick_radius_inversion():
    c = np.array([[0.0, 0.1], [0.55, 1.0]]) * A_T
    Q = A.tresca_partial_slip_force(c, A_T, SIG)
    c_back = A.tresca_stick_radius_from_force(Q, A_T, SIG)
    assert c_back.shape == c.shape
    np.testing.assert_allclose(c_back, c, rtol=0, atol=1e-10 * A_T)
    assert isinstance(A.tresca_stick_radius_from_force(float(Q[1, 0]), A_T, SIG), float)
    with pytest.raises(ValueError):
        A.tresca_stick_radius_from_force(1.01 * SIG * np.pi * A_T ** 2, A_T, SIG)


def _disc_integral_cerruti(x0, y0, z0, c, nu, G, ng=48, nphi=96):
    """u(x0, y0, z0) (z0 < 0) of the partial-slip traction by 2D quadrature of the Cerruti kernel.

    Source polar coordinates (r, theta) about the disc centre: Gauss-Legendre with a
    cosine map on r in [0, c] and [c, a] (square-root behaviour of the traction at r = c
    and the jump at a sit at segment ends), periodic trapezoid in theta.
    """
    t, w = np.polynomial.legendre.leggauss(ng)
    s = 0.5 * (1 + t)
    m = 0.5 * (1 - np.cos(np.pi * s))
    dm = 0.25 * np.pi * np.sin(np.pi * s) * w
    th = 2 * np.pi * (np.arange(nphi) + 0.5) / nphi
    u = np.zeros(3)
    for lo, hi in [(0.0, c), (c, A_T)]:
        if hi <= lo:
            continue
        r = lo + (hi - lo) * m
        wr = (hi - lo) * dm * r
        q = A.tresca_partial_slip_traction(r, c, A_T, SIG)
        X, Y = r[:, None] * np.cos(th), r[:, None] * np.sin(th)
        uc = A.cerruti_displacement(x0 - X, y0 - Y, z0, 1.0, G, nu)
        u += np.einsum("p,pkc->c", wr * q, uc) * (2 * np.pi / nphi)
    return u


@pytest.mark.parametrize("nu", NUS + [0.499])
def test_tresca_axis_displacement(nu):
    """u_x on the axis below the partial-slip traction: delta(c) at the surface (stick zone),
    2D quadrature of the Cerruti kernel at depth, the point force far away."""
    G = A.mu_from_E_nu(1.8e6, nu)
    for c_over_a in (0.0, 0.4, 0.9, 0.995):
        c = c_over_a * A_T
        d = A.tresca_partial_slip_displacement(c, A_T, SIG, G, nu)
        assert A.tresca_partial_slip_axis_displacement(0.0, c, A_T, SIG, G, nu) == pytest.approx(d, rel=1e-9)
        depths = np.array([0.3, 1.0, 3.0]) * A_T
        ux = A.tresca_partial_slip_axis_displacement(depths, c, A_T, SIG, G, nu)
        assert ux.shape == (3,) and np.all(np.diff(ux) < 0) and np.all(ux < d)
        for D, v in zip(depths, ux):
            u = _disc_integral_cerruti(0.0, 0.0, -D, c, nu, G)
            assert v == pytest.approx(u[0], rel=1e-8)
            assert abs(u[1]) < 1e-12 * abs(u[0])
            assert abs(u[2]) < 1e-9 * abs(u[0])
        Q = A.tresca_partial_slip_force(c, A_T, SIG)
        for D in (20 * A_T, 100 * A_T):
            far = A.cerruti_displacement(0.0, 0.0, -D, Q, G, nu)[..., 0]
            v = A.tresca_partial_slip_axis_displacement(D, c, A_T, SIG, G, nu)
            assert isinstance(v, float)
            assert abs(v / far - 1) < (A_T / D) ** 2  # O((a/D)^2) from the finite disc
    assert A.tresca_partial_slip_axis_displacement(2 * A_T, A_T, A_T, SIG, G, nu) == 0.0  # no traction
