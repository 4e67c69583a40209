#!/usr/bin/env python
"""Assembly benchmark: residual + tangent of the hyperelastic energy.

Hexahedral unit-box meshes (``mfem.Mesh.MakeCartesian3D``) of about 30k, 100k and 400k
vector DOFs at p = 1 and p = 2, compressible neo-Hookean with MFEM's volumetric term
K/2 (J - 1)^2, Gauss rule of order 2p + 1 (8 / 27 points).  One call = residual plus
tangent matrix at a fixed smooth displacement.  Timed paths, all in the same process:

(a) ``native``   MFEM's C++ ``HyperelasticNLFIntegrator(NeoHookeanModel)`` in a
                 ``NonlinearForm``: ``Mult`` + ``GetGradientMatrix`` (serial C++), fed the
                 deformed coordinates x = X + u; the baseline of every ratio.
(b) ``director`` our ``HyperelasticIntegrator`` (one Python callback per element) in a
                 ``NonlinearForm``.  Timed on the full mesh up to ``--director-max-dofs``;
                 above, on the first ``--director-elements`` elements only (attribute marker
                 of ``AddDomainIntegrator``) and extrapolated linearly (x ne / k).
(c) ``batched``  ``BatchedHyperelasticity.residual_and_tangent`` (numba, parallel over element
                 colours, numba's default thread count), and ``batched-1t`` the same with
                 ``numba.set_num_threads(1)``.

Each time is the best of ``--reps`` calls after one warm-up call (which loads or compiles
the numba kernels and lets MFEM allocate its gradient matrix).  Every (order, size) case
runs in a fresh subprocess so that memory figures do not mix; the subprocess runs with
``MALLOC_MMAP_THRESHOLD_`` fixed so that freed large blocks go back to the OS.

Memory (resident set of the process, from /proc/self/status):
``mem_setup_mb``  RSS growth from building the path (+ its warm-up call) that stays alive:
                  MFEM's NonlinearForm and gradient matrix; our quadrature data, colouring,
                  CSR pattern and position map;
``mem_setup_peak_mb``  peak RSS above the starting level during that setup;
``mem_call_peak_mb``   peak RSS above the post-setup level during the timed calls (what one
                  assembly allocates transiently: for ``batched`` the new CSR values, the
                  residual, per-element energies).
Peaks use VmHWM after resetting it through /proc/self/clear_refs (Linux >= 4.0); glibc's
``malloc_trim(0)`` runs before each baseline so that freed heap pages are not counted (nor
silently reused).  numba's compiled code loaded by the first call counts as setup (~20 MB).

Usage::

    python bench/assembly.py                      # full table, writes results/bench/assembly.csv
    python bench/assembly.py --quick              # ~30k DOF meshes only, no CSV unless --csv
    python bench/assembly.py --orders 1 --sizes 30000 100000
    NUMBA_NUM_THREADS=1 python bench/assembly.py  # numba threads knob

Every row prints ``speedup vs native: X.XX`` (native time / path time).  The CSV starts
with ``#`` comment lines (command, machine, threads, load); read it with
``pandas.read_csv(path, comment="#")``.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import platform
import shlex
import subprocess
import sys
import time

MU, KAPPA = 1.3, 20.0
DEFAULT_SIZES = [30000, 100000, 400000]
HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
DEFAULT_CSV = os.path.join(ROOT, "results", "bench", "assembly.csv")

COLUMNS = ["order", "n", "elements", "ndofs", "nnz", "path", "seconds", "speedup_vs_native",
           "first_call_s", "setup_s", "mem_setup_mb", "mem_setup_peak_mb", "mem_call_peak_mb",
           "numba_threads", "threading_layer", "timed_elements", "note",
           "residual_only_s", "energy_only_s", "rel_err_residual", "rel_err_tangent",
           "load1_before", "load1_after"]


def box_divisions(order: int, target: int) -> int:
    """Elements per side n of the cube whose H1 vector space (3 (p n + 1)^3 DOFs) is nearest ``target``."""
    best, best_err = 1, math.inf
    for n in range(1, 400):
        err = abs(math.log(3 * (order * n + 1) ** 3 / target))
        if err < best_err:
            best, best_err = n, err
    return best


# --------------------------------------------------------------------------- memory probes

def _status_kb(key: str) -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(key + ":"):
                return float(line.split()[1])
    return math.nan


def rss_mb() -> float:
    return _status_kb("VmRSS") / 1024.0


def trim() -> None:
    """Return freed heap pages to the OS (glibc ``malloc_trim``), so that RSS tracks live memory.

    Without it, memory freed by one path (e.g. MFEM's linked-list sparse matrix before
    ``Finalize``) stays resident and is silently reused by the next one.
    """
    try:
        import ctypes

        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):
        pass


def reset_peak() -> bool:
    """Reset VmHWM to the current RSS (Linux >= 4.0); False if not possible."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def peak_mb() -> float:
    return _status_kb("VmHWM") / 1024.0


