"""bench/step.py's table: rows merged by (mesh, size, solver, order, steps), written after every
size, growth exponents fitted per group."""

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))
import step  # noqa: E402

from mfemcontact.io.output import read_history  # noqa: E402


def _row(factor, n, steps, t, solver="condensed"):
    return dict(factor=factor, solver=solver, order=1, mesh="layer", status="ok", n_unknowns=n,
                shear_steps=steps, **{p + "_s_per_it": t / 4 for p in step.PARTS}, total_s_per_it=t)


def test_rows_of_other_steps_are_kept_and_fitted_apart(tmp_path):
    out = tmp_path / "step.csv"
    # t = n for the shear rows (exponent 1), t = n^2 for the normal-loading rows (exponent 2)
    step.write([_row(37, 1e4, 2, 1e-4 * 1e4), _row(52, 4e4, 2, 1e-4 * 4e4)], out, merge=True)
    step.write([_row(37, 1e4, 0, 1e-8 * 1e8), _row(52, 4e4, 0, 1e-8 * 16e8)], out, merge=True)
    rows = read_history(out)
    assert len(rows) == 4
    exps = {(int(r["factor"]), step.shear_steps_of(r)): r["total_exponent"] for r in rows}
    assert exps[(37, 2)] == pytest.approx(1.0) and exps[(37, 0)] == pytest.approx(2.0)
    # a re-measured size replaces its own row only; a failed measurement is not written
    step.write([_row(37, 1e4, 0, 2.0), dict(factor=104, solver="condensed", order=1, mesh="layer",
                                             status="failed: killed")], out, merge=True)
    rows = read_history(out)
    assert len(rows) == 4
    assert [r["total_s_per_it"] for r in rows if int(r["factor"]) == 37 and step.shear_steps_of(r) == 0] == [2.0]


def test_rows_without_the_steps_column_count_as_two_shear_steps():
    assert step.shear_steps_of({}) == 2 and step.shear_steps_of({"shear_steps": ""}) == 2
    assert step.shear_steps_of({"shear_steps": 0}) == 0


def test_a_merged_row_keeps_its_integers_exact(tmp_path):
    """Rows read back from the CSV are floats; a million unknowns must not be written as 1.01248e+06."""
    out = tmp_path / "step.csv"
    row = dict(factor=200, solver="condensed", order=1, mesh="layer", status="ok", n_unknowns=1012482,
               n_contact=98829, newton_its=138, shear_steps=0, total_s_per_it=38.8,
               assembly_s_per_it=8.3, contact_s_per_it=0.2, linear_solve_s_per_it=28.5,
               bookkeeping_s_per_it=1.7)
    step.write([row], out, merge=False)
    step.write([dict(row, factor=104, n_unknowns=537260)], out, merge=True)
    text = out.read_text()
    assert "1012482" in text and "e+06" not in text
