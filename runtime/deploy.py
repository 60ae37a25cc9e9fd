"""The deploy file (``neuroctl run --config deploy.yaml``): what runs on an edge device, validated.

Reference: docs/deploy.md; commented examples: examples/deploy_siso_*.yaml.  In short:

    model: siso_ddpg.onnx          # the ONNX file; its manifest lies beside it
    plant: siso                    # required to run: the manifest is checked against this plant
    trust: {public_keys: [...]}    # optional: only models signed by one of these keys run
    transport: {...}               # handed to runtime.transport.config.transport_from_config
    bounds: {u_min, u_max, du_max} # optional, each only tighter than the manifest's
    setpoint: {min, max, max_rate, initial}
    fallback: {mode: hold|safe, safe_u, stale_timeout_s}
    timing: {mode: periodic|lockstep, ts, time_scale, max_steps,
             sched_fifo_priority, cpu_affinity, lock_memory}   # the last three: runtime/realtime.py
    initial_u: [...]               # the input applied when the controller starts
    status: {period_s}
    certify: {required: true}      # refuse a model without a passing certificate for this plant

Times are process seconds (the plant's clock): the loop waits ``time_scale`` wall seconds per
process second, so ``time_scale: 0.001`` runs a 1 s plant at 1 ms per sample in a test.

``load_deploy`` checks everything before anything starts: every key (unknown keys are refused),
the model's manifest, its sha256 and ONNX graph, its signature (with ``trust``), the plant, and
the sample time in all three places.  ``require_plant=False`` (``neuroctl run --check`` only)
loads a file without ``plant`` so that the check can say what it could not compare.  Every error
is a ``ConfigError`` naming the file, the key, the value and what was expected.
Relative paths are relative to the deploy file's folder.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from neuroctl.runtime.certificate import Certificate, check_certificate, verify_certificate
from neuroctl.runtime.controller import FALLBACK_MODES, FallbackPolicy
from neuroctl.runtime.limits import Limits, bounds_problem, looser_problems
from neuroctl.runtime.manifest import (
    Manifest,
    check_against_plant,
    load_manifest,
    manifest_path_for,
    open_verified_session,
    read_model_bytes,
)
from neuroctl.runtime.shipped import is_model_name, shipped_model_names, shipped_model_path
from neuroctl.runtime.yamlconf import _MISSING, Section, load_yaml

if TYPE_CHECKING:
    from neuroctl.runtime.plant_spec import PlantSpec
    from neuroctl.runtime.transport.base import Transport

TOP_KEYS = ("model", "plant", "trust", "transport", "bounds", "setpoint", "fallback", "timing", "initial_u",
            "status", "certify")
TIMING_MODES = ("periodic", "lockstep")
_TS_TOL = 1e-9
STALE_SAMPLES = 3  # default stale timeout: three samples without a measurement


@dataclass(frozen=True)
class SetpointLimits:
    """Accepted set points: each output in [y_min, y_max]; the set point in force moves towards the
    latest accepted one at most ``max_rate`` units per process second (inf: steps at once)."""

    y_min: np.ndarray
    y_max: np.ndarray
    max_rate: np.ndarray
    initial: np.ndarray | None = None   # in force before the first set point message; None: hold

    def refusal(self, values: np.ndarray) -> str | None:
        """Why the loop refuses ``values`` as a set point (its status counter name), or None.

        The rate is not a refusal: the loop ramps towards an accepted set point at ``max_rate``.
        """
        if values.shape != self.y_min.shape:
            return "setpoint_length"
        if not np.all(np.isfinite(values)):
            return "setpoint_nonfinite"
        if np.any(values < self.y_min) or np.any(values > self.y_max):
            return "setpoint_range"
        return None


@dataclass(frozen=True)
class FallbackConfig:
    mode: str                  # hold | safe
    safe_u: np.ndarray | None  # with mode safe
    stale_timeout_s: float     # process seconds without a measurement before the loop falls back

    def policy(self) -> FallbackPolicy:
        return FallbackPolicy(self.mode, self.safe_u)


@dataclass(frozen=True)
class TimingConfig:
    mode: str                  # periodic | lockstep
    ts: float                  # process seconds per sample; equals the manifest's and plant's
    time_scale: float = 1.0    # wall seconds per process second
    max_steps: int | None = None
    sched_fifo_priority: int | None = None   # runtime/realtime.py: each applied where permitted
    cpu_affinity: tuple[int, ...] | None = None
    lock_memory: bool = False


@dataclass(frozen=True)
class StatusConfig:
    period_s: float            # process seconds between status records; 0: only at the end


@dataclass(frozen=True)
class TrustConfig:
    """Only models signed by one of ``public_keys`` run (runtime/trust.py, docs/deploy.md)."""

    key_files: tuple[Path, ...]
    public_keys: tuple  # Ed25519PublicKey, one per file

    def verify(self, manifest: Manifest, onnx_bytes: bytes) -> None:
        from neuroctl.runtime.trust import verify_model

        verify_model(manifest, onnx_bytes, list(self.public_keys))


@dataclass(frozen=True)
class CertifyConfig:
    """``certify.required`` (default true): the model must have a passing certificate for the plant."""

    required: bool = True
    certificate: Certificate | None = None   # the one checked, when required


@dataclass(frozen=True)
class DeployConfig:
    path: Path
    model_path: Path
    manifest: Manifest
    plant: PlantSpec | None
    transport: Section         # opaque here: runtime.transport.config reads it
    limits: Limits
    setpoint: SetpointLimits
    fallback: FallbackConfig
    timing: TimingConfig
    initial_u: np.ndarray
    status: StatusConfig
    trust: TrustConfig | None = None
    certify: CertifyConfig = CertifyConfig()

    @property
    def verify_blob(self):
        """The signature check for ``open_verified_session``; None without a trust section."""
        return None if self.trust is None else self.trust.verify

    @property
    def n_u(self) -> int:
        return self.manifest.n_u

    @property
    def n_y(self) -> int:
        return self.manifest.n_y


def load_deploy(path: str | Path, *, verify_model: bool = True, require_plant: bool = True) -> DeployConfig:
    """Read and check a deploy file; with ``verify_model`` also the ONNX file (sha256, graph, signature)."""
    path = Path(path)
    return parse_deploy(load_yaml(path), path, verify_model=verify_model, require_plant=require_plant)


def parse_deploy(data: dict, path: str | Path, *, verify_model: bool = True,
                 require_plant: bool = True) -> DeployConfig:
    path = Path(path)
    base = path.parent
    top = Section(data, path)
    top.unknown_keys(TOP_KEYS)

    model_value = top.get_str("model")
    if is_model_name(model_value):  # a shipped model, by name (neuroctl models)
        model_path = shipped_model_path(model_value)
        if model_path is None:
            raise top.error("model", model_value, "a path to an .onnx file, or the name of a shipped model ("
                            + (", ".join(shipped_model_names()) or "none in this build") + ")")
    else:
        model_path = _relative(base, model_value)
    if not model_path.is_file():
        raise top.error("model", model_value, f"an existing .onnx file (looked for {model_path})")
    if not manifest_path_for(model_path).is_file():
        raise top.error("model", model_value,
                        f"an .onnx file with its manifest beside it (no {manifest_path_for(model_path).name})")
    manifest = load_manifest(model_path)
    if manifest.model_path.resolve() != model_path.resolve():
        raise top.error("model", model_value,
                        f"the file its manifest names ({manifest.path.name} says model_file "
                        f"'{manifest.model_path.name}')")
    n_u, n_y = manifest.n_u, manifest.n_y

    trust = _trust(top, base)
    if trust is not None and verify_model:
        # First: a forged or edited model is reported as such, not as whatever it broke.
        trust.verify(manifest, read_model_bytes(manifest))
    plant = _plant(top, base)
    if plant is not None:
        check_against_plant(manifest, plant)
    elif require_plant:
        raise top.error("plant", top.data.get("plant", _MISSING),
                        "the plant this model will drive (a shipped name or a plant YAML path): the model's "
                        "name, ts, sizes and bounds are checked against it before anything runs")

    if not top.has("transport"):
        raise top.error("transport", _MISSING,
                        "a transport section (kind: zenoh or can, and its settings)")
    transport = top.section("transport")

    limits = _bounds(top, manifest)
    setpoint = _setpoint(top, n_y, plant)
    initial_u = np.array(top.get_vector("initial_u", n_u))
    _inside(top, "initial_u", initial_u, limits)
    timing = _timing(top, manifest, plant)
    fallback = _fallback(top, n_u, limits, timing.ts)
    status = top.section("status", {})
    status.unknown_keys(("period_s",))
    status_cfg = StatusConfig(status.get_float("period_s", 1.0, min=0.0))

    if verify_model:
        # sha256, signature, opset, tensor names, dtype, shapes, a trial run
        open_verified_session(manifest, verify_blob=None if trust is None else trust.verify)
    certify = _certify(top, model_path, manifest, plant, trust, require_plant)

    return DeployConfig(
        path=path, model_path=model_path, manifest=manifest, plant=plant, transport=transport, limits=limits,
        setpoint=setpoint, fallback=fallback, timing=timing, initial_u=initial_u, status=status_cfg, trust=trust,
        certify=certify,
    )


def make_transport(cfg: DeployConfig) -> Transport:
    """The controller-role transport the deploy file's ``transport`` section describes (not opened)."""
    from neuroctl.runtime.transport.config import transport_from_config

    # A new sender may replace a silent one at once after the stale timeout (on this clock).
    silence = cfg.fallback.stale_timeout_s * cfg.timing.time_scale
    return transport_from_config(cfg.transport, "controller", cfg.n_u, cfg.n_y, silence_s=silence)


