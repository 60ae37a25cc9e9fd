"""Signed models: with trust.public_keys only an unedited model signed by a trusted key runs."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import runtime_models as rm
import yaml
from neuroctl.runtime.deploy import load_deploy
from neuroctl.runtime.trust import canonical_manifest, sign_model, signature_path_for, write_signing_pair
from neuroctl.runtime.yamlconf import ConfigError

ROOT = Path(__file__).parents[1]
SHIPPED = ROOT / "exported_models" / "siso_ddpg.onnx"
CAN = {"kind": "can", "interface": "virtual", "channel": "neuroctl-test-trust"}  # --check never opens it


def neuroctl(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "neuroctl", *args], capture_output=True, text=True, timeout=60)


@pytest.fixture
def keys(tmp_path: Path) -> tuple[Path, Path]:
    return write_signing_pair(tmp_path / "keys", "site")


@pytest.fixture
def signed(tmp_path: Path, keys) -> Path:
    """A signed private copy of the shipped SISO model."""
    model = rm.copy_model(SHIPPED, tmp_path / "models")
    sign_model(model, keys[0])
    return model


def manifest_of(model: Path) -> Path:
    return model.with_name(model.stem + ".manifest.json")


def deploy(tmp_path: Path, model: Path, pub: Path) -> Path:
    return rm.write_deploy(tmp_path, model, trust={"public_keys": [str(pub)]}, transport=CAN)


def edit_manifest(model: Path, change) -> None:
    path = manifest_of(model)
    data = json.loads(path.read_text())
    change(data)
    path.write_text(json.dumps(data, indent=2))


def check(config: Path) -> subprocess.CompletedProcess:
    return neuroctl("run", "--config", str(config), "--check")


def assert_refused(out: subprocess.CompletedProcess, fragment: str) -> None:
    assert out.returncode == 2, (out.stdout, out.stderr)
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in out.stderr, out.stderr
    assert fragment in lines[0], lines[0]


def test_a_signed_model_loads_and_its_signature_is_checked(tmp_path, keys, signed):
    cfg = load_deploy(deploy(tmp_path, signed, keys[1]))
    assert cfg.trust is not None and cfg.trust.key_files == (keys[1],)


HAND_EDITS = {
    "bounds": lambda m: m["bounds"].update(u_min=[-1000.0], u_max=[1000.0]),
    "action_kind": lambda m: m["action"].update(kind="increment" if m["action"]["kind"] == "absolute" else "absolute"),
    "signals": lambda m: m["features"].update(signals=list(reversed(m["features"]["signals"]))),
}


@pytest.mark.parametrize("edit", sorted(HAND_EDITS))
def test_a_hand_edited_manifest_is_refused_by_run_check(tmp_path, keys, signed, edit):
    edit_manifest(signed, HAND_EDITS[edit])
    assert_refused(check(deploy(tmp_path, signed, keys[1])), "one of them was changed after signing")


def test_reformatting_a_manifest_keeps_its_signature(tmp_path, keys, signed):
    # The canonical form ignores key order and whitespace, not values.
    path = manifest_of(signed)
    data = json.loads(path.read_text())
    path.write_text(json.dumps(dict(reversed(list(data.items()))), indent=7))
    assert canonical_manifest(json.loads(path.read_text())) == canonical_manifest(data)
    assert load_deploy(deploy(tmp_path, signed, keys[1])).trust is not None


def test_an_unsigned_model_is_refused(tmp_path, keys):
    model = rm.copy_model(SHIPPED, tmp_path / "models")
    signature_path_for(manifest_of(model)).unlink(missing_ok=True)
    assert_refused(check(deploy(tmp_path, model, keys[1])), "sign it with neuroctl sign")


def test_a_changed_onnx_file_is_refused_even_with_its_sha256_fixed(tmp_path, keys, signed):
    blob = bytearray(signed.read_bytes())
    blob[-1] ^= 1  # a flipped bit in the last initialiser
    signed.write_bytes(bytes(blob))
    import hashlib

    edit_manifest(signed, lambda m: m.update(sha256=hashlib.sha256(bytes(blob)).hexdigest()))
    assert_refused(check(deploy(tmp_path, signed, keys[1])), "changed after signing")


def test_a_swapped_manifest_is_refused(tmp_path, keys, signed):
    """Another signed model's manifest (and signature) beside this ONNX file, sha256 fixed up."""
    other = rm.copy_model(rm.proportional(), tmp_path / "other")
    sign_model(other, keys[0])
    target = manifest_of(signed)
    shutil.copy(manifest_of(other), target)
    shutil.copy(signature_path_for(manifest_of(other)), signature_path_for(target))
    import hashlib

    sha = hashlib.sha256(signed.read_bytes()).hexdigest()
    edit_manifest(signed, lambda m: m.update(model_file=signed.name, sha256=sha))
    assert_refused(check(deploy(tmp_path, signed, keys[1])), "changed after signing")


def test_a_model_signed_by_an_untrusted_key_is_refused(tmp_path, keys, signed):
    _, stranger = write_signing_pair(tmp_path / "stranger", "other")
    assert_refused(check(deploy(tmp_path, signed, stranger)), "a key the deploy file trusts")


def test_a_bad_public_key_entry_names_the_deploy_file_key(tmp_path, signed):
    bogus = tmp_path / "bogus.pub"
    bogus.write_text("not a key\n")
    with pytest.raises(ConfigError, match=r"key 'trust.public_keys\[0\]'.*PEM Ed25519 public key"):
        load_deploy(deploy(tmp_path, signed, bogus))


@pytest.mark.parametrize("example", ["deploy_siso_zenoh.yaml", "deploy_siso_can.yaml"])
def test_the_shipped_examples_pass_with_the_demo_key(example):
    out = check(ROOT / "examples" / example)
    assert out.returncode == 0, out.stderr
    assert "signature verified" in out.stdout and "not checked" not in out.stdout


def test_sign_verify_cli_round_trip(tmp_path, keys):
    model = rm.copy_model(SHIPPED, tmp_path / "models")
    assert neuroctl("sign", str(model), "--key", str(keys[0])).returncode == 0
    assert neuroctl("sign", str(model), "--verify", str(keys[1])).returncode == 0
    edit_manifest(model, HAND_EDITS["bounds"])
    assert_refused(neuroctl("sign", str(model), "--verify", str(keys[1])), "changed after signing")


def test_run_requires_a_plant_and_check_says_what_it_did_not_check(tmp_path, keys, signed):
    data = rm.deploy_data(signed, plant=None, trust={"public_keys": [str(keys[1])]}, transport=CAN)
    path = tmp_path / "noplant.yaml"
    path.write_text(yaml.safe_dump(data))
    out = check(path)
    assert out.returncode == 0, out.stderr
    assert "not checked: plant" in out.stdout and "NOT CHECKED" in out.stdout
    run = neuroctl("run", "--config", str(path), "--max-steps", "1")
    assert_refused(run, "key 'plant'")
