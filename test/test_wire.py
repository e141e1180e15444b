"""The serialized-message codecs of the 1 kHz topics against rclpy's own serializer, both ways."""
import struct

import numpy as np
import pytest
from ebert_msgs.msg import ControllerState, ControlSignal, ModeProjection, SeaPower
from geometry_msgs.msg import TwistStamped
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Imu, JointState

from ebert_control.nodes import wire
from ebert_control.robot import JOINT_NAMES, N_JOINTS

rng = np.random.default_rng(7)
SIZES = {"boolean": ("?", 1), "uint8": ("B", 1), "int32": ("i", 4), "uint32": ("I", 4), "double": ("d", 8)}


def _random_joint_state(**fields):
    m = JointState(name=list(JOINT_NAMES), **{k: rng.normal(size=N_JOINTS).tolist() for k in fields})
    m.header.stamp.sec, m.header.stamp.nanosec = int(rng.integers(0, 2**31)), int(rng.integers(0, 10**9))
    return m


@pytest.mark.parametrize("msg", [
    _random_joint_state(position=1, velocity=1, effort=1),
    _random_joint_state(effort=1),
    Imu(orientation_covariance=rng.normal(size=9).tolist()),
    ControllerState(posture="stepping", profile="sim", hold_reason="x" * 7, theta_hat=0.3, mode=4, input_stale=True),
    ControlSignal(mode=5, tau_z=-1.5, armed=True, theta_z=0.2, step_bits=[True, False, False, True]),
])
def test_layout_walk_finds_every_value_where_rclpy_wrote_it(msg):
    data = serialize_message(msg)
    offsets, spans = wire.cdr_layout(msg)
    assert spans[-1][1] <= len(data)
    kinds = {}

    def collect(m, prefix):
        for name, kind in m.get_fields_and_field_types().items():
            v = getattr(m, name)
            if kind in SIZES:
                kinds[prefix + name] = (kind, v)
            elif kind.startswith("sequence<double") or kind.startswith("double["):
                kinds.update({f"{prefix}{name}[{i}]": ("double", x) for i, x in enumerate(v)})
            elif kind.startswith("boolean["):
                kinds.update({f"{prefix}{name}[{i}]": ("boolean", x) for i, x in enumerate(v)})
            elif "/" in kind and "sequence" not in kind:
                collect(v, prefix + name + ".")

    collect(msg, "")
    assert kinds and set(kinds) <= set(offsets)
    for path, (kind, value) in kinds.items():
        code, size = SIZES[kind]
        got = struct.unpack_from("<" + code, data, offsets[path])[0]
        assert got == value, path


def _codecs():
    return {
        "motor_states": (wire.joint_state_codec(), lambda: [int(rng.integers(2**31)), int(rng.integers(10**9)),
                                                            *rng.normal(size=(3, N_JOINTS))]),
        "link_states": (wire.joint_state_codec(effort=False), lambda: [1, 2, *rng.normal(size=(2, N_JOINTS))]),
        "joint_torques": (wire.joint_state_codec(position=False, velocity=False),
                          lambda: [3, 4, rng.normal(size=N_JOINTS)]),
        "imu": (wire.imu_codec("imu_link", {"orientation_covariance": [0.1] * 9}),
                lambda: [5, 6, *rng.normal(size=10)]),
        "twist": (wire.twist_codec("base_link"), lambda: [7, 8, *rng.normal(size=6)]),
        "projection": (wire.mode_projection_codec(), lambda: [9, 10, 3, 0.25, -0.5, True]),
        "power": (wire.sea_power_codec(), lambda: [11, 12, 1.5, -2.5, False]),
        "signal": (wire.control_signal_codec(), lambda: [13, 14, 6, 0.1, 0.2, True, False, -0.3,
                                                         np.array([True, False, True, True])]),
    }


@pytest.mark.parametrize("name", list(_codecs()))
def test_codec_round_trips_through_rclpy(name):
    codec, values = _codecs()[name]
    for _ in range(5):
        v = values()
        data = codec.encode(*v)
        msg = deserialize_message(data, codec.msg_type)           # what any typed subscriber sees
        assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (v[0], v[1])
        for (path, _, _, _), expected in zip(codec._layout, v, strict=True):
            got = wire._get(msg, path)
            np.testing.assert_array_equal(np.asarray(got), np.asarray(expected), err_msg=path)
        # and a message rclpy serialized is read in place, to the same values
        before = codec.fast
        decoded = codec.decode(serialize_message(msg))
        assert codec.fast == before + 1
        for got, expected in zip(decoded, v, strict=True):
            np.testing.assert_array_equal(np.asarray(got), np.asarray(expected))
    if codec.msg_type is JointState:
        assert list(msg.name) == list(JOINT_NAMES)


def test_constant_fields_survive_encoding():
    codec = wire.imu_codec("imu_link", {"orientation_covariance": [-1.0] + [0.0] * 8}, orientation=False)
    msg = deserialize_message(codec.encode(1, 2, 0.1, 0.2, 0.3, 0.0, 0.0, 9.8), Imu)
    assert msg.header.frame_id == "imu_link"
    assert msg.orientation_covariance[0] == -1.0 and msg.orientation.w == 1.0      # the default: not filled
    assert msg.linear_acceleration.z == 9.8


