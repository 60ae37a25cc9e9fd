"""The certificate a model needs before ``neuroctl run`` drives a plant with it (docs/certify.md).

``neuroctl certify`` runs a scenario matrix through the runtime's own controller core and the
simulated plant, and writes ``NAME.certificate.json`` beside ``NAME.onnx``.  This module is the
runtime's side of that contract: the file format, the hashes that tie a certificate to the exact
model, manifest and plant description it was made with, and the gate that refuses anything else:

    cert = check_certificate(model_path, manifest_path, plant_path)   # ConfigError unless it passes

A certificate binds three files by sha256: the ONNX model, its manifest and the plant YAML file.
Change any byte of any of them (retrained model, edited bounds, a plant description with another
gain) and the certificate no longer applies; the model must be certified again.  The edge device
checks a certificate with the runtime alone: no simulator, no scenario is re-run.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from neuroctl.runtime.manifest import sha256_file
from neuroctl.runtime.yamlconf import _MISSING, ConfigError

CERTIFICATE_FORMAT = "neuroctl.certificate/1"
CERTIFICATE_SUFFIX = ".certificate.json"
# The fields the hashes, the verdict and the signature cover: everything except the signature.
SIGNATURE_KEY = "signature"


@dataclass(frozen=True)
class Certificate:
    """A certificate read from disk (not yet checked against any file)."""

    path: Path
    passed: bool
    model_sha256: str
    manifest_sha256: str
    plant_name: str
    plant_sha256: str
    n_scenarios: int
    failing: tuple[str, ...]
    tool_version: str
    signed: bool
    data: dict[str, Any]


def certificate_path_for(model_path: str | Path) -> Path:
    """``NAME.onnx`` -> ``NAME.certificate.json`` beside it."""
    p = Path(model_path)
    return p.with_name(p.stem + CERTIFICATE_SUFFIX)


def canonical_bytes(data: dict[str, Any]) -> bytes:
    """The bytes a signature covers: the certificate without its signature, keys sorted, no spaces."""
    body = {k: v for k, v in data.items() if k != SIGNATURE_KEY}
    return json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False).encode()


def load_certificate(path: str | Path) -> Certificate:
    """Read and check the shape of a certificate; ``ConfigError`` names the file and key."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except OSError as exc:
        raise ConfigError(path, "<file>", str(path), f"a readable certificate file ({exc.strerror})") from None
    except ValueError as exc:
        raise ConfigError(path, "<file>", str(path), f"valid JSON ({exc})") from None
    if not isinstance(data, dict):
        raise ConfigError(path, "<top level>", type(data).__name__, "a JSON object")
    if data.get("format") != CERTIFICATE_FORMAT:
        raise ConfigError(path, "format", data.get("format"), f"'{CERTIFICATE_FORMAT}'")

    def field(section: str, key: str, kind: type) -> Any:
        sec = data.get(section)
        value = sec.get(key) if isinstance(sec, dict) else None
        if not isinstance(value, kind) or isinstance(value, bool) != (kind is bool):
            raise ConfigError(path, f"{section}.{key}", value, f"a {kind.__name__}")
        return value

    passed = data.get("passed")
    if not isinstance(passed, bool):
        raise ConfigError(path, "passed", passed, "true or false")
    scenarios = data.get("scenarios")
    if not isinstance(scenarios, list) or not scenarios:
        raise ConfigError(path, "scenarios", type(scenarios).__name__, "a non-empty list of scenario results")
    failing = tuple(str(s.get("name")) for s in scenarios if isinstance(s, dict) and s.get("passed") is not True)
    if passed and failing:
        raise ConfigError(path, "passed", passed, f"false: scenarios failed ({', '.join(failing[:5])})")
    return Certificate(
        path=path, passed=passed, model_sha256=field("model", "sha256", str),
        manifest_sha256=field("manifest", "sha256", str), plant_name=field("plant", "name", str),
        plant_sha256=field("plant", "sha256", str), n_scenarios=len(scenarios), failing=failing,
        tool_version=field("tool", "version", str), signed=isinstance(data.get(SIGNATURE_KEY), dict), data=data,
    )


