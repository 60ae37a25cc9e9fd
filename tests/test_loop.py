"""The loop driver in lockstep and periodic mode.

The transport here is an in-memory pair implementing the Transport ABC: these tests are about
the loop's own logic (stepping, timing, staleness, set-point checks, status), not the wire; the
Zenoh round trip is in test_loop_zenoh.py.
"""

from __future__ import annotations

import queue
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import runtime_models as rm
from neuroctl.runtime.controller import ControllerCore
from neuroctl.runtime.deploy import load_deploy
from neuroctl.runtime.loop import build_loop
from neuroctl.runtime.plant_spec import load_plant_spec
from neuroctl.runtime.transport.base import Counters, Sample, Transport
from neuroctl.sim_bridge.closed_loop import run_closed_loop, setpoint_schedule
from neuroctl.sim_bridge.plant import Plant


class MemoryEnd(Transport):
    """One end of an in-process link: ``send`` lands in the peer's inbox."""

    def __init__(self, role: str) -> None:
        self.role, self.counters = role, Counters()
        self.inbox: queue.Queue[Sample] = queue.Queue()
        self.peer: MemoryEnd | None = None
        self.status: list[dict] = []
        self.opened = self.closed = 0
        self.stall_once_s = 0.0  # make one recv block this long (a stalled OS, for deadline misses)

    def open(self) -> None:
        self.opened += 1

    def close(self) -> None:
        self.closed += 1

    def send(self, kind: str, seq: int, t: float, values: np.ndarray) -> None:
        self.counters.sent += 1
        self.peer.inbox.put(Sample(kind, seq, t, np.array(values, float)))

    def recv(self, timeout_s: float) -> Sample | None:
        if self.stall_once_s:
            time.sleep(self.stall_once_s)
            self.stall_once_s = 0.0
        try:
            s = self.inbox.get(timeout=timeout_s)
        except queue.Empty:
            return None
        self.counters.received += 1
        return s

    def send_status(self, status: dict) -> None:
        self.status.append(status)


def link() -> tuple[MemoryEnd, MemoryEnd]:
    a, b = MemoryEnd("controller"), MemoryEnd("plant")
    a.peer, b.peer = b, a
    return a, b


def start(loop, **kw) -> tuple[threading.Thread, dict]:
    result: dict = {}
    th = threading.Thread(target=lambda: result.update(loop.run(**kw)), daemon=True)
    th.start()
    return th, result


def wait_u(end: MemoryEnd, timeout: float = 5.0) -> Sample:
    s = end.inbox.get(timeout=timeout)
    assert s.kind == "u"
    return s


@pytest.fixture
def incremental_model(tmp_path: Path) -> Path:
    return rm.copy_model(rm.incremental(0.5), tmp_path / "models")


def test_lockstep_reproduces_the_offline_closed_loop_exactly(tmp_path: Path, incremental_model: Path):
    steps = 60
    cfg = load_deploy(rm.write_deploy(tmp_path, incremental_model, bounds={"du_max": [4.0]},
                                      timing={"mode": "lockstep", "ts": 1.0, "max_steps": steps}))
    ctrl, plant_end = link()
    loop = build_loop(cfg, ctrl)
    th, final = start(loop)
    plant = Plant(load_plant_spec("siso"))
    y = plant.reset()[0]
    plant_end.send("setpoint", 0, 0.0, np.array([5.0]))
    us = []
    for k in range(steps):
        plant_end.send("y", 100 + k, float(k), y)
        u = wait_u(plant_end)
        assert (u.seq, u.t) == (100 + k, float(k))  # u answers the y it was computed from
        us.append(u.values[0])
        y = plant.step(u.values)[0]
    th.join(5)
    assert not th.is_alive()

    # The same core, same limits, offline: the loop must not change a single number.
    offline = ControllerCore.from_manifest(incremental_model, limits=cfg.limits)
    traj = run_closed_loop(Plant(load_plant_spec("siso")), offline, setpoint_schedule(5.0, steps, 1))
    assert us == traj.u[:, 0].tolist()
    assert final["steps"] == steps and final["model_steps"] == steps and final["mode"] == "model"
    assert ctrl.opened == 1 and ctrl.closed == 1
    assert final["u"] == [us[-1]] and final["setpoint"] == [5.0]


