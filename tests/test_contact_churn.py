"""tools/contact_churn.py on two synthetic snapshots: the counts of lost, gained and newly
sticking nodes, what the new sticking nodes were before, and the leading-side fraction."""

import importlib.util
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _tool():
    spec = importlib.util.spec_from_file_location("contact_churn", ROOT / "tools" / "contact_churn.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_churn_counts_state_changes_between_steps(tmp_path):
    surf = tmp_path / "surface"
    surf.mkdir()
    x = np.array([[-1.0, 0, 0], [1.0, 0, 0], [0, 1.0, 0], [0, -1.0, 0], [0.5, 0, 0], [2.0, 0, 0]])
    np.savez(surf / "reference.npz", primary=np.arange(6))
    # step 1: nodes 0-4 in contact (4 decaying), 5 open; step 2: 4 sticks, 1 lost, 5 gained
    np.savez(surf / "step_0001.npz", d=0.40e-3, state=np.array([2, 2, 2, 2, 3, 0], np.int8), x_all=x)
    np.savez(surf / "step_0002.npz", d=0.405e-3, state=np.array([2, 0, 2, 2, 1, 2], np.int8), x_all=x)
    lines = _tool().churn(tmp_path)
    assert len(lines) == 1
    line = lines[0]
    assert line.startswith("d = 0.405 mm: 5 in contact, 1 stick (1 new: 0 open, 0 slipping, 1 decaying before)")
    assert "lost 1 [" in line and "gained 1 [" in line and "leading 100%" in line
