"""Malformed plant descriptions: each is refused with a message naming file, key and value."""

from __future__ import annotations

import copy
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from neuroctl.runtime.plant_spec import PLANTS_DIR, load_plant_spec
from neuroctl.runtime.yamlconf import ConfigError

BASE = yaml.safe_load((PLANTS_DIR / "paper_machine.yaml").read_text())
COLUMN = yaml.safe_load((PLANTS_DIR / "distillation.yaml").read_text())


def write(tmp_path: Path, data: dict, name: str = "bad.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def edited(base: dict, edit) -> dict:
    data = copy.deepcopy(base)
    edit(data)
    return data


CASES = {
    "missing key": (BASE, lambda d: d.pop("ts"), "ts", "<missing>"),
    "improper tf": (BASE, lambda d: d["model"].update(num=[1.0, 2.0, 3.0]), "model.num[0][0]", "[1.0, 2.0, 3.0]"),
    "direct feedthrough": (BASE, lambda d: d["model"].update(num=[0.5, 0.1]), "model.num[0][0]", "[0.5, 0.1]"),
    "tf matrix of the wrong size": (COLUMN, lambda d: d.update(inputs=["reflux"]), "model.num", "[[[0.878]"),
    "state-space B of the wrong shape": (
        BASE, lambda d: d.update(model={"type": "state_space", "A": [[0.6]], "B": [[1.0, 2.0]], "C": [[0.05]]}),
        "model.B", "[[1.0, 2.0]]"),
    "bounds min > max": (BASE, lambda d: d["input_bounds"].update(min=[10.0], max=[0.0]), "input_bounds.min", "[10.0]"),
    "output range min > max": (BASE, lambda d: d["output_range"].update(min=[5.0], max=[-5.0]), "output_range.min",
                               "[5.0]"),
    "unknown model type": (BASE, lambda d: d["model"].update(type="zpk"), "model.type", "'zpk'"),
    "unknown top-level key": (BASE, lambda d: d.update(gain=2.0), "gain", "2.0"),
    "unknown nested key": (BASE, lambda d: d["input_bounds"].update(maximum=[1.0]), "input_bounds.maximum", "[1.0]"),
    "negative delay": (BASE, lambda d: d["model"].update(delay=-1), "model.delay[0][0]", "-1"),
    "vector of the wrong length": (BASE, lambda d: d["input_bounds"].update(max=[1.0, 2.0]), "input_bounds.max",
                                   "[1.0, 2.0]"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_bad_description_names_file_key_and_value(tmp_path, case):
    base, edit, key, value = CASES[case]
    path = write(tmp_path, edited(base, edit))
    with pytest.raises(ConfigError) as err:
        load_plant_spec(path)
    msg = str(err.value)
    assert err.value.file == str(path) and str(path) in msg
    assert f"key '{key}'" in msg, msg
    assert value in msg, msg


def test_the_shipped_plants_load():
    for name in ("paper_machine", "siso", "distillation"):
        assert load_plant_spec(name).name == name


def test_not_yaml_and_not_a_mapping(tmp_path):
    bad = tmp_path / "broken.yaml"
    bad.write_text("name: [unclosed\n")
    with pytest.raises(ConfigError, match="valid YAML"):
        load_plant_spec(bad)
    bad.write_text("- just\n- a list\n")
    with pytest.raises(ConfigError, match="mapping"):
        load_plant_spec(bad)


def test_cli_prints_one_line_and_exits_2(tmp_path):
    path = write(tmp_path, edited(BASE, lambda d: d["model"].update(type="zpk")))
    out = subprocess.run([sys.executable, "-m", "neuroctl", "plants", str(path)], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 2
    assert "Traceback" not in out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    assert str(path) in lines[0] and "model.type" in lines[0] and "zpk" in lines[0]


def test_units_are_optional_and_checked(tmp_path):
    assert load_plant_spec("distillation").time_unit == "min"
    spec = load_plant_spec("siso")
    assert len(spec.input_units) == spec.n_u and spec.time_unit == "s"
    siso = yaml.safe_load((PLANTS_DIR / "siso.yaml").read_text())
    bad = tmp_path / "p.yaml"
    # Replace the shipped file's own units (a repeated key would be refused before these checks).
    bad.write_text(yaml.safe_dump({**siso, "units": {"time": "fortnight"}}))
    with pytest.raises(ConfigError, match=r"units.time.*fortnight.*s, min, h"):
        load_plant_spec(bad)
    bad.write_text(yaml.safe_dump({**siso, "units": {"outputs": ["a", "b"]}}))
    with pytest.raises(ConfigError, match=r"units.outputs.*1 unit strings"):
        load_plant_spec(bad)
