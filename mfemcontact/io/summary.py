"""One-line summaries of shear runs (``results/summary.csv``).

The static point s is the onset of gross sliding, read one of two ways
(``summary_row(reading=...)``, READINGS):

- ``"first_slip"``: the first converged shear step at which at most ``stick_fraction``
  of the contact nodes stick (0: none), read on that step;
- ``"zone"``: where the stick zone of the shear (the nodes stuck at every shear step) is
  gone, interpolated between the two steps around it (:func:`stick_zone_point`; needs the
  history's ``n_zone`` column).  It ignores nodes that stick again after a separation and
  does not carry the step size; the resolution study's rule.

With Tresca friction Q is then sigma A, and Q_s, A_s, d_s are read there; A_0 is the area
at the end of the normal loading (d = 0).  The mechanism columns are the theory.md
section 6 contributions at d_s as fractions of A_0, global_lift is
(w_s - w_0) / w_0.
"""

from __future__ import annotations

import math

SUMMARY_COLUMNS = ["load_N", "model", "A0", "As", "Qs", "As_over_A0", "ds", "lpar_over_lperp_s",
                   "lift", "lay", "dil", "comp", "total", "global_lift"]

#: scene model name -> summary model name
MODEL_NAMES = {"neo-hookean": "neohookean", "mooney-rivlin": "mooneyrivlin", "linear": "linear"}


def sliding(n_contact: int, n_stick: int, stick_fraction: float = 0.0) -> bool:
    """Gross sliding: nodes in contact, and at most ``stick_fraction`` of them sticking
    (``loading.static_stick_fraction``; 0 = none)."""
    return n_contact > 0 and n_stick <= stick_fraction * n_contact


def static_point(rows: list[dict], stick_fraction: float = 0.0) -> int | None:
    """Index of the first shear row of gross sliding (:func:`sliding`), or None."""
    for k, r in enumerate(rows):
        if r.get("phase") == "shear" and sliding(r["n_contact"], r["n_stick"], stick_fraction):
            return k
    return None


def reference_row(rows: list[dict]) -> dict:
    """The last row of the normal loading (d = 0)."""
    normal = [r for r in rows if r.get("phase") == "normal"]
    if not normal:
        raise ValueError("the history has no normal-loading row")
    return normal[-1]


#: the readings of the static point (module docstring)
READINGS = ("first_slip", "zone")


def summary_row(rows: list[dict], load: float, model: str, stick_fraction: float = 0.0,
                reading: str = "first_slip") -> dict:
    """The summary row of one run (SI units) with the static point read by ``reading``
    (READINGS); NaN where the run did not reach it.  ``"zone"`` raises ValueError for a
    history without the ``n_zone`` column (written since the stick zone is followed)."""
    if reading not in READINGS:
        raise ValueError(f"reading must be one of {', '.join(READINGS)}, not {reading!r}")
    ref = reference_row(rows)
    out = dict(load_N=load, model=MODEL_NAMES.get(model, model), A0=ref["A"])
    if reading == "zone":
        if _zone_counts(rows) is None:
            raise ValueError("the history has no stick-zone counts (column n_zone; a run of an "
                             "older version)")
        s = stick_zone_point(rows)
    else:
        k = static_point(rows, stick_fraction)
        s = None if k is None else rows[k]
    if s is None:
        out.update({c: math.nan for c in SUMMARY_COLUMNS if c not in out})
        return out
    out.update(As=s["A"], Qs=s["Q"], As_over_A0=s["A"] / ref["A"], ds=s["d"],
               lpar_over_lperp_s=s["l_par"] / s["l_perp"] if s["l_perp"] > 0 else math.nan,
               lift=s["lift"], lay=s["lay"], dil=s["dil"], comp=s["comp"], total=s["total"],
               global_lift=s["global_lift"])
    return out


#: history columns interpolated to the release of the last sticking node
RELEASE_COLUMNS = ("t", "d", "Q", "A", "l_par", "l_perp", "lift", "lay", "dil", "comp", "total", "global_lift")


