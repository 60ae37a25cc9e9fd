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
