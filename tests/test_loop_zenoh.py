"""The loop over the real Zenoh transport on loopback (no multicast scouting), in-process and as
'neuroctl run' in a subprocess stopped by SIGTERM."""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path

import numpy as np
import pytest
import runtime_models as rm
from neuroctl.runtime.controller import ControllerCore
from neuroctl.runtime.deploy import load_deploy
from neuroctl.runtime.loop import build_loop
from neuroctl.runtime.plant_spec import load_plant_spec
from neuroctl.runtime.transport.zenoh_transport import ZenohTransport
from neuroctl.sim_bridge.closed_loop import run_closed_loop, setpoint_schedule
from neuroctl.sim_bridge.plant import Plant

ROOT = Path(__file__).resolve().parents[1]


def free_endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def zenoh_section(endpoint: str) -> tuple[dict, str]:
    prefix = f"neuroctl-test/{uuid.uuid4().hex[:8]}"
    return {"kind": "zenoh", "prefix": prefix, "mode": "peer", "listen": [endpoint],
            "multicast_scouting": False}, prefix


def exchange(plant_tx: ZenohTransport, k: int, y: np.ndarray, timeout: float = 10.0):
    """Send y[k] and wait for the u that answers it (re-sending y if a sample went missing)."""
    for _ in range(3):
        plant_tx.send("y", k, float(k), y)
        s = plant_tx.recv(timeout / 3)
        if s is not None:
            return s
    raise AssertionError(f"no answer to y[{k}]")


@pytest.fixture
def model(tmp_path: Path) -> Path:
    return rm.copy_model(rm.incremental(0.5), tmp_path / "models")


def test_lockstep_over_zenoh_reproduces_the_offline_closed_loop(tmp_path: Path, model: Path):
    steps = 40
    endpoint = free_endpoint()
    section, prefix = zenoh_section(endpoint)
    cfg = load_deploy(rm.write_deploy(tmp_path, model, transport=section, bounds={"du_max": [4.0]},
                                      setpoint={"initial": [5.0]},
                                      timing={"mode": "lockstep", "ts": 1.0, "max_steps": steps}))
    loop = build_loop(cfg)
    final: dict = {}
    th = threading.Thread(target=lambda: final.update(loop.run()), daemon=True)
    th.start()
    plant_tx = ZenohTransport("plant", prefix, 1, 1, connect=[endpoint])
    plant_tx.open()
    try:
        assert plant_tx.wait_for_subscribers("y", 20.0), "the controller never subscribed"
        plant = Plant(load_plant_spec("siso"))
        y = plant.reset()[0]
        us = []
        for k in range(steps):
            s = exchange(plant_tx, k, y)
            assert (s.kind, s.seq, s.t) == ("u", k, float(k))
            us.append(float(s.values[0]))
            y = plant.step(s.values)[0]
        th.join(10)
    finally:
        plant_tx.close()
    assert not th.is_alive()
    offline = ControllerCore.from_manifest(model, limits=cfg.limits)
    traj = run_closed_loop(Plant(load_plant_spec("siso")), offline, setpoint_schedule(5.0, steps, 1))
    assert us == traj.u[:, 0].tolist()  # float64 on the wire: not one bit lost
    assert final["steps"] == steps and final["model_steps"] == steps
    assert final["rejected"]["transport"] == {} and final["link"]["lost"] == 0


