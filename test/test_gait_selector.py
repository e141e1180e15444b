"""The gait selector (control/gait_selector.py): choice, interpolation, hysteresis and controlled
mode transitions, as seeded property tests over random maps and command sequences, plus one
test per rule."""
import itertools
import math

import numpy as np
import pytest

from ebert_control import config
from ebert_control.control.gait_selector import ModeMap, Point, Selector, front_of, maps_from_gaitmap

BASE = (0.1, -0.2, 0.1, -0.2, -0.05, 0.3, -0.05, 0.3)


def mode_map(mode, pts, eps=0.1, vl=5.0):
    return ModeMap(mode, BASE, eps, vl, front_of([Point(*p) for p in pts]))


def two_modes():
    # M1: slow and cheap; M3: faster, dearer at low speed, cheaper above ~0.06
    return {1: mode_map(1, [(0.05, 0.5, 0.01, 1.0), (0.07, 0.75, 0.03, 1.2), (0.09, 1.0, 0.05, 1.6),
                            (0.1, 1.25, 0.07, 2.4)]),
            3: mode_map(3, [(0.08, 0.5, 0.02, 2.0), (0.1, 0.75, 0.05, 1.8), (0.12, 1.0, 0.08, 1.9),
                            (0.14, 1.25, 0.12, 2.2)])}


class FakeController:
    """Stands for the controller as the selector sees it: STOP reaches HOLD after `stop_s`,
    any moving op leaves HOLD at once. Records the mode it runs and checks the op names."""

    def __init__(self, stop_s=0.4):
        self.stop_s, self.op, self.mode, self.stopping_t = stop_s, "hold", None, 0.0

    @property
    def at_rest(self):
        return self.op == "hold"

    def apply(self, cmd, dt):
        assert cmd.operating_mode in ("hold", "stop", "excite", "step")
        if cmd.mode != self.mode:
            assert self.at_rest, f"mode changed {self.mode} -> {cmd.mode} while the controller was {self.op}"
            self.mode = cmd.mode
        if cmd.operating_mode == "stop":
            self.stopping_t = self.stopping_t + dt if self.op in ("stop",) else 0.0
            self.op = "hold" if self.stopping_t >= self.stop_s else "stop"
        elif cmd.operating_mode == "hold":
            self.op = "hold" if self.op in ("hold",) or self.op == "stop" and self.stopping_t >= self.stop_s else "stop"
        else:
            self.op = cmd.operating_mode


def run(sel, speeds, dt=0.02, ctl=None):
    ctl = ctl or FakeController()
    out = []
    t = 0.0
    prev = None
    for v in speeds:
        cmd = sel.update(v, ctl.at_rest, t)
        moving = ("excite", "step")
        if prev is not None and prev.mode == cmd.mode and prev.operating_mode in moving \
                and cmd.operating_mode in moving:                      # invariant (2)
            winding = cmd.phase == "winding"
            th_rate = max(sel.theta_hat_rate, sel._wind_from[0] / sel.wind_s) if winding else sel.theta_hat_rate
            sc_rate = max(sel.scale_rate, sel._wind_from[1] / sel.wind_s) if winding else sel.scale_rate
            assert abs(cmd.theta_hat - prev.theta_hat) <= th_rate * dt + 1e-12
            assert abs(_scale(cmd) - _scale(prev)) <= sc_rate * dt + 1e-9
        ctl.apply(cmd, dt)                                             # invariant (1): asserted inside
        out.append(cmd)
        prev = cmd
        t += dt
    return out


def _scale(cmd):
    return cmd.step[0] / BASE[0]


def random_maps(rng, min_points=1):
    maps = {}
    for mode in rng.choice(np.arange(1, 7), size=rng.integers(1, 4), replace=False):
        n = int(rng.integers(min_points, 6))
        v = np.sort(rng.uniform(0.005, 0.15, n))
        cost = rng.uniform(0.5, 5.0, n)
        pts = [(float(rng.uniform(0.02, 0.9)), float(rng.uniform(0.25, 1.5)), float(vi), float(ci))
               for vi, ci in zip(v, cost, strict=True)]
        maps[int(mode)] = mode_map(int(mode), pts)
    return maps


