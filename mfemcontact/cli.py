"""Command line: ``mfemcontact <command> ...`` (also ``python -m mfemcontact``).

Commands
--------
run SCENE.toml --out DIR [--resume] [--set section.key=value ...] [--unset section.key ...]
    print the options in effect, then ``mfemcontact.runner.run_scene(scene, out_dir, resume=)``;
    --resume continues from DIR/checkpoint.npz (``mfemcontact.io.checkpoint``)
sweep SWEEP.toml --out DIR [--list] [--force]
    ``mfemcontact.sweep.main([SWEEP, "--out", DIR, ...])`` (``mpirun -n N python -m
    mfemcontact sweep ...`` spreads the cases over the ranks)
tracers ...
    ``mfemcontact.tracers.cli.main(remaining argv)``
identify-mu --load P --area A0 [--scene SCENE.toml] [--mu0 MU] [--mesh-mu MU] [--rtol TOL]
            [--area-measure pressure|nodal] [--max-evaluations N] [--out DIR] [--set ...]
    print the options in effect, then ``mfemcontact.identify.identify_mu(scene, load=P,
    area=A0, ...)`` (scene: scenes/identify_mu.toml unless given, with
    loading.normal_load = P); exit 1 when a model run fails or the tolerance is not met
identify-sigma TABLE.csv [--model MODEL]
    ``mfemcontact.identify.identify_sigma(path[, model=MODEL])``
check SCENE.toml [...] [--set ...] [--toml] [--quiet]
    validate and print scenes
schema [--kind KIND]
    print the field reference (markdown) or a commented default scene of a kind
render RUN_DIR [--step N] [--component sigma_xz] [--radius R] [--out PNG]
    ``mfemcontact.io.render.render_run``: a 3D picture (pyvista, offscreen) of the deformed
    body near the contact at the static point (or step N), coloured by a Cauchy stress

Exit codes: 0 success, 1 a command module is missing, 2 bad input (``InputError``:
``error: <message>`` on stderr, no traceback), 130 interrupted.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path
from typing import Any, Sequence

from .errors import InputError

EXIT_OK, EXIT_MISSING, EXIT_INPUT, EXIT_INTERRUPTED, EXIT_BROKEN_PIPE = 0, 1, 2, 130, 141


class _MissingModule(Exception):
    def __init__(self, message: str):
        super().__init__(message)


def _import(module: str, command: str):
    """Import a command module lazily; a missing module becomes a clear message."""
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        name = exc.name or ""
        if name and (module == name or module.startswith(name + ".")):
            raise _MissingModule(f"`mfemcontact {command}` needs the module {module}, which "
                                 "is not available in this installation") from None
        raise _MissingModule(f"`mfemcontact {command}`: {module} needs the package "
                             f"{name or exc}, which is not installed") from None


def _attr(module: str, attr: str, command: str):
    mod = _import(module, command)
    fn = getattr(mod, attr, None)
    if fn is None:
        raise _MissingModule(f"`mfemcontact {command}` needs {module}.{attr}, which is not "
                             "defined")
    return fn


def _overrides(args) -> dict[str, Any]:
    from .io.scene import _keyspec, parse_override

    out: dict[str, Any] = {}
    for text in getattr(args, "set", None) or []:
        key, value = parse_override(text)
        out[key] = value
    for key in getattr(args, "unset", None) or []:
        _keyspec(key)
        out[key] = None
    return out


def _load(path: str, args):
    from .io.scene import load_scene

    return load_scene(path, overrides=_overrides(args))


def _print_scene(scene, as_toml: bool = False) -> None:
    from .io.scene_text import format_options, scene_to_toml

    print(scene_to_toml(scene, comments=True) if as_toml else format_options(scene))
    for w in scene.warnings():
        print(f"warning: {w}", file=sys.stderr)


def _code(result) -> int:
    return result if isinstance(result, int) and not isinstance(result, bool) else EXIT_OK


# --------------------------------------------------------------------------- commands


def _cmd_check(args) -> int:
    for path in args.scenes:
        scene = _load(path, args)
        if args.quiet:
            print(f"{path}: ok ({scene.name}, kind {scene.kind})")
        else:
            _print_scene(scene, as_toml=args.toml)
    return EXIT_OK


def _cmd_run(args) -> int:
    scene = _load(args.scene, args)
    run_scene = _attr("mfemcontact.runner", "run_scene", "run")
    _print_scene(scene)
    sys.stdout.flush()
    return _code(run_scene(scene, Path(args.out), resume=args.resume))


def _cmd_sweep(args) -> int:
    main = _attr("mfemcontact.sweep", "main", "sweep")
    extra = [flag for flag, on in (("--list", args.list), ("--force", args.force)) if on]
    return _code(main([args.sweep, "--out", args.out, *extra]))


def _cmd_tracers(args) -> int:
    main = _attr("mfemcontact.tracers.cli", "main", "tracers")
    return _code(main(list(args.rest)))


def _positive(flag: str, value: float, unit: str = "") -> float:
    import math

    if not (math.isfinite(value) and value > 0):
        raise InputError(flag, value,
                         "expected a number in (0, inf)" + (f" [{unit}]" if unit else ""))
    return value


def _accepts(fn, name: str) -> bool:
    import inspect

    try:
        params = inspect.signature(fn).parameters.values()
    except (TypeError, ValueError):
        return False
    return any(p.name == name or p.kind is p.VAR_KEYWORD for p in params)


#: default scene of identify-mu (neo-Hookean PDMS cap, pure normal load)
IDENTIFY_MU_SCENE = Path(__file__).resolve().parents[1] / "scenes" / "identify_mu.toml"


def _cmd_identify_mu(args) -> int:
    from .io.scene import default_scene

    load = _positive("--load", args.load, "N")
    area = _positive("--area", args.area, "m^2")
    # options passed on only when given (identify_mu's defaults otherwise)
    extra = {}
    if args.mu0 is not None:
        extra["mu0"] = _positive("--mu0", args.mu0, "Pa")
    if args.mesh_mu is not None:
        extra["mesh_mu"] = _positive("--mesh-mu", args.mesh_mu, "Pa")
    if args.rtol is not None:
        if not (0 < args.rtol <= 0.1):
            raise InputError("--rtol", args.rtol, "expected a number in (0, 0.1]")
        extra["rtol"] = args.rtol
    if args.max_evaluations is not None:
        if args.max_evaluations < 1:
            raise InputError("--max-evaluations", args.max_evaluations,
                             "expected an integer in [1, inf)")
        extra["max_evaluations"] = args.max_evaluations
    if args.area_measure is not None:
        extra["area_measure"] = args.area_measure
    if args.out is not None:
        extra["work_dir"] = Path(args.out)
    if args.scene and args.scene_opt:
        raise InputError("--scene", args.scene_opt,
                         f"give the scene once (also given as {args.scene!r})")
    path = args.scene or args.scene_opt
    over = _overrides(args)
    over["loading.normal_load"] = load
    if path:
        scene = _load(path, argparse.Namespace()).with_overrides(over)
    elif IDENTIFY_MU_SCENE.is_file():
        path = str(IDENTIFY_MU_SCENE)
        scene = _load(path, argparse.Namespace()).with_overrides(over)
    else:
        path = "built-in default contact scene"
        scene = default_scene("contact").with_overrides(over)
    identify_mu = _attr("mfemcontact.identify", "identify_mu", "identify-mu")
    failure = getattr(_import("mfemcontact.identify", "identify-mu"), "IdentificationError", ())
    _print_scene(scene)
    print("Identification (identify-mu): mu such that the model's contact area at the pure "
          "normal load P equals the measured A0; nu held fixed")
    print(f"   scene             = {path}")
    print(f"   --load P          = {load!r} N")
    print(f"   --area A0         = {area!r} m^2")
    print("   --mu0             = " + (f"{extra['mu0']!r} Pa" if "mu0" in extra
                                       else "Hertz estimate from A0 (default)"))
    print("   --mesh-mu         = " + (f"{extra['mesh_mu']!r} Pa" if "mesh_mu" in extra
                                       else f"{scene.material.mu!r} Pa (the scene's mu, default)"))
    print(f"   --area-measure    = {extra.get('area_measure', 'pressure (default)')}")
    print(f"   --rtol            = {extra.get('rtol', '1e-4 (default)')}")
    print(f"   --max-evaluations = {extra.get('max_evaluations', '20 (default)')}")
    print(f"   --out             = {extra.get('work_dir', 'temporary directory (default)')}")
    sys.stdout.flush()
    if _accepts(identify_mu, "log"):
        extra["log"] = lambda line: print("   " + line, flush=True)
    try:
        result = identify_mu(scene, load=load, area=area, **extra)
    except failure as exc:  # a model run failed: say so, no traceback
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except InputError as exc:  # name the command-line option, not the Python argument
        if exc.field in ("load", "area", "mu0", "mesh_mu", "rtol", "max_evaluations"):
            raise InputError("--" + exc.field.replace("_", "-"), exc.value, exc.allowed) from None
        raise
    if isinstance(result, float):
        print(f"mu = {result!r} Pa")
        return EXIT_OK
    if result is not None:
        print(result)
        if getattr(result, "converged", True) is False:
            return 1
    return EXIT_OK


def _cmd_identify_sigma(args) -> int:
    table = Path(args.table)
    if not table.is_file():
        raise InputError("identify-sigma TABLE", str(table), "no such file")
    identify_sigma = _attr("mfemcontact.identify", "identify_sigma", "identify-sigma")
    print("Identification (identify-sigma): sigma = slope of the least-squares line of Q_s "
          "against A_s")
    print(f"   TABLE   = {table}")
    print(f"   --model = {args.model if args.model else 'all rows (default)'}")
    sys.stdout.flush()
    try:
        result = (identify_sigma(table, model=args.model) if args.model
                  else identify_sigma(table))
    except InputError as exc:  # name the command-line option
        if exc.field == "model":
            raise InputError("--model", exc.value, exc.allowed) from None
        raise
    if isinstance(result, float):
        print(f"sigma = {result!r} Pa")
    elif result is not None:
        print(result)
    return EXIT_OK


def _cmd_schema(args) -> int:
    from .io.scene import default_scene
    from .io.scene_text import schema_markdown, scene_to_toml

    if args.kind:
        print(scene_to_toml(default_scene(args.kind), comments=True), end="")
    else:
        print(schema_markdown(), end="")
    return EXIT_OK


def _cmd_render(args) -> int:
    from .io.render import offscreen_problem, render_run

    run_dir = Path(args.run_dir)
    if not (run_dir / "history.csv").is_file():
        raise InputError("RUN_DIR", str(run_dir), "not a run folder (no history.csv)")
    problem = offscreen_problem()
    if problem is not None:
        raise InputError("render", "offscreen", f"cannot render here: {problem}")
    png = render_run(run_dir, step=args.step, component=args.component, out=args.out,
                     radius=args.radius)
    print(png)
    return EXIT_OK


# --------------------------------------------------------------------------- parser


def _add_overrides(p: argparse.ArgumentParser) -> None:
    p.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE", default=[],
                   help="override a scene field (TOML value; repeatable), e.g. "
                        "--set material.nu=0.499 --set effects.friction=none")
    p.add_argument("--unset", action="append", metavar="SECTION.KEY", default=[],
                   help="remove a field given in the scene (back to its default), e.g. "
                        "--unset material.E --set material.mu=6e5")


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    parser = argparse.ArgumentParser(
        prog="mfemcontact",
        description="Finite-strain frictional contact of soft solids with a rigid plane "
                    "(MFEM). Scenes are TOML files; see scenes/README.md.",
        epilog="Exit codes: 0 ok, 1 command module missing, 2 bad input.")
    parser.add_argument("--version", action="version", version=f"mfemcontact {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    p = sub.add_parser("run", help="run a scene", description="Run one scene: print the "
                       "options in effect, then solve and write results to --out.")
    p.add_argument("scene", metavar="SCENE.toml")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument("--resume", action="store_true",
                   help="continue a killed run from DIR/checkpoint.npz (its last converged "
                        "step); starts afresh when there is none; refused for another scene")
    _add_overrides(p)
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser("sweep", help="run a parameter sweep (serial or mpirun -n N)",
                       description="Run the cases of a sweep file, one folder each, over the "
                                   "MPI ranks when started with mpirun (mfemcontact.sweep); "
                                   "finished cases are skipped, interrupted ones resumed.")
    p.add_argument("sweep", metavar="SWEEP.toml")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument("--list", action="store_true", help="print the cases and their state, run nothing")
    p.add_argument("--force", action="store_true",
                   help="run every case afresh (no skipping, no resuming)")
    p.set_defaults(func=_cmd_sweep)

    p = sub.add_parser("tracers", help="tracer analysis of contact images", add_help=False,
                       description="Forwards all arguments to mfemcontact.tracers.cli.")
    p.add_argument("rest", nargs=argparse.REMAINDER)
    p.set_defaults(func=_cmd_tracers)

    p = sub.add_parser("identify-mu", help="identify mu from the contact area at a load",
                       description="Solve the normal-contact model for the shear modulus mu "
                                   "that gives the measured area A0 at the load P (nu held "
                                   "fixed; mfemcontact.identify).")
    p.add_argument("--load", type=float, required=True, metavar="P", help="normal load [N], > 0")
    p.add_argument("--area", type=float, required=True, metavar="A0",
                   help="measured contact area [m^2], > 0")
    p.add_argument("scene", nargs="?", metavar="SCENE.toml",
                   help="scene to start from (same as --scene)")
    p.add_argument("--scene", dest="scene_opt", metavar="SCENE.toml",
                   help="scene to start from (default: scenes/identify_mu.toml, the neo-Hookean "
                        "PDMS cap under pure normal load)")
    p.add_argument("--mu0", type=float, metavar="PA",
                   help="start value of mu [Pa] (default: Hertz estimate from A0)")
    p.add_argument("--mesh-mu", type=float, metavar="PA",
                   help="mu that sizes the refined rim region of the mesh [Pa] (default: the "
                        "scene's mu)")
    p.add_argument("--area-measure", choices=("pressure", "nodal"),
                   help="model area to match: pressure (second moment of the contact "
                        "pressure, continuous in mu; default) or nodal (theory.md section 6 nodal area)")
    p.add_argument("--rtol", type=float, metavar="TOL",
                   help="tolerance on |A/A0 - 1|, in (0, 0.1] (default 1e-4)")
    p.add_argument("--max-evaluations", type=int, metavar="N",
                   help="maximum number of model runs (default 20)")
    p.add_argument("--out", metavar="DIR",
                   help="keep the mesh and the model runs in DIR (default: a temporary directory)")
    _add_overrides(p)
    p.set_defaults(func=_cmd_identify_mu)

    p = sub.add_parser("identify-sigma", help="identify sigma from Q_s against A_s",
                       description="Slope of the best linear fit of static friction Q_s "
                                   "against the contact area A_s (free fit; the fit through "
                                   "the origin is reported too).")
    p.add_argument("table", metavar="TABLE.csv",
                   help="CSV with columns As [m^2] and Qs [N], e.g. results/summary.csv")
    p.add_argument("--model", metavar="MODEL",
                   help="keep only rows whose model column is MODEL (e.g. neohookean)")
    p.set_defaults(func=_cmd_identify_sigma)

    p = sub.add_parser("check", help="validate and print scenes",
                       description="Validate scenes and print every option in effect.")
    p.add_argument("scenes", nargs="+", metavar="SCENE.toml")
    p.add_argument("--toml", action="store_true", help="print the full scene as commented TOML")
    p.add_argument("--quiet", action="store_true", help="print one line per valid scene")
    _add_overrides(p)
    p.set_defaults(func=_cmd_check)

    p = sub.add_parser("schema", help="print the scene field reference",
                       description="Print the reference of all scene fields (markdown), or "
                                   "with --kind a commented default scene of that kind.")
    p.add_argument("--kind", choices=("contact", "halfspace", "block"))
    p.set_defaults(func=_cmd_schema)

    from .fem.fields import STRESS_COMPONENTS

    p = sub.add_parser("render", help="3D picture of a run near the contact (pyvista)",
                       description="Render the deformed body of a finished run near the "
                                   "contact, mesh edges visible, coloured by a Cauchy stress "
                                   "component (offscreen, PNG).")
    p.add_argument("run_dir", metavar="RUN_DIR")
    p.add_argument("--step", type=int, default=None,
                   help="step number of fields/step_NNNN.vtu (default: the static point)")
    p.add_argument("--component", default="sigma_xz", choices=tuple(STRESS_COMPONENTS))
    p.add_argument("--radius", type=float, default=2.5e-3,
                   help="radius [m] of the region drawn around the summit (default 2.5e-3)")
    p.add_argument("--out", default=None, metavar="PNG",
                   help="default RUN_DIR/render_<component>_stepNNNN.png")
    p.set_defaults(func=_cmd_render)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        if argv[:1] == ["tracers"]:  # forward verbatim (argparse would eat "-x" options)
            args = argparse.Namespace(func=_cmd_tracers, rest=argv[1:])
        else:
            args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version, usage errors (argparse exits 2)
        return exc.code if isinstance(exc.code, int) else EXIT_INPUT
    try:
        return args.func(args)
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except _MissingModule as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_MISSING
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # e.g. `mfemcontact check s.toml | head`
        import os

        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_BROKEN_PIPE
