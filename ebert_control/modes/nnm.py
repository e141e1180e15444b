"""Nonlinear normal modes as families of brake orbits (docs/method.md section 1).

A brake orbit starts at rest at a turning point G (the generator) and comes to rest again
at the opposite turning point after half a period. For each energy E above the equilibrium
we solve, by shooting, the 7 equations

    velocity(tau; G) = 0        (6: the trunk is at rest again at tau = T/2)
    V(G) - V(x_eq)  = E         (1: the energy level)

for the 7 unknowns (G, tau). `continue_family` steps through given energies (secant
predictor, Newton corrector with a finite-difference Jacobian that Broyden updates keep
between steps, one integration per iteration).

`continue_to_edge` follows the family by pseudo-arclength continuation in (G, tau, a) with
a = sqrt(E): the energy is an unknown like the others, so a fold where E turns back (or the
period turns) does not stop it. It stops where the pinned-feet model stops being valid over
an orbit (`Validity`): a foot's normal force reaches zero (the foot would lift), a spring
torque reaches the joint torque limit (5 N m, the commands' deflection limit), or a leg
leaves its workspace (the hip-to-foot distance leaves the two-link reach, or a link angle
its position limits). The edge is located by regula falsi on the validity margin along the
arclength, so the last orbit of the family is the one at the edge.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..model.conservative import PinnedTrunkModel
from ..model.kinematics import leg_fk, rot_rpy
from .linear import LinearAnalysis, task_scale


class ContinuationError(RuntimeError):
    pass


@dataclass
class BrakeOrbit:
    energy: float              # J above the equilibrium
    generator: np.ndarray      # (6,) turning point G(E)
    period: float              # s, T(E) = 2 tau
    residual: float            # |velocity at T/2| (scaled)
    opposite: np.ndarray | None = None      # (6,) the other turning point, at T/2
    validity: Validity | None = None


@dataclass
class ModeFamily:
    mode: int
    linear_period: float
    orbits: list[BrakeOrbit] = field(default_factory=list)
    stop_reason: str = ""          # continue_to_edge: why the family ends

    @property
    def energies(self) -> np.ndarray:
        return np.array([o.energy for o in self.orbits])

    @property
    def periods(self) -> np.ndarray:
        return np.array([o.period for o in self.orbits])

    @property
    def generators(self) -> np.ndarray:
        return np.array([o.generator for o in self.orbits])


class BrakeOrbitSolver:
    def __init__(self, model: PinnedTrunkModel, analysis: LinearAnalysis, rtol: float = 1e-11,
                 atol: float = 1e-13, broyden: bool = True):
        self.model = model
        self.analysis = analysis
        self.x_eq = analysis.x_eq
        self.v_eq = model.potential(self.x_eq)
        self.scale = task_scale(model.robot)
        self.rtol, self.atol = rtol, atol
        self.broyden = broyden      # False: plain Newton, a fresh FD Jacobian every iteration

    # Unknowns z = (S (G - x_eq), tau): scaled so translations and rotations weigh alike.
    def _unpack(self, z: np.ndarray) -> tuple[np.ndarray, float]:
        return self.x_eq + z[:6] / self.scale, z[6]

    def residual(self, z: np.ndarray, energy: float) -> np.ndarray:
        g, tau = self._unpack(z)
        if tau <= 0:
            raise ContinuationError(f"non-positive half period {tau}")
        sol = self.model.integrate(np.concatenate([g, np.zeros(6)]), tau, rtol=self.rtol, atol=self.atol)
        end = sol.y[:, -1]
        vel = np.concatenate([end[6:9], end[9:12] * self.scale[3:]])
        return np.concatenate([vel, [(self.model.potential(g) - self.v_eq - energy) / max(energy, 1e-12)]])

    def jacobian(self, z: np.ndarray, energy: float, f0: np.ndarray | None = None) -> np.ndarray:
        f0 = self.residual(z, energy) if f0 is None else f0
        jac = np.empty((7, 7))
        for k in range(7):
            h = 1e-7 * max(1.0, abs(z[k])) if k == 6 else 1e-7
            dz = np.zeros(7)
            dz[k] = h
            jac[:, k] = (self.residual(z + dz, energy) - f0) / h
        return jac

    def initial_guess(self, mode_index: int, energy: float) -> np.ndarray:
        m = self.analysis.modes[mode_index - 1]
        omega = 2 * np.pi * m.frequency_hz
        amp = np.sqrt(2 * energy) / omega                   # V - V_eq = 0.5 a^2 omega^2 along v_mass
        return np.concatenate([self.scale * amp * m.v_mass, [np.pi / omega]])

    def correct(self, z: np.ndarray, energy: float, jac: np.ndarray, tol: float = 1e-10,
                max_iter: int = 12) -> tuple[np.ndarray, np.ndarray, np.floating]:
        """Newton with Broyden rank-one updates of jac; returns (z, jac, |residual|)."""
        f = self.residual(z, energy)
        for _ in range(max_iter):
            norm = np.linalg.norm(f)
            if norm < tol:
                return z, jac, norm
            if not self.broyden:
                jac = self.jacobian(z, energy, f)
            dz = -np.linalg.solve(jac, f)
            z_new = z + dz
            f_new = self.residual(z_new, energy)
            if np.linalg.norm(f_new) > 2 * norm:
                # Broyden has drifted: refresh the Jacobian and retry from z.
                jac = self.jacobian(z, energy, f)
                continue
            jac = jac + np.outer(f_new - f - jac @ dz, dz) / (dz @ dz)
            z, f = z_new, f_new
        norm = np.linalg.norm(f)
        if norm < 1e3 * tol:
            return z, jac, norm
        raise ContinuationError(f"Newton did not converge at E = {energy:.3e} J (|residual| = {norm:.2e})")


def default_max_energy(solver: BrakeOrbitSolver, mode_index: int, amplitude: float = 0.02) -> float:
    """Energy (J) at which the linear mode's amplitude, rotations scaled, reaches `amplitude` (m)."""
    m = solver.analysis.modes[mode_index - 1]
    omega = 2 * np.pi * m.frequency_hz
    return 0.5 * (amplitude * omega / np.linalg.norm(solver.scale * m.v_mass)) ** 2


