"""Contact-state changes read from surface snapshots (synthetic ones): tools/contact_churn.py
(lost, gained and newly sticking nodes, what they were before, the leading-side fraction) and
summary.stick_zone_release (where the stick zone of the shear is gone)."""

import numpy as np

from conftest import script_module


def _tool():
    return script_module("tools/contact_churn.py")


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


def test_stick_zone_release_ignores_nodes_that_stick_again(tmp_path):
    """The zone is the nodes stuck at every shear step: a node that slips and sticks again
    (node 2) does not keep it alive; its release is continued from the falling count."""
    from mfemcontact.io.summary import stick_zone_release

    surf = tmp_path / "surface"
    surf.mkdir()
    states = {0.0: [1, 1, 1, 1], 1e-5: [1, 1, 2, 1], 2e-5: [1, 2, 1, 2], 3e-5: [2, 2, 1, 2]}
    for k, (d, st) in enumerate(states.items()):
        np.savez(surf / f"step_{k + 1:04d}.npz", d=d, state=np.array(st, np.int8))
    z = stick_zone_release(surf)
    # zone counts at d = 1e-5, 2e-5, 3e-5: 3, 1, 0 -> the line through (1e-5, 3), (2e-5, 1) hits 0 at 2.5e-5
    assert z["d_lo"] == 2e-5 and z["d_hi"] == 3e-5 and z["n_zone"] == 1
    assert abs(z["d"] - 2.5e-5) < 1e-12 and abs(z["d_err"] - 0.5e-5) < 1e-12
    np.savez(surf / "step_0005.npz", d=4e-5, state=np.array([1, 1, 1, 1, 1], np.int8))  # a new mesh
    assert stick_zone_release(surf) is not None  # the zone was gone before the mesh changed
