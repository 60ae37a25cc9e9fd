"""The runtime as a service: sd_notify READY/WATCHDOG from the loop thread, logs of state changes,
and a bumpless (re)start from the plant's readback of its applied input."""

from __future__ import annotations

import io
import json
import logging
import socket
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import runtime_models as rm
from neuroctl.runtime.deploy import load_deploy
from neuroctl.runtime.log import RateLimit, setup_logging
from neuroctl.runtime.loop import build_loop
from neuroctl.runtime.notify import Notifier
from neuroctl.runtime.transport.base import Sample
from test_loop import link, start, wait_u

ROOT = Path(__file__).parents[1]
SHIPPED = ROOT / "exported_models" / "siso_ddpg.onnx"


@dataclass
class YWithReadback(Sample):
    u_applied: np.ndarray | None = None


class NotifyListener:
    """The service manager's end: a Unix datagram socket, every datagram kept with its arrival time."""

    def __init__(self, path: Path) -> None:
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(str(path))
        self.sock.settimeout(0.05)
        self.messages: list[tuple[float, str]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        while not self._stop.is_set():
            try:
                self.messages.append((time.monotonic(), self.sock.recv(4096).decode()))
            except TimeoutError:
                continue

    def close(self) -> None:
        time.sleep(0.2)  # let the reader take what is still queued
        self._stop.set()
        self._thread.join(2)
        self.sock.close()

    def times(self, line: str) -> list[float]:
        return [t for t, m in self.messages if line in m.splitlines()]


def test_the_loop_speaks_the_notify_protocol_and_a_stalled_loop_stops_its_watchdog(tmp_path):
    listener = NotifyListener(tmp_path / "notify.sock")
    notifier = Notifier({"NOTIFY_SOCKET": str(tmp_path / "notify.sock"), "WATCHDOG_USEC": "200000"})
    cfg = load_deploy(rm.write_deploy(tmp_path, SHIPPED, setpoint={"initial": [5.0]},
                                      timing={"mode": "lockstep", "ts": 1.0}))
    ctrl, plant_end = link()
    loop = build_loop(cfg, ctrl, notifier=notifier)
    try:
        th, _ = start(loop)
        time.sleep(0.6)
        ctrl.stall_once_s = 1.0          # the loop thread hangs in recv for a second
        plant_end.send("y", 0, 0.0, np.array([0.0]))
        wait_u(plant_end, timeout=5.0)
        time.sleep(0.4)
        loop.stop()
        th.join(5)
    finally:
        listener.close()
    ready, pings, stopping = listener.times("READY=1"), listener.times("WATCHDOG=1"), listener.times("STOPPING=1")
    assert len(ready) == 1 and len(stopping) == 1 and ready[0] < stopping[0]
    assert len(pings) >= 5 and ready[0] <= pings[0]
    gaps = np.diff(pings)
    assert gaps.max() >= 0.9          # no WATCHDOG=1 while the loop thread was stuck ...
    assert np.median(gaps) <= 0.2     # ... and every ~0.1 s (half of WATCHDOG_USEC) otherwise


def test_without_notify_socket_the_notifier_is_silent():
    n = Notifier({})
    assert not n.enabled and n.send(READY=1) is False


def first_u(tmp_path, readback, caplog) -> float:
    cfg = load_deploy(rm.write_deploy(tmp_path, SHIPPED, setpoint={"initial": [5.0]}, bounds={"du_max": [5.0]},
                                      timing={"mode": "lockstep", "ts": 1.0, "max_steps": 1}))
    ctrl, plant_end = link()
    loop = build_loop(cfg, ctrl)
    with caplog.at_level(logging.INFO, logger="neuroctl"):
        th, _ = start(loop)
        # The plant at rest at y = 5 with u = 40 applied (a controller was killed there).
        ctrl.inbox.put(YWithReadback("y", 0, 0.0, np.array([5.0]), readback))
        u = wait_u(plant_end).values[0]
        th.join(5)
    return u


def test_a_restart_with_a_readback_moves_from_what_the_actuator_holds(tmp_path, caplog):
    u = first_u(tmp_path, np.array([40.0]), caplog)
    assert 35.0 <= u <= 45.0, u
    assert "bumpless start: u[k-1] = [40.0]" in caplog.text


def test_without_a_readback_it_says_so_and_starts_from_initial_u(tmp_path, caplog):
    u = first_u(tmp_path, None, caplog)
    assert 0.0 <= u <= 5.0, u
    assert "no applied input" in caplog.text and "initial_u [0.0]" in caplog.text


def test_fallback_and_setpoint_changes_are_logged_once_each_as_json(tmp_path):
    cfg = load_deploy(rm.write_deploy(tmp_path, SHIPPED, timing={"mode": "lockstep", "ts": 1.0}))
    out = io.StringIO()
    setup_logging("info", "json", stream=out)
    ctrl, plant_end = link()
    loop = build_loop(cfg, ctrl)
    try:
        th, _ = start(loop)
        for k in range(3):                       # no set point yet: fallback (no_setpoint), logged once
            plant_end.send("y", k, float(k), np.array([0.0]))
            wait_u(plant_end)
        plant_end.send("setpoint", 0, 0.0, np.array([50.0]))   # outside [0, 10]: rejected
        plant_end.send("setpoint", 1, 0.0, np.array([5.0]))
        for k in range(3, 6):                    # back on the model
            plant_end.send("y", k, float(k), np.array([0.0]))
            wait_u(plant_end)
        loop.stop()
        th.join(5)
    finally:
        setup_logging("warning", "text")
    records = [json.loads(line) for line in out.getvalue().splitlines()]
    events = [r.get("event") for r in records]
    assert events.count("fallback") == 1 and events.count("model") == 1
    assert events.index("fallback") < events.index("setpoint_rejected") < events.index("model")
    rejected = records[events.index("setpoint_rejected")]
    assert rejected["level"] == "warning" and rejected["reason"] == "setpoint_range" and rejected["setpoint"] == [50.0]
    assert records[events.index("fallback")]["reason"] == "no_setpoint"


def test_the_rate_limit_holds_back_a_flood_and_says_how_much():
    now = [0.0]
    limit = RateLimit(burst=3, period_s=10.0, clock=lambda: now[0])
    rec = lambda: logging.LogRecord("neuroctl", logging.WARNING, "", 0, "link flapped", None, None)  # noqa: E731
    passed = [limit.filter(r) for r in (rec() for _ in range(100))]
    assert sum(passed) == 3
    now[0] = 11.0
    r = rec()
    assert limit.filter(r) and "97 similar messages suppressed" in r.getMessage()


@pytest.fixture(autouse=True)
def _quiet_logging():
    yield
    logging.getLogger("neuroctl").handlers.clear()
