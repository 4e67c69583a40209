#!/usr/bin/env python
"""Time per Newton iteration of the sphere shear problem, split into its parts.

The P = 2.12 N neo-Hookean study scene is solved for its normal loading (4 steps) and
the first shear steps (``--shear-steps``, 2 of 0.2 s; a failed solve cut back into halves,
whose iterations count) on meshes whose rim element is a_H / f, of one of two families
(``--mesh``):

- ``ball`` (the scene's own mesh): hanging-node levels in the ball within 1.4 a_H of the
  summit, so the unknowns grow like f^3;
- ``layer`` (the resolution study's meshes, drivers/resolution_study.py ``Case``): the
  levels confined to a surface layer over the contact disc, graded into the depth, with
  the rim band at h, so the unknowns grow like f^2 and the factorisation's fill like a
  two-dimensional problem's.  That is the mesh the study at the published resolution runs.

Every call is timed in place (wrappers around the instance methods, no change to the code):

- assembly: the element kernel, residual and tangent (``BatchedHyperelasticity._run``);
- contact: gaps, tributary areas and their derivatives, the Alart-Curnier laws
  (``ContactProblem._contact``);
- linear solve: the scene's linear solver, with the condensed right-hand side and
  the recovery of the multipliers (``condensed``, the default, with inexact Newton;
  ``condensed-exact``: every solve to 1e-10) or PARDISO on the full block system
  (``direct``); ``factor_s_per_it`` is the part of it spent in (re)factorisations;
- bookkeeping: the rest of ``linearise``/``residual`` (the Newton matrix from the
  element values) and of Newton.

Every (size, solver, order) runs in its own child process, so its peak memory
(``peak_MB``) is its own; ``factor_MB`` is the part of it the kept PARDISO factors take
(MKL's own count, condensed path).  Prints per size the seconds per Newton iteration of each
part, the peak memory, a line ``speedup vs direct: X.XX`` (direct / condensed,
measured one after the other), and the growth exponent b of t = c n^b of each part
over the sizes (numpy.polyfit on log-log).  Writes results/bench/step.csv.

    python bench/step.py --quick                 # a_H/8, a_H/12, both solvers: about 2 min
    python bench/step.py                         # a_H/8 ... a_H/32, direct up to a_H/32
    python bench/step.py --factors 8 16 24 32 40 --direct-max 24   # the committed table
    python bench/step.py --factors 48 --solvers condensed --merge   # add a size to it
    python bench/step.py --orders 2 --factors 4 8 --merge           # p = 2
    python bench/step.py --factors 16 24 --solvers condensed condensed-exact --out /tmp/f.csv
    python bench/step.py --mesh layer --factors 37 52 74 104 147 208 --direct-max 74 --merge
                                                 # the study's meshes: 50 um ... 8.8 um at 2.12 N
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

PARTS = ("assembly", "contact", "linear_solve", "bookkeeping")


class Timers(dict):
    def wrap(self, name, fn):
        def timed(*a, **k):
            t = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                self[name] = self.get(name, 0.0) + time.perf_counter() - t
        return timed


def mesh_settings(scene, factor: int, order: int, mesh: str) -> dict:
    """The scene overrides (dotted keys) of a mesh of family ``mesh`` with rim element a_H/factor."""
    h = scene.hertz_radius / factor
    if mesh == "ball":
        return {"discretisation.rim_element_size": h, "discretisation.order": order}
    if mesh != "layer":
        raise ValueError(f"mesh must be 'ball' or 'layer', not {mesh!r}")
    sys.path.insert(0, str(ROOT / "drivers"))
    from resolution_study import Case

    over = Case(scene.loading.normal_load, order, h, scene.hertz_radius).overrides()
    return {k: v for k, v in over.items() if k.startswith("discretisation.")}


def measure(factor: int, kind: str = "condensed", order: int = 1, shear_steps: int = 2,
            forcing: float | None = None, mesh: str = "ball") -> dict:
    from mfemcontact.solvers import newton
    from mfemcontact.problems.contact_problem import Step
    from mfemcontact.runner import build_contact_problem, linear_solver, newton_options
    from mfemcontact.io.scene import load_scene
    from mfemcontact.stepper import start_approach

    label = kind
    if kind == "condensed-exact":  # the condensed path with exact linear solves (no inexact Newton)
        kind, forcing = "condensed", 0.0
    path = ROOT / "scenes" / "sphere_shear_P2.12_neohookean.toml"
    over = mesh_settings(load_scene(path), factor, order, mesh)
    scene = load_scene(path, {**over, "solver.linear_solver": kind})
    h = scene.discretisation.rim_element_size
    if forcing is not None and kind == "condensed":
        scene = scene.replace(solver__newton_forcing=forcing)
    t0 = time.perf_counter()
    prob = build_contact_problem(scene)
    setup = time.perf_counter() - t0
    T = Timers()
    prob.body.hyper._run = T.wrap("assembly", prob.body.hyper._run)  # the element kernel
    prob._contact = T.wrap("contact", prob._contact)
    t0 = time.perf_counter()
    solve_inner = linear_solver(scene, prob)  # condensed: builds its maps
    lin_its, factor_s = 0, 0.0

    def counted(K, r):
        nonlocal lin_its, factor_s
        x = solve_inner(K, r)
        lin_its += solve_inner.solver.stats.iterations
        factor_s += solve_inner.solver.stats.setup_time  # (re)factorisations, part of the solve
        return x

    solve = T.wrap("linear_solve", counted)
    if hasattr(solve_inner, "set_forcing"):  # inexact Newton sets each solve's tolerance
        solve.set_forcing = solve_inner.set_forcing
    setup += time.perf_counter() - t0

    class Timed:  # the system seen by Newton, timing linearise and residual as a whole
        linearise = staticmethod(T.wrap("linearise", prob.linearise))
        residual = staticmethod(T.wrap("residual", prob.residual))
        block_norms = staticmethod(prob.block_norms)
        describe = staticmethod(prob.describe)

        @property
        def scale(self):
            return prob.scale

    opts = newton_options(scene)
    x = prob.initial_guess()
    its = 0
    t_newton = 0.0
    P, V = scene.loading.normal_load, scene.loading.shear_velocity
    cutbacks = 0
    failures = []  # why a solve was cut back

    def advance(P0: float, t0: float, P1: float, t1: float, depth: int = 0) -> None:
        """Solve from the converged state at (load P0, time t0) to (P1, t1); a failed solve is
        cut back into two halves, as the stepper would (its iterations and time count)."""
        nonlocal x, its, t_newton, cutbacks
        st = Step(P=P1, dt=0.0, frictional=False) if t1 == 0.0 else Step(P=P1, dt=t1 - t0, plate=(V * t1, 0.0))
        prob.set_step(st)
        delta = start_approach(scene, P1) if P0 == 0.0 else None  # as the stepper starts
        x0 = x if delta is None else prob.approach_start(delta)
        t = time.perf_counter()
        res = newton.solve(Timed(), x0, solve, opts)
        t_newton += time.perf_counter() - t
        its += res.iterations
        print(f"    a_H/{factor} {label}: {'normal' if t1 == 0.0 else 'shear'} step to P = {P1:.4g} N, "
              f"t = {t1:.4g} s: {res.iterations} its in {time.perf_counter() - t:.0f} s"
              f"{'' if res.converged else ', failed'}", file=sys.stderr, flush=True)
        if res.converged:
            x = res.x
            prob.commit(x, st.dt)
            return
        if depth >= 6:
            raise RuntimeError(f"a_H/{factor}: Newton failed at {st} after {depth} cut-backs: {res.reason}")
        cutbacks += 1
        failures.append(f"{'normal' if t1 == 0.0 else 'shear'} step to P = {P1:.4g} N, t = {t1:.4g} s: "
                        f"{res.reason} after {res.iterations} iterations")
        Pm, tm = 0.5 * (P0 + P1), 0.5 * (t0 + t1)
        advance(P0, t0, Pm, tm, depth + 1)
        advance(Pm, tm, P1, t1, depth + 1)

    loads = [0.0] + [s * P for s in (0.25, 0.5, 0.75, 1.0)]
    for P0, P1 in zip(loads, loads[1:]):
        advance(P0, 0.0, P1, 0.0)
    for k in range(shear_steps):
        advance(P, 0.2 * k, P, 0.2 * (k + 1))
    parts = dict(assembly=T["assembly"], contact=T["contact"], linear_solve=T["linear_solve"])
    parts["bookkeeping"] = t_newton - sum(parts.values())
    import resource

    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # kB -> MB (Linux)
    lin = getattr(solve_inner, "solver", None)
    fac = getattr(lin, "_factor", None)  # the kept PARDISO factors: their memory (MKL's count)
    return dict(factor=factor, solver=label, order=order, mesh=mesh, status="ok", h_rim=h, n_unknowns=prob.size,
                shear_steps=shear_steps, factor_MB=fac.memory_mb if fac is not None else None, n_contact=prob.n_c, setup_s=setup, newton_its=its, cutbacks=cutbacks,
                failures="; ".join(failures), peak_MB=peak,
                factorisations=getattr(lin, "factorisations", its), linear_its=lin_its,
                **{f"{k}_s_per_it": v / its for k, v in parts.items()}, factor_s_per_it=factor_s / its,
                total_s_per_it=t_newton / its)


def _child(factor: int, kind: str, order: int, mesh: str = "ball", shear_steps: int = 2) -> dict:
    """One measurement in a fresh process, so that its peak memory is its own."""
    import json
    import subprocess

    cmd = [sys.executable, __file__, "--one", str(factor), kind, str(order), "--mesh", mesh,
           "--shear-steps", str(shear_steps)]
    # the child's progress lines (stderr) are echoed as they come: a long size shows its steps
    child = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    last = "no output"
    for line in child.stderr:
        print(line, end="", file=sys.stderr, flush=True)
        last = line.strip() or last
    stdout = child.stdout.read()
    if child.wait() != 0:
        return dict(factor=factor, solver=kind, order=order, mesh=mesh, status="failed: " + last)
    return json.loads(stdout.strip().splitlines()[-1])


def shear_steps_of(r: dict) -> int:
    """The shear steps a row was measured over (rows of before the column: 2)."""
    v = r.get("shear_steps")
    return 2 if v is None or v == "" else int(v)


INTEGER_COLUMNS = ("factor", "order", "n_unknowns", "n_contact", "newton_its", "factorisations",
                   "linear_its", "cutbacks", "shear_steps")


def write(rows: list[dict], out_path: Path, merge: bool, report: bool = False) -> None:
    """Write the measured rows (with the kept rows of ``out_path`` if ``merge``) and the growth
    exponent of each part per (mesh, solver, order); called after every measurement, so a
    killed benchmark keeps the sizes it finished.  ``report``: print the exponents."""
    if merge and out_path.exists():
        from mfemcontact.io.output import read_history

        key = lambda r: (str(r["mesh"]), int(r["factor"]), str(r["solver"]), int(r["order"]),  # noqa: E731
                         shear_steps_of(r))
        new = {key(r) for r in rows}
        old = [{k: v for k, v in r.items() if not k.endswith("_exponent")} for r in read_history(out_path)]
        for r in old:  # rows of before the mesh families are the ball's
            if not r.get("mesh"):
                r["mesh"] = "ball"
            for k in INTEGER_COLUMNS:  # read back as floats: 1012482.0 must not become 1.01248e+06
                if isinstance(r.get(k), float) and math.isfinite(r[k]):
                    r[k] = int(r[k])
        rows = [r for r in old if key(r) not in new] + rows
    rows = [r for r in rows if r.get("status", "ok") == "ok"]
    rows.sort(key=lambda r: (str(r["mesh"]), str(r["solver"]), int(r["order"]), int(r["n_unknowns"])))

    def group(r):  # rows measured over the same steps
        return (r["mesh"], r["solver"], int(r["order"]), shear_steps_of(r))

    for mesh, kind, order, steps in sorted({group(r) for r in rows}):
        sel = [r for r in rows if group(r) == (mesh, kind, order, steps)]
        if len(sel) < 2:
            continue
        n = np.log([r["n_unknowns"] for r in sel])
        line = []
        for p in PARTS + ("total",):
            b = np.polyfit(n, np.log([max(r[p + "_s_per_it"], 1e-9) for r in sel]), 1)[0]
            for r in sel:
                r[f"{p}_exponent"] = b
            line.append(f"{p} {b:.2f}")
        if report:
            print(f"growth exponents, {mesh} {kind} p = {order}, {steps} shear steps: " + ", ".join(line))
    from mfemcontact.io.output import write_table

    cols = list(dict.fromkeys(k for r in rows for k in r))
    out = write_table(out_path, rows, cols)
    if report:
        print(f"wrote {out}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--factors", type=int, nargs="+", default=[8, 12, 16, 24, 32], help="a_H / rim element size")
    ap.add_argument("--orders", type=int, nargs="+", default=[1])
    ap.add_argument("--solvers", nargs="+", default=["condensed", "direct"])
    ap.add_argument("--direct-max", type=int, default=32,
                    help="largest factor run with the old direct path (it needs ~32 kB per unknown)")
    ap.add_argument("--quick", action="store_true", help="a_H/8 and a_H/12 only (ball), a_H/24 and a_H/37 (layer)")
    ap.add_argument("--mesh", default="ball", choices=("ball", "layer"),
                    help="mesh family: the scene's refined ball or the resolution study's surface layer")
    ap.add_argument("--shear-steps", type=int, default=2,
                    help="shear steps after the normal loading (fewer: a shorter run at the largest sizes; "
                         "column shear_steps)")
    ap.add_argument("--one", nargs=3, metavar=("FACTOR", "SOLVER", "ORDER"), help=argparse.SUPPRESS)
    ap.add_argument("--out", default=str(ROOT / "results" / "bench" / "step.csv"))
    ap.add_argument("--merge", action="store_true",
                    help="keep the rows of the existing --out file for cases not measured now")
    args = ap.parse_args(argv)
    if args.one:
        import json

        r = measure(int(args.one[0]), args.one[1], int(args.one[2]), mesh=args.mesh,
                    shear_steps=args.shear_steps)
        print(json.dumps(r))
        return 0
    factors = ([8, 12] if args.mesh == "ball" else [24, 37]) if args.quick else args.factors
    import numba

    print(f"bench/step.py: {args.mesh} meshes, factors {factors}, orders {args.orders}, solvers {args.solvers}; "
          f"numba threads {numba.get_num_threads()}", flush=True)
    rows = []
    for order in args.orders:
        for f in factors:
            base = None
            for kind in args.solvers:
                if kind == "direct" and f > args.direct_max:
                    continue
                r = _child(f, kind, order, args.mesh, args.shear_steps)
                rows.append(r)
                write(rows, Path(args.out), args.merge)
                if "status" in r and r["status"] != "ok":
                    print(f"p = {order} a_H/{f} {kind}: {r['status']}", flush=True)
                    continue
                shares = "  ".join(f"{p} {r[p + '_s_per_it']:.3f}" for p in PARTS)
                shares += f"; factorisations {r.get('factorisations')}, {r.get('factor_s_per_it', 0.0):.3f} s/it of the solve"
                print(f"{args.mesh} p = {order} a_H/{f:<3d} {kind:<9s} {r['n_unknowns']:>8d} unknowns {r['newton_its']:3d} its "
                      f"{r['total_s_per_it']:7.3f} s/it ({shares}); peak {r['peak_MB']:.0f} MB "
                      f"({1e3 * r['peak_MB'] / r['n_unknowns']:.1f} kB/unknown)", flush=True)
                if r.get("failures"):
                    print(f"  cut back: {r['failures']}", flush=True)
                if kind == args.solvers[0]:
                    base = r
                elif base is not None:
                    print(f"speedup vs {kind}: {r['total_s_per_it'] / base['total_s_per_it']:.2f}", flush=True)
    write(rows, Path(args.out), args.merge, report=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
