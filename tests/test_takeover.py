"""No one-frame takeover: the two attacks of a hostile client, on real Zenoh sessions and a CAN bus.

Attack 1: one frame with a new stream id (the old rules adopted it at once, and every real frame
after it was a 'stale_stream').  Attack 2: one frame of the real stream with seq 2**64 - 1 (every
real frame after it was 'out_of_order', for good).  Both must leave the real sender in charge.
"""

import itertools
import os

import can
import numpy as np
import pytest
from neuroctl.runtime import wire
from neuroctl.runtime.transport.can_transport import CanTransport, pack_sample
from neuroctl.runtime.transport.sequence import ADOPT_AFTER, FrameCounter, LinkStats, SequenceGate
from neuroctl.runtime.transport.zenoh_transport import ZenohTransport
from transport_helpers import RawZenoh, deliver, free_endpoint, until

_channels = itertools.count()


@pytest.fixture
def zenoh_loop():
    """Controller, plant, and a hostile client linked to both (Zenoh peers do not relay)."""
    ep, plant_ep = free_endpoint(), free_endpoint()
    ctrl = ZenohTransport("controller", "test/takeover", 1, 1, listen=[ep])
    plant = ZenohTransport("plant", "test/takeover", 1, 1, connect=[ep], listen=[plant_ep])
    ctrl.open()
    plant.open()
    raw = RawZenoh(ep)
    raw_to_plant = RawZenoh(plant_ep)
    raw.to_plant = raw_to_plant
    yield ctrl, plant, raw
    raw_to_plant.close()
    raw.close()
    plant.close()
    ctrl.close()


def test_zenoh_one_forged_y_takes_nothing_over(zenoh_loop):
    ctrl, plant, raw = zenoh_loop
    deliver(lambda: plant.send("y", 0, 0.0, [1.0]), ctrl.recv)
    raw.put("test/takeover/y", wire.encode("y", 0, 0.0, [9.0], stream=0xBAD))                   # attack 1
    raw.put("test/takeover/y", wire.encode("y", 2**64 - 1, 0.0, [9.0], stream=plant.stream, counter=99))  # 2
    until(lambda: ctrl.counters.rejected_total >= 2 or ctrl.recv(0.05), 10, "the forged frames")
    for k in range(1, 6):
        plant.send("y", k, float(k), [1.0 + k])
        got = ctrl.recv(2.0)
        assert got is not None and got.seq == k and got.values.tolist() == [1.0 + k]
    assert ctrl.counters.rejected == {"new_stream": 1, "seq_jump": 1}
    assert ctrl.link.restarts == 0


def test_zenoh_a_forged_u_from_another_client_is_not_applied(zenoh_loop):
    ctrl, plant, raw = zenoh_loop
    deliver(lambda: ctrl.send("u", 0, 0.0, [40.0]), plant.recv)
    raw.to_plant.put("test/takeover/u", wire.encode("u", 1, 1.0, [100.0], stream=0xBAD))
    until(lambda: plant.counters.rejected.get("new_stream") or plant.recv(0.05), 10, "the forged u")
    ctrl.send("u", 1, 1.0, [41.0])
    assert plant.recv(2.0).values.tolist() == [41.0]
    assert plant.counters.rejected == {"new_stream": 1}


def test_zenoh_a_keyed_link_refuses_every_forgery():
    ep = free_endpoint()
    key = os.urandom(32)
    ctrl = ZenohTransport("controller", "test/keyed", 1, 1, listen=[ep], key=key)
    plant = ZenohTransport("plant", "test/keyed", 1, 1, connect=[ep], key=key)
    ctrl.open()
    plant.open()
    raw = RawZenoh(ep)
    try:
        deliver(lambda: plant.send("y", 0, 0.0, [1.0]), ctrl.recv)
        # Even ADOPT_AFTER in-order frames of a new stream cannot start it without the key.
        for seq in range(ADOPT_AFTER + 2):
            raw.put("test/keyed/y", wire.encode("y", seq, 0.0, [9.0], stream=0xBAD, counter=seq, key=os.urandom(32)))
        raw.put("test/keyed/y", wire.encode("y", 2**64 - 1, 0.0, [9.0], stream=plant.stream, counter=1))
        until(lambda: ctrl.counters.rejected.get("bad_mac", 0) >= ADOPT_AFTER + 3 or ctrl.recv(0.05), 10, "forgeries")
        plant.send("y", 1, 1.0, [2.0])
        assert ctrl.recv(2.0).values.tolist() == [2.0]
        assert ctrl.counters.rejected == {"bad_mac": ADOPT_AFTER + 3} and ctrl.link.restarts == 0
    finally:
        raw.close()
        plant.close()
        ctrl.close()


