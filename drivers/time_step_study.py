"""Does the static point carry the time step?  One mesh, the shear's steps halved and halved again.

Sample runs:
    python drivers/time_step_study.py                              # 0.27 N, p1x2 (26 um): dt 0.3 ... 0.0375 s
    python drivers/time_step_study.py --load 2.12 --setting p1x2   # 2.12 N, 50 um
    python drivers/time_step_study.py --dt 0.3 0.15 --table-only   # the table and the fit from finished runs

The case is the resolution study's (drivers/resolution_study.py ``setting_case``; boundary
conditions of drivers/sphere_shear.py: bottom clamped but for the rigid translation w that
carries P, symmetry plane y = 0, the plate pressed on the summit and moved in x at
V = 0.1 mm/s) with every shear step at ``loading.dt_max`` = dt (``dt_initial`` = dt: the steps
do not depend on how many Newton iterations the previous ones took) and the steps near the
release at ``dt_release`` = min(0.05 s, dt).  The regularised law (theory.md section 4.2)
decides a node's branch (friction law or decay) from the last converged step and lets a
separated node's traction decay by sigma dt / tau per step (tau = 0.2 s): a step of 0.3 s
(30 um of travel) is longer than tau, and the detachment zone that forms before the release
(README, the published resolution) is followed at the step's resolution.

Per dt: the static point where the stick zone is gone (summary.stick_zone_point, the study
reading) with d_s, A_s/A_0, Q_s, steps, Newton iterations, CPU; then per quantity the observed
rate in dt and the Richardson value (mfemcontact.richardson) over the sequence.  Runs go to
runs/resolution/<case>_dt<dt> (child processes, killed ones resume, finished ones are read; the
resolution study's ``--step-travel`` cases of the same label are these runs);
the table to results/resolution/time_step_<case>.csv.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "drivers"))

DTS = (0.3, 0.15, 0.075, 0.0375)  # s; the study's dt_max is 0.3 s
MIN_RATE = 0.5  # an observed rate in dt below this is not taken (the step is first order)
QUANTITIES = ("ds_mm", "As_over_A0", "Qs")
COLUMNS = ["case", "load_N", "dt_s", "dt_release_s", "steps", "newton_its", "cpu_s", "ds_mm", "ds_err_mm",
           "As_over_A0", "Qs", "status", "source"]


def at_step(case, dt: float):
    """The resolution case with every shear step fixed at dt (s): resolution_study.Case.dt."""
    from dataclasses import replace

    return replace(case, dt=dt)


def overrides(case, dt: float) -> dict:
    """The resolution case's scene fields with every shear step at dt (s), the steps near the
    release at the case's dt_release or dt if shorter (resolution_study.Case.overrides)."""
    return at_step(case, dt).overrides()


def folder_of(runs: Path, case, dt: float) -> Path:
    """runs/<label of the case at dt> (``..._dt<dt>``, as resolution_study --step-travel names its runs)."""
    return runs / at_step(case, dt).label


def row(case, dt: float, folder: Path) -> dict:
    """The table row of the run at dt (status ``missing`` when it has not finished)."""
    from mfemcontact.io.output import read_history
    from mfemcontact.io.summary import reference_row, stick_zone_point

    out = dict(case=case.label, load_N=case.load, dt_s=dt, dt_release_s=overrides(case, dt)["loading.dt_release"],
               status="missing")
    cost = json.loads((folder / "cost.json").read_text()) if (folder / "cost.json").exists() else {}
    if cost.get("status") != "ok" or not (folder / "history.csv").exists():
        if cost.get("status"):
            out["status"] = cost["status"]
        return out
    rows = read_history(folder / "history.csv")
    out.update(status="ok", steps=len(rows), newton_its=int(sum(r["newton_its"] for r in rows)),
               cpu_s=cost.get("cpu_s"))
    z = stick_zone_point(rows, folder / "surface")
    if z is None:
        out["status"] = "no release"
        return out
    A0 = reference_row(rows)["A"]
    out.update(ds_mm=z["d"] * 1e3, ds_err_mm=z["d_err"] * 1e3, As_over_A0=z["A"] / A0, Qs=z["Q"])
    return out


def steps_were(folder: Path, dt: float, dt_release: float) -> bool:
    """Were all shear steps of the finished run in ``folder`` up to the step after the stick
    zone is gone dt or, near the release, dt_release (s)?  Then it is the run at dt: the
    resolution study's run of a case whose step controller never changed the step."""
    from mfemcontact.io.output import read_history
    from mfemcontact.io.summary import stick_zone_point, zone_end_row

    cost = folder / "cost.json"
    if not (cost.exists() and json.loads(cost.read_text()).get("status") == "ok" and (folder / "history.csv").exists()):
        return False
    rows = read_history(folder / "history.csv")
    if stick_zone_point(rows) is None:  # no release
        return False
    shear = [r for r in rows[:zone_end_row(rows) + 1] if r.get("phase") == "shear"]
    return all(any(abs(r["dt"] - x) <= 1e-9 * x for x in (dt, dt_release)) for r in shear)