def _relative(base: Path, value: str) -> Path:
    p = Path(value).expanduser()
    # normpath: messages show examples/../models/x.onnx as models/x.onnx (no symlinks resolved).
    return p if p.is_absolute() else Path(os.path.normpath(base / p))


def _trust(top: Section, base: Path) -> TrustConfig | None:
    if not top.has("trust"):
        return None
    sec = top.section("trust")
    sec.unknown_keys(("public_keys",))
    files = sec.raw("public_keys")
    if not isinstance(files, list) or not files or not all(isinstance(f, str) for f in files):
        raise sec.error("public_keys", files, "a non-empty list of public key files (neuroctl keygen --signing)")
    from neuroctl.runtime.trust import load_public_key

    paths = tuple(_relative(base, f) for f in files)
    keys = tuple(load_public_key(p, file=top.file, key=f"trust.public_keys[{i}]") for i, p in enumerate(paths))
    return TrustConfig(paths, keys)


def _plant(top: Section, base: Path) -> PlantSpec | None:
    if not top.has("plant") or top.raw("plant") is None:
        return None
    # Only numpy + yaml: plant_spec, never sim_bridge.plant (which may pull in python-control).
    from neuroctl.runtime.plant_spec import load_plant_spec

    return load_plant_spec(top.get_str("plant"), base=base, file=top.file, key="plant")