def continue_family(solver: BrakeOrbitSolver, mode_index: int, energies: Iterable[float],
                    progress: Callable[[int, float], object] | None = None) -> ModeFamily:
    """Brake orbits of `mode` at increasing `energies` (J), continued from the linear mode."""
    energies = np.asarray(sorted(energies), dtype=float)
    lin = solver.analysis.modes[mode_index - 1]
    family = ModeFamily(mode_index, 1.0 / lin.frequency_hz)
    z = solver.initial_guess(mode_index, energies[0])
    jac = solver.jacobian(z, energies[0])
    previous: list[tuple[float, np.ndarray]] = []
    for energy in energies:
        if len(previous) >= 2:
            (e1, z1), (e2, z2) = previous[-2:]
            # Generators scale like sqrt(E) near equilibrium: extrapolate in sqrt(E).
            s1, s2, s = np.sqrt(e1), np.sqrt(e2), np.sqrt(energy)
            z = z2 + (z2 - z1) * (s - s2) / (s2 - s1)
        elif previous:
            e1, z1 = previous[-1]
            z = z1.copy()
            z[:6] *= np.sqrt(energy / e1)
        z, jac, res = solver.correct(z, energy, jac)
        g, tau = solver._unpack(z)
        family.orbits.append(BrakeOrbit(float(energy), g, float(2 * tau), float(res)))
        previous.append((energy, z.copy()))
        if progress is not None:
            progress(mode_index, energy)
    return family


def orbit(model: PinnedTrunkModel, generator: np.ndarray, period: float, samples: int = 200, rtol: float = 1e-11,
          atol: float = 1e-13) -> tuple[np.ndarray, np.ndarray]:
    """Integrate one full period from the generator at rest: times, states (12, samples)."""
    t = np.linspace(0.0, period, samples)
    sol = model.integrate(np.concatenate([generator, np.zeros(6)]), period, rtol=rtol, atol=atol, t_eval=t)
    return sol.t, sol.y


