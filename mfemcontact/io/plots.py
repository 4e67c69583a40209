"""Figures of a run: Q and A against d, A against Q with the line Q = sigma A, the mechanisms,
contact maps, the surface dilation, the surface mesh with the contact state, stress slices."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def _col(rows, key):
    return np.array([float(r[key]) for r in rows])


def plot_history(rows: list[dict], sigma: float | None, out: Path, title: str = "") -> list[Path]:
    """Write ``Q_A_vs_d.png`` and ``A_vs_Q.png`` into ``out``; returns the paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    shear = [r for r in rows if r.get("phase") == "shear"]
    normal = [r for r in rows if r.get("phase") == "normal"]
    paths = []
    if shear:
        d = np.concatenate([[0.0], _col(shear, "d")]) * 1e3
        Q = np.concatenate([[0.0], _col(shear, "Q")])
        A = np.concatenate([[normal[-1]["A"] if normal else np.nan], _col(shear, "A")]) * 1e6
        fig, ax = plt.subplots(figsize=(6, 4))
        ax.plot(d, Q, "o-", ms=3, color="C0", label="Q")
        ax.set_xlabel("plate displacement d [mm]")
        ax.set_ylabel("tangential force Q [N]", color="C0")
        ax2 = ax.twinx()
        ax2.plot(d, A, "s-", ms=3, color="C3", label="A")
        ax2.set_ylabel("contact area A [mm$^2$]", color="C3")
        ax.set_title(title or "shear run")
        fig.tight_layout()
        p = out / "Q_A_vs_d.png"
        fig.savefig(p, dpi=130)
        plt.close(fig)
        paths.append(p)
        fig, ax = plt.subplots(figsize=(5, 4))
        ax.plot(Q, A, "o-", ms=3, label="simulation")
        if sigma:
            a = np.linspace(0, max(A.max(), 1e-12), 10)
            ax.plot(sigma * a * 1e-6, a, "k--", label=r"$Q = \sigma A$")
        ax.set_xlabel("Q [N]")
        ax.set_ylabel("A [mm$^2$]")
        ax.legend()
        ax.set_title(title or "area against tangential force")
        fig.tight_layout()
        p = out / "A_vs_Q.png"
        fig.savefig(p, dpi=130)
        plt.close(fig)
        paths.append(p)
    return paths


def save_figure(fig, path: Path) -> Path:
    """tight_layout, save at 130 dpi, close; returns the path."""
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def plot_mechanisms(rows: list[dict], out: Path, title: str = "") -> Path:
    """``mechanisms.png``: lifting, laying, dilation, compression and total against d."""
    shear = [r for r in rows if r.get("phase") == "shear"]
    d = np.concatenate([[0.0], _col(shear, "d")]) * 1e3
    fig, ax = plt.subplots(figsize=(6, 4))
    for key, label, style in (("lift", "lifting", "C0-"), ("lay", "laying", "C2-"),
                              ("dil", "dilation", "C1--"), ("comp", "compression", "C4--"),
                              ("total", "total", "k-")):
        ax.plot(d, np.concatenate([[0.0], _col(shear, key)]), style, lw=2 if key == "total" else 1.3,
                label=label)
    ax.axhline(0, color="0.6", lw=0.6)
    ax.set_xlabel("plate displacement d [mm]")
    ax.set_ylabel(r"contribution to $(A - A_0)/A_0$")
    ax.legend(fontsize=8)
    ax.set_title(title or "mechanism split")
    return save_figure(fig, Path(out) / "mechanisms.png")


def load_surface(run_dir: Path) -> tuple[dict, list[dict]]:
    """The ``surface/`` snapshots of a run: (reference, [step dicts sorted by step])."""
    folder = Path(run_dir) / "surface"
    first = folder / "reference.npz"
    if not first.exists():  # rim following adapted before the first record: the first version's
        first = min(folder.glob("reference_v*.npz"), key=lambda p: int(p.stem.split("_v")[1]))
    ref = dict(np.load(first))
    steps = [dict(np.load(p)) for p in sorted(folder.glob("step_*.npz"))]
    return ref, steps


def _mirror(xy: np.ndarray, half: bool) -> np.ndarray:
    return np.vstack([xy, xy * [1.0, -1.0]]) if half else xy


def _contour(ax, xy, indicator, half, **kw):
    import matplotlib.tri as mtri

    pts = _mirror(xy, half)
    val = np.concatenate([indicator, indicator]) if half else indicator
    tri = mtri.Triangulation(pts[:, 0], pts[:, 1])
    ax.tricontour(tri, val.astype(float), levels=[0.5], **kw)


