"""neuroctl eval as a user runs it: JSON report, set-point checks, the MPC and an ONNX model."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest

from neuroctl.cli import main

KEYS = {"setpoint", "mse", "oe", "u_min", "u_max", "bound_violations", "max_du"}


def neuroctl(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "neuroctl", *args], capture_output=True, text=True, timeout=120)


def eval_json(capsys, *args: str) -> dict:
    assert main(["eval", *args, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_subprocess_json_report_of_the_mpc():
    out = neuroctl("eval", "--plant", "paper_machine", "--model", "mpc", "--setpoint", "2", "5", "10",
                   "--steps", "1000", "--json")
    assert out.returncode == 0, out.stderr
    rep = json.loads(out.stdout)
    assert set(rep) == {"plant", "model", "steps", "runs"}
    assert rep["plant"] == "paper_machine" and rep["model"] == "mpc" and rep["steps"] == 1000
    assert [r["setpoint"] for r in rep["runs"]] == [[2.0], [5.0], [10.0]]
    for r in rep["runs"]:
        assert set(r) == KEYS
        assert r["oe"][0] <= 0.01 and r["bound_violations"] == 0


@pytest.mark.parametrize("gain", ["0.8", "1.2"])
def test_mpc_is_offset_free_under_gain_error(capsys, gain):
    rep = eval_json(capsys, "--plant", "paper_machine", "--model", "mpc", "--setpoint", "2", "5", "10",
                    "--gain-scale", gain)
    assert all(r["oe"][0] <= 0.01 and r["bound_violations"] == 0 for r in rep["runs"])


def test_table_plot_noise_and_mimo_tuples(capsys, tmp_path):
    png = tmp_path / "runs.png"
    assert main(["eval", "--plant", "distillation", "--model", "mpc", "--setpoint", "2.5,2", "3,3",
                 "--steps", "300", "--y0", "1,1", "--output-noise", "0.0001", "--plot", str(png)]) == 0
    text = capsys.readouterr().out
    assert "distillation / mpc / 300 steps" in text and "2.5,2" in text
    assert png.stat().st_size > 10_000
    a = eval_json(capsys, "--plant", "siso", "--model", "mpc", "--setpoint", "5", "--steps", "200",
                  "--output-noise", "0.1", "--input-noise", "0.1", "--seed", "4")
    b = eval_json(capsys, "--plant", "siso", "--model", "mpc", "--setpoint", "5", "--steps", "200",
                  "--output-noise", "0.1", "--input-noise", "0.1", "--seed", "4")
    c = eval_json(capsys, "--plant", "siso", "--model", "mpc", "--setpoint", "5", "--steps", "200",
                  "--output-noise", "0.1", "--input-noise", "0.1", "--seed", "5")
    assert a == b and a != c and a["runs"][0]["mse"][0] > 0


@pytest.mark.parametrize(("args", "words"), [
    (["--plant", "paper_machine", "--setpoint", "20"], ["20", "outside", "[-12.5, 12.5]"]),
    (["--plant", "siso", "--setpoint", "-1"], ["-1", "outside", "[0, 10]"]),
    (["--plant", "distillation", "--setpoint", "3"], ["1 value", "2 output"]),
    (["--plant", "paper_machine", "--setpoint", "2,3"], ["2 value", "1 output"]),
    (["--plant", "paper_machine", "--setpoint", "two"], ["'two'", "not a number"]),
    (["--plant", "paper_machine", "--setpoint", "2", "--y0", "99"], ["--y0", "outside"]),
])
def test_bad_setpoints_are_one_line_errors(args, words):
    out = neuroctl("eval", "--model", "mpc", *args)
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1
    for w in words:
        assert w in out.stderr, out.stderr


def test_onnx_model_runs_through_the_controller_core(capsys, tmp_path):
    import runtime_models as rm

    model = rm.incremental(0.5)  # du = 0.5 (y_sp - y), action kind increment: integral action
    rep = eval_json(capsys, "--plant", "siso", "--model", str(model), "--setpoint", "2", "5", "--steps", "300")
    assert rep["model"] == str(model)
    for r in rep["runs"]:
        assert r["oe"][0] <= 0.01 and r["bound_violations"] == 0
    # Broken: no manifest beside the model, a missing file, a tampered graph, the wrong plant.
    lone = tmp_path / "lone.onnx"
    shutil.copy(model, lone)
    for path, words in ((lone, ["manifest", "missing"]), (tmp_path / "nope.onnx", ["no such file"])):
        out = neuroctl("eval", "--plant", "siso", "--model", str(path), "--setpoint", "5")
        assert out.returncode == 2 and "Traceback" not in out.stderr
        assert all(w in out.stderr for w in words), out.stderr
    tampered = rm.copy_model(model, tmp_path / "t")
    tampered.write_bytes(tampered.read_bytes() + b"\0")
    out = neuroctl("eval", "--plant", "siso", "--model", str(tampered), "--setpoint", "5")
    assert out.returncode == 2 and "sha256" in out.stderr and "Traceback" not in out.stderr
    out = neuroctl("eval", "--plant", "paper_machine", "--model", str(model), "--setpoint", "5")
    assert out.returncode == 2 and "Traceback" not in out.stderr and "plant" in out.stderr
