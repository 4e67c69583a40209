"""Parameter sweeps: many scenes, one folder each, spread over MPI ranks.

    mfemcontact sweep SWEEP.toml --out DIR                  # serial
    mpirun -n 4 python -m mfemcontact sweep SWEEP.toml --out DIR
    mfemcontact sweep SWEEP.toml --out DIR --list           # the cases and their state

Sweep file (TOML; paths relative to the sweep file)::

    [sweep]
    description = "..."                      # optional
    base = "../demo_shear.toml"              # default scene of every case
    set = { "output.vtu" = false }           # overrides of every case (optional)
    case_name = "P{loading.normal_load}_{material.model}"   # names of the product cases

    [axes]                                   # optional: the product of these lists
    "loading.normal_load" = [0.27, 2.12]
    "material.model" = ["neo-hookean", "linear"]

    [[case]]                                 # optional: explicit cases, after the product
    name = "nu0.499"                         # folder name (default: the scene file's stem)
    scene = "../demo_shear.toml"             # default: [sweep] base
    set = { "material.nu" = 0.499 }

Override keys are ``section.key`` as for ``run --set`` (quoted in TOML, or as nested
tables).  A case's overrides are [sweep] set, then its axis values, then its own set.
Without ``case_name`` a product case is named ``<key>-<value>_...`` (last part of each key).

Each case runs in ``DIR/<case>/`` through :func:`mfemcontact.runner.run_scene` (history.csv
written step by step, run.json, checkpoints) with the effective scene saved as
``DIR/<case>/scene.toml``.  A case whose run.json says ``ok`` for the same scene (the fields
:func:`mfemcontact.io.checkpoint.scene_fingerprint` covers) is skipped; an interrupted one is
resumed from its checkpoint (a checkpoint of another scene: started afresh).  A case that
fails (bad override, failed step control, any exception) leaves ``DIR/<case>/error.txt`` and
does not stop the others.  At the end rank 0 writes ``DIR/sweep.csv``:
``case, status, action, steps, wall_time, n_unknowns, rank, message`` (status ok | failed |
error; action ran | resumed | skipped; wall_time in s of the run, cumulative over resumes).

MPI: with mpi4py and more than one rank the unfinished cases are dealt round-robin over the
ranks, in file order (rank 0 decides which are unfinished and broadcasts the list); without
mpi4py, or on one rank, they run one after the other.  Threads: with several ranks on a
node, NUMBA_NUM_THREADS, MKL_NUM_THREADS and OMP_NUM_THREADS, unless set, are set per rank to
cores / (ranks on the node), at least 1, before the solver is imported.  Exit code 0 when every case is ok, 1 otherwise,
2 for a bad sweep file.
"""

from __future__ import annotations

import argparse
import csv
import itertools
import json
import os
import re
import sys
import time
import tomllib
import traceback
from dataclasses import dataclass, field
from pathlib import Path

from .errors import InputError

SWEEP_COLUMNS = ["case", "status", "action", "steps", "wall_time", "n_unknowns", "rank", "message"]
THREAD_VARIABLES = ("NUMBA_NUM_THREADS", "MKL_NUM_THREADS", "OMP_NUM_THREADS")
_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._+-]{0,199}$")
_TOP_KEYS = {"sweep", "axes", "case"}
_SWEEP_KEYS = {"description", "base", "set", "case_name"}
_CASE_KEYS = {"name", "scene", "set"}


@dataclass(frozen=True)
class Case:
    """One run of a sweep: a scene file, overrides on it, and the folder name."""

    name: str
    scene: Path
    overrides: dict = field(default_factory=dict)

    def load(self):
        """The validated scene (``InputError`` for a bad file or override)."""
        from .io.scene import load_scene

        return load_scene(self.scene, overrides=self.overrides)


# --------------------------------------------------------------------------- sweep file


def _flatten(table, where: str, prefix: str = "") -> dict:
    """``{"material": {"nu": 0.4}, "loading.normal_load": 1}`` -> dotted keys."""
    if not isinstance(table, dict):
        raise InputError(where, table, "expected a table of section.key = value")
    out = {}
    for k, v in table.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, where, key + "."))
        else:
            out[key] = v
    return out


