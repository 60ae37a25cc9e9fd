"""Load and verify a model manifest (docs/manifest.md, ``neuroctl.manifest/1``) and its ONNX file.

The manifest is the whole contract between whoever made the model and the runtime, so nothing is
guessed and nothing is ignored: every key is type-checked, unknown keys are rejected, the ONNX
file's sha256 must match, and the graph's input/output names, element type and shapes must be the
ones the manifest promises.  Errors are ``ConfigError`` naming the manifest file, the key, the
value found and what was expected.

Only onnxruntime reads the graph: its session gives the inputs and outputs with their shapes and
element types, and the model metadata (the embedded manifest, opset included, which must equal
the sidecar); one trial inference settles symbolic dimensions.  The session is built from the
hashed bytes, so a graph that keeps tensors in external files cannot load and is refused.  The
``onnx`` package is a training-side dependency that an edge device does not have.

The ONNX file also carries its manifest in ``metadata_props`` (``embedded_metadata`` says which
keys), so a model file describes itself without its sidecar; the runtime refuses a pair that
disagrees.  What changes from one run of the same training command to the next (the file's own
hash, the creation time, wall-clock durations, host figures) stays in the sidecar only, so
retraining still reproduces the ONNX file byte for byte.

    manifest = load_manifest("exported_models/siso_ddpg.onnx")     # or the .manifest.json path
    session = open_verified_session(manifest)                      # sha256 + graph checks
    check_against_plant(manifest, plant_spec)                      # optional: name, ts, sizes, bounds
"""

from __future__ import annotations

import hashlib
import json
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from neuroctl.runtime.action import ACTION_KINDS
from neuroctl.runtime.features import SIGNALS, FeatureSpec
from neuroctl.runtime.limits import bounds_problem
from neuroctl.runtime.yamlconf import ConfigError, Section, load_json

if TYPE_CHECKING:  # only for type hints: the runtime never needs a plant description
    import onnxruntime
    from neuroctl.runtime.plant_spec import PlantSpec

MANIFEST_FORMAT = "neuroctl.manifest/1"
MANIFEST_SUFFIX = ".manifest.json"
MIN_OPSET = 17
TOP_KEYS = (
    "format", "name", "model_file", "sha256", "plant", "onnx", "features", "action", "bounds",
    "normalisation", "training", "created", "neuroctl_version",
)
PLANT_KEYS = ("name", "ts", "n_u", "n_y", "inputs", "outputs")
ONNX_KEYS = ("opset", "input", "output", "dtype", "state")
STATE_KEYS = ("tensors", "prime_steps")
STATE_TENSOR_KEYS = ("input", "output", "shape")
FEATURE_KEYS = ("signals", "window", "width", "e_int_limit")
BOUND_KEYS = ("u_min", "u_max", "du_max")
# metadata_props keys (ONNX: string -> string).  Every key we write starts with "neuroctl".
META_FORMAT_KEY = "neuroctl.format"
META_MANIFEST_KEY = "neuroctl.manifest"
META_PREFIX = "neuroctl"
# Sidecar-only keys (dotted paths): the sha256 cannot be inside the file it hashes, and the rest
# differ between two otherwise identical runs.
SIDECAR_ONLY = ("sha256", "created", "training.duration_s", "training.duration_note", "training.metrics")
_SHA256 = re.compile(r"^[0-9a-f]{64}$")
# Relative tolerance when comparing sample times and bounds written as decimal floats in JSON/YAML.
_TOL = 1e-9


@dataclass(frozen=True)
class StateTensor:
    """One recurrent state of a stateful graph: fed as ``input``, its next value read from ``output``."""

    input: str
    output: str
    shape: tuple[int, ...]


