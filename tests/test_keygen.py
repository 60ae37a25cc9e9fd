"""neuroctl keygen: real Ed25519 pairs and link keys, written with owner-only permissions."""

import stat
import subprocess
import sys

from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey, Ed25519PublicKey
from neuroctl.runtime.trust import load_link_key, load_private_key, load_public_key


def neuroctl(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "neuroctl", *args], capture_output=True, text=True, timeout=60)


def test_signing_pair_is_a_matching_ed25519_pair_with_a_private_key_only_the_owner_reads(tmp_path):
    out = neuroctl("keygen", "--signing", str(tmp_path / "keys"), "--name", "site")
    assert out.returncode == 0, out.stderr
    key, pub = load_private_key(tmp_path / "keys/site.key"), load_public_key(tmp_path / "keys/site.pub")
    assert isinstance(key, Ed25519PrivateKey) and isinstance(pub, Ed25519PublicKey)
    pub.verify(key.sign(b"message"), b"message")  # raises if the halves do not belong together
    assert stat.S_IMODE((tmp_path / "keys/site.key").stat().st_mode) == 0o600


def test_link_key_is_32_random_bytes_mode_0600_and_never_overwritten_silently(tmp_path):
    a, b = tmp_path / "a.key", tmp_path / "b.key"
    assert neuroctl("keygen", "--link", str(a)).returncode == 0
    assert neuroctl("keygen", "--link", str(b)).returncode == 0
    assert stat.S_IMODE(a.stat().st_mode) == 0o600
    assert len(load_link_key(a)) == 32 and load_link_key(a) != load_link_key(b)
    before = a.read_bytes()
    again = neuroctl("keygen", "--link", str(a))
    assert again.returncode == 2 and "exists" in again.stderr and "Traceback" not in again.stderr
    assert a.read_bytes() == before
    assert neuroctl("keygen", "--link", str(a), "--force").returncode == 0
    assert a.read_bytes() != before


def test_keygen_without_a_job_is_a_one_line_error():
    out = neuroctl("keygen")
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1
