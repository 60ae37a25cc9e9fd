"""Who made a model, and that nobody changed it since: Ed25519 keys, signatures, link keys.

A signing key pair is two PEM files: ``NAME.key`` (PKCS#8, unencrypted, mode 0600; it never
leaves the workstation) and ``NAME.pub`` (SubjectPublicKeyInfo; it ships to every device).
A link key is 32 random bytes in a file of mode 0600, shared by the runtime and the plant
gateway to authenticate frames (docs/protocol.md).

Signing a model (``sign_model``) signs one message that binds the ONNX bytes and the canonical
manifest together (docs/manifest.md, "Signature"); ``verify_model`` refuses an unsigned model,
a signature by a key the device does not trust, and any change to either file.  Every failure
is a ``ConfigError`` naming the file, the key, the value and what was expected.

    write_signing_pair("keys/")                         # keys/neuroctl.key, keys/neuroctl.pub
    sign_model("exported_models/siso_ddpg.onnx", "keys/neuroctl.key")
    verify_model(manifest, [load_public_key("keys/neuroctl.pub")])
"""

from __future__ import annotations

import base64
import hashlib
import json
import os
import secrets
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from neuroctl.runtime.yamlconf import ConfigError, UserError, load_json

if TYPE_CHECKING:
    from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey, Ed25519PublicKey
    from neuroctl.runtime.manifest import Manifest

SIGNATURE_FORMAT = "neuroctl.signature/1"
SIGNATURE_SUFFIX = ".sig.json"
LINK_KEY_BYTES = 32
# Domain separation: a signature over a model can never be replayed as a signature over
# something else signed with the same key (a certificate, say), and vice versa.
MODEL_DOMAIN = b"neuroctl.model/1\n"


# --- keys ------------------------------------------------------------------------------------


def _write_private(path: Path, data: bytes, force: bool) -> None:
    """Create ``path`` with mode 0600 from the start (never world-readable, not even briefly)."""
    if path.exists() and not force:
        raise UserError(f"{path} exists; refusing to overwrite a key (pass --force to replace it)")
    path.parent.mkdir(parents=True, exist_ok=True)
    flags = os.O_WRONLY | os.O_CREAT | os.O_TRUNC
    fd = os.open(path, flags, 0o600)
    try:
        os.fchmod(fd, 0o600)  # O_CREAT's mode does not apply to a file that already existed
        os.write(fd, data)
    finally:
        os.close(fd)


def write_signing_pair(folder: str | Path, name: str = "neuroctl", force: bool = False) -> tuple[Path, Path]:
    """A fresh Ed25519 pair as ``folder/name.key`` (0600) and ``folder/name.pub``; returns both paths."""
    from cryptography.hazmat.primitives import serialization
    from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey

    folder = Path(folder)
    key_path, pub_path = folder / f"{name}.key", folder / f"{name}.pub"
    if pub_path.exists() and not force:
        raise UserError(f"{pub_path} exists; refusing to overwrite a key (pass --force to replace it)")
    key = Ed25519PrivateKey.generate()
    private = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                serialization.NoEncryption())
    public = key.public_key().public_bytes(serialization.Encoding.PEM,
                                           serialization.PublicFormat.SubjectPublicKeyInfo)
    _write_private(key_path, private, force)
    pub_path.write_bytes(public)
    return key_path, pub_path


def write_link_key(path: str | Path, force: bool = False) -> Path:
    """``LINK_KEY_BYTES`` random bytes (the OS's CSPRNG) in ``path``, mode 0600."""
    path = Path(path)
    _write_private(path, secrets.token_bytes(LINK_KEY_BYTES), force)
    return path


def load_link_key(path: str | Path, file: str | Path | None = None, key: str = "link_key") -> bytes:
    """The 32 bytes of a link key file; refuses a wrong length or a file others can read."""
    path = Path(path)
    where = file or path
    try:
        data = path.read_bytes()
        mode = path.stat().st_mode & 0o777
    except OSError as exc:
        raise ConfigError(where, key, str(path), f"a readable link key file ({exc.strerror})") from None
    if len(data) != LINK_KEY_BYTES:
        raise ConfigError(where, key, str(path), f"a file of exactly {LINK_KEY_BYTES} bytes "
                                                 f"(it has {len(data)}; make one with neuroctl keygen --link)")
    if mode & 0o077:
        raise ConfigError(where, key, str(path), f"a file only its owner can read (mode is {mode:o}; chmod 600)")
    return data


def load_private_key(path: str | Path) -> Ed25519PrivateKey:
    from cryptography.hazmat.primitives import serialization
    from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey

    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ConfigError(path, "<file>", str(path), f"a readable private key ({exc.strerror})") from None
    try:
        key = serialization.load_pem_private_key(data, password=None)
    except (ValueError, TypeError) as exc:
        raise ConfigError(path, "<file>", str(path), f"an unencrypted PEM Ed25519 private key ({exc})") from None
    if not isinstance(key, Ed25519PrivateKey):
        raise ConfigError(path, "<file>", type(key).__name__, "an Ed25519 private key")
    return key


def load_public_key(path: str | Path, file: str | Path | None = None, key: str = "<file>") -> Ed25519PublicKey:
    """A PEM Ed25519 public key; errors name ``file``/``key`` (the deploy file's entry) when given."""
    from cryptography.hazmat.primitives import serialization
    from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PublicKey

    path = Path(path)
    where = file or path
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ConfigError(where, key, str(path), f"a readable public key file ({exc.strerror})") from None
    try:
        pub = serialization.load_pem_public_key(data)
    except (ValueError, TypeError):
        raise ConfigError(where, key, str(path), "a PEM Ed25519 public key (neuroctl keygen --signing)") from None
    if not isinstance(pub, Ed25519PublicKey):
        raise ConfigError(where, key, str(path), f"an Ed25519 public key, not {type(pub).__name__}")
    return pub