def test_neuroctl_run_over_zenoh_takes_setpoints_publishes_status_and_stops_on_sigterm(tmp_path: Path, model: Path):
    endpoint = free_endpoint()
    section, prefix = zenoh_section(endpoint)
    deploy = rm.write_deploy(tmp_path, model, transport=section, status={"period_s": 1.0},
                             setpoint={"min": [0.0], "max": [8.0]}, fallback={"stale_timeout_s": 2000.0},
                             timing={"mode": "lockstep", "ts": 1.0, "time_scale": 0.01})
    check = subprocess.run([sys.executable, "-m", "neuroctl", "run", "--config", str(deploy), "--check"],
                           capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert check.returncode == 0, check.stderr
    assert "ok:" in check.stdout and "ZenohTransport (not opened)" in check.stdout

    proc = subprocess.Popen([sys.executable, "-m", "neuroctl", "run", "--config", str(deploy), "--print-status"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    plant_tx = ZenohTransport("plant", prefix, 1, 1, connect=[endpoint])
    operator = ZenohTransport("operator", prefix, 1, 1, connect=[endpoint])
    try:
        plant_tx.open()
        operator.open()
        assert plant_tx.wait_for_subscribers("y", 30.0), "neuroctl run never subscribed"
        assert operator.wait_for_subscribers("setpoint", 10.0)
        operator.send("setpoint", 0, 0.0, np.array([9.0]))  # outside [0, 8]: rejected
        seen, status = [], None
        for seq in range(1, 11):  # re-sent each second until the status shows it in force
            operator.send("setpoint", seq, 0.0, np.array([4.0]))
            until = time.monotonic() + 1.0
            while time.monotonic() < until:
                record = operator.recv_status(0.2)
                if record is not None and record["setpoint"] == [4.0]:
                    status = record
                    break
                if record is not None:
                    seen.append(record)
            if status is not None:
                break
        if status is None:  # say enough to tell a lost link from a stuck loop
            plant_tx.send("y", 0, 0.0, np.array([1.0]))
            answered = plant_tx.recv(2.0) is not None
            proc.send_signal(signal.SIGTERM)
            _, err = proc.communicate(timeout=20)
            last = seen[-1] if seen else {}
            raise AssertionError(f"set point never in force: {len(seen)} status records, last received="
                                 f"{last.get('received')} rejected={last.get('rejected')}; y answered: {answered}; "
                                 f"runtime stderr: {err[-1500:]}")
        assert status["format"] == "neuroctl.status/1" and status["rejected"]["loop"] == {"setpoint_range": 1}
        y = np.array([1.0])
        answers = [exchange(plant_tx, k, y) for k in range(5)]
        assert [a.seq for a in answers] == list(range(5))
        # du = 0.5 * (4 - 1) = 1.5 per sample from initial_u 0, well inside the manifest's bounds
        assert [a.values[0] for a in answers] == pytest.approx([1.5, 3.0, 4.5, 6.0, 7.5])
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=20)
    finally:
        plant_tx.close()
        operator.close()
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    assert "SIGTERM, stopping" in err
    final = json.loads(out.strip().splitlines()[-1])
    assert final["steps"] == 5 and final["mode"] == "model" and final["setpoint"] == [4.0]
    assert final["rejected"]["loop"] == {"setpoint_range": 1}


def test_periodic_over_zenoh_ticks_and_answers_an_asynchronous_plant(tmp_path: Path, model: Path):
    endpoint = free_endpoint()
    section, prefix = zenoh_section(endpoint)
    steps = 60
    cfg = load_deploy(rm.write_deploy(tmp_path, model, transport=section, bounds={"du_max": [1.0]},
                                      setpoint={"initial": [5.0]}, fallback={"stale_timeout_s": 5.0},
                                      timing={"mode": "periodic", "ts": 1.0, "time_scale": 0.01}))
    loop = build_loop(cfg)
    plant_tx = ZenohTransport("plant", prefix, 1, 1, connect=[endpoint])
    stop, received = threading.Event(), []

    def plant_thread() -> None:
        plant = Plant(load_plant_spec("siso"))
        y, u, k = plant.reset()[0], np.zeros(1), 0
        while not stop.is_set():
            s = plant_tx.recv(0.01)  # the plant's own 10 ms clock, not synchronised with the loop's
            if s is not None:
                received.append((s.seq, float(s.values[0])))
                u = s.values
            plant_tx.send("y", k, float(k), y)
            y, k = plant.step(u)[0], k + 1

    plant_tx.open()
    try:
        th = threading.Thread(target=plant_thread, daemon=True)
        th.start()
        final = loop.run(max_steps=steps)
        stop.set()
        th.join(5)
    finally:
        plant_tx.close()
    assert final["steps"] == steps and final["timing"] == "periodic"
    # Ticks before the link is up (run() opens the session) hold initial_u, "no_measurement" and then
    # "stale"; once the model has taken over it never falls back again (one fallback entry in all).
    assert final["fallback_entries"] <= 1 and final["model_steps"] >= steps // 3
    assert final["model_steps"] + sum(final["fallback_steps"].values()) == steps
    seqs = [s for s, _ in received]
    assert seqs == sorted(seqs) and len(seqs) >= final["model_steps"] - 2
    us = [u for _, u in received]
    assert np.all(np.abs(np.diff(np.r_[0.0, us])) <= 1.0 + 1e-12)  # rate limit over the wire
    assert final["rejected"]["transport"] == {}


# 'neuroctl run' whose transport close never returns, as a native library's might; 1 s of grace.
HANGING_STOP = """
import sys, time
from neuroctl import stopping
from neuroctl.cli import main
from neuroctl.runtime.transport.zenoh_transport import ZenohTransport

stopping.STOP_GRACE_S = 1.0
ZenohTransport.close = lambda self: time.sleep(3600)
sys.exit(main(sys.argv[1:]))
"""


def run_without_plant(tmp_path: Path, model: Path) -> list[str]:
    """The arguments of a 'neuroctl run' over Zenoh that no plant talks to."""
    section, _ = zenoh_section(free_endpoint())
    return ["run", "--config", str(rm.write_deploy(tmp_path, model, transport=section,
                                                   timing={"mode": "lockstep", "ts": 1.0}))]


def sigterm_a_running_script(script: str, argv: list[str], settle_s: float = 0.0, ready: str = "running"):
    """Run ``script`` with ``argv`` until it says ``ready`` on stderr, SIGTERM it, and return
    (exit status, seconds it took after the signal, stdout, stderr)."""
    proc = subprocess.Popen([sys.executable, "-c", script, *argv], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=ROOT)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stderr), daemon=True)
    reader.start()
    try:
        deadline = time.monotonic() + 60
        while not any(ready in line for line in lines):  # the signal handling is in place
            assert proc.poll() is None and time.monotonic() < deadline, "".join(lines)
            time.sleep(0.05)
        time.sleep(settle_s)
        proc.send_signal(signal.SIGTERM)
        t0 = time.monotonic()
        code = proc.wait(timeout=30)
        took = time.monotonic() - t0
        out = proc.stdout.read()
    finally:
        if proc.poll() is None:
            proc.kill()
    reader.join(5)
    return code, took, out, "".join(lines)


