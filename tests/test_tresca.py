"""Tresca partial slip of a circular contact against the closed form (Cattaneo-Mindlin with a
constant shear strength, mfemcontact.physics.analytic).

The closed form Q(c) = 2 sigma [a^2 arccos(c/a) + c sqrt(a^2 - c^2)],
delta(c) = (2 - nu) sigma sqrt(a^2 - c^2) / (2 G) is exact for a linear half-space whose
contact is the disc r < a (nu = 0.5: no normal/tangential coupling).  With Tresca friction
it depends on a and sigma only, not on the pressure, so the contact may as well be made
by a flat rigid plane on the disc itself.  The main test does exactly that: a truncated
half-space (cylinder of radius and height 20 a, bottom clamped, lateral surface free,
half model), whose candidate contact surface is the disc r <= a of its top face, pressed
by the rigid plane (frictionless approach), then sheared by moving the plane in +x.
Linear elasticity, nu = 0.499, sigma / G = 0.05.  Checked:

- tangential displacement against tangential force: the displacement of the stick zone
  (which moves with the plate) relative to the axis point at depth D ~ 4 a, against
  delta(c) minus the half-space displacement at that depth under the same closed-form
  traction (``analytic.tresca_partial_slip_axis_displacement``; the body is finite and
  clamped, D removes its far-field compliance), with c the closed-form stick radius of
  the computed Q; within 3 % at the test mesh;
- the stick radius: the closed-form c(Q) lies within one node of the discrete stick/slip
  boundary on the symmetry line;
- gross sliding: Q = sigma A (A the sum of the tributary areas in contact) within 0.5 %.

Why not the Hertz cap (``test_tresca_hertz_cap``, slow): two errors unrelated to the
friction law, measured (README, verification):
- the sphere is not a half-space.  With the closed-form traction applied as a load, the
  displacement of the stick zone relative to a point 2-5 a deep exceeds the half-space
  value by about a/R: +7 % at a/R = 0.064 with a 0.2 mm cap, +9..12 % with the sample's
  2 mm cap, +3 / +1 / 0 % at R = 20 / 40 / 100 mm (flat half-space mesh: within 3 %).
  Tangential loading is first-order sensitive to the surface slope, normal loading is not
  (2D wedge of angle 2 alpha: compliances ~ 1/(2 alpha -+ sin 2 alpha), stationary at
  alpha = pi/2 only for the normal load);
- nodal contact quadrature puts the contact edge of the curved body about half an element
  too far out (A = 1.14-1.25 pi a^2 at h = a/6 .. a/4), which stiffens the tangential
  response: -6 / -9 / -18 % at Q / Q_max = 0.14 / 0.56 / 0.94, h = a/4, R = 100 mm.
At h = a/4 on the sample cap the two nearly cancel (4.5 / 1.6 / 3.0 %); refined, the rim
error goes and the curvature excess stays (+7..9 % at a/8).  The flat contact has neither:
its contact zone is the meshed disc and its top is flat.  What remains is the singular
traction at the bonded contact edge, an O(h^0.9) error near full stick, hence the
nonconforming refinement of the rim (``flat_contact_mesh``).
"""

import numpy as np
import pytest

import mfem.ser as mfem

from mfemcontact.physics import analytic
from mfemcontact.solvers import newton
from mfemcontact.fem.body import ElasticBody
from mfemcontact.solvers.linalg import newton_linear_solve
from mfemcontact.problems.surface import RigidPlane
from mfemcontact.physics.friction import STATE_STICK, FrictionLaw
from mfemcontact.physics.materials import MaterialLaw
from mfemcontact.fem.meshing import halfspace_cylinder_mesh, sphere_cap_mesh
from mfemcontact.fem.refinement import element_sizes, snap_to_geometry
from mfemcontact.problems.contact_problem import BOTTOM, ContactProblem, Step

G, NU, SIGMA = 0.6e6, 0.499, 0.03e6
E = 2 * G * (1 + NU)
KAPPA = E / (3 * (1 - 2 * NU))
A = 0.6e-3               # contact radius (m)
D_OVER_DMAX = (0.1, 0.4, 0.7, 1.3)  # plate displacement / closed-form onset of gross sliding
FACTOR = 20.0            # truncated half-space: radius and height FACTOR * a
H_DISC = A / 4           # element size on the contact disc (ring spacing at the rim 0.22 a)
RIM_BAND = 0.08e-3       # refine the elements within this distance of the contact edge ...
RIM_SIZE = 0.075e-3      # ... until their size is below this (rim node spacing 0.056 a)


