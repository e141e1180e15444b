"""The kick from rest behind the bridge, in every mode: the composed chain (bridge on the
loopback fake with the MuJoCo plant, sea_torque, imu_fusion, tau_z, controller, on the
simulation's /clock as ebert-up runs it), each mode excited from hold with tau_eq measured;
the controller kicks (theta_z = +theta_hat, control_signal fired, not armed) for more than
zero cycles before the law takes over, then stops back to hold."""
import pytest
from waiting import EVENT, wait_for

pytest.importorskip("rclpy")
pytest.importorskip("mujoco")
import rclpy
from ebert_msgs.msg import ControlSignal
from rclpy.parameter import Parameter

from ebert_control.bringup.graph import Graph, chain_specs, in_process
from ebert_control.nodes.streams import STREAM_QOS

pytestmark = pytest.mark.ros_graph


def test_kick_from_rest_in_all_six_modes_behind_the_bridge(tmp_path):
    import yaml

    from ebert_control import config

    # the bridge's sensor-board and command time-outs relaxed: on a loaded host the emulated
    # board's pty stalls past 50 ms, and the dropouts are not the subject here
    bridge_cfg = yaml.safe_load((config.config_dir() / "bridge.yaml").read_text())
    bridge_cfg["safety"].update(sensor_timeout=0.5, disable_timeout=2.0)
    (tmp_path / "bridge.yaml").write_text(yaml.safe_dump(bridge_cfg))
    rclpy.init()
    relaxed = {n: {"max_age": 0.05} for n in ("sea_torque", "imu_fusion", "tau_z")}
    relaxed["hardware_bridge"] = {"bridge_config": str(tmp_path / "bridge.yaml")}
    relaxed["controller"] = {"tau_eq": "measured", "tau_eq_settle": 0.2}
    specs = in_process(chain_specs(mode=1, plant="sim", overrides=relaxed))
    for spec in specs:
        if spec.name != "hardware_bridge":
            spec.params["use_sim_time"] = True
    graph = Graph(specs, executor="single").build()
    nodes = {n.get_name(): n for n in graph.nodes}
    probe = rclpy.create_node("kick_probe")
    ex = graph.executor
    ex.add_node(probe)
    signals = []
    probe.create_subscription(ControlSignal, "control_signal", signals.append, STREAM_QOS)
    ctl, bridge = nodes["controller"], nodes["hardware_bridge"]

    def wait(cond, what):
        wait_for(cond, EVENT, what, step=lambda: ex.spin_once(timeout_sec=0.005),
                 observe=lambda: f"controller {ctl.core.params.operating_mode}, "
                                 f"state {ctl.core.switching.state.name}, hold reason {ctl._hold_reason!r}, "
                                 f"bridge {bridge.bridge.state.value} {bridge.bridge.cause}")

    try:
        wait(lambda: bridge.bridge.request_enable()[0], "the bridge to enable")
        wait(lambda: bridge.bridge.state.value == "active", "the drives active")
        wait(lambda: not ctl._stale_reported, "fresh input at the controller")
        kicks, dropouts = {}, []

        def trial(mode):
            assert ctl.set_parameters([Parameter("mode", value=mode)])[0].successful
            wait(lambda: not ctl._stale_reported, f"tau_z on mode {mode}")
            before = ctl.core.kick_cycles
            signals.clear()
            assert ctl.set_parameters([Parameter("operating_mode", value="excite")])[0].successful
            hat = ctl.core.params.theta_hat
            wait(lambda: (ctl.core.kick_cycles > before and ctl.core.switching.state.name != "KICK")
                 or bridge.bridge.state.value != "active", f"the kick of mode {mode} to end")
            if bridge.bridge.state.value != "active":
                return False
            kicks[mode] = ctl.core.kick_cycles - before
            # what control_signal said during it: fired with +theta_hat, not armed
            wait(lambda: any(s.fired and not s.armed and s.mode == mode for s in signals), "the kick's signal")
            kick_msgs = [s for s in signals if s.fired and not s.armed and s.mode == mode]
            assert all(s.theta_z == pytest.approx(hat) for s in kick_msgs)
            assert ctl.core.tau_offset == ctl.core._offsets[("standing", mode)]          # measured at rest
            return True

        for mode in range(1, 7):
            for _ in range(3):
                done = trial(mode)
                assert ctl.set_parameters([Parameter("operating_mode", value="stop")])[0].successful
                wait(lambda: ctl.get_parameter("operating_mode").value == "hold", f"hold after mode {mode}")
                if done:
                    break
                # the host stalled the emulated sensor board's pty (a loaded machine): not the
                # subject here; enable again and repeat this mode, at most twice
                dropouts.append((mode, bridge.bridge.cause))
                wait(lambda: bridge.bridge.state.value == "disabled", "the safe state to end")
                wait(lambda: bridge.bridge.request_enable()[0], "the bridge to enable again")
                wait(lambda: bridge.bridge.state.value == "active", "the drives active again")
                wait(lambda: not ctl._stale_reported, "fresh input at the controller")
            assert mode in kicks, f"the bridge dropped out in every trial of mode {mode}: {dropouts}"
        # theta_hat / velocity_limit of the sim excitation rows at 1 ms: 50 or 100 cycles
        assert all(k >= 50 for k in kicks.values()), kicks
        assert len(dropouts) <= 3, dropouts
    finally:
        ex.remove_node(probe)
        probe.destroy_node()
        graph.close()
        rclpy.shutdown()
