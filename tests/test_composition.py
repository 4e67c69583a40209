"""Scenes build only what they need: no tangential unknowns without friction, no contact without contact."""

import numpy as np
import pytest

from mfemcontact.io.output import read_history
from mfemcontact.runner import build_contact_problem, run_block
from mfemcontact.io.scene import scene_from_dict

COARSE = {"element_size": 4e-3, "rim_element_size": 1e-3}


def contact_scene(**effects):
    return scene_from_dict({"scene": {"name": "c", "kind": "contact"}, "discretisation": COARSE,
                            "effects": effects})


def test_frictionless_scene_has_no_tangential_multipliers():
    prob = build_contact_problem(contact_scene(friction="none"))
    sizes = dict(zip(prob.block_names, np.diff(prob.block_offsets)))
    assert sizes["lambda_T"] == 0 and sizes["lambda_N"] == prob.n_c > 0
    assert prob.size == prob.n_u + prob.n_c + 1


def test_tresca_scene_has_two_tangential_multipliers_per_node():
    prob = build_contact_problem(contact_scene(friction="tresca"))
    sizes = dict(zip(prob.block_names, np.diff(prob.block_offsets)))
    assert sizes["lambda_T"] == 2 * prob.n_c


def test_no_contact_scene_has_no_contact_at_all(tmp_path):
    scene = scene_from_dict({"scene": {"name": "b", "kind": "block"},
                             "geometry": {"type": "box", "lx": 2e-3, "ly": 2e-3, "lz": 2e-3},
                             "discretisation": {"element_size": 1e-3},
                             "loading": {"top_displacement": [1e-4, 0.0, -2e-4], "load_steps": 2}})
    assert not scene.needs_contact and not scene.needs_friction
    res = run_block(scene, tmp_path, progress=False)
    assert res.status == "ok"
    assert set(res.info["blocks"]) == {"u"}
    rows = read_history(tmp_path / "history.csv")
    assert len(rows) == len(res.history) >= 2
    assert rows[-1]["load_fraction"] == pytest.approx(1.0)
    assert rows[-1]["Fz"] < 0 < rows[-1]["Fx"]  # reaction of a compressed, sheared block