def nonlinearity(points: np.ndarray) -> np.ndarray:
    """Normalised singular values (sum 1) of the centred point cloud (m, 12) of [x, xd]."""
    centred = points - points.mean(axis=0)
    sv = np.linalg.svd(centred, compute_uv=False)
    return sv / sv.sum()


# ---- validity of the pinned-feet model along an orbit ------------------------------------------

VALIDITY_REASONS = {
    "normal_force": "a foot's normal force reaches zero (the foot would lift)",
    "spring_torque": "a spring torque reaches the joint torque limit",
    "reach": "a leg leaves its workspace (hip-to-foot distance at the two-link reach)",
    "position_limit": "a leg leaves its workspace (a link angle at its position limit)",
}


@dataclass(frozen=True)
class Validity:
    """The pinned-feet model's margins over the configurations of one orbit.

    Each margin is normalised so that 1 is comfortable and 0 is the edge: the smallest foot
    normal force over a quarter of the weight (the static share of a foot), the torque limit
    minus the largest |spring torque| over the limit, the smallest distance of a hip-to-foot
    distance from the two-link reach limits over 1 cm, the smallest distance of a link angle
    from its position limits over 0.1 rad."""

    normal_force_min: float        # N
    spring_torque_max: float       # N m
    reach_margin_min: float        # m
    position_margin_min: float     # rad
    margins: dict[str, float]

    @property
    def margin(self) -> float:
        return min(self.margins.values())

    @property
    def limiting(self) -> str:
        return min(self.margins, key=self.margins.__getitem__)


class ValidityChecker:
    def __init__(self, model: PinnedTrunkModel, torque_limit: float | None = None,
                 position_limits: Any = None, ignore: Iterable[str] = ()) -> None:
        """ignore: margins that do not end the family (("normal_force",): feet held down, as
        the simulator's pinned feet are; the normal force is still reported)."""
        unknown = set(ignore) - set(VALIDITY_REASONS)
        if unknown:
            raise ValueError(f"unknown validity margin(s) {sorted(unknown)} ({', '.join(VALIDITY_REASONS)})")
        self.ignore = frozenset(ignore)
        self.model = model
        robot = model.robot
        self.torque_limit = robot.joint_max_torque if torque_limit is None else torque_limit
        if position_limits is None:
            from .. import config

            position_limits = config.load("bridge").safety.position_limits
        # the bridge's settings (typed) or a plain {joint type: [lower, upper]}
        limits = position_limits if isinstance(position_limits, Mapping) else {
            j: getattr(position_limits, j) for j in ("shoulder", "hip", "knee")}
        lo = np.array([limits[j][0] for j in ("shoulder", "hip", "knee")] * 4)
        hi = np.array([limits[j][1] for j in ("shoulder", "hip", "knee")] * 4)
        self.lo, self.hi = lo, hi
        self.reach = (abs(robot.thigh - robot.shank), robot.thigh + robot.shank)
        self.share = model.weight / 4

    def foot_forces(self, x: np.ndarray, q: np.ndarray | None = None) -> np.ndarray:
        """Ground forces on the feet (4, 3), world frame: massless legs pass the spring torques
        through, tau + J_leg^T f = 0 in the trunk frame."""
        q = self.model.joints(x) if q is None else q
        tau = self.model.spring_torque(q).reshape(4, 3)
        _, jac = leg_fk(self.model.robot, q)
        f_trunk = -np.linalg.solve(np.transpose(jac, (0, 2, 1)), tau[:, :, None])[:, :, 0]
        return f_trunk @ rot_rpy(x[3:]).T

    def check(self, poses: np.ndarray) -> Validity:
        """poses (n, 6): configurations of an orbit."""
        n_min, t_max, r_min, p_min = math.inf, 0.0, math.inf, math.inf
        robot = self.model.robot
        for x in poses:
            r, _ = self.model.leg_vectors(x)
            rho = np.hypot(r[:, 0], np.hypot(r[:, 1], r[:, 2]) - robot.hip_offset)
            r_min = min(r_min, float(np.min(np.minimum(rho - self.reach[0], self.reach[1] - rho))))
            if r_min <= 0:
                break
            q = self.model.joints(x)
            p_min = min(p_min, float(np.min(np.minimum(q - self.lo, self.hi - q))))
            t_max = max(t_max, float(np.max(np.abs(self.model.spring_torque(q)))))
            n_min = min(n_min, float(self.foot_forces(x, q)[:, 2].min()))
        if r_min <= 0:
            return Validity(n_min, t_max, r_min, p_min, {"reach": r_min / 0.01})
        margins = {"normal_force": n_min / self.share, "spring_torque": (self.torque_limit - t_max) / self.torque_limit,
                   "reach": r_min / 0.01, "position_limit": p_min / 0.1}
        return Validity(n_min, t_max, r_min, p_min, {k: v for k, v in margins.items() if k not in self.ignore})


