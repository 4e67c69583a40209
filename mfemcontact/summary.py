"""One-line summaries of shear runs (``results/summary.csv``).

The static point s is the onset of gross sliding: the first converged shear
step at which every contact node slips (no stick node left).  With Tresca
friction Q is then sigma A, and Q_s, A_s, d_s are read there; A_0 is the area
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


def static_point(rows: list[dict]) -> int | None:
    """Index of the first shear row with contact and no sticking node, or None."""
    for k, r in enumerate(rows):
        if r.get("phase") == "shear" and r["n_contact"] > 0 and r["n_stick"] == 0:
            return k
    return None


def reference_row(rows: list[dict]) -> dict:
    """The last row of the normal loading (d = 0)."""
    normal = [r for r in rows if r.get("phase") == "normal"]
    if not normal:
        raise ValueError("the history has no normal-loading row")
    return normal[-1]


def summary_row(rows: list[dict], load: float, model: str) -> dict:
    """The summary row of one run (SI units); NaN where the run did not reach gross sliding."""
    ref = reference_row(rows)
    out = dict(load_N=load, model=MODEL_NAMES.get(model, model), A0=ref["A"])
    k = static_point(rows)
    if k is None:
        out.update({c: math.nan for c in SUMMARY_COLUMNS if c not in out})
        return out
    s = rows[k]
    out.update(As=s["A"], Qs=s["Q"], As_over_A0=s["A"] / ref["A"], ds=s["d"],
               lpar_over_lperp_s=s["l_par"] / s["l_perp"] if s["l_perp"] > 0 else math.nan,
               lift=s["lift"], lay=s["lay"], dil=s["dil"], comp=s["comp"], total=s["total"],
               global_lift=s["global_lift"])
    return out
