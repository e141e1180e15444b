"""Sensor-board framing: CRC, round trip, corruption, resynchronisation, lost frames, the pty fake."""
import threading

import numpy as np
import pytest
from waiting import EVENT, wait_for

from ebert_control.boards import protocol as P
from ebert_control.boards.serial_link import BoardReader
from ebert_control.robot import N_JOINTS
from ebert_emulation.board import BoardEmulator


def _frame(seq=7, q=None):
    q = np.linspace(-1.0, 1.0, N_JOINTS) if q is None else q
    return P.encode_sample(seq, 123456, q, [0.1, -0.2, 0.3], [0.0, 0.5, 9.81])


def test_crc16_ccitt_false_check_value():
    assert P.crc16(b"123456789") == 0x29B1


def test_frame_layout():
    f = _frame()
    assert f[:2] == b"\xEB\x5A" and f[2] == P.TYPE_SAMPLE
    assert int.from_bytes(f[3:5], "little") == 7 and f[5] == P.SAMPLE.size == 41
    assert len(f) == 2 + 4 + 41 + 2
    assert int.from_bytes(f[-2:], "little") == P.crc16(f[2:-2])


def test_round_trip_resolution():
    q = np.linspace(-1.0, 1.0, N_JOINTS)
    (s,) = P.StreamParser().feed(_frame(q=q))
    assert s.seq == 7 and s.t_us == 123456
    np.testing.assert_allclose(s.q, q, atol=0.5 / P.Q_COUNTS_PER_RAD)
    np.testing.assert_allclose(s.gyro, [0.1, -0.2, 0.3], atol=P.GYRO_LSB)
    np.testing.assert_allclose(s.accel, [0.0, 0.5, 9.81], atol=P.ACCEL_LSB)


def test_corrupted_frame_is_dropped_and_the_next_one_parses():
    parser = P.StreamParser()
    bad = bytearray(_frame(seq=1))
    bad[12] ^= 0x40
    out = parser.feed(bytes(bad) + _frame(seq=2))
    assert [s.seq for s in out] == [2]
    assert parser.crc_errors == 1


def test_garbage_and_split_feeds_resynchronise():
    parser = P.StreamParser()
    stream = b"\x00\xEB\x11garbage" + _frame(seq=10) + b"\xEB" + _frame(seq=11)
    out = []
    for i in range(0, len(stream), 5):                      # arrives in small pieces
        out += parser.feed(stream[i:i + 5])
    assert [s.seq for s in out] == [10, 11]
    assert parser.framing_errors >= 1 and parser.crc_errors == 0


def test_sequence_gaps_counted_with_wrap():
    parser = P.StreamParser()
    parser.feed(_frame(seq=0xFFFE) + _frame(seq=0xFFFF) + _frame(seq=2))
    assert parser.lost == 2                                  # 0 and 1 missing across the wrap


def test_oversized_length_is_framing_error():
    parser = P.StreamParser()
    junk = b"\xEB\x5A\x01\x00\x00\xFF" + bytes(10)
    assert parser.feed(junk + _frame(seq=3))[0].seq == 3
    assert parser.framing_errors >= 1


def test_pty_emulator_to_pyserial_reader():
    emu = BoardEmulator()
    reader = BoardReader(emu.port)
    try:
        for k in range(5):
            emu.send(k * 1000, np.full(N_JOINTS, 0.01 * k), np.zeros(3), [0, 0, 9.81])
        emu.corrupt_next = True
        emu.send(5000, np.zeros(N_JOINTS), np.zeros(3), [0, 0, 9.81])
        emu.send(6000, np.full(N_JOINTS, 0.06), np.zeros(3), [0, 0, 9.81])
        samples = []
        wait_for(lambda: len(samples) >= 6, EVENT, "6 frames through the pty", observe=lambda: [s.seq for s in samples],
                 step=lambda: samples.extend(reader.poll()))
        assert [s.seq for s in samples] == [0, 1, 2, 3, 4, 6]
        assert reader.parser.crc_errors == 1 and reader.parser.lost == 1
        assert samples[-1].q[0] == pytest.approx(0.06, abs=1e-3)
    finally:
        reader.close()
        emu.close()


def test_emulated_frame_is_readable_when_send_returns(busy_core):
    """The pty hands a frame to the reader's side in send(), not later in a kernel worker the
    host's scheduler may keep waiting (one core kept busy): each poll right after a send finds
    exactly that frame."""
    emu = BoardEmulator()
    reader = BoardReader(emu.port)
    try:
        late = []
        for k in range(2000):
            emu.send(k * 1000, np.full(N_JOINTS, 1e-4 * k), np.zeros(3), [0, 0, 9.81])
            got = [s.seq for s in reader.poll()]
            if got != [k]:
                late.append((k, got))
        assert not late, f"{len(late)} of 2000 frames not readable when send() returned (seq, read): {late[:8]}"
        assert reader.parser.lost == 0 and reader.parser.crc_errors == 0
    finally:
        reader.close()
        emu.close()


def test_emulated_board_never_blocks_when_nobody_reads():
    """With the reader gone quiet the pty fills; send() must return (counting what it dropped)
    rather than block the thread that also runs the plant and the bridge."""
    emu = BoardEmulator()
    reader = BoardReader(emu.port)
    done = threading.Event()

    def flood():
        for k in range(20000):
            emu.send(k * 1000, np.zeros(N_JOINTS), np.zeros(3), [0, 0, 9.81])
        done.set()

    worker = threading.Thread(target=flood, daemon=True)
    try:
        worker.start()
        assert done.wait(60), "send() blocked on a full pty with nobody reading"
        assert emu.dropped > 0
        # once the reader reads again, frames flow: the newest ones arrive whole
        samples = []

        def step():
            emu.send(0, np.full(N_JOINTS, 0.02), np.zeros(3), [0, 0, 9.81])
            samples.extend(reader.poll())

        wait_for(lambda: any(s.q[0] > 0.01 for s in samples), EVENT, "a whole frame once the reader reads again",
                 observe=lambda: len(samples), step=step)
    finally:
        reader.close()
        emu.close()


def test_missing_port_is_a_clear_error():
    with pytest.raises(OSError, match="/dev/does-not-exist"):
        BoardReader("/dev/does-not-exist")