def test_lockstep_rejects_bad_measurements_and_setpoints(tmp_path: Path, incremental_model: Path):
    cfg = load_deploy(rm.write_deploy(tmp_path, incremental_model,
                                      setpoint={"min": [0.0], "max": [8.0], "max_rate": [0.5]},
                                      timing={"mode": "lockstep", "ts": 1.0, "max_steps": 4}))
    ctrl, plant_end = link()
    th, final = start(build_loop(cfg, ctrl))
    plant_end.send("setpoint", 0, 0.0, np.array([2.0]))
    plant_end.send("setpoint", 1, 0.0, np.array([9.0]))        # outside [0, 8]: rejected
    plant_end.send("setpoint", 2, 0.0, np.array([1.0, 2.0]))   # wrong length: rejected
    plant_end.send("u", 0, 0.0, np.array([1.0]))               # a controller does not take u
    plant_end.send("y", 5, 0.0, np.array([0.0]))
    assert wait_u(plant_end).seq == 5
    plant_end.send("y", 6, 1.0, np.array([np.nan]))            # not finite: rejected, not answered
    plant_end.send("y", 7, 1.0, np.array([0.0, 1.0]))          # wrong length: rejected, not answered
    plant_end.send("setpoint", 3, 1.0, np.array([4.0]))        # accepted, ramps at 0.5 per sample
    for k in range(8, 11):
        plant_end.send("y", k, float(k), np.array([0.0]))
        assert wait_u(plant_end).seq == k                      # nothing answered the rejected ones
    th.join(5)
    assert final["rejected"]["loop"] == {"setpoint_range": 1, "setpoint_length": 1, "unexpected_kind": 1,
                                         "y_nonfinite": 1, "y_length": 1}
    assert final["setpoint_target"] == [4.0] and final["setpoint"] == [3.5]  # 2 -> 2.5 -> 3 -> 3.5
    assert final["steps"] == 4


def test_no_setpoint_holds_initial_u(tmp_path: Path, incremental_model: Path):
    cfg = load_deploy(rm.write_deploy(tmp_path, incremental_model, initial_u=[7.0],
                                      timing={"mode": "lockstep", "ts": 1.0, "max_steps": 2}))
    ctrl, plant_end = link()
    th, final = start(build_loop(cfg, ctrl))
    for k in range(2):
        plant_end.send("y", k, float(k), np.array([1.0]))
        assert wait_u(plant_end).values.tolist() == [7.0]
    th.join(5)
    assert final["mode"] == "fallback" and final["fallback_reason"] == "no_setpoint"


def test_lockstep_flags_a_stale_plant_and_resumes(tmp_path: Path, incremental_model: Path):
    # ts 1 s at time_scale 0.01: 10 ms per process second; stale after 3 s = 30 ms of silence.
    cfg = load_deploy(rm.write_deploy(tmp_path, incremental_model, fallback={"stale_timeout_s": 3.0},
                                      status={"period_s": 1.0},
                                      timing={"mode": "lockstep", "ts": 1.0, "time_scale": 0.01, "max_steps": 3}))
    ctrl, plant_end = link()
    th, final = start(build_loop(cfg, ctrl))
    plant_end.send("setpoint", 0, 0.0, np.array([2.0]))
    plant_end.send("y", 0, 0.0, np.array([0.0]))
    wait_u(plant_end)
    time.sleep(0.15)  # silence: well past the stale timeout
    assert any(s["stale"] and s["mode"] == "fallback" and s["fallback_reason"] == "stale" for s in ctrl.status)
    for k in (1, 2):
        plant_end.send("y", k, float(k), np.array([0.0]))
        wait_u(plant_end)
    th.join(5)
    assert final["stale"] is False and final["stale_periods"] == 1 and final["mode"] == "model"


def run_periodic_plant(plant_end: MemoryEnd, stop: threading.Event, period_s: float, pause: tuple[float, float],
                       log: list, first_y_sent: threading.Event) -> None:
    """An asynchronous plant: sends y every period_s, applies the latest u; silent during ``pause``."""
    plant = Plant(load_plant_spec("siso"))
    y = plant.reset()[0]
    u = np.zeros(1)
    t0 = time.monotonic()
    k = 0
    while not stop.is_set():
        while True:
            try:
                s = plant_end.inbox.get_nowait()
            except queue.Empty:
                break
            u = s.values
            log.append((time.monotonic() - t0, s.seq, u[0]))
        elapsed = time.monotonic() - t0
        if not pause[0] <= elapsed < pause[1]:
            plant_end.send("y", k, elapsed, y)
            k += 1
            first_y_sent.set()
        y = plant.step(u)[0]
        time.sleep(period_s)


def test_periodic_ticks_on_the_clock_falls_back_when_stale_and_recovers_bumplessly(tmp_path: Path,
                                                                                    incremental_model: Path):
    # 1 s process sample at 5 ms wall; stale after 4 samples (20 ms); the plant goes silent for 150 ms.
    steps = 100
    cfg = load_deploy(rm.write_deploy(tmp_path, incremental_model, bounds={"du_max": [2.0]},
                                      fallback={"mode": "hold", "stale_timeout_s": 4.0}, status={"period_s": 10.0},
                                      timing={"mode": "periodic", "ts": 1.0, "time_scale": 0.005}))
    ctrl, plant_end = link()
    plant_end.send("setpoint", 0, 0.0, np.array([6.0]))
    stop, log, first_y_sent = threading.Event(), [], threading.Event()
    plant_th = threading.Thread(target=run_periodic_plant, args=(plant_end, stop, 0.005, (0.15, 0.30), log,
                                                                 first_y_sent), daemon=True)
    plant_th.start()
    # The loop sends nothing before its first measurement; on a loaded machine the plant thread
    # may take more than a tick to load its YAML, and seq 0 would then never go out.
    assert first_y_sent.wait(5)
    loop = build_loop(cfg, ctrl)
    t0 = time.monotonic()
    final = loop.run(max_steps=steps)
    wall = time.monotonic() - t0
    stop.set()
    plant_th.join(5)

    assert final["steps"] == steps and final["timing"] == "periodic"
    seqs = [seq for _, seq, _ in log]
    assert seqs == sorted(seqs) and seqs[0] == 0
    # Clocked, not free-running: 100 ticks of 5 ms take about 0.5 s (missed ticks are skipped, not replayed).
    assert 0.45 <= wall < 3.0
    assert final["steps"] + final["deadline_misses"] >= 0.9 * wall / 0.005
    assert final["jitter_us"]["max"] >= final["jitter_us"]["mean"] >= 0.0
    assert final["last_step_us"] > 0
    assert final["stale_periods"] >= 1 and final["fallback_steps"].get("stale", 0) >= 5
    assert final["mode"] == "model" and final["model_steps"] > 0
    # Every applied move respects the rate limit, through the stale period and the recovery.
    us = [u for _, _, u in log]
    assert np.all(np.abs(np.diff(np.r_[0.0, us])) <= 2.0 + 1e-9)
    assert len(ctrl.status) >= 1 + steps // 10 - 2  # every 10 process seconds, and the final one


