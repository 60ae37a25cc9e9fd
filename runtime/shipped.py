"""The models and deploy examples that ship inside the package, found by name.

The repo's ``exported_models/`` and ``examples/`` folders install as the data packages
``neuroctl.exported_models`` and ``neuroctl.examples`` (pyproject's package-dir), so an edge
device that installed only the wheel has a model and a deploy file to start from:

    shipped_model_path("siso_ddpg")   # .../neuroctl/exported_models/siso_ddpg.onnx
    resolve_model("siso_ddpg")        # the same; a path (anything with / or .onnx) is returned as is

A shipped model is named by its file stem.  Nothing here imports anything but the standard library.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

MODELS_PACKAGE = "neuroctl.exported_models"
EXAMPLES_PACKAGE = "neuroctl.examples"


def _folder(package: str) -> Path | None:
    try:
        root = resources.files(package)
    except ModuleNotFoundError:  # a build without the data folders
        return None
    path = Path(str(root))
    return path if path.is_dir() else None


def models_dir() -> Path | None:
    return _folder(MODELS_PACKAGE)


def examples_dir() -> Path | None:
    return _folder(EXAMPLES_PACKAGE)


def shipped_models() -> list[Path]:
    """The shipped .onnx files that have a manifest beside them, sorted by name."""
    folder = models_dir()
    if folder is None:
        return []
    return sorted(p for p in folder.glob("*.onnx") if p.with_name(p.stem + ".manifest.json").is_file())


def shipped_model_names() -> list[str]:
    return [p.stem for p in shipped_models()]


def shipped_examples() -> list[Path]:
    folder = examples_dir()
    return [] if folder is None else sorted(folder.glob("*.yaml"))


def is_model_name(value: str) -> bool:
    """A bare name like ``siso_ddpg`` (no folder, no suffix) names a shipped model; anything else is a path."""
    return bool(value) and "/" not in value and "\\" not in value and "." not in value


def shipped_model_path(name: str) -> Path | None:
    for p in shipped_models():
        if p.stem == name:
            return p
    return None


def resolve_model(value: str) -> Path | None:
    """A shipped model's path for a bare name (``None`` if no such model); otherwise ``Path(value)``."""
    if is_model_name(value):
        return shipped_model_path(value)
    return Path(value)
