#!/usr/bin/env python
"""How to keep the factorisation of the condensed Newton matrix: precision and refresh rule.

Records the condensed Newton matrices and right-hand sides of the P = 2.12 N
neo-Hookean shear problem (normal load in 4 steps, 2 shear steps, rim element
a_H / f) once, then solves the same sequence with

- a fresh factorisation for every matrix (PARDISO LU, double and single precision:
  analysis + factorisation, refactorisation and solve times, factor memory);
- the kept factorisation (:class:`mfemcontact.solvers.direct.ReusedFactorSolver`) with
  refresh thresholds 5, 10, 20, 30 FGMRES iterations (at most 2.5 x the threshold),
  single and double precision: total time, factorisations, FGMRES iterations.

Writes results/bench/factor_reuse.csv.  All runs are in one process, one after the
other, so the times compare (the baseline is ``fresh`` in double precision).

``--shear``: the systems of the middle of the shear instead, where the stick/slip states
change the matrix at every Newton iteration: the 0.27 N neo-Hookean case on a resolution-study
mesh (``--mesh``, default p1x2: 26 um at the rim, 53.6k unknowns) loaded normally, sheared
``--warm`` steps of 0.15 s unrecorded, then ``--steps`` recorded; solved with the kept
factorisation (single precision, threshold 20) with and without the backoff after a failed
try (``ReusedFactorSolver(backoff=...)``) and the try's cap (``try_iterations``), baseline
the rule before both (no backoff, tries to 50 iterations).  Writes
results/bench/factor_reuse_shear.csv.

    python bench/factor_reuse.py              # a_H/16 (41k unknowns), about 5 min
    python bench/factor_reuse.py --factor 24  # 115k unknowns
    python bench/factor_reuse.py --shear      # mid-shear, 26 um, about 10 min
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _record(scene, plan) -> list:
    """Solve the steps of ``plan`` ((Step, keep) pairs) with the scene's linear solver; the
    condensed Newton systems (matrix, rhs) of the steps marked keep."""
    from mfemcontact.runner import build_contact_problem, linear_solver, newton_options
    from mfemcontact.solvers import newton

    prob = build_contact_problem(scene)
    solve = linear_solver(scene, prob)
    seq, on = [], [False]

    def rec(K, r):
        if on[0]:
            seq.append((K.matrix.copy(), K.rhs(r)))
        return solve(K, r)

    x = prob.initial_guess()
    for st, keep in plan:
        on[0] = keep
        prob.set_step(st)
        res = newton.solve(prob, x, rec, newton_options(scene))
        if not res.converged:
            raise RuntimeError(res.reason)
        x = res.x
        prob.commit(x, st.dt)
    return seq


def record(factor: int, order: int = 1):
    """All systems of the 2.12 N normal loading (4 steps) and two shear steps of 0.2 s, rim a_H / factor."""
    from mfemcontact.io.scene import load_scene
    from mfemcontact.problems.contact_problem import Step

    scene = load_scene(ROOT / "scenes" / "sphere_shear_P2.12_neohookean.toml")
    scene = scene.replace(discretisation__rim_element_size=scene.hertz_radius / factor,
                          discretisation__order=order, solver__linear_solver="condensed")
    P, V = scene.loading.normal_load, scene.loading.shear_velocity
    plan = [(Step(P=s * P, dt=0.0, frictional=False), True) for s in (0.25, 0.5, 0.75, 1.0)]
    plan += [(Step(P=P, dt=0.2, plate=(V * 0.2 * (k + 1), 0.0)), True) for k in range(2)]
    return _record(scene, plan)


def record_shear(mesh: str = "p1x2", warm: int = 12, steps: int = 4, dt: float = 0.15):
    """The condensed Newton systems (matrix, rhs) of ``steps`` shear steps of ``dt`` after
    ``warm`` unrecorded ones, 0.27 N neo-Hookean on the resolution-study mesh ``mesh``."""
    sys.path.insert(0, str(ROOT / "drivers"))
    from sphere_study import study_scene

    from mfemcontact.problems.contact_problem import Step

    scene = study_scene(0.27, "neo-hookean", mesh=mesh)
    P, V = scene.loading.normal_load, scene.loading.shear_velocity
    plan = [(Step(P=s * P, dt=0.0, frictional=False), False) for s in (0.2, 0.4, 0.6, 0.8, 1.0)]
    plan += [(Step(P=P, dt=dt, plate=(V * dt * (k + 1), 0.0)), k >= warm) for k in range(warm + steps)]
    return _record(scene, plan)


def shear_main(args) -> int:
    from mfemcontact.io.output import write_table
    from mfemcontact.solvers.direct import ReusedFactorSolver

    cache = Path(args.cache) if args.cache else None
    if cache is not None and cache.exists():  # the same recording again (bench development)
        z = np.load(cache)
        import scipy.sparse as sp

        n = int(z["n"])
        seq = [(sp.csr_matrix((d, z["indices"], z["indptr"]), shape=(n, n)), b) for d, b in zip(z["data"], z["rhs"])]
    else:
        seq = record_shear(args.mesh, args.warm, args.steps)
        if cache is not None:
            np.savez(cache, n=seq[0][0].shape[0], indptr=seq[0][0].indptr, indices=seq[0][0].indices,
                     data=np.array([A.data for A, _ in seq]), rhs=np.array([b for _, b in seq]))
    A0 = seq[0][0]
    print(f"{args.mesh}, shear steps {args.warm + 1}-{args.warm + args.steps} of 0.15 s: {A0.shape[0]} unknowns, "
          f"{A0.nnz} nonzeros, {len(seq)} Newton systems", flush=True)
    rows, base = [], None
    old = dict(backoff=False, try_iterations=50)  # the rule before the backoff: every try to 50 its
    variants = [("kept, no backoff, tries to 50 its", old), ("kept+backoff, tries to 50 its", dict(try_iterations=50)),
                ("kept+backoff, tries to 25 its (default)", {}), ("factorise every solve", old),
                ("kept, no backoff, tries to 50 its", old)]  # the baseline again at the end: the machine's drift
    for name, opts in variants:
        S = ReusedFactorSolver(precision="single", refresh_iterations=20, **opts)
        t = time.perf_counter()
        its, t_fac = [], 0.0
        for A, b in seq:
            S._refresh = S._refresh or name == "factorise every solve"
            S.solve(A, b)
            its.append(S.stats.iterations)
            t_fac += S.stats.setup_time
        total = time.perf_counter() - t
        base = base or total
        row = dict(strategy=name, unknowns=A0.shape[0], systems=len(seq),
                   total_s=total, ratio=total / base, factorisations=S.factorisations, factor_s=t_fac,
                   failed_tries=S.failed_tries, fgmres_its=sum(its), per_system=" ".join(map(str, its)))
        S.release()
        rows.append(row)
        print(f"{row['strategy']}: {total:.1f} s ({total / base:.2f} x kept), {S.factorisations} factorisations "
              f"({t_fac:.1f} s), {S.failed_tries} failed tries, {sum(its)} FGMRES iterations", flush=True)
    print(f"wrote {write_table(Path(args.out_shear), rows, list(rows[0]))}")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--factor", type=int, default=16)
    ap.add_argument("--out", default=str(ROOT / "results" / "bench" / "factor_reuse.csv"))
    ap.add_argument("--shear", action="store_true", help="mid-shear systems, kept factors with/without backoff")
    ap.add_argument("--mesh", default="p1x2", help="--shear: resolution-study mesh setting (default p1x2)")
    ap.add_argument("--warm", type=int, default=12, help="--shear: unrecorded shear steps (default 12)")
    ap.add_argument("--steps", type=int, default=4, help="--shear: recorded shear steps (default 4)")
    ap.add_argument("--cache", help="--shear: keep the recorded systems in this .npz and read them from it")
    ap.add_argument("--out-shear", default=str(ROOT / "results" / "bench" / "factor_reuse_shear.csv"))
    args = ap.parse_args(argv)
    if args.shear:
        return shear_main(args)
    from mfemcontact.solvers.direct import PardisoFactor, ReusedFactorSolver
    from mfemcontact.io.output import write_table

    seq = record(args.factor)
    A0 = seq[0][0]
    print(f"a_H/{args.factor}: {A0.shape[0]} unknowns, {A0.nnz} nonzeros, {len(seq)} Newton systems", flush=True)
    rows = []
    base = None
    for prec in ("double", "single"):
        F = PardisoFactor(A0.indptr, A0.indices, A0.shape[0], prec)
        t = time.perf_counter()
        F.factorise(A0.data)
        t_first = time.perf_counter() - t
        t = time.perf_counter()
        res = []
        for A, b in seq:
            F.factorise(A.data)
            x = F.solve(b)
            res.append(np.linalg.norm(A @ x - b) / np.linalg.norm(b))
        total = time.perf_counter() - t
        t = time.perf_counter()
        for _ in range(5):
            F.solve(seq[-1][1])
        t_solve = (time.perf_counter() - t) / 5
        row = dict(strategy="fresh", precision=prec, refresh_iterations=0, total_s=total + t_first,
                   factorisations=len(seq) + 1, fgmres_its=0, first_factor_s=t_first,
                   factor_s=(total - len(seq) * t_solve) / len(seq), solve_ms=1e3 * t_solve,
                   factor_MB=F.memory_mb, max_residual=max(res))
        F.release()
        base = base or row["total_s"]
        rows.append(row)
        print(row, flush=True)
    runs = [(prec, thr, True) for prec in ("single", "double") for thr in (5, 10, 20, 30)]
    runs.insert(3, ("single", 20, False))  # the rule before the backoff beside the default
    for prec, thr, backoff in runs:
        opts = {} if backoff else dict(backoff=False, try_iterations=int(2.5 * thr))
        S = ReusedFactorSolver(precision=prec, refresh_iterations=thr, max_iterations=int(2.5 * thr), **opts)
        t = time.perf_counter()
        its = []
        for A, b in seq:
            S.solve(A, b)
            its.append(S.stats.iterations)
        row = dict(strategy="kept" if backoff else "kept, no backoff, tries to 2.5 x threshold",
                   precision=S.precision, refresh_iterations=thr,
                   total_s=time.perf_counter() - t, factorisations=S.factorisations, fgmres_its=sum(its),
                   factor_MB=S.stats.memory_mb, per_system=" ".join(map(str, its)))
        S.release()
        rows.append(row)
        print(f"{row['strategy']} {prec} refresh {thr}: {row['total_s']:.1f} s ({row['total_s'] / base:.2f} x fresh double), "
              f"{row['factorisations']} factorisations, {row['fgmres_its']} FGMRES iterations", flush=True)
    cols = list(dict.fromkeys(k for r in rows for k in r))
    print(f"wrote {write_table(Path(args.out), rows, cols)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