def release_point(rows: list[dict], stick_fraction: float = 0.0) -> dict | None:
    """The static point interpolated to the release of the last sticking node.

    Between the last shear row with sticking nodes (k - 1) and the first without
    (k, :func:`static_point`; with ``stick_fraction`` f: above and at most f n_contact
    sticking nodes, the count measured from f n_contact) the release is located on the
    stick-node count: in
    Cattaneo-Mindlin partial slip the stick area fraction falls linearly in d to
    zero at gross sliding, so the line through n_stick of rows k - 2 and k - 1 is
    extrapolated to n_stick = 0 and the crossing clipped to [d_{k-1}, d_k] (the
    midpoint when rows k - 2, k - 1 do not show n_stick falling).  Every column of
    RELEASE_COLUMNS is interpolated linearly in d between rows k - 1 and k there.
    Returns those values plus ``d_lo``, ``d_hi`` (the bracket, m) and ``d_err``
    (half its width: the bound of the estimate's error, m); None without a static
    point.  With no sticking shear row before k the row k itself is returned
    (d_lo = d_hi = d_k).
    """
    k = static_point(rows, stick_fraction)
    if k is None:
        return None
    hi = rows[k]

    def excess(r):  # sticking nodes above the gross-sliding threshold
        return r["n_stick"] - stick_fraction * r["n_contact"]

    prev = [j for j in range(k) if rows[j].get("phase") == "shear" and excess(rows[j]) > 0]
    if not prev or prev[-1] != k - 1:
        return {**{c: hi[c] for c in RELEASE_COLUMNS}, "d_lo": hi["d"], "d_hi": hi["d"], "d_err": 0.0}
    lo = rows[k - 1]
    d0, d1 = lo["d"], hi["d"]
    d = 0.5 * (d0 + d1)
    if len(prev) >= 2 and prev[-2] == k - 2:
        a = rows[k - 2]
        slope = (excess(lo) - excess(a)) / (lo["d"] - a["d"]) if lo["d"] > a["d"] else 0.0
        if slope < 0:
            d = min(max(lo["d"] - excess(lo) / slope, d0), d1)
    w = (d - d0) / (d1 - d0) if d1 > d0 else 1.0
    out = {c: (1 - w) * lo[c] + w * hi[c] for c in RELEASE_COLUMNS}
    out.update(d=d, d_lo=d0, d_hi=d1, d_err=0.5 * (d1 - d0))
    return out


def stick_zone_release(surface) -> dict | None:
    """Where the stick zone of the shear has gone, from a run's surface snapshots.

    The stick zone is the set of contact nodes that have stuck at every shear step since the
    first (``state`` 1 in every ``surface/step_*.npz`` with d > 0).  It shrinks from the rim
    to the centre and is gone at gross sliding.  Unlike the count of all sticking nodes
    (:func:`release_point`) it ignores nodes that stick again after a separation (their
    decayed traction is below sigma), so it does not depend on the step or on a threshold.
    The release is bracketed as in :func:`zone_release`.  Returns d, d_lo, d_hi, d_err
    (half the bracket) in m and ``n_zone`` (the count at d_lo); None when the zone is still
    there at the last snapshot, or the mesh changed during the shear (the snapshots do not
    follow nodes across an adaption: read the history's ``n_zone`` instead,
    :func:`stick_zone_release_history`)."""
    import glob
    from pathlib import Path

    import numpy as np

    from ..physics.friction import STATE_STICK

    zone, seq = None, []
    for f in sorted(glob.glob(str(Path(surface) / "step_*.npz"))):
        with np.load(f) as z:
            d, st = float(z["d"]), z["state"]
        if d <= 0.0:
            continue
        if zone is not None and zone.size != st.size:
            return None
        zone = (st == STATE_STICK) if zone is None else zone & (st == STATE_STICK)
        seq.append((d, int(zone.sum())))
        if seq[-1][1] == 0:
            break
    return zone_release(seq)


def stick_zone_release_history(rows: list[dict]) -> dict | None:
    """:func:`stick_zone_release` from the history's ``n_zone`` column (the stepper's stick
    zone, followed across adaptions); None when the history has no such column (a run of an
    older version: read the snapshots) or the zone is not gone."""
    seq = _zone_counts(rows)
    return None if seq is None else zone_release(seq)


def _zone_counts(rows: list[dict]) -> list[tuple[float, int]] | None:
    """[(d, n_zone)] of the shear rows up to the first count 0; None when a shear row has no
    finite ``n_zone`` (a history of a version that did not write it)."""
    seq = []
    for r in rows:
        if r.get("phase") != "shear":
            continue
        try:
            n = float(r.get("n_zone"))
        except (TypeError, ValueError):
            return None
        if not math.isfinite(n):
            return None
        seq.append((float(r["d"]), int(n)))
        if n == 0:
            break
    return seq


def zone_release(seq: list[tuple[float, int]]) -> dict | None:
    """The release of the stick zone from its node count per shear step, [(d, n_zone)], in
    step order up to the first count 0.  Between the last step with zone nodes (k - 1) and
    the first without (k) the release is the count's line through k - 2 and k - 1 continued
    to zero, clipped to [d_{k-1}, d_k] (the midpoint when the count did not fall).  None
    when the count does not reach 0 or reaches it at the first step."""
    if not seq or seq[-1][1] > 0 or len(seq) < 2:
        return None
    (d0, n0), (d1, _) = seq[-2], seq[-1]
    d = 0.5 * (d0 + d1)
    if len(seq) >= 3 and seq[-3][1] > n0 and seq[-2][0] > seq[-3][0]:
        slope = (n0 - seq[-3][1]) / (d0 - seq[-3][0])
        d = min(max(d0 - n0 / slope, d0), d1)
    return dict(d=d, d_lo=d0, d_hi=d1, d_err=0.5 * (d1 - d0), n_zone=n0)


