"""CAN FD transport on python-can's in-process 'virtual' bus, frames checked against the DBC."""

import hashlib
import hmac
import itertools
import math
import struct
import zlib

import can
import cantools
import numpy as np
import pytest
from neuroctl.runtime.transport.can_transport import DBC_PATH, CanTransport, dbc_for_node, frame_crc, pack_sample

_channels = itertools.count()


def channel() -> str:
    return f"neuroctl-test-{next(_channels)}"


@pytest.fixture
def db():
    return cantools.database.load_file(str(DBC_PATH))


@pytest.fixture
def bus_pair():
    """A controller (2x2 loop) and a raw bus on the same virtual channel: the tap and the injector."""
    ch = channel()
    ctrl = CanTransport("controller", 2, 2, interface="virtual", channel=ch)
    ctrl.open()
    raw = can.Bus(interface="virtual", channel=ch, fd=True)
    yield ctrl, raw
    raw.shutdown()
    ctrl.close()


def frame(db, name: str, *, counter: int, seq: int, values, t: float = 0.0, stream: int = 77,
          frame_id: int | None = None, applied=()) -> can.Message:
    """Build a frame the way a third-party gateway would: cantools from the DBC, then the CRC.

    ``frame_id`` sends it on another ID than its message's (the CRC stays the message's own).
    """
    msg = db.get_message_by_name(name)
    crc_id = msg.frame_id
    fid = msg.frame_id if frame_id is None else frame_id
    doubles = list(values) + list(applied)
    signals = {"Counter": counter, "Count": len(values), "Applied": len(applied), "Version": 2, "Flags": 0,
               "Seq": seq, "Time": t, "Stream": stream, "CRC": 0,
               **{f"Value{i}": (doubles[i] if i < len(doubles) else 0.0) for i in range(5)}}
    data = bytearray(msg.encode(signals))
    struct.pack_into("<I", data, 60, frame_crc(crc_id, bytes(data[:60])))
    return can.Message(arbitration_id=fid, data=bytes(data), is_fd=True, is_extended_id=False)


def test_the_dbc_describes_can_fd_frames_of_doubles(db):
    names = {m.name: m for m in db.messages}
    assert {n: hex(m.frame_id) for n, m in names.items()} == {
        "NC_Y": "0x100", "NC_U": "0x101", "NC_SETPOINT": "0x102", "NC_STATUS": "0x103"}
    for m in names.values():
        assert m.is_fd and m.length == 64
        crc = m.get_signal_by_name("CRC")
        assert (crc.start, crc.length) == (480, 32)
    for sig in ("Time", "Value0", "Value3", "Value4"):
        s = names["NC_Y"].get_signal_by_name(sig)
        assert s.is_float and s.length == 64 and s.byte_order == "little_endian"


def test_traffic_decodes_with_cantools_and_is_lossless(bus_pair, db):
    ctrl, raw = bus_pair
    u = np.array([1 / 3, -math.e * 1e-200])
    ctrl.send("u", 12, 12.5, u)
    msg = raw.recv(2.0)
    assert msg.arbitration_id == 0x101 and msg.is_fd and len(msg.data) == 64
    fields = db.decode_message(msg.arbitration_id, msg.data)
    assert (fields["Seq"], fields["Count"], fields["Counter"], fields["Time"]) == (12, 2, 0, 12.5)
    assert (fields["Version"], fields["Flags"], fields["Applied"]) == (2, 0, 0)
    assert [fields["Value0"], fields["Value1"]] == u.tolist()       # doubles: bit for bit
    assert fields["Stream"] == ctrl.stream
    assert fields["CRC"] == frame_crc(0x101, bytes(msg.data[:60]))
    ctrl.send("u", 13, 13.5, u)
    assert db.decode_message(0x101, raw.recv(2.0).data)["Counter"] == 1  # rolling, per frame ID


