"""neuroctl sil --du-max / --kill-runtime: a tightened rate limit and a kill -9 of the runtime mid-run."""

from __future__ import annotations

from pathlib import Path

from test_sil import neuroctl_json

SISO = str(Path(__file__).parents[1] / "exported_models" / "siso_ddpg.onnx")


def test_du_max_tightens_the_runtimes_rate_limit_for_the_run():
    rep = neuroctl_json("sil", "--plant", "siso", "--model", SISO, "--transport", "can", "--setpoint", "5",
                        "--steps", "40", "--du-max", "3")
    run = rep["runs"][0]
    # From rest the policy asks for far more than 3 per sample: the moves are at the limit, never past it.
    assert 2.9 <= run["max_du"][0] <= 3.0 + 1e-9, run
    assert run["bound_violations"] == 0


def test_kill_runtime_restarts_the_controller_and_the_run_completes():
    rep = neuroctl_json("sil", "--plant", "siso", "--model", SISO, "--transport", "zenoh", "--setpoint", "5",
                        "--steps", "80", "--du-max", "5", "--kill-runtime", "40")
    run, side = rep["runs"][0], rep["transport"]["runs"][0]["controller_side"]
    assert side["killed_at_step"] == 40 and side["steps"] == 40  # the second process answered steps 40..79
    assert rep["transport"]["runs"][0]["plant_side"]["steps"] == 80
    assert run["u_max"][0] <= 100.0 and run["max_du"][0] > 0
