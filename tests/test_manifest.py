"""The runtime refuses any model whose manifest, ONNX file or plant disagree, and says where."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import runtime_models as rm
from neuroctl.runtime.manifest import check_against_plant, load_manifest, manifest_path_for, open_verified_session
from neuroctl.runtime.plant_spec import load_plant_spec
from neuroctl.runtime.yamlconf import ConfigError


@pytest.fixture
def model(tmp_path: Path) -> Path:
    return rm.copy_model(rm.proportional(), tmp_path)


def edit(onnx: Path, change) -> Path:
    mpath = manifest_path_for(onnx)
    data = json.loads(mpath.read_text())
    change(data)
    mpath.write_text(json.dumps(data))
    return mpath


def refused(path: Path, *fragments: str) -> str:
    with pytest.raises(ConfigError) as info:
        open_verified_session(load_manifest(path))
    msg = str(info.value)
    assert str(manifest_path_for(path)) in msg
    for f in fragments:
        assert f in msg, msg
    return msg


def test_a_good_model_loads_and_runs(model: Path):
    m = load_manifest(model)
    assert (m.n_u, m.n_y, m.features.window, m.features.width, m.action_kind) == (1, 1, 3, 3, "absolute")
    assert load_manifest(manifest_path_for(model)).sha256 == m.sha256  # either path names the model
    sess = open_verified_session(m)
    x = np.zeros((1, 3, 3), np.float32)
    x[0, -1] = [0.0, 1.0, 1.5]
    assert sess.run(None, {"features": x})[0][0, 0] == pytest.approx(500.0)
    check_against_plant(m, load_plant_spec("siso"))


def test_sha256_mismatch_is_refused(model: Path):
    blob = bytearray(model.read_bytes())
    # Change one weight byte: the file still parses, only the hash can tell.
    i = blob.rfind(np.float32(1000.0).tobytes())
    assert i > 0
    blob[i] ^= 1
    model.write_bytes(bytes(blob))
    refused(model, "'sha256'", "re-export")


def test_missing_onnx_file_is_refused(model: Path):
    model.unlink()
    refused(model, "'model_file'", "beside the manifest")


def test_window_shape_mismatch_is_refused(model: Path):
    edit(model, lambda d: d["features"].update(window=4))
    refused(model, "features.window", "[batch, 4, 3]", "'batch', 3, 3")


def test_width_inconsistent_with_signals_is_refused(model: Path):
    edit(model, lambda d: d["features"].update(width=4))
    with pytest.raises(ConfigError, match=r"features.width.*got 4, expected 3"):
        load_manifest(model)


def test_output_size_mismatch_is_refused(model: Path):
    def two_inputs(d):
        d["plant"].update(n_u=2, inputs=["a", "b"])
        d["bounds"] = {"u_min": [0, 0], "u_max": [1, 1], "du_max": [1, 1]}
        d["features"]["width"] = 4
    edit(model, two_inputs)
    refused(model, "'features.window/width'")  # the input row widens with n_u first


def test_tensor_names_must_match(model: Path):
    edit(model, lambda d: d["onnx"].update(input="x"))
    refused(model, "'onnx.input'", "['features']")
    edit(model, lambda d: d["onnx"].update(input="features", output="u"))
    refused(model, "'onnx.output'", "['action']")


def test_opset_must_match_the_graph(model: Path):
    # The graph's opset travels in its embedded manifest; onnxruntime refuses opsets it lacks.
    edit(model, lambda d: d["onnx"].update(opset=18))
    refused(model, "'onnx.opset'", "17, the value embedded")
    edit(model, lambda d: d["onnx"].update(opset=11))
    with pytest.raises(ConfigError, match=">= 17"):
        load_manifest(model)


def test_a_graph_with_external_data_is_refused(model: Path):
    import onnx
    from neuroctl.runtime.manifest import sha256_file

    graph = onnx.load(str(model))
    onnx.save_model(graph, str(model), save_as_external_data=True, all_tensors_to_one_file=True,
                    location="weights.bin", size_threshold=0)
    assert (model.parent / "weights.bin").is_file()
    edit(model, lambda d: d.update(sha256=sha256_file(model)))
    refused(model, "'model_file'", "self-contained graph", "no external data")


@pytest.mark.parametrize("where,key,value,expect", [
    (None, "colour", "red", "no such key"),
    ("plant", "sample_time", 1.0, "no such key"),
    ("features", "normalise", True, "no such key"),
    ("bounds", "u_mni", [0.0], "no such key"),
    (None, "format", "neuroctl.manifest/2", "neuroctl.manifest/1"),
    (None, "sha256", "ABC", "64 lowercase hex"),
    ("plant", "ts", 0, "> 0"),
    ("plant", "n_u", True, "an integer"),
    ("onnx", "dtype", "float64", "float32"),
    ("features", "signals", ["y", "temperature"], "distinct signals"),
    ("features", "signals", ["y", "y"], "distinct signals"),
    ("action", "kind", "velocity", "absolute, increment"),
    ("bounds", "u_min", [200.0], "u_min < u_max"),
    ("bounds", "du_max", [0.0], "positive"),
    ("bounds", "u_max", 100.0, "a list of 1 numbers"),
    ("normalisation", "inside_model", False, "true"),
    (None, "training", "yesterday", "an object"),
    (None, "model_file", "/etc/passwd", "relative"),
])
def test_bad_values_are_named(model: Path, where, key, value, expect):
    edit(model, lambda d: (d if where is None else d[where]).__setitem__(key, value))
    dotted = key if where is None else f"{where}.{key}"
    with pytest.raises(ConfigError) as info:
        load_manifest(model)
    msg = str(info.value)
    assert f"'{dotted}'" in msg and expect in msg and str(manifest_path_for(model)) in msg, msg


@pytest.mark.parametrize("path", [
    "format", "name", "model_file", "sha256", "plant", "plant.name", "plant.ts", "plant.n_u", "plant.n_y",
    "onnx", "onnx.opset", "onnx.input", "onnx.output", "onnx.dtype", "features.signals", "features.window",
    "features", "features.width", "action", "action.kind", "bounds", "bounds.u_min", "bounds.u_max", "bounds.du_max",
    "normalisation", "normalisation.inside_model", "training",
])
def test_every_required_key_is_required(model: Path, path: str):
    *parents, last = path.split(".")

    def drop(d):
        for p in parents:
            d = d[p]
        del d[last]
    edit(model, drop)
    with pytest.raises(ConfigError, match=rf"key '{path}': got <missing>"):
        load_manifest(model)


def test_e_int_needs_its_limit(tmp_path: Path):
    onnx = rm.copy_model(rm.model("eint", weights=((0.0, 1.0),), bias=(0.0,), signals=("y", "e_int"),
                                  e_int_limit=5.0), tmp_path)
    assert load_manifest(onnx).features.e_int_limit == 5.0
    edit(onnx, lambda d: d["features"].pop("e_int_limit"))
    with pytest.raises(ConfigError, match="features.e_int_limit"):
        load_manifest(onnx)


def test_plant_mismatch_is_refused(model: Path):
    m = load_manifest(model)
    with pytest.raises(ConfigError, match=r"plant.name.*'paper_machine'"):
        check_against_plant(m, load_plant_spec("paper_machine"))
    edit(model, lambda d: d["plant"].update(ts=0.5))
    with pytest.raises(ConfigError, match=r"plant.ts.*got 0.5, expected 1.0"):
        check_against_plant(load_manifest(model), load_plant_spec("siso"))
    edit(model, lambda d: (d["plant"].update(ts=1.0), d["bounds"].update(u_max=[150.0])))
    with pytest.raises(ConfigError, match=r"bounds.u_max.*<= \[100.0\]"):
        check_against_plant(load_manifest(model), load_plant_spec("siso"))


def test_plant_size_mismatch_is_refused(tmp_path: Path):
    plant_yaml = tmp_path / "siso2.yaml"
    text = (Path(__file__).parents[1] / "runtime/plants/siso.yaml").read_text()
    plant_yaml.write_text(text.replace("outputs: [y]", "outputs: [y, y2]")
                          .replace("  min: [0.0]\n  max: [10.0]", "  min: [0.0, 0.0]\n  max: [10.0, 10.0]")
                          .replace("output_variance: [0.0]", "output_variance: [0.0, 0.0]")
                          .replace("num: [0.05]", "num: [[[0.05]], [[0.05]]]")
                          .replace("den: [1, -0.6]", "den: [[[1, -0.6]], [[1, -0.6]]]")
                          .replace("y0: [0.0]", "y0: [0.0, 0.0]")
                          .replace('outputs: [""]', 'outputs: ["", ""]'))   # the units of the two outputs
    with pytest.raises(ConfigError, match=r"plant.n_y.*got 1, expected 2"):
        check_against_plant(load_manifest(rm.proportional()), load_plant_spec(plant_yaml))


# --- the manifest embedded in the ONNX file ---------------------------------------------------


def test_the_model_file_carries_its_manifest(model: Path):
    import onnxruntime as ort

    props = ort.InferenceSession(str(model), providers=["CPUExecutionProvider"]).get_modelmeta().custom_metadata_map
    assert props["neuroctl.format"] == "neuroctl.manifest/1"
    inside = json.loads(props["neuroctl.manifest"])
    sidecar = json.loads(manifest_path_for(model).read_text())
    assert inside["bounds"] == sidecar["bounds"] and inside["features"] == sidecar["features"]
    assert "sha256" not in inside and "created" not in inside  # what a file cannot hold about itself


@pytest.mark.parametrize("onnx", ["siso_ddpg", "distillation_ddpg", "paper_machine_lstmsnn", "paper_machine_lstm",
                                  "paper_machine_nn"])
def test_every_shipped_model_agrees_with_its_sidecar(onnx: str):
    path = Path(__file__).parents[1] / "exported_models" / f"{onnx}.onnx"
    open_verified_session(load_manifest(path))


def test_a_sidecar_that_disagrees_with_the_model_is_refused(model: Path):
    # Bounds inside the plant's pass every other check: only the embedded copy can tell.
    edit(model, lambda d: d["bounds"].update(u_max=[80.0]))
    refused(model, "'bounds.u_max'", "got [80.0]", "[100.0], the value embedded in p1000.onnx's metadata_props")
    edit(model, lambda d: (d["bounds"].update(u_max=[100.0]), d["training"].update(seed=7)))
    refused(model, "'training.seed'", "got 7")


def test_sidecar_only_keys_may_differ(model: Path):
    edit(model, lambda d: (d.update(created="2030-01-01T00:00:00+00:00"), d["training"].update(duration_s=99.0)))
    open_verified_session(load_manifest(model))


def test_a_model_without_its_embedded_manifest_is_refused(model: Path):
    import onnx
    from neuroctl.runtime.manifest import sha256_file

    m = onnx.load(str(model))
    del m.metadata_props[:]
    onnx.save(m, str(model))
    edit(model, lambda d: d.update(sha256=sha256_file(model)))
    refused(model, "'neuroctl.manifest'", "embed_manifest")


def test_embedding_again_restores_agreement_and_is_idempotent(model: Path):
    from neuroctl.trainer.embed_manifest import embed

    edit(model, lambda d: d["bounds"].update(u_max=[80.0]))
    old, new = embed(model)
    assert old != new
    assert embed(model) == (new, new)  # the same manifest gives the same bytes
    m = load_manifest(model)
    open_verified_session(m)
    assert m.u_max.tolist() == [80.0]
