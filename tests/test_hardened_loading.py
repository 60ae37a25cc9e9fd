"""Untrusted files: every loader bounds size, nesting, alias expansion and numbers, and refuses
duplicate keys, with one-line errors naming file, key, value and expectation (exit 2)."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import runtime_models as rm
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from neuroctl.runtime.controller import ControllerCore
from neuroctl.runtime.deploy import load_deploy
from neuroctl.runtime.manifest import load_manifest
from neuroctl.runtime.plant_spec import PLANTS_DIR, load_plant_spec
from neuroctl.runtime.yamlconf import MAX_FILE_BYTES, ConfigError, load_json, load_yaml

ROOT = Path(__file__).parents[1]
SHIPPED = ROOT / "exported_models" / "siso_ddpg.onnx"
BILLION_LAUGHS = "\n".join(
    ['a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    + [f"{c}: &{c} [{','.join(['*' + p] * 9)}]" for p, c in zip("abcdefgh", "bcdefghi")]
) + "\n"


def neuroctl(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "neuroctl", *args], capture_output=True, text=True, timeout=60)


def one_line_refusal(out: subprocess.CompletedProcess) -> str:
    assert out.returncode == 2, (out.returncode, out.stderr[-2000:])
    assert "Traceback" not in out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    return lines[0]


@pytest.fixture
def deploy_text(tmp_path: Path) -> str:
    model = rm.copy_model(SHIPPED, tmp_path / "models")
    return yaml.safe_dump(rm.deploy_data(model, transport={"kind": "can", "interface": "virtual"}), sort_keys=False)


MALFORMED = {
    "nested_20000": lambda base: base.replace("initial_u:\n- 0.0", "initial_u: " + "[" * 20000),
    "initial_u_400_digits": lambda base: base.replace("initial_u:\n- 0.0", "initial_u: [" + "9" * 400 + "]"),
    "ts_400_digits": lambda base: base.replace("ts: 1.0", "ts: " + "1" * 400),
    "billion_laughs": lambda base: BILLION_LAUGHS + base,
    "duplicate_key": lambda base: base + "initial_u: [1.0]\n",
    "newline_in_a_path": lambda base: base.replace("plant: siso", "plant: |\n  sub/dir\n  x.yaml"),
}
EXPECT = {
    "nested_20000": "nested at most", "initial_u_400_digits": "key 'initial_u[0]'",
    "ts_400_digits": "key 'timing.ts'", "billion_laughs": "aliases are expanded",
    "duplicate_key": "key 'initial_u'", "newline_in_a_path": "key 'plant'",
}


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_the_malformed_deploy_files_are_one_line_errors_at_once(tmp_path, deploy_text, case):
    path = tmp_path / f"{case}.yaml"
    text = MALFORMED[case](deploy_text)
    assert text != deploy_text
    path.write_text(text)
    start = time.monotonic()
    line = one_line_refusal(neuroctl("run", "--config", str(path), "--check"))
    assert time.monotonic() - start < 30  # the alias bomb used to take 51 s, then MemoryError
    assert str(path) in line and EXPECT[case] in line, line


def test_billion_laughs_fails_fast_in_process(tmp_path):
    path = tmp_path / "bomb.yaml"
    path.write_text(BILLION_LAUGHS)
    start = time.perf_counter()
    with pytest.raises(ConfigError, match="aliases"):
        load_yaml(path)
    assert time.perf_counter() - start < 1.0


def test_modest_aliases_still_work(tmp_path):
    path = tmp_path / "ok.yaml"
    path.write_text("base: &b [1, 2, 3]\nother: *b\n")
    assert load_yaml(path) == {"base": [1, 2, 3], "other": [1, 2, 3]}


def test_an_oversized_file_is_refused_before_parsing(tmp_path):
    path = tmp_path / "big.yaml"
    path.write_text("a: " + "x" * (MAX_FILE_BYTES + 1) + "\n")
    with pytest.raises(ConfigError, match="at most"):
        load_yaml(path)


def test_json_duplicates_depth_and_huge_integers_are_refused(tmp_path):
    cases = {'{"a": 1, "a": 2}': "key 'a'", "[" * 5000 + "]" * 5000: "nested at most",
             '{"x": {"y": [1, ' + "7" * 500 + "]}}": "key 'x.y[1]'", '{"x": 1' + "0" * 320 + "}": "fits a double"}
    for text, fragment in cases.items():
        path = tmp_path / "f.json"
        path.write_text(text)
        with pytest.raises(ConfigError) as info:
            load_json(path)
        assert fragment in str(info.value) and "\n" not in str(info.value), str(info.value)


def test_a_manifest_with_a_duplicate_key_is_refused(tmp_path):
    model = rm.copy_model(SHIPPED, tmp_path)
    mpath = model.with_name("siso_ddpg.manifest.json")
    mpath.write_text(mpath.read_text().replace('"format"', '"name": "x", "format"', 1))
    with pytest.raises(ConfigError, match="key 'name'.*each key once"):
        load_manifest(model)


def test_core_counts_and_rejects_integers_beyond_a_double():
    core = ControllerCore.from_manifest(SHIPPED)
    core.reset([0.0])
    u = core.update([10**400], [5.0], 0.0)
    assert core.counters.rejected == {"y_type": 1} and core.mode == "fallback"
    assert np.isfinite(u).all()
    core.update([1.0], [10**400], 1.0)
    assert core.counters.rejected.get("setpoint_type") == 1


def plant_yaml(tmp_path: Path, **model) -> Path:
    data = yaml.safe_load((PLANTS_DIR / "siso.yaml").read_text())
    data["model"] = model
    path = tmp_path / "plant.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize("model,key,fragment", [
    ({"type": "discrete_tf", "num": [0.05], "den": [1, -1.2]}, "den[0][0]", "|z| < 1"),
    ({"type": "discrete_tf", "num": [0.05], "den": [1, -1.0]}, "den[0][0]", "|z| < 1"),  # an integrator
    ({"type": "continuous_tf", "num": [1.0], "den": [1.0, -0.5]}, "den[0][0]", "real part < 0"),
    ({"type": "continuous_tf", "num": [2.0, 1.0], "den": [1.0, 1.0]}, "num[0][0]", "strictly proper"),
    ({"type": "state_space", "A": [[1.1]], "B": [[1.0]], "C": [[1.0]]}, "A", "|z| < 1"),
    ({"type": "state_space", "A": [[0.5]], "B": [[1.0]], "C": [[1.0]], "D": [[1.0]]}, "D", "strictly proper"),
])
def test_plants_the_mpc_cannot_handle_are_refused_at_load(tmp_path, model, key, fragment):
    with pytest.raises(ConfigError) as info:
        load_plant_spec(plant_yaml(tmp_path, **model))
    assert f"key 'model.{key}'" in str(info.value) and fragment in str(info.value), str(info.value)


def test_an_unstable_plant_is_refused_by_neuroctl_plants(tmp_path):
    path = plant_yaml(tmp_path, type="discrete_tf", num=[0.05], den=[1, -1.2])
    line = one_line_refusal(neuroctl("plants", str(path)))
    assert "stable plant" in line


# --- property: whatever a file holds, the loaders answer with a value or one ConfigError line ----------

JSONISH = st.recursive(
    st.none() | st.booleans() | st.integers(-(10**400), 10**400) | st.floats(allow_nan=True)
    | st.text(max_size=8),
    lambda kids: st.lists(kids, max_size=4) | st.dictionaries(st.text(max_size=6), kids, max_size=4),
    max_leaves=12,
)


def _mutate(data, path: list, value):
    """``data`` with the value at ``path`` (indices into nested dicts/lists, modulo their sizes) replaced."""
    if not path or not isinstance(data, (dict, list)) or not data:
        return value
    keys = list(data) if isinstance(data, dict) else list(range(len(data)))
    k = keys[path[0] % len(keys)]
    out = dict(data) if isinstance(data, dict) else list(data)
    out[k] = _mutate(data[k], path[1:], value)
    return out


def _loads_or_one_line_error(load, path: Path) -> None:
    try:
        load(path)
    except ConfigError as exc:
        msg = str(exc)
        assert "\n" not in msg and str(path) in msg or "manifest" in msg, msg


MUTATION = st.tuples(st.lists(st.integers(0, 50), max_size=4), JSONISH)
SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@SETTINGS
@given(mutation=MUTATION, as_text=st.booleans(), cut=st.integers(0, 2000))
def test_deploy_loader_gives_only_one_line_errors(tmp_path_factory, mutation, as_text, cut):
    folder = tmp_path_factory.mktemp("deploy")
    model = rm.copy_model(SHIPPED, folder / "models")
    base = rm.deploy_data(model, transport={"kind": "can", "interface": "virtual"})
    path = folder / "deploy.yaml"
    if as_text:  # a truncated or spliced file
        text = yaml.safe_dump(base)
        path.write_text(text[:cut] + json.dumps(mutation[1], default=str)[:50] + text[cut:])
    else:
        path.write_text(yaml.safe_dump(_mutate(base, *mutation)) if _dumpable(_mutate(base, *mutation)) else "{")
    _loads_or_one_line_error(load_deploy, path)


@SETTINGS
@given(mutation=MUTATION)
def test_plant_loader_gives_only_one_line_errors(tmp_path_factory, mutation):
    base = yaml.safe_load((PLANTS_DIR / "paper_machine.yaml").read_text())
    path = tmp_path_factory.mktemp("plant") / "plant.yaml"
    data = _mutate(base, *mutation)
    path.write_text(yaml.safe_dump(data) if _dumpable(data) else "[")
    _loads_or_one_line_error(load_plant_spec, path)


@SETTINGS
@given(mutation=MUTATION)
def test_manifest_loader_gives_only_one_line_errors(tmp_path_factory, mutation):
    folder = tmp_path_factory.mktemp("manifest")
    model = rm.copy_model(SHIPPED, folder)
    mpath = model.with_name("siso_ddpg.manifest.json")
    data = _mutate(json.loads(mpath.read_text()), *mutation)
    mpath.write_text(json.dumps(data) if _dumpable(data) else "{")
    _loads_or_one_line_error(load_manifest, mpath)


def _dumpable(data) -> bool:
    try:
        yaml.safe_dump(data)
        json.dumps(data)
        return True
    except (ValueError, yaml.YAMLError, TypeError):
        return False


def test_a_small_fuzz_of_the_deploy_file_ends_in_exit_0_or_one_line_exit_2():
    sys.path.insert(0, str(ROOT / "bench"))
    from fuzz_deploy import fuzz

    codes, failures = fuzz(60, seed=1)
    assert not failures, failures[:3]
    assert codes.get(2, 0) > 30  # the mutations do break files
