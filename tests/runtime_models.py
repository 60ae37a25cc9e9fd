"""Tiny real ONNX models for the runtime tests, exported once per test process with torch.

Each model is an affine map of the window's last row (so a test can predict its output exactly),
optionally returning NaN when one feature exceeds a threshold (to drive the NaN fallback).  Files
are made with ``trainer.export.export_policy``, the exporter every trained model goes through.
"""

from __future__ import annotations

import functools
import shutil
import tempfile
from pathlib import Path

import numpy as np
import torch
from neuroctl.runtime.features import FeatureSpec
from neuroctl.runtime.plant_spec import load_plant_spec
from neuroctl.trainer.export import ExportRecord, export_policy

torch.set_num_threads(1)  # 2 cores shared by several engineers; tiny graphs gain nothing from threads

_DIR = Path(tempfile.mkdtemp(prefix="neuroctl-runtime-models-"))


class LastRowAffine(torch.nn.Module):
    """u = W @ x[-1] + b; NaN where x[-1][nan_col] > nan_above (when set)."""

    def __init__(self, weights, bias, nan_col: int | None = None, nan_above: float | None = None) -> None:
        super().__init__()
        self.register_buffer("w", torch.tensor(np.asarray(weights, np.float32)))
        self.register_buffer("b", torch.tensor(np.asarray(bias, np.float32)))
        self.nan_col, self.nan_above = nan_col, nan_above

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        last = x[:, -1, :]
        out = last @ self.w.T + self.b
        if self.nan_col is not None:
            trigger = last[:, self.nan_col:self.nan_col + 1] > self.nan_above
            out = torch.where(trigger, torch.full_like(out, float("nan")), out)
        return out


@functools.cache
def model(name: str, *, weights: tuple, bias: tuple, signals: tuple = ("u_prev", "y", "y_sp"), window: int = 3,
          action_kind: str = "absolute", plant: str = "siso", e_int_limit: float | None = None,
          nan_col: int | None = None, nan_above: float | None = None) -> Path:
    """Export (once) and return the .onnx path; its manifest lies beside it."""
    spec = load_plant_spec(plant)
    fs = FeatureSpec(signals, window, spec.n_u, spec.n_y, spec.ts, e_int_limit)
    out = _DIR / f"{name}.onnx"
    export_policy(
        LastRowAffine(weights, bias, nan_col, nan_above), out, plant=spec, features=fs, action_kind=action_kind,
        record=ExportRecord(algorithm="test", command="pytest", seed=0, duration_s=0.0),
        normalisation="none: engineering units throughout",
    )
    return out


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
