"""Serialized-message codecs for the 1 kHz topics: publish and take CDR bytes directly.

Why: a typed message costs rclpy a conversion of every field between Python and C on
publish, and a new Python message on every take; bytes published and taken with a raw
subscription skip both, several times cheaper. At ten topics a millisecond that difference
decides whether the loop fits its period.

A `Codec` serves one message type whose layout is fixed by a prototype: the frame_id, the
joint names and the array lengths are those of the stack's own messages, and only chosen
numeric fields change. The layout walker below follows the CDR rules (little endian, XCDR1
as rmw_fastrtps writes it: each primitive aligned to its size, at most 8, counted from the
end of the 4-byte encapsulation header; strings and sequences as uint32 length + data);
the tests check every codec against rclpy's own serializer both ways.
- encode: the fields are written into a copy of the serialized prototype; the bytes are a
  normal message on the wire (any subscriber, the recorder, ros2 topic echo see it typed).
- decode: bytes of exactly the prototype's layout (same length; same frame id, names and
  sequence lengths; padding is not compared: serializers leave it uninitialised) are read
  in place; anything else (a foreign publisher's frame_id, other names, other lengths)
  goes through rclpy's full deserialization, then the codec's `check`.
- values: scalars as Python numbers, array fields as tuples of Python numbers (the 1 kHz
  path computes in Python floats: a numpy call on 12 values costs as much as a pass over
  them in Python, a numpy scalar read ten times a list's); decode_many gives numpy arrays.
"""
from __future__ import annotations

import re
import struct
from collections.abc import Callable

import numpy as np
from rclpy.serialization import deserialize_message, serialize_message

_DTYPE = {"d": "<f8", "i": "<i4", "I": "<u4", "B": "u1", "?": "?"}
_PRIMITIVE = {"boolean": 1, "byte": 1, "char": 1, "octet": 1, "uint8": 1, "int8": 1, "int16": 2, "uint16": 2,
              "int32": 4, "uint32": 4, "float": 4, "int64": 8, "uint64": 8, "double": 8}
_HEADER = 4                                   # encapsulation: 0x00 0x01 (CDR_LE), 2 option bytes


def cdr_layout(msg) -> tuple[dict, list]:
    """Offsets (into the serialized bytes) of every primitive of `msg` as serialized, by dotted
    path (array elements as path[i]), and the byte spans that carry data (not padding)."""
    offsets: dict[str, int] = {}
    spans: list[tuple[int, int]] = []
    pos = 0                                   # relative to the end of the encapsulation header

    def put(size: int, path: str | None = None) -> None:
        nonlocal pos
        pos += (-pos) % min(size, 8)
        if path is not None:
            offsets[path] = _HEADER + pos
        spans.append((_HEADER + pos, _HEADER + pos + size))
        pos += size

    def string(value: str) -> None:
        nonlocal pos
        put(4)
        n = len(value.encode()) + 1
        spans.append((_HEADER + pos, _HEADER + pos + n))
        pos += n

    def element(kind: str, value, path: str) -> None:
        if kind in _PRIMITIVE:
            put(_PRIMITIVE[kind], path)
        elif kind == "string":
            string(value)
        else:
            walk(value, path + ".")

    def walk(m, prefix: str) -> None:
        for name, kind in m.get_fields_and_field_types().items():
            value = getattr(m, name)
            path = prefix + name
            seq = re.fullmatch(r"sequence<([\w/]+)(?:, \d+)?>", kind)
            arr = re.fullmatch(r"([\w/]+)\[(\d+)\]", kind)
            if seq:
                put(4, path + ".__len__")
                for i, v in enumerate(value):
                    element(seq.group(1), v, f"{path}[{i}]")
            elif arr:
                for i, v in enumerate(value):
                    element(arr.group(1), v, f"{path}[{i}]")
            elif kind.startswith(("wstring", "bounded")):
                raise ValueError(f"{path}: {kind} is not supported")
            else:
                element(kind, value, path)

    walk(msg, "")
    return offsets, spans


class WireError(ValueError):
    """A message that decodes but is not usable (names, lengths): the reason says why."""


_LAYOUT_IDS: dict = {}                        # (type, template, layout) -> small int: codecs of one layout


