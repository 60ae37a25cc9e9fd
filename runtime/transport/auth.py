"""The link key and the frame MAC: HMAC-SHA256 truncated to 16 bytes, as AUTOSAR SecOC does.

A link key is a file of exactly 32 random bytes shared by the controller, the plant gateway and
the operators of one loop (``neuroctl keygen --link FILE`` writes one, mode 0600).  The MAC
covers a frame's header and payload; the frame's (stream, seq) is its freshness value, so a
replayed frame carries a valid MAC but fails the sequence check.  Standard library only: the edge
runtime needs nothing more for it.
"""

from __future__ import annotations

import hmac
import os
import stat
from pathlib import Path

from neuroctl.runtime.yamlconf import UserError

KEY_SIZE = 32
MAC_SIZE = 16


def load_link_key(path: str | os.PathLike, what: str = "link key") -> bytes:
    """The 32 bytes of a link key file; a missing, short or world-readable file is one clear error."""
    p = Path(path)
    try:
        mode = p.stat().st_mode
        data = p.read_bytes()
    except OSError as exc:
        raise UserError(f"{what} {str(p)!r}: cannot read it ({exc.strerror}); make one with "
                        "'neuroctl keygen --link FILE'") from None
    if len(data) != KEY_SIZE:
        raise UserError(f"{what} {str(p)!r}: expected exactly {KEY_SIZE} bytes (a key from "
                        f"'neuroctl keygen --link FILE'), got {len(data)}")
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise UserError(f"{what} {str(p)!r}: mode {stat.S_IMODE(mode):04o} lets other users read the key; "
                        f"expected 0600 (chmod 600 {p})")
    return data


def frame_mac(key: bytes, covered: bytes) -> bytes:
    """The 16-byte MAC of ``covered`` (the frame bytes before the MAC)."""
    return hmac.digest(key, covered, "sha256")[:MAC_SIZE]


def mac_ok(key: bytes, covered: bytes, mac: bytes) -> bool:
    return hmac.compare_digest(frame_mac(key, covered), bytes(mac))
