"""Exit statuses a service manager can act on: 2 bad configuration, 75 peer not there yet, 0 clean stop.

The router-down case is the boot race of a real device: the runtime starts in client mode before
its Zenoh router; it must wait (bounded by transport.connect_timeout_s) and run once the router is
up, not exit with the status of a configuration error.
"""

from __future__ import annotations

import subprocess
import sys
import time
import uuid
from pathlib import Path

import runtime_models as rm
from neuroctl.runtime.exit_codes import EXIT_CONFIG, EXIT_UNAVAILABLE
from neuroctl.runtime.plant_spec import load_plant_spec
from neuroctl.runtime.transport.zenoh_transport import ZenohTransport
from neuroctl.sim_bridge.bridge import PlantBridge
from neuroctl.sim_bridge.plant import Plant
from transport_helpers import free_endpoint

ROOT = Path(__file__).parents[1]
SHIPPED = ROOT / "exported_models" / "siso_ddpg.onnx"


def client_deploy(tmp_path: Path, endpoint: str, timeout_s: float, **extra) -> tuple[Path, str]:
    prefix = f"neuroctl-test/{uuid.uuid4().hex[:8]}"
    transport = {"kind": "zenoh", "prefix": prefix, "mode": "client", "connect": [endpoint],
                 "connect_timeout_s": timeout_s}
    path = rm.write_deploy(tmp_path, SHIPPED, transport=transport, setpoint={"initial": [5.0]},
                           timing={"mode": "lockstep", "ts": 1.0, "max_steps": 5}, **extra)
    return path, prefix


def start_runtime(config: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "neuroctl", "run", "--config", str(config)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_run_with_its_router_down_waits_then_runs_once_it_is_up(tmp_path):
    endpoint = free_endpoint()
    config, prefix = client_deploy(tmp_path, endpoint, timeout_s=120)
    err_file = tmp_path / "runtime.err"
    with open(err_file, "w") as err_out:
        proc = subprocess.Popen([sys.executable, "-m", "neuroctl", "run", "--config", str(config)],
                                stdout=subprocess.PIPE, stderr=err_out, text=True)
    try:
        # The runtime starts, finds no router and says it waits; a few seconds later the router comes.
        deadline = time.monotonic() + 90
        while "waiting for a Zenoh router" not in err_file.read_text():
            assert proc.poll() is None and time.monotonic() < deadline, err_file.read_text()
            time.sleep(0.1)
        time.sleep(3.0)
        assert proc.poll() is None, proc.communicate()
        spec = load_plant_spec("siso")
        plant_side = ZenohTransport("plant", prefix, 1, 1, listen=[endpoint])  # the "router" comes up
        plant_side.open()
        try:
            run = PlantBridge(Plant(spec), plant_side, should_stop=lambda: proc.poll() is not None).run_lockstep(5)
        finally:
            plant_side.close()
        out, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err_file.read_text()
    assert run.steps == 5 and '"steps": 5' in out


def test_a_router_that_never_comes_is_exit_75_after_connect_timeout(tmp_path):
    config, _ = client_deploy(tmp_path, free_endpoint(), timeout_s=1.5)
    start = time.monotonic()
    proc = start_runtime(config)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == EXIT_UNAVAILABLE, err
    assert time.monotonic() - start >= 1.0  # it retried (the last sleep that would pass the bound is skipped)
    last = err.strip().splitlines()[-1]
    assert "not ready" in last and "connect_timeout_s" in last and "Traceback" not in err


def test_a_bad_deploy_file_exits_2_at_once_even_with_the_router_down(tmp_path):
    config, _ = client_deploy(tmp_path, free_endpoint(), timeout_s=120, initial_u=[500.0])
    start = time.monotonic()
    proc = start_runtime(config)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == EXIT_CONFIG and "initial_u" in err
    assert time.monotonic() - start < 30  # no waiting for a router for a file that can never run