def test_the_documented_example_frames(db):
    """docs/protocol.md shows these frames byte by byte; keep the document and the code in agreement."""
    msg = frame(db, "NC_Y", counter=7, seq=42, values=[4.2], applied=[50.0], t=42.0, stream=0x12345678)
    assert msg.data.hex(" ") == (
        "07 11 02 00 2a 00 00 00 78 56 34 12 00 00 00 00 00 00 45 40 cd cc cc cc cc cc 10 40 "
        "00 00 00 00 00 00 49 40 " + "00 " * 24 + "e8 09 b3 9c")
    keyed = pack_sample(0x100, 7, 42, 0x12345678, 42.0, [4.2], [50.0], key=bytes(range(32)))
    assert keyed.hex(" ") == (
        "07 11 02 01 2a 00 00 00 78 56 34 12 00 00 00 00 00 00 45 40 cd cc cc cc cc cc 10 40 "
        "00 00 00 00 00 00 49 40 " + "00 " * 8 +
        "bd 65 80 c2 e4 27 02 f1 dd 44 a9 a8 57 37 10 fb 85 da c0 8a")
    # The MAC as a third party computes it from the document: HMAC-SHA256 over ID + bytes 0..43.
    mac = hmac.new(bytes(range(32)), struct.pack("<I", 0x100) + keyed[:44], hashlib.sha256).digest()[:16]
    assert keyed[44:60] == mac and keyed[60:] == struct.pack("<I", zlib.crc32(struct.pack("<I", 0x100) + keyed[:60]))
    assert db.decode_message(0x100, keyed)["Flags"] == 1


def test_counter_gaps_repeats_and_corruption_are_seen(bus_pair, db):
    ctrl, raw = bus_pair
    y = [1.0, 2.0]
    raw.send(frame(db, "NC_Y", counter=250, seq=0, values=y))
    assert ctrl.recv(2.0).seq == 0
    raw.send(frame(db, "NC_Y", counter=250, seq=1, values=y))      # the same counter again
    corrupt = frame(db, "NC_Y", counter=251, seq=1, values=y)
    corrupt.data[20] ^= 0x10                                      # one bit of Value0 flipped
    raw.send(corrupt)
    raw.send(frame(db, "NC_U", counter=251, seq=1, values=y, frame_id=0x100))  # a u frame put on y's ID
    raw.send(can.Message(arbitration_id=0x100, data=bytes(8), is_fd=False, is_extended_id=False))  # classic
    raw.send(frame(db, "NC_Y", counter=3, seq=1, values=y))       # 251..255, 0..2 missing: 8 lost
    got = ctrl.recv(2.0)
    assert got.seq == 1 and got.values.tolist() == y
    assert ctrl.counters.rejected == {"repeated_frame": 1, "bad_crc": 2, "bad_length": 1}
    assert ctrl.link.lost == 8


def test_values_and_sequence_are_checked_after_the_frame(bus_pair, db):
    ctrl, raw = bus_pair
    raw.send(frame(db, "NC_Y", counter=0, seq=10, values=[1.0, 2.0]))
    raw.send(frame(db, "NC_Y", counter=1, seq=11, values=[1.0]))            # one value for a 2-output loop
    raw.send(frame(db, "NC_Y", counter=2, seq=11, values=[math.nan, 2.0]))
    raw.send(frame(db, "NC_Y", counter=3, seq=10, values=[1.0, 2.0]))       # repeated sample, new frame
    raw.send(frame(db, "NC_Y", counter=4, seq=9, values=[1.0, 2.0]))
    raw.send(frame(db, "NC_Y", counter=5, seq=11, values=[3.0, 4.0]))
    assert [ctrl.recv(2.0).seq, ctrl.recv(2.0).seq] == [10, 11]
    assert ctrl.counters.rejected == {"wrong_count": 1, "non_finite": 1, "repeated_seq": 1, "out_of_order": 1}


