"""The controllers ``eval`` and the results scripts compare: the MPC teacher or a shipped ONNX model."""

from __future__ import annotations


def model_path(model: str):
    """``--model``'s value as a path: a shipped model's name (neuroctl models) or a path as given."""
    from pathlib import Path

    from neuroctl.runtime.shipped import is_model_name, shipped_model_names, shipped_model_path
    from neuroctl.runtime.yamlconf import UserError

    if not is_model_name(model):
        return Path(model)
    path = shipped_model_path(model)
    if path is None:
        raise UserError(f"--model {model!r}: no shipped model of that name (shipped: "
                        + ", ".join(shipped_model_names()) + "); a path to your own needs its .onnx suffix")
    return path


def make_controller(model: str, spec):
    """The MPC teacher or an ONNX model in the runtime's controller core; both take reset/update."""
    from neuroctl.runtime.yamlconf import UserError

    if model == "mpc":
        from neuroctl.trainer.mpc import MPC

        return MPC(spec).setup()
    path = model_path(model)
    if path.suffix != ".onnx" and not path.name.endswith(".manifest.json"):
        raise UserError(f"--model {model!r}: expected 'mpc', a shipped model's name or a path to an .onnx model")
    if not path.exists():
        raise UserError(f"--model {model!r}: no such file")
    manifest = path.with_name(path.name[:-len(".onnx")] + ".manifest.json") if path.suffix == ".onnx" else path
    if not manifest.exists():
        raise UserError(f"--model {model!r}: its manifest {manifest.name} is missing beside it "
                        "(export writes both; see docs/manifest.md)")
    from neuroctl.runtime.controller import ControllerCore

    # ControllerCore.from_manifest raises ConfigError (a UserError) for a bad manifest, a sha256
    # mismatch, an unreadable graph or another plant than the manifest's.
    return ControllerCore.from_manifest(path, plant_spec=spec)
