"""Real time: the periodic loop at 1 kHz (time_scale 0.001) against the plant bridge.

The plant is ``neuroctl sim --realtime`` in a child process (Zenoh, loopback); the runtime's
``ControlLoop`` runs here, periodic, on the siso DDPG model, for ``steps`` ticks of 1 ms.  The
figures are the loop's own status record: deadline misses and the wake-up jitter's percentiles.

Measured twice where the OS permits: as a normal process (the default deploy file), then with
``timing.sched_fifo_priority`` set (SCHED_FIFO, what docs/performance.md asks of an edge device);
the second run is reported under ``sched_fifo`` (or why it was refused).
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


FIFO_PRIORITY = 50


def run(quick: bool, steps: int | None = None) -> dict:
    out = measure(quick, steps)
    fifo = measure(quick, steps, {"sched_fifo_priority": FIFO_PRIORITY})
    applied = fifo.pop("realtime").get("sched_fifo_priority")
    out["sched_fifo"] = fifo if applied == FIFO_PRIORITY else {"refused": applied}
    return out


def measure(quick: bool, steps: int | None = None, timing: dict | None = None) -> dict:
    """One run of the loop; ``timing`` adds deploy-file timing keys (e.g. sched_fifo_priority)."""
    from neuroctl.runtime.deploy import parse_deploy
    from neuroctl.runtime.loop import build_loop
    from neuroctl.runtime.plant_spec import resolve_plant_path
    from neuroctl.sim_bridge.sil import _free_port

    steps = steps or (2000 if quick else 10000)
    endpoint, prefix = f"tcp/127.0.0.1:{_free_port()}", f"neuroctl/bench-rt/{os.getpid()}"
    deploy = {
        "model": str(ROOT / "exported_models" / "siso_ddpg.onnx"), "plant": str(resolve_plant_path("siso")),
        "transport": {"kind": "zenoh", "prefix": prefix, "connect": [endpoint]},
        "setpoint": {"initial": [5.0]}, "timing": {"mode": "periodic", "ts": 1.0, "time_scale": 0.001},
        "fallback": {"stale_timeout_s": 50.0}, "initial_u": [0.0], "status": {"period_s": 0},
    }
    deploy["timing"].update(timing or {})
    cfg = parse_deploy(deploy, "<bench realtime deploy>")
    sim = subprocess.Popen([sys.executable, "-m", "neuroctl", "sim", "--plant", "siso", "--transport", "zenoh",
                            "--listen", endpoint, "--prefix", prefix, "--realtime", "--time-scale", "0.001"],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        time.sleep(1.0)  # the plant is up and publishing before the first tick
        load = list(os.getloadavg())
        status = build_loop(cfg).run(max_steps=steps)
    finally:
        _stop(sim)
    j = status["jitter_us"]
    return {"steps": status["steps"], "misses": status["deadline_misses"], "p50_jitter_us": j["p50"],
            "p99_jitter_us": j["p99"], "max_jitter_us": j["max"], "mean_jitter_us": j["mean"],
            "max_step_us": status["max_step_us"], "model_steps": status["model_steps"],
            "load_average_at_start": [round(v, 2) for v in load], "realtime": status["realtime"]}


def _stop(proc: subprocess.Popen) -> None:
    """SIGTERM (the bridge ends its run and prints its record), SIGKILL if it takes too long."""
    proc.terminate()
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