@dataclass(frozen=True)
class Manifest:
    """A validated manifest; ``model_path`` is resolved against the manifest's folder."""

    path: Path
    name: str
    model_path: Path
    sha256: str
    plant_name: str
    ts: float
    n_u: int
    n_y: int
    inputs: tuple[str, ...] | None
    outputs: tuple[str, ...] | None
    opset: int
    input_name: str
    output_name: str
    dtype: str
    features: FeatureSpec
    action_kind: str
    u_min: np.ndarray
    u_max: np.ndarray
    du_max: np.ndarray
    normalisation: dict[str, Any]
    training: dict[str, Any]
    created: str | None = None
    neuroctl_version: str | None = None
    state: tuple[StateTensor, ...] = ()   # recurrent state carried between samples (stateful graphs)
    state_prime_steps: int = 0            # extra runs on the first window after a reset
    raw: dict[str, Any] = field(default_factory=dict, repr=False)

    def error(self, key: str, value: Any, expected: str) -> ConfigError:
        return ConfigError(self.path, key, value, expected)


def manifest_data(*, name: str, model_file: str, plant: PlantSpec, opset: int, input_name: str,
                  output_name: str, features: FeatureSpec, action_kind: str, u_min, u_max, du_max,
                  normalisation: str, training: dict[str, Any], created: str | None,
                  neuroctl_version: str | None, sha256: str = "") -> dict[str, Any]:
    """A manifest as the exporter writes it: the layout ``parse_manifest`` reads (docs/manifest.md).

    ``sha256`` is filled in once the ONNX file (with this manifest embedded) is written.
    """
    return {
        "format": MANIFEST_FORMAT,
        "name": name,
        "model_file": model_file,
        "sha256": sha256,
        "plant": {"name": plant.name, "ts": plant.ts, "n_u": plant.n_u, "n_y": plant.n_y,
                  "inputs": list(plant.inputs), "outputs": list(plant.outputs)},
        "onnx": {"opset": opset, "input": input_name, "output": output_name, "dtype": "float32"},
        "features": features.to_dict(),
        "action": {"kind": action_kind},
        "bounds": {"u_min": np.asarray(u_min, float).tolist(), "u_max": np.asarray(u_max, float).tolist(),
                   "du_max": np.asarray(du_max, float).tolist()},
        "normalisation": {"inside_model": True, "description": normalisation},
        "training": training,
        "created": created,
        "neuroctl_version": neuroctl_version,
    }


def manifest_path_for(path: str | Path) -> Path:
    """``NAME.onnx`` -> ``NAME.manifest.json`` beside it; a manifest path is returned unchanged."""
    p = Path(path)
    if p.name.endswith(MANIFEST_SUFFIX) or p.suffix == ".json":
        return p
    return p.with_name(p.stem + MANIFEST_SUFFIX)