def _fmt(v) -> str:
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, (list, tuple)):
        return "x".join(_fmt(e) for e in v)
    return str(v)


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9._+-]", "_", name)


def _check_keys(table: dict, allowed: set, where: str) -> None:
    for k in table:
        if k not in allowed:
            raise InputError(f"{where}.{k}" if where else k, table[k],
                             "unknown key; expected one of " + ", ".join(sorted(allowed)))


def _scene_path(base_dir: Path, value, where: str) -> Path:
    if not isinstance(value, str) or not value:
        raise InputError(where, value, "expected the path of a scene file (relative to the "
                         "sweep file)")
    return (base_dir / os.path.expanduser(value)).resolve()


def load_sweep(path) -> list[Case]:
    """The cases of a sweep file, in order (``InputError`` for a bad file)."""
    path = Path(path)
    try:
        d = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError("sweep file", str(path), "no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError("sweep file", str(path), f"cannot be read ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError("sweep file", str(path), f"invalid TOML: {exc}") from None
    _check_keys(d, _TOP_KEYS, "")
    here = path.resolve().parent
    head = d.get("sweep", {})
    if not isinstance(head, dict):
        raise InputError("sweep", head, "expected a table [sweep]")
    _check_keys(head, _SWEEP_KEYS, "sweep")
    base = _scene_path(here, head["base"], "sweep.base") if "base" in head else None
    common = _flatten(head.get("set", {}), "sweep.set")
    cases: list[Case] = []

    axes = _flatten(d.get("axes", {}), "axes")
    if axes:
        if base is None:
            raise InputError("sweep.base", None, "a sweep with [axes] needs a base scene")
        for k, v in axes.items():
            if not isinstance(v, list) or not v:
                raise InputError(f"axes.{k}", v, "expected a non-empty list of values")
        template = head.get("case_name")
        keys = list(axes)
        for values in itertools.product(*(axes[k] for k in keys)):
            over = {**common, **dict(zip(keys, values))}
            if template is None:
                name = "_".join(f"{k.rsplit('.', 1)[-1]}-{_fmt(v)}" for k, v in zip(keys, values))
            else:
                def sub(m, over=over):
                    if m.group(1) not in over:
                        raise InputError("sweep.case_name", template,
                                         f"{{{m.group(1)}}} is neither an axis nor a set key")
                    return _fmt(over[m.group(1)])

                name = re.sub(r"\{([^{}]+)\}", sub, str(template))
            cases.append(Case(_safe(name), base, over))

    explicit = d.get("case", [])
    if not isinstance(explicit, list):
        raise InputError("case", explicit, "expected an array of tables [[case]]")
    for i, c in enumerate(explicit):
        where = f"case[{i}]"
        if not isinstance(c, dict):
            raise InputError(where, c, "expected a table [[case]]")
        _check_keys(c, _CASE_KEYS, where)
        scene = _scene_path(here, c["scene"], f"{where}.scene") if "scene" in c else base
        if scene is None:
            raise InputError(f"{where}.scene", None, "no scene and no [sweep] base")
        name = c.get("name", scene.stem)
        if not isinstance(name, str) or not _NAME_RE.match(name):
            raise InputError(f"{where}.name", name, "a folder name: letters, digits, . _ + -")
        cases.append(Case(name, scene, {**common, **_flatten(c.get("set", {}), f"{where}.set")}))

    if not cases:
        raise InputError("sweep file", str(path), "no cases: give [axes] or [[case]] tables")
    seen = set()
    for c in cases:
        if not _NAME_RE.match(c.name):
            raise InputError("case name", c.name, "a folder name: letters, digits, . _ + -")
        if c.name in seen:
            raise InputError("case name", c.name, "used twice; case names must be unique")
        seen.add(c.name)
    return cases


# --------------------------------------------------------------------------- one case


def _run_info(folder: Path) -> dict | None:
    try:
        return json.loads((folder / "run.json").read_text())
    except (OSError, ValueError):
        return None


def finished(case: Case, folder: Path) -> bool:
    """run.json says ok, for the same scene as the case's."""
    from .io.checkpoint import same_scene

    info = _run_info(folder)
    if not info or info.get("status") != "ok" or "scene" not in info:
        return False
    try:
        return same_scene(info["scene"], case.load())
    except InputError:
        return False


def _row(case: Case, status: str, action: str, info: dict | None, wall: float, rank: int,
         message: str = "") -> dict:
    info = info or {}
    return dict(case=case.name, status=status, action=action, steps=info.get("n_steps", ""),
                wall_time=info.get("wall_time", wall), n_unknowns=info.get("n_unknowns", ""),
                rank=rank, message=message.splitlines()[0][:300] if message else "")


def run_case(case: Case, out: Path, rank: int = 0, force: bool = False, log=print) -> dict:
    """Run (or skip, or resume) one case in ``out/<case>``; never raises for a failing case."""
    from .io import checkpoint

    folder = Path(out) / case.name
    t0 = time.perf_counter()
    if not force and finished(case, folder):
        return _row(case, "ok", "skipped", _run_info(folder), 0.0, rank)
    folder.mkdir(parents=True, exist_ok=True)
    err = folder / "error.txt"
    err.unlink(missing_ok=True)
    action = "ran"
    try:
        scene = case.load()
        (folder / "scene.toml").write_text(scene.to_toml())
        ck = folder / checkpoint.FILENAME
        resume = False
        if ck.exists() and not force:
            try:
                checkpoint.check_scene(checkpoint.read(ck), scene, ck)
                resume = True
            except InputError as exc:
                log(f"{case.name}: not resumed, starting afresh ({exc})")
        from .runner import run_scene

        action = "resumed" if resume else "ran"
        if not resume:  # a stale run.json must not be taken for this run's
            (folder / "run.json").unlink(missing_ok=True)
        code = run_scene(scene, folder, resume=resume, progress=False)
        info = _run_info(folder)
        if info is None:  # kinds whose runner writes no run.json (halfspace): the sweep does
            from .io.output import write_run_json

            info = dict(status="ok" if code == 0 else f"failed: exit code {code}",
                        wall_time=time.perf_counter() - t0)
            write_run_json(folder, scene.to_dict(), info)
        status = str(info.get("status"))
        if status == "ok":
            return _row(case, "ok", action, info, time.perf_counter() - t0, rank)
        err.write_text(status + "\n")
        return _row(case, "failed", action, info, time.perf_counter() - t0, rank, status)
    except Exception as exc:  # recorded; the other cases go on
        text = f"{type(exc).__name__}: {exc}"
        err.write_text(text + "\n\n" + traceback.format_exc())
        return _row(case, "error", action, None, time.perf_counter() - t0, rank, text)


# --------------------------------------------------------------------------- MPI, threads


def _communicator():
    """COMM_WORLD when mpi4py is importable and MPI starts, else None (serial)."""
    try:
        from mpi4py import MPI
    except Exception:  # not installed, or the MPI library cannot be loaded
        return None
    return MPI.COMM_WORLD


def _ranks_on_node(comm) -> int:
    if comm is None or comm.Get_size() == 1:
        return 1
    from mpi4py import MPI

    node = comm.Split_type(MPI.COMM_TYPE_SHARED)
    n = node.Get_size()
    node.Free()
    return n


def thread_defaults(ranks_on_node: int) -> dict:
    """With several ranks on the node, set the thread variables not given to
    cores // ranks_on_node (>= 1); returns the variables that are set."""
    if ranks_on_node <= 1:  # one process: the libraries' own defaults (all cores)
        return {var: os.environ[var] for var in THREAD_VARIABLES if var in os.environ}
    cores = os.cpu_count() or 1
    try:
        cores = min(cores, len(os.sched_getaffinity(0)) * ranks_on_node)
    except AttributeError:  # pragma: no cover - not Linux
        pass
    per = max(1, cores // max(1, ranks_on_node))
    for var in THREAD_VARIABLES:
        os.environ.setdefault(var, str(per))
    return {var: os.environ[var] for var in THREAD_VARIABLES}


def wait_for_all(comm, interval: float = 0.2) -> None:
    """A barrier that sleeps: a rank done early must not busy-poll a core that the ranks
    still computing need (MPI's blocking collectives spin)."""
    req = comm.Ibarrier()
    while not req.Test():
        time.sleep(interval)


def write_table(path: Path, rows: list[dict]) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=SWEEP_COLUMNS)
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    os.replace(tmp, path)


# --------------------------------------------------------------------------- entry point


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="mfemcontact sweep", description=__doc__.split("\n\n")[0])
    p.add_argument("sweep", metavar="SWEEP.toml")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument("--list", action="store_true", help="print the cases and their state, run nothing")
    p.add_argument("--force", action="store_true",
                   help="run every case afresh (no skipping, no resuming)")
    return p


