"""End-to-end runs through the scene runner and the CLI: history.csv, run.json, gross sliding,
and mechanics checks of the whole coarse shear run that can fail.

The coarse demo shear run (P = 0.27 N, neo-Hookean, Tresca with decay, to gross sliding and
0.1 mm beyond) is run once per module; every converged step is recorded as an
:class:`~mfemcontact.physics.energy.ContactSnapshot` and, at a few steps (stick and slip nodes
together; the first all-slip step), the Newton tangent of that step's system is compared with
a central difference of its residual.  Checks:

- energy balance step by step: bottom work + plate work (+ the normal contact work) = change
  of the stored energy + frictional dissipation.  The bound is the time-quadrature error of
  the trapezoidal rule: for a force monotone along the step the exact work lies between the
  two one-sided rectangle rules, so |imbalance| <= 1/2 sum_k |df_k du_k| over the loaded
  dofs (bottom and contact nodes), plus the Newton tolerance.  In steady sliding that bound
  is ~1e-4 of the step's dissipation;
- second law: the end-of-step dissipation A lambda_T . g_T of every node is >= 0;
- the Newton tangent at converged states of the run = the derivative of the residual.
"""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mfemcontact.physics.energy import ContactSnapshot, run_energy, step_energy
from mfemcontact.io.output import HISTORY_COLUMNS, read_history
from mfemcontact.runner import run_contact
from mfemcontact.io.scene import load_scene

ROOT = Path(__file__).resolve().parents[1]
COARSE = {"discretisation.element_size": 4e-3, "discretisation.rim_element_size": 0.4e-3}


def snapshot(prob, ev) -> ContactSnapshot:
    """The converged state of ``prob`` (just committed, evaluation ``ev``) for the energy terms."""
    nodes = prob.surface.nodes
    return ContactSnapshot(P=prob.step.P / prob.symmetry_factor, w=float(ev["w"]),
                           plate=np.array(prob.step.plate, float),
                           u=ev["u_full"].reshape(-1, 3)[nodes].copy(), A=ev["areas"].copy(),
                           lam_N=ev["lam_N"].copy(), lam_T=ev["lam_T"].copy(),
                           stored=prob.body.hyper.energy(ev["u_full"]))


def tangent_mismatch(prob, x, rng, eps=1e-6):
    """max over blocks of |J d - (R(x + eps d) - R(x - eps d)) / (2 eps)| / |J d|, random d
    scaled per block (u, w by the largest displacement, multipliers by their largest value);
    None if x +- eps d crosses a contact or stick/slip boundary."""
    condensed, prob.condensed = prob.condensed, None  # the full block matrix (test_condensed:
    R, J = prob.linearise(x)                          # the condensed step equals its step)
    prob.condensed = condensed
    o = prob.block_offsets
    d = rng.standard_normal(x.size)
    for k in range(len(o) - 1):
        block = slice(o[k], o[k + 1])
        d[block] *= max(np.abs(x[block]).max(), 1e-30)
    sets = []
    for s in (1, -1):
        c = prob._contact(x + s * eps * d, derivatives=False)
        sets.append((c["active"].copy(), c["tstate"].copy()))
    c = prob._contact(x, derivatives=False)
    if any(not (np.array_equal(a, c["active"]) and np.array_equal(t, c["tstate"])) for a, t in sets):
        return None
    fd = (prob.residual(x + eps * d) - prob.residual(x - eps * d)) / (2 * eps)
    Jd = J @ d
    return max(np.linalg.norm(Jd[o[k]:o[k + 1]] - fd[o[k]:o[k + 1]]) /
               max(np.linalg.norm(Jd[o[k]:o[k + 1]]), 1e-300) for k in range(len(o) - 1))