def test_front_drops_a_point_beaten_on_cost_by_a_little_faster_one():
    f = front_of([Point(0.1, 1, 0.02, 3.0), Point(0.1, 1, 0.01, 1.0), Point(0.1, 1, 0.03, 2.0),
                  Point(0.1, 1, -0.01, 0.1)])
    assert [p.velocity_mps for p in f] == [0.01, 0.03]               # 0.02 costs more than 0.03: never chosen
    # a slow point stays however much it costs when the cheaper one is much faster: speeds are to be reached
    f = front_of([Point(0.1, 1, 0.005, 6.5), Point(0.1, 1, 0.049, 1.9), Point(0.1, 1, 0.024, 2.4)])
    assert [p.velocity_mps for p in f] == [0.005, 0.024, 0.049]
    f = front_of([Point(0.1, 1, 0.02), Point(0.1, 1, 0.01)])            # no costs: every forward point, by speed
    assert [p.velocity_mps for p in f] == [0.01, 0.02]



def _map(data):
    """Gait-map settings of the modes in `data`, the values maps_from_gaitmap does not read filled in."""
    filled = {"theta_hat_factor": 1.0, "lateral_mps": 0.0, "yaw_rate_rps": 0.0}
    modes = {m: {"base": {"theta_hat": 0.1, **e["base"]}, "points": [{**filled, **p} for p in e["points"]]}
             for m, e in data["modes"].items()}
    return config.with_values(config.load("gaitmap"), {"modes": modes})


def test_a_point_that_stalls_within_its_window_is_not_in_the_front():
    """A point whose mean speed is forward but whose slowest segment is not (a gait that walks,
    stalls or walks back, and walks again) is not a gait to serve a speed with."""
    data = {"modes": {4: {"base": {"theta_hat": 0.6, "eps_tau": 0.0, "velocity_limit": 5.0,
                                   "step": [[0.1, -0.05]] * 4},
                          "points": [{"theta_hat": 0.6, "step_scale": 0.75, "velocity_mps": 0.146, "upright": True,
                                      "velocity_min_mps": 0.13, "cost_of_transport": 2.7},
                                     {"theta_hat": 0.75, "step_scale": 0.75, "velocity_mps": 0.15, "upright": True,
                                      "velocity_min_mps": -0.14, "cost_of_transport": 3.3},
                                     {"theta_hat": 0.6, "step_scale": 1.0, "velocity_mps": 0.197, "upright": True,
                                      "cost_of_transport": 2.1}]}}}
    front = maps_from_gaitmap(_map(data))[4].front
    assert [(p.theta_hat, p.velocity_mps) for p in front] == [(0.6, 0.146), (0.6, 0.197)]   # no minimum: kept


def _point(theta_hat, scale, v, v_min, cost, upright=True):
    return {"theta_hat": theta_hat, "step_scale": scale, "velocity_mps": v, "velocity_min_mps": v_min,
            "cost_of_transport": cost, "upright": upright}