def sha256_file(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def load_manifest(path: str | Path) -> Manifest:
    """Read and validate the manifest of ``path`` (an .onnx file or its .manifest.json).

    Checks the manifest on its own; ``open_verified_session`` checks it against the ONNX file.
    """
    mpath = manifest_path_for(path)
    return parse_manifest(load_json(mpath, what="manifest file"), mpath)


def parse_manifest(data: dict[str, Any], path: str | Path) -> Manifest:
    path = Path(path)
    top = Section(data, path)
    top.unknown_keys(TOP_KEYS)
    fmt = top.get_str("format")
    if fmt != MANIFEST_FORMAT:
        raise top.error("format", fmt, f"exactly '{MANIFEST_FORMAT}'")
    name = _nonempty_str(top, "name")
    model_file = _nonempty_str(top, "model_file")
    if Path(model_file).is_absolute():
        raise top.error("model_file", model_file, "a file name relative to the manifest's folder")
    sha = top.get_str("sha256")
    if not _SHA256.match(sha):
        raise top.error("sha256", sha, "64 lowercase hex digits (sha256 of the ONNX file)")

    plant = _section(top, "plant")
    plant.unknown_keys(PLANT_KEYS)
    plant_name = _nonempty_str(plant, "name")
    ts = plant.get_float("ts", positive=True)
    n_u = plant.get_int("n_u", min=1)
    n_y = plant.get_int("n_y", min=1)
    inputs = _names(plant, "inputs", n_u)
    outputs = _names(plant, "outputs", n_y)

    onnx = _section(top, "onnx")
    onnx.unknown_keys(ONNX_KEYS)
    opset = onnx.get_int("opset", min=MIN_OPSET)
    input_name = _nonempty_str(onnx, "input")
    output_name = _nonempty_str(onnx, "output")
    dtype = onnx.get_str("dtype", choices=("float32",))
    state, prime_steps = _state(onnx, (input_name, output_name))

    feats = _section(top, "features")
    feats.unknown_keys(FEATURE_KEYS)
    signals = feats.raw("signals")
    if (not isinstance(signals, list) or not signals or any(s not in SIGNALS for s in signals)
            or len(set(signals)) != len(signals)):
        raise feats.error("signals", signals, "a non-empty list of distinct signals from " + ", ".join(SIGNALS))
    window = feats.get_int("window", min=1)
    e_int_limit = None
    if "e_int" in signals or feats.has("e_int_limit"):
        e_int_limit = feats.get_float("e_int_limit", positive=True)
    spec = FeatureSpec(tuple(signals), window, n_u, n_y, ts, e_int_limit)
    width = feats.get_int("width", min=1)
    if width != spec.width:
        raise feats.error("width", width, f"{spec.width}, the sum of the signal widths (n_u={n_u}, n_y={n_y})")

    action = _section(top, "action")
    action.unknown_keys(("kind",))
    action_kind = action.get_str("kind", choices=ACTION_KINDS)

    bounds = _section(top, "bounds")
    bounds.unknown_keys(BOUND_KEYS)
    u_min = np.array(_vector(bounds, "u_min", n_u))
    u_max = np.array(_vector(bounds, "u_max", n_u))
    du_max = np.array(_vector(bounds, "du_max", n_u))
    problem = bounds_problem(u_min, u_max, du_max)
    if problem:
        raise bounds.error(*problem)

    norm = _section(top, "normalisation")
    norm.unknown_keys(("inside_model", "description"))
    if norm.raw("inside_model") is not True:
        raise norm.error("inside_model", norm.raw("inside_model"), "true (the runtime never scales anything)")
    if norm.has("description"):
        norm.get_str("description")
    training = top.raw("training")
    if not isinstance(training, dict):
        raise top.error("training", training, "an object recording how the model was made")
    created = top.get_str("created") if top.has("created") else None
    version = top.get_str("neuroctl_version") if top.has("neuroctl_version") else None

    return Manifest(
        path=path, name=name, model_path=path.parent / model_file, sha256=sha, plant_name=plant_name,
        ts=ts, n_u=n_u, n_y=n_y, inputs=inputs, outputs=outputs, opset=opset, input_name=input_name,
        output_name=output_name, dtype=dtype, features=spec, action_kind=action_kind, u_min=u_min,
        u_max=u_max, du_max=du_max, normalisation=dict(norm.data), training=training, created=created,
        neuroctl_version=version, state=state, state_prime_steps=prime_steps, raw=data,
    )


def _state(onnx: Section, taken: tuple[str, str]) -> tuple[tuple[StateTensor, ...], int]:
    """``onnx.state``: the recurrent tensors of a stateful graph (docs/manifest.md, "Stateful models")."""
    if not onnx.has("state"):
        return (), 0
    sec = onnx.section("state")
    sec.unknown_keys(STATE_KEYS)
    raw = sec.raw("tensors")
    if not isinstance(raw, list) or not raw:
        raise sec.error("tensors", raw, "a non-empty list of {input, output, shape}")
    tensors, names = [], set(taken)
    for i, item in enumerate(raw):
        key = f"tensors[{i}]"
        if not isinstance(item, dict) or set(item) != set(STATE_TENSOR_KEYS):
            raise sec.error(key, item, "an object with exactly the keys input, output, shape")
        inp, out, shape = item["input"], item["output"], item["shape"]
        for what, name in (("input", inp), ("output", out)):
            if not isinstance(name, str) or not name.strip() or name in names:
                raise sec.error(f"{key}.{what}", name, "a tensor name used once in the graph's inputs and outputs")
            names.add(name)
        if (not isinstance(shape, list) or not shape or len(shape) > 4
                or not all(isinstance(d, int) and not isinstance(d, bool) and 1 <= d <= 4096 for d in shape)):
            raise sec.error(f"{key}.shape", shape, "a list of 1 to 4 positive integer dimensions (at most 4096 each)")
        tensors.append(StateTensor(inp, out, tuple(shape)))
    prime = sec.get_int("prime_steps", min=0) if sec.has("prime_steps") else 0
    return tuple(tensors), prime


def _section(top: Section, key: str) -> Section:
    # Section.section() treats a missing mapping as empty; in a manifest every section is required.
    top.raw(key)
    return top.section(key)


def _nonempty_str(section: Section, key: str) -> str:
    value = section.get_str(key)
    if not value.strip():
        raise section.error(key, value, "a non-empty string")
    return value


def _names(section: Section, key: str, n: int) -> tuple[str, ...] | None:
    if not section.has(key):
        return None
    value = section.raw(key)
    if not isinstance(value, list) or len(value) != n or not all(isinstance(v, str) for v in value):
        raise section.error(key, value, f"a list of {n} signal names")
    return tuple(value)


def _vector(section: Section, key: str, n: int) -> list[float]:
    # Section.get_vector broadcasts a bare number; the manifest says "lists of n_u numbers".
    value = section.raw(key)
    if not isinstance(value, list):
        raise section.error(key, value, f"a list of {n} numbers")
    return section.get_vector(key, n)


# --- the ONNX file ---------------------------------------------------------------------------


def read_model_bytes(manifest: Manifest) -> bytes:
    """The ONNX file's bytes, unchecked; a missing or unreadable file is a ``ConfigError``."""
    try:
        return manifest.model_path.read_bytes()
    except OSError as exc:
        raise manifest.error("model_file", manifest.model_path.name,
                             f"an ONNX file beside the manifest ({manifest.model_path}: {exc.strerror})") from None


def verify_model_file(manifest: Manifest) -> bytes:
    """The ONNX file's bytes, after checking that it exists and has the manifest's sha256."""
    key = "model_file"
    try:
        blob = manifest.model_path.read_bytes()
    except OSError as exc:
        raise manifest.error(key, manifest.model_path.name,
                             f"an ONNX file beside the manifest ({manifest.model_path}: {exc.strerror})") from None
    digest = hashlib.sha256(blob).hexdigest()
    if digest != manifest.sha256:
        raise manifest.error("sha256", manifest.sha256,
                             f"the sha256 of {manifest.model_path.name}, which is {digest} "
                             "(the model file was changed or replaced; re-export it or fix the manifest)")
    return blob


def open_verified_session(manifest: Manifest, *, intra_op_threads: int = 1,
                          verify_blob: Callable[[Manifest, bytes], None] | None = None,
                          ) -> onnxruntime.InferenceSession:
    """An onnxruntime session on the verified file whose inputs/outputs match the manifest.

    ``verify_blob(manifest, onnx_bytes)`` may refuse the model (raise ``ConfigError``) before
    onnxruntime sees it: the deploy file's signature check (runtime/trust.py) runs on the very
    bytes the session is made from.

    One intra-op thread: the graphs are tiny, so threads cost more in wake-ups than they save, and
    an edge device runs other work beside us.
    """
    import onnxruntime as ort

    blob = verify_model_file(manifest)
    if verify_blob is not None:
        verify_blob(manifest, blob)
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = intra_op_threads
    opts.inter_op_num_threads = 1
    opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    opts.log_severity_level = 3  # warnings about unused initialisers are not the operator's business
    try:
        # From the bytes we hashed, so the graph run is the graph verified (no re-read race).
        sess = ort.InferenceSession(blob, opts, providers=["CPUExecutionProvider"])
    except Exception as exc:  # noqa: BLE001 - onnxruntime raises several unrelated types
        raise manifest.error("model_file", manifest.model_path.name,
                             "a self-contained graph onnxruntime can load (no external data) "
                             f"({type(exc).__name__}: {str(exc)[:200]})") from None
    check_session_io(manifest, sess)
    check_embedded_manifest(manifest, sess.get_modelmeta().custom_metadata_map)
    return sess


def embedded_manifest(data: dict[str, Any]) -> dict[str, Any]:
    """The part of a manifest that is embedded in the ONNX file: all but ``SIDECAR_ONLY``."""
    out = json.loads(json.dumps(data))  # a deep copy that also proves it is plain JSON
    for dotted in SIDECAR_ONLY:
        *parents, last = dotted.split(".")
        d = out
        for p in parents:
            d = d.get(p) if isinstance(d, dict) else None
        if isinstance(d, dict):
            d.pop(last, None)
    return out


def embedded_metadata(data: dict[str, Any]) -> dict[str, str]:
    """The ``metadata_props`` entries a model file carries for manifest ``data`` (canonical JSON)."""
    return {META_FORMAT_KEY: MANIFEST_FORMAT,
            META_MANIFEST_KEY: json.dumps(embedded_manifest(data), sort_keys=True, separators=(",", ":"))}


def check_embedded_manifest(manifest: Manifest, props: dict[str, str]) -> None:
    """The manifest embedded in the graph's ``metadata_props`` must equal the sidecar's (but ``SIDECAR_ONLY``)."""
    where = f"{manifest.model_path.name}'s metadata_props"
    fmt = props.get(META_FORMAT_KEY)
    text = props.get(META_MANIFEST_KEY)
    if text is None or fmt is None:
        raise manifest.error("<embedded manifest>", "<missing>",
                             f"keys '{META_FORMAT_KEY}' and '{META_MANIFEST_KEY}' in {where} (an export from "
                             "before models carried their manifest: re-export it, or embed it with "
                             "'python -m neuroctl.trainer.embed_manifest MODEL.onnx')")
    if fmt != MANIFEST_FORMAT:
        raise manifest.error("format", manifest.raw.get("format"), f"'{fmt}', the format in {where}")
    try:
        inside = json.loads(text)
    except json.JSONDecodeError as exc:
        raise manifest.error("<embedded manifest>", text[:60], f"valid JSON in {where} ({exc.msg})") from None
    key, ours, theirs = _first_difference(embedded_manifest(manifest.raw), inside)
    if key is not None:
        raise manifest.error(key, ours, f"{_short(theirs)}, the value embedded in {where} (the sidecar and the "
                                        "model disagree: one of them was edited or replaced)")


def _first_difference(a: Any, b: Any, path: str = "") -> tuple[str | None, Any, Any]:
    """The dotted path of the first value that differs between two JSON trees, with both values."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            sub = f"{path}.{k}" if path else k
            if k not in a or k not in b:
                return sub, a.get(k, "<missing>"), b.get(k, "<missing>")
            found = _first_difference(a[k], b[k], sub)
            if found[0] is not None:
                return found
        return None, None, None
    if a != b:
        return path or "<top level>", a, b
    return None, None, None


def _short(value: Any) -> str:
    text = json.dumps(value)
    return text if len(text) <= 80 else text[:77] + "..."


def check_session_io(manifest: Manifest, sess: onnxruntime.InferenceSession) -> None:
    """Names, element type and shapes of the graph against the manifest, then one trial inference."""
    fs = manifest.features
    ins, outs = sess.get_inputs(), sess.get_outputs()
    want_in = [manifest.input_name] + [s.input for s in manifest.state]
    want_out = [manifest.output_name] + [s.output for s in manifest.state]
    what = "inputs" if not manifest.state else "inputs (the features, then onnx.state's inputs)"
    if sorted(i.name for i in ins) != sorted(want_in):
        key = "onnx.input" if not manifest.state else "onnx.state"
        raise manifest.error(key, want_in if manifest.state else manifest.input_name,
                             f"the graph's {what}; the graph has inputs {[i.name for i in ins]}")
    if sorted(o.name for o in outs) != sorted(want_out):
        key = "onnx.output" if not manifest.state else "onnx.state"
        raise manifest.error(key, want_out if manifest.state else manifest.output_name,
                             f"the graph's outputs; the graph has outputs {[o.name for o in outs]}")
    by_name = {a.name: a for a in [*ins, *outs]}
    for arg in by_name.values():
        if arg.type != "tensor(float)":
            raise manifest.error("onnx.dtype", manifest.dtype, f"the element type of '{arg.name}', which is {arg.type}")
    _check_shape(manifest, "features.window/width", by_name[manifest.input_name].shape, [fs.window, fs.width],
                 "input")
    _check_shape(manifest, "plant.n_u", by_name[manifest.output_name].shape, [manifest.n_u], "output")
    for i, st in enumerate(manifest.state):
        for name in (st.input, st.output):
            shape = by_name[name].shape
            if len(shape) != len(st.shape) or any(isinstance(d, int) and d != w for d, w in zip(shape, st.shape)):
                raise manifest.error(f"onnx.state.tensors[{i}].shape", list(st.shape),
                                     f"the shape of the graph's '{name}', which is {shape}")
    # Symbolic dimensions (allowed) are only settled by running the graph once.
    feed = {manifest.input_name: np.zeros((1, fs.window, fs.width), np.float32)}
    feed.update({st.input: np.zeros(st.shape, np.float32) for st in manifest.state})
    try:
        got = sess.run(want_out, feed)
    except Exception as exc:  # noqa: BLE001
        raise manifest.error("features", manifest.raw.get("features"),
                             f"a window the graph accepts ({type(exc).__name__}: {str(exc)[:200]})") from None
    if got[0].dtype != np.float32 or got[0].shape != (1, manifest.n_u):
        raise manifest.error("plant.n_u", manifest.n_u,
                             f"an output of shape [1, {manifest.n_u}] float32 for batch 1; "
                             f"got {list(got[0].shape)} {got[0].dtype}")
    for i, (st, value) in enumerate(zip(manifest.state, got[1:])):
        if value.shape != st.shape:
            raise manifest.error(f"onnx.state.tensors[{i}].shape", list(st.shape),
                                 f"the shape of the graph's '{st.output}' when run, which is {list(value.shape)}")


def _check_shape(manifest: Manifest, key: str, shape: list, want: list[int], which: str) -> None:
    if len(shape) != len(want) + 1:
        raise manifest.error(key, want, f"the graph's {which} shape [batch, {', '.join(map(str, want))}]; "
                                        f"the graph has {shape}")
    batch = shape[0]
    if isinstance(batch, int) and batch not in (1, -1):
        raise manifest.error(key, want, f"a batch dimension of 1 or dynamic in the graph's {which}; got {shape}")
    for dim, w in zip(shape[1:], want):
        if isinstance(dim, int) and dim >= 0 and dim != w:
            raise manifest.error(key, want, f"the graph's {which} shape [batch, {', '.join(map(str, want))}]; "
                                            f"the graph has {shape}")


# --- the plant -------------------------------------------------------------------------------


def check_against_plant(manifest: Manifest, plant: PlantSpec) -> None:
    """Refuse a model made for another plant: name, sample time, sizes, and bounds inside the plant's."""
    where = f"the plant '{plant.name}' ({plant.source or 'plant description'})"
    if manifest.plant_name != plant.name:
        raise manifest.error("plant.name", manifest.plant_name, f"'{plant.name}', {where}")
    if not _close(manifest.ts, plant.ts):
        raise manifest.error("plant.ts", manifest.ts, f"{plant.ts}, the sample time of {where}")
    if manifest.n_u != plant.n_u:
        raise manifest.error("plant.n_u", manifest.n_u, f"{plant.n_u}, the number of inputs of {where}")
    if manifest.n_y != plant.n_y:
        raise manifest.error("plant.n_y", manifest.n_y, f"{plant.n_y}, the number of outputs of {where}")
    # The manifest's bounds are hard limits the runtime enforces; beyond the actuator's range they
    # would promise moves the plant cannot make.
    tol = _TOL * (1.0 + np.abs(plant.u_max - plant.u_min))
    checks = (("u_min", manifest.u_min < plant.u_min - tol, ">=", plant.u_min, "input bounds"),
              ("u_max", manifest.u_max > plant.u_max + tol, "<=", plant.u_max, "input bounds"),
              ("du_max", manifest.du_max > plant.du_max + tol, "<=", plant.du_max, "rate limit"))
    for key, bad, op, limit, what in checks:
        if np.any(bad):
            value = getattr(manifest, key).tolist()
            raise manifest.error(f"bounds.{key}", value, f"{op} {limit.tolist()}, the {what} of {where}")


def _close(a: float, b: float) -> bool:
    return abs(a - b) <= _TOL * max(1.0, abs(a), abs(b))
