"""Embed a model's manifest in its ONNX file's ``metadata_props`` (and refresh the sidecar's sha256).

Every export does this (``trainer.export.export_policy``); this module is also a script, so that
models exported before, or a sidecar edited on purpose, can be brought back into agreement:

    python -m neuroctl.trainer.embed_manifest exported_models/*.onnx

For each model it reads ``NAME.manifest.json``, replaces every ``neuroctl*`` entry of the graph's
``metadata_props`` by ``runtime.manifest.embedded_metadata`` of it (other entries are kept),
writes the ONNX file, and writes the sidecar again with the new file's sha256 (nothing else in it
changes).  Re-running it changes nothing: the same manifest gives the same bytes.  The graph
itself is untouched, so the model computes exactly what it computed before.

Only the ``onnx`` package is needed (no torch).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from neuroctl.runtime.manifest import META_PREFIX, embedded_metadata, manifest_path_for, sha256_file


def with_metadata(blob: bytes, props: dict[str, str]) -> bytes:
    """The ONNX model ``blob`` with its ``neuroctl*`` metadata entries replaced by ``props``."""
    import onnx

    model = onnx.load_from_string(blob)
    kept = [(p.key, p.value) for p in model.metadata_props if not p.key.startswith(META_PREFIX)]
    del model.metadata_props[:]
    for key, value in kept + sorted(props.items()):
        model.metadata_props.add(key=key, value=value)
    return model.SerializeToString()


def embed(onnx_path: str | Path) -> tuple[str, str]:
    """Embed the sidecar manifest into ``onnx_path``; return the (old, new) sha256 of the ONNX file."""
    onnx_path = Path(onnx_path)
    mpath = manifest_path_for(onnx_path)
    data = json.loads(mpath.read_text())
    old = sha256_file(onnx_path)
    onnx_path.write_bytes(with_metadata(onnx_path.read_bytes(), embedded_metadata(data)))
    new = sha256_file(onnx_path)
    if data.get("sha256") != new:
        data["sha256"] = new
        mpath.write_text(json.dumps(data, indent=2) + "\n")
    return old, new


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m neuroctl.trainer.embed_manifest", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("models", nargs="+", metavar="MODEL.onnx", help="ONNX files, each with its manifest beside it")
    args = p.parse_args(argv)
    for path in args.models:
        if not Path(path).is_file() or not manifest_path_for(path).is_file():
            print(f"embed_manifest: error: {path}: expected an .onnx file with its manifest beside it",
                  file=sys.stderr)
            return 2
        old, new = embed(path)
        print(f"{path}: sha256 {old[:12]} -> {new[:12]}" + (" (unchanged)" if old == new else ""), file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