def load1() -> float:
    try:
        return os.getloadavg()[0]
    except OSError:
        return math.nan


# --------------------------------------------------------------------------- one case

def best_of(fn, reps: int) -> float:
    best = math.inf
    for _ in range(reps):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def run_case(order: int, n: int, reps: int, director_max_dofs: int, director_elements: int,
             skip_director: bool) -> list[dict]:
    """Time the three paths on one mesh; returns one dict per path (CSV rows)."""
    import numba
    import numpy as np
    import mfem.ser as mfem

    from mfemcontact.fem.assembly import BatchedHyperelasticity
    from mfemcontact.fem.spaces import integration_rule, node_coordinates, vector_space
    from mfemcontact.fem.integrator import HyperelasticIntegrator
    from mfemcontact.physics.materials import MaterialLaw

    resettable = reset_peak()
    mesh = mfem.Mesh.MakeCartesian3D(n, n, n, mfem.Element.HEXAHEDRON, 1.0, 1.0, 1.0)
    fec, fes = vector_space(mesh, order)
    ne, ndofs = mesh.GetNE(), fes.GetVSize()
    X = node_coordinates(fes).ravel()  # byVDIM: X[3 i + c] matches u[3 i + c]
    u = 0.05 * np.sin(3.0 * X + np.tile([0.0, 1.0, 2.0], ndofs // 3)) * np.roll(X, 1)
    law = MaterialLaw.neo_hookean(MU, KAPPA, "quadratic")
    threads = numba.get_num_threads()
    common = dict(order=order, n=n, elements=ne, ndofs=ndofs)
    rows = []

    def measure(setup, call, n_reps):
        """(objects, setup_s, first_s, best_s, mem_setup, mem_setup_peak, mem_call_peak)."""
        trim()
        r0 = rss_mb()
        reset_peak()
        t = time.perf_counter()
        obj = setup()
        t_setup = time.perf_counter() - t
        t = time.perf_counter()
        call(obj)
        t_first = time.perf_counter() - t
        setup_peak = peak_mb() - r0 if resettable else math.nan
        trim()
        r1 = rss_mb()
        reset_peak()
        t_best = best_of(lambda: call(obj), n_reps)
        call_peak = peak_mb() - r1 if resettable else math.nan
        return obj, t_setup, t_first, t_best, r1 - r0, setup_peak, call_peak

    # (a) MFEM native ------------------------------------------------------------------
    lb = load1()

    def native_setup():
        model = mfem.NeoHookeanModel(MU, KAPPA)
        integ = mfem.HyperelasticNLFIntegrator(model)
        ir = integration_rule(fes)
        integ.SetIntRule(ir)
        nlf = mfem.NonlinearForm(fes)
        nlf.AddDomainIntegrator(integ)
        # keep every Python wrapper alive: MFEM holds raw pointers
        return dict(model=model, integ=integ, ir=ir, nlf=nlf, x=mfem.Vector(X + u),
                    y=mfem.Vector(ndofs))

    def native_call(o):
        o["nlf"].Mult(o["x"], o["y"])
        o["G"] = o["nlf"].GetGradientMatrix(o["x"])

    nat, ts, tf, tn, ms, msp, mc = measure(native_setup, native_call, reps)
    t_nat_res = best_of(lambda: nat["nlf"].Mult(nat["x"], nat["y"]), reps)
    nnz = nat["G"].NumNonZeroElems()
    rows.append(dict(common, nnz=nnz, path="native", seconds=tn, first_call_s=tf, setup_s=ts,
                     mem_setup_mb=ms, mem_setup_peak_mb=msp, mem_call_peak_mb=mc, numba_threads="",
                     threading_layer="", timed_elements=ne, note="MFEM C++ (serial)",
                     residual_only_s=t_nat_res, energy_only_s="", load1_before=lb, load1_after=load1()))

    # (c) batched ------------------------------------------------------------------------
    lb = load1()
    B, ts, tf, tb, ms, msp, mc = measure(lambda: BatchedHyperelasticity(fes, law),
                                         lambda b: b.residual_and_tangent(u), reps)
    layer = numba.threading_layer()
    t_res = best_of(lambda: B.residual(u), reps)
    t_en = best_of(lambda: B.energy(u), reps)
    # agreement with MFEM (same law, same quadrature): residual and K v
    E, r, K = B.residual_and_tangent(u)
    y = nat["y"].GetDataArray()
    err_r = float(np.linalg.norm(r - y) / np.linalg.norm(y))
    v = np.random.default_rng(0).standard_normal(ndofs)
    Gv = mfem.Vector(ndofs)
    nat["G"].Mult(mfem.Vector(v), Gv)
    Kv = K @ v
    err_K = float(np.linalg.norm(Kv - Gv.GetDataArray()) / np.linalg.norm(Kv))
    del E, r, K, Kv
    rows.append(dict(common, nnz=B.indices.size, path="batched", seconds=tb, first_call_s=tf, setup_s=ts,
                     mem_setup_mb=ms, mem_setup_peak_mb=msp, mem_call_peak_mb=mc, numba_threads=threads,
                     threading_layer=layer, timed_elements=ne, note="numba, parallel over element colours",
                     residual_only_s=t_res, energy_only_s=t_en, rel_err_residual=err_r,
                     rel_err_tangent=err_K, load1_before=lb, load1_after=load1()))
    lb = load1()
    numba.set_num_threads(1)
    try:
        trim()
        reset_peak()
        r1 = rss_mb()
        t1 = best_of(lambda: B.residual_and_tangent(u), reps)
        mc1 = peak_mb() - r1 if resettable else math.nan
        t_res1 = best_of(lambda: B.residual(u), reps)
        t_en1 = best_of(lambda: B.energy(u), reps)
    finally:
        numba.set_num_threads(threads)
    rows.append(dict(common, nnz=B.indices.size, path="batched-1t", seconds=t1, first_call_s="", setup_s="",
                     mem_setup_mb="", mem_setup_peak_mb="", mem_call_peak_mb=mc1, numba_threads=1,
                     threading_layer=layer, timed_elements=ne, note="batched with numba.set_num_threads(1)",
                     residual_only_s=t_res1, energy_only_s=t_en1, load1_before=lb, load1_after=load1()))

    # (b) director -----------------------------------------------------------------------
    if not skip_director:
        lb = load1()
        k = ne if ndofs <= director_max_dofs else min(ne, director_elements)
        if k < ne:  # mark the first k elements (attribute 2) and assemble over those only
            for e in range(k):
                mesh.SetAttribute(e, 2)
            mesh.SetAttributes()

        def director_setup():
            integ = HyperelasticIntegrator(law)  # keep the Python integrator alive
            nlf = mfem.NonlinearForm(fes)
            marker = None
            if k < ne:
                marker = mfem.intArray([0, 1])
                nlf.AddDomainIntegrator(integ, marker)
            else:
                nlf.AddDomainIntegrator(integ)
            return dict(integ=integ, marker=marker, nlf=nlf, x=mfem.Vector(u), y=mfem.Vector(ndofs))

        D, ts, tf, td, ms, msp, mc = measure(director_setup, native_call, min(reps, 2))
        scale = ne / k
        note = "full mesh" if k == ne else f"first {k} of {ne} elements, time x {scale:.2f}"
        rows.append(dict(common, nnz=D["G"].NumNonZeroElems() if k == ne else "", path="director",
                         seconds=td * scale, first_call_s=tf * scale, setup_s=ts, mem_setup_mb=ms,
                         mem_setup_peak_mb=msp, mem_call_peak_mb=mc, numba_threads="",
                         threading_layer="", timed_elements=k, note=note,
                         load1_before=lb, load1_after=load1()))
        del D
    for row in rows:
        row["speedup_vs_native"] = tn / row["seconds"]
    return rows


# --------------------------------------------------------------------------- driver

def fmt_row(r: dict) -> str:
    def mb(x):
        return f"{x:7.0f}" if isinstance(x, (int, float)) and not math.isnan(x) else "      -"
    return (f"p={r['order']} ndofs={r['ndofs']:>7d} ne={r['elements']:>6d} {r['path']:<10s} "
            f"{r['seconds']:8.3f} s  speedup vs native: {r['speedup_vs_native']:.2f}  "
            f"mem setup {mb(r['mem_setup_mb'])} MB, per call {mb(r['mem_call_peak_mb'])} MB"
            + (f"  [{r['note']}]" if r["path"] == "director" else ""))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="only the ~30k DOF meshes (< 1 min)")
    ap.add_argument("--orders", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--sizes", type=int, nargs="+", default=None, help="target DOF counts")
    ap.add_argument("--reps", type=int, default=None, help="timed repetitions (best of); 5, quick 3")
    ap.add_argument("--director-max-dofs", type=int, default=None,
                    help="director on the full mesh up to this size (default 120000, quick 0)")
    ap.add_argument("--director-elements", type=int, default=None,
                    help="elements timed (then extrapolated) above that size (default 3000, quick 400)")
    ap.add_argument("--no-director", action="store_true")
    ap.add_argument("--csv", default=None, help=f"output CSV (default {os.path.relpath(DEFAULT_CSV, ROOT)}; "
                    "quick runs write none unless given)")
    ap.add_argument("--case", type=int, nargs=2, metavar=("ORDER", "N"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    reps = args.reps or (3 if args.quick else 5)
    dmax = args.director_max_dofs if args.director_max_dofs is not None else (0 if args.quick else 120000)
    delem = args.director_elements or (400 if args.quick else 3000)

    if args.case:  # child process: one case, JSON on the last stdout line
        rows = run_case(args.case[0], args.case[1], reps, dmax, delem, args.no_director)
        print(json.dumps(rows))
        return 0

    sizes = args.sizes or ([DEFAULT_SIZES[0]] if args.quick else DEFAULT_SIZES)
    csv_path = args.csv if args.csv is not None else (None if args.quick else DEFAULT_CSV)
    env = dict(os.environ)
    env.setdefault("MALLOC_MMAP_THRESHOLD_", "131072")  # fixed: freed large blocks leave the RSS
    env["PYTHONPATH"] = ROOT + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    info = subprocess.run([sys.executable, "-c", "import numba, mfem; "
                           "print(numba.__version__, numba.get_num_threads(), mfem.__version__)"],
                          capture_output=True, text=True, env=env, check=True).stdout.split()
    command = "python bench/assembly.py " + " ".join(shlex.quote(a) for a in (argv or sys.argv[1:]))
    header = [
        f"command: {command}",
        f"date: {time.strftime('%Y-%m-%d %H:%M:%S %Z')}",
        f"machine: {platform.node()} {platform.machine()} cpus={os.cpu_count()} python={platform.python_version()}",
        f"numba {info[0]} threads={info[1]} (NUMBA_NUM_THREADS={os.environ.get('NUMBA_NUM_THREADS', 'unset')}, "
        f"NUMBA_THREADING_LAYER={os.environ.get('NUMBA_THREADING_LAYER', 'unset')}, "
        f"OMP_WAIT_POLICY={os.environ.get('OMP_WAIT_POLICY', 'unset')}) mfem {info[2]}",
        f"law: neo-Hookean mu={MU} K={KAPPA}, volumetric K/2 (J-1)^2; Gauss order 2p+1; reps={reps} (best of)",
        f"load average at start: {' '.join(f'{x:.2f}' for x in os.getloadavg())}",
    ]
    for line in header:
        print("# " + line)
    rows = []
    t_start = time.time()
    for order in args.orders:
        for target in sizes:
            n = box_divisions(order, target)
            cmd = [sys.executable, os.path.abspath(__file__), "--case", str(order), str(n),
                   "--reps", str(reps), "--director-max-dofs", str(dmax),
                   "--director-elements", str(delem)] + (["--no-director"] if args.no_director else [])
            proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
            if proc.returncode != 0:
                sys.stderr.write(proc.stdout + proc.stderr)
                raise SystemExit(f"case p={order} n={n} failed (exit {proc.returncode})")
            case = json.loads(proc.stdout.strip().splitlines()[-1])
            b = next(r for r in case if r["path"] == "batched")
            print(f"-- p={order} n={n}: {b['ndofs']} DOFs, {b['elements']} elements, nnz={b['nnz']}, "
                  f"numba threads={b['numba_threads']} ({b['threading_layer']}); batched vs native: "
                  f"|dr|/|r| = {b['rel_err_residual']:.1e}, |dKv|/|Kv| = {b['rel_err_tangent']:.1e}")
            for r in case:
                print(fmt_row(r), flush=True)
            rows.extend(case)
    end = f"load average at end: {' '.join(f'{x:.2f}' for x in os.getloadavg())}; wall {time.time() - t_start:.0f} s"
    print("# " + end)
    if csv_path:
        os.makedirs(os.path.dirname(os.path.abspath(csv_path)), exist_ok=True)
        with open(csv_path, "w", newline="") as f:
            for line in header + [end]:
                f.write("# " + line + "\n")
            w = csv.DictWriter(f, fieldnames=COLUMNS, extrasaction="ignore")
            w.writeheader()
            for r in rows:
                w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
        print(f"# wrote {os.path.relpath(csv_path, ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
