#!/usr/bin/env python
"""Benchmark of the Newton-step linear solvers (mfemcontact.solvers.linalg).

Systems: MFEM ElasticityIntegrator stiffness on a hexahedral box (2 x 2 x 1, nx x nx x nx/2
elements, order p), bottom clamped and moved by the scalar unknown w, with contact rows on
the top face (active / separated normal rows, stick / slip friction rows, force-balance row
of w): see ``bench/model_systems.py``.

Every solver runs in a forked child of the process that assembled the system, so that its
peak memory (resident set sampled every 10 ms, minus the resident set at the fork) is its
own; times are also given as ratios to the direct solver (PARDISO) measured in the same run
on the same system, because the machine is shared and absolute timings are noisy.

Columns: total = set-up (analysis/factorisation or AMG/Schur) + solve; ``newton`` is a
second solve on the same pattern with perturbed values (the next Newton iteration), which
reuses the PARDISO analysis, or the previous preconditioner for krylov (``reuse_preconditioner``).

    python bench/linear_solvers.py --quick          # 30k DOFs, about a minute
    python bench/linear_solvers.py                  # 30k, 100k, 400k (long: ~30 min)
    python bench/linear_solvers.py --sizes 100k --orders 2 --nu 0.499 --solvers direct krylov
"""

from __future__ import annotations

import argparse
import csv
import multiprocessing as mp
import os
import sys
import threading
import time
import traceback
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mfemcontact.solvers import linalg as L  # noqa: E402

import model_systems as MS  # noqa: E402  (bench/model_systems.py)

SOLVERS = {
    "direct": ("direct", {}),
    "direct-1t": ("direct", {"threads": 1}),  # PARDISO on one MKL thread
    "scipy": ("scipy", {}),
    "krylov": ("krylov", {"rtol": 1e-8, "maxiter": 600, "raise_on_failure": False}),
    "krylov-chol": ("krylov", {"rtol": 1e-8, "maxiter": 600, "raise_on_failure": False,
                               "u_solver": "cholesky"}),
}
SCIPY_MAX_DOFS = 120_000

FIELDS = ["order", "nu", "target", "ndof", "n_u", "n_contact", "nnz", "solver", "status",
          "setup_s", "solve_s", "total_s", "ratio_total", "iterations", "residual",
          "newton_s", "newton_ratio", "newton_iterations", "newton_reuse", "peak_rss_mb",
          "solver_mem_mb", "assembly_s"]


def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


class _PeakSampler(threading.Thread):
    def __init__(self, dt=0.01):
        super().__init__(daemon=True)
        self.dt, self.peak, self._halt = dt, _rss_mb(), threading.Event()

    def run(self):
        while not self._halt.is_set():
            self.peak = max(self.peak, _rss_mb())
            time.sleep(self.dt)

    def stop(self):
        self._halt.set()
        self.join()
        self.peak = max(self.peak, _rss_mb())
        return self.peak


def _run_one(name, system, conn):
    """Child process: set up + solve, then a 'next Newton iteration' solve."""
    try:
        kind, opts = SOLVERS[name]
        opts = dict(opts)
        if kind == "krylov":
            opts["reuse_preconditioner"] = True
        base = _rss_mb()
        sampler = _PeakSampler()
        sampler.start()
        solver = L.make_linear_solver(kind, **opts)
        A, b, off, nn = system.A, system.b, system.block_offsets, system.near_nullspace
        t0 = time.perf_counter()
        x = solver.solve(A, b, off, nn)
        total = time.perf_counter() - t0
        st = solver.stats
        out = dict(setup_s=st.setup_time, solve_s=st.solve_time, total_s=total,
                   iterations=st.iterations, residual=st.residual,
                   status="ok" if st.converged and st.residual < 1e-6 else "not converged",
                   solver_mem_mb=st.memory_mb if np.isfinite(st.memory_mb)
                   else st.extra.get("cholesky_memory_mb", float("nan")))
        if name != "scipy":  # splu has no pattern reuse: its Newton solve = total
            # next Newton iteration: same pattern, the tangent changed smoothly (S A S with
            # S = 1 + 2 % sin cos on the displacement rows/columns)
            X = system.coords
            sn = 1.0 + 0.02 * np.sin(np.pi * X[:, 0]) * np.cos(np.pi * X[:, 1])
            sdiag = np.ones(A.shape[0])
            sdiag[: off[1]] = np.repeat(sn, 3)
            import scipy.sparse as sp  # noqa: PLC0415

            S = sp.diags(sdiag)
            A2 = (S @ A @ S).tocsr()
            A2.sort_indices()
            t0 = time.perf_counter()
            solver.solve(A2, b, off, nn)
            out.update(newton_s=time.perf_counter() - t0,
                       newton_iterations=solver.stats.iterations,
                       newton_reuse=solver.stats.reuse)
            if solver.stats.residual > 1e-6:
                out["status"] += " (newton solve not converged)"
        else:
            out.update(newton_s=total, newton_iterations=1, newton_reuse="none")
        del x
        out["peak_rss_mb"] = sampler.stop() - base
        conn.send(out)
    except Exception as exc:  # report, do not hang the parent
        conn.send({"status": f"error: {type(exc).__name__}: {exc}",
                   "trace": traceback.format_exc()})
    finally:
        conn.close()


