"""The binary payload of one sample (y, u or set point) on Zenoh; layout in docs/protocol.md.

Little-endian, fixed 32-byte frame around ``n`` float64 values::

    offset  size  type     field
    0       2     bytes    magic "NC" (0x4E 0x43)
    2       1     uint8    version (1)
    3       1     uint8    kind: 1 = y, 2 = u, 3 = setpoint
    4       4     uint32   stream: random id the sender picks when it opens
    8       8     uint64   seq: sequence number within the stream
    16      8     float64  t: timestamp in seconds
    24      2     uint16   n: number of values
    26      2     uint16   flags: 0 (reserved; receivers ignore them)
    28      8n    float64  values
    28+8n   4     uint32   CRC-32 (zlib / IEEE 802.3) of bytes [0, 28+8n)

Values are float64 so a lockstep SIL run reproduces the in-process simulation bit for bit.
The stream id lets a receiver tell a sender that restarted at seq 0 from a stale repeat.
``decode`` raises ``WireError`` whose ``reason`` is the counter name the transports use.
"""

from __future__ import annotations

import math
import struct
import zlib
from dataclasses import dataclass

import numpy as np
from neuroctl.runtime.transport.base import Sample

MAGIC = b"NC"
VERSION = 1
KIND_CODES = {"y": 1, "u": 2, "setpoint": 3}
KIND_NAMES = {code: name for name, code in KIND_CODES.items()}
MAX_VALUES = 1024  # far more than any plant here; bounds the allocation a bad frame can ask for

_HEADER = struct.Struct("<2sBBIQdHH")
_CRC = struct.Struct("<I")
HEADER_SIZE = _HEADER.size  # 28
CRC_SIZE = _CRC.size        # 4


def frame_size(n: int) -> int:
    return HEADER_SIZE + 8 * n + CRC_SIZE


class WireError(ValueError):
    """A payload we refuse; ``reason`` is a short stable name (a counter key), ``detail`` says why."""

    def __init__(self, reason: str, detail: str) -> None:
        self.reason, self.detail = reason, detail
        super().__init__(f"{reason}: {detail}")


@dataclass
class WireSample(Sample):
    stream: int = 0


def pack_raw(kind_code: int, stream: int, seq: int, t: float, values, *, version: int = VERSION,
             flags: int = 0, magic: bytes = MAGIC) -> bytes:
    """Build a frame without any check: for ``encode`` and for tests that need bad frames."""
    vals = np.ascontiguousarray(values, dtype="<f8").reshape(-1)
    body = _HEADER.pack(magic, version, kind_code, stream, seq, t, vals.size, flags) + vals.tobytes()
    return body + _CRC.pack(zlib.crc32(body))


def encode(kind: str, seq: int, t: float, values, stream: int = 0) -> bytes:
    """The frame of one sample; a non-finite value is a bug of the sender, so it raises."""
    if kind not in KIND_CODES:
        raise ValueError(f"kind must be one of {tuple(KIND_CODES)}, got {kind!r}")
    vals = np.asarray(values, dtype=float).reshape(-1)
    if not 1 <= vals.size <= MAX_VALUES:
        raise ValueError(f"a sample carries 1..{MAX_VALUES} values, got {vals.size}")
    if not (np.all(np.isfinite(vals)) and math.isfinite(t)):
        raise ValueError(f"refusing to send non-finite {kind}: t={t}, values={vals.tolist()}")
    if not (0 <= seq < 2**64 and 0 <= stream < 2**32):
        raise ValueError(f"seq must fit uint64 and stream uint32, got seq={seq}, stream={stream}")
    return pack_raw(KIND_CODES[kind], stream, seq, t, vals)


def decode(data: bytes) -> WireSample:
    """Parse and check one frame; any defect raises ``WireError`` (never another exception)."""
    size = len(data)
    if size < HEADER_SIZE + CRC_SIZE:
        raise WireError("bad_length", f"{size} bytes, shorter than the {HEADER_SIZE + CRC_SIZE}-byte minimum")
    magic, version, kind_code, stream, seq, t, n, _flags = _HEADER.unpack_from(data)
    if magic != MAGIC:
        raise WireError("bad_magic", f"starts with {magic!r}, not {MAGIC!r}")
    if version != VERSION:
        raise WireError("bad_version", f"version {version}, this receiver speaks {VERSION}")
    if size != frame_size(n):
        raise WireError("bad_length", f"{size} bytes, but n={n} values need {frame_size(n)}")
    (crc,) = _CRC.unpack_from(data, size - CRC_SIZE)
    if crc != zlib.crc32(memoryview(data)[: size - CRC_SIZE]):
        raise WireError("bad_crc", "CRC-32 does not match the frame")
    kind = KIND_NAMES.get(kind_code)
    if kind is None:
        raise WireError("bad_kind", f"kind code {kind_code}, known: {KIND_NAMES}")
    if n < 1:
        raise WireError("bad_length", "a sample must carry at least one value")
    values = np.frombuffer(data, dtype="<f8", count=n, offset=HEADER_SIZE).astype(float)
    if not (math.isfinite(t) and np.all(np.isfinite(values))):
        raise WireError("non_finite", f"t={t}, values={values.tolist()}")
    return WireSample(kind=kind, seq=seq, t=t, values=values, stream=stream)
