"""Gait selection for a commanded forward speed (no ROS): which mode and which parameters, from a
gait map (config/gaitmap.yaml, written by `ebert-sim gaitmap`), and how to get there.

The map holds, per mode, measured points: theta_hat, a scale of the mode's step lengths, and
what the simulation saw (forward speed, its slowest segment, cost of transport when measured,
upright). Per mode the selector keeps the *front*: the upright points that walk forward in every
segment of their measuring window (a point that stalls or walks back for a while is no gait to
hold a speed with), sorted by speed, less those that a point at most FRONT_BAND (1 cm/s)
faster beats on cost. A commanded speed inside a mode's front is served by interpolating
theta_hat and the step scale linearly between the two front points that bracket it; the expected
cost is interpolated the same way. Two neighbours of the front with a failed point of the map
between them (in the box their theta_hat and step scales span; failed: fallen, not forward, or
stalling) are not interpolated: that mode does not serve the speeds between them. The mode is
the one with the lowest expected cost at that speed (lowest mode number where the map has no
cost); a speed no mode serves gets the nearest served speed's point (the fastest point for a
faster command than any mode reaches: `saturated`), one below STOP_SPEED (5 mm/s) stops
stepping.

Hysteresis: the running mode is kept while it reaches the command and no other mode is cheaper
by more than `switch_margin` (relative), nor is a switch made within `dwell_s` of the last one.

A mode change is a controlled transition, never a jump: WINDING (the gait goes on while
theta_hat and the step scale fall linearly to zero in `wind_s`: a gait stopped at full swing can
roll the trunk over, seen in simulation with M3), STOPPING (the controller's stop: the motors
return to theta0 at its stop rate and the controller reports HOLD), DECAY (`decay_s` in HOLD
while the free oscillation dies down), then the next mode's EXCITE for `excite_s` (the controller
kicks from rest, at the target point's theta_hat), then STEP. Within a mode theta_hat and the
step scale move towards their targets at `theta_hat_rate` and `scale_rate` per second. The
controller rate-limits its output in every case; the selector adds that it never changes the
mode while the controller moves, and never changes theta_hat or the steps by more than its rates
allow.

Invariants (property-tested): (1) the mode changes only while the controller reports rest
(HOLD), after DECAY; (2) while the controller moves in one mode, |delta theta_hat| <=
theta_hat_rate x dt and |delta scale| <= scale_rate x dt per update, or (WINDING) the value at
its start x dt / wind_s (from rest the next mode starts at its point: the controller's kick moves
the output there at its velocity limit); (3) a steady command a front serves ends in STEP at the
interpolated point, whose expected speed is the command; (4) a command that dithers around a
boundary between two modes by less than the margin makes at most one switch per dwell; (5)
operating_mode is only one of hold/stop/excite/step, and step only in the stepping posture's
mode the map names.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

STOP_SPEED = 0.005        # m/s: a command below this stops stepping


@dataclass(frozen=True)
class Point:
    theta_hat: float                  # rad
    step_scale: float                 # x the mode's base step
    velocity_mps: float
    cost: float | None = None         # cost of transport (dimensionless), None when not measured
    velocity_min_mps: float | None = None   # the slowest segment of the measuring window, None: not measured


@dataclass(frozen=True)
class ModeMap:
    mode: int
    base_step: tuple                  # 8 values: [FR, FL, HR, HL] x [hip, knee], rad
    eps_tau: float
    velocity_limit: float
    front: tuple                      # Points, slow to fast
    breaks: frozenset = frozenset()   # i: no interpolation between front[i] and front[i + 1]

    def _broken(self, v: float) -> int | None:
        """The index i of the broken segment whose open speed interval holds v, else None."""
        f = self.front
        for i in self.breaks:
            if f[i].velocity_mps < v < f[i + 1].velocity_mps:
                return i
        return None

    def reaches(self, v: float) -> bool:
        """v lies on the front: within its speeds and in no broken segment."""
        return self.v_min <= v <= self.v_max and self._broken(v) is None

    def nearest(self, v: float) -> float:
        """The speed nearest v that the front serves (v itself when it reaches v)."""
        if v <= self.v_min:
            return self.v_min
        if v >= self.v_max:
            return self.v_max
        i = self._broken(v)
        if i is None:
            return v
        lo, hi = self.front[i].velocity_mps, self.front[i + 1].velocity_mps
        return lo if v - lo <= hi - v else hi

    @property
    def v_min(self) -> float:
        return self.front[0].velocity_mps

    @property
    def v_max(self) -> float:
        return self.front[-1].velocity_mps

    def at(self, v: float) -> tuple[float, float, float, float | None]:
        """(theta_hat, step_scale, expected speed, expected cost) for speed v, clamped to the front
        (in a broken segment: its nearer end)."""
        v = self.nearest(v)
        f = self.front
        if v <= f[0].velocity_mps or len(f) == 1:
            p = f[0] if v <= f[0].velocity_mps else f[-1]
            return p.theta_hat, p.step_scale, p.velocity_mps, p.cost
        if v >= f[-1].velocity_mps:
            p = f[-1]
            return p.theta_hat, p.step_scale, p.velocity_mps, p.cost
        for a, b in zip(f, f[1:], strict=False):
            if a.velocity_mps <= v <= b.velocity_mps:
                u = (v - a.velocity_mps) / (b.velocity_mps - a.velocity_mps)
                cost = None if a.cost is None or b.cost is None else a.cost + u * (b.cost - a.cost)
                return (a.theta_hat + u * (b.theta_hat - a.theta_hat), a.step_scale + u * (b.step_scale - a.step_scale),
                        v, cost)
        raise AssertionError("unreachable: the front is sorted")

    def step(self, scale: float) -> tuple:
        return tuple(scale * s for s in self.base_step)


FRONT_BAND = 0.01         # m/s: a point is dropped when one at most this much faster costs less


def front_of(points: list[Point], band: float = FRONT_BAND) -> tuple:
    """Forward, upright points (the caller filters upright; forward: the mean speed and, where
    measured, the slowest segment's) sorted by speed; with costs, a point is
    dropped when another at most `band` faster costs less (it would serve the same speeds for
    less). Slower points stay however much they cost: the selector is to reach a speed, not to
    run the cheapest gait faster than asked."""
    pts = sorted((p for p in points if walks(p)),
                 key=lambda p: p.velocity_mps)
    costed = [(p, p.cost) for p in pts if p.cost is not None]
    if not pts or len(costed) < len(pts):
        return tuple(pts)
    return tuple(p for i, (p, c) in enumerate(costed)
                 if not any(qc < c and q.velocity_mps - p.velocity_mps <= band for q, qc in costed[i + 1:]))


def walks(p: Point) -> bool:
    """Forward in the mean and, where measured, in every segment of the window."""
    return (p.velocity_mps > 0 and math.isfinite(p.velocity_mps)
            and (p.velocity_min_mps is None or p.velocity_min_mps > 0))


def breaks_of(front: tuple, failed: list[Point]) -> frozenset:
    """The indices i of the front's neighbours (front[i], front[i + 1]) with a failed point in the
    box their theta_hat and step scales span (its edges included, the two points themselves not)."""
    out = set()
    for i, (a, b) in enumerate(zip(front, front[1:], strict=False)):
        th = sorted((a.theta_hat, b.theta_hat))
        sc = sorted((a.step_scale, b.step_scale))
        if any(th[0] <= q.theta_hat <= th[1] and sc[0] <= q.step_scale <= sc[1]
               and (q.theta_hat, q.step_scale) not in ((a.theta_hat, a.step_scale), (b.theta_hat, b.step_scale))
               for q in failed):
            out.add(i)
    return frozenset(out)


def maps_from_gaitmap(data: Any) -> dict[int, ModeMap]:
    """config/gaitmap.yaml (config.load("gaitmap")) -> {mode: ModeMap}, modes with no forward point left out."""
    out = {}
    for mode_index, m in data.modes.items():
        pts = [(Point(p.theta_hat, p.step_scale, p.velocity_mps, p.cost_of_transport,
                      p.velocity_min_mps), p.upright) for p in m.points]
        front = front_of([p for p, up in pts if up])
        if front:
            failed = [p for p, up in pts if not up or not walks(p)]
            base = tuple(v for pair in m.base.step for v in pair)
            out[int(mode_index)] = ModeMap(int(mode_index), base, m.base.eps_tau, m.base.velocity_limit,
                                           front, breaks_of(front, failed))
    return out


@dataclass(frozen=True)
class Command:
    """What the controller is to do now."""
    operating_mode: str               # hold | stop | excite | step
    mode: int
    theta_hat: float
    step: tuple
    eps_tau: float
    velocity_limit: float
    phase: str                        # idle | exciting | stepping | winding | stopping | decay
    commanded_mps: float
    expected_mps: float               # the map's speed of the target point (0 when stopped)
    target_mode: int                  # the mode being moved to (= mode outside a transition)
    saturated: bool = False           # the command is faster than any mode reaches


@dataclass
class Selector:
    maps: dict[int, ModeMap]
    switch_margin: float = 0.15                  # another mode must be this much cheaper (relative)
    dwell_s: float = 3.0                         # s between two mode switches at least
    decay_s: float = 1.0                         # s in HOLD before the next mode is excited
    wind_s: float = 2.0                          # s in which theta_hat and the steps fall to zero
    excite_s: float = 3.0                        # s of excitation before stepping
    theta_hat_rate: float = 0.05                 # rad/s
    scale_rate: float = 0.2                      # 1/s
    stop_speed: float = STOP_SPEED
    _mode: int | None = None
    _target: int | None = None
    _phase: str = "idle"
    _phase_t: float = 0.0
    _since_switch: float = math.inf
    _theta_hat: float = 0.0
    _scale: float = 0.0
    _wind_from: tuple[float, float] = (0.0, 0.0)
    _wind_op: str = "step"
    _now: float | None = None
    _cmd: Command | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if not self.maps:
            raise ValueError("gait map: no mode has an upright forward point")

    # ---- choosing ----------------------------------------------------------------------------
    def _cost(self, mode_index: int, v: float) -> float | None:
        m = self.maps[mode_index]
        if not m.reaches(v):
            return None
        c = m.at(v)[3]
        return mode_index if c is None else c          # no cost measured: prefer the lower mode number

    def best_mode(self, v: float, current: int | None = None) -> tuple[int, bool]:
        """(mode, saturated) for speed v > 0, with hysteresis around `current`."""
        costs = {m: self._cost(m, v) for m in self.maps}
        reach = {m: c for m, c in costs.items() if c is not None}
        if not reach:
            # no front covers v: the mode whose front comes closest (the current one on a tie)
            def gap(m: ModeMap) -> float:
                return abs(m.nearest(v) - v)
            near = min(self.maps.values(), key=lambda m: (gap(m), m.mode != current, m.mode))
            return near.mode, v > max(m.v_max for m in self.maps.values())     # faster than every mode
        best = min(reach, key=lambda m: (reach[m], m))
        if current is not None and current in reach and best != current:
            if reach[best] >= reach[current] * (1 - self.switch_margin):
                return current, False                # not cheaper by the margin: stay
        return best, False

    # ---- the cycle -------------------------------------------------------------------------------
    def update(self, commanded_mps: float, controller_at_rest: bool, now: float) -> Command:
        """One call per cycle of the caller (any rate): the command for the controller.
        controller_at_rest: the controller reports HOLD (its output at theta0)."""
        dt = 0.0 if self._now is None else max(0.0, now - self._now)
        self._now = now
        self._phase_t += dt
        self._since_switch += dt
        v = float(commanded_mps) if math.isfinite(commanded_mps) else 0.0
        stop = v < self.stop_speed
        saturated = False
        want = None
        if not stop:
            want, saturated = self.best_mode(v, self._target if self._target is not None else self._mode)
            if self._mode is not None and want != self._mode and self._since_switch < self.dwell_s \
                    and self._target == self._mode:
                want = self._mode                                       # too soon after the last switch
        self._advance(stop, want, controller_at_rest, v)
        mode_index = self._mode if self._mode is not None else (want or min(self.maps))
        m = self.maps[mode_index]
        if self._phase == "stepping" and not stop:
            th_t, sc_t, expected, _ = m.at(v)
        elif self._phase == "exciting":
            th_t, sc_t, expected, _ = m.at(v) if not stop else (self._theta_hat, self._scale, 0.0, None)
        else:
            th_t, sc_t, expected = self._theta_hat, self._scale, 0.0
        if self._phase in ("stepping", "exciting"):
            self._theta_hat = _towards(self._theta_hat, th_t, self.theta_hat_rate * dt)
            self._scale = _towards(self._scale, sc_t, self.scale_rate * dt)
        elif self._phase == "winding":
            w = max(self.wind_s, 1e-9)
            self._theta_hat = _towards(self._theta_hat, 0.0, self._wind_from[0] * dt / w)
            self._scale = _towards(self._scale, 0.0, self._wind_from[1] * dt / w)
        op = {"idle": "hold", "stopping": "stop", "decay": "hold", "exciting": "excite", "stepping": "step",
              "winding": self._wind_op}[self._phase]
        self._cmd = Command(op, mode_index, self._theta_hat, m.step(self._scale), m.eps_tau, m.velocity_limit,
                            self._phase, v, expected if not stop else 0.0,
                            self._target if self._target is not None else mode_index, saturated)
        return self._cmd

    def _enter(self, phase: str) -> None:
        self._phase, self._phase_t = phase, 0.0

    def _start(self, mode_index: int, v: float) -> None:
        """From rest: the mode is set and excited at the command's interpolated point, as the map
        measured its points (excitation from rest at the point's theta_hat, then stepping)."""
        if mode_index != self._mode:
            self._since_switch = 0.0
        self._mode = self._target = mode_index
        self._theta_hat, self._scale = self.maps[mode_index].at(v)[:2]
        self._enter("exciting")

    def _advance(self, stop: bool, want: int | None, at_rest: bool, v: float) -> None:
        ph = self._phase
        if ph == "idle":
            if want is not None:                     # None exactly when stopping
                self._start(want, v)
        elif ph in ("exciting", "stepping"):
            if stop or want != self._mode:
                self._target = self._mode if stop else want
                self._wind_op = "step" if ph == "stepping" else "excite"
                self._wind_from = (self._theta_hat, self._scale)
                self._enter("winding")
            elif ph == "exciting" and self._phase_t >= self.excite_s:
                self._enter("stepping")
        elif ph == "winding":
            if not stop and want == self._mode:
                self._target = self._mode
                self._enter("stepping" if self._wind_op == "step" else "exciting")   # back to the gait, at the rates
            elif self._phase_t >= self.wind_s - 1e-9 or (self._theta_hat == 0.0 and self._scale == 0.0):
                self._enter("stopping")
        elif ph == "stopping":
            if not stop and want == self._mode:
                self._target = self._mode
                self._enter("exciting")              # asked to go on in the same mode before it stopped
            elif at_rest:
                self._enter("decay")
        elif ph == "decay":
            if not at_rest:
                self._enter("stopping")              # something moved it: stop again
            elif self._phase_t >= self.decay_s:
                if stop:
                    self._target = self._mode
                    self._enter("idle")
                elif want is not None:
                    self._start(want, v)


def _towards(x: float, target: float, step: float) -> float:
    return target if abs(target - x) <= step else x + math.copysign(step, target - x)
