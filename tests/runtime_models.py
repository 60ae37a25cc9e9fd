"""Tiny real ONNX models for the runtime tests, built with ``onnx.helper`` (no torch).

Each model is an affine map of the window's last row (so a test can predict its output exactly),
optionally returning NaN when one feature exceeds a threshold (to drive the NaN fallback).  The
files are what an export writes: the graph with its manifest embedded in ``metadata_props`` and
the sidecar manifest beside it, laid out by ``runtime.manifest.manifest_data``, so the runtime
tests need only the runtime and the ``onnx`` package (the runtime-only environment has both).
"""

from __future__ import annotations

import functools
import json
import shutil
import tempfile
from pathlib import Path

import numpy as np
import onnx
from neuroctl.runtime.features import FeatureSpec
from neuroctl.runtime.manifest import embedded_metadata, manifest_data, manifest_path_for, sha256_file
from neuroctl.runtime.plant_spec import load_plant_spec
from onnx import TensorProto, helper, numpy_helper

OPSET = 17
INPUT_NAME, OUTPUT_NAME = "features", "action"
_DIR = Path(tempfile.mkdtemp(prefix="neuroctl-runtime-models-"))


def last_row_affine(weights, bias, window: int, width: int, nan_col: int | None = None,
                    nan_above: float | None = None) -> onnx.ModelProto:
    """u = W @ x[:, -1] + b; NaN where x[:, -1, nan_col] > nan_above (when set)."""
    w = np.asarray(weights, np.float32)
    b = np.asarray(bias, np.float32)
    inits = [numpy_helper.from_array(np.array(-1, np.int64), "last"),
             numpy_helper.from_array(np.ascontiguousarray(w.T), "wt"), numpy_helper.from_array(b, "b")]
    nodes = [helper.make_node("Gather", [INPUT_NAME, "last"], ["row"], axis=1),   # [batch, width]
             helper.make_node("MatMul", ["row", "wt"], ["wx"]),
             helper.make_node("Add", ["wx", "b"], ["affine" if nan_col is not None else OUTPUT_NAME])]
    if nan_col is not None:
        inits += [numpy_helper.from_array(np.array([nan_col], np.int64), "col"),
                  numpy_helper.from_array(np.array(nan_above, np.float32), "threshold"),
                  numpy_helper.from_array(np.array([np.nan], np.float32), "nan")]
        nodes += [helper.make_node("Gather", ["row", "col"], ["watched"], axis=1),   # [batch, 1]
                  helper.make_node("Greater", ["watched", "threshold"], ["trigger"]),
                  helper.make_node("Where", ["trigger", "nan", "affine"], [OUTPUT_NAME])]
    graph = helper.make_graph(
        nodes, "last_row_affine",
        [helper.make_tensor_value_info(INPUT_NAME, TensorProto.FLOAT, ["batch", window, width])],
        [helper.make_tensor_value_info(OUTPUT_NAME, TensorProto.FLOAT, ["batch", w.shape[0]])], inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)], ir_version=8,
                              producer_name="neuroctl tests")
    onnx.checker.check_model(model, full_check=True)
    return model


def write_model(model: onnx.ModelProto, out: Path, *, plant, features: FeatureSpec, action_kind: str) -> Path:
    """Write ``out`` and its manifest as an export does (manifest embedded, sidecar beside it)."""
    manifest = manifest_data(
        name=out.stem, model_file=out.name, plant=plant, opset=OPSET, input_name=INPUT_NAME,
        output_name=OUTPUT_NAME, features=features, action_kind=action_kind, u_min=plant.u_min,
        u_max=plant.u_max, du_max=plant.du_max, normalisation="none: engineering units throughout",
        training={"algorithm": "test", "command": "pytest", "seed": 0, "duration_s": 0.0},
        created="2026-01-01T00:00:00+00:00", neuroctl_version="0+tests")
    for key, value in sorted(embedded_metadata(manifest).items()):
        model.metadata_props.add(key=key, value=value)
    out.write_bytes(model.SerializeToString())
    manifest["sha256"] = sha256_file(out)
    manifest_path_for(out).write_text(json.dumps(manifest, indent=2) + "\n")
    return out


@functools.cache
def model(name: str, *, weights: tuple, bias: tuple, signals: tuple = ("u_prev", "y", "y_sp"), window: int = 3,
          action_kind: str = "absolute", plant: str = "siso", e_int_limit: float | None = None,
          nan_col: int | None = None, nan_above: float | None = None) -> Path:
    """Build (once) and return the .onnx path; its manifest lies beside it."""
    spec = load_plant_spec(plant)
    fs = FeatureSpec(signals, window, spec.n_u, spec.n_y, spec.ts, e_int_limit)
    graph = last_row_affine(weights, bias, window, fs.width, nan_col, nan_above)
    return write_model(graph, _DIR / f"{name}.onnx", plant=spec, features=fs, action_kind=action_kind)
def copy_model(onnx_path: Path, dest: Path) -> Path:
    """A private copy of a model + manifest in ``dest`` (for tests that edit them)."""
    dest.mkdir(parents=True, exist_ok=True)
    shutil.copy(onnx_path, dest / onnx_path.name)
    manifest = onnx_path.with_name(onnx_path.stem + ".manifest.json")
    shutil.copy(manifest, dest / manifest.name)
    return dest / onnx_path.name


# Models most tests share (columns of the row: u_prev, y, y_sp).
def proportional(gain: float = 1000.0) -> Path:
    """u = gain * (y_sp - y): saturates at once, so bounds and rate limits are what a test sees."""
    return model(f"p{gain:g}", weights=((0.0, -gain, gain),), bias=(0.0,))


def incremental(gain: float = 0.5) -> Path:
    """du = gain * (y_sp - y) with action.kind increment: integral action."""
    return model(f"i{gain:g}", weights=((0.0, -gain, gain),), bias=(0.0,), action_kind="increment")


def nan_above(threshold: float = 50.0) -> Path:
    """u = 0.1 * y_sp + 1, NaN when the measurement y exceeds ``threshold``."""
    return model(f"nan{threshold:g}", weights=((0.0, 0.0, 0.1),), bias=(1.0,), nan_col=1, nan_above=threshold)


def deploy_data(model: Path, **sections) -> dict:
    """A valid deploy file's content for ``model`` (siso, lockstep); keyword args replace whole sections."""
    data = {
        "model": str(model),
        "plant": "siso",
        "transport": {"kind": "memory"},
        "setpoint": {"min": [0.0], "max": [10.0]},
        "fallback": {"mode": "hold", "stale_timeout_s": 5.0},
        "timing": {"mode": "lockstep", "ts": 1.0, "time_scale": 0.01},
        "initial_u": [0.0],
        "status": {"period_s": 0},
        # Freshly made test models have no certificate; tests of the gate pass certify explicitly.
        "certify": {"required": False},
    }
    for key, value in sections.items():
        if value is None:
            data.pop(key, None)
        else:
            data[key] = value
    return data


def write_deploy(folder: Path, model: Path, **sections) -> Path:
    import yaml

    path = folder / "deploy.yaml"
    path.write_text(yaml.safe_dump(deploy_data(model, **sections), sort_keys=False))
    return path