def _certify(top: Section, model_path: Path, manifest: Manifest, plant: PlantSpec | None,
             trust: TrustConfig | None, require_plant: bool) -> CertifyConfig:
    """The gate: with ``certify.required`` (the default) a passing certificate for this plant, or an error.

    With ``trust`` the certificate must also be signed by one of the keys the deploy file trusts.
    """
    sec = top.section("certify", {})
    sec.unknown_keys(("required",))
    required = sec.get_bool("required", True)
    if not required:
        return CertifyConfig(required=False)
    if plant is None or not plant.source:
        if not require_plant:  # run --check without a plant: listed as not checked
            return CertifyConfig(required=True)
        raise top.error("plant", top.raw("plant", None),
                        "the plant the model's certificate was made for (certify.required is true; "
                        "a certificate is only valid for one plant description)")
    cert = check_certificate(model_path, manifest.path, plant.source, plant.name, str(top.raw("plant")))
    if trust is not None:
        verify_certificate(cert, list(trust.public_keys))
    return CertifyConfig(required=True, certificate=cert)


def _bounds(top: Section, manifest: Manifest) -> Limits:
    outer = Limits.from_manifest(manifest)
    sec = top.section("bounds", {})
    sec.unknown_keys(("u_min", "u_max", "du_max"))
    n_u = manifest.n_u
    u_min = np.array(sec.get_vector("u_min", n_u, outer.u_min.tolist()))
    u_max = np.array(sec.get_vector("u_max", n_u, outer.u_max.tolist()))
    du_max = np.array(sec.get_vector("du_max", n_u, outer.du_max.tolist()))
    src = f"the model's bounds in {manifest.path.name}; a deploy file may only tighten them"
    looser = looser_problems(Limits(u_min, u_max, du_max), outer)
    if looser:
        key, value, expected = looser[0]
        raise sec.error(key, value, f"{expected}, {src}")
    problem = bounds_problem(u_min, u_max, du_max)
    if problem:
        raise sec.error(*problem)
    return Limits.of(u_min, u_max, du_max, n_u)


def _inside(sec: Section, key: str, u: np.ndarray, limits: Limits) -> None:
    if np.any(u < limits.u_min) or np.any(u > limits.u_max):
        raise sec.error(key, u.tolist(), f"inputs within the bounds [{limits.u_min.tolist()}, {limits.u_max.tolist()}]")