def test_can_the_same_two_attacks_fail():
    ch = f"neuroctl-takeover-{next(_channels)}"
    ctrl = CanTransport("controller", 1, 1, interface="virtual", channel=ch)
    plant = CanTransport("plant", 1, 1, interface="virtual", channel=ch)
    raw = can.Bus(interface="virtual", channel=ch, fd=True)
    with ctrl, plant:
        plant.send("y", 0, 0.0, [1.0])
        assert ctrl.recv(2.0).seq == 0
        for data in (pack_sample(0x100, 0, 0, 0xBAD, 0.0, [9.0]),                    # a new stream id
                     pack_sample(0x100, 1, 2**32 - 1, plant.stream, 0.0, [9.0]),     # seq far behind
                     pack_sample(0x100, 1, 2**31 - 1, plant.stream, 0.0, [9.0])):    # seq half the ring ahead
            raw.send(can.Message(arbitration_id=0x100, data=data, is_fd=True, is_extended_id=False))
        for k in range(1, 6):
            plant.send("y", k, float(k), [1.0 + k])
            got = ctrl.recv(2.0)
            assert got is not None and got.seq == k
        ctrl.send("u", 4, 4.0, [40.0])              # the plant hears the real controller first ...
        assert plant.recv(2.0).values.tolist() == [40.0]
        # ... then a forged u, new stream id, u = 100
        raw.send(can.Message(arbitration_id=0x101, data=pack_sample(0x101, 0, 5, 0xBAD, 5.0, [100.0]),
                             is_fd=True, is_extended_id=False))
        ctrl.send("u", 5, 5.0, [41.0])
        assert plant.recv(2.0).values.tolist() == [41.0]
    raw.shutdown()
    assert ctrl.counters.rejected == {"new_stream": 1, "out_of_order": 1, "seq_jump": 1}
    assert plant.counters.rejected == {"new_stream": 1}


def test_a_restarted_sender_is_adopted_after_in_order_frames_or_silence():
    now = [0.0]
    gate = SequenceGate(LinkStats(), silence_s=3.0, clock=lambda: now[0])
    assert gate.check("y", 1, 0) == (None, 0)
    # A new stream: candidate until ADOPT_AFTER consecutive in-order frames.
    assert [gate.check("y", 2, s)[0] for s in range(ADOPT_AFTER)] == ["new_stream"] * (ADOPT_AFTER - 1) + [None]
    assert gate.check("y", 1, 1)[0] == "stale_stream"
    # Frames that do not continue the candidate start its count again.
    assert [gate.check("y", 3, s)[0] for s in (0, 5, 6)] == ["new_stream"] * 3
    # After the current stream was silent for silence_s, one frame is enough (a plant restart in lockstep).
    now[0] = 10.0
    assert gate.check("y", 4, 0) == (None, 0)
    # A jump beyond the bound is a candidate too: the real sender after a long outage is back soon.
    assert gate.check("y", 4, 1)[0] is None
    assert [gate.check("y", 4, 5000 + i)[0] for i in range(ADOPT_AFTER)] == ["seq_jump"] * (ADOPT_AFTER - 1) + [None]


def test_frame_counter_lost_late_and_repeated():
    stats = LinkStats()
    fc = FrameCounter(stats, 256)
    for c in (0, 1, 3, 2, 2, 6):  # 2 late; 2 again a repeat; 4, 5 lost
        if not fc.is_repeat("y", 7, c):
            fc.commit("y", 7, c)
        else:
            stats.resent += 0
    assert (stats.lost, stats.late) == (2, 1)
    assert fc.is_repeat("y", 7, 2) and fc.is_repeat("y", 7, 6) and not fc.is_repeat("y", 7, 4)
    assert not fc.is_repeat("y", 8, 6)  # another stream: its own counter


def test_the_bridge_clamps_a_hostile_u_to_its_limits():
    from neuroctl.sim_bridge.bridge import PlantBridge
    from neuroctl.sim_bridge.plant import Plant

    ch = f"neuroctl-takeover-{next(_channels)}"
    ctrl = CanTransport("controller", 1, 1, interface="virtual", channel=ch)
    plant_tr = CanTransport("plant", 1, 1, interface="virtual", channel=ch)
    import threading

    stop = threading.Event()

    def serve():
        with ctrl:
            while not stop.is_set():
                s = ctrl.recv(0.05)
                if s is not None:
                    ctrl.send("u", s.seq, s.t, [100.0 if s.seq % 2 else -5.0])

    th = threading.Thread(target=serve)
    th.start()
    try:
        with plant_tr:
            run = PlantBridge(Plant("siso"), plant_tr, retry_s=0.05, u_limits=(np.array([0.0]), np.array([90.0]))
                              ).run_lockstep(10)
    finally:
        stop.set()
        th.join(10)
    assert run.clamped == 10 and run.trajectory.u.max() == 100.0   # recorded as received ...
    ref = Plant("siso")
    y = ref.reset()[0]
    for k in range(10):                                            # ... applied within [0, 90]
        assert run.trajectory.y[k].tolist() == y.tolist()
        y = ref.step([90.0 if k % 2 else 0.0])[0]