@pytest.fixture(scope="module")
def coarse_shear(tmp_path_factory):
    scene = load_scene(ROOT / "scenes" / "demo_shear.toml").with_overrides(COARSE)
    out = tmp_path_factory.mktemp("coarse_shear")
    snaps, mismatch, prev = [], {}, {}
    rng = np.random.default_rng(17)

    def on_step(prob, ev, row):
        if not snaps:  # the unloaded start
            n = prob.n_c
            snaps.append(ContactSnapshot(0.0, 0.0, np.zeros(2), np.zeros((n, 3)), prob.A0.copy(),
                                         np.zeros(n), np.zeros((n, 2)), 0.0))
        snaps.append(snapshot(prob, ev))
        if row["phase"] == "shear":
            kind = "stick+slip" if row["n_stick"] and row["n_slip"] else (
                "all slip" if row["n_slip"] else None)
            if kind and kind not in mismatch:
                # the system of the step just converged: its committed history is the previous one
                committed = prob.state
                prob.state = prev["state"]
                x = prob.pack(ev["u_true"], ev["lam_N"], ev["lam_T"], ev["w"])
                for _ in range(5):
                    m = tangent_mismatch(prob, x, rng)
                    if m is not None:
                        mismatch[kind] = m
                        break
                prob.state = committed
        prev["state"] = prob.state.copy()

    res = run_contact(scene, out, progress=False, on_step=on_step)
    return scene, res, out, snaps, mismatch


def test_coarse_shear_run_reaches_gross_sliding_on_q_equals_sigma_a(coarse_shear):
    scene, res, out, _, _ = coarse_shear
    assert res.status == "ok"
    rows = read_history(out / "history.csv")
    assert len(rows) == len(res.history)
    assert list(rows[0].keys()) == HISTORY_COLUMNS
    for r in rows:  # equilibrium: contact forces balance the applied load every step
        assert r["P_contact"] == pytest.approx(r["P"], rel=1e-7)
    shear = [r for r in rows if r["phase"] == "shear"]
    assert shear[-1]["n_stick"] == 0 and shear[-1]["n_slip"] > 0
    sigma = scene.effects.shear_strength
    assert shear[-1]["Q"] == pytest.approx(sigma * shear[-1]["A"], rel=0.01)
    assert shear[0]["n_slip"] < shear[0]["n_contact"]  # starts mostly stuck
    info = json.loads((out / "run.json").read_text())
    assert info["status"] == "ok" and info["n_unknowns"] == res.info["n_unknowns"]
    assert info["blocks"]["lambda_T"] == 2 * info["blocks"]["lambda_N"]


def test_history_rows_carry_the_linear_solvers_share_of_each_step(coarse_shear):
    """linear_s, factor_s, factorisations, krylov_its per row: the first row factorises, no
    row spends more in factorisations than in its linear solves, the linear solves take
    less than the row's wall time, and over the run the factors are kept (fewer
    factorisations than Newton iterations: the kept-factor solver of the condensed system)."""
    _, res, out, _, _ = coarse_shear
    rows = read_history(out / "history.csv")
    assert rows[0]["factorisations"] >= 1
    wall = [rows[0]["wall_time"]] + [b["wall_time"] - a["wall_time"] for a, b in zip(rows, rows[1:])]
    for r, w in zip(rows, wall):
        assert 0.0 < r["factor_s"] <= r["linear_s"] < w or (r["factorisations"] == 0 and r["factor_s"] == 0.0)
        assert r["krylov_its"] >= r["newton_its"] - 1  # >= 1 FGMRES iteration per solve after the first
    assert sum(r["factorisations"] for r in rows) < sum(r["newton_its"] for r in rows)


