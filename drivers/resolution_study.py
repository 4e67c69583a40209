"""The study at the published mesh resolution and twice finer.

Sample runs:
    python drivers/resolution_study.py --dry-run                 # what each case costs, nothing solved
    python drivers/resolution_study.py --loads 0.27 --max-unknowns 300000
    python drivers/resolution_study.py --cases P0.27_p1_h26um P0.27_p2_h52um
    python drivers/resolution_study.py --table-only              # plot and extrapolation from the table
    python drivers/resolution_study.py --loads 0.27 --step-travel # every shear step V dt = 0.288 h
    python drivers/resolution_study.py --cases P0.27_p1_h9.1um P2.12_p1_h17.5um   # p1x0.7, between
                                                                 # the ladder's levels (certified only)
    python drivers/resolution_study.py --cases P2.12_p1_h17.5um  # beside a running invocation: takes
                                                                 # that case over (each case is locked)

The neo-Hookean study scenes at 0.27 N and 2.12 N, p = 1 with rim elements twice
coarser than, equal to and twice finer than the published ones (26 / 13 / 6.5 um at
0.27 N, 50 / 25 / 12.5 um at 2.12 N; at another load scaled with a_H from 0.27 N),
and p = 2 at twice those element sizes (the same node spacing).  Mesh settings
(:func:`Case.overrides`): ``rim_element_size`` = h; ``rim_nc_levels`` = L with the
graded contact region at h 2^L <= a_H / 2, the largest such L (L <= 6); the levels confined to a surface
layer graded into the depth (``rim_depth_layers`` = 2: two layers of h under the surface,
then one of each coarser size, :func:`mfemcontact.fem.refinement.refine_surface_layer`); the rim
band ``rim_band`` (0.45 a_H at 0.27 N, where the trailing edge lifts nodes down to 0.63 a_H,
0.35 a_H otherwise) at h and the rest of the 1.3 a_H disc at 2 h; ``loading.dt_release``
caps the step near gross sliding so that d_s is bracketed within 0.01 mm (see below).
``--depth-layers 4`` runs the same cases with twice the depth of each level (labels
``_d4``, kept out of the convergence plot): the check that the depth grading does not
carry the answer.

Before running, each case is built and sized (``mfemcontact.costs.memory_check``): rim
element size, candidate contact nodes, unknowns, estimated peak memory; ``--dry-run``
prints only that table.  A case whose twice-coarser sibling already has more than
``--max-build`` unknowns is not built (that would itself take GBs): its unknowns are
predicted as 4 times the sibling's (the refined surface layer, a fixed number of elements
deep, scales as h^-2) and marked "~".

Each run is a child process (mfemcontact.costs.run_case: wall, CPU time and peak memory
from the OS) writing into runs/resolution/<case>; a killed run resumes from its
checkpoint on the next call.  ``results/resolution/table.csv`` gets one row per run as
each run finishes; rows with status "ok" are not run again.  A run whose rim (the nodes
that changed contact state up to the static point) left the rim band gets the status
"rim leaves the band".  The static point is where at most 1 % of the contact nodes stick,
interpolated between the last step above and the first at or below
(mfemcontact.io.summary.release_point); ``ds_err`` is half the bracket.  A second reading,
``ds_zone`` (``ds_zone_err``, ``As_over_A0_zone``, ``Qs_zone``), is where the stick zone of the
shear is gone (the nodes stuck at every shear step: summary.stick_zone_release, from the
surface snapshots), which ignores the nodes that stick again after a separation and so does
not depend on the step near the release.  The zone reading is the study rule (STUDY_READING):
the extrapolation, the convergence plot and the certification use it; the 1 % reading is
extrapolated and certified beside it (column ``reading`` of certification.csv).
The shear steps are by default the step controller's (the scenes' dt_initial 0.15 s up to
dt_max 0.3 s, as the Newton iterations allow), about the same at every h: the limits are those
of the mesh at these steps.  The step's own error grows as h falls (drivers/time_step_study.py:
at 13 um 0.3 against 0.15 s moves A_s/A_0 by 2 %; it goes with V dt / h).  ``--step-travel``
fixes every shear step at V dt = STEP_TRAVEL h (0.075 s at 26 um, 0.0375 s at 13 um; labels
``_dt<dt>``, columns ``shear_dt_s``, ``step_travel``): its sequence is a sequence of its own
(extrapolation, plot and certification per step rule), whose step error stays the same as h
falls; the time-step study's runs at the same dt are the same cases (same folders).
With the surface layer the refined volume scales as h^-2: the published resolution is
about 150k unknowns (p = 1), twice finer about 550k (12 GB); p = 2 at twice finer (about
1M unknowns, 40 GB estimated) does not fit in 24 GB (results/resolution/sizes.csv).
The convergence plot ``results/resolution/convergence.png`` (A_s/A_0 and Q_s against the
node spacing, p = 1 and p = 2, both loads) gives the observed rates and Richardson
extrapolations (mfemcontact.richardson), also printed; ``results/resolution/cost.png`` what
that accuracy costs: each run's worst deviation from the limit against its CPU time.
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import sys
from dataclasses import dataclass, replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

COLUMNS = ["load_N", "model", "order", "h_rim_um", "node_spacing_um", "n_unknowns", "n_contact_nodes",
           "As_over_A0", "Qs", "ds", "lpar_over_lperp_s", "lift", "lay", "dil", "comp", "global_lift", "steps",
           "newton_its", "wall_s", "cpu_s", "peak_MB", "status", "ds_err", "case", "depth_layers",
           "bulk_levels", "ds_zone", "ds_zone_err", "As_over_A0_zone", "Qs_zone", "As_enclosed_over_A0_zone",
           "shear_dt_s", "step_travel", "note"]
#: p = 1 rim element sizes (m): twice coarser than, equal to, twice finer than the published ones
P1_SIZES = {0.27: (26e-6, 13e-6, 6.5e-6), 2.12: (50e-6, 25e-6, 12.5e-6)}
BAND = {0.27: 0.45, 0.55: 0.45}  # rim_band half-width / a_H; 0.35 at the other loads
DEFAULT_BAND = 0.35
MAX_NC_LEVELS = 6       # hanging-node levels: base contact region at h 2^L ~ a_H / 2
DEPTH_LAYERS = 2        # rim_depth_layers: each level about two of its elements deep
BULK_LEVELS = 2         # rim_bulk_levels: the bulk under the contact at h 2^(L-2) ~ a_H / 8
DT_RELEASE = 0.05       # s: step cap near gross sliding (V dt = 5 um at 0.1 mm/s)
#: the shear-step rule (``--step-travel``): every shear step moves the plate by this fraction of
#: the rim element size h, V dt = STEP_TRAVEL h: 0.075 s at 26 um, 0.0375 s at 13 um, 0.01875 s
#: at 6.5 um (0.27 N; 0.144 / 0.072 / 0.036 s at 50 / 25 / 12.5 um, 2.12 N).  The step's error
#: goes with V dt / h (drivers/time_step_study.py, theory.md section 4.2): at a fixed travel per
#: element it stays the same as h falls, and at this one A(d) before the detachment zone is
#: within 0.1 % of the limit in dt at 26 um
STEP_TRAVEL = 0.075 * 1e-4 / 26e-6
MAX_TRAVEL = 5.0  # the largest --step-travel accepted (V dt / h)
#: m of travel after gross sliding, then stop: the study reads the static point and nothing
#: after it (the scenes go on for 0.1 mm, 20 capped steps more; a run may be resumed with
#: another end, mfemcontact.io.checkpoint.RUN_END_FIELDS)
STOP_AFTER = 0.02e-3
#: gross sliding once at most 1 % of the nodes in contact stick: from 26 um on, a patch near the
#: leading edge re-sticks and releases again (n_stick breathing between 0.2 and 5 % of the
#: contact nodes over 0.03-0.04 mm of travel at 13 um), so "no sticking node" is reached late,
#: at a travel that depends on the mesh, or not at all
STICK_FRACTION = 0.01
#: what ends a run (loading.gross_sliding): the stick zone gone, the study reading (below), and
#: STOP_AFTER beyond it.  At 6.5 um 250-1000 nodes near the leading edge kept re-sticking, more
#: than 1 % of the contact nodes, so the 1 % rule may never end a run there; it is read when it
#: is met before the stop (the rows of the runs finished before ended on it)
GROSS_SLIDING = "stick_zone"
MODEL = "neohookean"
#: the two readings of the static point, as table columns per quantity: "zone" (the stick zone
#: of the shear is gone; does not depend on the step near the release nor on the re-sticking of
#: the detachment zone, results/resolution/static_point_checks.csv) is the study rule of the
#: extrapolation and the certification; "stick_1pct" (at most 1 % of the contact nodes stick)
#: is kept beside it
READINGS = {"zone": {"As_over_A0": "As_over_A0_zone", "Qs": "Qs_zone", "ds": "ds_zone"},
            "stick_1pct": {"As_over_A0": "As_over_A0", "Qs": "Qs", "ds": "ds"}}
STUDY_READING = "zone"


def reading_value(row: dict, quantity: str, reading: str = STUDY_READING) -> float:
    """The value of ``quantity`` (As_over_A0, Qs, ds) of a table row in the given reading; NaN
    where the row has none (a run without surface snapshots has no stick-zone reading)."""
    v = row.get(READINGS[reading][quantity])
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def study_scene(load: float) -> Path:
    return ROOT / "scenes" / f"sphere_shear_P{load:g}_neohookean.toml"


@dataclass(frozen=True)
class Case:
    """One run: load (N), element order, rim element size h (m), Hertz radius a_H (m), and the
    layers of rim-size elements under the surface (``rim_depth_layers``), the bulk levels, and
    ``dt`` (s): every shear step fixed at dt (0: the step controller's steps, the scenes'
    dt_initial 0.15 s up to dt_max 0.3 s)."""

    load: float
    order: int
    h: float
    aH: float
    depth: int = DEPTH_LAYERS
    bulk: int = BULK_LEVELS
    dt: float = 0.0

    @property
    def label(self) -> str:
        tail = ("" if self.depth == DEPTH_LAYERS else f"_d{self.depth}") + \
            ("" if self.bulk == BULK_LEVELS else f"_b{self.bulk}") + (f"_dt{self.dt:g}" if self.dt else "")
        return f"P{self.load:g}_p{self.order}_h{self.h * 1e6:g}um{tail}"

    def step_travel(self, velocity: float = 1e-4) -> float:
        """V dt / h of the shear steps (plate travel per step in rim elements); NaN for the
        controller's steps.  velocity: V, m/s (the study scenes' 0.1 mm/s)."""
        return velocity * self.dt / self.h if self.dt else math.nan

    @property
    def node_spacing(self) -> float:
        return self.h / self.order

    @property
    def nc_levels(self) -> int:
        # the largest L with h 2^L <= a_H / 2: log2(a_H / 2h) of the ladder's sizes is 0.15-0.2
        # above an integer (L is also the nearest integer there); a size between two levels
        # keeps the ladder's contact-region elements or finer (p1x0.7 at 2.12 N would get base
        # elements of 1.1 mm, which the cap mesh's rim spacing cuts down to the twice-finer mesh's)
        return int(min(MAX_NC_LEVELS, max(1, math.floor(math.log2(0.5 * self.aH / self.h) + 1e-9))))

    @property
    def bulk_levels(self) -> int:
        """rim_bulk_levels: the bulk under the disc at the node spacing of p = 1's a_H / 8
        (one level fewer at p = 2, whose elements are twice as large)."""
        return int(min(max(0, self.bulk - (self.order - 1)), self.nc_levels))

    def overrides(self) -> dict:
        over = {"discretisation.rim_element_size": self.h, "discretisation.rim_nc_levels": self.nc_levels,
                "discretisation.rim_band": BAND.get(self.load, DEFAULT_BAND),
                "discretisation.rim_depth_layers": self.depth,
                "discretisation.rim_bulk_levels": self.bulk_levels,
                "discretisation.order": self.order,
                "discretisation.locking": "fbar" if self.order == 1 else "none"}
        if DT_RELEASE:
            over["loading.dt_release"] = DT_RELEASE
        if self.dt:  # every shear step dt; near the release the cap or dt if shorter
            over.update({"loading.dt_max": self.dt, "loading.dt_initial": self.dt,
                         "loading.dt_release": min(DT_RELEASE or self.dt, self.dt)})
        over["loading.static_stick_fraction"] = STICK_FRACTION
        over["loading.gross_sliding"] = GROSS_SLIDING
        over["loading.stop_after_gross_sliding"] = STOP_AFTER
        return over

    def key(self) -> tuple:
        return (round(self.load, 6), MODEL, self.order, round(self.h * 1e6, 3), self.depth, self.bulk,
                round(self.dt, 6))


def rule_dt(h: float, travel: float | None, velocity: float) -> float:
    """The fixed shear step (s) of rim element size h (m) at ``travel`` = V dt / h (6
    significant digits, as in the case label); 0 (the controller) for ``travel`` None."""
    return float(f"{travel * h / velocity:.6g}") if travel else 0.0


def cases(loads, depth: int = DEPTH_LAYERS, bulk: int = BULK_LEVELS, travel: float | None = None) -> list[Case]:
    """p = 1 at the three sizes, p = 2 at twice each, per load (coarse to fine); ``travel``:
    every shear step at V dt = travel h (:data:`STEP_TRAVEL`, :func:`rule_dt`; the same travel
    per node spacing at p = 2 is twice h's), None: the step controller's steps."""
    from mfemcontact.io.scene import load_scene

    out = []
    a_ref = load_scene(study_scene(0.27)).hertz_radius
    for load in loads:
        scene = load_scene(study_scene(load))
        aH, V = scene.hertz_radius, scene.loading.shear_velocity
        sizes = P1_SIZES.get(load) or tuple(h * aH / a_ref for h in P1_SIZES[0.27])
        for order in (1, 2):
            for h in sizes:
                he = round(h * order * 1e8) * 1e-8
                out.append(Case(load, order, he, aH, depth, bulk, rule_dt(he / order, travel, V)))
    return out


#: the node spacings of the convergence sequences, relative to the published one
LADDER = (2.0, 1.0, 0.5)
#: settings between the ladder's levels (order, node spacing / published): not part of a
#: sequence (the extrapolation uses the ladder only), certified against its limits.  p = 1 at
#: 0.7 x the published size, the cheaper candidate the deviations of p1x1 and p1x0.5 suggested
#: (interpolated at their rates, 0.4-0.7 % off at 2.8 x p1x1's CPU): measured, it is no closer
#: than p1x1 (0.82 / 0.77 % at 0.27 N, 0.68 / 1.03 % at 2.12 N on A_s/A_0 / Q_s), not within
INTERMEDIATE = ((1, 0.7),)
#: the study settings a case can be run at, by name: (order, node spacing / published);
#: drivers/sphere_study.py --mesh takes these names
SETTINGS = {f"p{o}x{f:g}": (o, f) for o in (1, 2) for f in LADDER if not (o == 2 and f == 0.5)}
SETTINGS.update({f"p{o}x{f:g}": (o, f) for o, f in INTERMEDIATE})


def setting_case(load: float, setting: str, depth: int = DEPTH_LAYERS, bulk: int = BULK_LEVELS,
                 travel: float | None = None, dt: float = 0.0) -> Case:
    """The case of ``load`` at a named setting (SETTINGS): node spacing ``f`` times the
    published one of that load (P1_SIZES; at another load scaled with a_H from 0.27 N, as in
    :func:`cases`), element size ``order`` times the spacing; ``travel`` as in :func:`cases`,
    or ``dt`` (s): every shear step fixed at dt at every load (the time-step study's runs,
    drivers/time_step_study.py, are these cases)."""
    from dataclasses import replace

    if dt and travel is not None:
        raise ValueError("setting_case: a step rule (travel) or a fixed step (dt), not both")
    order, f = SETTINGS[setting]
    three = sorted((c for c in cases([load], depth, bulk, travel) if c.order == order),
                   key=lambda c: c.node_spacing)
    if f in LADDER:
        case = three[{0.5: 0, 1.0: 1, 2.0: 2}[f]]  # twice finer, published, twice coarser
    else:  # between the levels: f x the published size, rounded as the ladder's (cases)
        pub = three[1]
        he = round(f * pub.h * 1e8) * 1e-8
        from mfemcontact.io.scene import load_scene

        V = load_scene(study_scene(load)).loading.shear_velocity
        case = replace(pub, h=he, dt=rule_dt(he / order, travel, V))
    return replace(case, dt=dt) if dt else case


def intermediate_cases(loads, depth: int = DEPTH_LAYERS, bulk: int = BULK_LEVELS,
                       travel: float | None = None) -> list[Case]:
    """The INTERMEDIATE settings' cases at the loads with a published size (P1_SIZES)."""
    return [setting_case(load, f"p{o}x{f:g}", depth, bulk, travel)
            for load in loads if load in P1_SIZES for o, f in INTERMEDIATE]


def spacing_ratio(r: dict) -> float:
    """A table row's node spacing over the published one of its load (3 digits); NaN at a load
    without a published size."""
    load = float(r["load_N"])
    if load not in P1_SIZES:
        return math.nan
    return round(float(r["node_spacing_um"]) * 1e-6 / P1_SIZES[load][1], 3)


def _blank(value) -> bool:
    """Is a table cell empty or missing (None, "", NaN)?"""
    return value in (None, "") or (isinstance(value, float) and math.isnan(value))


def _int_or(value, default: int) -> int:
    """A table cell as an int; an empty or missing cell is ``default``."""
    return default if _blank(value) else int(float(value))


def row_key(r: dict) -> tuple:
    # rows from before the bulk levels have none (0); rows without a fixed shear step, 0
    return (round(float(r["load_N"]), 6), str(r["model"]), int(float(r["order"])), round(float(r["h_rim_um"]), 3),
            _int_or(r.get("depth_layers"), DEPTH_LAYERS), _int_or(r.get("bulk_levels"), 0), _step_of(r))


def _step_of(r: dict) -> float:
    """The fixed shear step of a table row, s (0: the controller's)."""
    v = r.get("shear_dt_s")
    return 0.0 if _blank(v) else round(float(v), 6)


def step_rule(r: dict) -> float:
    """The step rule of a table row: its V dt / h rounded to 3 digits (the rows of one
    ``--step-travel`` sequence share it), 0.0 for the controller's steps."""
    v = r.get("step_travel")
    return 0.0 if _blank(v) or not _step_of(r) else round(float(v), 3)


def read_table(path: Path) -> list[dict]:
    from mfemcontact.io.output import read_history

    return read_history(path) if Path(path).exists() else []


def upsert(path: Path, row: dict) -> list[dict]:
    """Write ``row`` into the table (replacing the row of the same case); returns the table.
    The read-modify-write holds ``<table>.lock``: two invocations ending runs together keep
    both rows."""
    from filelock import FileLock

    from mfemcontact.io.output import write_table

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with FileLock(str(path) + ".lock"):
        rows = [r for r in read_table(path) if row_key(r) != row_key(row)] + [row]
        rows.sort(key=row_key)
        write_table(path, rows, COLUMNS)
    return rows


def finished(rows: list[dict]) -> set:
    return {row_key(r) for r in rows if r.get("status") == "ok"}


def size_case(case: Case) -> dict:
    """Build the case's problem and size it (costs.memory_check, which never refuses here); no solve."""
    from mfemcontact.costs import available_mb, memory_check
    from mfemcontact.runner import build_contact_problem
    from mfemcontact.io.scene import load_scene

    scene = load_scene(study_scene(case.load)).with_overrides(case.overrides())
    prob = build_contact_problem(scene)
    info = memory_check(scene, prob, margin=math.inf)
    info["fits"] = info["estimated_peak_MB"] <= 0.9 * available_mb()
    info["overrides"] = case.overrides()  # what the size is of (size_table's cache)
    return info


def predicted(case: Case, coarser: dict) -> dict:
    """Sizes of a case not built: 4 x the unknowns and the contact nodes of the twice-coarser one
    (the refined surface layer, a fixed number of elements deep, scales as h^-2)."""
    from mfemcontact.costs import available_mb, estimate_peak_mb

    n = 4 * int(coarser["n_unknowns"])
    est = estimate_peak_mb(n, case.order, "condensed", "layer")
    return dict(n_unknowns=n, n_contact_nodes=4 * int(coarser["n_contact_nodes"]), rim_element_um=math.nan,
                estimated_peak_MB=est, predicted=True, fits=est <= 0.9 * available_mb())


def size_table(todo: list[Case], max_build: int, runs: Path | None = None) -> dict:
    """{label: sizes} of the cases, printed as they come, coarse to fine per (load, order).

    A case is built (in a child process, so that its memory goes back to the system)
    unless its twice-coarser sibling has more than ``max_build`` unknowns or is itself
    predicted: then :func:`predicted`.  The coarser siblings of a selected case are sized
    (not printed) first.  Built sizes are kept in runs/<case>/size.json with the overrides they are of
    (built again when those change)."""
    sizes = {}
    mesh = {c.label: replace(c, dt=0.0).label for c in todo}  # the step does not change the size
    chosen = set(mesh.values())
    chain = sorted({s for c in todo for s in cases([c.load], c.depth, c.bulk) if s.order == c.order and s.h >= c.h - 1e-12}
                   | {replace(c, dt=0.0) for c in todo},  # with a setting between the ladder's levels
                   key=lambda c: (c.load, c.order, -c.h))
    for c in chain:
        cache = runs / c.label / "size.json" if runs else None
        coarser = sizes.get(Case(c.load, c.order, round(2 * c.h * 1e8) * 1e-8, c.aH, c.depth, c.bulk).label)
        kept = json.loads(cache.read_text()) if cache is not None and cache.exists() else None
        if kept is not None and kept.get("overrides", c.overrides()) != c.overrides():
            kept = None  # built with other mesh settings (a changed rule): build again
        if kept is not None:
            sizes[c.label] = kept
        elif coarser is not None and (coarser.get("predicted") or coarser["n_unknowns"] > max_build):
            sizes[c.label] = predicted(c, coarser)
        else:
            sizes[c.label] = size_in_child(c)
            if cache is not None:
                cache.parent.mkdir(parents=True, exist_ok=True)
                cache.write_text(json.dumps(sizes[c.label], indent=1))
        if c.label in chosen:
            print_size(c, sizes[c.label])
    for label, m in mesh.items():
        sizes[label] = sizes[m]
    return sizes


def size_in_child(case: Case) -> dict:
    """:func:`size_case` in a child process (``--size-json``)."""
    import subprocess
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "size.json"
        cmd = [sys.executable, __file__, "--loads", f"{case.load:g}", "--cases", case.label, "--size-json", str(path),
               "--depth-layers", str(case.depth), "--bulk-levels", str(case.bulk)]
        done = subprocess.run(cmd, capture_output=True, text=True)
        if done.returncode != 0 or not path.exists():
            raise RuntimeError(f"sizing {case.label} failed: {done.stderr.strip().splitlines()[-1:]}")
        return json.loads(path.read_text())


def print_size(c: Case, s: dict) -> None:
    mark = "~" if s.get("predicted") else " "
    rim = s.get("rim_element_um", math.nan)
    print(f"{c.label:22s} p={c.order} h={c.h * 1e6:6.1f} um  spacing={c.node_spacing * 1e6:5.1f} um  "
          f"L={c.nc_levels}  rim(min)={rim:6.1f} um  contact nodes {mark}{s['n_contact_nodes']:>8d}  "
          f"unknowns {mark}{s['n_unknowns']:>9d}  est. peak {mark}{s['estimated_peak_MB'] / 1024:6.1f} GB"
          + ("" if s.get("fits", True) else "  DOES NOT FIT"), flush=True)


SIZE_COLUMNS = ["case", "load_N", "order", "h_rim_um", "node_spacing_um", "rim_nc_levels", "rim_band",
                "smallest_contact_element_um", "n_contact_nodes", "n_unknowns", "estimated_peak_MB", "predicted",
                "fits", "depth_layers", "bulk_levels"]


def write_sizes(todo: list[Case], sizes: dict, path: Path) -> None:
    """The dry-run table (``--dry-run``): one row per case, predicted sizes marked."""
    from mfemcontact.io.output import write_table

    rows = []
    for c in todo:
        s, o = sizes[c.label], c.overrides()
        rows.append(dict(case=c.label, load_N=c.load, order=c.order, h_rim_um=round(c.h * 1e6, 3),
                         node_spacing_um=round(c.node_spacing * 1e6, 3), rim_nc_levels=c.nc_levels,
                         rim_band=o["discretisation.rim_band"], smallest_contact_element_um=s.get("rim_element_um"),
                         n_contact_nodes=s["n_contact_nodes"], n_unknowns=s["n_unknowns"],
                         estimated_peak_MB=s["estimated_peak_MB"], predicted=bool(s.get("predicted")),
                         fits=bool(s.get("fits", True)), depth_layers=c.depth, bulk_levels=c.bulk))
    # the other cases' rows stay as written, in their place (a dry run of a few cases
    # updates theirs); cases new to the table go at the end
    import csv

    new = {r["case"]: r for r in rows}
    old = []
    if Path(path).exists():
        with open(path, newline="") as fh:
            old = list(csv.DictReader(fh))
    merged = [new.pop(r["case"], r) for r in old]
    write_table(path, merged + list(new.values()), SIZE_COLUMNS)


def result_row(case: Case, cost: dict, folder: Path) -> dict:
    """The table row of a finished (or failed) run."""
    from mfemcontact.io.output import read_history
    from mfemcontact.io.summary import (enclosed_areas, reference_row, release_point, rim_in_band, rim_path,
                                        static_point, stick_zone_point)

    row = dict(load_N=case.load, model=MODEL, order=case.order, h_rim_um=round(case.h * 1e6, 3),
               node_spacing_um=round(case.node_spacing * 1e6, 3), n_unknowns=cost.get("n_unknowns"),
               steps=cost.get("n_steps"), newton_its=cost.get("newton_its"), wall_s=cost.get("wall_s"),
               cpu_s=cost.get("cpu_s"), peak_MB=cost.get("peak_MB"), status=cost.get("status"), case=case.label,
               depth_layers=case.depth, bulk_levels=case.bulk)
    run_json = folder / "run.json"
    info = json.loads(run_json.read_text()) if run_json.exists() else {}
    if info:
        row["n_contact_nodes"] = info.get("n_contact_nodes")
    if case.dt:
        V = info["scene"]["loading"]["shear_velocity"] if info else 1e-4
        row.update(shear_dt_s=case.dt, step_travel=case.step_travel(V))
    hist = folder / "history.csv"
    rows = read_history(hist) if hist.exists() else []
    s = release_point(rows, STICK_FRACTION) if rows else None
    z = stick_zone_point(rows, folder / "surface") if rows else None  # the study reading
    if s is None and z is None:
        if row["status"] == "ok":
            row["status"] = "no gross sliding"
        return row
    band = case.overrides()["discretisation.rim_band"]
    if row["status"] == "ok" and band > 0 and (folder / "surface" / "reference.npz").exists():
        # the band must hold the rim's path up to the static point (the 1 % point; the end of
        # a run that stopped on the stick zone before the 1 % rule was met)
        lo, hi = rim_path(folder / "surface", rows, static_point(rows, STICK_FRACTION) if s is not None
                          else len(rows) - 1)
        if not rim_in_band(lo, hi, case.aH, band):
            row["status"] = "rim leaves the band"
    A0 = reference_row(rows)["A"]
    if z is not None:
        row.update(ds_zone=z["d"], ds_zone_err=z["d_err"], As_over_A0_zone=z["A"] / A0, Qs_zone=z["Q"])
        enc = enclosed_areas(folder / "surface")
        if enc is not None and len(enc) == len(rows):  # the area within the contact line there
            row["As_enclosed_over_A0_zone"] = _at(enc, z["d"], rows) / _at(enc, 0.0, rows, reference=True)
    if s is not None:
        row.update(As_over_A0=s["A"] / A0, Qs=s["Q"], ds=s["d"], ds_err=s["d_err"])
    else:
        row["note"] = "1 % rule not met before the stop: mechanism columns at the stick-zone release"
    m = s if s is not None else z  # the mechanism split at the static point
    row.update(lpar_over_lperp_s=m["l_par"] / m["l_perp"] if m["l_perp"] > 0 else math.nan,
               lift=m["lift"], lay=m["lay"], dil=m["dil"], comp=m["comp"], global_lift=m["global_lift"])
    return row


def _at(enc: list[dict], d: float, rows: list[dict], reference: bool = False) -> float:
    """A_enclosed of the snapshots ``enc`` (one per history row) at the reference row (the end
    of the normal loading) or interpolated linearly in d between the shear rows around d."""
    from mfemcontact.io.summary import reference_row, shear_bracket

    if reference:
        return enc[rows.index(reference_row(rows))]["A_enclosed"]
    br = shear_bracket(rows, d)
    if br is None:
        return math.nan
    a, b, w = br
    return (1 - w) * enc[a]["A_enclosed"] + w * enc[b]["A_enclosed"]


def run_study(todo: list[Case], table: Path, runs: Path, max_unknowns: int | None = None, run_case=None,
              sizes: dict | None = None, force: bool = False) -> list[dict]:
    """Run the cases not finished in ``table``; a row is written as each run ends.

    ``sizes``: {label: size_table entry} (``--max-unknowns`` skips on its unknowns).
    ``force``: run finished cases again too (their rows are replaced when the new run ends;
    a run folder with a checkpoint of the new run resumes).  Each case is claimed first
    (:func:`mfemcontact.costs.claim`): one another invocation is running is skipped, one it
    has finished meanwhile too, so a second invocation beside a running one (``--cases`` of
    its last case) takes that case over instead of running it twice."""
    from mfemcontact.costs import claim

    if run_case is None:
        from mfemcontact.costs import run_case
    def done(c: Case, rows: list[dict]) -> bool:  # its row is in (forced: and its new run ended)
        return c.key() in finished(rows) and not (force and not _finished_folder(runs / c.label))

    rows = read_table(table)
    for c in todo:
        if done(c, rows):
            print(f"{c.label}: in the table, skipped", flush=True)
            continue
        folder = runs / c.label
        if sizes is not None:
            s = sizes[c.label]
            if max_unknowns and s["n_unknowns"] > max_unknowns:
                print(f"{c.label}: {s['n_unknowns']} unknowns > --max-unknowns {max_unknowns}, skipped", flush=True)
                continue
        lock = claim(folder)
        if lock is None:
            print(f"{c.label}: another process is running it, skipped", flush=True)
            continue
        try:
            rows = read_table(table)  # another process may have finished it meanwhile
            if done(c, rows):
                print(f"{c.label}: finished by another process, skipped", flush=True)
                continue
            print(f"{c.label}:", flush=True)
            cost = run_case(study_scene(c.load), folder, c.overrides(), resume=True)
            rows = upsert(table, result_row(c, cost, folder))
        finally:
            lock.release()
    return rows


def _finished_folder(folder: Path) -> bool:
    """Has the run in ``folder`` (of this version, forced again) finished (run.json ok)?"""
    p = folder / "run.json"
    return p.exists() and json.loads(p.read_text()).get("status") == "ok"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--loads", type=float, nargs="+", default=[0.27, 2.12])
    ap.add_argument("--cases", "--only", nargs="+", dest="cases", help="case labels to run (default: all)")
    ap.add_argument("--dry-run", action="store_true", help="print each case's size and memory estimate only")
    ap.add_argument("--table-only", action="store_true", help="plot and extrapolate from the table only")
    ap.add_argument("--rederive", action="store_true",
                    help="recompute the rows of the finished runs of --cases (all settings of "
                         "--depth-layers / --bulk-levels) from their run folders, e.g. after a "
                         "change of the static-point rule; their cost columns are kept")
    ap.add_argument("--max-unknowns", type=int, help="skip cases with more unknowns")
    ap.add_argument("--force", action="store_true",
                    help="run the --cases again although their rows are in the table (a run "
                         "finished in runs/ is not run a third time); the row is replaced")
    ap.add_argument("--depth-layers", type=int, default=DEPTH_LAYERS,
                    help=f"rim_depth_layers of the cases (default {DEPTH_LAYERS}; other values are the check "
                         "of the depth grading, labelled _d<N>, not in the convergence plot)")
    ap.add_argument("--bulk-levels", type=int, default=BULK_LEVELS,
                    help=f"rim_bulk_levels of the cases (default {BULK_LEVELS}; others labelled _b<N>)")
    ap.add_argument("--step-travel", type=float, nargs="?", const=STEP_TRAVEL, default=None, metavar="C",
                    help="every shear step at V dt = C h (labels _dt<dt>; without C: the study rule "
                         f"STEP_TRAVEL = {STEP_TRAVEL:.4g}); default: the step controller's steps")
    ap.add_argument("--size-json", help=argparse.SUPPRESS)  # internal: size one case into this file
    ap.add_argument("--max-build", type=int, default=600_000,
                    help="do not build a case whose twice-coarser sibling has more unknowns (predict it)")
    ap.add_argument("--runs", default=str(ROOT / "runs" / "resolution"))
    ap.add_argument("--out", default=str(ROOT / "results" / "resolution"))
    args = ap.parse_args(argv)
    if args.step_travel is not None and not 0.0 < args.step_travel <= MAX_TRAVEL:
        print(f"error: --step-travel: V dt / h in (0, {MAX_TRAVEL:g}] (given {args.step_travel:g})", file=sys.stderr)
        return 2
    every = cases(args.loads, args.depth_layers, args.bulk_levels, args.step_travel) + \
        intermediate_cases(args.loads, args.depth_layers, args.bulk_levels, args.step_travel)
    todo = [c for c in every if not args.cases or c.label in args.cases]
    if args.cases and len(todo) < len(args.cases):
        known = ", ".join(c.label for c in every)
        print(f"error: --cases: unknown label among {args.cases}; allowed: {known}", file=sys.stderr)
        return 2
    if args.force and not args.cases:
        print("error: --force: name the cases to run again (--cases)", file=sys.stderr)
        return 2
    out = Path(args.out)
    table = out / "table.csv"
    if args.size_json:
        Path(args.size_json).write_text(json.dumps(size_case(todo[0])))
        return 0
    runs = Path(args.runs)
    if args.dry_run:
        write_sizes(todo, size_table(todo, args.max_build, runs), out / "sizes.csv")
        print(f"wrote {out / 'sizes.csv'}")
        return 0
    if args.rederive:
        for c in todo:
            old = next((r for r in read_table(table) if row_key(r) == c.key()), None)
            if old is None or not (runs / c.label / "history.csv").exists():
                continue
            cost = {k: old.get(k) for k in ("wall_s", "cpu_s", "peak_MB", "n_unknowns", "status")}
            cost.update(n_steps=old.get("steps"), newton_its=old.get("newton_its"))
            new = result_row(c, dict(cost, status="ok" if str(old["status"]).startswith("ok") else old["status"]),
                             runs / c.label)
            if old.get("note"):
                new["note"] = old["note"]
            upsert(table, new)
            print(f"{c.label}: A_s/A_0 {old.get('As_over_A0')} -> {new.get('As_over_A0')}, "
                  f"d_s {old.get('ds')} -> {new.get('ds')}")
        args.table_only = True
    if not args.table_only:
        left = [c for c in todo if args.force or c.key() not in finished(read_table(table))]
        sizes = size_table(left, args.max_build, runs)
        run_study(left, table, runs, args.max_unknowns, sizes=sizes, force=args.force)
    rows = read_table(table)
    if not rows:
        print(f"no rows in {table} yet: no convergence plot")
    else:
        for line in plot(rows, out / "convergence.png"):
            print(line)
        print(f"wrote {out / 'convergence.png'} ({len(rows)} rows in {table})")
        from mfemcontact.io.output import write_table

        cert = []
        spreads = step_spreads(out)
        for rule in step_rules(rows):
            for reading in READINGS:  # the study rule first
                part, lines = certification(rows, reading, rule, spreads)
                cert += part
                print(f"{rule_name(rule)}, static point read as {reading!r}"
                      + (" (the study rule):" if reading == STUDY_READING else ":"))
                for line in lines:
                    print("  " + line)
        cost_plot([c for c in cert if c["reading"] == STUDY_READING and c.get("case") != "limit"],
                  out / "cost.png")
        print(f"wrote {out / 'cost.png'}")
        write_table(out / "certification.csv", cert,
                    ["reading", "load_N", "quantity", "case", "order", "spacing_over_published", "cpu_s", "within",
                     "dev_As_over_A0", "dev_Qs", "dev_ds", "within_bound", "worst_As_over_A0", "worst_Qs",
                     "worst_ds", "limit_lo", "limit_hi", "sequences",
                     "sequences_meet", "step_travel", "step_spread"])
        print(f"wrote {out / 'certification.csv'}")
    return 0


def sequence_rows(rows: list[dict], rule: float = 0.0) -> list[dict]:
    """The finished rows of the convergence sequences: the study's depth and bulk grading, and
    the shear-step rule ``rule`` (:func:`step_rule`: 0.0 the controller's steps, else V dt / h)."""
    return [r for r in rows if r.get("status") == "ok" and row_key(r)[4:6] == (DEPTH_LAYERS, BULK_LEVELS)
            and step_rule(r) == rule]


def step_rules(rows: list[dict]) -> list[float]:
    """The shear-step rules of the table's finished rows (0.0, the controller's, first)."""
    return sorted({step_rule(r) for r in rows if r.get("status") == "ok"})


def rule_name(rule: float) -> str:
    return "controller steps" if not rule else f"V dt = {rule:g} h"


def rate_bounds(order: int) -> tuple[float, float]:
    """The convergence rates that bound the limit of a two-level sequence of degree-``order``
    elements (rate not observed): 1, the rate of a quantity set by the contact line's position
    on the node grid, and p + 1, the a priori rate of degree-p elements for a smooth solution (2
    at p = 1, where the three-level sequences observed 1.3-2.3; 3 at p = 2, whose 2.12 N pair
    needs at least 2.25 to meet p = 1 on Q_s, README)."""
    return 1.0, float(order + 1)


def extrapolations(rows: list[dict], reading: str = STUDY_READING, rule: float = 0.0) -> list[dict]:
    """Per (load, order, quantity): the sequence against node spacing, observed rate, Richardson limit,
    of the static point read by ``reading`` (READINGS), over the rows of the shear-step rule
    ``rule`` (:func:`sequence_rows`).

    With two levels only the rate is not observed: the limit is given for the rates 1 and p + 1
    (:func:`rate_bounds`; ``limit_rate_bounds``)."""
    from mfemcontact.richardson import oscillation, richardson

    out = []
    # the ladder's levels only: a setting between them (INTERMEDIATE) is certified, not extrapolated
    ok = [r for r in sequence_rows(rows, rule) if (int(float(r["order"])), spacing_ratio(r)) not in INTERMEDIATE]
    for load in sorted({float(r["load_N"]) for r in ok}):
        for order in sorted({int(float(r["order"])) for r in ok if float(r["load_N"]) == load}):
            rr = sorted((r for r in ok if float(r["load_N"]) == load and int(float(r["order"])) == order),
                        key=lambda r: -float(r["node_spacing_um"]))
            for q in ("As_over_A0", "Qs", "ds"):
                pairs = [(float(r["node_spacing_um"]), reading_value(r, q, reading)) for r in rr]
                pairs = [(a, b) for a, b in pairs if math.isfinite(b)]
                if not pairs:
                    continue
                h, v = [a for a, _ in pairs], [b for _, b in pairs]
                lim, rate = richardson(h, v) if len(h) >= 3 else (math.nan, math.nan)
                rec = dict(load_N=load, order=order, quantity=q, h=h, values=v, rate=rate, limit=lim,
                           reading=reading, step_travel=rule)
                osc = oscillation(h, v)
                if osc is not None:  # oscillating: the range of the finest three
                    rec["oscillation"] = osc
                elif len(h) >= 2 and not math.isfinite(lim):
                    rec["rate_bounds"] = rate_bounds(order)
                    rec["limit_rate_bounds"] = tuple(richardson(h, v, r)[0] for r in rec["rate_bounds"])
                out.append(rec)
    return out


#: the certified setting (issue "the study at the published resolution"): within these of the limit
CERTIFY_REL = {"As_over_A0": 0.01, "Qs": 0.01}
CERTIFY_ABS = {"ds": 1e-5}  # m
#: the time-step runs whose spread enters the uncertainty: V dt / h at most this (a longer step
#: carries an error of its own, 1-2 % at V dt / h = 1.2-2.3, theory.md section 4.2)
SPREAD_TRAVEL = 1.2
SPREAD_QUANTITIES = {"As_over_A0": "As_over_A0", "Qs": "Qs", "ds": "ds_mm"}  # table column: time-step column


def step_spreads(out: Path, velocity: float = 1e-4) -> dict:
    """{load: {quantity: half-range, "case": label, "h_um": h, "n": runs}}: the spread of the
    static point (the zone reading) over the shear step at the finest mesh of each load with a
    time-step study (results/resolution/time_step_<case>.csv, drivers/time_step_study.py): half
    the range over its runs with V dt / h <= SPREAD_TRAVEL (at least two), relative to their
    mean for A_s/A_0 and Q_s, in m for d_s.  velocity: V, m/s."""
    import glob
    import re

    from mfemcontact.io.output import read_history

    best = {}
    for path in glob.glob(str(Path(out) / "time_step_*.csv")):
        m = re.fullmatch(r"time_step_P([\d.]+)_p(\d)_h([\d.]+)um\.csv", Path(path).name)
        if m is None:  # the _fit tables, other variants
            continue
        load, h = float(m.group(1)), float(m.group(3)) * 1e-6
        ok = [r for r in read_history(path) if r.get("status") == "ok"
              and velocity * float(r["dt_s"]) / h <= SPREAD_TRAVEL + 1e-9]
        if len(ok) < 2 or (load in best and best[load]["h_um"] <= h * 1e6):
            continue
        rec = {"case": Path(path).stem[len("time_step_"):], "h_um": h * 1e6, "n": len(ok)}
        for q, col in SPREAD_QUANTITIES.items():
            v = [float(r[col]) * (1e-3 if q == "ds" else 1.0) for r in ok]
            half = 0.5 * (max(v) - min(v))
            rec[q] = half if q in CERTIFY_ABS else half / (sum(v) / len(v))
        best[load] = rec
    return best


def limit_interval(e: dict) -> tuple[float, float] | None:
    """The interval the limit of a sequence lies in: [q_inf - u, q_inf + u] with u the Richardson
    correction |q_inf - q_finest| when the rate is observed (3 levels, monotone); for an
    oscillating sequence (the last two differences of opposite sign) the finest value +- half the
    range of the finest three (Stern et al. 2001, oscillatory convergence); else the limits for
    the rates of :func:`rate_bounds` (2 levels, or differences that do not shrink); None with one
    level."""
    if "oscillation" in e:
        lo, hi = e["oscillation"]
        u = 0.5 * (hi - lo)
        return e["values"][-1] - u, e["values"][-1] + u
    if math.isfinite(e["limit"]):
        u = abs(e["limit"] - e["values"][-1])
        return e["limit"] - u, e["limit"] + u
    if "limit_rate_bounds" in e:
        return tuple(sorted(e["limit_rate_bounds"]))
    return None


def certification(rows: list[dict], reading: str = STUDY_READING, rule: float = 0.0,
                  spreads: dict | None = None) -> tuple[list[dict], list[str]]:
    """Per (load, quantity): the limit interval (p = 1 and p = 2 sequences intersected when both
    have one; "p = 1 and p = 2 disagree" when they do not meet) and, per setting (order and node
    spacing relative to the published rim size of the load), its deviation from the extrapolated
    value, the centre of that interval (``dev_*``), and whether it is within 1 % of it (A_s/A_0,
    Q_s) and within 0.01 mm (d_s): ``within``, the issue's criterion.  The half width of the
    interval is the stated uncertainty of the extrapolated value; ``worst_*`` is the deviation
    from the farthest value of the interval and ``within_bound`` the criterion on it (the
    setting's error bound: deviation plus uncertainty), which no setting meets when the interval
    itself is wider than 2 %.  Returns (rows of results/resolution/certification.csv, printed
    lines).  The certified setting is the cheapest one within at every load (summed CPU time).
    All values are the static point read by ``reading`` (READINGS; the study rule is
    STUDY_READING), which every row carries, over the runs of one shear-step rule ``rule``
    (:func:`sequence_rows`): limits and settings of that rule.
    ``spreads`` (:func:`step_spreads`, the study reading only): each sequence's limit interval is
    widened by the static point's spread over the shear step at the finest mesh of the load that
    has a time-step study (relative for A_s/A_0 and Q_s, absolute for d_s), the part of the
    reading that neither the mesh sequence nor a smaller step removes at that mesh, before the
    sequences are compared: p = 1 and p = 2 meet when they agree within it."""
    ext = extrapolations(rows, reading, rule)
    ok = sequence_rows(rows, rule)
    out, lines, limits = [], [], {}
    for load in sorted({e["load_N"] for e in ext}):
        for q in ("As_over_A0", "Qs", "ds"):
            iv = {e["order"]: limit_interval(e) for e in ext if e["load_N"] == load and e["quantity"] == q}
            iv = {k: v for k, v in iv.items() if v is not None}
            if not iv:
                continue
            spread = (spreads or {}).get(load, {}).get(q) if reading == STUDY_READING else None
            note = ""
            if spread:  # each sequence's interval widened before they are compared: the spread
                # is an uncertainty of every reading, so two sequences that differ by less agree
                def widened(v):
                    u = spread if q in CERTIFY_ABS else spread * 0.5 * (v[0] + v[1])
                    return v[0] - u, v[1] + u

                iv = {k: widened(v) for k, v in iv.items()}
                note = (f", widened by the step spread +-{spread * 1e3:.4f} mm" if q in CERTIFY_ABS else
                        f", widened by the step spread +-{100 * spread:.2f} %") + \
                    f" ({spreads[load]['n']} steps at {spreads[load]['h_um']:g} um)"
            lo, hi = max(v[0] for v in iv.values()), min(v[1] for v in iv.values())
            agree = lo <= hi
            if not agree:  # the sequences do not meet: the hull, flagged
                lo, hi = min(v[0] for v in iv.values()), max(v[1] for v in iv.values())
            src = " and ".join(f"p = {k}" for k in sorted(iv))
            limits[(load, q)] = (lo, hi)
            lines.append(f"P = {load:g} N, {q}: limit in [{lo:.5g}, {hi:.5g}] from {src}"
                         + ("" if agree else " (p = 1 and p = 2 do not meet: their hull)") + note)
            out.append(dict(load_N=load, quantity=q, case="limit", limit_lo=lo, limit_hi=hi,
                            sequences=src, sequences_meet=agree, reading=reading, step_travel=rule,
                            step_spread=spread if spread else ""))
    settings = {}
    for r in ok:
        load, order = float(r["load_N"]), int(float(r["order"]))
        if load not in P1_SIZES:
            continue
        ratio = spacing_ratio(r)
        within, bound, dev, worst = True, True, {}, {}
        for q in ("As_over_A0", "Qs", "ds"):
            if (load, q) not in limits:
                within = bound = False
                continue
            lo, hi = limits[(load, q)]
            v, c = reading_value(r, q, reading), 0.5 * (lo + hi)
            if q in CERTIFY_REL:
                dev[q], worst[q], tol = abs(v / c - 1), max(abs(v / lo - 1), abs(v / hi - 1)), CERTIFY_REL[q]
            else:
                dev[q], worst[q], tol = abs(v - c), max(abs(v - lo), abs(v - hi)), CERTIFY_ABS[q]
            within &= dev[q] <= tol  # NaN (no reading) is not within
            bound &= worst[q] <= tol
        out.append(dict(load_N=load, case=r["case"], order=order, spacing_over_published=ratio,
                        cpu_s=r.get("cpu_s"), within=within, within_bound=bound, reading=reading,
                        step_travel=rule, **{f"dev_{q}": v for q, v in dev.items()},
                        **{f"worst_{q}": v for q, v in worst.items()}))
        settings.setdefault((order, ratio), {})[load] = (within, float(r.get("cpu_s") or math.nan), dev,
                                                         bound)
    loads = sorted({float(r["load_N"]) for r in ok if float(r["load_N"]) in P1_SIZES})
    best = None
    for (order, ratio), per in sorted(settings.items()):
        full = all(L in per for L in loads)
        good = full and all(per[L][0] for L in loads)
        bound = full and all(per[L][3] for L in loads)
        cost = sum(per[L][1] for L in per)
        desc = ", ".join(f"{L:g} N: A_s/A_0 {100 * per[L][2].get('As_over_A0', math.nan):.2f} %, "
                         f"Q_s {100 * per[L][2].get('Qs', math.nan):.2f} %, "
                         f"d_s {1e3 * per[L][2].get('ds', math.nan):.4f} mm" for L in sorted(per))
        lines.append(f"setting p = {order}, node spacing {ratio:g} x published: deviation from the extrapolated "
                     f"value ({desc}){'' if full else ' (not run at every load)'}: "
                     + ("within" if good else "not within")
                     + ("; within of every value of the limit interval too" if bound else ""))
        if good and (best is None or cost < best[1]):
            best = ((order, ratio), cost, bound)
    lines.append(f"certified setting ({rule_name(rule)}): "
                 + (f"p = {best[0][0]}, node spacing {best[0][1]:g} x the published rim size"
                    + ("" if best[2] else " (within 1 % of the extrapolated value, not of every value its "
                                           "uncertainty allows: worst_* columns)")
                    if best else "none yet (no setting within 1 % / 0.01 mm at every load)"))
    return out, lines


def plot(rows: list[dict], path: Path) -> list[str]:
    """A_s/A_0 and Q_s against node spacing (p = 1 and p = 2, each load) in the study reading of
    the static point, Richardson limits as dashed lines, the 1 % reading as open markers; returns
    the printed lines of the extrapolation (both readings)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rules = step_rules(rows)
    ext = [e for rule in rules for e in extrapolations(rows, rule=rule)]
    other = [r for r in READINGS if r != STUDY_READING]
    ext_other = [e for r in other for rule in rules for e in extrapolations(rows, r, rule)]
    loads = sorted({e["load_N"] for e in ext})
    lines = []
    if not loads:
        return ["no finished run: no convergence plot"]
    fig, axes = plt.subplots(2, len(loads), figsize=(4.6 * len(loads), 6.4), squeeze=False)
    for j, load in enumerate(loads):
        for i, q in enumerate(("As_over_A0", "Qs")):
            ax = axes[i, j]
            for e in (e for e in ext if e["load_N"] == load and e["quantity"] == q):
                color, name = _series(e, rules)
                ax.plot(e["h"], e["values"], "o-", color=color, label=name)
                if math.isfinite(e["limit"]):
                    ax.axhline(e["limit"], color=color, ls="--", lw=0.8,
                               label=f"{name} Richardson {e['limit']:.4g} (rate {e['rate']:.2f})")
                elif "oscillation" in e:
                    ax.axhspan(*limit_interval(e), color=color, alpha=0.15,
                               label=f"{name}: oscillating, finest +- half its range")
                elif "limit_rate_bounds" in e:
                    ax.axhspan(*sorted(e["limit_rate_bounds"]), color=color, alpha=0.15,
                               label=f"{name}: limit for rate {e['rate_bounds'][0]:g}..{e['rate_bounds'][1]:g}")
            for e in (e for e in ext_other if e["load_N"] == load and e["quantity"] == q):
                color, name = _series(e, rules)
                ax.plot(e["h"], e["values"], "o:", mfc="none", lw=0.8, color=color,
                        label=f"{name}, read as {e['reading']}")
            ax.set_xscale("log")
            ax.invert_xaxis()
            ax.set_xlabel("node spacing at the rim [um]")
            ax.set_ylabel({"As_over_A0": "$A_s/A_0$", "Qs": "$Q_s$ [N]"}[q])
            ax.set_title(f"P = {load:g} N (static point: {STUDY_READING})", fontsize=9)
            ax.legend(fontsize=6)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)
    plt.close(fig)
    for e in ext + ext_other:
        vals = ", ".join(f"{v:.5g}" for v in e["values"])
        tail = (f"rate {e['rate']:.2f}, Richardson {e['limit']:.5g}" if math.isfinite(e["limit"]) else
                "oscillating: limit in [{:.5g}, {:.5g}] (finest +- half the range of three)".format(
                    *limit_interval(e)) if "oscillation" in e else
                (f"no observed rate; limit {e['limit_rate_bounds'][0]:.5g} (rate {e['rate_bounds'][0]:g}) .. "
                 f"{e['limit_rate_bounds'][1]:.5g} (rate {e['rate_bounds'][1]:g})" if "limit_rate_bounds" in e
                 else "one level"))
        lines.append(f"[{e['reading']}, {rule_name(e['step_travel'])}] P = {e['load_N']:g} N, p = {e['order']}, "
                     f"{e['quantity']} at spacing "
                     f"{', '.join(f'{h:g}' for h in e['h'])} um: {vals}; {tail}")
    return lines


def _series(e: dict, rules: list[float]) -> tuple[str, str]:
    """Colour and legend name of an extrapolation's sequence: order and shear-step rule."""
    k = rules.index(e["step_travel"]) if e["step_travel"] in rules else 0
    name = f"p = {e['order']}" + (f", {rule_name(e['step_travel'])}" if e["step_travel"] else "")
    return f"C{(e['order'] - 1) + 2 * k}", name


def cost_plot(cert: list[dict], path: Path) -> None:
    """What accuracy costs at the published resolution: per run (rows of :func:`certification`
    in one reading), the worst deviation of A_s/A_0 and of Q_s from their limit interval
    against the run's CPU time, p = 1 and p = 2 marked, one colour per load, the 1 % line of
    the certification; a row of a step rule (every shear step V dt = C h) is labelled so and
    measured against its rule's limit."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9.2, 3.8), squeeze=False)
    loads = sorted({float(c["load_N"]) for c in cert})
    for i, (q, name) in enumerate((("As_over_A0", "$A_s/A_0$"), ("Qs", "$Q_s$"))):
        ax = axes[0, i]
        for j, load in enumerate(loads):
            for c in (c for c in cert if float(c["load_N"]) == load):
                cpu, dev = float(c.get("cpu_s") or math.nan), float(c.get(f"worst_{q}", math.nan))
                if not (math.isfinite(cpu) and math.isfinite(dev)):
                    continue
                ax.loglog(cpu, 100 * dev, "o" if int(c["order"]) == 1 else "s", color=f"C{j}",
                          mfc="none" if int(c["order"]) == 2 else f"C{j}")
                rule = float(c.get("step_travel") or 0.0)  # a step-rule row: against its rule's limit
                ax.annotate(f"p{int(c['order'])} {float(c['spacing_over_published']):g}x"
                            + (f", V dt = {rule:.3g} h" if rule else ""), (cpu, 100 * dev),
                            fontsize=6, xytext=(3, 3), textcoords="offset points")
            ax.plot([], [], "o", color=f"C{j}", label=f"P = {load:g} N")
        ax.axhline(1.0, color="k", lw=0.7, ls="--")
        plain = matplotlib.ticker.FuncFormatter(lambda v, _: f"{v:g}")
        for axis in (ax.xaxis, ax.yaxis):
            axis.set_major_formatter(plain)
        ax.yaxis.set_minor_formatter(plain)  # the deviations span one decade: label 2, 3, ...
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())  # CPU: 1-2 decades
        ax.set_xlabel("CPU time of the run [s]")
        ax.set_ylabel(f"worst deviation of {name} from its limit [%]")
        ax.set_title("filled: p = 1, open squares: p = 2; label: node spacing / published", fontsize=8)
        ax.legend(fontsize=7)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
