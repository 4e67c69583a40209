"""Hard cases that must stay numerically stable.

Sample runs:
    python drivers/stability_matrix.py                     # every case, results/stability/table.csv
    python drivers/stability_matrix.py --cases hard_experiment large_steps   # updates their table rows
    python drivers/stability_matrix.py --rim-factor 4      # coarser (faster) meshes
    python drivers/stability_matrix.py --write-scenes      # refresh scenes/stability/*.toml
    python drivers/stability_matrix.py --cases hard_experiment_fine nu_0.4999_fine   # published rim size

Every case is the sphere/plane shear run of drivers/sphere_shear.py (same boundary
conditions) from a study scene with a few fields changed (CASES below); the rim
element is a_H / rim-factor of the case's own Hertz radius (the ``_fine`` cases: a_H / 74, the
published rim size, on the resolution study's surface layer graded into the depth, with gross sliding
where the stick zone is gone, ``loading.gross_sliding = "stick_zone"``: there a few per cent of the
nodes, near the leading edge, stick again during sliding).  A case passes when it
reaches gross sliding, its history has no NaN, the smallest element-centre J is
positive, and the last row is on the slip capacity within 1 %: Q = sum_i s_i A_i over the
nodes in contact, s_i the slip limit (Q = sigma A with Tresca; min(f p_i, sigma) with
Coulomb-Orowan; column Q_over_sigmaA).  The table lists: passed,
steps, cut-backs, Newton iterations (total, max per step), wall time, Q/(sigma A) at
the end, min J, and the failure reason.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BASE = "scenes/sphere_shear_P2.12_neohookean.toml"

#: name -> (base scene, overrides, what it stresses)
CASES = {
    "reference_P2.12": (BASE, {}, "sigma/mu = 0.68, the largest study load"),
    "hard_experiment": (BASE, {"material.E": 1.5e6, "effects.shear_strength": 0.53e6, "loading.normal_load": 1.85},
                        "E = 1.5 MPa, sigma = 0.53 MPa (sigma/mu = 1.05), P = 1.85 N: the published model diverged"),
    "nu_0.499": (BASE, {"material.nu": 0.499}, "kappa/mu = 500"),
    "nu_0.4999": (BASE, {"material.nu": 0.4999}, "kappa/mu = 5000"),
    "P_0.05": ("scenes/sphere_shear_P0.27_neohookean.toml", {"loading.normal_load": 0.05}, "small load"),
    "P_4": (BASE, {"loading.normal_load": 4.0}, "large load, a_H/R = 0.24"),
    "mooney_rivlin_P2.12": ("scenes/sphere_shear_P2.12_mooneyrivlin.toml", {}, "Mooney-Rivlin"),
    "order_2": ("scenes/sphere_shear_P0.27_neohookean.toml", {"discretisation.order": 2, "discretisation.locking": "none"},
                "p = 2 hexahedra"),
    "large_steps": (BASE, {"loading.dt_initial": 3.0, "loading.dt_max": 3.0, "loading.normal_steps": 1},
                    "deliberately large initial steps: one normal step, 0.3 mm shear steps"),
    "forced_cutbacks": (BASE, {"loading.dt_initial": 3.0, "loading.dt_max": 3.0, "loading.normal_steps": 1,
                               "solver.newton_max_iterations": 6},
                        "large steps with a Newton cap of 6: steps fail, the stepper cuts back and recovers"),
    "coulomb_orowan_P0.27": ("scenes/sphere_shear_P0.27_neohookean.toml",
                             {"effects.friction": "coulomb-orowan", "effects.friction_coefficient": 10.0},
                             "Coulomb-Orowan f = 10: Newton on the implicit law cycles at the rim "
                             "(the bound iteration takes over)"),
}
#: the hard cases at the published rim size of their load (a_H / 74, as 25 um is at 2.12 N), on the
#: surface layer of the resolution study (rim_depth_layers = 2, the bulk at ~a_H/8, band 0.35 a_H, L levels to ~a_H/2,
#: the release step cap); name -> (case, a_H / rim element size)
FINE = {"hard_experiment_fine": ("hard_experiment", 74.0), "nu_0.4999_fine": ("nu_0.4999", 74.0)}
for _fine, (_case, _factor) in FINE.items():
    CASES[_fine] = (CASES[_case][0], CASES[_case][1],
                    f"{_case} at the published rim size a_H/{_factor:g} (surface layer)")
#: lagged_steps, max_area_lag: the steps taken with the committed state's tributary areas (no
#: solution with the current ones near; problems.friction_bound) and their largest model error;
#: max_Q_lag: the largest |Q_lag| of them, that error's part in Q
COLUMNS = ["case", "passed", "steps", "cutbacks", "newton_its", "max_its_per_step", "wall_s", "Q_over_sigmaA",
           "min_J", "d_gross_mm", "reason", "stresses", "lagged_steps", "max_area_lag", "max_Q_lag"]


def case_scene(name: str, rim_factor: float):
    from mfemcontact.io.scene import load_scene

    base, overrides, _ = CASES[name]
    scene = load_scene(ROOT / base).with_overrides(overrides)
    rim_factor = FINE[name][1] if name in FINE else rim_factor
    h = scene.hertz_radius / rim_factor
    h *= 2 if scene.discretisation.order == 2 else 1  # same node spacing at p = 2
    over = {"discretisation.rim_element_size": float(f"{h:.3g}"), "scene.name": f"stability_{name}"}
    if name in FINE:
        over.update({"discretisation.rim_nc_levels": int(min(6, round(math.log2(0.5 * rim_factor)))),
                     "discretisation.rim_depth_layers": 2, "discretisation.rim_bulk_levels": 2,
                     "discretisation.rim_band": 0.35,
                     "loading.dt_release": 0.05, "loading.gross_sliding": "stick_zone"})
    return scene.with_overrides(over)


def check(scene, res) -> dict:
    """The pass criteria of a finished run."""
    import numpy as np

    from mfemcontact.fem.fields import element_centre_F
    from mfemcontact.io.summary import static_point
    from mfemcontact.physics.friction import slip_limit

    rows = res.history
    sigma = scene.effects.shear_strength
    # the history's cutbacks column counts the cut-backs just before each converged step
    out = dict(steps=len(rows), cutbacks=int(sum(r["cutbacks"] for r in rows)),
               newton_its=int(sum(r["newton_its"] for r in rows)),
               max_its_per_step=int(max([r["newton_its"] for r in rows] + [0])))
    lags = [float(r.get("area_lag") or 0.0) for r in rows]
    lags = [v for v in lags if math.isfinite(v) and v > 0]
    qlags = [abs(float(r.get("Q_lag") or 0.0)) for r in rows]
    out.update(lagged_steps=len(lags), max_area_lag=max(lags, default=0.0),
               max_Q_lag=max([v for v in qlags if math.isfinite(v)], default=0.0))
    reasons = []
    if res.status != "ok":
        reasons.append(res.status)
    numeric = [v for r in rows for k, v in r.items() if k not in ("phase",) and k not in
               ("lift", "lay", "dil", "comp", "total", "global_lift", "n_zone", "area_lag", "Q_lag")]  # NaN before the shear
    if any(isinstance(v, float) and not math.isfinite(v) for v in numeric):
        reasons.append("NaN in the history")
    if scene.loading.gross_sliding == "stick_zone":  # the stick zone gone (the _fine cases)
        k = next((j for j, r in enumerate(rows) if r.get("phase") == "shear" and r.get("n_zone") == 0), None)
    else:
        k = static_point(rows)
    if k is None:
        reasons.append("no gross sliding")
    last = rows[-1] if rows else None
    prob = res.problem
    x = prob.initial_guess()
    capacity = sigma * last["A"] if last else math.nan  # the slip capacity sum_i s_i A_i
    if last and prob.has_T:  # (sigma A with Tresca)
        ev = prob.evaluate(x)
        s_i = slip_limit(prob.law, ev["lam_N"], prob.sigma, prob.f)[0]
        capacity = prob.symmetry_factor * float(np.sum((ev["areas"] * s_i)[ev["active"]]))
    ratio = last["Q"] / capacity if last and capacity > 0 else math.nan
    if not (abs(ratio - 1) <= 0.01):
        reasons.append(f"Q/(sum s_i A_i) = {ratio:.4f} at the end")
    J = np.linalg.det(element_centre_F(prob.body, prob.body.prolong(prob.displacement(x))))
    if J.min() <= 0:
        reasons.append(f"inverted element (min J = {J.min():.3g})")
    d_gross = rows[k]["d"] * 1e3 if k is not None else math.nan
    out.update(passed=not reasons, Q_over_sigmaA=ratio, min_J=float(J.min()), d_gross_mm=d_gross,
               reason="; ".join(reasons))
    return out


def run_case(name: str, out: Path, rim_factor: float) -> dict:
    from mfemcontact.runner import run_contact

    scene = case_scene(name, rim_factor)
    t0 = time.perf_counter()
    try:
        res = run_contact(scene, out / name, progress=False, resume=True)  # a killed run continues
        rec = check(scene, res)
    except Exception as exc:  # recorded, the matrix goes on
        rec = dict(passed=False, reason=f"{type(exc).__name__}: {exc}")
    rec.update(case=name, wall_s=time.perf_counter() - t0, stresses=CASES[name][2])
    return rec


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    ap.add_argument("--rim-factor", type=float, default=6.0, help="a_H / rim element size")
    ap.add_argument("--out", default=str(ROOT / "runs" / "stability"))
    ap.add_argument("--table", default=str(ROOT / "results" / "stability" / "table.csv"))
    ap.add_argument("--write-scenes", action="store_true", help="write scenes/stability/<case>.toml and exit")
    args = ap.parse_args(argv)
    if args.write_scenes:
        from mfemcontact.io.scene_text import scene_to_toml

        folder = ROOT / "scenes" / "stability"
        folder.mkdir(parents=True, exist_ok=True)
        for name in args.cases:
            text = f"# stability matrix case {name}: {CASES[name][2]}\n" + scene_to_toml(case_scene(name, args.rim_factor))
            (folder / f"{name}.toml").write_text(text)
        print(f"wrote {len(args.cases)} scenes to {folder}")
        return 0
    from mfemcontact.io.output import write_table

    print(f"cases {args.cases}; rim element a_H/{args.rim_factor:g}; runs in {args.out}")
    rows = []
    table = Path(args.table)

    def kept() -> dict:
        """The table's rows of the cases not run now (same rim factor only), read just before
        each write: another driver may have written its rows meanwhile."""
        if not table.exists() or set(args.cases) == set(CASES) or args.rim_factor != 6.0:
            return {}
        import csv

        with open(table, newline="") as fh:
            return {r["case"]: r for r in csv.DictReader(fh) if r["case"] in CASES and r["case"] not in args.cases}

    for name in args.cases:
        rec = run_case(name, Path(args.out), args.rim_factor)
        rows.append(rec)
        print(f"  {name:22s} {'PASS' if rec['passed'] else 'FAIL'}  steps {rec.get('steps')}  cut-backs "
              f"{rec.get('cutbacks')}  its {rec.get('newton_its')}  {rec['wall_s']:.0f} s  {rec['reason']}", flush=True)
        new, old = {r["case"]: r for r in rows}, kept()
        write_table(table, [new.get(c) or old[c] for c in CASES if c in new or c in old], COLUMNS)
    print(f"{sum(r['passed'] for r in rows)}/{len(rows)} passed; table {table}")
    return 0 if all(r["passed"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