def flat_contact_mesh(h_disc=H_DISC, rim_size=RIM_SIZE, rim_band=RIM_BAND):
    """Truncated half-space with the contact disc r <= a (attribute 3) and its bottom as
    attribute 1 (clamped, ContactProblem's BOTTOM); the elements within ``rim_band`` of the
    contact edge r = a, z = 0 are refined nonconformingly until smaller than ``rim_size``
    (rim_size = None: no refinement)."""
    mesh = halfspace_cylinder_mesh(load_radius=A, radius_factor=FACTOR, height_factor=FACTOR,
                                   element_size_at_load=h_disc)
    height = FACTOR * A
    for be in range(mesh.GetNBE()):  # attribute 5 = lateral + bottom: the bottom becomes BOTTOM
        if mesh.GetBdrAttribute(be) == 5:
            z = np.array([mesh.GetVertexArray(v)[2] for v in mesh.GetBdrElementVertices(be)])
            if np.all(np.abs(z + height) < 1e-9 * height):
                mesh.SetBdrAttribute(be, BOTTOM)
    mesh.SetAttributes()
    if rim_size is None:
        return mesh
    mesh.EnsureNCMesh()
    for _ in range(8):
        mesh.NodesUpdated()
        C = np.array([[mesh.GetVertexArray(v)[:] for v in mesh.GetElementVertices(e)]
                      for e in range(mesh.GetNE())])
        r = np.hypot(C[..., 0], C[..., 1])
        near = (r.min(axis=1) <= A + rim_band) & (r.max(axis=1) >= A - rim_band) \
            & (C[..., 2].max(axis=1) >= -rim_band)
        marked = np.flatnonzero(near & (element_sizes(mesh) > rim_size * (1 + 1e-9)))
        if marked.size == 0:
            break
        mesh.GeneralRefinement(mfem.intArray([int(i) for i in marked]), 1, 1)
        snap_to_geometry(mesh)  # new rim nodes onto the circle r = a
    mesh.NodesUpdated()
    return mesh


def shear(prob, body, P, a, depth_target, ramp):
    """Frictionless approach to P (load fractions ``ramp``), then the plate steps
    D_OVER_DMAX * d_max in +x.

    Per step: d, Q, A, n_stick, n_contact, delta = d - u_x(axis node nearest depth_target),
    and the stick/slip bracket (c_lo, c_hi) with its neighbours on the symmetry line y = 0."""
    x = prob.initial_guess()
    solve = newton_linear_solve(prob)  # the production path: condensed, kept factorisation
    for s in ramp:
        prob.set_step(Step(P=s * P, dt=0.0, frictional=False))
        res = newton.solve(prob, x, solve)
        assert res.converged, res.reason
        x = res.x
        prob.commit(x, 0.0)
    X = body.true_coordinates().reshape(-1, 3)
    on_axis = np.flatnonzero(np.hypot(X[:, 0], X[:, 1]) < 1e-12)
    k_depth = on_axis[np.argmin(np.abs(X[on_axis, 2] + depth_target))]
    line = np.flatnonzero(np.abs(prob.surface.X[:, 1]) < 1e-12)  # contact nodes on y = 0
    r_line = np.abs(prob.surface.X[line, 0])
    r_sorted = np.sort(r_line)
    radii = r_sorted[np.concatenate([[True], np.diff(r_sorted) > 1e-6 * a])]  # distinct node radii
    d_max = (2 - NU) * SIGMA * a / (2 * G)
    rows = []
    for f in D_OVER_DMAX:
        d = f * d_max
        prob.set_step(Step(P=P, dt=1.0, plate=(d, 0.0), frictional=True))
        res = newton.solve(prob, x, solve)
        assert res.converged, res.reason
        x = res.x
        ev = prob.commit(x, 1.0)
        assert ev["P_contact"] == pytest.approx(P, rel=1e-8)
        u = ev["u_true"].reshape(-1, 3)
        stick = ev["state"][line] == STATE_STICK
        slip = ev["active"][line] & ~stick
        c_lo = r_line[stick].max() if stick.any() else 0.0
        c_hi = r_line[slip].min() if slip.any() else np.inf
        below = radii[radii < c_lo - 1e-6 * a]
        above = radii[radii > c_hi + 1e-6 * a]
        rows.append(dict(d=d, Q=ev["Q"], A=ev["A"], n_stick=ev["n_stick"], n_contact=ev["n_contact"],
                         delta=d - u[k_depth, 0], c_lo=c_lo, c_hi=c_hi,
                         c_min=below.max() if below.size else 0.0,
                         c_max=above.min() if above.size else np.inf))
    return -X[k_depth, 2], rows


