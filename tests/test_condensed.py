"""The condensed Newton system (multipliers eliminated node by node) against the full block system.

The full system is solved by PARDISO (explicitly: these tests fail when pypardiso is
missing instead of comparing another solver), the condensed one by PARDISO too, and the
expanded increment must equal the full one in every block.  The states are built to
exercise every nodal branch: open, active, stick, slip (forced by large tangential
multipliers), decaying tractions, Coulomb-Orowan (slip rows that depend on lambda_N),
hanging nodes on the contact surface at p = 1 and 2, the symmetry plane.  Then a whole
shear run: the condensed solver with the kept factorisation gives the direct solver's
history to the Newton tolerance.
"""

from pathlib import Path

import numpy as np
import pypardiso
import pytest
import scipy.sparse as sp

from mfemcontact.solvers import newton
from mfemcontact.physics.friction import STATE_SLIP, STATE_STICK
from mfemcontact.problems.contact_problem import Step
from mfemcontact.runner import build_contact_problem, linear_solver, newton_options, run_contact

from conftest import assert_same_history, coarse_demo_scene

ROOT = Path(__file__).resolve().parents[1]


def _scene(tmp_path, **over):
    return coarse_demo_scene(tmp_path, "condensed", 0.5e-3, 1, **over)


def _loaded_problem(scene):
    """A problem after the normal load, committed; its state has contact."""
    prob = build_contact_problem(scene)
    solve = linear_solver(scene, prob)
    x = prob.initial_guess()
    for s in (0.5, 1.0):
        prob.set_step(Step(P=s * scene.loading.normal_load, dt=0.0, frictional=False))
        res = newton.solve(prob, x, solve, newton_options(scene))
        assert res.converged
        x = res.x
        prob.commit(x, 0.0)
    return prob, x


def _steps_agree(prob, x):
    prob_cond = prob.condensed
    prob.condensed = None
    r, J = prob.linearise(x)
    dx_full = pypardiso.spsolve(sp.csr_matrix(J), -r)
    desc = prob.describe(x)
    prob.condensed = prob_cond
    r2, Jc = prob.linearise(x)
    np.testing.assert_array_equal(r, r2)
    dx = Jc.expand(pypardiso.spsolve(Jc.matrix, Jc.rhs(r2)), r2)
    o = prob.block_offsets
    for k in range(4):
        a, b = dx_full[o[k]:o[k + 1]], dx[o[k]:o[k + 1]]
        if a.size:
            scale = np.abs(a).max()
            if k in (1, 2):  # multipliers: against the traction scale of the state and step
                scale = max(np.abs(dx_full[o[1]:o[3]]).max(), np.abs(x[o[1]:o[3]]).max())
            if k == 3:  # w: against the displacement scale
                scale = np.abs(dx_full[:o[1]]).max()
            assert np.abs(a - b).max() <= 1e-8 * scale, (prob.block_names[k], np.abs(a - b).max(), scale)
    return desc


@pytest.mark.parametrize("friction,order", [("none", 1), ("tresca", 1), ("coulomb-orowan", 1), ("tresca", 2)])
def test_condensed_step_equals_the_full_step(tmp_path, friction, order):
    over = {"effects.friction": friction, "discretisation.order": order}
    if friction == "coulomb-orowan":
        over["effects.friction_coefficient"] = 1.0
    if order == 2:
        over.update({"discretisation.locking": "none", "discretisation.element_size": 6e-3,
                     "discretisation.rim_element_size": 1.0e-3})
    scene = _scene(tmp_path, **over)
    prob, x = _loaded_problem(scene)
    assert prob.body.P is not None, "the mesh has hanging nodes"
    prob.use_condensed(True)
    # normal loading state (open and active nodes; decaying tangential branch)
    prob.set_step(Step(P=1.1 * scene.loading.normal_load, dt=0.0, frictional=False))
    _steps_agree(prob, x * 1.001)
    if friction == "none":
        return
    # shear: stick where |lambda_T| is small, slip where it is forced beyond the limit
    prob.set_step(Step(P=scene.loading.normal_load, dt=0.05, plate=(2e-5, 0.0)))
    rng = np.random.default_rng(3)
    o = prob.block_offsets
    xs = x.copy()
    lamT = rng.uniform(-1, 1, (prob.n_c, 2)) * scene.effects.shear_strength
    lamT[::2] *= 3.0  # beyond the slip limit: slip
    lamT[1::2] *= 1e-3  # well inside it: stick
    xs[o[2]:o[3]] = lamT.ravel()
    xs[o[1]:o[2]] *= 1.0 + 0.1 * rng.uniform(size=prob.n_c)
    _steps_agree(prob, xs)
    c = prob._last
    state = c["tstate"][c["active"]]
    assert (state == STATE_SLIP).sum() > 3 and (state == STATE_STICK).sum() > 3


