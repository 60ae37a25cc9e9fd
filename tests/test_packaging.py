"""What a user of the installed package meets: --version, the shipped models by name, the license."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import runtime_models as rm
import yaml
from neuroctl.runtime.deploy import load_deploy
from neuroctl.runtime.shipped import resolve_model, shipped_examples, shipped_model_names
from neuroctl.runtime.yamlconf import ConfigError

ROOT = Path(__file__).resolve().parents[1]


def neuroctl(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "neuroctl", *args], capture_output=True, text=True, timeout=120)


def test_version_is_the_distributions():
    from importlib.metadata import version

    out = neuroctl("--version")
    assert out.returncode == 0 and out.stdout.strip() == f"neuroctl {version('neuroctl')}"


def test_models_lists_every_shipped_model_with_its_manifest():
    on_disk = sorted(p.stem for p in (ROOT / "exported_models").glob("*.onnx"))
    assert shipped_model_names() == on_disk and "siso_ddpg" in on_disk
    out = neuroctl("models", "--json")
    assert out.returncode == 0, out.stderr
    listing = json.loads(out.stdout)
    rows = {r["name"]: r for r in listing["models"]}
    assert sorted(rows) == on_disk
    sidecar = json.loads((ROOT / "exported_models/distillation_ddpg.manifest.json").read_text())
    assert rows["distillation_ddpg"]["sha256"] == sidecar["sha256"]
    assert rows["distillation_ddpg"]["plant"] == "distillation" and rows["distillation_ddpg"]["action"] == "increment"
    examples = sorted(p.name for p in (ROOT / "examples").glob("*.yaml"))
    assert sorted(Path(p).name for p in listing["examples"]) == examples
    table = neuroctl("models").stdout
    assert all(name in table for name in on_disk) and "deploy_siso_can.yaml" in table


def test_models_path_and_example_print_one_path():
    assert Path(neuroctl("models", "--path", "siso_ddpg").stdout.strip()) == resolve_model("siso_ddpg")
    assert Path(neuroctl("models", "--example", "deploy_siso_zenoh").stdout.strip()).is_file()
    out = neuroctl("models", "--path", "nope")
    assert out.returncode == 2 and "siso_ddpg" in out.stderr and "Traceback" not in out.stderr


def test_every_shipped_example_passes_its_check():
    for example in shipped_examples():
        cfg = load_deploy(example)
        assert cfg.manifest.name == "siso_ddpg", example


def test_a_deploy_file_may_name_a_shipped_model(tmp_path: Path):
    path = tmp_path / "deploy.yaml"
    path.write_text(yaml.safe_dump(rm.deploy_data("siso_ddpg")))   # a name, not a path
    cfg = load_deploy(path)
    assert cfg.model_path == resolve_model("siso_ddpg") and cfg.manifest.name == "siso_ddpg"
    path.write_text(yaml.safe_dump(rm.deploy_data("siso_dpg")))
    with pytest.raises(ConfigError, match=r"key 'model': got 'siso_dpg', expected .*shipped model .*siso_ddpg"):
        load_deploy(path)


def test_eval_takes_a_shipped_models_name():
    out = neuroctl("eval", "--plant", "siso", "--model", "siso_ddpg", "--setpoint", "5", "--steps", "50", "--json")
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["runs"][0]["bound_violations"] == 0


def test_the_license_is_shipped_and_the_metadata_complete():
    from importlib.metadata import metadata

    assert (ROOT / "LICENSE").read_text().startswith("MIT License")
    meta = metadata("neuroctl")
    assert meta["License-Expression"] == "MIT"
    assert any(c.startswith("Topic ::") for c in meta.get_all("Classifier"))
    assert meta.get_all("Project-URL")