def run_solver(name, system, timeout):
    ctx = mp.get_context("fork")
    parent, child = ctx.Pipe(duplex=False)
    p = ctx.Process(target=_run_one, args=(name, system, child))
    p.start()
    child.close()
    res = None
    if parent.poll(timeout):
        try:
            res = parent.recv()
        except EOFError:
            res = None
    p.join(5 if res is not None else 0.1)
    if p.is_alive():
        p.kill()
        p.join()
        return {"status": f"timeout (> {timeout:.0f} s)"}
    if res is None:
        return {"status": f"crashed (exit code {p.exitcode})"}
    if "trace" in res:
        print(res.pop("trace"), file=sys.stderr)
    return res


def parse_size(s: str) -> int:
    s = s.lower().strip()
    if s.endswith("k"):
        return int(float(s[:-1]) * 1000)
    return int(s)


def fmt(v, spec):
    try:
        if v is None or (isinstance(v, float) and not np.isfinite(v)):
            return "-"
        return format(v, spec)
    except (TypeError, ValueError):
        return str(v)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true",
                    help="30k DOFs, p = 1, nu = 0.49 only (about a minute)")
    ap.add_argument("--append", action="store_true", help="append to the CSV")
    ap.add_argument("--sizes", nargs="+", default=None, help="target DOFs, e.g. 30k 100k 400k")
    ap.add_argument("--orders", nargs="+", type=int, default=None)
    ap.add_argument("--nu", nargs="+", type=float, default=None)
    ap.add_argument("--solvers", nargs="+", choices=list(SOLVERS),
                    default=["direct", "scipy", "krylov", "krylov-chol"])
    ap.add_argument("--no-friction", action="store_true")
    ap.add_argument("--timeout", type=float, default=900.0, help="per solver run, seconds")
    ap.add_argument("--csv", default=str(ROOT / "results" / "bench" / "linear_solvers.csv"))
    args = ap.parse_args(argv)
    sizes = args.sizes or (["30k"] if args.quick else ["30k", "100k", "400k"])
    nus = args.nu or ([0.49] if args.quick else [0.49, 0.499])
    orders = args.orders or ([1] if args.quick else [1, 2])
    solvers = list(args.solvers)
    if "direct" in solvers:  # the baseline first
        solvers.remove("direct")
        solvers.insert(0, "direct")
    Path(args.csv).parent.mkdir(parents=True, exist_ok=True)
    print(f"# cores: {os.cpu_count()}, MKL_NUM_THREADS={os.environ.get('MKL_NUM_THREADS', '-')}"
          f", OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', '-')}; times are noisy on a"
          " shared machine: compare the ratios to 'direct' (same run, same system)")
    hdr = (f"{'p':>1} {'nu':>6} {'DOFs':>8} {'solver':>12} {'setup':>7} {'solve':>7} "
           f"{'total':>7} {'ratio':>6} {'its':>4} {'newton':>7} {'n-ratio':>7} {'n-its':>5} "
           f"{'peakMB':>7} {'status'}")
    print(hdr)
    rows = []
    append = args.append and Path(args.csv).exists()
    with open(args.csv, "a" if append else "w", newline="") as fcsv:
        w = csv.DictWriter(fcsv, fieldnames=FIELDS, extrasaction="ignore")
        if not append:
            w.writeheader()
        for order in orders:
            for nu in nus:
                for size in sizes:
                    target = parse_size(size)
                    nx = MS.model_nx_for(target, order)
                    t0 = time.perf_counter()
                    model = MS.model_elasticity(nx, order=order, nu=nu)
                    system = MS.model_contact_system(model, friction=not args.no_friction)
                    t_asm = time.perf_counter() - t0
                    del model
                    base = dict(order=order, nu=nu, target=size, ndof=system.A.shape[0],
                                n_u=system.block_offsets[1],
                                n_contact=system.info["n_candidates"], nnz=system.A.nnz,
                                assembly_s=round(t_asm, 2))
                    ref = {}
                    for name in solvers:
                        if name == "scipy" and system.A.shape[0] > SCIPY_MAX_DOFS:
                            continue
                        res = run_solver(name, system, args.timeout)
                        row = dict(base, solver=name, **res)
                        if name == "direct" and res.get("status") == "ok":
                            ref = res
                        if ref and "total_s" in res:
                            row["ratio_total"] = res["total_s"] / ref["total_s"]
                            row["newton_ratio"] = res["newton_s"] / ref["newton_s"]
                        print(f"{order:>1} {nu:>6} {row['ndof']:>8} {name:>12} "
                              f"{fmt(row.get('setup_s'), '7.2f')} {fmt(row.get('solve_s'), '7.2f')} "
                              f"{fmt(row.get('total_s'), '7.2f')} {fmt(row.get('ratio_total'), '6.2f')} "
                              f"{fmt(row.get('iterations'), '4d')} {fmt(row.get('newton_s'), '7.2f')} "
                              f"{fmt(row.get('newton_ratio'), '7.2f')} "
                              f"{fmt(row.get('newton_iterations'), '5d')} "
                              f"{fmt(row.get('peak_rss_mb'), '7.0f')} {row.get('status')}",
                              flush=True)
                        for k in ("setup_s", "solve_s", "total_s", "ratio_total", "newton_s",
                                  "newton_ratio", "peak_rss_mb", "solver_mem_mb"):
                            if isinstance(row.get(k), float):
                                row[k] = round(row[k], 3)
                        if isinstance(row.get("residual"), float):
                            row["residual"] = f"{row['residual']:.2e}"
                        w.writerow(row)
                        fcsv.flush()
                        rows.append(row)
                    del system
    print(f"# wrote {args.csv}")
    return rows


if __name__ == "__main__":
    main()