class LocalSample(list):
    """A message handed from a publisher to a subscriber in the same process without CDR:
    [layout id, values, codec, bytes or None]. The publisher's codec layout (`layout_id`), its
    field values as decode() would return them (array fields as tuples: nothing the publisher
    changes later reaches them), and the bytes made only when something asks for them (a DDS
    publish, a recorder, a subscriber of another layout), once. (A list: made by one C call,
    where a class of four attributes costs a Python __init__ per message.)"""

    __slots__ = ()

    @property
    def layout_id(self) -> int:
        return self[0]

    @property
    def values(self) -> tuple:
        return self[1]

    @property
    def data(self) -> bytes:
        d = self[3]
        if d is None:
            d = self[3] = self[2].encode(*self[1])
        return d


def _get(msg, path: str):
    for part in path.split("."):
        msg = getattr(msg, part)
    return msg


class Codec:
    def __init__(self, msg_type, prototype, fields: dict[str, tuple[str, int]],
                 check: Callable[[object], str | None] | None = None):
        """fields: dotted path -> (struct code d|i|I|B|?, count); count 0 = scalar.
        decode() returns the fields in this order (arrays as tuples)."""
        self.msg_type = msg_type
        self.check = check
        self.fast = self.slow = 0             # decodes by path (tests and diagnostics)
        self.local_taken = 0                  # in-process samples of this layout taken without CDR
        template = bytearray(serialize_message(prototype))
        if template[:2] != b"\x00\x01":
            raise ValueError("expected little-endian CDR (encapsulation 0x0001)")
        offsets, spans = cdr_layout(prototype)
        # rclpy's buffer may be longer than the data (4-8 spare bytes seen for JointState with
        # empty arrays): that slack is cut below
        if spans[-1][1] > len(template):
            raise ValueError(f"{msg_type.__name__}: layout walk ends at {spans[-1][1]}, "
                             f"rclpy wrote {len(template)} bytes")
        data_bytes = np.zeros(len(template), dtype=bool)
        for lo, hi in spans:
            data_bytes[lo:hi] = True
        template[4:] = bytes(np.where(data_bytes, np.frombuffer(template, np.uint8), 0)[4:])   # padding zeroed
        # our bytes end with the data, padded to 4 with the count in the encapsulation options
        # (XCDR): strict readers (rosbags: at most 3 spare bytes) refuse rclpy's slack
        self._data_end = spans[-1][1]
        pad = (-(self._data_end - 4)) % 4
        template = template[:self._data_end] + bytes(pad)
        template[3] = (template[3] & ~0x03) | pad
        data_bytes = np.concatenate((data_bytes[:self._data_end], np.zeros(pad, dtype=bool)))
        self.template = bytes(template)
        varying = np.zeros(len(template), dtype=bool)
        self._layout = []
        for path, (code, count) in fields.items():
            key = f"{path}[0]" if count else path
            if key not in offsets:
                raise ValueError(f"{msg_type.__name__}: no field {key} in the prototype")
            off, size = offsets[key], struct.calcsize("<" + code)
            if count and offsets.get(f"{path}[{count - 1}]") != off + size * (count - 1):
                raise ValueError(f"{msg_type.__name__}.{path}: prototype does not hold {count} packed values")
            self._layout.append((path, code, count, off))
            varying[off:off + size * max(count, 1)] = True
        # constant data bytes (frame id, names, lengths): the decode fast path needs them unchanged
        const = data_bytes & ~varying
        edges = np.flatnonzero(np.diff(np.concatenate(([0], const.astype(np.int8), [0]))))
        self._const = [(int(lo), int(hi), self.template[lo:hi]) for lo, hi in zip(edges[::2], edges[1::2], strict=True)]
        self._buf = bytearray(self.template)
        # runs of scalar fields in layout order become one Struct each: one pack/unpack call
        # per run instead of per field. Decoding may skip the bytes between two fields; encoding
        # may not ('x' packs zeros over the constant bytes there), so its runs are gapless.
        self._enc_ops = self._scalar_runs(gaps=False)
        self._dec_ops = self._scalar_runs(gaps=True)
        key = (msg_type, self.template, tuple((path, code, count) for path, code, count, _ in self._layout))
        self.layout_id = _LAYOUT_IDS.setdefault(key, len(_LAYOUT_IDS))
        # local(): the array fields (index in the values, length), made tuples (a publisher may
        # reuse its arrays); the scalars pass as given (Python or numpy numbers)
        self._local_arrays = tuple((k, count) for k, (_path, _code, count, _off) in enumerate(self._layout) if count)

    def _scalar_runs(self, gaps: bool) -> list:
        """(Struct, offset, number of fields) per run of scalars, (Struct, offset, count, "array")
        per array."""
        ops, run = [], None
        for _path, code, count, off in self._layout:
            if count:
                run = None
                ops.append((struct.Struct(f"<{count}{code}"), off, count, "array"))
                continue
            size = struct.calcsize("<" + code)
            if run is not None and (off >= run[2] if gaps else off == run[2]):
                fmt, start, end, n = run
                run = (fmt + "x" * (off - end) + code, start, off + size, n + 1)
                ops[-1] = run
            else:
                run = (code, off, off + size, 1)
                ops.append(run)
        return [(struct.Struct("<" + op[0]), op[1], op[3]) if isinstance(op[0], str) else op for op in ops]

    # ---- encode ------------------------------------------------------------------------------
    def encode(self, *values) -> bytes:
        """The serialized message with the fields set, in the constructor's order."""
        buf = self._buf
        i = 0
        for op in self._enc_ops:
            if len(op) == 3:
                st, off, n = op
                st.pack_into(buf, off, *values[i:i + n])
                i += n
            else:
                v = values[i]
                if len(v) != op[2]:
                    raise ValueError(f"{self.msg_type.__name__}: {len(v)} values where the layout holds {op[2]}")
                op[0].pack_into(buf, op[1], *v)
                i += 1
        return bytes(buf)

    def local(self, *values) -> LocalSample:
        """The fields as an in-process sample, without CDR: what decode(encode(*values)) gives,
        arrays as tuples of the layout's length (numbers as given: a tuple passes as it is, a
        list or array is copied into one), scalars as given."""
        if not self._local_arrays:
            return LocalSample((self.layout_id, values, self, None))
        out = list(values)
        for k, count in self._local_arrays:
            v = out[k]
            if type(v) is not tuple:
                v = out[k] = tuple(v.tolist()) if type(v) is np.ndarray else tuple(v)
            if len(v) != count:
                raise ValueError(f"{self.msg_type.__name__}: {len(v)} values where the layout holds {count}")
        return LocalSample((self.layout_id, tuple(out), self, None))

    # ---- decode ------------------------------------------------------------------------------
    def decode(self, data) -> list:
        """The fields of a serialized message (or of an in-process sample); WireError when the
        message is not usable."""
        if type(data) is LocalSample:
            if data[0] == self.layout_id:
                self.local_taken += 1
                return data[1]               # type: ignore[no-any-return]  # a tuple: unpacked like the list
            data = data.data
        # same layout: at least our length (serializers may leave slack after the data; the
        # sequence lengths among the constant bytes pin every offset) and the same constants
        if len(data) < self._data_end:
            return self.decode_slow(data)
        for lo, hi, c in self._const:
            if data[lo:hi] != c:
                return self.decode_slow(data)
        self.fast += 1
        out = []
        for op in self._dec_ops:
            if len(op) == 3:
                out.extend(op[0].unpack_from(data, op[1]))
            else:
                out.append(op[0].unpack_from(data, op[1]))
        return out

    def decode_many(self, messages: list) -> list:
        """decode() of many messages at once (a bag's stream): each field as one array, a row
        per message. Messages all of this codec's length and constants are read as one block;
        otherwise each is decoded on its own (WireError as decode())."""
        n, size = len(messages), len(self.template)
        if n and all(len(m) == size for m in messages):
            block = np.frombuffer(b"".join(messages), np.uint8).reshape(n, size)
            if all(np.array_equal(block[:, lo:hi], np.broadcast_to(np.frombuffer(c, np.uint8), (n, hi - lo)))
                   for lo, hi, c in self._const):
                self.fast += n
                out = []
                for _path, code, count, off in self._layout:
                    dt = np.dtype(_DTYPE[code])
                    cols = block[:, off:off + dt.itemsize * max(count, 1)].copy().view(dt)
                    out.append(cols if count else cols[:, 0])
                return out
        rows = [self.decode(m) for m in messages]
        return [np.array([r[k] for r in rows]) for k in range(len(self._layout))]

    def decode_slow(self, data: bytes) -> list:
        self.slow += 1
        msg = deserialize_message(data, self.msg_type)
        if self.check is not None:
            reason = self.check(msg)
            if reason:
                raise WireError(reason)
        out = []
        for path, code, count, _off in self._layout:
            v = _get(msg, path)
            out.append(tuple(np.asarray(v, dtype=_DTYPE[code]).tolist()) if count else v)
        return out