def _setpoint(top: Section, n_y: int, plant: PlantSpec | None) -> SetpointLimits:
    sec = top.section("setpoint", {})
    sec.unknown_keys(("min", "max", "max_rate", "initial"))
    if plant is None and not (sec.has("min") and sec.has("max")):
        missing = "min" if not sec.has("min") else "max"
        raise sec.error(missing, _MISSING, f"a list of {n_y} numbers (required without a plant; "
                                           "with one, its output range is the default)")
    y_min = np.array(sec.get_vector("min", n_y, None if plant is None else plant.y_min.tolist()))
    y_max = np.array(sec.get_vector("max", n_y, None if plant is None else plant.y_max.tolist()))
    if np.any(y_min >= y_max):
        raise sec.error("min", y_min.tolist(), f"each min < max (max is {y_max.tolist()})")
    if plant is not None:
        where = f"within the output range of plant '{plant.name}'"
        if np.any(y_min < plant.y_min):
            raise sec.error("min", y_min.tolist(), f">= {plant.y_min.tolist()}, {where}")
        if np.any(y_max > plant.y_max):
            raise sec.error("max", y_max.tolist(), f"<= {plant.y_max.tolist()}, {where}")
    rate = sec.raw("max_rate", None)
    if rate is None:
        max_rate = np.full(n_y, np.inf)
    else:
        max_rate = np.array(sec.get_vector("max_rate", n_y))
        if np.any(max_rate <= 0):
            raise sec.error("max_rate", max_rate.tolist(), "positive rates (output units per process second)")
    initial = None
    if sec.raw("initial", None) is not None:
        initial = np.array(sec.get_vector("initial", n_y))
        if np.any(initial < y_min) or np.any(initial > y_max):
            raise sec.error("initial", initial.tolist(), f"set points within [{y_min.tolist()}, {y_max.tolist()}]")
    return SetpointLimits(y_min, y_max, max_rate, initial)


def _fallback(top: Section, n_u: int, limits: Limits, ts: float) -> FallbackConfig:
    sec = top.section("fallback", {})
    sec.unknown_keys(("mode", "safe_u", "stale_timeout_s"))
    mode = sec.get_str("mode", "hold", choices=FALLBACK_MODES)
    safe_u = None
    if mode == "safe":
        safe_u = np.array(sec.get_vector("safe_u", n_u))
        _inside(sec, "safe_u", safe_u, limits)
    elif sec.has("safe_u"):
        raise sec.error("safe_u", sec.raw("safe_u"), "no safe_u with mode 'hold' (set mode: safe to use it)")
    stale = sec.get_float("stale_timeout_s", STALE_SAMPLES * ts, positive=True)
    if stale <= ts:
        # Shorter than a sample, the loop would fall back between every two measurements.
        raise sec.error("stale_timeout_s", stale, f"a time longer than one sample (timing.ts = {ts} s)")
    return FallbackConfig(mode, safe_u, stale)


def _timing(top: Section, manifest: Manifest, plant: PlantSpec | None) -> TimingConfig:
    sec = top.section("timing", {})
    sec.unknown_keys(("mode", "ts", "time_scale", "max_steps", "sched_fifo_priority", "cpu_affinity", "lock_memory"))
    mode = sec.get_str("mode", "periodic", choices=TIMING_MODES)
    ts = sec.get_float("ts", positive=True)
    if abs(ts - manifest.ts) > _TS_TOL * max(1.0, ts):
        raise sec.error("ts", ts, f"{manifest.ts}, the sample time the model was trained for ({manifest.path.name})")
    if plant is not None and abs(ts - plant.ts) > _TS_TOL * max(1.0, ts):
        raise sec.error("ts", ts, f"{plant.ts}, the sample time of plant '{plant.name}'")
    time_scale = sec.get_float("time_scale", 1.0, positive=True)
    max_steps = sec.raw("max_steps", None)
    if max_steps is not None:
        max_steps = sec.get_int("max_steps", min=1)
    priority = None
    if sec.has("sched_fifo_priority"):
        priority = sec.get_int("sched_fifo_priority", min=1)
        if priority > 99:
            raise sec.error("sched_fifo_priority", priority, "a SCHED_FIFO priority from 1 to 99")
    cpus = None
    if sec.has("cpu_affinity"):
        raw = sec.raw("cpu_affinity")
        if (not isinstance(raw, list) or not raw
                or not all(isinstance(c, int) and not isinstance(c, bool) and 0 <= c < 4096 for c in raw)):
            raise sec.error("cpu_affinity", raw, "a non-empty list of CPU numbers (0, 1, ...)")
        cpus = tuple(raw)
    lock = sec.get_bool("lock_memory", False)
    return TimingConfig(mode, ts, time_scale, max_steps, priority, cpus, lock)