def compare(a, depth, rows):
    """Closed-form c(Q) and delta(c) relative to the depth point, per partial-slip row."""
    out = []
    for r in rows:
        Q = r["Q"]
        if Q >= SIGMA * np.pi * a * a:
            continue
        c = analytic.tresca_stick_radius_from_force(Q, a, SIGMA)
        ref = analytic.tresca_partial_slip_displacement(c, a, SIGMA, G, NU) \
            - analytic.tresca_partial_slip_axis_displacement(depth, c, a, SIGMA, G, NU)
        out.append(dict(Q_ratio=Q / (SIGMA * np.pi * a * a), c=c / a, delta_ratio=r["delta"] / ref,
                        c_lo=r["c_lo"] / a, c_hi=r["c_hi"] / a, c_min=r["c_min"] / a, c_max=r["c_max"] / a))
    return out


def check_common(rows):
    last = rows[-1]
    assert last["n_stick"] == 0  # gross sliding reached
    assert last["Q"] == pytest.approx(SIGMA * last["A"], rel=5e-3)  # Q = sigma A
    assert all(r2["n_stick"] <= r1["n_stick"] for r1, r2 in zip(rows, rows[1:]))  # stick zone shrinks


def flat_contact_run(**mesh_kw):
    body = ElasticBody(flat_contact_mesh(**mesh_kw), 1, MaterialLaw.linear(G, KAPPA), "fbar")
    prob = ContactProblem(body, RigidPlane(z0=0.0), FrictionLaw.TRESCA, shear_strength=SIGMA,
                          regularisation_time=None, contact_attribute=3)
    P = 0.05  # N; irrelevant to Tresca at nu ~ 0.5 beyond keeping the disc in contact
    depth, rows = shear(prob, body, P, A, 4 * A, ramp=(1.0,))  # flat: the whole disc at once
    assert all(r["n_contact"] == prob.n_c for r in rows)  # the contact zone is the whole disc
    return body, depth, rows


def test_tresca_partial_slip_flat_contact():
    """Delta within 3 % of the closed form at Q / Q_max = 0.12, 0.48, 0.80 (rim node spacing
    0.056 a, 0.14 a inside; measured -2.6, -0.9, -1.3 %), the closed-form stick radius within
    one node of the discrete stick/slip boundary, gross sliding at Q = sigma A."""
    body, depth, rows = flat_contact_run()
    check_common(rows)
    cmp = compare(A, depth, rows)
    assert len(cmp) == 3
    for c in cmp:
        print({k: round(float(v), 4) for k, v in c.items()}, f"depth/a = {depth / A:.2f}, n_true = {body.n_true}")
        assert abs(c["delta_ratio"] - 1) < 0.03
        assert c["c_min"] <= c["c"] <= c["c_max"]


@pytest.mark.slow
def test_tresca_flat_contact_rim_convergence():
    """The displacement error near full stick (bonded rim, singular traction) falls with the rim
    size, about as h^0.9: measured 5.1, 2.6, 1.4 % at rim node spacing 0.11 a, 0.056 a,
    0.028 a (16k, 23k, 51k unknowns); at Q / Q_max = 0.48 and 0.80: 2.0, 0.9, 0.7 % and 1.7,
    1.3, 1.1 %."""
    errors = []
    for rim in (0.15e-3, 0.075e-3, 0.0375e-3):
        body, depth, rows = flat_contact_run(rim_size=rim)
        check_common(rows)
        cmp = compare(A, depth, rows)
        print(f"rim {rim:.3g} m, n_true {body.n_true}: delta ratios",
              [round(float(c["delta_ratio"]), 4) for c in cmp], [round(float(c["Q_ratio"]), 3) for c in cmp])
        errors.append([abs(c["delta_ratio"] - 1) for c in cmp])
    errors = np.array(errors)
    assert np.all(np.diff(errors[:, 0]) < 0)
    assert np.all(errors[1:] < 0.03)