def checked(o: BrakeOrbit) -> Validity:
    """The validity of an orbit the pseudo-arclength continuation produced (it checks each)."""
    if o.validity is None:
        raise ValueError(f"the orbit at E = {o.energy:.3e} J was not checked for validity")
    return o.validity


# ---- pseudo-arclength continuation to the edge of validity ---------------------------------------

@dataclass
class _Point:
    u: np.ndarray          # scaled unknowns (z / A_ref, tau / tau0, a / a_ref)
    jac: np.ndarray        # (7, 8) d velocity-and-energy residual / du
    tangent: np.ndarray    # (8,) unit, increasing arclength
    orbit: BrakeOrbit


class ArclengthContinuation:
    """Brake-orbit family in u = (S (G - x_eq) / A_ref, tau / tau0, sqrt(E) / a_ref): each
    unknown moves by about 1 when the mode's amplitude grows by A_ref (m, rotations scaled)."""

    def __init__(self, solver: BrakeOrbitSolver, mode_index: int, checker: ValidityChecker | None = None,
                 a_ref: float = 0.02, tol: float | None = None, samples: int = 60) -> None:
        self.solver = solver
        self.mode = mode_index
        self.checker = checker or ValidityChecker(solver.model)
        lin = solver.analysis.modes[mode_index - 1]
        self.tau0 = 0.5 / lin.frequency_hz
        self.a_ref = a_ref
        self.e_ref = default_max_energy(solver, mode_index, a_ref)
        self.w = np.concatenate([np.full(6, 1.0 / a_ref), [1.0 / self.tau0], [1.0 / math.sqrt(self.e_ref)]])
        self.tol = max(1e-9, 10 * solver.rtol) if tol is None else tol     # |velocity residual|, m/s
        self.samples = samples
        self.integrations = 0

    def _y(self, u: np.ndarray) -> np.ndarray:
        return u / self.w                  # (z (6), tau, a)

    def residual(self, u: np.ndarray) -> np.ndarray:
        y = self._y(u)
        g, tau = self.solver._unpack(y[:7])
        if tau <= 0 or y[7] <= 0:
            raise ContinuationError(f"left the family's domain (tau {tau:.3g} s, sqrt(E) {y[7]:.3g})")
        self.integrations += 1
        try:
            sol = self.solver.model.integrate(np.concatenate([g, np.zeros(6)]), tau,
                                              rtol=self.solver.rtol, atol=self.solver.atol)
        except ValueError as exc:          # a leg out of reach on the way
            raise ContinuationError(str(exc)) from None
        if sol.status != 0:
            raise ContinuationError(f"integration failed: {sol.message}")
        end = sol.y[:, -1]
        vel = np.concatenate([end[6:9], end[9:12] * self.solver.scale[3:]])
        de = self.solver.model.potential(g) - self.solver.v_eq
        return np.concatenate([vel, [math.sqrt(max(de, 0.0)) - y[7]]])

    def jacobian(self, u: np.ndarray, f0: np.ndarray | None = None) -> np.ndarray:
        f0 = self.residual(u) if f0 is None else f0
        jac = np.empty((7, 8))
        for k in range(7):
            h = 1e-6
            du = np.zeros(8)
            du[k] = h
            jac[:, k] = (self.residual(u + du) - f0) / h
        jac[:, 7] = 0.0
        jac[6, 7] = -1.0 / self.w[7]          # d(sqrt(V - V_eq) - a)/du_a
        return jac

    @staticmethod
    def tangent(jac: np.ndarray, previous: np.ndarray | None = None) -> np.ndarray:
        t = np.linalg.svd(jac)[2][-1]
        if previous is not None:
            return t if t @ previous > 0 else -t
        return t if t[7] > 0 else -t

    def _point(self, u: np.ndarray, jac: np.ndarray, previous_tangent: np.ndarray | None,
               residual: np.ndarray) -> _Point:
        y = self._y(u)
        g, tau = self.solver._unpack(y[:7])
        self.integrations += 1
        t = np.linspace(0.0, tau, self.samples)
        sol = self.solver.model.integrate(np.concatenate([g, np.zeros(6)]), tau, rtol=self.solver.rtol,
                                          atol=self.solver.atol, t_eval=t)
        poses = sol.y[:6].T                       # a brake orbit retraces this half on its way back
        orbit = BrakeOrbit(float(self.solver.model.potential(g) - self.solver.v_eq), g, float(2 * tau),
                           float(np.linalg.norm(residual)), poses[-1].copy(), self.checker.check(poses))
        return _Point(u, jac, self.tangent(jac, previous_tangent), orbit)

    def start(self, amplitude: float = 0.002) -> _Point:
        e0 = default_max_energy(self.solver, self.mode, amplitude)
        z = self.solver.initial_guess(self.mode, e0)
        jac7 = self.solver.jacobian(z, e0)
        z, _, _ = self.solver.correct(z, e0, jac7)
        u = np.concatenate([z, [math.sqrt(e0)]]) * self.w
        f = self.residual(u)
        jac = self.jacobian(u, f)
        return self._point(u, jac, None, f)

    def step(self, p: _Point, ds: float, max_iter: int = 8) -> tuple[_Point, int]:
        """Predictor along the tangent, Newton-Broyden corrector on the arclength condition
        t.(u - u_p) = ds. Returns (point, iterations)."""
        u = p.u + ds * p.tangent
        jac = p.jac.copy()
        f = self.residual(u)
        for it in range(1, max_iter + 1):
            g = p.tangent @ (u - p.u) - ds
            full = np.concatenate([f, [g]])
            if np.linalg.norm(f) < self.tol and abs(g) < 1e-9:
                return self._point(u, jac, p.tangent, f), it
            a = np.vstack([jac, p.tangent])
            du = -np.linalg.solve(a, full)
            u_new = u + du
            f_new = self.residual(u_new)
            if np.linalg.norm(f_new) > 2 * np.linalg.norm(f) + 1e-8:
                jac = self.jacobian(u, f)         # Broyden has drifted: a fresh Jacobian, retry from u
                continue
            jac = jac + np.outer(f_new - f - jac @ du, du) / (du @ du)
            jac[:, 7] = 0.0
            jac[6, 7] = -1.0 / self.w[7]
            u, f = u_new, f_new
        raise ContinuationError(f"corrector did not converge (|residual| {np.linalg.norm(f):.2e})")

    def run(self, ds: float = 0.1, ds_min: float = 1e-3, ds_max: float = 0.3, max_steps: int = 80,
            edge_tol: float = 0.01, progress: Callable[[int, BrakeOrbit], object] | None = None) -> ModeFamily:
        """The family from 2 mm to the edge of validity (or the step budget)."""
        lin = self.solver.analysis.modes[self.mode - 1]
        family = ModeFamily(self.mode, 1.0 / lin.frequency_hz)
        p = self.start()
        if checked(p.orbit).margin <= 0:
            family.orbits.append(p.orbit)
            family.stop_reason = f"invalid at the smallest amplitude: {VALIDITY_REASONS[checked(p.orbit).limiting]}"
            return family
        family.orbits.append(p.orbit)
        stalled = 0
        for _ in range(max_steps):
            try:
                q, iters = self.step(p, ds)
            except ContinuationError as exc:
                ds *= 0.5
                if ds < ds_min:
                    family.stop_reason = f"continuation failed: {exc}"
                    return family
                p.jac = self.jacobian(p.u)
                p.tangent = self.tangent(p.jac, p.tangent)
                continue
            if checked(q.orbit).margin <= 0:
                family.orbits.append(self._edge(p, q, ds, edge_tol))
                v = checked(family.orbits[-1])
                family.stop_reason = VALIDITY_REASONS[v.limiting]
                return family
            if q.orbit.energy < p.orbit.energy and q.orbit.energy < family.orbits[0].energy:
                family.stop_reason = "the family turned back towards the equilibrium"
                return family
            if iters > 4:
                # a slow corrector: the Broyden Jacobian (and so the tangent) has drifted
                q.jac = self.jacobian(q.u)
                q.tangent = self.tangent(q.jac, p.tangent)
            family.orbits.append(q.orbit)
            if progress is not None:
                progress(self.mode, q.orbit)
            grew = abs(q.orbit.energy - p.orbit.energy) > 1e-4 * p.orbit.energy \
                or abs(q.orbit.period - p.orbit.period) > 1e-5 * p.orbit.period
            stalled = 0 if grew else stalled + 1
            if stalled >= 8:
                family.stop_reason = (f"continuation stalled at E = {q.orbit.energy:.4g} J (8 steps without a change "
                                      "in energy or period: a branch point of the family?)")
                return family
            p = q
            ds = min(ds_max, ds * 1.5) if iters <= 3 else (max(ds_min, ds * 0.7) if iters > 5 else ds)
        family.stop_reason = f"step budget ({max_steps} steps) spent before the edge of validity"
        return family

    def _edge(self, p: _Point, q: _Point, ds: float, edge_tol: float, max_iter: int = 6) -> BrakeOrbit:
        """The orbit where the validity margin is 0, by regula falsi on the step length from p."""
        lo, hi = 0.0, ds
        m_lo, m_hi = checked(p.orbit).margin, checked(q.orbit).margin
        best = q.orbit
        for _ in range(max_iter):
            s = lo + (hi - lo) * m_lo / (m_lo - m_hi)
            s = min(max(s, lo + 0.05 * (hi - lo)), hi - 0.05 * (hi - lo))
            try:
                r, _ = self.step(p, s)
            except ContinuationError:
                break
            m = checked(r.orbit).margin
            if m > 0:
                lo, m_lo = s, m
                best = r.orbit
            else:
                hi, m_hi = s, m
                best = r.orbit if abs(m) < abs(checked(best).margin) or checked(best).margin > 0 else best
            if abs(m) < edge_tol:
                return r.orbit
        return best


