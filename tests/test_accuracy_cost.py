"""drivers/accuracy_cost.py helpers: the Pareto front, the A(Q) curve error, the settings."""

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "drivers"))
import accuracy_cost as ac  # noqa: E402


def test_pareto_front_keeps_only_undominated_points():
    pts = [(10, 5.0), (20, 1.0), (15, 6.0), (30, 1.0), (5, 9.0), (40, 0.1)]
    assert sorted(ac.pareto_front(pts)) == [0, 1, 4, 5]  # (15, 6) and (30, 1) are beaten


def test_curve_error_is_the_largest_gap_on_the_rising_branch():
    Q = np.array([0.0, 1.0, 2.0, 3.0, 2.9])  # Q falls after its peak: that branch is ignored
    ref = (Q, np.array([1.0, 0.95, 0.9, 0.85, 0.5]))
    other = (Q, np.array([1.0, 0.95, 0.88, 0.85, 0.0]))
    assert abs(ac.curve_error(other, ref) - 0.02) < 1e-3
    assert ac.curve_error(ref, ref) == 0.0


def test_settings_are_distinct_cases_with_their_own_folders(tmp_path):
    runs = tmp_path / "runs"
    labels = [s.label for s in ac.settings()]
    assert len(labels) == len(set(labels)) and labels[0] == "default"
    folders = [s.folder(runs, 0.27) for s in ac.settings()]
    assert len(folders) == len(set(folders))
    band = next(s for s in ac.settings() if s.label == "band_aH/16")
    over = band.overrides(1e-3)
    assert over["discretisation.rim_band"] == ac.RIM_BAND and abs(over["discretisation.rim_element_size"] - 6.25e-5) < 1e-12
    p2 = next(s for s in ac.settings() if s.label == "p2_rim_aH/8").overrides(1e-3)
    assert p2["discretisation.order"] == 2 and p2["discretisation.locking"] == "none"
