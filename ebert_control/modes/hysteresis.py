"""Hysteresis of an excited mode: how far its path in the mode plane opens into a loop.

The mode plane: u1, the linear mode's unit direction in task space (rotations scaled by the
trunk's radius of gyration), and u2, the direction in which the displacement leaves u1 the
most (the first principal direction of what is left of it after taking out the part along
u1). A motion on a nonlinear normal mode is a brake orbit: it goes out and comes back along
the same (possibly bent) path, so its path in the plane encloses no area. A push off the
mode's direction opens the path into a loop, as a swing pushed off-centre circles. The
measure is the loop's area per cycle divided by the squared amplitude along u1,

    hysteresis = mean over whole cycles of |area enclosed by (s1, s2)| / A1^2

which is 0 on the mode, pi for a circle and pi A2 / A1 for an ellipse of half-axes A1
(along u1) and A2. A1 is the half range of s1 (2nd to 98th percentile, as
ebert-sim excite's amplitude)."""
from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from ..robot import Robot


def mode_plane(displacement: np.ndarray, direction: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(s1, s2) of a scaled displacement (n, 6) on the plane of `direction` (6,) and the
    displacement's largest departure from it."""
    u1 = direction / np.linalg.norm(direction)
    s1 = displacement @ u1
    rest = displacement - np.outer(s1, u1)
    rest_c = rest - rest.mean(axis=0)
    if not np.any(rest_c):
        return s1, np.zeros_like(s1)
    u2 = np.linalg.svd(rest_c, full_matrices=False)[2][0]
    return s1, rest @ u2


def loop_areas(s1: np.ndarray, s2: np.ndarray) -> np.ndarray:
    """Signed area (shoelace) enclosed by each whole cycle of the path, cycles cut where s1
    crosses its mean upwards."""
    c = s1 - s1.mean()
    ups = np.nonzero((c[:-1] < 0) & (c[1:] >= 0))[0] + 1
    areas = []
    for a, b in zip(ups[:-1], ups[1:], strict=False):
        x, y = s1[a:b + 1], s2[a:b + 1]
        areas.append(0.5 * float(np.sum(x[:-1] * y[1:] - x[1:] * y[:-1]) + (x[-1] * y[0] - x[0] * y[-1])))
    return np.array(areas)


def hysteresis(displacement: np.ndarray, direction: np.ndarray) -> dict:
    """{"hysteresis" (-), "loop_area_m2" (per cycle), "amplitude_m" (A1), "cross_amplitude_m" (A2),
    "cycles"}; hysteresis None without two whole cycles or any motion."""
    s1, s2 = mode_plane(np.asarray(displacement, dtype=float), np.asarray(direction, dtype=float))
    lo, hi = np.percentile(s1, [2, 98]) if len(s1) else (0.0, 0.0)
    a1 = 0.5 * float(hi - lo)
    lo2, hi2 = np.percentile(s2, [2, 98]) if len(s2) else (0.0, 0.0)
    areas = np.abs(loop_areas(s1, s2)) if len(s1) > 2 else np.zeros(0)
    if len(areas) < 2 or a1 <= 0:
        return {"hysteresis": None, "loop_area_m2": None, "amplitude_m": a1,
                "cross_amplitude_m": 0.5 * float(hi2 - lo2),
                "cycles": int(len(areas))}
    area = float(np.mean(areas))
    return {"hysteresis": area / a1 ** 2, "loop_area_m2": area, "amplitude_m": a1,
            "cross_amplitude_m": 0.5 * float(hi2 - lo2), "cycles": int(len(areas))}


def nnm_orbit_near(robot: Robot, posture: str, mode_index: int, modes_entry: Any, amplitude: float,
                   samples: int = 200) -> tuple[np.ndarray, np.ndarray, float, float] | None:
    """The brake orbit of the modes file's nnm table whose amplitude is nearest `amplitude`
    (m), integrated over one period from its turning point: poses (samples, 6) and velocities
    (samples, 6), or None without a table."""
    from ..model.conservative import PinnedTrunkModel
    from . import nnm

    table = modes_entry.nnm
    if table is None:
        return None
    k = int(np.argmin(np.abs(np.asarray(table.amplitude) - amplitude)))
    g = np.asarray(table.turning_points[2 * k].x)
    model = PinnedTrunkModel.for_posture(robot, posture)
    _, y = nnm.orbit(model, g, table.period[k], samples, rtol=1e-9, atol=1e-11)
    xd = np.array([model.xdot(y[:, i]) for i in range(y.shape[1])])
    return y[:6].T, xd, table.amplitude[k], table.energy[k]


def plane_figure(t: np.ndarray, x: np.ndarray, x_eq: np.ndarray, scale: np.ndarray, v: np.ndarray,
                 nnm_orbit: tuple[np.ndarray, np.ndarray, float, float] | None = None, title: str = "") -> Figure:
    """The run's path in the mode plane and its phase portrait along u1 (second half of the
    run), over the NNM orbit nearest its amplitude."""
    from matplotlib.figure import Figure

    d = (np.asarray(x) - x_eq) * scale
    direction = scale * v
    u1 = direction / np.linalg.norm(direction)
    s1, s2 = mode_plane(d, direction)
    rest = d - np.outer(d @ u1, u1)
    rest_c = rest - rest.mean(axis=0)
    u2 = np.linalg.svd(rest_c, full_matrices=False)[2][0] if np.any(rest_c) else np.zeros(6)
    v1 = np.gradient(s1, t)
    fig = Figure(figsize=(11, 4.5), layout="constrained")
    a, b = fig.subplots(1, 2)
    a.plot(s1 * 1e3, s2 * 1e3, lw=0.6, color="tab:blue", label="simulation")
    b.plot(s1 * 1e3, v1, lw=0.6, color="tab:blue", label="simulation")
    if nnm_orbit is not None:
        poses, vel, amp, energy = nnm_orbit
        dn = (poses - x_eq) * scale
        n1, n2 = dn @ u1, dn @ u2
        a.plot(n1 * 1e3, (n2 - (n2.mean() - s2.mean())) * 1e3, lw=1.6, color="k", ls="--",
               label=f"NNM orbit, {amp * 1e3:.1f} mm, E = {energy:.3g} J")
        b.plot(n1 * 1e3, (vel * scale) @ u1, lw=1.6, color="k", ls="--", label="NNM orbit")
    a.set_xlabel("s1: along the linear mode [mm]")
    a.set_ylabel("s2: largest departure from it [mm]")
    a.set_title("path in the mode plane (a loop: hysteresis)")
    b.set_xlabel("s1 [mm]")
    b.set_ylabel("ds1/dt [m/s]")
    b.set_title("phase portrait along the mode")
    for ax in (a, b):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    fig.suptitle(title, fontsize=10)
    return fig