def test_foreign_layouts_take_the_full_path():
    codec = wire.joint_state_codec()
    m = _random_joint_state(position=1, velocity=1, effort=1)
    m.header.frame_id = "somewhere"                  # another layout, still usable
    sec, nanosec, pos, *_ = codec.decode(serialize_message(m))
    assert codec.slow == 1 and sec == m.header.stamp.sec
    np.testing.assert_array_equal(pos, m.position)
    m.header.frame_id = ""
    m.name = list(reversed(JOINT_NAMES))             # same length, other names: refused
    with pytest.raises(wire.WireError, match="joint names"):
        codec.decode(serialize_message(m))
    short = JointState(name=list(JOINT_NAMES), position=[0.0] * 11, velocity=[0.0] * N_JOINTS, effort=[0.0] * N_JOINTS)
    with pytest.raises(wire.WireError, match="position has 11 values, expected 12"):
        codec.decode(serialize_message(short))
    unnamed = _random_joint_state(position=1, velocity=1, effort=1)
    unnamed.name = []                                 # naming no joints is allowed
    np.testing.assert_array_equal(codec.decode(serialize_message(unnamed))[2], unnamed.position)
    lenient = wire.joint_state_codec(velocity=False, effort=False, check_lengths=False)
    assert len(lenient.decode(serialize_message(JointState(position=[1.0, 2.0])))[2]) == 2


def test_padding_and_slack_are_not_compared():
    codec = wire.mode_projection_codec()
    data = bytearray(codec.encode(1, 2, 3, 0.5, 0.25, False))
    _, spans = wire.cdr_layout(ModeProjection())
    used = np.zeros(len(data), bool)
    for lo, hi in spans:
        used[lo:hi] = True
    assert not used.all()                            # there is padding to test
    for i in np.flatnonzero(~used):
        data[i] = 0xA5                                # what an uninitialised buffer might hold
    before = codec.fast
    assert codec.decode(bytes(data)) == [1, 2, 3, 0.5, 0.25, False]
    assert codec.fast == before + 1


def test_every_stream_type_has_a_codec():
    assert {c.msg_type for c, _ in _codecs().values()} == {JointState, Imu, TwistStamped, ModeProjection, SeaPower,
                                                             ControlSignal}


@pytest.mark.parametrize("name", list(_codecs()))
def test_encoded_bytes_read_back_with_rosbags(name):
    """The recorder writes these bytes as they come; rosbags (ebert-analyze) must read them."""
    from ebert_control.recording.bag import typestore

    codec, values = _codecs()[name]
    v = values()
    data = codec.encode(*v)
    assert (len(data) - 4) % 4 == 0 and data[3] & 0x03 == len(data) - codec._data_end
    msg = typestore().deserialize_cdr(data, codec.msg_type.__module__.split(".")[0]
                                                           + "/msg/" + codec.msg_type.__name__)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (v[0], v[1])


@pytest.mark.parametrize("name", list(_codecs()))
def test_an_in_process_sample_decodes_to_what_its_bytes_decode_to(name):
    """codec.local(*v) is decode(encode(*v)) without CDR: the same values (scalars as the
    publisher gave them), arrays as tuples (copies), bytes made once on demand; a codec of
    another layout takes it through the bytes."""
    codec, values = _codecs()[name]
    for _ in range(5):
        v = values()
        sample = codec.local(*v)
        via_bytes = codec.decode(codec.encode(*v))
        taken = codec.local_taken
        got = codec.decode(sample)
        assert codec.local_taken == taken + 1
        assert len(got) == len(via_bytes)
        for a, b in zip(got, via_bytes, strict=True):
            np.testing.assert_array_equal(a, b)
            if isinstance(b, tuple):
                assert isinstance(a, tuple) and all(type(x) is type(y) for x, y in zip(a, b, strict=True)), (a, b)
        if isinstance(v[2], np.ndarray):
            v[2][...] = 99.0                    # the publisher reusing its array does not reach the sample
            assert not np.any(got[2] == 99.0)
        data = sample.data
        assert sample.data is data
        assert deserialize_message(data, codec.msg_type) is not None
    if codec.msg_type is JointState and len(codec._layout) > 3:
        # a subscriber of another layout (positions only) reads the sample through its bytes
        narrow = wire.joint_state_codec(velocity=False, effort=False)
        v = values()
        slow = narrow.slow
        sec, nanosec, position = narrow.decode(codec.local(*v))
        assert narrow.slow == slow + 1 and (sec, nanosec) == (v[0], v[1])
        np.testing.assert_array_equal(position, v[2])


def test_an_in_process_sample_of_the_wrong_length_is_refused_at_the_publisher():
    codec = wire.joint_state_codec(velocity=False, effort=False)
    with pytest.raises(ValueError, match="5 values where the layout holds 12"):
        codec.local(1, 2, np.zeros(5))
