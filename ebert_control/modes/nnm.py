"""Nonlinear normal modes as families of brake orbits (docs/method.md section 1).

A brake orbit starts at rest at a turning point G (the generator) and comes to rest again
at the opposite turning point after half a period. For each energy E above the equilibrium
we solve, by shooting, the 7 equations

    velocity(tau; G) = 0        (6: the trunk is at rest again at tau = T/2)
    V(G) - V(x_eq)  = E         (1: the energy level)

for the 7 unknowns (G, tau). The family is continued in E from the linear mode: secant
predictor from the two previous solutions, Newton corrector with a finite-difference
Jacobian that Broyden updates keep between steps (one integration per iteration).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..model.conservative import PinnedTrunkModel
from .linear import LinearAnalysis, task_scale


class ContinuationError(RuntimeError):
    pass


@dataclass
class BrakeOrbit:
    energy: float              # J above the equilibrium
    generator: np.ndarray      # (6,) turning point G(E)
    period: float              # s, T(E) = 2 tau
    residual: float            # |velocity at T/2| (scaled)


@dataclass
class ModeFamily:
    mode: int
    linear_period: float
    orbits: list[BrakeOrbit] = field(default_factory=list)

    @property
    def energies(self):
        return np.array([o.energy for o in self.orbits])

    @property
    def periods(self):
        return np.array([o.period for o in self.orbits])

    @property
    def generators(self):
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
    def _unpack(self, z):
        return self.x_eq + z[:6] / self.scale, z[6]

    def residual(self, z, energy):
        g, tau = self._unpack(z)
        if tau <= 0:
            raise ContinuationError(f"non-positive half period {tau}")
        sol = self.model.integrate(np.concatenate([g, np.zeros(6)]), tau, rtol=self.rtol, atol=self.atol)
        end = sol.y[:, -1]
        vel = np.concatenate([end[6:9], end[9:12] * self.scale[3:]])
        return np.concatenate([vel, [(self.model.potential(g) - self.v_eq - energy) / max(energy, 1e-12)]])

    def jacobian(self, z, energy, f0=None):
        f0 = self.residual(z, energy) if f0 is None else f0
        jac = np.empty((7, 7))
        for k in range(7):
            h = 1e-7 * max(1.0, abs(z[k])) if k == 6 else 1e-7
            dz = np.zeros(7)
            dz[k] = h
            jac[:, k] = (self.residual(z + dz, energy) - f0) / h
        return jac

    def initial_guess(self, mode: int, energy: float):
        m = self.analysis.modes[mode - 1]
        omega = 2 * np.pi * m.frequency_hz
        amp = np.sqrt(2 * energy) / omega                   # V - V_eq = 0.5 a^2 omega^2 along v_mass
        return np.concatenate([self.scale * amp * m.v_mass, [np.pi / omega]])

    def correct(self, z, energy, jac, tol=1e-10, max_iter=12):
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


def default_max_energy(solver: BrakeOrbitSolver, mode: int, amplitude: float = 0.02) -> float:
    """Energy (J) at which the linear mode's amplitude, rotations scaled, reaches `amplitude` (m)."""
    m = solver.analysis.modes[mode - 1]
    omega = 2 * np.pi * m.frequency_hz
    return 0.5 * (amplitude * omega / np.linalg.norm(solver.scale * m.v_mass)) ** 2


def continue_family(solver: BrakeOrbitSolver, mode: int, energies, progress=None) -> ModeFamily:
    """Brake orbits of `mode` at increasing `energies` (J), continued from the linear mode."""
    energies = np.asarray(sorted(energies), dtype=float)
    lin = solver.analysis.modes[mode - 1]
    family = ModeFamily(mode, 1.0 / lin.frequency_hz)
    z = solver.initial_guess(mode, energies[0])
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
            progress(mode, energy)
    return family


def orbit(model: PinnedTrunkModel, generator, period, samples: int = 200, rtol=1e-11, atol=1e-13):
    """Integrate one full period from the generator at rest: times, states (12, samples)."""
    t = np.linspace(0.0, period, samples)
    sol = model.integrate(np.concatenate([generator, np.zeros(6)]), period, rtol=rtol, atol=atol, t_eval=t)
    return sol.t, sol.y


def nonlinearity(points: np.ndarray) -> np.ndarray:
    """Normalised singular values (sum 1) of the centred point cloud (m, 12) of [x, xd]."""
    centred = points - points.mean(axis=0)
    sv = np.linalg.svd(centred, compute_uv=False)
    return sv / sv.sum()
