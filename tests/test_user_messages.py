"""What a user sees: progress output in logs, the numba warm-up, errors that say what must hold."""

from __future__ import annotations

import io
import os
from pathlib import Path

import pytest

from mfemcontact import runner, warmup
from mfemcontact.errors import InputError
from mfemcontact.io.progress import StepProgress
from mfemcontact.io.scene import load_scene

ROOT = Path(__file__).resolve().parents[1]


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_progress_writes_plain_lines_when_not_a_terminal():
    out = io.StringIO()
    bar = StepProgress(1.0, 0.0, "normal load", "{l_bar}{bar}| {n:.3f}/{total:.0f}", True, out)
    for k in range(3):
        bar.update(0.25, f"step {k}")
    bar.close()
    text = out.getvalue()
    assert text == "step 0\nstep 1\nstep 2\n"
    assert "\r" not in text


def test_progress_draws_a_bar_on_a_terminal_and_nothing_when_disabled():
    tty = _Terminal()
    bar = StepProgress(1.0, 0.0, "normal load", "{l_bar}{bar}| {n:.3f}/{total:.0f}", True, tty)
    bar.update(0.5, "a line that must not appear")
    bar.close()
    assert "\r" in tty.getvalue() and "a line that must not appear" not in tty.getvalue()
    quiet = io.StringIO()
    bar = StepProgress(1.0, 0.0, "x", "{n}", False, quiet)
    bar.update(1.0, "step")
    bar.close()
    assert quiet.getvalue() == ""


def test_cache_is_warm_looks_for_the_numba_index_of_every_cached_module(tmp_path, monkeypatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    assert not warmup.cache_is_warm()
    folder = tmp_path / str(Path(warmup.__file__).resolve().parent).lstrip(os.sep)
    for m in warmup.CACHED_MODULES[:-1]:
        (folder / f"{m}.kernel-1.py311.nbi").parent.mkdir(parents=True, exist_ok=True)
        (folder / f"{m}.kernel-1.py311.nbi").write_text("")
    assert not warmup.cache_is_warm()
    (folder / f"{warmup.CACHED_MODULES[-1]}.kernel-1.py311.nbi").parent.mkdir(parents=True, exist_ok=True)
    (folder / f"{warmup.CACHED_MODULES[-1]}.kernel-1.py311.nbi").write_text("")
    assert warmup.cache_is_warm()


def test_too_large_load_names_the_load_and_what_must_hold():
    scene = load_scene(ROOT / "scenes" / "demo_shear.toml").with_overrides({"loading.normal_load": 2.7e8})
    with pytest.raises(InputError) as exc:
        runner.build_mesh(scene)
    msg = str(exc.value)
    assert msg.startswith("loading.normal_load = 270000000.0: ")
    assert "must be smaller than geometry.cylinder_radius = 0.015 m" in msg
    assert "lower loading.normal_load or discretisation.rim_refine_factor" in msg


def test_public_names_are_importable_from_the_package():
    from mfemcontact import load_scene as ls
    from mfemcontact import run_contact

    assert run_contact is runner.run_contact and ls is load_scene