def test_a_stop_that_hangs_still_ends_the_process_and_says_where(tmp_path: Path, model: Path):
    code, took, _, err = sigterm_a_running_script(HANGING_STOP, run_without_plant(tmp_path, model))
    assert code == 1 and 1.0 <= took < 20.0, err
    assert "SIGTERM, stopping" in err and "Timeout (0:00:01)!" in err and "most recent call first" in err, err
    dump = err.split("Timeout (0:00:01)!")[1]
    assert "in <lambda>" in dump and "loop.py" in dump, err  # the stack names the hung close and its caller


# 'neuroctl run' on a loaded machine: writing the stop message takes longer than a receive wait.
SLOW_STDERR = """
import sys, time
from neuroctl.cli import main


class Slow:
    def __init__(self, f):
        self.f = f

    def write(self, s):
        time.sleep(0.2)
        return self.f.write(s)

    def __getattr__(self, name):
        return getattr(self.f, name)


sys.stderr = Slow(sys.stderr)
sys.exit(main(sys.argv[1:]))
"""


def test_sigterm_stops_a_runtime_whose_plant_is_silent_even_when_the_stop_is_slow(tmp_path: Path, model: Path):
    """CPython 3.11's SimpleQueue.get(timeout) never returns when a signal handler interrupts it
    and outlasts the timeout; the loop waits in one with no plant talking, so the handler must not
    run inside it (neuroctl.stopping.stop_on_signals).  Before, this runtime printed 'stopping' and ran on."""
    code, _, out, err = sigterm_a_running_script(SLOW_STDERR, run_without_plant(tmp_path, model), settle_s=0.5)
    assert code == 0 and "SIGTERM, stopping" in err and "Timeout" not in err, err
    assert json.loads(out.strip().splitlines()[-1])["steps"] == 0


def test_sigterm_stops_a_realtime_sim_whose_controller_is_silent_and_writes_its_record(tmp_path: Path):
    """The plant side waits in the same SimpleQueue.get as the runtime: 'neuroctl sim --realtime'
    takes its stop the same way (neuroctl.stopping), and still writes the record of its run."""
    record = tmp_path / "run.npz"
    argv = ["sim", "--plant", "siso", "--transport", "zenoh", "--listen", free_endpoint(),
            "--prefix", f"neuroctl-test/sim{uuid.uuid4().hex[:8]}", "--realtime", "--time-scale", "0.02",
            "--record", str(record)]
    code, _, out, err = sigterm_a_running_script(SLOW_STDERR, argv, settle_s=0.5, ready="running in real time")
    assert code == 0 and "neuroctl sim: SIGTERM, stopping" in err and "Timeout" not in err, err
    summary = json.loads(out.strip().splitlines()[-1])
    with np.load(record) as f:
        assert summary["steps"] == len(f["y"]) > 0