STAMP = {"header.stamp.sec": ("i", 0), "header.stamp.nanosec": ("I", 0)}


def stamp_ns(sec: int, nanosec: int) -> int:
    return sec * 1_000_000_000 + nanosec


# ---- the stack's 1 kHz message layouts --------------------------------------------------------

def joint_state_codec(position: bool = True, velocity: bool = True, effort: bool = True, names=None,
                      check_lengths: bool = True) -> Codec:
    """JointState with the canonical joint names and 12-element arrays for the chosen fields;
    decode gives sec, nanosec, then the chosen arrays. A message naming other joints (it may
    name none) is refused; so is one with other array lengths unless check_lengths is off
    (the receiver then reports the length itself)."""
    from sensor_msgs.msg import JointState

    from ..robot import JOINT_NAMES

    names = list(JOINT_NAMES if names is None else names)
    proto = JointState(name=names)
    fields = dict(STAMP)
    for field, on in (("position", position), ("velocity", velocity), ("effort", effort)):
        if on:
            setattr(proto, field, [0.0] * len(names))
            fields[field] = ("d", len(names))

    def check(msg):
        if msg.name and list(msg.name) != names:
            return f"joint names {list(msg.name)[:3]}... differ from the canonical order"
        for field, on in (("position", position), ("velocity", velocity), ("effort", effort)):
            if on and check_lengths and len(getattr(msg, field)) != len(names):
                return f"{field} has {len(getattr(msg, field))} values, expected {len(names)}"
        return None

    return Codec(JointState, proto, fields, check)


