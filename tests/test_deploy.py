"""Deploy files: every mistake is refused before anything starts, naming file, key, value, expectation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import runtime_models as rm
import yaml
from neuroctl.runtime.deploy import load_deploy, make_transport
from neuroctl.runtime.trust import sign_model
from neuroctl.runtime.yamlconf import ConfigError

ROOT = Path(__file__).parents[1]


@pytest.fixture
def model(tmp_path: Path) -> Path:
    return rm.copy_model(rm.proportional(), tmp_path / "models")


def test_a_valid_deploy_file_loads(tmp_path: Path, model: Path):
    path = rm.write_deploy(tmp_path, model, bounds={"u_max": [80.0], "du_max": [5.0]},
                           setpoint={"min": [1.0], "max": [9.0], "max_rate": [0.5], "initial": [2.0]})
    cfg = load_deploy(path)
    assert cfg.plant.name == "siso" and cfg.manifest.name == "p1000"
    assert cfg.limits.u_min.tolist() == [0.0] and cfg.limits.u_max.tolist() == [80.0]
    assert cfg.limits.du_max.tolist() == [5.0]
    assert cfg.setpoint.max_rate.tolist() == [0.5] and cfg.setpoint.initial.tolist() == [2.0]
    assert cfg.fallback.policy().mode == "hold" and cfg.timing.mode == "lockstep"
    assert cfg.transport.data == {"kind": "memory"} and cfg.transport.prefix == "transport."


def test_relative_paths_are_relative_to_the_deploy_file(tmp_path: Path, model: Path):
    path = rm.write_deploy(tmp_path, Path("models") / model.name)
    assert load_deploy(path).model_path == tmp_path / "models" / model.name


def test_defaults(tmp_path: Path, model: Path):
    path = rm.write_deploy(tmp_path, model, fallback=None, status=None, bounds=None,
                           setpoint=None, timing={"ts": 1.0})
    cfg = load_deploy(path)
    assert cfg.fallback.mode == "hold" and cfg.fallback.stale_timeout_s == 3.0  # three samples
    assert cfg.timing.mode == "periodic" and cfg.timing.time_scale == 1.0 and cfg.timing.max_steps is None
    assert cfg.status.period_s == 1.0
    assert cfg.setpoint.y_min.tolist() == [0.0] and cfg.setpoint.y_max.tolist() == [10.0]  # the plant's range
    assert np.isinf(cfg.setpoint.max_rate).all() and cfg.setpoint.initial is None


# (sections to change, key in the message, fragment of the expectation)
CASES = [
    ({"colour": "red"}, "colour", "no such key"),
    ({"model": "nowhere.onnx"}, "model", "an existing .onnx file"),
    ({"model": 3}, "model", "a string"),
    ({"plant": "boiler"}, "plant", "a shipped plant"),
    ({"plant": "paper_machine"}, "plant.name", "'paper_machine'"),
    ({"plant": "no/such/plant.yaml"}, "plant", "a plant YAML file"),
    ({"transport": None}, "transport", "a transport section"),
    ({"transport": "zenoh"}, "transport", "a mapping"),
    ({"bounds": {"u_max": [150.0]}}, "bounds.u_max", "may only tighten"),
    ({"bounds": {"u_min": [-1.0]}}, "bounds.u_min", "may only tighten"),
    ({"bounds": {"du_max": [101.0]}}, "bounds.du_max", "may only tighten"),
    ({"bounds": {"du_max": [0.0]}}, "bounds.du_max", "positive"),
    ({"bounds": {"u_min": [60.0], "u_max": [50.0]}}, "bounds.u_min", "u_min < u_max"),
    ({"bounds": {"u_max": [1.0, 2.0]}}, "bounds.u_max", "a list of 1 numbers"),
    ({"bounds": {"umax": [1.0]}}, "bounds.umax", "no such key"),
    ({"setpoint": {"min": [0.0], "max": [11.0]}}, "setpoint.max", "output range of plant 'siso'"),
    ({"setpoint": {"min": [5.0], "max": [4.0]}}, "setpoint.min", "each min < max"),
    ({"setpoint": {"max_rate": [-1.0]}}, "setpoint.max_rate", "positive rates"),
    ({"setpoint": {"initial": [12.0]}}, "setpoint.initial", "within"),
    ({"setpoint": {"ramp": 1}}, "setpoint.ramp", "no such key"),
    ({"plant": None}, "plant", "the plant this model will drive"),
    ({"fallback": {"mode": "freeze"}}, "fallback.mode", "one of hold, safe"),
    ({"fallback": {"mode": "safe"}}, "fallback.safe_u", "this key to be present"),
    ({"fallback": {"mode": "safe", "safe_u": [120.0]}}, "fallback.safe_u", "within the bounds"),
    ({"fallback": {"safe_u": [1.0]}}, "fallback.safe_u", "mode 'hold'"),
    ({"fallback": {"stale_timeout_s": 0.5}}, "fallback.stale_timeout_s", "longer than one sample"),
    ({"fallback": {"stale_timeout_s": "3s"}}, "fallback.stale_timeout_s", "a finite number"),
    ({"timing": {"ts": 2.0}}, "timing.ts", "the sample time the model was trained for"),
    ({"timing": {"mode": "realtime", "ts": 1.0}}, "timing.mode", "one of periodic, lockstep"),
    ({"timing": {"time_scale": 0.01}}, "timing.ts", "this key to be present"),
    ({"timing": {"ts": 1.0, "time_scale": 0}}, "timing.time_scale", "> 0"),
    ({"timing": {"ts": 1.0, "max_steps": 0}}, "timing.max_steps", ">= 1"),
    ({"timing": {"ts": 1.0, "max_steps": 2.5}}, "timing.max_steps", "an integer"),
    ({"initial_u": None}, "initial_u", "this key to be present"),
    ({"initial_u": [150.0]}, "initial_u", "within the bounds"),
    ({"initial_u": [np.nan]}, "initial_u", "a finite number"),
    ({"status": {"period_s": -1}}, "status.period_s", ">= 0"),
    ({"status": {"every": 1}}, "status.every", "no such key"),
]


@pytest.mark.parametrize("change,key,expect", CASES, ids=[c[1] + ":" + c[2][:20] for c in CASES])
def test_each_wrong_key_is_named(tmp_path: Path, model: Path, change, key, expect):
    data = rm.deploy_data(model)
    for k, v in change.items():
        if v is None:
            data.pop(k, None)
        else:
            data[k] = v
    path = tmp_path / "deploy.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as info:
        load_deploy(path)
    msg = str(info.value)
    assert f"key '{key}'" in msg and expect in msg, msg
    assert ("manifest.json" in msg) if key.startswith("plant.") else (str(path) in msg), msg


def test_without_a_plant_check_mode_still_needs_a_setpoint_range(tmp_path: Path, model: Path):
    path = rm.write_deploy(tmp_path, model, plant=None, setpoint={"max": [10.0]})
    with pytest.raises(ConfigError, match=r"key 'setpoint.min'.*required without a plant"):
        load_deploy(path, require_plant=False)


def test_tampered_model_is_refused_before_anything_starts(tmp_path: Path, model: Path):
    model.write_bytes(model.read_bytes() + b"\0")
    with pytest.raises(ConfigError, match="'sha256'"):
        load_deploy(rm.write_deploy(tmp_path, model))


def test_a_model_without_its_manifest_is_refused(tmp_path: Path, model: Path):
    model.with_name(model.stem + ".manifest.json").unlink()
    with pytest.raises(ConfigError, match=r"key 'model'.*manifest beside it"):
        load_deploy(rm.write_deploy(tmp_path, model))


def test_yaml_syntax_error_is_one_line(tmp_path: Path):
    path = tmp_path / "deploy.yaml"
    path.write_text("model: [unclosed\n")
    with pytest.raises(ConfigError, match="valid YAML"):
        load_deploy(path)


@pytest.mark.parametrize("example", ["deploy_siso_zenoh.yaml", "deploy_siso_can.yaml"])
def test_the_shipped_examples_are_valid_deploy_files(tmp_path: Path, model: Path, example: str):
    data = yaml.safe_load((Path(__file__).parents[1] / "examples" / example).read_text())
    assert data["model"] == "../exported_models/siso_ddpg.onnx"
    data["model"] = str(model)  # a test model for the same plant: everything else as shipped
    sign_model(model, ROOT / "examples/keys/neuroctl-demo.key")
    data["trust"]["public_keys"] = [str(ROOT / "examples" / k) for k in data["trust"]["public_keys"]]
    data["certify"] = {"required": False}  # ... except the gate: a test model has no certificate
    path = tmp_path / example
    path.write_text(yaml.safe_dump(data))
    cfg = load_deploy(path)
    assert cfg.plant.name == "siso" and cfg.timing.ts == 1.0
    transport = make_transport(cfg)  # the transport layer checks its section (builds, does not open)
    assert transport.role == "controller" and type(transport).__name__ in ("ZenohTransport", "CanTransport")


def test_transport_section_errors_come_from_the_transport_layer_with_the_deploy_file(tmp_path: Path, model: Path):
    cfg = load_deploy(rm.write_deploy(tmp_path, model, transport={"kind": "zenoh", "conect": ["tcp/1.2.3.4:7447"]}))
    with pytest.raises(ConfigError, match=r"deploy.yaml: key 'transport.conect'.*no such key"):
        make_transport(cfg)
