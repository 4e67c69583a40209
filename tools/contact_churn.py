#!/usr/bin/env python
"""Which contact nodes change state from one step to the next, and where (a run's surface snapshots).

    python tools/contact_churn.py runs/resolution/P0.27_p1_h13um --from 0.42 --to 0.52

Per step of the shear (plate travel d in mm): the nodes that lost contact, gained contact and
started to stick, what the new sticking nodes were the step before (open, slipping, or
"decaying": in contact again after a separation, their tangential traction still the decayed
one of the last converged state, theory.md section 4), and where the lost and gained nodes lie:
r/R (distance from the contact's centre, physics.mechanisms.contact_centre, over the largest
contact radius, 10-90 % percentiles), x/R (the plate moves in +x) and the fraction on the
leading side x > 0.
Reads ``surface/step_*.npz`` (mfemcontact.io.output.SurfaceSnapshots: ``state`` 0 open,
1 stick, 2 slip, 3 decaying); steps whose mesh differs from the step before (rim following)
are skipped.
"""

from __future__ import annotations

import argparse
import collections
import glob
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from mfemcontact.physics.mechanisms import contact_centre  # noqa: E402


def _where(x: np.ndarray, centre: np.ndarray, R: float) -> str:
    if x.shape[0] == 0:
        return "-"
    r = np.hypot(*(x[:, :2] - centre).T) / R
    s = (x[:, 0] - centre[0]) / R
    return (f"r/R {np.percentile(r, 10):.2f}-{np.percentile(r, 90):.2f}, x/R {np.percentile(s, 10):+.2f}.."
            f"{np.percentile(s, 90):+.2f}, leading {np.mean(s > 0):.0%}")


def churn(run: Path, d_from: float = 0.0, d_to: float = np.inf) -> list[str]:
    ref = np.load(run / "surface" / "reference.npz")
    prim = ref["primary"]
    lines, prev = [], None
    for f in sorted(glob.glob(str(run / "surface" / "step_*.npz"))):
        z = np.load(f)
        d, st = float(z["d"]) * 1e3, z["state"]
        x = z["x_all"][prim] if prim.size == st.size else z["x_all"][:st.size]
        if prev is not None and prev.size == st.size and d_from <= d <= d_to:
            inc = st > 0
            if inc.any():
                centre = contact_centre(x, inc)
                R = float(np.hypot(*(x[inc][:, :2] - centre).T).max())
                lost, gained = (prev > 0) & (st == 0), (prev == 0) & (st > 0)
                new = (st == 1) & (prev != 1)
                was = collections.Counter(prev[new].tolist())
                lines.append(f"d = {d:.3f} mm: {int(inc.sum())} in contact, {int((st == 1).sum())} stick "
                             f"({int(new.sum())} new: {was.get(0, 0)} open, {was.get(2, 0)} slipping, "
                             f"{was.get(3, 0)} decaying before); lost {int(lost.sum())} [{_where(x[lost], centre, R)}], "
                             f"gained {int(gained.sum())} [{_where(x[gained], centre, R)}]")
        prev = st
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run", type=Path, help="a run folder with surface/ snapshots")
    ap.add_argument("--from", dest="d_from", type=float, default=0.0, help="plate travel, mm")
    ap.add_argument("--to", dest="d_to", type=float, default=np.inf, help="plate travel, mm")
    args = ap.parse_args(argv)
    if not (args.run / "surface" / "reference.npz").exists():
        print(f"error: {args.run}: no surface/reference.npz (not a contact run folder)", file=sys.stderr)
        return 2
    for line in churn(args.run, args.d_from, args.d_to):
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