def test_the_32_bit_sequence_number_wraps_forward(bus_pair, db):
    ctrl, raw = bus_pair
    for counter, seq in enumerate((2**32 - 2, 2**32 - 1, 0, 1)):
        raw.send(frame(db, "NC_Y", counter=counter, seq=seq, values=[0.0, 0.0]))
    assert [ctrl.recv(2.0).seq for _ in range(4)] == [2**32 - 2, 2**32 - 1, 2**32, 2**32 + 1]
    assert ctrl.counters.rejected == {} and ctrl.link.lost == 0


def test_mimo_lockstep_exchange_and_the_reply_cache():
    ch = channel()
    ctrl = CanTransport("controller", 2, 2, interface="virtual", channel=ch)
    plant = CanTransport("plant", 2, 2, interface="virtual", channel=ch)
    with ctrl, plant:
        for k in range(20):
            y = np.array([k / 3, -k / 7])
            plant.send("y", k, k * 1.0, y)
            got = ctrl.recv(2.0)
            assert got.values.tobytes() == y.tobytes() and got.t == k * 1.0
            ctrl.send("u", got.seq, got.t, got.values[::-1] * 2)
            assert plant.recv(2.0).values.tolist() == (y[::-1] * 2).tolist()
        plant.send("y", 19, 19.0, y)              # the gateway asks again for u[19]
        assert ctrl.recv(0.3) is None             # not a new sample for the loop ...
        assert plant.recv(0.5) is None            # ... and the answer is a repeat the plant refuses
        assert ctrl.link.resent == 1 and plant.counters.rejected == {"repeated_seq": 1}
        assert plant.counters.rejected_total == 1 and ctrl.link.lost == plant.link.lost == 0


def test_node_ids_move_every_frame_id_and_the_dbc_follows():
    ch = channel()
    node3 = CanTransport("controller", 1, 1, interface="virtual", channel=ch, node_id=3)
    node0 = CanTransport("plant", 1, 1, interface="virtual", channel=ch, node_id=0)
    raw = can.Bus(interface="virtual", channel=ch, fd=True)
    with node3, node0:
        assert [node3.frame_id(k) for k in ("y", "u", "setpoint", "status")] == [0x130, 0x131, 0x132, 0x133]
        node3.send("u", 0, 0.0, [5.0])
        msg = raw.recv(2.0)
        assert msg.arbitration_id == 0x131
        assert dbc_for_node(3).decode_message(0x131, msg.data)["Value0"] == 5.0
        assert node0.recv(0.3) is None            # node 0's plant does not take node 3's inputs
    raw.shutdown()


def test_status_frame_summarises_the_status_record():
    ch = channel()
    ctrl = CanTransport("controller", 1, 1, interface="virtual", channel=ch)
    op = CanTransport("operator", 1, 1, interface="virtual", channel=ch)
    with ctrl, op:
        ctrl.send_status({"mode": "fallback", "fallback_reason": "stale", "stale": True, "steps": 1234,
                          "uptime_s": 12.25, "rejected": {"transport": {"bad_crc": 2, "repeated_seq": 1},
                                                          "loop": {"setpoint_range": 4}, "core": {}},
                          "fallback_steps": {"stale": 7, "no_setpoint": 1}, "max_step_us": 88.5,
                          "last_step_us": 40.0, "received": 99, "sent": 98, "deadline_misses": 2})
        rec = op.recv_status(2.0)
    assert rec["mode"] == "fallback" and rec["fallback_reason"] == "stale" and rec["stale"] is True
    assert rec["steps"] == 1234 and rec["uptime_s"] == 12.25 and rec["max_step_us"] == 88.5
    assert rec["rejected_total"] == {"transport": 3, "loop": 4, "core": 0}
    assert rec["fallback_steps_total"] == 8 and rec["deadline_misses"] == 2
    assert (rec["received"], rec["sent"]) == (99, 98)


def test_more_values_than_a_frame_holds_is_refused():
    with pytest.raises(ValueError, match="at most 5 values"):
        CanTransport("controller", 6, 1, interface="virtual", channel=channel())
