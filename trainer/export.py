"""Export a trained torch policy to one ONNX file plus its manifest (docs/manifest.md).

Shared by imitation learning and DDPG, so that every model the runtime meets is made the same
way: engineering units in and out (normalisation inside the graph), a float32 window input
``[batch, window, width]``, and a manifest that says everything the runtime must not guess,
written beside the file and embedded in its ``metadata_props``.
The export is checked against torch on random windows before the files are written.
"""

from __future__ import annotations

import datetime as dt
import io
import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from neuroctl.runtime.action import check_action_kind
from neuroctl.runtime.features import FeatureSpec

# The runtime is the reader of what we write: share its layout, names and hashing, not a copy of them.
from neuroctl.runtime.manifest import (  # noqa: F401 (re-exported)
    MANIFEST_FORMAT,
    embedded_metadata,
    manifest_data,
    manifest_path_for,
    parse_manifest,
    sha256_file,
)
from neuroctl.runtime.plant_spec import PlantSpec
from neuroctl.trainer.embed_manifest import with_metadata

OPSET = 17
INPUT_NAME, OUTPUT_NAME = "features", "action"


@dataclass
class ExportRecord:
    """What the manifest says about how the model was made (free-form ``training`` section)."""

    algorithm: str
    command: str
    seed: int
    duration_s: float
    device: str = "cpu"
    arch: str | None = None
    datasets: list[dict[str, Any]] = field(default_factory=list)
    hyperparameters: dict[str, Any] = field(default_factory=dict)
    metrics: dict[str, Any] = field(default_factory=dict)


def export_policy(
    policy: torch.nn.Module,
    out: str | Path,
    *,
    plant: PlantSpec,
    features: FeatureSpec,
    action_kind: str,
    record: ExportRecord,
    normalisation: str,
    u_min: np.ndarray | None = None,
    u_max: np.ndarray | None = None,
    du_max: np.ndarray | None = None,
    parity_samples: np.ndarray | None = None,
    tolerance: float = 1e-5,
) -> Path:
    """Write ``out`` (.onnx) and its manifest; return the manifest path.

    ``parity_samples`` are representative windows (N, window, width); random windows around them
    are also checked, so the parity test covers the operating range and not only zeros.
    """
    check_action_kind(action_kind)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    policy = policy.to("cpu").eval()
    example = torch.zeros(2, features.window, features.width)
    buf = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        # The TorchScript exporter: small graphs, no onnxscript dependency, ~1 s.
        torch.onnx.export(
            policy, (example,), buf, input_names=[INPUT_NAME], output_names=[OUTPUT_NAME],
            opset_version=OPSET, dynamic_axes={INPUT_NAME: {0: "batch"}, OUTPUT_NAME: {0: "batch"}},
            dynamo=False,
        )

    manifest = build_manifest(out, plant=plant, features=features, action_kind=action_kind, record=record,
                              normalisation=normalisation, u_min=u_min, u_max=u_max, du_max=du_max)
    write_model(out, buf.getvalue(), manifest)
    check_parity(policy, out, features, parity_samples, tolerance)
    return write_sidecar(out, manifest)


def build_manifest(out: Path, *, plant: PlantSpec, features: FeatureSpec, action_kind: str, record: ExportRecord,
                   normalisation: str, u_min=None, u_max=None, du_max=None, state: dict | None = None) -> dict:
    """The manifest of the model file ``out`` (sha256 still empty); ``state``: ``onnx.state`` of a stateful graph."""
    manifest = manifest_data(
        name=out.stem, model_file=out.name, plant=plant, opset=OPSET, input_name=INPUT_NAME,
        output_name=OUTPUT_NAME, features=features, action_kind=action_kind,
        u_min=plant.u_min if u_min is None else u_min, u_max=plant.u_max if u_max is None else u_max,
        du_max=plant.du_max if du_max is None else du_max, normalisation=normalisation,
        training={k: v for k, v in record.__dict__.items() if v is not None},
        created=dt.datetime.now(dt.timezone.utc).replace(microsecond=0).isoformat(), neuroctl_version=_version(),
    )
    if state is not None:
        manifest["onnx"]["state"] = state
    return manifest


def write_model(out: Path, onnx_bytes: bytes, manifest: dict) -> None:
    """The ONNX file, describing itself: the manifest (less its sidecar-only keys) in metadata_props."""
    out.write_bytes(with_metadata(onnx_bytes, embedded_metadata(manifest)))


def write_sidecar(out: Path, manifest: dict) -> Path:
    """The manifest beside ``out``, with the sha256 of the file as written; returns its path."""
    manifest["sha256"] = sha256_file(out)
    mpath = manifest_path_for(out)
    parse_manifest(manifest, mpath)  # what we write is what the runtime reads
    mpath.write_text(json.dumps(manifest, indent=2) + "\n")
    return mpath


def check_parity(
    policy: torch.nn.Module, onnx_path: Path, features: FeatureSpec,
    samples: np.ndarray | None = None, tolerance: float = 1e-5, n_random: int = 256, seed: int = 0,
) -> float:
    """Max abs difference between torch and onnxruntime on random windows; raise if > tolerance.

    The tolerance is relative to the output's scale, 1 + the largest |output| of the check per
    output: outputs are in engineering units (up to 100 here), float32 keeps about 7 significant
    digits, and its rounding follows the size of the values in the graph, not of one sample's
    output (a du near zero computed from inputs near 100 still carries their rounding).
    """
    import onnxruntime as ort

    rng = np.random.default_rng(seed)
    if samples is None or len(samples) == 0:
        x = rng.normal(size=(n_random, features.window, features.width))
    else:
        picks = samples[rng.integers(0, len(samples), n_random)]
        scale = np.std(samples, axis=(0, 1), keepdims=True) + 1e-3
        x = picks + 0.1 * scale * rng.normal(size=picks.shape)
    x = x.astype(np.float32)
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    sess = ort.InferenceSession(str(onnx_path), opts, providers=["CPUExecutionProvider"])
    got = sess.run(None, {INPUT_NAME: x})[0]
    with torch.no_grad():
        want = policy(torch.from_numpy(x)).numpy()
    err = float(np.max(np.abs(got - want) / (1.0 + np.max(np.abs(want), axis=0))))
    if not err <= tolerance:
        raise RuntimeError(f"ONNX export of {onnx_path.name} disagrees with torch: {err:.3g} > {tolerance}")
    return err


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("neuroctl")
    except Exception:  # noqa: BLE001 - running from a source tree without installation
        return "0+source"
