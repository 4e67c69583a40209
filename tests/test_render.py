"""3D renders (pyvista, offscreen): a field file of a known stress state, and the CLI."""

from pathlib import Path

import numpy as np
import pytest

from mfemcontact import cli
from mfemcontact.fem import meshing
from mfemcontact.fem.body import ElasticBody
from mfemcontact.fem.fields import VTUSeries
from mfemcontact.physics.materials import MaterialLaw
from mfemcontact.io.render import offscreen_problem, render_fields, render_run

PROBLEM = offscreen_problem()
pytestmark = pytest.mark.skipif(PROBLEM is not None, reason=f"no offscreen rendering: {PROBLEM}")


def _uniaxial_run(tmp_path, e=-1e-3, step=3):
    """A 2 mm box under a uniform compressive strain along z (linear law): sigma_zz < 0 in
    every element, sigma_xz = 0; written as out/fields/step_NNNN.vtu plus a history.csv."""
    mesh = meshing.box_mesh(2e-3, 2e-3, 1e-3, 4, 4, 2)
    body = ElasticBody(mesh, 1, MaterialLaw.linear(0.6e6, 30e6))
    u = np.zeros_like(body.X)
    u[:, 2] = e * body.X[:, 2]
    out = tmp_path / "run"
    VTUSeries(out, body).write(step, 1.0, u.ravel())
    (out / "history.csv").write_text("t,d,phase\n1.0,0.0,normal\n")
    return out


def _colours(png):
    import matplotlib.image as mpimg

    img = mpimg.imread(png)[..., :3]
    grey = np.ptp(img, axis=2) < 0.08  # white background, black edges and text, grey axes
    return img, img[~grey]


def test_render_shows_the_sign_of_the_stress(tmp_path):
    out = _uniaxial_run(tmp_path)
    png = render_fields(out / "fields" / "step_0003.vtu", tmp_path / "zz.png", "sigma_zz",
                        radius=5e-3)
    img, coloured = _colours(png)
    assert img.shape[:2] == (650, 1000)
    assert len(coloured) > 0.02 * img.shape[0] * img.shape[1]  # the body is drawn
    # uniform sigma_zz < 0 on a symmetric scale: every element at the blue end of RdBu_r
    # (the scalar bar adds both ends; the body dominates)
    blue = coloured[:, 2] > coloured[:, 0] + 0.1
    red = coloured[:, 0] > coloured[:, 2] + 0.1
    assert blue.sum() > 5 * red.sum()


def test_cli_render_and_bad_step(tmp_path, capsys):
    out = _uniaxial_run(tmp_path)
    assert cli.main(["render", str(out), "--step", "3", "--component", "sigma_xx",
                     "--radius", "5e-3"]) == 0
    png = Path(capsys.readouterr().out.strip())
    assert png == out / "render_sigma_xx_step0003.png" and png.stat().st_size > 10_000
    assert cli.main(["render", str(out), "--step", "7"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "error: --step = 7" in err and "steps 3" in err
    assert cli.main(["render", str(tmp_path / "nothing")]) == 2
    assert "not a run folder" in capsys.readouterr().err


def test_render_run_default_is_the_static_point(tmp_path):
    out = _uniaxial_run(tmp_path, step=2)
    rows = ["t,d,phase,n_stick,n_contact", "1,0,normal,0,5", "2,1e-4,shear,3,5",
            "3,2e-4,shear,0,5"]
    (out / "history.csv").write_text("\n".join(rows) + "\n")
    from mfemcontact.io.render import static_step

    k = static_step(out)
    (out / "fields" / "step_0002.vtu").rename(out / "fields" / f"step_{k:04d}.vtu")
    assert render_run(out, radius=5e-3).name == f"render_sigma_xz_step{k:04d}.png"
