"""The loop over the real CAN FD transport on a python-can virtual bus: lockstep, bit for bit."""

from __future__ import annotations

import threading
import uuid
from pathlib import Path

import numpy as np
import runtime_models as rm
from neuroctl.runtime.controller import ControllerCore
from neuroctl.runtime.deploy import load_deploy
from neuroctl.runtime.loop import build_loop
from neuroctl.runtime.plant_spec import load_plant_spec
from neuroctl.runtime.transport.can_transport import CanTransport
from neuroctl.sim_bridge.closed_loop import run_closed_loop, setpoint_schedule
from neuroctl.sim_bridge.plant import Plant


def test_lockstep_over_can_reproduces_the_offline_closed_loop(tmp_path: Path):
    steps = 30
    model = rm.copy_model(rm.incremental(0.5), tmp_path / "models")
    channel = f"neuroctl-test-{uuid.uuid4().hex[:8]}"
    cfg = load_deploy(rm.write_deploy(
        tmp_path, model, transport={"kind": "can", "interface": "virtual", "channel": channel, "node_id": 3},
        bounds={"du_max": [4.0]}, setpoint={"initial": [5.0]}, status={"period_s": 5.0},
        timing={"mode": "lockstep", "ts": 1.0, "max_steps": steps}))
    loop = build_loop(cfg)
    final: dict = {}
    th = threading.Thread(target=lambda: final.update(loop.run()), daemon=True)
    th.start()
    plant_tx = CanTransport("plant", 1, 1, interface="virtual", channel=channel, node_id=3)
    plant_tx.open()
    try:
        plant = Plant(load_plant_spec("siso"))
        y, us = plant.reset()[0], []
        for k in range(steps):
            for _attempt in range(20):  # until the loop's bus is open; after that the first answer comes
                plant_tx.send("y", k, float(k), y)
                s = plant_tx.recv(0.5)
                if s is not None:
                    break
            assert s is not None and (s.kind, s.seq, s.t) == ("u", k, float(k))
            us.append(float(s.values[0]))
            y = plant.step(s.values)[0]
        th.join(10)
    finally:
        plant_tx.close()
    assert not th.is_alive()
    offline = ControllerCore.from_manifest(model, limits=cfg.limits)
    traj = run_closed_loop(Plant(load_plant_spec("siso")), offline, setpoint_schedule(5.0, steps, 1))
    assert np.array_equal(us, traj.u[:, 0])
    assert final["steps"] == steps and final["model_steps"] == steps
