"""neuroctl bench: the command runs in --quick mode and prints every key (no timed assertions)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

pytest.importorskip("torch")
pytest.importorskip("osqp")


def test_quick_json_has_every_key_and_a_plot(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "neuroctl", "bench", "--quick", "--json", "--plot", str(tmp_path)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    res = json.loads(proc.stdout)
    assert isinstance(res["step_vs_ort"], float) and res["step_vs_ort"] > 0
    assert set(res["nn_vs_mpc"]) == {"1x1", "2x2", "4x4", "8x8"}
    assert all(v > 0 for v in res["nn_vs_mpc"].values())
    assert set(res["sil_vs_raw"]) == {"zenoh", "can"} and all(v > 0 for v in res["sil_vs_raw"].values())
    rt = res["realtime_1khz"]
    assert isinstance(rt["misses"], int) and rt["p99_jitter_us"] >= rt["p50_jitter_us"] >= 0
    assert res["datagen_vs_osqp"] > 0
    assert res["raw"]["realtime"]["steps"] == 2000
    assert "paper_machine_lstmsnn" in res["training"] and res["training"]["siso_ddpg"] > 0
    assert set(res["load_average"]) == {"step", "nn_mpc", "sil", "realtime", "datagen", "training"}
    assert (tmp_path / "bench_scaling.png").stat().st_size > 10_000
    assert "[6/6] training" in proc.stderr


def test_table_output_names_every_goal():
    proc = subprocess.run([sys.executable, "-m", "neuroctl", "bench", "--quick", "--only", "training"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "training siso_ddpg" in proc.stdout and "env steps to the goal" in proc.stdout