def test_energy_balance_of_the_shear_run(coarse_shear):
    """Bottom + plate work = stored energy + dissipation, step by step and over the run."""
    _, res, _, snaps, _ = coarse_shear
    assert res.status == "ok" and len(snaps) == len(res.history) + 1
    total_in, total_bound = 0.0, 0.0
    for a, b in zip(snaps[:-1], snaps[1:]):
        e = step_energy(a, b)
        fa, fb = a.forces(), b.forces()
        quadrature = 0.5 * (abs((b.P - a.P) * (b.w - a.w)) + np.sum(np.abs((fb - fa) * (b.u - a.u))))
        work = abs(e["bottom_work"]) + abs(e["plate_work"]) + abs(e["normal_work"])
        assert abs(e["imbalance"]) <= quadrature + 1e-9 * work, (b.plate, e, quadrature)
        # second law: the return map's dissipation A lambda_T . g_T is >= 0 at every node
        slip = (b.plate - a.plate)[None, :] - (b.u - a.u)[:, :2]
        node = np.sum(fb[:, :2] * slip, axis=1)
        assert node.min() >= -1e-9 * work, (node.min(), work)  # stick: g_T at round-off
        total_in += e["bottom_work"] + e["plate_work"]
        total_bound += quadrature
    tot = run_energy(snaps)
    print(f"\nwork in {total_in:.4e} J: stored {tot['stored']:.4e}, dissipated {tot['dissipation']:.4e}, "
          f"normal {tot['normal_work']:.2e}, imbalance {tot['imbalance']:.2e} "
          f"({tot['imbalance'] / total_in:.1e} of the work; quadrature bound {total_bound:.2e})")
    assert tot["dissipation"] > 0.2 * total_in  # the run slides: a large share is dissipated
    assert abs(tot["imbalance"]) <= total_bound


def test_newton_tangent_at_converged_states_of_the_run(coarse_shear):
    """The Jacobian of the converged steps (stick + slip; all slip) = central difference of the
    residual, each block to 1e-7: the difference's own error is the truncation eps^2 ~ 1e-12
    plus round-off ~ 1e-16 / eps = 1e-10 (eps = 1e-6 of each block; measured 2.3e-10).
    Without the tributary-area derivative the mismatch is 8e-5 to 1.2e-4."""
    _, _, _, _, mismatch = coarse_shear
    print("\ntangent mismatch", mismatch)
    assert set(mismatch) == {"stick+slip", "all slip"}
    assert max(mismatch.values()) < 1e-7, mismatch