@pytest.mark.slow
def test_tresca_hertz_cap():
    """The sample's spherical cap (R = 9.42 mm, a = 0.6 mm, h = a/4) under a Hertz load.

    Stick radius within one node, gross sliding at Q = sigma A, the stick zone shrinking.  The
    displacement is NOT the 3 % verification (see the module docstring): the curvature
    (+9..12 %) and the nodal contact-area rim error (-6..-18 %) partly cancel to 4.5, 1.6,
    3.0 % at Q / Q_max = 0.12, 0.48, 0.82; the 12 % bound only guards against regressions."""
    R = 9.42e-3
    P = analytic.hertz_load_from_approach(A ** 2 / R, R, E, NU)
    a = analytic.hertz_contact_radius(P, R, E, NU)
    h = 0.15e-3
    mesh = sphere_cap_mesh(element_size=2e-3, contact_element_size=h, contact_region_radius=1.5 * A)
    body = ElasticBody(mesh, 1, MaterialLaw.linear(G, KAPPA), "fbar")
    prob = ContactProblem(body, RigidPlane(z0=0.0), FrictionLaw.TRESCA, shear_strength=SIGMA,
                          regularisation_time=None)
    depth, rows = shear(prob, body, P, a, 4 * a, ramp=(0.25, 0.5, 1.0))
    check_common(rows)
    cmp = [c for c in compare(a, depth, rows) if c["Q_ratio"] <= 0.85]
    assert len(cmp) >= 2
    for c in cmp:
        print({k: round(float(v), 4) for k, v in c.items()})
        assert abs(c["delta_ratio"] - 1) < 0.12
        assert c["c_min"] <= c["c"] <= c["c_max"]


def flat_run_at_load(law, sigma, P, rim_size):
    """flat_contact_run with another law, shear strength (Pa) and normal load (N)."""
    global SIGMA
    saved, SIGMA = SIGMA, sigma  # shear() and compare() read the module's SIGMA
    try:
        body = ElasticBody(flat_contact_mesh(rim_size=rim_size), 1, law, "fbar")
        prob = ContactProblem(body, RigidPlane(z0=0.0), FrictionLaw.TRESCA, shear_strength=sigma,
                              regularisation_time=None, contact_attribute=3)
        depth, rows = shear(prob, body, P, A, 4 * A, ramp=(1.0,))
        check_common(rows)
        return rows, compare(A, depth, rows)
    finally:
        SIGMA = saved


@pytest.mark.slow
def test_small_load_neo_hookean_meets_linear_and_the_flat_punch_tresca_solution():
    """Small-load limit on the flat contact: sigma / G = 0.05 and 0.1 with P = 0.05 and 0.1 N
    (both loads scaled together), neo-Hookean against linear on the same mesh (rim node
    spacing 0.11 a).  Q / Q_max and delta / d_max at the four plate positions differ by an
    amount first order in the load: at most sigma / G, and doubling with it (ratio 1.6-2.4;
    measured differences 6e-4, 1.1e-3, 2.2e-3 in Q / Q_max at sigma / G = 0.05, 0.1, 0.2, the
    first step, on a coarser rim).  Both laws meet the Tresca partial-slip closed form: the
    neo-Hookean delta error is within the linear run's own (mesh) error plus sigma / G."""
    loads = [(0.03e6, 0.05), (0.06e6, 0.1)]
    diffs = []
    for sigma, P in loads:
        lin_rows, lin_cmp = flat_run_at_load(MaterialLaw.linear(G, KAPPA), sigma, P, 0.15e-3)
        nh_rows, nh_cmp = flat_run_at_load(MaterialLaw.neo_hookean(G, KAPPA), sigma, P, 0.15e-3)
        q_max, d_max = sigma * np.pi * A * A, (2 - NU) * sigma * A / (2 * G)
        dq = [abs(a["Q"] - b["Q"]) / q_max for a, b in zip(lin_rows, nh_rows)]
        dd = [abs(a["delta"] - b["delta"]) / d_max for a, b in zip(lin_rows, nh_rows)]
        print(f"sigma/G = {sigma / G:.3f}: |NH - linear| Q/Q_max {np.round(dq, 5)}, delta/d_max "
              f"{np.round(dd, 5)}; delta ratios linear {[round(float(c['delta_ratio']), 4) for c in lin_cmp]}, "
              f"NH {[round(float(c['delta_ratio']), 4) for c in nh_cmp]}")
        assert max(dq) < sigma / G and max(dd) < sigma / G
        for cl, cn in zip(lin_cmp, nh_cmp):
            assert abs(cn["delta_ratio"] - 1) <= abs(cl["delta_ratio"] - 1) + sigma / G
            assert cn["c_min"] <= cn["c"] <= cn["c_max"]
        diffs.append(dq[0])  # first step: partial slip, stick zone large
    assert 1.6 < diffs[1] / diffs[0] < 2.4, diffs
