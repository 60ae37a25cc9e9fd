"""The neuroctl command as a user meets it: help, the plant list, one-line errors."""

import json
import subprocess
import sys

from neuroctl.cli import COMMANDS


def neuroctl(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "neuroctl", *args], capture_output=True, text=True, timeout=120)


def test_help_lists_every_subcommand():
    out = neuroctl("--help")
    assert out.returncode == 0
    for name, _ in COMMANDS:
        assert name in out.stdout


def test_every_subcommand_has_a_teaching_help():
    for name, _ in COMMANDS:
        out = neuroctl(name, "--help")
        assert out.returncode == 0, (name, out.stderr)
        assert "example" in out.stdout.lower(), f"'neuroctl {name} --help' shows no example"


def test_plants_lists_the_three_reference_plants():
    out = neuroctl("plants")
    assert out.returncode == 0
    for name in ("paper_machine", "siso", "distillation"):
        assert name in out.stdout
    rows = {r["name"]: r for r in json.loads(neuroctl("plants", "--json").stdout)}
    assert rows["distillation"]["inputs"] == 2 and rows["distillation"]["outputs"] == 2
    assert rows["siso"]["u_min"] == [0.0] and rows["siso"]["u_max"] == [100.0]
    assert rows["paper_machine"]["states"] == 4  # first-order lag + 3 samples of extra input delay


def test_unknown_plant_is_one_line_error_without_traceback():
    out = neuroctl("plants", "no_such_plant")
    assert out.returncode == 2
    assert "Traceback" not in out.stderr
    assert "no_such_plant" in out.stderr and "paper_machine" in out.stderr


def test_set_points_of_any_sign_parse_in_every_command_that_takes_them():
    from neuroctl.cli import build_parser

    p = build_parser()
    for cmd in (["eval", "--plant", "P", "--model", "mpc"], ["sil", "--plant", "P", "--model", "m.onnx",
                                                             "--transport", "can"]):
        args = p.parse_args([*cmd, "--setpoint", "2,-1", "-1.5,0.5", "-2e-1,-3", "--steps", "5"])
        assert args.setpoint == ["2,-1", "-1.5,0.5", "-2e-1,-3"] and args.steps == 5
    assert p.parse_args(["setpoint", "-1.5,0.5"]).value == "-1.5,0.5"
    assert p.parse_args(["eval", "--plant", "P", "--model", "mpc", "--setpoint", "1", "--y0", "-1,-2"]).y0 == "-1,-2"


def test_every_command_has_one_quiet_flag():
    from neuroctl.cli import build_parser

    p = build_parser()
    for name, _ in COMMANDS:
        if name == "train":
            for algo in ("imitation", "ddpg"):
                assert "--quiet" in neuroctl("train", algo, "--help").stdout
            continue
        assert "--quiet" in neuroctl(name, "--help").stdout, name
    assert "--no-progress" not in neuroctl("train", "ddpg", "--help").stdout
    assert p.parse_args(["models", "-q"]).quiet


def test_a_bad_hyperparameter_names_its_key():
    out = neuroctl("train", "ddpg", "--plant", "siso", "--set", "gamma=abc", "--out", "/nonexistent/x.onnx")
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert "gamma=abc: expected a number" in out.stderr
    out = neuroctl("train", "ddpg", "--plant", "siso", "--set", "batch_norm=maybe", "--out", "/nonexistent/x.onnx")
    assert out.returncode == 2 and "batch_norm=maybe: expected true or false" in out.stderr


def test_messages_go_to_stderr_and_results_to_stdout(tmp_path):
    plot = tmp_path / "pm.png"
    out = neuroctl("eval", "--plant", "siso", "--model", "mpc", "--setpoint", "5", "--steps", "30", "--json",
                   "--plot", str(plot))
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["runs"][0]["setpoint"] == [5.0]   # stdout: the result alone
    assert f"plot: {plot}" in out.stderr and plot.is_file()
    quiet = neuroctl("eval", "--plant", "siso", "--model", "mpc", "--setpoint", "5", "--steps", "30", "--json",
                     "--plot", str(plot), "--quiet")
    assert quiet.stderr == "" and json.loads(quiet.stdout) == json.loads(out.stdout)