def test_no_interpolation_across_a_measured_point_that_failed():
    """Two front points of one theta_hat line with a stalling point between them (steps x 0.75,
    1 and 1.25: the middle one stalls): the speeds between them are not served by that mode
    (the interpolated gait would be next to one measured to fail); the nearest speed a mode
    serves is chosen instead. A failed point outside the pair's parameter box breaks nothing."""
    base = {"theta_hat": 0.6, "eps_tau": 0.0, "velocity_limit": 5.0, "step": [[0.1, -0.05]] * 4}
    data = {"modes": {
        4: {"base": base, "points": [_point(0.6, 0.75, 0.137, 0.087, 2.9), _point(0.6, 1.0, 0.063, -0.15, 3.6),
                                     _point(0.6, 1.25, 0.204, 0.114, 2.1), _point(0.75, 1.0, -0.007, -0.2, 7.4),
                                     _point(0.6, 0.5, 0.061, 0.059, 5.8), _point(0.75, 0.6, 0.02, 0.01, 9.0, False)]},
        5: {"base": base, "points": [_point(0.3, 0.75, 0.12, 0.118, 3.5), _point(0.5, 1.25, 0.166, 0.162, 3.4)]}}}
    maps = maps_from_gaitmap(_map(data))
    sel = Selector(maps)
    assert sel.best_mode(0.18) == (5, False)                    # M5's 0.166 is nearer than M4's 0.204
    assert sel.best_mode(0.2) == (4, False) and sel.best_mode(0.25) == (4, True)
    m4 = maps[4]
    assert [p.step_scale for p in m4.front] == [0.5, 0.75, 1.25]
    assert m4.reaches(0.1) and m4.reaches(0.137) and m4.reaches(0.204)          # 0.5 -> 0.75: nothing failed between
    assert not m4.reaches(0.15) and not m4.reaches(0.2)
    assert m4.at(0.2)[:3] == (0.6, 1.25, 0.204) and m4.at(0.15)[:3] == (0.6, 0.75, 0.137)   # the nearer end
    cmds = run(sel, [0.2] * 600)
    assert cmds[-1].phase == "stepping" and cmds[-1].theta_hat == pytest.approx(0.6)
    assert _scale(cmds[-1]) == pytest.approx(1.25) and cmds[-1].expected_mps == pytest.approx(0.204)


def test_interpolation_between_the_bracketing_points():
    m = two_modes()[1]
    th, sc, v, c = m.at(0.04)
    assert (th, sc, v, c) == pytest.approx((0.08, 0.875, 0.04, 1.4))
    assert m.at(0.5)[:3] == (0.1, 1.25, 0.07) and m.at(0.0)[:3] == (0.05, 0.5, 0.01)


def test_lowest_cost_mode_with_hysteresis():
    sel = Selector(two_modes(), switch_margin=0.15)
    assert sel.best_mode(0.03) == (1, False)                           # only M1 is cheap there
    assert sel.best_mode(0.06) == (3, False)                           # M1 2.0 vs M3 1.83
    assert sel.best_mode(0.06, current=1) == (1, False)                # ...but not by 15 %: M1 stays
    assert sel.best_mode(0.075, current=1) == (3, False)               # out of M1's reach: switch
    assert sel.best_mode(0.5) == (3, True)                             # faster than anything: saturated


def test_a_steady_command_ends_stepping_at_its_interpolated_point():
    sel = Selector(two_modes())
    cmds = run(sel, [0.04] * int(12 / 0.02))
    last = cmds[-1]
    assert (last.phase, last.operating_mode, last.mode) == ("stepping", "step", 1)
    assert last.theta_hat == pytest.approx(0.08) and _scale(last) == pytest.approx(0.875)
    assert last.expected_mps == pytest.approx(0.04)
    # it excited first, for excite_s, before stepping
    phases = [c.phase for c in cmds]
    first_step = phases.index("stepping")
    assert set(phases[:first_step]) == {"exciting"} and first_step * 0.02 == pytest.approx(sel.excite_s, abs=0.03)


def test_a_speed_change_across_modes_goes_wind_stop_decay_excite_step():
    sel = Selector(two_modes(), dwell_s=1.0)
    cmds = run(sel, [0.03] * 400 + [0.1] * 700)
    phases = [c.phase for c in cmds[400:]]
    order = [p for i, p in enumerate(phases) if i == 0 or phases[i - 1] != p]
    assert order == ["winding", "stopping", "decay", "exciting", "stepping"], order
    wind = [c for c in cmds[400:] if c.phase == "winding"]
    assert len(wind) * 0.02 == pytest.approx(sel.wind_s, abs=0.03)
    assert wind[-1].theta_hat == pytest.approx(0.0, abs=1e-12) and _scale(wind[-1]) == pytest.approx(0.0, abs=1e-12)
    assert all(c.operating_mode == "step" and c.mode == 1 for c in wind)       # the gait goes on, winding down
    decay = [c for c in cmds[400:] if c.phase == "decay"]
    assert len(decay) * 0.02 == pytest.approx(sel.decay_s, abs=0.03)
    assert all(c.operating_mode == "hold" and c.mode == 1 and c.target_mode == 3 for c in decay)
    assert cmds[-1].mode == 3 and cmds[-1].expected_mps == pytest.approx(0.1)