def stick_zone_point(rows: list[dict], surface=None) -> dict | None:
    """The static point read where the stick zone is gone, in the form of
    :func:`release_point`: every column of RELEASE_COLUMNS interpolated linearly in d between
    the two shear rows around it, plus ``d_lo``, ``d_hi``, ``d_err`` and ``n_zone``; None
    without a release (or outside the shear rows).  The zone is the history's ``n_zone``
    (:func:`stick_zone_release_history`); for a history without it, the snapshots in
    ``surface`` (:func:`stick_zone_release`)."""
    seq = _zone_counts(rows)
    if seq is not None:
        z = zone_release(seq)
    else:
        z = stick_zone_release(surface) if surface is not None else None
    if z is None:
        return None
    br = shear_bracket(rows, z["d"])
    if br is None:
        return None
    a, b, w = br
    return {**{c: (1 - w) * rows[a][c] + w * rows[b][c] for c in RELEASE_COLUMNS}, **z}


def shear_bracket(rows: list[dict], d: float) -> tuple[int, int, float] | None:
    """(a, b, w): the indices of the two consecutive shear rows around the plate travel d (m)
    and the weight of row b in the linear interpolation in d there; None outside the shear."""
    k = [i for i, r in enumerate(rows) if r.get("phase") == "shear"]
    for a, b in zip(k, k[1:]):
        if rows[a]["d"] <= d <= rows[b]["d"]:
            return a, b, (d - rows[a]["d"]) / (rows[b]["d"] - rows[a]["d"]) if rows[b]["d"] > rows[a]["d"] else 0.0
    return None


def enclosed_areas(surface) -> list[dict] | None:
    """Per surface snapshot (one per history row, ``surface/step_*.npz``): the plate travel
    ``d`` (m), the contact area ``A`` (the nodes in contact) and ``A_enclosed``, the area within
    the contact line: A plus the tributary areas of the separated nodes the contact encloses
    (:func:`mfemcontact.physics.mechanisms.enclosed_separations`; the outer nodes are those
    beyond 0.98 of the largest reference radius of the candidate surface), both of the
    modelled (half) body, m^2, and ``n_enclosed``.  At 6.5 um rim elements nodes a few
    elements inside the rim separate by 0.01-0.4 um during the shear (README, the published
    resolution).  None without snapshots, or when the mesh changed during the run (rim
    following: the snapshots then have several references)."""
    import glob
    from pathlib import Path

    import numpy as np

    from ..physics.mechanisms import candidate_edge, enclosed_separations, surface_adjacency
    from .output import snapshot_lump

    folder = Path(surface)
    files = sorted(glob.glob(str(folder / "step_*.npz")))
    if not (folder / "reference.npz").exists() or not files or glob.glob(str(folder / "reference_v*.npz")):
        return None
    with np.load(folder / "reference.npz") as ref:
        prim, faces, X = ref["primary"], ref["face_nodes"], ref["X_all"]
        lump = snapshot_lump(ref)
    G = surface_adjacency(faces, lump, prim.size)
    outer = candidate_edge(X[prim])
    out = []
    for f in files:
        with np.load(f) as z:
            on, A, d = z["active"] > 0.5, z["A"], float(z["d"])
        hole = enclosed_separations(G, on, outer)
        out.append(dict(d=d, A=float(A[on].sum()), A_enclosed=float(A[on].sum() + A[hole].sum()),
                        n_enclosed=int(hole.sum())))
    return out


def zone_end_row(rows: list[dict], surface=None) -> int:
    """Index of the first shear row at or past the stick zone's release (:func:`stick_zone_point`
    of ``rows`` and ``surface``, its ``d_hi``): the row up to which the static point was read;
    the last row without a release."""
    z = stick_zone_point(rows, surface)
    if z is None:
        return len(rows) - 1
    return next((k for k, r in enumerate(rows) if r.get("phase") == "shear" and r["d"] >= z["d_hi"] - 1e-15),
                len(rows) - 1)


def rim_path(surface, rows: list[dict], last: int) -> tuple[float, float]:
    """Smallest and largest reference radius (m) of the candidate contact nodes whose contact
    state changed in the shear up to the history row ``last``: where the rim went (``surface``:
    the run's snapshot folder, one ``step_*.npz`` per history row, and ``reference.npz``).
    (nan, nan) when no node changed state."""
    from pathlib import Path

    import numpy as np

    surface = Path(surface)
    ref = np.load(surface / "reference.npz")
    X = ref["X_all"][ref["primary"]]
    r = np.hypot(X[:, 0], X[:, 1])
    changed = np.zeros(len(r), bool)
    files = sorted(surface.glob("step_*.npz"))
    for k in range(last + 1):
        if rows[k]["phase"] != "shear":
            continue
        z = np.load(files[k])
        changed |= z["active"].astype(bool) != z["in0"].astype(bool)
    return (float(r[changed].min()), float(r[changed].max())) if changed.any() else (math.nan, math.nan)


def rim_in_band(lo: float, hi: float, a_H: float, band: float) -> bool:
    """Did the rim's path [lo, hi] (m, :func:`rim_path`) stay inside the refined band
    (1 -+ band) a_H (``discretisation.rim_band``)?  A path of nan (no state changed) is inside."""
    return not (lo < (1.0 - band) * a_H or hi > (1.0 + band) * a_H)
