"""mfemcontact.io.summary: the shear-row interpolation, the row of the stick zone's release and
the rim's path against the refined band, on hand-made histories and snapshots."""

import math

import numpy as np
import pytest

from mfemcontact.io import summary


def _rows(zone):
    base = dict(t=0.0, d=0.0, Q=0.0, A=1.0, n_contact=10, n_stick=10, phase="normal",
                **{c: 0.0 for c in summary.RELEASE_COLUMNS if c not in ("t", "d", "Q", "A")})
    return [base] + [dict(base, d=d, Q=10 * d, phase="shear", n_zone=n) for d, n in zone]


def test_shear_bracket_interpolates_between_consecutive_shear_rows_only():
    rows = _rows([(1e-4, 5), (3e-4, 2), (4e-4, 0)])
    a, b, w = summary.shear_bracket(rows, 2.5e-4)
    assert (a, b) == (1, 2) and w == pytest.approx(0.75)
    assert summary.shear_bracket(rows, 0.5e-4) is None  # before the first shear row: the normal row is not used
    assert summary.shear_bracket(rows, 5e-4) is None


def test_zone_end_row_is_the_first_row_past_the_release():
    rows = _rows([(1e-4, 5), (2e-4, 2), (3e-4, 0), (4e-4, 0)])
    z = summary.stick_zone_point(rows)
    assert z["d_lo"] == pytest.approx(2e-4) and z["d_hi"] == pytest.approx(3e-4)
    assert summary.zone_end_row(rows) == 3
    assert summary.zone_end_row(_rows([(1e-4, 5), (2e-4, 3)])) == 2  # no release: the last row


def test_rim_path_and_band(tmp_path):
    r = np.array([0.2, 0.5, 0.9, 1.0, 1.3])
    X = np.c_[r, np.zeros_like(r), np.zeros_like(r)]
    np.savez(tmp_path / "reference.npz", X_all=X, primary=np.arange(5))
    in0 = np.array([1, 1, 1, 1, 0])
    states = [in0, in0, np.array([1, 1, 0, 1, 0]), np.array([1, 0, 0, 1, 1])]
    for k, act in enumerate(states):
        np.savez(tmp_path / f"step_{k:05d}.npz", active=act, in0=in0)
    rows = _rows([(1e-4, 5), (2e-4, 2), (3e-4, 0)])
    assert all(math.isnan(v) for v in summary.rim_path(tmp_path, rows, 1))
    assert summary.rim_path(tmp_path, rows, 2) == (0.9, 0.9)
    lo, hi = summary.rim_path(tmp_path, rows, 3)
    assert (lo, hi) == (0.5, 1.3)
    assert summary.rim_in_band(lo, hi, a_H=1.0, band=0.5)
    assert not summary.rim_in_band(lo, hi, a_H=1.0, band=0.4)  # 0.5 < 0.6 a_H
    assert not summary.rim_in_band(0.7, 1.3, a_H=1.0, band=0.25)  # 1.3 > 1.25 a_H
    assert summary.rim_in_band(math.nan, math.nan, a_H=1.0, band=0.1)  # nothing moved