def test_a_stalled_wakeup_counts_missed_deadlines_without_a_burst(tmp_path: Path, incremental_model: Path):
    cfg = load_deploy(rm.write_deploy(tmp_path, incremental_model,
                                      timing={"mode": "periodic", "ts": 1.0, "time_scale": 0.005}))
    ctrl, _ = link()
    ctrl.stall_once_s = 0.06  # twelve periods
    loop = build_loop(cfg, ctrl)
    t0 = time.monotonic()
    final = loop.run(max_steps=20)
    assert final["deadline_misses"] >= 10
    assert time.monotonic() - t0 >= 0.06 + 0.005 * 19 * 0.9  # the 20 ticks still came one period apart
    assert final["jitter_us"]["max"] < 20_000                  # lateness after skipping, not the 60 ms stall
    # No plant at all, and the stall outlasts the stale timeout (5 s = 25 ms): stale from the first tick.
    assert final["fallback_steps"] == {"stale": 20} and final["stale_periods"] == 1


class OversleepingEnd(MemoryEnd):
    """A first wait that the OS wakes only after the tick, empty-handed, while a measurement waits."""

    oversleep_s = 0.02  # four periods of 5 ms

    def recv(self, timeout_s: float) -> Sample | None:
        if self.oversleep_s:
            time.sleep(self.oversleep_s)
            self.oversleep_s = 0.0
            return None
        return super().recv(timeout_s)


def test_a_tick_woken_late_still_uses_the_measurement_that_came_before_it(tmp_path: Path,
                                                                          incremental_model: Path):
    cfg = load_deploy(rm.write_deploy(tmp_path, incremental_model,
                                      timing={"mode": "periodic", "ts": 1.0, "time_scale": 0.005}))
    ctrl, plant_end = OversleepingEnd("controller"), MemoryEnd("plant")
    ctrl.peer, plant_end.peer = plant_end, ctrl
    plant_end.send("setpoint", 0, 0.0, np.array([5.0]))
    plant_end.send("y", 0, 0.0, np.array([0.0]))
    final = build_loop(cfg, ctrl).run(max_steps=1)
    u = wait_u(plant_end, timeout=0.5)
    assert u.seq == 0 and u.values[0] != 0.0     # tick 0 answered, on the model
    assert final["model_steps"] == 1 and final["deadline_misses"] >= 2


class SlowOpenEnd(MemoryEnd):
    """A transport whose open takes a while, as a Zenoh session's or a CAN driver's does."""

    def open(self) -> None:
        time.sleep(0.2)
        super().open()


def test_deadlines_count_from_when_the_transport_is_up(tmp_path: Path, incremental_model: Path):
    cfg = load_deploy(rm.write_deploy(tmp_path, incremental_model,
                                      timing={"mode": "periodic", "ts": 1.0, "time_scale": 0.005}))
    ctrl = SlowOpenEnd("controller")
    final = build_loop(cfg, ctrl).run(max_steps=10)
    assert ctrl.opened == 1 and final["steps"] == 10
    # Counted from before the open, its 200 ms would be 40 missed 5 ms ticks at the first tick.
    assert final["deadline_misses"] < 20, final["deadline_misses"]


def test_stop_event_ends_run_promptly(tmp_path: Path, incremental_model: Path):
    cfg = load_deploy(rm.write_deploy(tmp_path, incremental_model, timing={"mode": "periodic", "ts": 1.0}))
    ctrl, _ = link()
    stop = threading.Event()
    loop = build_loop(cfg, ctrl)
    th, final = start(loop, stop=stop)
    time.sleep(0.1)
    t0 = time.monotonic()
    stop.set()
    th.join(2)
    assert not th.is_alive() and time.monotonic() - t0 < 0.5
    assert ctrl.closed == 1 and final["steps"] == 0  # a 1 s period: stopped before the first tick
    assert final["mode"] == "model" and len(ctrl.status) == 1