def check_certificate(model_path: str | Path, manifest_path: str | Path, plant_path: str | Path,
                      plant_name: str | None = None, plant_arg: str | None = None) -> Certificate:
    """The passing certificate of this model, manifest and plant file, or a ``ConfigError`` saying why not.

    ``plant_arg`` is how the user named the plant (a shipped name or a path), for the hint.
    """
    model_path, plant_path = Path(model_path), Path(plant_path)
    path = certificate_path_for(model_path)
    certify_cmd = f"neuroctl certify --plant {plant_arg or plant_path} --model {model_path}"
    if not path.is_file():
        raise ConfigError(path, "<file>", _MISSING,
                          f"a passing certificate for plant '{plant_name or plant_path.stem}' beside the model "
                          f"(make one with: {certify_cmd}; or set certify.required: false in the deploy file)")
    cert = load_certificate(path)
    found = {"model.sha256": (cert.model_sha256, sha256_file(model_path), model_path),
             "manifest.sha256": (cert.manifest_sha256, sha256_file(manifest_path), Path(manifest_path)),
             "plant.sha256": (cert.plant_sha256, sha256_file(plant_path), plant_path)}
    for key, (recorded, actual, file) in found.items():
        if recorded != actual:
            raise ConfigError(path, key, recorded[:16] + "...",
                              f"the sha256 of {file} ({actual[:16]}...): the certificate is for another "
                              f"version of that file; certify again with '{certify_cmd}'")
    if plant_name is not None and cert.plant_name != plant_name:
        raise ConfigError(path, "plant.name", cert.plant_name, f"'{plant_name}', the deploy file's plant")
    if not cert.passed:
        shown = ", ".join(cert.failing[:6]) + (f" and {len(cert.failing) - 6} more" if len(cert.failing) > 6 else "")
        raise ConfigError(path, "passed", False,
                          f"a passing certificate: {len(cert.failing)} of {cert.n_scenarios} scenarios failed "
                          f"({shown}); this model may not drive plant '{cert.plant_name}'")
    return cert


# --- signatures (runtime/trust.py's keys; the certificate carries its own signature) ------------

CERTIFICATE_DOMAIN = b"neuroctl.certificate/1\n"   # never valid as a model signature, nor the reverse


def sign_certificate(data: dict[str, Any], key_path: str | Path, signer: str = "") -> dict[str, Any]:
    """``data`` with a ``signature`` over everything else in it (Ed25519, the model-signing key)."""
    import base64

    from neuroctl.runtime.trust import SIGNATURE_FORMAT, key_id, load_private_key, sign_bytes

    key = load_private_key(key_path)
    sig = sign_bytes(key, CERTIFICATE_DOMAIN, canonical_bytes(data))
    return {**data, SIGNATURE_KEY: {"format": SIGNATURE_FORMAT, "algorithm": "ed25519",
                                    "key_id": key_id(key.public_key()), "signer": signer or Path(key_path).stem,
                                    "signature": base64.b64encode(sig).decode("ascii")}}


def verify_certificate(cert: Certificate, public_keys: list) -> str:
    """The signer's key id, if a trusted key signed this certificate as it is; else ``ConfigError``."""
    import base64

    from neuroctl.runtime.trust import key_id, verify_bytes

    sig = cert.data.get(SIGNATURE_KEY)
    trusted = [key_id(k) for k in public_keys]
    if not isinstance(sig, dict):
        raise ConfigError(cert.path, SIGNATURE_KEY, _MISSING,
                          f"a signature by a trusted key ({', '.join(trusted)}): the deploy file trusts only "
                          "signed certificates (neuroctl certify --signing-key KEY)")
    kid = sig.get("key_id")
    if kid not in trusted:
        raise ConfigError(cert.path, "signature.key_id", kid, f"a key the deploy file trusts ({', '.join(trusted)})")
    try:
        raw = base64.b64decode(str(sig.get("signature", "")), validate=True)
    except ValueError:
        raw = b""
    if len(raw) != 64 or not verify_bytes(public_keys, kid, CERTIFICATE_DOMAIN, canonical_bytes(cert.data), raw):
        raise ConfigError(cert.path, "signature.signature", str(sig.get("signature"))[:16] + "...",
                          "a valid signature of this certificate (it was changed after signing)")
    return kid