def plot_contact_maps(run_dir: Path, d_values, out: Path, half: bool = True, title: str = "") -> Path:
    """``contact_maps.png``: contact zone in the plate frame at the snapshots nearest ``d_values``.

    Nodes: stick (blue), slip (red), lifted since d = 0 (grey crosses), laid
    (green); the contour at d = 0 dashed, the current contour solid (mm).
    """
    from ..physics.friction import STATE_SLIP, STATE_STICK

    ref, steps = load_surface(run_dir)
    shear = [s for s in steps if s["in0"].any()]
    if not shear:
        raise ValueError(f"{run_dir}: no shear snapshots")
    s0 = shear[0]
    d_all = np.array([float(s["d"]) for s in shear])
    picks = [shear[int(np.argmin(np.abs(d_all - d)))] for d in d_values]
    fig, axes = plt.subplots(1, len(picks), figsize=(3.2 * len(picks), 3.4), squeeze=False)
    # the contour at d = 0 from the last normal-loading snapshot (plate frame = lab frame there)
    normal = [s for s in steps if not s["in0"].any()]
    last0 = normal[-1] if normal else s0
    prim = last0.get("primary", ref["primary"])
    x_ref0 = last0["x_all"][prim, :2]
    for ax, s in zip(axes[0], picks):
        if "mesh_version" in s:  # an adapted mesh: its own nodes and d = 0 positions
            prim = s["primary"]
            x_ref0 = s["x0_all"][prim, :2] if "x0_all" in s else x_ref0
        xy = s["x_all"][prim, :2] - s["plate"][None, :]
        st, act, in0 = s["state"], s["active"], s["in0"]
        box = 1e3 * np.abs(x_ref0[in0]).max() * 1.6 if in0.any() else None
        for mask, style, lab in ((act & (st == STATE_STICK), dict(c="C0", s=6), "stick"),
                                 (act & (st == STATE_SLIP), dict(c="C3", s=6), "slip"),
                                 (in0 & ~act, dict(c="0.5", marker="x", s=8), "lifted"),
                                 (act & ~in0, dict(c="C2", s=10), "laid")):
            p = _mirror(xy[mask], half) * 1e3
            ax.scatter(p[:, 0], p[:, 1], label=lab, lw=0.6, **style)
        _contour(ax, x_ref0 * 1e3, in0, half, colors="k", linestyles="--", linewidths=0.9)
        _contour(ax, xy * 1e3, act, half, colors="k", linewidths=1.2)
        if box:
            ax.set_xlim(-box, box)
            ax.set_ylim(-box, box)
        ax.set_aspect("equal")
        ax.set_title(f"d = {1e3 * float(s['d']):.3f} mm", fontsize=9)
        ax.set_xlabel("x - d [mm]")
    axes[0][0].set_ylabel("y [mm]")
    axes[0][-1].legend(fontsize=7, loc="upper right")
    if title:
        fig.suptitle(title, fontsize=10)
    return save_figure(fig, Path(out) / "contact_maps.png")


