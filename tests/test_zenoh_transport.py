"""Zenoh transport on real loopback sessions (explicit endpoints, multicast scouting off)."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from neuroctl.runtime import wire
from neuroctl.runtime.transport.zenoh_transport import ZenohTransport
from transport_helpers import Frames, RawZenoh, deliver, free_endpoint, until


@pytest.fixture
def loop2x2():
    """A controller listening and a plant connected to it, both for a 2-input, 2-output loop."""
    ep = free_endpoint()
    ctrl = ZenohTransport("controller", "test/z", 2, 2, listen=[ep])
    plant = ZenohTransport("plant", "test/z", 2, 2, connect=[ep])
    ctrl.open()
    plant.open()
    yield ctrl, plant, ep
    plant.close()
    ctrl.close()


def test_samples_travel_bit_exact_both_ways(loop2x2):
    ctrl, plant, _ = loop2x2
    y0 = np.array([1 / 3, -2.5e-300])
    first = deliver(lambda: plant.send("y", 0, 0.0, y0), ctrl.recv)
    assert first.kind == "y" and first.values.tobytes() == y0.tobytes()
    for k in range(1, 50):
        y = np.array([k / 7, -k * math.pi])
        plant.send("y", k, k * 0.1, y)
        got = ctrl.recv(2.0)
        assert (got.seq, got.t, got.values.tobytes()) == (k, k * 0.1, y.tobytes())
        ctrl.send("u", k, got.t, got.values * 3)
        back = plant.recv(2.0)
        assert back.kind == "u" and back.seq == k and np.array_equal(back.values, y * 3)
    assert ctrl.counters.rejected == {} and plant.counters.rejected == {}
    assert ctrl.link.lost == 0


def test_every_bad_payload_is_counted_by_reason_and_the_receiver_goes_on(loop2x2):
    ctrl, _, ep = loop2x2
    raw = RawZenoh(ep)
    try:
        deliver(lambda: raw.put("test/z/y", wire.encode("y", 0, 0.0, [0.0, 0.0], stream=5)), ctrl.recv)
        good = wire.encode("y", 1, 1.0, [1.0, 2.0], stream=5, counter=1)
        bad = {
            "bad_magic": b"definitely not a neuroctl frame, just some text",
            "bad_length": good[:-3],
            "bad_version": wire.pack_raw(1, 5, 1, 1.0, [1.0, 2.0], version=1),
            "bad_crc": good[:34] + bytes([good[34] ^ 0x40]) + good[35:],
            "non_finite": wire.pack_raw(1, 5, 1, 1.0, [math.nan, 2.0]),
            "kind_mismatch": wire.encode("u", 1, 1.0, [1.0, 2.0], stream=5),   # a u frame on the y key
            "wrong_count": wire.encode("y", 1, 1.0, [1.0, 2.0, 3.0], stream=5),
            "bad_mac": wire.encode("y", 1, 1.0, [1.0, 2.0], stream=5, key=bytes(32)),  # a keyed sender
            "oversize": b"NC" + bytes(4096),
        }
        for data in bad.values():
            raw.put("test/z/y", data)
        raw.put("test/z/y", good)
        got = ctrl.recv(5.0)
        assert got is not None and got.seq == 1 and np.array_equal(got.values, [1.0, 2.0])
        assert ctrl.counters.rejected == {reason: 1 for reason in bad}
        # A set point with a NaN on its own key is refused the same way; a good one after it is taken.
        raw.put("test/z/setpoint", wire.pack_raw(3, 8, 0, 0.0, [math.inf, 1.0]))
        raw.put("test/z/setpoint", wire.encode("setpoint", 1, 0.0, [2.5, 2.0], stream=8))
        sp = ctrl.recv(5.0)
        assert sp.kind == "setpoint" and sp.values.tolist() == [2.5, 2.0]
        assert ctrl.counters.rejected["non_finite"] == 2
    finally:
        raw.close()


def test_out_of_order_repeated_stale_and_restarted_senders(loop2x2):
    ctrl, _, ep = loop2x2
    raw, frames = RawZenoh(ep), Frames()
    try:
        def y(seq, stream=1):
            raw.put("test/z/y", frames("y", seq, float(seq), [float(seq), 0.0], stream))

        deliver(lambda: y(10), ctrl.recv)
        for seq in (9, 10, 14, 14, 12):    # older, repeated, gap of 3, repeated, older
            y(seq)
        y(15)
        seen = [ctrl.recv(2.0).seq, ctrl.recv(2.0).seq]
        assert seen == [14, 15]
        assert ctrl.counters.rejected == {"out_of_order": 2, "repeated_seq": 2}
        # 9 and 12 came with fresh counters: no honest sender does that (a re-send repeats the seq),
        # so they do not move the counter, and the next frame shows two frames missing.
        assert ctrl.link.lost == 2
        # The sender restarted: a new stream is adopted after three consecutive in-order frames.
        y(0, stream=2)
        y(1, stream=2)
        y(2, stream=2)
        assert ctrl.recv(2.0).seq == 2 and ctrl.link.restarts == 1
        assert ctrl.counters.rejected["new_stream"] == 2
        y(16, stream=1)                                # the old stream is gone for good
        y(3, stream=2)
        assert ctrl.recv(2.0).seq == 3
        assert ctrl.counters.rejected["stale_stream"] == 1
    finally:
        raw.close()


def test_a_repeated_y_gets_the_cached_u_again_without_reaching_the_loop(loop2x2):
    ctrl, plant, _ = loop2x2
    deliver(lambda: plant.send("y", 5, 5.0, [1.0, 1.0]), ctrl.recv)
    ctrl.send("u", 5, 5.0, np.array([7.0, 8.0]))
    assert plant.recv(2.0).values.tolist() == [7.0, 8.0]
    plant.send("y", 5, 5.0, [1.0, 1.0])               # as if u[5] had not arrived
    assert ctrl.recv(0.5) is None                     # the loop does not see y[5] twice ...
    until(lambda: plant.recv(0.1) is None and plant.counters.rejected.get("repeated_seq"), 5, "the resent u")
    assert ctrl.link.resent == 1                       # ... and u[5] went out again
    assert ctrl.counters.rejected == {"repeated_seq": 1}


def test_status_records_reach_an_operator_and_bad_ones_are_counted():
    ep, op_ep = free_endpoint(), free_endpoint()
    ctrl = ZenohTransport("controller", "test/s", 1, 1, listen=[ep])
    # Peers do not relay for each other: the injector needs its own link to the operator.
    op = ZenohTransport("operator", "test/s", 1, 1, connect=[ep], listen=[op_ep])
    ctrl.open()
    op.open()
    raw = RawZenoh(op_ep)
    try:
        record = {"format": "neuroctl.status/1", "steps": 3, "u": [1.5], "rejected": {"transport": {}}}
        got = until(lambda: (ctrl.send_status(record), op.recv_status(0.1))[1], 10, "a status record")
        assert got == record
        raw.put("test/s/status", b"\xff\xfe not json")
        raw.put("test/s/status", b"[1, 2]")
        raw.put("test/s/status", json.dumps({"steps": 4}).encode())
        assert op.recv_status(5.0) == {"steps": 4}
        assert op.counters.rejected == {"bad_status": 2}
        ctrl.send_status({"jitter_us": {"max": math.inf}, "y": [math.nan, 1.0]})  # strict JSON: null
        assert op.recv_status(5.0) == {"jitter_us": {"max": None}, "y": [None, 1.0]}
    finally:
        raw.close()
        op.close()
        ctrl.close()


def neuroctl(*args, timeout=60):
    return subprocess.Popen([sys.executable, "-m", "neuroctl", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def test_setpoint_command_sends_and_prints_the_next_status():
    ep = free_endpoint()
    ctrl = ZenohTransport("controller", "test/op", 1, 2, listen=[ep])
    ctrl.open()
    try:
        proc = neuroctl("setpoint", "--prefix", "test/op", "--connect", ep, "--status", "--timeout", "20", "2.5,2")
        sp = until(lambda: ctrl.recv(0.1), 30, "the set point")
        assert sp.kind == "setpoint" and sp.values.tolist() == [2.5, 2.0] and sp.seq == 0
        status = {"format": "neuroctl.status/1", "setpoint_target": [2.5, 2.0]}

        def answered():
            ctrl.send_status(status)
            try:
                return proc.wait(0.05) is not None
            except subprocess.TimeoutExpired:
                return False

        until(answered, 30, "neuroctl setpoint to exit")
        out, err = proc.communicate()
        assert proc.returncode == 0, err
        assert json.loads(out) == status
    finally:
        ctrl.close()


def test_setpoint_command_without_a_controller_says_so():
    proc = neuroctl("setpoint", "--connect", free_endpoint(), "--timeout", "0.5", "5")
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 1
    assert "no controller subscribed to neuroctl/setpoint" in err and "Traceback" not in err


def test_setpoint_command_refuses_bad_input_in_one_line():
    for args in (["abc"], ["nan"], ["--prefix", "a/*/b", "1"], ["--connect", "127.0.0.1:7447", "1"]):
        proc = neuroctl("setpoint", *args)
        out, err = proc.communicate(timeout=60)
        assert proc.returncode == 2, (args, err)
        assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