def test_condensed_run_has_the_direct_history(tmp_path):
    """Same scene, direct (full block LU) and condensed (kept LU + FGMRES): the same steps and
    the same history to the Newton tolerance (rtol 1e-9 on the residual -> 1e-7 on the columns)."""
    out = {}
    for kind in ("direct", "condensed"):  # exact linear solves (no inexact Newton): the same iterations
        scene = _scene(tmp_path, **{"solver.linear_solver": kind, "solver.newton_forcing": 0.0})
        res = run_contact(scene, tmp_path / kind, progress=False)
        assert res.status == "ok", res.status
        out[kind] = res
    ha, hb = out["direct"].history, out["condensed"].history
    assert [r["newton_its"] for r in ha] == [r["newton_its"] for r in hb]
    assert_same_history(tmp_path / "direct" / "history.csv", tmp_path / "condensed" / "history.csv", rtol=1e-7)


def test_inexact_newton_has_the_same_history_with_fewer_krylov_iterations(tmp_path):
    """solver.newton_forcing = 0.01: each linear solve only to min(0.01, |r_k|/|r_ref|). The
    history is the exact-solve history to the Newton tolerance, Newton still converges
    quadratically at the end of every step, and FGMRES needs fewer iterations in all."""
    from mfemcontact.solvers import newton

    runs = {}
    for forcing in (0.0, 0.01):
        scene = _scene(tmp_path, **{"solver.linear_solver": "condensed", "solver.newton_forcing": forcing})
        counted = {"its": 0, "rtols": []}
        real = newton.solve

        def spy(system, x0, linear_solve, options=newton.NewtonOptions(), verbose=False):
            inner = linear_solve

            def wrapped(K, r):
                x = inner(K, r)
                st = inner.solver.stats
                counted["its"] += st.iterations
                counted["rtols"].append(st.extra["rtol"])
                return x

            if hasattr(inner, "set_forcing"):
                wrapped.set_forcing = inner.set_forcing
            res = real(system, x0, wrapped, options, verbose)
            r = res.residual_norms
            if res.converged and len(r) >= 4 and r[-2] < 1e-4 * r[0]:  # the last iterations: quadratic
                assert r[-1] <= 1e3 * r[-2] ** 2 / r[0] + 1e-9 * r[0]
            return res

        import mfemcontact.stepper as stepper_module
        stepper_module.newton.solve = spy
        try:
            res = run_contact(scene, tmp_path / f"f{forcing}", progress=False)
        finally:
            stepper_module.newton.solve = real
        assert res.status == "ok"
        runs[forcing] = (res, counted)
    (exact, ce), (inexact, ci) = runs[0.0], runs[0.01]
    assert max(ce["rtols"]) == pytest.approx(1e-10) and max(ci["rtols"]) == pytest.approx(0.01)
    assert ci["its"] < 0.8 * ce["its"]
    assert len(exact.history) == len(inexact.history)
    its_e = sum(r["newton_its"] for r in exact.history)
    its_i = sum(r["newton_its"] for r in inexact.history)
    assert its_i <= 1.25 * its_e  # at most one more Newton iteration in a few steps
    assert_same_history(tmp_path / "f0.0" / "history.csv", tmp_path / "f0.01" / "history.csv", rtol=1e-7,
                        ignore=("newton_its",))
    print(f"FGMRES iterations {ce['its']} -> {ci['its']}, Newton iterations {its_e} -> {its_i}")