def _sweep(args, comm, log) -> int:
    rank = comm.Get_rank() if comm is not None else 0
    size = comm.Get_size() if comm is not None else 1
    out = Path(args.out)
    error = None
    cases = []
    pending = None
    if rank == 0:
        try:
            cases = load_sweep(args.sweep)
            pending = [i for i, c in enumerate(cases)
                       if args.force or not finished(c, out / c.name)]
        except InputError as exc:
            error = str(exc)
    if size > 1:
        error, cases, pending = comm.bcast((error, cases, pending), root=0)
    if error is not None:
        if rank == 0:
            print(f"error: {error}", file=sys.stderr)
        return 2
    if args.list:
        if rank == 0:
            for i, c in enumerate(cases):
                state = "to run" if i in pending else "done"
                over = ", ".join(f"{k}={v!r}" for k, v in c.overrides.items())
                print(f"{c.name}: {state}; {c.scene}" + (f" with {over}" if over else ""))
        return 0
    out.mkdir(parents=True, exist_ok=True)
    mine = pending[rank::size]
    if rank == 0:
        log(f"sweep {args.sweep}: {len(cases)} cases, {len(cases) - len(pending)} done already, "
            f"{len(pending)} to run on {size} rank(s)")
    rows = {}
    for i, c in enumerate(cases):
        if i not in pending and rank == 0:
            rows[i] = run_case(c, out, rank=rank, log=log)  # skipped: reads its run.json
    for i in mine:
        t0 = time.perf_counter()
        log(f"{cases[i].name}: start")
        rows[i] = r = run_case(cases[i], out, rank=rank, force=args.force, log=log)
        log(f"{cases[i].name}: {r['status']} ({r['action']}, {r['steps']} steps, "
            f"{time.perf_counter() - t0:.1f} s)" + (f": {r['message']}" if r["message"] else ""))
    if size > 1:
        wait_for_all(comm)
        parts = comm.gather(rows, root=0)
        if rank == 0:
            rows = {k: v for part in parts for k, v in part.items()}
    code = 0
    if rank == 0:
        table = [rows[i] for i in range(len(cases))]
        write_table(out / "sweep.csv", table)
        bad = [r["case"] for r in table if r["status"] != "ok"]
        log(f"sweep done: {len(table) - len(bad)} ok, {len(bad)} not ok"
            + (f" ({', '.join(bad)})" if bad else "") + f"; table {out / 'sweep.csv'}")
        code = 1 if bad else 0
    if size > 1:
        code = comm.bcast(code, root=0)
    return code