def key_id(public_key: Ed25519PublicKey) -> str:
    """16 hex digits naming a public key: the start of the sha256 of its 32 raw bytes."""
    from cryptography.hazmat.primitives import serialization

    raw = public_key.public_bytes(serialization.Encoding.Raw, serialization.PublicFormat.Raw)
    return hashlib.sha256(raw).hexdigest()[:16]


# --- bytes -----------------------------------------------------------------------------------


def sign_bytes(private_key: Ed25519PrivateKey, domain: bytes, message: bytes) -> bytes:
    """A 64-byte Ed25519 signature over ``domain + message`` (the domain names what is signed)."""
    return private_key.sign(domain + message)


def verify_bytes(public_keys: list[Ed25519PublicKey], key_ident: str, domain: bytes, message: bytes,
                 signature: bytes) -> bool:
    """True if the trusted key named ``key_ident`` made ``signature`` over ``domain + message``."""
    from cryptography.exceptions import InvalidSignature

    for pub in public_keys:
        if key_id(pub) != key_ident:
            continue
        try:
            pub.verify(signature, domain + message)
            return True
        except InvalidSignature:
            return False
    return False


# --- models ----------------------------------------------------------------------------------


def canonical_manifest(data: dict[str, Any]) -> bytes:
    """The manifest as signed: JSON, keys sorted, no whitespace, ASCII only, UTF-8 bytes.

    Formatting, key order and indentation of the file do not change a signature; every value
    does.  Floats are written by Python's ``repr`` (the shortest string that reads back as the
    same double), so a value is signed as the number the runtime will read.
    """
    return json.dumps(data, sort_keys=True, separators=(",", ":"), ensure_ascii=True,
                      allow_nan=False).encode("ascii")


def model_message(onnx_bytes: bytes, manifest_data: dict[str, Any]) -> bytes:
    """What a model signature covers: sha256(ONNX bytes) hex, a newline, the canonical manifest."""
    return hashlib.sha256(onnx_bytes).hexdigest().encode("ascii") + b"\n" + canonical_manifest(manifest_data)


def signature_path_for(manifest_path: str | Path) -> Path:
    """``NAME.manifest.json`` -> ``NAME.sig.json`` beside it."""
    p = Path(manifest_path)
    stem = p.name[: -len(".manifest.json")] if p.name.endswith(".manifest.json") else p.stem
    return p.with_name(stem + SIGNATURE_SUFFIX)


@dataclass(frozen=True)
class Signature:
    path: Path
    key_id: str
    signature: bytes
    signer: str


def sign_model(model: str | Path, key_path: str | Path, signer: str = "") -> Path:
    """Sign the ONNX file and its manifest; writes ``NAME.sig.json`` beside them and returns its path.

    The manifest is validated (and its sha256 checked against the ONNX bytes) first: a signature
    vouches for a model the runtime would load.
    """
    from neuroctl.runtime.manifest import load_manifest, verify_model_file

    manifest = load_manifest(model)
    onnx_bytes = verify_model_file(manifest)
    key = load_private_key(key_path)
    sig = sign_bytes(key, MODEL_DOMAIN, model_message(onnx_bytes, manifest.raw))
    record = {"format": SIGNATURE_FORMAT, "algorithm": "ed25519", "key_id": key_id(key.public_key()),
              "signer": signer or Path(key_path).stem, "signature": base64.b64encode(sig).decode("ascii")}
    out = signature_path_for(manifest.path)
    out.write_text(json.dumps(record, indent=2) + "\n")
    return out


def load_signature(path: Path) -> Signature:
    data = load_json(path, what="signature file")
    from neuroctl.runtime.yamlconf import Section

    top = Section(data, path)
    top.unknown_keys(("format", "algorithm", "key_id", "signer", "signature"))
    fmt = top.get_str("format")
    if fmt != SIGNATURE_FORMAT:
        raise top.error("format", fmt, f"exactly '{SIGNATURE_FORMAT}'")
    top.get_str("algorithm", choices=("ed25519",))
    kid = top.get_str("key_id")
    text = top.get_str("signature")
    try:
        sig = base64.b64decode(text, validate=True)
    except ValueError:
        sig = b""
    if len(sig) != 64:
        raise top.error("signature", text, "the base64 of a 64-byte Ed25519 signature")
    return Signature(path, kid, sig, top.get_str("signer", ""))


def verify_model(manifest: Manifest, onnx_bytes: bytes, public_keys: list[Ed25519PublicKey]) -> Signature:
    """Refuse the model unless a trusted key signed exactly these ONNX bytes and this manifest."""
    sig_path = signature_path_for(manifest.path)
    if not sig_path.exists():
        raise ConfigError(manifest.path, "<signature>", sig_path.name,
                          "a signature beside the manifest (the deploy file trusts only signed models; "
                          "sign it with neuroctl sign)")
    sig = load_signature(sig_path)
    trusted = [key_id(k) for k in public_keys]
    if sig.key_id not in trusted:
        raise ConfigError(sig_path, "key_id", sig.key_id,
                          f"a key the deploy file trusts (trust.public_keys: {', '.join(trusted)})")
    if not verify_bytes(public_keys, sig.key_id, MODEL_DOMAIN, model_message(onnx_bytes, manifest.raw),
                        sig.signature):
        raise ConfigError(sig_path, "signature", sig.signature.hex()[:16] + "...",
                          f"a valid signature of {manifest.model_path.name} and {manifest.path.name} "
                          "(one of them was changed after signing)")
    return sig
