"""Every plot of the tools, as functions of plain arrays returning a matplotlib Figure.

Conventions: every axis carries its quantity and unit; quantities of different units never
share an axis; a plot of several lines has a legend; the switching states are drawn as
separate rows of bands (armed, fired, kick), never stacked on top of a signal; spectra mark
the dominant and the predicted frequency; paths are drawn relative to their start, in mm
when the motion is under 10 cm, with start and end marked; trial axes have integer ticks.
No pyplot: the figures are independent of any GUI backend and of each other.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

STATE_ROWS = (("fired", 2, "tab:red"), ("armed", 1, "tab:orange"), ("kick", 3, "tab:purple"))
AXIS_NAMES = ("x", "y", "z", "roll", "pitch", "yaw")


def save(fig: Figure, path, dpi: int = 100) -> Path:
    path = Path(path)
    fig.savefig(path, dpi=dpi)
    return path


def _intervals(t: np.ndarray, mask: np.ndarray) -> list[tuple[float, float]]:
    """(start, width) of each run of True in mask, on the time base t."""
    mask = np.asarray(mask, bool)
    if len(t) == 0 or not mask.any():
        return []
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts, ends = np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.001
    t_end = np.append(t, t[-1] + dt)
    return [(float(t[a]), float(t_end[b] - t[a])) for a, b in zip(starts, ends, strict=True)]


def switching_bands(ax, t: np.ndarray, state: np.ndarray) -> None:
    """The controller's switching state as one row of bands per state (armed, fired, kick),
    each row named on the y axis: adjacent states stay distinct however close in time."""
    state = np.asarray(state)
    rows = [(name, code, color) for name, code, color in STATE_ROWS if code != 3 or np.any(state == 3)]
    for y, (name, code, color) in enumerate(rows):
        ax.broken_barh(_intervals(t, state == code), (y - 0.4, 0.8), color=color, label=name)
    ax.set_yticks(range(len(rows)), [name for name, _, _ in rows])
    ax.set_ylim(-0.6, len(rows) - 0.4)
    ax.set_ylabel("switching state")
    ax.grid(True, axis="x", alpha=0.3)


def state_from_flags(armed: np.ndarray, fired: np.ndarray) -> np.ndarray:
    """control_signal's armed and fired flags as switching-state codes (fired wins)."""
    return np.where(np.asarray(fired) > 0.5, 2, np.where(np.asarray(armed) > 0.5, 1, 0))


def _path_scale(*coords) -> tuple[float, str]:
    extent = max((float(np.ptp(c)) for c in coords if len(c)), default=0.0)
    return (1e3, "mm") if extent < 0.1 else (1.0, "m")