def imu_codec(frame_id: str, covariances: dict | None = None, orientation: bool = True) -> Codec:
    """Imu: sec, nanosec, [orientation x, y, z, w,] angular_velocity x y z, linear_acceleration x y z."""
    from sensor_msgs.msg import Imu

    proto = Imu()
    proto.header.frame_id = frame_id
    for k, v in (covariances or {}).items():
        setattr(proto, k, v)
    fields = dict(STAMP)
    for group, axes in (("orientation", "xyzw"), ("angular_velocity", "xyz"), ("linear_acceleration", "xyz")):
        if group == "orientation" and not orientation:
            continue
        for a in axes:
            fields[f"{group}.{a}"] = ("d", 0)
    return Codec(Imu, proto, fields)


def raw_imu_codec(frame_id: str) -> Codec:
    """imu/data_raw as the bridge publishes it: no orientation (covariance[0] = -1, REP 145),
    decode gives sec, nanosec, angular_velocity x y z, linear_acceleration x y z."""
    return imu_codec(frame_id, {"orientation_covariance": [-1.0] + [0.0] * 8}, orientation=False)


def twist_codec(frame_id: str) -> Codec:
    """TwistStamped: sec, nanosec, linear x y z, angular x y z."""
    from geometry_msgs.msg import TwistStamped

    proto = TwistStamped()
    proto.header.frame_id = frame_id
    fields = dict(STAMP)
    for group in ("linear", "angular"):
        for a in "xyz":
            fields[f"twist.{group}.{a}"] = ("d", 0)
    return Codec(TwistStamped, proto, fields)


def mode_projection_codec() -> Codec:
    """ModeProjection: sec, nanosec, mode, tau_z, xd_b, stale."""
    from ebert_msgs.msg import ModeProjection

    return Codec(ModeProjection, ModeProjection(), {**STAMP, "mode": ("B", 0), "tau_z": ("d", 0),
                                                     "xd_b": ("d", 0), "stale": ("?", 0)})


def sea_power_codec() -> Codec:
    """SeaPower: sec, nanosec, motor_power, link_power, stale."""
    from ebert_msgs.msg import SeaPower

    return Codec(SeaPower, SeaPower(), {**STAMP, "motor_power": ("d", 0), "link_power": ("d", 0),
                                         "stale": ("?", 0)})


def control_signal_codec() -> Codec:
    """ControlSignal: sec, nanosec, mode, tau_z, xd_b, armed, fired, theta_z, step_bits[4]."""
    from ebert_msgs.msg import ControlSignal

    return Codec(ControlSignal, ControlSignal(), {**STAMP, "mode": ("B", 0), "tau_z": ("d", 0), "xd_b": ("d", 0),
                                                   "armed": ("?", 0), "fired": ("?", 0), "theta_z": ("d", 0),
                                                   "step_bits": ("?", 4)})