def merged(path: Path, rows: list[dict]) -> list[dict]:
    """The table at ``path`` with ``rows`` in place of its rows of the same dt (the steps of an
    earlier call stay), dt falling."""
    from mfemcontact.io.output import read_history

    new = {round(r["dt_s"], 9) for r in rows}
    old = [r for r in read_history(path) if round(float(r["dt_s"]), 9) not in new] if Path(path).exists() else []
    return sorted(old + rows, key=lambda r: -float(r["dt_s"]))


def fit(rows: list[dict]) -> list[dict]:
    """Per quantity over the finished rows (dt falling): the observed rate in dt, the Richardson
    value at that rate and the finest run's (and the study step's) distance from it.  With two
    runs the rate is taken as 1 (the order of the step); with three or more and no observed
    rate (the differences do not shrink, or the rate is below MIN_RATE: not yet in the
    asymptotic range) the value is NaN."""
    from mfemcontact.richardson import observed_rate, richardson

    ok = sorted((r for r in rows if r["status"] == "ok" and "Qs" in r), key=lambda r: -r["dt_s"])
    out = []
    if len(ok) < 2:
        return out
    h = [r["dt_s"] for r in ok]
    for q in QUANTITIES:
        v = [r[q] for r in ok]
        rate = observed_rate(h, v)
        if math.isfinite(rate) and rate < MIN_RATE:  # a rate this low extrapolates far: not asymptotic
            rate = math.nan
        if math.isfinite(rate) or len(h) == 2:
            lim, _ = richardson(h, v, rate if math.isfinite(rate) else 1.0)
        else:
            lim = math.nan
        out.append(dict(quantity=q, dts=" ".join(f"{x:g}" for x in h), values=" ".join(f"{x:.5g}" for x in v),
                        rate=rate, richardson=lim, finest_off=v[-1] - lim,
                        study_off=(v[0] - lim) if h[0] == DTS[0] else math.nan))
    return out


def main(argv=None) -> int:
    import resolution_study as rs
    from mfemcontact.costs import run_case
    from mfemcontact.errors import InputError
    from mfemcontact.io.output import write_table

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--load", type=float, default=0.27)
    ap.add_argument("--setting", default="p1x2", choices=sorted(rs.SETTINGS))
    ap.add_argument("--dt", type=float, nargs="+", default=list(DTS), help="shear steps, s (default %(default)s)")
    ap.add_argument("--runs", default=str(ROOT / "runs" / "resolution"))
    ap.add_argument("--table-only", action="store_true")
    args = ap.parse_args(argv)
    if any(not (0.0 < dt <= 1.0) for dt in args.dt):
        print(f"error: --dt: every step in (0, 1] s (given {args.dt})", file=sys.stderr)
        return 2
    case = rs.setting_case(args.load, args.setting)
    runs = Path(args.runs)
    print(f"case {case.label} (P = {case.load:g} N, p = {case.order}, rim h = {case.h * 1e6:.3g} um); "
          f"dt = {', '.join(f'{d:g}' for d in args.dt)} s; runs in {runs}", flush=True)
    rows = []
    for dt in sorted(args.dt, reverse=True):
        folder = folder_of(runs, case, dt)
        r = row(case, dt, folder)
        plain = runs / case.label  # the resolution run, if the controller kept every step at dt
        if r["status"] == "missing" and steps_were(plain, dt, overrides(case, dt)["loading.dt_release"]):
            r = dict(row(case, dt, plain), source=f"{plain.name} (the resolution run: every shear step {dt:g} s)")
        if r["status"] == "missing" and not args.table_only:
            print(f"dt = {dt:g} s: running into {folder}", flush=True)
            try:
                run_case(rs.study_scene(case.load), folder, overrides(case, dt), resume=True)
            except InputError as exc:
                print(f"error: {exc}", file=sys.stderr)
                return 2
            r = row(case, dt, folder)
        rows.append(r)
        print(f"dt = {dt:g} s: " + (f"d_s {r['ds_mm']:.4f} +- {r['ds_err_mm']:.4f} mm, A_s/A_0 {r['As_over_A0']:.4f}, "
                                    f"Q_s {r['Qs']:.4f} N, {r['steps']} steps, {r['newton_its']} its, "
                                    f"{r['cpu_s']:.0f} CPU s" if "Qs" in r else r["status"]), flush=True)
    out = ROOT / "results" / "resolution" / f"time_step_{case.label}.csv"
    rows = merged(out, rows)
    write_table(out, rows, COLUMNS)
    fits = fit(rows)
    if fits:
        write_table(out.with_name(f"time_step_{case.label}_fit.csv"), fits, list(fits[0]))
        for f in fits:
            if not math.isfinite(f["richardson"]):
                print(f"{f['quantity']:10s} over dt {f['dts']}: {f['values']}; the differences do not shrink: "
                      "no rate, no extrapolation (not in the asymptotic range)")
                continue
            print(f"{f['quantity']:10s} over dt {f['dts']}: {f['values']}; rate {f['rate']:.2f}, "
                  f"Richardson {f['richardson']:.5g}, the finest off by {f['finest_off']:+.2g}"
                  + (f", dt = 0.3 s off by {f['study_off']:+.2g}" if math.isfinite(f["study_off"]) else ""))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
