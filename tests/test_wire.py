"""The Zenoh payload (runtime/wire.py): lossless round trips, and every defect refused by name."""

import math
import struct
import zlib

import numpy as np
import pytest
from neuroctl.runtime import wire


@pytest.mark.parametrize("values", [[4.2], [1 / 3, -2.5e-300], [math.pi, 1e308, -0.0, 5e-324, 7.0]])
def test_round_trip_is_bit_exact(values):
    data = wire.encode("y", 2**63 + 5, 0.1 + 0.2, values, stream=0xDEADBEEF)
    assert len(data) == wire.frame_size(len(values)) == 32 + 8 * len(values)
    s = wire.decode(data)
    assert (s.kind, s.seq, s.stream) == ("y", 2**63 + 5, 0xDEADBEEF)
    assert s.t == 0.1 + 0.2
    assert s.values.dtype == np.float64
    assert s.values.tobytes() == np.asarray(values, "<f8").tobytes()  # bit for bit, -0.0 included


def test_the_documented_example_frame():
    """docs/protocol.md shows these 40 bytes; keep the document and the code in agreement."""
    data = wire.encode("y", 42, 42.0, [4.2], stream=0x12345678)
    assert data.hex(" ") == (
        "4e 43 01 01 78 56 34 12 2a 00 00 00 00 00 00 00 00 00 00 00 00 00 45 40 "
        "01 00 00 00 cd cc cc cc cc cc 10 40 ad 71 7e 28")


def good() -> bytes:
    return wire.encode("u", 7, 7.0, [1.0, 2.0], stream=99)


def with_crc(body: bytes) -> bytes:
    return body + struct.pack("<I", zlib.crc32(body))


def bad_frames() -> dict[str, bytes]:
    g = good()
    body = g[:-4]
    flipped = bytearray(g)
    flipped[30] ^= 0x01
    return {
        "empty": (b"", "bad_length"),
        "garbage": (b"hello, controller: not a frame at all!", "bad_magic"),
        "short": (g[:20], "bad_length"),
        "truncated": (with_crc(body[:-8]), "bad_length"),   # n says 2 values, one present
        "padded": (with_crc(body + b"\0" * 8), "bad_length"),
        "version": (wire.pack_raw(2, 99, 7, 7.0, [1.0, 2.0], version=2), "bad_version"),
        "magic": (wire.pack_raw(2, 99, 7, 7.0, [1.0, 2.0], magic=b"XX"), "bad_magic"),
        "kind": (wire.pack_raw(9, 99, 7, 7.0, [1.0, 2.0]), "bad_kind"),
        "no values": (wire.pack_raw(2, 99, 7, 7.0, []), "bad_length"),
        "bit flip": (bytes(flipped), "bad_crc"),
        "nan value": (wire.pack_raw(2, 99, 7, 7.0, [1.0, math.nan]), "non_finite"),
        "inf value": (wire.pack_raw(2, 99, 7, 7.0, [math.inf, 2.0]), "non_finite"),
        "nan time": (wire.pack_raw(2, 99, 7, math.nan, [1.0, 2.0]), "non_finite"),
    }


@pytest.mark.parametrize("name", list(bad_frames()))
def test_every_defect_is_refused_with_its_reason(name):
    data, reason = bad_frames()[name]
    with pytest.raises(wire.WireError) as exc:
        wire.decode(data)
    assert exc.value.reason == reason, exc.value


def test_random_garbage_never_raises_anything_but_wire_error():
    rng = np.random.default_rng(0)
    for n in range(2000):
        data = rng.integers(0, 256, int(rng.integers(0, 80)), dtype=np.uint8).tobytes()
        if n % 3 == 0:
            data = b"NC\x01" + data  # get past the magic and version checks
        with pytest.raises(wire.WireError):
            wire.decode(data)


def test_encode_refuses_what_decode_would_reject():
    for kwargs in ({"values": [math.nan]}, {"values": []}, {"t": math.inf}, {"seq": -1}, {"kind": "status"}):
        args = {"kind": "y", "seq": 0, "t": 0.0, "values": [1.0], **kwargs}
        with pytest.raises(ValueError):
            wire.encode(**args)
