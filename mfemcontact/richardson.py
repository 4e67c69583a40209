"""Observed convergence rate and Richardson extrapolation of a mesh sequence.

q(h) = q_inf + C h^r: the rate r is the slope (numpy.polyfit) of log|q_i - q_{i+1}|
against log h_i over successive pairs of the sequence (exact for a constant
refinement ratio when the model holds; with ratios that differ, the rate that fits the finest
three levels exactly); q_inf is the finest value plus its
last difference continued geometrically, q_n + (q_n - q_{n-1}) / ((h_{n-1}/h_n)^r - 1).
With two levels the rate cannot be observed: pass the expected ``rate``.
"""

from __future__ import annotations

import math

import numpy as np


def observed_rate(h, q) -> float:
    """Rate r of q(h) = q_inf + C h^r from three or more levels; NaN if the differences
    change sign or do not shrink (no observable asymptotic rate)."""
    h, q = _sequence(h, q)
    if len(h) < 3:
        return math.nan
    dq = np.diff(q)
    if np.any(dq == 0) or np.any(np.sign(dq) != np.sign(dq[0])):
        return math.nan
    if np.any(np.diff(np.abs(dq)) >= 0):  # every difference smaller than the one before
        return math.nan
    ratios = h[:-1] / h[1:]
    if np.ptp(ratios) > 1e-9 * ratios.max():  # refinement ratios that differ: the finest three
        return _rate_of_three(h[-3:], q[-3:])
    # q_i - q_{i+1} = C h_i^r (1 - (h_{i+1}/h_i)^r): a line of slope r in log-log at a fixed ratio
    slope = np.polyfit(np.log(h[:-1]), np.log(np.abs(dq)), 1)[0]
    return float(slope) if slope > 0 else math.nan


def _rate_of_three(h, q) -> float:
    """The r > 0 with (q_0 - q_1) / (q_1 - q_2) = (h_0^r - h_1^r) / (h_1^r - h_2^r) (h falling,
    any ratios; the differences of one sign); NaN where none lies in (0.01, 20)."""
    from scipy.optimize import brentq

    target = (q[0] - q[1]) / (q[1] - q[2])
    x = h / h[-1]

    def f(r):
        return (x[0] ** r - x[1] ** r) / (x[1] ** r - 1.0) - target

    lo, hi = 0.01, 20.0
    if f(lo) * f(hi) > 0:
        return math.nan
    return float(brentq(f, lo, hi, xtol=1e-12))


def oscillation(h, q) -> tuple[float, float] | None:
    """(min, max) of the finest three levels when their two differences have opposite signs
    (oscillatory convergence: the limit is taken within half that range of the finest value,
    Stern et al. 2001); None otherwise or with fewer than three levels."""
    h, q = _sequence(h, q)
    if len(q) < 3:
        return None
    d = np.diff(q[-3:])
    return (float(q[-3:].min()), float(q[-3:].max())) if d[0] * d[1] < 0 else None


def richardson(h, q, rate: float | None = None) -> tuple[float, float]:
    """(q_inf, rate): the extrapolated limit and the rate used (observed if ``rate`` is None).

    The error estimate of q_inf is |q_inf - q_finest| (the Richardson correction)."""
    h, q = _sequence(h, q)
    r = observed_rate(h, q) if rate is None else float(rate)
    if len(h) < 2 or not np.isfinite(r) or r <= 0:
        return math.nan, r
    ratio = h[-2] / h[-1]
    return float(q[-1] + (q[-1] - q[-2]) / (ratio ** r - 1.0)), r


def _sequence(h, q):
    h, q = np.asarray(h, float), np.asarray(q, float)
    keep = np.isfinite(h) & np.isfinite(q)
    h, q = h[keep], q[keep]
    order = np.argsort(-h)  # coarse to fine
    return h[order], q[order]
