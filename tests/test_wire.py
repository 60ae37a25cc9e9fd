"""The Zenoh payload (runtime/wire.py): lossless round trips, and every defect refused by name."""

import hashlib
import hmac
import math
import struct
import zlib

import numpy as np
import pytest
from neuroctl.runtime import wire


@pytest.mark.parametrize("values", [[4.2], [1 / 3, -2.5e-300], [math.pi, 1e308, -0.0, 5e-324, 7.0]])
def test_round_trip_is_bit_exact(values):
    data = wire.encode("y", 2**63 + 5, 0.1 + 0.2, values, stream=0xDEADBEEF)
    assert len(data) == wire.frame_size(len(values)) == 36 + 8 * len(values)
    s = wire.decode(data)
    assert (s.kind, s.seq, s.stream) == ("y", 2**63 + 5, 0xDEADBEEF)
    assert s.t == 0.1 + 0.2
    assert s.values.dtype == np.float64
    assert s.values.tobytes() == np.asarray(values, "<f8").tobytes()  # bit for bit, -0.0 included


DOC_EXAMPLE = (  # docs/protocol.md, "Sample frame": y, one value and its readback
    "4e 43 02 01 78 56 34 12 2a 00 00 00 00 00 00 00 00 00 00 00 00 00 45 40 "
    "01 00 01 00 07 00 00 00 cd cc cc cc cc cc 10 40 00 00 00 00 00 00 49 40 c8 4a 89 ea")
DOC_KEYED = (  # the same with the key 00 01 .. 1f
    "4e 43 02 01 78 56 34 12 2a 00 00 00 00 00 00 00 00 00 00 00 00 00 45 40 "
    "01 00 01 01 07 00 00 00 cd cc cc cc cc cc 10 40 00 00 00 00 00 00 49 40 "
    "56 c9 53 75 95 1e 6f 21 0e 82 da c0 66 32 58 91 ea 19 20 cf")


def test_the_documented_example_frames():
    """docs/protocol.md shows these bytes; keep the document and the code in agreement."""
    data = wire.encode("y", 42, 42.0, [4.2], stream=0x12345678, counter=7, u_applied=[50.0])
    assert data.hex(" ") == DOC_EXAMPLE
    key = bytes(range(32))
    keyed = wire.encode("y", 42, 42.0, [4.2], stream=0x12345678, counter=7, u_applied=[50.0], key=key)
    assert keyed.hex(" ") == DOC_KEYED
    # A third party's check, from the document alone: CRC of the first 48 bytes, then the MAC.
    assert keyed[48:52] == struct.pack("<I", zlib.crc32(keyed[:48]))
    assert keyed[52:] == hmac.new(key, keyed[:52], hashlib.sha256).digest()[:16]
    s = wire.decode(keyed, key)
    assert (s.seq, s.counter, s.values.tolist(), s.u_applied.tolist()) == (42, 7, [4.2], [50.0])


def test_a_keyed_link_refuses_frames_without_a_valid_mac():
    key, other = bytes(range(32)), bytes(32)
    plain = wire.encode("u", 1, 1.0, [3.0], stream=9)
    forged = wire.encode("u", 1, 1.0, [3.0], stream=9, key=other)
    tampered = bytearray(wire.encode("u", 1, 1.0, [3.0], stream=9, key=key))
    tampered[-1] ^= 1
    for data in (plain, forged, bytes(tampered)):
        with pytest.raises(wire.WireError) as exc:
            wire.decode(data, key)
        assert exc.value.reason == "bad_mac"
    with pytest.raises(wire.WireError, match="no link key"):
        wire.decode(forged)  # keyed sender, unkeyed receiver: refused, not half-checked


def test_version_1_is_refused_with_the_reason():
    old = bytes.fromhex("4e430101785634122a000000000000000000000000004540010000"
                        "00cdcccccccccc1040ad717e28")
    with pytest.raises(wire.WireError, match="version 1: no frame counter, MAC or readback"):
        wire.decode(old)


def good() -> bytes:
    return wire.encode("u", 7, 7.0, [1.0, 2.0], stream=99)


def with_crc(body: bytes) -> bytes:
    return body + struct.pack("<I", zlib.crc32(body))


def bad_frames() -> dict[str, bytes]:
    g = good()
    body = g[:-4]
    flipped = bytearray(g)
    flipped[34] ^= 0x01
    return {
        "empty": (b"", "bad_length"),
        "garbage": (b"hello, controller: not a frame at all!", "bad_magic"),
        "short": (g[:20], "bad_length"),
        "truncated": (with_crc(body[:-8]), "bad_length"),   # n says 2 values, one present
        "padded": (with_crc(body + b"\0" * 8), "bad_length"),
        "version": (wire.pack_raw(2, 99, 7, 7.0, [1.0, 2.0], version=3), "bad_version"),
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
            data = b"NC\x02" + data  # get past the magic and version checks
        with pytest.raises(wire.WireError):
            wire.decode(data)


def test_encode_refuses_what_decode_would_reject():
    for kwargs in ({"values": [math.nan]}, {"values": []}, {"t": math.inf}, {"seq": -1}, {"kind": "status"}):
        args = {"kind": "y", "seq": 0, "t": 0.0, "values": [1.0], **kwargs}
        with pytest.raises(ValueError):
            wire.encode(**args)
