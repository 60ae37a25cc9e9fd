"""The binary payload of one sample (y, u or set point) on Zenoh; layout in docs/protocol.md.

Little-endian, version 2: a 32-byte header, the values, a CRC and, on a keyed link, a MAC::

    offset      size  type     field
    0           2     bytes    magic "NC" (0x4E 0x43)
    2           1     uint8    version (2)
    3           1     uint8    kind: 1 = y, 2 = u, 3 = setpoint
    4           4     uint32   stream: random id the sender picks when it opens
    8           8     uint64   seq: sequence number within the stream
    16          8     float64  t: timestamp in seconds
    24          2     uint16   n: number of values
    26          1     uint8    m: number of u_applied values (y only: the input the gateway applied)
    27          1     uint8    flags: bit 0 = a MAC follows the CRC; other bits 0
    28          2     uint16   counter: +1 per frame the sender puts on the wire (re-sends included)
    30          2     uint16   reserved, 0
    32          8n    float64  values
    32+8n       8m    float64  u_applied
    32+8(n+m)   4     uint32   CRC-32 (zlib / IEEE 802.3) of bytes [0, 32+8(n+m))
    36+8(n+m)   16    bytes    MAC (flag bit 0): HMAC-SHA256(link key, bytes [0, 36+8(n+m)))[:16]

Values are float64 so a lockstep SIL run reproduces the in-process simulation bit for bit.
The stream id lets a receiver tell a sender that restarted at seq 0 from a stale repeat; the
frame counter shows frames lost, repeated or reordered beneath the samples.
``decode`` raises ``WireError`` whose ``reason`` is the counter name the transports use.
"""

from __future__ import annotations

import functools
import math
import struct
import zlib
from dataclasses import dataclass

import numpy as np
from neuroctl.runtime.transport.auth import MAC_SIZE, frame_mac, mac_ok
from neuroctl.runtime.transport.base import Sample

MAGIC = b"NC"
VERSION = 2
KIND_CODES = {"y": 1, "u": 2, "setpoint": 3}
KIND_NAMES = {code: name for name, code in KIND_CODES.items()}
MAX_VALUES = 1024  # far more than any plant here; bounds the allocation a bad frame can ask for
FLAG_MAC = 0x01
COUNTER_MODULUS = 2**16

_HEADER = struct.Struct("<2sBBIQdHBBHH")
_CRC = struct.Struct("<I")
HEADER_SIZE = _HEADER.size  # 32
CRC_SIZE = _CRC.size        # 4
MIN_SIZE = HEADER_SIZE + CRC_SIZE


def frame_size(n: int, m: int = 0, mac: bool = False) -> int:
    return HEADER_SIZE + 8 * (n + m) + CRC_SIZE + (MAC_SIZE if mac else 0)


class WireError(ValueError):
    """A payload we refuse; ``reason`` is a short stable name (a counter key), ``detail`` says why."""

    def __init__(self, reason: str, detail: str) -> None:
        self.reason, self.detail = reason, detail
        super().__init__(f"{reason}: {detail}")


@dataclass
class WireSample(Sample):
    stream: int = 0
    counter: int = 0


def pack_raw(kind_code: int, stream: int, seq: int, t: float, values, *, u_applied=(), counter: int = 0,
             key: bytes | None = None, version: int = VERSION, flags: int = 0, magic: bytes = MAGIC) -> bytes:
    """Build a frame without any check: for ``encode`` and for tests and fault injection."""
    vals, applied = float_list(values), float_list(u_applied)
    return _pack(kind_code, stream, seq, t, vals, applied, counter, key, version, flags, magic)


def encode(kind: str, seq: int, t: float, values, stream: int = 0, *, counter: int = 0, u_applied=None,
           key: bytes | None = None) -> bytes:
    """The frame of one sample; a non-finite value is a bug of the sender, so it raises."""
    if kind not in KIND_CODES:
        raise ValueError(f"kind must be one of {tuple(KIND_CODES)}, got {kind!r}")
    vals = float_list(values)
    applied = float_list(() if u_applied is None else u_applied)
    if not 1 <= len(vals) <= MAX_VALUES:
        raise ValueError(f"a sample carries 1..{MAX_VALUES} values, got {len(vals)}")
    if applied and kind != "y":
        raise ValueError(f"only y frames carry u_applied, not {kind}")
    if len(applied) > 255:
        raise ValueError(f"u_applied carries at most 255 values, got {len(applied)}")
    if not (all_finite(vals) and all_finite(applied) and math.isfinite(t)):
        raise ValueError(f"refusing to send non-finite {kind}: t={t}, values={vals}, u_applied={applied}")
    if not (0 <= seq < 2**64 and 0 <= stream < 2**32):
        raise ValueError(f"seq must fit uint64 and stream uint32, got seq={seq}, stream={stream}")
    return _pack(KIND_CODES[kind], stream, seq, t, vals, applied, counter, key, VERSION, 0, MAGIC)