def test_zero_command_stops_and_idles():
    sel = Selector(two_modes())
    cmds = run(sel, [0.03] * 300 + [0.0] * 300)
    assert cmds[-1].phase == "idle" and cmds[-1].operating_mode == "hold" and cmds[-1].expected_mps == 0.0
    cmds = run(Selector(two_modes()), [float("nan")] * 10)
    assert all(c.operating_mode == "hold" for c in cmds)                # not a number: no motion


def test_a_map_without_a_forward_point_is_refused():
    with pytest.raises(ValueError, match="no mode"):
        Selector({})
    data = {"modes": {2: {"base": {"step": [[0, 0]] * 4, "eps_tau": 0.1, "velocity_limit": 2.0},
                          "points": [{"theta_hat": 0.1, "step_scale": 1.0, "velocity_mps": -0.01, "upright": True},
                                     {"theta_hat": 0.2, "step_scale": 1.0, "velocity_mps": 0.05, "upright": False}]}}}
    assert maps_from_gaitmap(_map(data)) == {}


@pytest.mark.parametrize("seed", range(40))
def test_invariants_over_random_maps_and_commands(seed):
    rng = np.random.default_rng(seed)
    maps = random_maps(rng)
    sel = Selector(maps, dwell_s=float(rng.uniform(0.5, 3.0)), decay_s=float(rng.uniform(0.1, 1.0)),
                   excite_s=float(rng.uniform(0.2, 2.0)))
    # piecewise-constant commands with noise, some zero, some beyond every map
    speeds = []
    while len(speeds) < 3000:
        v = float(rng.choice([0.0, rng.uniform(0.0, 0.2), rng.uniform(0.0, 0.05)]))
        speeds += list(v + rng.normal(0, 0.002, int(rng.integers(20, 400))))
    cmds = run(sel, speeds[:3000], ctl=FakeController(stop_s=float(rng.uniform(0.05, 1.0))))   # (1), (2)
    switches = [i for i in range(1, len(cmds)) if cmds[i].mode != cmds[i - 1].mode]
    for a, b in itertools.pairwise(switches):
        assert (b - a) * 0.02 >= min(sel.dwell_s, sel.decay_s + 0.02) - 1e-9   # never two switches in a rush
    for c in cmds:
        assert c.mode in maps and 0.0 <= c.theta_hat <= 1.0
        if c.operating_mode == "step":
            assert c.phase in ("stepping", "winding")


@pytest.mark.parametrize("seed", range(20))
def test_dither_around_a_boundary_switches_at_most_once(seed):
    rng = np.random.default_rng(100 + seed)
    sel = Selector(two_modes(), switch_margin=0.15, dwell_s=2.0)
    # M1 and M3 cost within 15 % of each other between 0.052 and 0.062 m/s
    speeds = [0.03] * 300 + list(rng.uniform(0.052, 0.062, 2000))
    cmds = run(sel, speeds)
    modes = [c.mode for c in cmds[300:]]
    assert sum(1 for a, b in itertools.pairwise(modes) if a != b) <= 1


@pytest.mark.parametrize("seed", range(20))
def test_a_steady_command_reaches_the_cheapest_mode_at_its_speed(seed):
    rng = np.random.default_rng(200 + seed)
    maps = random_maps(rng, min_points=2)
    m = max(maps.values(), key=lambda mm: mm.v_max - mm.v_min)
    v = float(rng.uniform(m.v_min, m.v_max))
    sel = Selector(maps)
    cmds = run(sel, [v] * int((sel.excite_s + 30) / 0.02))
    last = cmds[-1]
    costs = {k: mm.at(v)[3] for k, mm in maps.items() if mm.v_min <= v <= mm.v_max}
    assert last.phase == "stepping" and last.mode in costs
    assert costs[last.mode] <= min(costs.values()) + 1e-12                 # from a fresh start: the cheapest
    assert last.expected_mps == pytest.approx(v)
    th, sc, _, _ = maps[last.mode].at(v)
    assert last.theta_hat == pytest.approx(th) and math.isclose(_scale(last), sc, rel_tol=1e-9)
