"""The SIL plant bridge over real transports: lockstep equals the in-process run, also with a lost u."""

import itertools
import json
import subprocess
import sys
import threading

import numpy as np
import pytest
from neuroctl.runtime.transport.can_transport import CanTransport
from neuroctl.runtime.transport.zenoh_transport import ZenohTransport
from neuroctl.sim_bridge.bridge import PlantBridge, load_record
from neuroctl.sim_bridge.closed_loop import run_closed_loop, setpoint_schedule
from neuroctl.sim_bridge.plant import Plant
from transport_helpers import free_endpoint

_channels = itertools.count()


class PI:
    """A plain PI law around the resting input: deterministic, so runs can be compared exactly."""

    def __init__(self, plant: Plant, kp: float = 0.5, ki: float = 0.3) -> None:
        k_inv = np.linalg.pinv(plant.dc_gain(nominal=True))
        self.kp, self.ki = kp * k_inv, ki * k_inv

    def reset(self, u0) -> None:
        self.u0, self.s = np.array(u0, float), 0.0

    def update(self, y, y_sp, t) -> np.ndarray:
        e = np.asarray(y_sp, float) - y
        self.s = self.s + e
        return self.u0 + self.kp @ e + self.ki @ self.s


class LoseOneZenohU(ZenohTransport):
    """A controller transport whose u[3] is lost on the way the first time (it thinks it sent it)."""

    lost = False

    def send(self, kind, seq, t, values, u_applied=None):
        if kind == "u" and seq == 3 and not self.lost:
            self.lost = True
            self._reply.remember(seq, t, values)  # what send() remembers; the put never happens
            return
        super().send(kind, seq, t, values, u_applied)


class LoseOneCanU(CanTransport):
    """A controller transport whose first u[3] frame never reaches the bus (its counter is spent)."""

    lost = False

    def _put(self, frame_id, data):
        if frame_id == self.frame_id("u") and self.codec().peek(data)[1] == 3 and not self.lost:
            self.lost = True
            return True  # "sent": the frame and its counter are spent, the bus never saw it
        return super()._put(frame_id, data)


def serve(transport, controller, u_rest, y_sp, stop: threading.Event) -> None:
    """The controller side of lockstep: answer each new y[k] with u[k] (same seq and t)."""
    controller.reset(u_rest)
    with transport:
        while not stop.is_set():
            s = transport.recv(0.05)
            if s is not None and s.kind == "y":
                transport.send("u", s.seq, s.t, controller.update(s.values, y_sp, s.t))


def resting_input(plant_name: str, y0=None, gain_scale=None) -> np.ndarray:
    probe = Plant(plant_name, gain_scale=gain_scale)
    probe.reset(y0)
    return probe.u_rest[0].copy()


def lockstep_over(make_pair, plant_name: str, sp, steps: int, y0=None):
    ctrl_tr, plant_tr = make_pair()
    u_rest = resting_input(plant_name, y0)
    stop = threading.Event()
    server = threading.Thread(target=serve, args=(ctrl_tr, PI(Plant(plant_name)), u_rest, np.array(sp), stop))
    server.start()
    try:
        with plant_tr:
            run = PlantBridge(Plant(plant_name), plant_tr, retry_s=0.05).run_lockstep(steps, y0, y_sp=sp)
    finally:
        stop.set()
        server.join(10)
    ref = run_closed_loop(Plant(plant_name), PI(Plant(plant_name)), setpoint_schedule(sp, steps, len(sp)), y0=y0)
    return run, ref, ctrl_tr


def zenoh_pair(lossy: bool):
    def make():
        ep = free_endpoint()
        cls = LoseOneZenohU if lossy else ZenohTransport
        return cls("controller", "test/bridge", 1, 1, listen=[ep]), ZenohTransport("plant", "test/bridge", 1, 1,
                                                                                   connect=[ep])
    return make


def can_pair(lossy: bool):
    def make():
        ch = f"neuroctl-bridge-{next(_channels)}"
        cls = LoseOneCanU if lossy else CanTransport
        return (cls("controller", 2, 2, interface="virtual", channel=ch),
                CanTransport("plant", 2, 2, interface="virtual", channel=ch))
    return make