def plot_surface_dilation(run_dir: Path, d: float, out: Path, half: bool = True, title: str = "") -> Path:
    """``surface_dilation.png``: (A^i - A^i_0)/A^i_0 of the nodes in contact at d and d = 0, plate frame."""
    ref, steps = load_surface(run_dir)
    shear = [s for s in steps if s["in0"].any()]
    normal = [s for s in steps if not s["in0"].any()]
    prim = (normal[-1] if normal else shear[0]).get("primary", ref["primary"])
    A0 = normal[-1]["A"] if normal else shear[0]["A"]
    s = shear[int(np.argmin(np.abs(np.array([float(t["d"]) for t in shear]) - d)))]
    if "mesh_version" in s:  # an adapted mesh: its own nodes and d = 0 areas
        prim, A0 = s["primary"], s.get("A0", A0)
    both = s["in0"] & s["active"]
    xy = (s["x_all"][prim, :2] - s["plate"][None, :])[both] * 1e3
    val = (s["A"][both] - A0[both]) / A0[both]
    lim = max(1e-6, float(np.abs(val).max()))
    fig, ax = plt.subplots(figsize=(4.6, 3.8))
    pts = _mirror(xy, half)
    sc = ax.scatter(pts[:, 0], pts[:, 1], c=np.concatenate([val, val]) if half else val, cmap="RdBu_r",
                    vmin=-lim, vmax=lim, s=14)
    fig.colorbar(sc, ax=ax, label=r"$(A^i - A^i_0)/A^i_0$")
    ax.set_aspect("equal")
    ax.set_xlabel("x - d [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_title(title or f"surface dilation at d = {1e3 * float(s['d']):.3f} mm", fontsize=9)
    return save_figure(fig, Path(out) / "surface_dilation.png")


def _reference_of(run_dir: Path, snap: dict) -> dict:
    """The reference (faces, nodes) of the mesh a snapshot was recorded on."""
    v = int(snap.get("mesh_version", 0))
    name = "reference.npz" if v == 0 else f"reference_v{v}.npz"
    return dict(np.load(Path(run_dir) / "surface" / name))


def plot_surface_mesh(run_dir: Path, d: float, out: Path, half: bool = True, title: str = "",
                      name: str = "surface_mesh.png") -> Path:
    """``surface_mesh.png``: the contact surface's faces at the snapshot nearest ``d`` seen from
    the plate (plate frame, mm), each face coloured by the contact state of its corner nodes:
    stick (blue), slip (red), the front (a face whose corners disagree on contact, yellow),
    open (white); the edges show the (adapted) refinement."""
    from matplotlib.collections import PolyCollection

    from ..physics.friction import STATE_SLIP, STATE_STICK

    files = sorted((Path(run_dir) / "surface").glob("step_*.npz"))
    if not files:
        raise ValueError(f"{run_dir}: no surface snapshots")
    d_all = [float(np.load(p)["d"]) for p in files]  # (npz members load lazily: only d is read)
    s = dict(np.load(files[int(np.argmin(np.abs(np.array(d_all) - d)))]))
    ref = _reference_of(run_dir, s)
    prim = s.get("primary", ref["primary"])
    n_all = ref["X_all"].shape[0]
    code = np.full(n_all, -1, dtype=np.int8)  # -1: a hanging node (not a contact node)
    act, st = s["active"], s["state"]
    code[prim] = np.where(~act, 0, np.where(st == STATE_STICK, 1, np.where(st == STATE_SLIP, 2, 3)))
    corners = ref["face_nodes"][:, :4]
    c = code[corners]
    known = c >= 0
    n_known = known.sum(axis=1)
    n_open = ((c == 0) & known).sum(axis=1)
    n_stick = (c == 1).sum(axis=1)
    face = np.where(n_open == n_known, 0, np.where(n_open > 0, 3, np.where(n_stick == n_known, 1, 2)))
    xy = (s["x_all"][:, :2] - s["plate"][None, :]) * 1e3
    polys = xy[corners]
    colours = np.array(["white", "C0", "C3", "gold"])[face]
    fig, ax = plt.subplots(figsize=(5.2, 5.0))
    for sign in ((1.0, -1.0) if half else (1.0,)):
        ax.add_collection(PolyCollection(polys * [1.0, sign], facecolors=colours, edgecolors="k",
                                         linewidths=0.15))
    inside = xy[prim][act] if act.any() else xy
    cx = 0.5 * (inside[:, 0].min() + inside[:, 0].max())
    reach = 1.3 * max(np.abs(inside[:, 0] - cx).max(), np.abs(inside[:, 1]).max())
    ax.set_xlim(cx - reach, cx + reach)
    ax.set_ylim(-reach, reach)
    ax.set_aspect("equal")
    ax.set_xlabel("x - d [mm]")
    ax.set_ylabel("y [mm]")
    from matplotlib.patches import Patch

    ax.legend(handles=[Patch(fc=f, ec="k", lw=0.3, label=lab) for f, lab in
                       (("C0", "stick"), ("C3", "slip"), ("gold", "front"), ("white", "open"))],
              fontsize=7, loc="upper right")
    n_el = len(corners)
    ax.set_title(title or f"surface mesh at d = {1e3 * float(s['d']):.3f} mm ({n_el} faces, "
                 f"mesh version {int(s.get('mesh_version', 0))})", fontsize=9)
    return save_figure(fig, Path(out) / name)


def plot_stress_slices(body, u_full: np.ndarray, out: Path, title: str = "") -> Path:
    """``stress_slices.png``: Cauchy sigma_zz, sigma_xz, sigma_xx (Pa) near the contact, y = 0 plane,
    deformed configuration (element centres of the layer touching y = 0)."""
    from ..fem.fields import body_cauchy_stress, element_centre_F, element_centres

    c = element_centres(body, u_full)
    corners = body.hyper.qd.vdofs[:, :8] // 3
    layer = (np.abs(body.X[corners][:, :, 1]) < 1e-12).sum(axis=1) >= 4  # a face on y = 0
    if not layer.any():
        raise ValueError("no element has a face on the plane y = 0")
    S = body_cauchy_stress(body, element_centre_F(body, u_full))[layer]
    xz = c[layer][:, [0, 2]] * 1e3
    near = (np.abs(xz[:, 0]) < 4.0) & (xz[:, 1] > -3.0)
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.2))
    for ax, (name, (i, j)) in zip(axes, (("sigma_zz", (2, 2)), ("sigma_xz", (0, 2)), ("sigma_xx", (0, 0)))):
        v = S[near, i, j] / 1e6
        lim = float(np.abs(v).max()) or 1.0
        tc = ax.tricontourf(xz[near, 0], xz[near, 1], v, levels=21, cmap="RdBu_r", vmin=-lim, vmax=lim)
        fig.colorbar(tc, ax=ax, label=f"{name} [MPa]")
        ax.set_aspect("equal")
        ax.set_xlabel("x [mm]")
        ax.set_title(name.replace("sigma_", r"$\sigma_{") + "}$", fontsize=10)
    axes[0].set_ylabel("z [mm]")
    if title:
        fig.suptitle(title, fontsize=10)
    return save_figure(fig, Path(out) / "stress_slices.png")
