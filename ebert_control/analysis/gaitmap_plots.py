"""Plots of the gait map (ebert-sim gaitmap) and of a drive run (ebert-sim drive)."""
from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure


def gaitmap_speed(points: dict, title: str = "") -> Figure:
    """Per mode: forward speed vs theta_hat, one line per step scale; fallen points as x."""
    modes = sorted(points)
    cols = min(3, max(1, len(modes)))
    rows = (len(modes) + cols - 1) // cols
    fig = Figure(figsize=(4.2 * cols, 3.2 * rows), layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
    # strict=False: the grid's last row may hold more axes than there are modes
    for ax, m in zip(axes, modes, strict=False):
        pts = points[m]
        for scale in sorted({p["step_scale"] for p in pts}):
            row = sorted((p for p in pts if p["step_scale"] == scale), key=lambda p: p["theta_hat"])
            th = np.array([p["theta_hat"] for p in row])
            v = np.array([p["velocity_mps"] for p in row])
            up = np.array([p["upright"] for p in row], bool)
            line, = ax.plot(th, v, "-o", ms=4, label=f"steps x {scale:g}")
            ax.scatter(th[~up], v[~up], marker="x", s=40, color="tab:red", zorder=3)
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_title(f"M{m}", fontsize=10)
        ax.set_xlabel("theta_hat [rad]")
        ax.set_ylabel("forward speed [m/s]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    for ax in axes[len(modes):]:
        ax.set_visible(False)
    fig.suptitle(title + " (x: fell)", fontsize=10)
    return fig


def gaitmap_cost(points: dict, title: str = "") -> Figure:
    """Across modes: forward speed vs cost of transport (upright points), or vs stride frequency
    where the map has no cost of transport."""
    fig = Figure(figsize=(7, 4.5), layout="constrained")
    ax = fig.subplots()
    cot = any("cost_of_transport" in p for pts in points.values() for p in pts)
    key, label = ("cost_of_transport", "cost of transport [-]") if cot else ("stride_hz", "stride frequency [Hz]")
    for m in sorted(points):
        pts = [p for p in points[m] if p["upright"] and key in p]
        ax.scatter([p[key] for p in pts], [p["velocity_mps"] for p in pts], s=18, label=f"M{m}")
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_xlabel(label)
    ax.set_ylabel("forward speed [m/s]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title + ("" if cot else " (cost of transport not measured: stride frequency instead)"), fontsize=10)
    return fig


def drive(traces: list, runs: list, window: float = 2.0, title: str = "") -> Figure:
    """Commanded vs achieved speed over time (achieved: x displacement over the last `window` s),
    with the mode in use; one panel per run from rest (or one for a continuous run)."""
    fig = Figure(figsize=(9, 2.6 * len(traces) + 0.6), layout="constrained")
    axes = np.atleast_1d(fig.subplots(len(traces), 1, squeeze=False)).ravel()
    for ax, tr in zip(axes, traces, strict=True):
        t = np.asarray(tr["t"])
        x = np.asarray(tr["x"])[:, 0]
        dt = t[1] - t[0] if len(t) > 1 else 0.1
        k = max(1, int(round(window / dt)))
        v = np.full(len(t), np.nan)
        v[k:] = (x[k:] - x[:-k]) / (t[k:] - t[:-k])
        ax.plot(t, tr["commanded"], color="k", lw=1.2, label="commanded")
        ax.plot(t, tr["expected"], color="tab:gray", lw=0.8, ls=":", label="map's speed of the chosen point")
        ax.plot(t, v, color="tab:blue", lw=1.0, label=f"achieved ({window:g} s window)")
        ax2 = ax.twinx()
        ax2.step(t, tr["mode"], where="post", color="tab:orange", lw=0.8, alpha=0.7)
        ax2.set_ylabel("mode", color="tab:orange")
        ax2.set_ylim(0.5, 6.5)
        ax.set_ylabel("forward speed [m/s]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="upper left")
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title, fontsize=10)
    return fig