# The per-sample path packs and unpacks Python floats with ``struct``: for the few values of a
# sample, numpy's per-call overhead (array creation, ufunc reductions) costs several times the
# work itself.  The bytes are the same IEEE-754 little-endian doubles either way.
def float_list(values) -> list[float]:
    """``values`` as a flat list of Python floats (anything numpy can turn into float64)."""
    if isinstance(values, np.ndarray) and values.dtype == np.float64:
        return values.reshape(-1).tolist()
    return np.asarray(values, dtype=float).reshape(-1).tolist()


def all_finite(values) -> bool:
    """True when no value is NaN or infinite (a few Python floats: cheaper than numpy)."""
    isfinite = math.isfinite
    for v in values:
        if not isfinite(v):
            return False
    return True


@functools.lru_cache(maxsize=64)  # value counts seen: a handful per loop
def _doubles(count: int) -> struct.Struct:
    return struct.Struct(f"<{count}d")


def _pack(kind_code: int, stream: int, seq: int, t: float, vals: list[float], applied: list[float], counter: int,
          key: bytes | None, version: int, flags: int, magic: bytes) -> bytes:
    flags |= FLAG_MAC if key is not None else 0
    body = (_HEADER.pack(magic, version, kind_code, stream, seq, t, len(vals), len(applied), flags,
                         counter % COUNTER_MODULUS, 0) + _doubles(len(vals) + len(applied)).pack(*vals, *applied))
    body += _CRC.pack(zlib.crc32(body))
    return body + frame_mac(key, body) if key is not None else body


def decode(data: bytes, key: bytes | None = None) -> WireSample:
    """Parse and check one frame; any defect raises ``WireError`` (never another exception).

    With ``key`` a frame must carry a valid MAC; without one, a frame that carries a MAC is
    refused too (the two ends disagree about the link key: better loud than half-checked).
    """
    size = len(data)
    if size < MIN_SIZE:
        raise WireError("bad_length", f"{size} bytes, shorter than the {MIN_SIZE}-byte minimum")
    magic, version, kind_code, stream, seq, t, n, m, flags, counter, _ = _HEADER.unpack_from(data)
    if magic != MAGIC:
        raise WireError("bad_magic", f"starts with {magic!r}, not {MAGIC!r}")
    if version != VERSION:
        old = " (version 1: no frame counter, MAC or readback; update the sender)" if version == 1 else ""
        raise WireError("bad_version", f"version {version}{old}, this receiver speaks {VERSION}")
    has_mac = bool(flags & FLAG_MAC)
    if size != frame_size(n, m, has_mac):
        raise WireError("bad_length", f"{size} bytes, but n={n}, m={m} values need {frame_size(n, m, has_mac)}")
    end = size - (MAC_SIZE if has_mac else 0)
    (crc,) = _CRC.unpack_from(data, end - CRC_SIZE)
    if crc != zlib.crc32(memoryview(data)[: end - CRC_SIZE]):
        raise WireError("bad_crc", "CRC-32 does not match the frame")
    if key is not None and not has_mac:
        raise WireError("bad_mac", "no MAC, and this link requires one (transport.auth.key_file)")
    if key is None and has_mac:
        raise WireError("bad_mac", "the frame carries a MAC, but this receiver has no link key")
    if key is not None and not mac_ok(key, memoryview(data)[:end], memoryview(data)[end:]):
        raise WireError("bad_mac", "the MAC does not match (another key, or a forged frame)")
    kind = KIND_NAMES.get(kind_code)
    if kind is None:
        raise WireError("bad_kind", f"kind code {kind_code}, known: {KIND_NAMES}")
    if n < 1:
        raise WireError("bad_length", "a sample must carry at least one value")
    if m and kind != "y":
        raise WireError("bad_length", f"a {kind} frame carries no u_applied, got m={m}")
    doubles = _doubles(n + m).unpack_from(data, HEADER_SIZE)
    if not (math.isfinite(t) and all_finite(doubles)):
        raise WireError("non_finite", f"t={t}, values={list(doubles[:n])}")
    values = np.array(doubles[:n])
    applied = np.array(doubles[n:]) if m else None
    return WireSample(kind=kind, seq=seq, t=t, values=values, u_applied=applied, stream=stream, counter=counter)
