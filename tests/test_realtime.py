"""Real-time settings of the periodic loop: deploy keys, what the status reports, jitter percentiles."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import runtime_models as rm
from neuroctl.runtime.deploy import load_deploy
from neuroctl.runtime.loop import build_loop
from neuroctl.runtime.yamlconf import ConfigError
from test_loop import link


@pytest.fixture
def model(tmp_path: Path) -> Path:
    return rm.copy_model(rm.incremental(0.5), tmp_path / "models")


@pytest.mark.parametrize("timing, key", [
    ({"sched_fifo_priority": 0}, "timing.sched_fifo_priority"),
    ({"sched_fifo_priority": 100}, "timing.sched_fifo_priority"),
    ({"cpu_affinity": []}, "timing.cpu_affinity"),
    ({"cpu_affinity": ["1"]}, "timing.cpu_affinity"),
    ({"lock_memory": "yes"}, "timing.lock_memory"),
])
def test_bad_realtime_keys_are_one_line_errors(tmp_path, model, timing, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        load_deploy(rm.write_deploy(tmp_path, model, timing={"mode": "periodic", "ts": 1.0, **timing}))


@pytest.mark.skipif(not hasattr(os, "sched_getaffinity"), reason="Linux CPU affinity")
def test_status_reports_what_was_applied_and_jitter_percentiles(tmp_path, model):
    cpu = min(os.sched_getaffinity(0))
    before = os.sched_getaffinity(0)
    cfg = load_deploy(rm.write_deploy(tmp_path, model, setpoint={"initial": [1.0]},
                                      timing={"mode": "periodic", "ts": 1.0, "time_scale": 0.002,
                                              "cpu_affinity": [cpu]}))
    ctrl, plant = link()
    loop = build_loop(cfg, ctrl)
    try:
        final = loop.run(max_steps=50)
    finally:
        os.sched_setaffinity(0, before)  # the test process must not stay pinned
    rt = final["realtime"]
    assert rt["cpu_affinity"] == [cpu] and rt["gc_frozen"] is True
    if os.uname().sysname == "Linux":
        assert rt["timer_slack_ns"] == 1
    j = final["jitter_us"]
    assert 0.0 <= j["p50"] <= j["p99"] <= max(j["max"], j["p99"])
    assert final["steps"] == 50


def test_jitter_percentiles_follow_the_histogram(tmp_path, model):
    cfg = load_deploy(rm.write_deploy(tmp_path, model, timing={"mode": "periodic", "ts": 1.0}))
    loop = build_loop(cfg, link()[0])
    for us in np.r_[np.full(98, 10.0), 500.0, 20_000.0]:  # 98 % at 10 us, one 500 us, one past the bins
        loop._record_jitter(us / 1e6)
    assert loop._jitter_percentile(50) == 11.0        # the 1 us bin's upper edge
    assert loop._jitter_percentile(99) == 501.0
    assert loop._jitter_percentile(100) == 20_000.0   # beyond the bins: the maximum seen