def lift_off_energy(family: ModeFamily, checker: ValidityChecker, edge_tol: float = 0.01) -> float | None:
    """The energy (J) at which a foot's smallest normal force over the orbit first reaches
    zero (to edge_tol of a foot's static share, the edge's tolerance), interpolated between
    orbits; None if it never does."""
    e = family.energies
    n = np.array([checked(o).normal_force_min for o in family.orbits]) - edge_tol * checker.share
    below = np.nonzero(n <= 0)[0]
    if not len(below):
        return None
    k = int(below[0])
    if k == 0:
        return float(e[0])
    return float(e[k - 1] + (e[k] - e[k - 1]) * n[k - 1] / (n[k - 1] - n[k]))


# ---- quantities along a family ----------------------------------------------------------------------

def mode_amplitude(solver: BrakeOrbitSolver, mode_index: int, poses: np.ndarray) -> float:
    """Half the range of the displacement along the linear mode's unit direction (rotations
    scaled), as ebert-sim excite measures it."""
    sv = solver.scale * solver.analysis.modes[mode_index - 1].v
    d = ((poses - solver.x_eq) * solver.scale) @ (sv / np.linalg.norm(sv))
    return 0.5 * float(d.max() - d.min())


def motion_direction(model: PinnedTrunkModel, x: np.ndarray) -> np.ndarray:
    """Unit joint-space direction of the motion that starts from rest at x: the trunk's
    acceleration M_x^-1 (-grad V) mapped through the leg kinematics (at rest qdd = J_ik xdd)."""
    xdd = np.linalg.solve(model.mass_matrix(x), -model.gradient(x))
    d = model.ik_jacobian(x) @ xdd
    return d / np.linalg.norm(d)
