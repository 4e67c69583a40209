"""Run outputs: ``history.csv`` written one row per converged step (flushed), and ``run.json``."""

from __future__ import annotations

import csv
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

HISTORY_COLUMNS = ["t", "d", "Q", "P", "w", "A", "n_contact", "n_stick", "n_slip", "newton_its",
                   "phase", "dt", "cutbacks", "P_contact", "Q_y", "l_par", "l_perp", "lift", "lay",
                   "dil", "comp", "total", "global_lift", "wall_time", "n_zone"]
#: n_zone: contact nodes in the stick zone of the shear (stuck at every shear step so far,
#: followed across adaptions; NaN in the normal loading), summary.stick_zone_release
#: the linear solver's share of each row's step, cut-back attempts included (Stepper.step_cost):
#: seconds in the linear solves (linear_s) and of them in factorisations (factor_s), the number
#: of factorisations and of Krylov iterations; empty for histories of older versions
LINEAR_COST_COLUMNS = ["linear_s", "factor_s", "factorisations", "krylov_its"]
#: area_lag: the model error of a step solved with the committed state's tributary areas
#: (problems.friction_bound.area_lag; 0 for an exact step, empty for older histories);
#: Q_lag: its signed part in Q (friction_bound.q_lag; 0 for an exact step)
HISTORY_COLUMNS = HISTORY_COLUMNS + LINEAR_COST_COLUMNS + ["area_lag", "Q_lag"]


def versions() -> dict:
    import mfem
    import numba
    import numpy
    import scipy

    from .. import __version__
    return {"mfemcontact": __version__, "mfem": getattr(mfem, "__version__", "?"),
            "numpy": numpy.__version__, "scipy": scipy.__version__, "numba": numba.__version__,
            "python": platform.python_version()}


class HistoryWriter:
    """Appends rows to ``out/history.csv``; every row is flushed to disk when written.

    ``append=True`` continues an existing file (a resumed run): its header must be
    ``columns``, and a file that does not exist yet is started with the header.  Cut the
    file to a known number of rows first with :func:`truncate_history`.
    """

    def __init__(self, out_dir: Path, columns=HISTORY_COLUMNS, append: bool = False):
        self.path = Path(out_dir) / "history.csv"
        self.columns = list(columns)
        exists = self.path.exists() and append
        if exists:
            with open(self.path, newline="") as fh:
                header = next(csv.reader(fh), None)
            if header is None:
                exists = False  # empty file: start it again
            elif len(header) < len(self.columns) and header == self.columns[:len(header)]:
                _add_columns(self.path, self.columns[len(header):])  # a history of an older version
            elif header != self.columns:
                raise ValueError(f"{self.path}: cannot append, its columns {header} are not "
                                 f"{self.columns}")
        self._fh = open(self.path, "a" if exists else "w", newline="")
        self._w = csv.DictWriter(self._fh, fieldnames=self.columns, extrasaction="ignore")
        if not exists:
            self._w.writeheader()
            self._fh.flush()

    def write(self, row: dict) -> None:
        self._w.writerow({k: (f"{v:.12g}" if isinstance(v, float) else v) for k, v in row.items()})
        self._fh.flush()

    def sync(self) -> None:
        """Flush and fsync: the rows written so far survive a crash of the machine too."""
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def close(self) -> None:
        self._fh.close()


def _add_columns(path: Path, columns: list[str]) -> None:
    """Append ``columns`` (empty in every row) to a history file, atomically: the history
    of a run started by an older version, resumed by this one."""
    with open(path, newline="") as fh:
        lines = fh.read().splitlines()
    if not lines:
        return
    extra = "," * len(columns)
    lines = [lines[0] + "," + ",".join(columns)] + [ln + extra for ln in lines[1:]]
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "w", newline="") as fh:
        fh.write("\n".join(lines) + "\n")
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def truncate_history(path: Path, n_rows: int) -> int:
    """Keep the header and the first ``n_rows`` complete rows of a history file.

    Rows after them (and a partial last line left by a kill mid-write) are dropped;
    the file is replaced atomically.  Returns the number of rows dropped.  Raises
    ``ValueError`` when the file holds fewer than ``n_rows`` complete rows.
    """
    path = Path(path)
    with open(path, newline="") as fh:
        lines = fh.readlines()
    keep = lines[:1 + n_rows]
    if len(keep) < 1 + n_rows or not all(ln.endswith("\n") for ln in keep):
        n_have = sum(ln.endswith("\n") for ln in keep) - 1
        raise ValueError(f"{path}: {max(n_have, 0)} complete rows, {n_rows} expected")
    dropped = len(lines) - len(keep)
    if dropped:
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        with open(tmp, "w", newline="") as fh:
            fh.writelines(keep)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    return dropped