def path_axes(ax, x: np.ndarray, y: np.ndarray, xname: str = "x", yname: str = "y", title: str = "") -> None:
    """A path relative to its start (mm under 10 cm of motion), start and end marked."""
    x, y = np.asarray(x, float) - (x[0] if len(x) else 0.0), np.asarray(y, float) - (y[0] if len(y) else 0.0)
    k, unit = _path_scale(x, y)
    ax.plot(k * x, k * y, lw=0.8, color="tab:blue", label="path")
    if len(x):
        ax.plot(k * x[0], k * y[0], "o", color="tab:green", ms=7, label="start")
        ax.plot(k * x[-1], k * y[-1], "s", color="tab:red", ms=7, label="end")
    ax.set_xlabel(f"{xname} from start [{unit}]")
    ax.set_ylabel(f"{yname} from start [{unit}]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    if title:
        ax.set_title(title)


def spectrum_axes(ax, f: np.ndarray, p: np.ndarray, dominant=None, predicted=None, quantity: str = "xd_b",
                  unit: str = "(m/s)^2/Hz", f_max: float = 20.0) -> None:
    ax.semilogy(f, p + 1e-30, lw=0.9, color="tab:blue", label=f"PSD of {quantity}")
    if dominant is not None:
        ax.axvline(dominant, color="tab:red", lw=1.2, label=f"dominant {dominant:.3f} Hz")
    if predicted is not None:
        ax.axvline(predicted, color="k", ls="--", lw=1.0, label=f"predicted (linear) {predicted:.3f} Hz")
    ax.set_xlim(0, f_max)
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel(f"PSD of {quantity} [{unit}]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)


# ---- recorded runs (ebert-analyze, ebert-up) --------------------------------------------------

def tau_z_timeline(t, tau_z, xd_b, theta_z, armed, fired, title: str = "") -> Figure:
    fig = Figure(figsize=(10, 7.5), layout="constrained")
    ax = fig.subplots(4, 1, sharex=True, height_ratios=(3, 1, 2, 2))
    ax[0].plot(t, tau_z, lw=0.8, color="tab:blue", label="tau_z")
    ax[0].axhline(0, color="k", lw=0.5)
    ax[0].set_ylabel("tau_z [N m]")
    ax[0].legend(loc="upper right", fontsize=8)
    switching_bands(ax[1], t, state_from_flags(armed, fired))
    ax[2].plot(t, theta_z, lw=0.8, color="tab:green", label="theta_z")
    ax[2].set_ylabel("theta_z [rad]")
    ax[2].legend(loc="upper right", fontsize=8)
    ax[3].plot(t, xd_b, lw=0.8, color="tab:purple", label="xd_b")
    ax[3].set_ylabel("xd_b [m/s]")
    ax[3].legend(loc="upper right", fontsize=8)
    ax[3].set_xlabel("t [s]")
    for a in ax:
        a.grid(True, alpha=0.3)
    ax[0].set_title(title or "mode signal and bang-bang switching")
    return fig


def theta_q(t_theta, theta, t_q, q, names) -> Figure:
    fig = Figure(figsize=(10, 6.5), layout="constrained")
    axes = fig.subplots(len(names), 1, sharex=True)
    for j, (ax, name) in enumerate(zip(np.atleast_1d(axes), names, strict=True)):
        ax.plot(t_theta, theta[:, j], lw=0.8, label="theta (motor)")
        ax.plot(t_q, q[:, j], lw=0.8, label="q (link)")
        ax.set_ylabel(f"{name} [rad]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    np.atleast_1d(axes)[-1].set_xlabel("t [s]")
    np.atleast_1d(axes)[0].set_title("motor and link angles, front-right leg")
    return fig


def spectrum(f, p, dominant=None, predicted=None,
             title: str = "spectrum of the trunk velocity along the mode") -> Figure:
    fig = Figure(figsize=(8, 4.5), layout="constrained")
    ax = fig.subplots()
    spectrum_axes(ax, f, p, dominant, predicted)
    ax.set_title(title)
    return fig


def trunk_path(x, y, title: str = "trunk path, seen from above") -> Figure:
    fig = Figure(figsize=(6, 6), layout="constrained")
    path_axes(fig.subplots(), x, y, title=title)
    return fig


# ---- simulation experiments (ebert-sim) ---------------------------------------------------------

def excite(t, displacement, tau_z, theta_z, state, theta_joint, q_joint, joint: str, title: str) -> Figure:
    fig = Figure(figsize=(10, 9), layout="constrained")
    ax = fig.subplots(5, 1, sharex=True, height_ratios=(2, 2, 2, 1, 2))
    d = np.asarray(displacement)
    ax[0].plot(t, d * 1e3, lw=0.8, label="displacement along the mode")
    ax[0].set_ylabel("along the mode [mm]")
    ax[1].plot(t, tau_z, lw=0.8, color="tab:blue", label="tau_z")
    ax[1].set_ylabel("tau_z [N m]")
    ax[2].plot(t, theta_z, lw=0.8, color="tab:green", label="theta_z")
    ax[2].set_ylabel("theta_z [rad]")
    switching_bands(ax[3], t, state)
    ax[4].plot(t, theta_joint, lw=0.8, label=f"theta {joint} (motor)")
    ax[4].plot(t, q_joint, lw=0.8, label=f"q {joint} (link)")
    ax[4].set_ylabel(f"{joint} [rad]")
    ax[4].set_xlabel("t [s]")
    for a in ax:
        a.grid(True, alpha=0.3)
        if a is not ax[3]:                       # the band rows are labelled on their axis
            a.legend(loc="upper right", fontsize=8, ncol=2)
    ax[0].set_title(title)
    return fig


def step(t, x, y, xd_b, state, title: str) -> Figure:
    fig = Figure(figsize=(11, 6), layout="constrained")
    gs = fig.add_gridspec(2, 2, width_ratios=(1, 1.6), height_ratios=(2, 1))
    path_axes(fig.add_subplot(gs[:, 0]), x, y, title="trunk path, seen from above")
    a = fig.add_subplot(gs[0, 1])
    a.plot(t, xd_b, lw=0.8, color="tab:purple", label="xd_b")
    a.set_ylabel("xd_b [m/s]")
    a.grid(True, alpha=0.3)
    a.legend(loc="upper right", fontsize=8)
    a.set_title(title)
    b = fig.add_subplot(gs[1, 1], sharex=a)
    switching_bands(b, t, state)
    b.set_xlabel("t [s]")
    return fig


def study(numbers, velocities, upright, objective, published_velocity=None, title: str = "",
          threshold: float = 0.03) -> Figure:
    """Optimisation trials: forward velocity per trial (fallen ones marked), the best so far."""
    fig = Figure(figsize=(9, 4.5), layout="constrained")
    ax = fig.subplots()
    n, v, up = np.asarray(numbers), np.asarray(velocities, float), np.asarray(upright, bool)
    ax.scatter(n[up], v[up], s=12, label="upright")
    ax.scatter(n[~up], v[~up], s=18, marker="x", color="tab:red", label="fell (scored -1 m/s)")
    if len(n):
        obj = np.asarray(objective, float)
        order = np.argsort(n)
        best = np.maximum.accumulate(obj[order])
        ax.step(n[order], np.maximum(best, v.min()), where="post", color="k", lw=1, label="best so far")
    if published_velocity is not None:
        ax.axhline(published_velocity, color="tab:gray", lw=0.8, ls=":",
                   label=f"published row {published_velocity:+.3f} m/s")
    ax.axhline(threshold, color="tab:red", lw=0.8, ls="--", label=f"{threshold:g} m/s (walking)")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("trial")
    ax.set_ylabel("forward velocity [m/s]")
    ax.grid(True, alpha=0.3)
    ax.set_title(title)
    ax.legend(fontsize=8, loc="lower right")
    return fig


def grid(names, modes, dx_mm: np.ndarray, fell: np.ndarray, seconds: float,
         forward_min_mm: float | None = None) -> Figure:
    """Posture x mode heat map of the x displacement; each cell shows its value, fallen cells
    are hatched and starred, unrun cells left blank."""
    from matplotlib.patches import Patch, Rectangle

    dx_mm, fell = np.asarray(dx_mm, float), np.asarray(fell, bool)
    fig = Figure(figsize=(1.3 * len(modes) + 3.5, 0.42 * len(names) + 2.2), layout="constrained")
    ax = fig.subplots()
    finite = dx_mm[np.isfinite(dx_mm)]
    lim = max(float(np.abs(finite).max()) if finite.size else 0.0, 1e-3)
    im = ax.imshow(np.ma.masked_invalid(dx_mm), cmap="RdBu", vmin=-lim, vmax=lim, aspect="auto")
    for r in range(len(names)):
        for c in range(len(modes)):
            v = dx_mm[r, c]
            if not np.isfinite(v):
                continue
            dark = abs(v) > 0.6 * lim
            ax.text(c, r, f"{v:+.1f}{'*' if fell[r, c] else ''}", ha="center", va="center", fontsize=7,
                    color="white" if dark else "black")
            if fell[r, c]:
                ax.add_patch(Rectangle((c - 0.5, r - 0.5), 1, 1, fill=False, hatch="///", edgecolor="k", lw=0.8))
    ax.set_xticks(range(len(modes)), [f"M{m}" for m in modes])
    ax.set_yticks(range(len(names)), [str(n).replace("grid_", "ijkl ") for n in names])
    ax.set_xlabel("mode (bang-bang excitation only)")
    ax.set_ylabel("posture (hip_F, knee_F, hip_H, knee_H steps i j k l)")
    fig.colorbar(im, ax=ax, label=f"x displacement in {seconds:g} s [mm]")
    handles = [Patch(facecolor="none", edgecolor="k", hatch="///", label="fell (*)")]
    if forward_min_mm is not None:
        handles.append(Patch(facecolor="none", edgecolor="none", label=f"forward: >= {forward_min_mm:g} mm"))
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(0, -0.08), fontsize=8, ncol=2)
    ax.set_title("posture grid: x displacement, free feet")
    return fig


# ---- nonlinear normal modes (ebert-modes plot) --------------------------------------------------

def _unit(k: int) -> tuple[str, str]:
    return ("m", "m/s") if k < 3 else ("rad", "rad/s")


def _energy_colors(energies):
    """One colour per energy of a mode, by E / E_max of that mode (the colour bar's scale)."""
    from matplotlib import colormaps

    e = np.asarray(energies, float)
    cmap = colormaps["viridis"]
    return [cmap(v) for v in e / max(float(e.max()), 1e-300)]


def _energy_legend(ax, lines, energies) -> None:
    """Legend with the lowest and highest energy (a colour bar gives the ones between)."""
    if not lines:
        return
    picks = [0] if len(lines) == 1 else [0, len(lines) - 1]
    ax.legend([lines[i] for i in picks], [f"E = {energies[i]:.3g} J" for i in picks], fontsize=7, loc="upper right")


def period_ratio(data: dict, posture: str) -> Figure:
    fig = Figure(figsize=(7, 4.5), layout="constrained")
    ax = fig.subplots()
    for mode_index, d in sorted(data.items()):
        ax.plot(d["energies"], d["periods"] / d["linear_period"], "o-", ms=3, label=f"M{mode_index}")
    ax.set_xscale("log")
    ax.set_xlabel("energy above equilibrium E [J]")
    ax.set_ylabel("period ratio T(E) / T(0) [-]")
    ax.set_title(f"Period ratio of the brake orbits ({posture})")
    ax.grid(True, alpha=0.3)
    ax.legend(ncol=2, fontsize=8)
    return fig


def _mode_grid(n: int):
    fig = Figure(figsize=(12, 7.5), layout="constrained")
    cols = 3 if n > 2 else n
    rows = int(np.ceil(n / cols))
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
    for ax in axes[n:]:
        ax.set_visible(False)
    return fig, axes[:n]


def phase_portraits(data: dict, posture: str) -> Figure:
    """Each mode's orbits in the phase plane of its dominant coordinate, coloured by energy."""
    fig, axes = _mode_grid(len(data))
    for ax, (mode_index, d) in zip(axes, sorted(data.items()), strict=True):
        k = AXIS_NAMES.index(str(d.get("dominant", "z")))
        pos, vel = _unit(k)
        colors = _energy_colors(d["energies"])
        lines = [ax.plot(c[:, k] - d["x_eq"][k], c[:, 6 + k], lw=0.8, color=col)[0]
                 for c, col in zip(d["clouds"], colors, strict=True)]
        ax.set_title(f"M{mode_index}: phase portrait along {AXIS_NAMES[k]}")
        ax.set_xlabel(f"{AXIS_NAMES[k]} - equilibrium [{pos}]")
        ax.set_ylabel(f"d{AXIS_NAMES[k]}/dt [{vel}]")
        ax.grid(True, alpha=0.3)
        _energy_legend(ax, lines, d["energies"])
    _energy_bar(fig, axes, data)
    fig.suptitle(f"Brake orbits ({posture}), one closed curve per energy")
    return fig


def _energy_bar(fig, axes, data) -> None:
    from matplotlib import colormaps
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize

    fig.colorbar(ScalarMappable(norm=Normalize(0.0, 1.0), cmap=colormaps["viridis"]), ax=list(axes), shrink=0.8,
                 label="orbit energy E / E_max of its mode [-] (legends: E in J)")


def com_paths(data: dict, posture: str) -> Figure:
    fig, axes = _mode_grid(len(data))
    for ax, (mode_index, d) in zip(axes, sorted(data.items()), strict=True):
        colors = _energy_colors(d["energies"])
        com = np.asarray(d["com"])
        ref = com[0].mean(axis=0) if len(com) else np.zeros(3)
        lines = [ax.plot((c[:, 0] - ref[0]) * 1e3, (c[:, 2] - ref[2]) * 1e3, lw=0.8, color=col)[0]
                 for c, col in zip(com, colors, strict=True)]
        ax.set_title(f"M{mode_index}: COM path, side view")
        ax.set_xlabel("x from the lowest orbit's centre [mm]")
        ax.set_ylabel("z from the lowest orbit's centre [mm]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
        _energy_legend(ax, lines, d["energies"])
    _energy_bar(fig, axes, data)
    fig.suptitle(f"Centre-of-mass paths of the brake orbits ({posture})")
    return fig


def singular_values(data: dict, posture: str) -> Figure:
    fig = Figure(figsize=(8, 4.5), layout="constrained")
    ax = fig.subplots()
    width = 0.8 / max(len(data), 1)
    for i, (mode_index, d) in enumerate(sorted(data.items())):
        sv = np.asarray(d["singular_values"])[:6]
        ax.bar(np.arange(1, len(sv) + 1) + (i - (len(data) - 1) / 2) * width, sv, width, label=f"M{mode_index}")
    ax.set_yscale("log")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("singular value index")
    ax.set_ylabel("normalised singular value [-]")
    ax.set_title(f"Nonlinearity of the modes' point clouds ({posture})")
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(ncol=3, fontsize=8)
    return fig
