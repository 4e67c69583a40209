"""The README's result tables are the committed results: tools/readme_tables.py must not change it."""

from __future__ import annotations

from pathlib import Path

import pytest

from conftest import script_module

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def tables():
    return script_module("tools/readme_tables.py")


def test_readme_tables_match_the_results(tables):
    text = (ROOT / "README.md").read_text()
    names = [m["name"] for m in tables.MARKER.finditer(text)]
    assert sorted(names) == sorted(tables.BLOCKS), "every renderer has its block in the README, once"
    _, changed = tables.render(text)
    assert not changed, (f"README blocks {changed} differ from results/: run "
                         "python tools/readme_tables.py")


def test_every_source_file_is_committed(tables):
    for name, files in tables.SOURCES.items():
        for rel in files:
            assert (ROOT / rel).is_file(), f"{name}: {rel} is missing"


def test_a_changed_number_is_detected(tables):
    text = (ROOT / "README.md").read_text()
    row = "| 0.27 | neohookean | "
    assert row in text
    start = text.index(row) + len(row)
    tampered = text[:start] + "9" + text[start + 1:]
    _, changed = tables.render(tampered)
    assert changed == ["study"]


def test_unknown_block_is_an_error(tables):
    with pytest.raises(ValueError, match="no renderer"):
        tables.render("<!-- table:nonsense -->\nx\n<!-- /table:nonsense -->\n")
