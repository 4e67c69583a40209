"""3D pictures of the deformed body near the contact (pyvista, offscreen).

``render_fields(vtu, png, component)`` draws the elements of a field file
(``fields/step_NNNN.vtu``: deformed positions, element Cauchy stresses) whose
centres lie within ``radius`` of the contact summit (the highest point), with
their edges, coloured by one Cauchy stress component in MPa (``sigma_xz``,
``sigma_zz``, ... of :data:`mfemcontact.fem.fields.STRESS_COMPONENTS`) on a
symmetric diverging scale.  The camera looks from -y (the symmetry plane y = 0
of a half model shows the stress inside) and from above the plane.

``render_run(run_dir, step=None)`` renders one step of a finished run, by
default its static point; a step needs its field file (``output.vtu = true``
writes every ``output.every`` steps; the drivers write the static point).

``offscreen_problem()`` is None when pyvista can render without a display
(VTK's EGL or OSMesa window), else the reason it cannot.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..fem.fields import STRESS_COMPONENTS

DEFAULT_COMPONENT = "sigma_xz"
DEFAULT_RADIUS = 2.5e-3  # m, the region drawn around the summit


def offscreen_problem() -> str | None:
    """None if an offscreen pyvista plot can be made here, else why not."""
    try:
        import pyvista as pv
    except ImportError as exc:  # pragma: no cover - viz extra not installed
        return f"pyvista is not installed ({exc})"
    try:
        pv.OFF_SCREEN = True
        p = pv.Plotter(off_screen=True, window_size=(32, 32))
        p.add_mesh(pv.Cube())
        img = p.screenshot(return_img=True)
        p.close()
        if img is None or img.size == 0:
            return "the offscreen render returned no image"
    except Exception as exc:  # any VTK window failure
        return f"no offscreen VTK render window ({type(exc).__name__}: {exc})"
    return None


def render_fields(vtu: str | Path, png: str | Path, component: str = DEFAULT_COMPONENT,
                  radius: float = DEFAULT_RADIUS, title: str = "",
                  window_size=(1000, 650)) -> Path:
    """PNG of the deformed elements within ``radius`` (m) of the summit, coloured by ``component``."""
    import pyvista as pv

    if component not in STRESS_COMPONENTS:
        raise InputError("--component", component, "one of " + ", ".join(STRESS_COMPONENTS))
    if not radius > 0:
        raise InputError("--radius", radius, "a positive length [m]")
    vtu, png = Path(vtu), Path(png)
    grid = pv.read(vtu)
    if component not in grid.cell_data:
        raise InputError("fields file", str(vtu), f"has no cell field {component!r}")
    pts = np.asarray(grid.points)
    top = pts[np.argmax(pts[:, 2])]
    centres = np.asarray(grid.cell_centers().points)
    near = np.linalg.norm(centres - top, axis=1) <= radius
    part = grid.extract_cells(np.flatnonzero(near))
    values = np.asarray(part.cell_data[component]) / 1e6
    part.cell_data[f"{component} [MPa]"] = values
    lim = float(np.max(np.abs(values))) or 1.0
    pv.OFF_SCREEN = True
    p = pv.Plotter(off_screen=True, window_size=window_size)
    p.set_background("white")
    p.add_mesh(part, scalars=f"{component} [MPa]", cmap="RdBu_r", clim=(-lim, lim),
               show_edges=True, edge_color="black", line_width=0.5, lighting=False,
               scalar_bar_args=dict(title=f"{component} [MPa]", color="black", vertical=True))
    p.add_axes(color="black")
    if title:
        p.add_text(title, font_size=11, color="black")
    focus = top - np.array([0.0, 0.0, 0.3 * radius])
    p.camera.focal_point = focus
    p.camera.position = focus + 3.2 * radius * np.array([0.55, -0.75, 0.45])
    p.camera.up = (0.0, 0.0, 1.0)
    png.parent.mkdir(parents=True, exist_ok=True)
    p.screenshot(str(png))
    p.close()
    return png


def _stick_fraction(run_dir: Path) -> float:
    """The run's loading.static_stick_fraction (run.json; 0 without it)."""
    import json

    try:
        scene = json.loads((run_dir / "run.json").read_text()).get("scene", {})
        return float(scene.get("loading", {}).get("static_stick_fraction") or 0.0)
    except (OSError, ValueError):
        return 0.0


def static_step(run_dir: Path) -> int:
    """Field-file step number of a run's static point (history row index + 1)."""
    from .output import read_history
    from .summary import static_point

    rows = read_history(Path(run_dir) / "history.csv")
    k = static_point(rows, _stick_fraction(Path(run_dir)))
    if k is None:
        raise InputError("RUN_DIR", str(run_dir), "the run has no static point (no step "
                         "without a sticking node); give --step N")
    return k + 1


def render_run(run_dir: str | Path, step: int | None = None,
               component: str = DEFAULT_COMPONENT, out: str | Path | None = None,
               radius: float = DEFAULT_RADIUS) -> Path:
    """Render step ``step`` (default: the static point) of a finished run to a PNG (its path)."""
    run_dir = Path(run_dir)
    if not (run_dir / "history.csv").is_file():
        raise InputError("RUN_DIR", str(run_dir), "not a run folder (no history.csv)")
    try:
        k_static = static_step(run_dir)
    except InputError:
        k_static = None
    if step is None:
        if k_static is None:
            raise InputError("RUN_DIR", str(run_dir), "the run has no static point (no step "
                             "without a sticking node); give --step N")
        step = k_static
    label = "static point" if step == k_static else f"step {step}"
    vtu = run_dir / "fields" / f"step_{step:04d}.vtu"
    if not vtu.is_file():
        have = sorted(int(p.stem.split("_")[1]) for p in (run_dir / "fields").glob("step_*.vtu"))
        raise InputError("--step", step, "no field file " + str(vtu) + "; the run has fields at "
                         "steps " + (", ".join(map(str, have)) or "none")
                         + " (output.vtu = true writes every output.every steps)")
    name = run_dir.name
    try:
        name = json.loads((run_dir / "run.json").read_text())["scene"]["scene"]["name"]
    except (OSError, KeyError, ValueError):
        pass
    out = Path(out) if out is not None else run_dir / f"render_{component}_step{step:04d}.png"
    return render_fields(vtu, out, component, radius, title=f"{name}: {label}, {component}")