def test_cli_run_normal_load_only(tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "mfemcontact", "run", str(ROOT / "scenes" / "hertz_frictionless.toml"),
           "--out", str(out), "--set", "discretisation.element_size=4e-3",
           "--set", "discretisation.rim_element_size=0.3e-3"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr
    assert "normal_load" in proc.stdout  # options in effect are printed
    rows = read_history(out / "history.csv")
    assert rows[-1]["P"] == pytest.approx(0.0724)
    assert all(r["Q"] == 0 for r in rows)  # frictionless: no tangential force


@pytest.fixture(scope="module")
def frictionless_indentation(tmp_path_factory):
    """The cap pressed frictionlessly at 0.27 N (neo-Hookean, coarse): the converged state."""
    scene = load_scene(ROOT / "scenes" / "hertz_frictionless.toml").with_overrides(
        {**COARSE, "material.model": "neo-hookean", "loading.normal_load": 0.27})
    state = {}

    def on_step(prob, ev, row):
        state.update(prob=prob, ev=ev)

    res = run_contact(scene, tmp_path_factory.mktemp("frictionless"), progress=False, on_step=on_step)
    assert res.status == "ok"
    prob, ev = state["prob"], state["ev"]
    return prob, prob.pack(ev["u_true"], ev["lam_N"], ev["lam_T"], ev["w"]), ev


def test_frictionless_contact_minimises_the_potential_energy(frictionless_indentation, rng):
    """Pi(u, w) = Psi(u) - P w (force control, half model) over the displacements with
    g_N >= 0 at every candidate node.  Random smooth perturbations made admissible (a node in
    contact may only leave the plate; an open one may move up to its gap) never lower Pi; the
    bound is the Newton tolerance, eps |R_u . d| (the residual left at convergence).  Control:
    the same perturbations pushed into the plate do lower Pi (the state is a constrained
    minimum, not a free one)."""
    prob, x, ev = frictionless_indentation
    body, s = prob.body, prob.surface
    n_u = prob.n_u
    P = prob.step.P / prob.symmetry_factor

    def potential(xx):
        u = prob.displacement(xx)
        return body.hyper.energy(body.prolong(u)) - P * float(xx[prob.block_offsets[3]])

    R = prob.residual(x)
    Ru = np.concatenate([R[:n_u], R[-1:]])
    # the displacement unknown of each contact node's u_z (one entry in its row of M_full)
    rows = prob.M_full[s.vdofs[:, 2]]
    assert (np.diff(rows.indptr) == 1).all()
    z_col = rows.indices
    assert (z_col < n_u).all()
    g = ev["g_N"]
    active = ev["active"]
    X = body.true_coordinates().reshape(-1, 3)
    size = float(np.ptp(X[:, 0]))
    Pi0 = potential(x)
    lowered_when_pushed, smallest = 0, np.inf
    for trial in range(12):
        k = rng.standard_normal((3, 3))
        field = np.cos(X @ k.T / size + rng.uniform(0, 2 * np.pi, 3)).ravel()  # smooth, all dofs
        d = np.zeros_like(x)
        d[:n_u] = field[prob.free]
        d[prob.block_offsets[3]] = rng.standard_normal() * 0.1
        d[:n_u] *= 1e-6  # m
        d[prob.block_offsets[3]] *= 1e-6
        for eps in (1e-1, 1e-2, 1e-3):
            dd = d.copy()
            dz = dd[z_col]
            # admissible: active nodes may only move down (away from the plate), open ones up to g
            dd[z_col] = np.where(active, -np.abs(dz), np.minimum(dz, g / eps))
            xx = x + eps * dd
            assert (prob.plane.gap((body.X + body.prolong(prob.displacement(xx)).reshape(-1, 3))[s.nodes, 2])
                    >= -1e-15).all()
            tol = eps * abs(Ru @ np.concatenate([dd[:n_u], dd[-1:]])) + 1e-12 * abs(Pi0)
            assert potential(xx) - Pi0 >= -tol, (trial, eps, potential(xx) - Pi0, tol)
            smallest = min(smallest, (potential(xx) - Pi0) / tol)
            pushed = x.copy()
            pushed[:n_u] += eps * d[:n_u]
            pushed[z_col] = x[z_col] + eps * np.where(active, np.abs(dz), 0.0)
            lowered_when_pushed += potential(pushed) < Pi0 - tol
    print(f"\nadmissible: smallest (Pi - Pi0)/tol = {smallest:.3g}; pushed into the plate: "
          f"{lowered_when_pushed} of 36 lower Pi")
    assert lowered_when_pushed > 0


def test_a_history_of_an_older_version_gets_the_new_columns_on_resume(tmp_path):
    """A run started before columns were added (n_zone, then the linear-cost columns) and
    resumed by this version: the header is extended, the old rows keep their values with the
    new columns empty, the new rows fill them."""
    from mfemcontact.io.output import HistoryWriter

    old = HISTORY_COLUMNS[:HISTORY_COLUMNS.index("n_zone")]
    (tmp_path / "history.csv").write_text(",".join(old) + "\n" + ",".join(str(k) for k in range(len(old))) + "\n")
    w = HistoryWriter(tmp_path, append=True)
    w.write({c: 1.5 for c in HISTORY_COLUMNS})
    w.close()
    rows = read_history(tmp_path / "history.csv")
    assert list(rows[0].keys()) == HISTORY_COLUMNS and len(rows) == 2
    for c in ("n_zone", "linear_s", "krylov_its"):
        assert rows[0][c] == "" and rows[1][c] == 1.5
    assert rows[0]["d"] == 1.0
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "history.csv").write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match="cannot append"):
        HistoryWriter(tmp_path / "other", append=True)