def write_table(path: Path, rows: list[dict], columns) -> Path:
    """Write ``rows`` as CSV with ``columns`` (floats to 6 significant digits, missing keys
    empty, other keys ignored); creates the parent folder.  For study tables and benchmarks."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(columns), restval="", extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    return path


def read_history(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    for r in rows:
        for k, v in r.items():
            try:
                r[k] = float(v)
            except (TypeError, ValueError):
                pass
    return rows


def write_run_json(out_dir: Path, scene_dict: dict, info: dict) -> None:
    data = {"scene": scene_dict, "versions": versions(), "written": time.strftime("%Y-%m-%dT%H:%M:%S"),
            **info}
    (Path(out_dir) / "run.json").write_text(json.dumps(data, indent=2, default=str))


def snapshot_lump(ref):
    """The lumping of a surface reference written by :class:`SurfaceSnapshots` (a loaded
    ``reference*.npz``): the CSR map (contact nodes x all surface nodes) whose row i holds
    contact node i's own surface node and the hanging nodes it carries, with their weights."""
    import scipy.sparse as sp

    return sp.csr_matrix((ref["lump_vals"], (ref["lump_rows"], ref["lump_cols"])),
                         shape=(len(ref["primary"]), len(ref["X_all"])))


class SurfaceSnapshots:
    """Per-step state of the candidate contact surface, for maps and the virtual experiment.

    ``out/surface/reference.npz`` (written once): ``X_all`` (n_all, 3) reference
    coordinates of every surface node (hanging ones included), ``face_nodes``
    (nf, m) faces as indices into X_all, ``primary`` (n,) which of them carry
    contact unknowns (the contact nodes), ``lump_rows/lump_cols/lump_vals``
    the map from all surface nodes to contact nodes (hanging-node areas), and
    ``z_plane``.  ``out/surface/step_NNNN.npz`` per converged step: ``t, d,
    plate`` (in-plane plate offset, m), ``x_all`` current coordinates, and per
    contact node ``state`` (0 open, 1 stick, 2 slip, 3 decaying), ``active``,
    ``A`` (m^2), ``lam_N`` (Pa), ``lam_T`` (n, 2) (Pa), ``in0`` (contact at d = 0;
    all false during the normal loading).  Areas are those of the modelled
    (half) body.  On an adapted mesh (rim following, ``version`` K >= 1) the reference
    of that mesh is ``reference_vK.npz`` and its step files add ``mesh_version``,
    ``primary`` and the d = 0 state on that mesh: ``x0_all`` (positions) and ``A0``.
    """

    def __init__(self, out_dir: Path, surface, z_plane: float, version: int = 0):
        self.version = int(version)  # the mesh version (rim following: one per adapted mesh)
        self.extra: dict = {}        # per-step arrays of adapted meshes (primary, x0_all, A0)
        self.folder = Path(out_dir) / "surface"
        self.folder.mkdir(parents=True, exist_ok=True)
        self.nodes_all = surface.all_nodes
        lump = surface.lump
        if lump is None:
            rows = cols = np.arange(surface.n)
            vals = np.ones(surface.n)
        else:
            c = lump.tocoo()
            rows, cols, vals = c.row, c.col, c.data
        self._X = None
        self.reference = dict(face_nodes=surface.face_nodes, primary=surface.primary,
                              lump_rows=rows, lump_cols=cols, lump_vals=vals, z_plane=z_plane)

    def write(self, step: int, X: np.ndarray, u_full: np.ndarray, ev: dict, t: float, d: float,
              plate, in0: np.ndarray | None) -> None:
        """``X`` reference coordinates of all scalar dofs (m), ``u_full`` vdof displacement."""
        if self._X is None:
            self._X = X[self.nodes_all]
            name = "reference.npz" if self.version == 0 else f"reference_v{self.version}.npz"
            np.savez_compressed(self.folder / name, X_all=self._X, **self.reference)
        x_all = self._X + u_full.reshape(-1, 3)[self.nodes_all]
        n = ev["active"].size
        more = dict(mesh_version=self.version, **self.extra) if self.version else {}
        np.savez_compressed(
            self.folder / f"step_{step:04d}.npz", t=t, d=d, plate=np.asarray(plate, float),
            x_all=x_all, state=ev["state"].astype(np.int8), active=ev["active"], A=ev["areas"],
            lam_N=ev["lam_N"], lam_T=ev["lam_T"],
            in0=np.zeros(n, bool) if in0 is None else in0, **more)
