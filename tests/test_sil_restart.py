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


def test_a_killed_runtime_is_replaced_and_takes_over_bumplessly_from_the_readback():
    rep = neuroctl_json("sil", "--plant", "siso", "--model", SISO, "--transport", "zenoh", "--setpoint", "5",
                        "--steps", "160", "--du-max", "5", "--kill-runtime", "80")
    run, side = rep["runs"][0], rep["transport"]["runs"][0]["controller_side"]
    assert side["killed_at_step"] == 80 and side["steps"] == 80  # the second process answered steps 80..159
    assert rep["transport"]["runs"][0]["plant_side"]["steps"] == 160
    assert any("bumpless start" in line for line in side["restart_log"]), side["restart_log"]
    # The plant held u ~ 40 at the kill; a restart from initial_u (0) would have moved it by ~35.
    assert run["max_du"][0] <= 5.0 + 1e-9 and run["bound_violations"] == 0
    assert run["oe"][0] <= 0.01  # the last 100 samples, the restart at 80 among them