def test_condensed_frictionless_scene_builds_no_tangential_rows(tmp_path):
    scene = _scene(tmp_path, **{"effects.friction": "none", "solver.linear_solver": "condensed"})
    prob = build_contact_problem(scene)
    linear_solver(scene, prob)
    assert prob.condensed is not None and not prob.has_T
    assert prob.condensed.n == prob.n_u + 1


def test_static_problem_reduced_tangent_equals_the_restricted_tangent(rng):
    """StaticProblem fills K_ff on a pattern made once; it equals P^T K P restricted to the free
    dofs, also on a hanging-node mesh."""
    import mfem.ser as mfem

    from mfemcontact.fem.body import ElasticBody, StaticProblem
    from mfemcontact.physics.materials import MaterialLaw

    mesh = mfem.Mesh.MakeCartesian3D(3, 3, 2, mfem.Element.HEXAHEDRON, 1.0, 1.0, 1.0)
    mesh.EnsureNCMesh()
    mesh.GeneralRefinement(mfem.intArray([0, 4]), 1, 0)
    body = ElasticBody(mesh, 2, MaterialLaw.neo_hookean(1.0, 20.0))
    assert body.P is not None
    fixed = body.essential_true_dofs([1])
    prob = StaticProblem(body, fixed, np.zeros(body.n_true))
    x = 0.01 * rng.standard_normal(prob.free.size)
    r, K = prob.linearise(x)
    _, r_ref, K_ref = body.internal(prob.full(x))
    K_ref = K_ref[prob.free][:, prob.free]
    np.testing.assert_allclose(r, r_ref[prob.free], rtol=0, atol=1e-12 * np.abs(r_ref).max())
    assert abs(K - K_ref).max() <= 1e-12 * abs(K_ref).max()


def test_kept_factorisation_is_reused_and_refreshed(rng):
    """ReusedFactorSolver on slowly changing matrices of one pattern: one factorisation serves
    several solves, every answer meets the tolerance on the true residual; a large change
    needs more FGMRES iterations and triggers a refresh."""
    from mfemcontact.solvers.direct import ReusedFactorSolver

    n = 400
    base = sp.random(n, n, density=0.02, random_state=1, format="csr") + 20.0 * sp.identity(n, format="csr")
    base = (base + base.T).tocsr()
    base.sort_indices()
    S = ReusedFactorSolver(refresh_iterations=4, max_iterations=30)
    for k in range(5):
        A = base.copy()
        A.data = A.data * (1.0 + 1e-3 * k * rng.uniform(size=A.nnz))
        b = rng.standard_normal(n)
        x = S.solve(A, b)
        assert np.linalg.norm(A @ x - b) <= 1e-9 * np.linalg.norm(b)
    assert S.factorisations == 1
    A = base.copy()
    A.data = A.data * (1.0 + 0.9 * rng.uniform(size=A.nnz))  # a large change
    x = S.solve(A, rng.standard_normal(n))
    assert S.stats.iterations > 4 or S.factorisations == 2
    S.solve(A, rng.standard_normal(n))
    # a refresh for this solve: the try converged above 4 iterations, or it failed at
    # try_iterations (refactorised at once, and the backoff factorises this solve too)
    assert S.factorisations == 2 + S.failed_tries
    # a loose solve (inexact Newton) is judged by the iterations its rate needs for rtol:
    # 2 iterations to 1e-2 at a rate that needs 10 to 1e-10 call for a refresh
    A2 = A.copy()
    A2.data = A2.data * (1.0 + 0.9 * rng.uniform(size=A2.nnz))
    S.set_forcing(1e-2)
    S.solve(A2, rng.standard_normal(n))
    assert S.stats.extra["rtol"] == 1e-2 and S.stats.residual <= 1e-2
    assert np.linalg.norm(A2 @ S.solve(A2, b) - b) <= 1e-9 * np.linalg.norm(b)  # forcing was once
    assert S.factorisations == 3 + S.failed_tries