def main(argv=None) -> int:
    """``mfemcontact sweep SWEEP.toml --out DIR [--list] [--force]``; returns the exit code."""
    try:
        args = _parser().parse_args(argv)
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else 2
    comm = _communicator()
    size = comm.Get_size() if comm is not None else 1
    rank = comm.Get_rank() if comm is not None else 0
    local = _ranks_on_node(comm)  # collective: every rank calls it, once
    threads = thread_defaults(local)
    prefix = f"[rank {rank}/{size}] " if size > 1 else ""

    def log(msg: str) -> None:
        print(prefix + msg, flush=True)

    if rank == 0 and not args.list and threads:
        log("threads per rank: " + ", ".join(f"{k}={v}" for k, v in threads.items()))
        n = max((int(v) for v in threads.values() if v.isdigit()), default=1)
        if n * local > (os.cpu_count() or 1):
            log(f"warning: {local} ranks x {n} threads exceed the {os.cpu_count()} cores of "
                "this node (set NUMBA_NUM_THREADS, MKL_NUM_THREADS, OMP_NUM_THREADS)")
    try:
        return _sweep(args, comm, log)
    except Exception:  # a bug outside the per-case guard: do not leave the other ranks waiting
        traceback.print_exc()
        if size > 1:
            comm.Abort(1)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