@pytest.mark.parametrize("lossy", [False, True], ids=["clean", "u3-lost"])
def test_zenoh_lockstep_equals_the_in_process_run(lossy):
    run, ref, ctrl = lockstep_over(zenoh_pair(lossy), "siso", [5.0], 120, y0=[1.0])
    assert run.trajectory.y.tobytes() == ref.y.tobytes() and run.trajectory.u.tobytes() == ref.u.tobytes()
    assert np.array_equal(run.trajectory.u_rest, ref.u_rest)
    if lossy:
        assert ctrl.link.resent == 1 and run.republished >= 1   # y[3] again -> the cached u[3] again
    assert run.transport["rejected_total"] == 0 and run.transport["lost"] == 0


@pytest.mark.parametrize("lossy", [False, True], ids=["clean", "u3-lost"])
def test_can_mimo_lockstep_equals_the_in_process_run(lossy):
    run, ref, ctrl = lockstep_over(can_pair(lossy), "distillation", [2.5, 2.0], 120)
    assert run.trajectory.y.tobytes() == ref.y.tobytes() and run.trajectory.u.tobytes() == ref.u.tobytes()
    if lossy:
        assert ctrl.link.resent == 1
        assert run.transport["lost"] == 1          # the plant saw the gap in the u frames' counter
    else:
        assert run.transport["lost"] == 0


def test_realtime_applies_the_latest_input_every_sample():
    ch = f"neuroctl-bridge-{next(_channels)}"
    ctrl_tr = CanTransport("controller", 1, 1, interface="virtual", channel=ch)
    plant_tr = CanTransport("plant", 1, 1, interface="virtual", channel=ch)
    stop = threading.Event()
    server = threading.Thread(target=serve, args=(ctrl_tr, PI(Plant("siso")), resting_input("siso"),
                                                  np.array([4.0]), stop))
    server.start()
    try:
        with plant_tr:
            run = PlantBridge(Plant("siso"), plant_tr).run_realtime(40, time_scale=0.01)
    finally:
        stop.set()
        server.join(10)
    traj = run.trajectory
    assert traj.y.shape == (40, 1) and run.mode == "realtime"
    assert np.any(traj.u != traj.u_rest)        # the controller's inputs were applied
    replay = Plant("siso")
    y = replay.reset()[0]
    for k in range(40):                          # the recorded u explains the recorded y exactly
        assert y.tobytes() == traj.y[k].tobytes()
        y = replay.step(traj.u[k])[0]


def test_neuroctl_sim_as_a_process_records_the_lockstep_run(tmp_path):
    ep = free_endpoint()
    ctrl_tr = ZenohTransport("controller", "test/sim", 1, 1, listen=[ep])
    stop = threading.Event()
    u_rest = resting_input("siso", [2.0], gain_scale=1.2)  # eval resets on the true plant's resting input
    server = threading.Thread(target=serve, args=(ctrl_tr, PI(Plant("siso")), u_rest, np.array([6.0]), stop))
    server.start()
    record = tmp_path / "run.npz"
    try:
        out = subprocess.run(
            [sys.executable, "-m", "neuroctl", "sim", "--plant", "siso", "--transport", "zenoh", "--prefix", "test/sim",
             "--connect", ep, "--lockstep", "--steps", "80", "--y0", "2", "--gain-scale", "1.2",
             "--record", str(record)], capture_output=True, text=True, timeout=120)
    finally:
        stop.set()
        server.join(10)
    assert out.returncode == 0, out.stderr
    summary = json.loads(out.stdout)
    assert summary["steps"] == 80 and summary["rejected_total"] == 0 and summary["steps_per_s"] > 0
    traj = load_record(str(record))
    # The controller was told nothing of the gain error; the plant in the process had it.
    ref = run_closed_loop(Plant("siso", gain_scale=1.2), PI(Plant("siso")), setpoint_schedule([6.0], 80, 1), y0=[2.0])
    assert traj.y.tobytes() == ref.y.tobytes() and traj.u.tobytes() == ref.u.tobytes()


def test_neuroctl_sim_without_a_controller_fails_in_one_line():
    out = subprocess.run([sys.executable, "-m", "neuroctl", "sim", "--plant", "siso", "--transport", "zenoh",
                          "--connect", free_endpoint(), "--steps", "5", "--wait", "0.5"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert "no input u[0] from the controller within 0.5 s" in out.stderr