def test_after_a_failed_try_on_kept_factors_the_next_solves_factorise_first(rng):
    """Matrices that change too much between solves for the kept factors (the shear's stick/slip
    changes): without the backoff every solve pays a failed FGMRES try before it refactorises;
    with it the tries after a failure are skipped for 1, 2, 4, ... solves, and a try that
    converges again ends the backoff.  Every answer meets the tolerance either way."""
    from mfemcontact.solvers.direct import ReusedFactorSolver

    n = 300
    base = sp.random(n, n, density=0.03, random_state=2, format="csr")
    base = (base + base.T).tocsr() + 3.0 * sp.identity(n, format="csr")
    base.sort_indices()
    mats = []
    for k in range(12):
        A = base.copy()
        A.data = A.data * (1.0 + 2.0 * rng.uniform(size=A.nnz))
        mats.append(A)
    rhs = [rng.standard_normal(n) for _ in mats]
    counts = {}
    for backoff in (False, True):
        S = ReusedFactorSolver(refresh_iterations=2, max_iterations=4, backoff=backoff)
        for A, b in zip(mats, rhs):
            x = S.solve(A, b)
            assert np.linalg.norm(A @ x - b) <= 1e-9 * np.linalg.norm(b)
        counts[backoff] = (S.failed_tries, S.factorisations)
    assert counts[False] == (11, 12)  # every solve after the first: a failed try, then a factorisation
    assert counts[True] == (4, 12)  # tries at solves 2, 4, 7 and 12 only; the same factorisations
    # a try that converges ends the backoff: the same matrix again is solved on the kept factors
    S = ReusedFactorSolver(refresh_iterations=2, max_iterations=4)
    S.solve(mats[0], rhs[0])
    S.solve(mats[1], rhs[1])  # fails, refactorises; the next solve factorises first
    S.solve(mats[1], rhs[2])
    assert S.factorisations == 3 and S.failed_tries == 1
    S.solve(mats[1], rhs[3])  # same matrix as the factors: converges on them
    S.solve(mats[1], rhs[4])
    assert S.factorisations == 3 and S.failed_tries == 1


def test_fresh_factors_on_a_kept_analysis_that_fail_are_followed_by_a_new_analysis(rng, monkeypatch):
    """The kept analysis (PARDISO's ordering, scaling and matching, made from the values of the
    first matrix of the pattern) can spoil the factors of much later values.  When fresh factors
    on it do not converge in double precision, the solver analyses again from the current
    values before it fails; a new analysis that does not converge fails the solve."""
    from mfemcontact.errors import LinearSolverError
    from mfemcontact.solvers import direct

    n = 200
    A = (sp.random(n, n, density=0.03, random_state=3, format="csr") + 10.0 * sp.identity(n, format="csr")).tocsr()
    A.sort_indices()
    b = rng.standard_normal(n)
    S = direct.ReusedFactorSolver(precision="double", refresh_iterations=4)
    S.solve(A, b)
    first = S._factor
    real = direct.ReusedFactorSolver._fgmres

    def fails_on_the_first_analysis(self, A_, b_, maxiter, rtol):  # stands in for spoilt factors
        x, its, conv = real(self, A_, b_, maxiter, rtol)
        return (np.zeros_like(x), maxiter, False) if self._factor is first else (x, its, conv)

    monkeypatch.setattr(direct.ReusedFactorSolver, "_fgmres", fails_on_the_first_analysis)
    S._refresh = True  # a fresh factorisation on the kept analysis first
    x = S.solve(A, b)
    assert np.linalg.norm(A @ x - b) <= 1e-9 * np.linalg.norm(b)
    assert S.reanalyses == 1 and S._factor is not first and S.stats.extra["reanalyses"] == 1
    # a new analysis that does not converge either: the solve fails (no loop)
    monkeypatch.setattr(direct.ReusedFactorSolver, "_fgmres",
                        lambda self, A_, b_, maxiter, rtol: (np.zeros(n), maxiter, False))
    S._refresh = True
    with pytest.raises(LinearSolverError):
        S.solve(A, b)
    assert S.reanalyses == 2
