"""CAN FD transport: one 64-byte frame per sample, laid out by ``runtime/neuroctl.dbc``.

Why CAN FD and this layout (docs/protocol.md, "CAN"): values travel as IEEE doubles so a lockstep
SIL run over CAN reproduces the in-process simulation exactly; 64 data bytes hold the sequence
number, the sender's stream id, the timestamp, up to five doubles (values, then in y frames the
input the gateway applied), a rolling counter and a CRC.  On a keyed link a 16-byte MAC takes the
place of the last two doubles, so a frame holds three.  Classic CAN (8 bytes) could carry one
double and nothing else.

Checks on every received frame, in order: size (oversize before the bytes are copied), length,
CRC (covers the frame ID, so a frame sent on the wrong ID fails too), version, MAC on a keyed
link, value counts, finite values, then the rolling counter (an equal counter is a repeated
frame; a gap counts lost frames) and the sample's (stream, seq) order and takeover rules.
Sample frames are packed with ``struct`` at the DBC's positions (a test decodes them with
cantools and the DBC); the status frame is packed by cantools from the DBC.
"""

from __future__ import annotations

import errno
import functools
import math
import struct
import time
import zlib
from pathlib import Path

import numpy as np
from neuroctl.runtime.fallback import OTHER_REASON_CODE, REASON_CODES, REASON_NAMES
from neuroctl.runtime.transport.auth import frame_mac, mac_ok
from neuroctl.runtime.transport.base import ROLES, Counters, Sample, Transport
from neuroctl.runtime.transport.can_classic import CLASSIC_MAX_NODE_ID, PIECES, Assembler, piece_id, split
from neuroctl.runtime.transport.errors import TransportOpenError, TransportUnavailable
from neuroctl.runtime.transport.sequence import (
    DEFAULT_SILENCE_S,
    FrameCounter,
    LinkStats,
    ReplyCache,
    SequenceGate,
    accept_sample,
    new_stream_id,
)
from neuroctl.runtime.wire import all_finite, float_list

DBC_PATH = Path(__file__).resolve().parents[1] / "neuroctl.dbc"
MESSAGE_FOR_KIND = {"y": "NC_Y", "u": "NC_U", "setpoint": "NC_SETPOINT"}
STATUS_MESSAGE = "NC_STATUS"
NODE_ID_STRIDE = 0x10  # node n uses the DBC's IDs + 16 n, so up to 64 loops share one bus
MAX_NODE_ID = 63
MAX_VALUES = 5           # doubles in a sample frame: values, then u_applied in y frames
MAX_VALUES_KEYED = 3     # with a MAC in bytes 44..59
FRAME_SIZE = 64
VERSION = 2
FLAG_MAC = 0x01
_HEAD = struct.Struct("<BBBBIId")  # Counter, Count|Applied<<4, Version, Flags, Seq, Stream, Time
VALUES_OFFSET = _HEAD.size         # 20
MAC_OFFSET = VALUES_OFFSET + 8 * MAX_VALUES_KEYED  # 44
CRC_OFFSET = 60
SEQ_MODULUS = 2**32
POLL_FRAMES_MAX = 64  # raw frames one receive still reads off the bus once its timeout has passed
UINT32_MAX = 2**32 - 1

SENDS = {"controller": ("u",), "plant": ("y",), "operator": ("setpoint",)}
RECEIVES = {"controller": ("y", "setpoint"), "plant": ("u",), "operator": ()}


@functools.cache
def load_dbc():
    """The shipped DBC as a cantools database (cached; cantools is imported only here)."""
    import cantools

    return cantools.database.load_file(str(DBC_PATH))


def dbc_for_node(node_id: int):
    """The DBC with every frame ID moved to ``node_id``'s, e.g. to decode node 3 in a CAN tool."""
    import copy

    db = copy.deepcopy(load_dbc())
    for message in db.messages:
        message.frame_id += NODE_ID_STRIDE * node_id
    db.refresh()
    return db


def frame_crc(frame_id: int, covered: bytes) -> int:
    """CRC-32 (zlib, IEEE 802.3) of the frame ID as uint32 LE followed by the covered data bytes."""
    return zlib.crc32(covered, zlib.crc32(struct.pack("<I", frame_id)))


def pack_sample(frame_id: int, counter: int, seq: int, stream: int, t: float, values, u_applied=(),
                key: bytes | None = None, *, version: int = VERSION) -> bytes:
    """The 64 data bytes of a sample frame (docs/protocol.md, "Sample frames"); no checks."""
    vals, applied = float_list(values), float_list(u_applied)
    return _packfloat_list(frame_id, counter, seq, stream, t, vals, applied, key, version)


def _packfloat_list(frame_id: int, counter: int, seq: int, stream: int, t: float, vals: list[float],
                 applied: list[float], key: bytes | None, version: int = VERSION) -> bytes:
    # struct on Python floats: for five values numpy's per-call overhead would be most of the cost.
    n, m = len(vals), len(applied)
    flags = FLAG_MAC if key is not None else 0
    data = bytearray(FRAME_SIZE)
    _HEAD.pack_into(data, 0, counter & 0xFF, (n & 0x0F) | ((m & 0x0F) << 4), version, flags,
                    seq % SEQ_MODULUS, stream, t)
    struct.pack_into(f"<{n + m}d", data, VALUES_OFFSET, *vals, *applied)
    if key is not None:
        data[MAC_OFFSET:CRC_OFFSET] = frame_mac(key, struct.pack("<I", frame_id) + bytes(data[:MAC_OFFSET]))
    struct.pack_into("<I", data, CRC_OFFSET, frame_crc(frame_id, memoryview(data)[:CRC_OFFSET]))
    return bytes(data)


class _Layout:
    """One DBC message and where its CRC sits, checked once when the transport opens."""

    def __init__(self, message, frame_id: int) -> None:
        crc = message.get_signal_by_name("CRC")
        if crc.length != 32 or crc.start % 8 or crc.byte_order != "little_endian":
            raise ValueError(f"{DBC_PATH.name}: {message.name}.CRC must be a byte-aligned little-endian uint32")
        self.message, self.frame_id, self.length = message, frame_id, message.length
        self.crc_offset = crc.start // 8

    def pack(self, signals: dict) -> bytes:
        data = bytearray(self.message.encode(signals))
        struct.pack_into("<I", data, self.crc_offset, frame_crc(self.frame_id, bytes(data[: self.crc_offset])))
        return bytes(data)

    def crc_ok(self, data: bytes) -> bool:
        (stored,) = struct.unpack_from("<I", data, self.crc_offset)
        return stored == frame_crc(self.frame_id, bytes(data[: self.crc_offset]))

    def unpack(self, data: bytes) -> dict:
        return self.message.decode(data, decode_choices=False, scaling=False)

# The interface does not exist (yet) or is down: at boot the driver or `ip link set up` may
# simply not have run yet, so these are "not there yet", not a configuration error.
_NOT_THERE_YET = {errno.ENODEV, errno.ENXIO, errno.ENETDOWN}


class CanTransport(Transport):
    """One role's view of a control loop on a CAN FD bus (python-can: socketcan, or virtual in tests)."""

    def __init__(
        self, role: str, n_u: int = 1, n_y: int = 1, *, interface: str | None = "socketcan",
        channel: str | int | None = "can0", node_id: int = 0, bitrate: int | None = None,
        data_bitrate: int | None = None, bitrate_switch: bool = True, key: bytes | None = None,
        silence_s: float = DEFAULT_SILENCE_S, fd: bool = True, bus_options: dict | None = None,
    ) -> None:
        if role not in ROLES:
            raise ValueError(f"role must be one of {ROLES}, got {role!r}")
        max_node = MAX_NODE_ID if fd else CLASSIC_MAX_NODE_ID
        if not 0 <= node_id <= max_node:
            raise ValueError(f"node_id must be 0..{max_node}, got {node_id}")
        capacity = MAX_VALUES if key is None else MAX_VALUES_KEYED
        if max(n_u, n_y) > capacity:
            raise ValueError(f"a CAN frame carries at most {capacity} values{' with a MAC' if key else ''}; "
                             f"this loop has n_u={n_u}, n_y={n_y} (use the Zenoh transport)")
        self.role, self.n_u, self.n_y = role, n_u, n_y
        self.interface, self.channel, self.node_id = interface, channel, node_id
        self.bitrate, self.data_bitrate, self.bitrate_switch = bitrate, data_bitrate, bitrate_switch
        # interface/channel None: python-can's own configuration (can.ini, CAN_INTERFACE, ...) decides.
        self.fd, self.bus_options = fd, dict(bus_options or {})
        self.key, self.capacity = key, capacity
        self._pieces: dict[int, tuple[str, int]] = {}   # classic: piece ID -> (kind, piece)
        self._assemblers: dict[str, Assembler] = {}
        self.counters = Counters()
        self.link = LinkStats()
        self.stream = new_stream_id()
        self.tap = None  # a fault injector (sim_bridge.faults) between this end and the bus, or None
        self._gate = SequenceGate(self.link, modulus=SEQ_MODULUS, silence_s=silence_s)
        self._frames = FrameCounter(self.link, 256)
        self._reply = ReplyCache()
        self._tx_counter: dict[int, int] = {}
        self._ready: list[tuple[str, bytes]] = []
        self._bus = None
        self._can = None  # the python-can module, imported when the bus opens
        self._layouts: dict[str, _Layout] = {}
        self._kind_of_id: dict[int, str] = {}

    def describe(self) -> str:
        """One line for ``run --check``: profile, interface, channel, node."""
        rate = f", {self.bitrate} bit/s" if self.bitrate else ""
        return (f"CAN {'FD' if self.fd else 'classic (8-byte frames)'} on {self.interface}:{self.channel}{rate}, "
                f"node {self.node_id}")

    def frame_id(self, kind: str) -> int:
        """The CAN ID of ``kind`` ("y", "u", "setpoint" or "status") for this node."""
        return self._layouts[kind].frame_id

    # -- lifecycle ---------------------------------------------------------------------------
    def open(self) -> None:
        import can

        self._can = can
        db = load_dbc()
        shift = NODE_ID_STRIDE * self.node_id
        names = {**MESSAGE_FOR_KIND, "status": STATUS_MESSAGE}
        for kind, name in names.items():
            message = db.get_message_by_name(name)
            self._layouts[kind] = _Layout(message, message.frame_id + shift)
        receives = RECEIVES[self.role] + (("status",) if self.role == "operator" else ())
        self._kind_of_id = {self._layouts[k].frame_id: k for k in receives}
        if self.fd:
            ids = list(self._kind_of_id)
        else:  # classic CAN: each frame arrives as pieces on IDs of their own (runtime/neuroctl_classic.dbc)
            self._pieces = {piece_id(self.node_id, k, p): (k, p) for k in receives for p in range(PIECES)}
            self._assemblers = {k: Assembler(k) for k in receives}
            ids = list(self._pieces)
        # Filters let socketcan drop other traffic in the kernel; exact 11-bit matches.
        filters = [{"can_id": fid, "can_mask": 0x7FF, "extended": False} for fid in ids]
        # Our keys first, then whatever else the deploy file passes to python-can; interface and
        # channel only where given, so python-can's can.ini / CAN_INTERFACE / CAN_CHANNEL apply.
        kwargs: dict = {"fd": self.fd, "can_filters": filters or None, "receive_own_messages": False}
        for name in ("interface", "channel", "bitrate", "data_bitrate"):
            if getattr(self, name) is not None:
                kwargs[name] = getattr(self, name)
        kwargs.update(self.bus_options)
        where = f"{self.interface or '(python-can config)'}:{self.channel if self.channel is not None else '?'}"
        try:
            self._bus = can.Bus(**kwargs)
        except (can.CanError, OSError, ValueError, TypeError, ImportError, NotImplementedError) as exc:
            if isinstance(exc, OSError) and exc.errno in _NOT_THERE_YET:
                raise TransportUnavailable(f"CAN bus {where} is not there yet: {exc} (a service manager may "
                                           "retry once the interface is up)") from None
            hint = ("a socketcan interface must be up in FD mode: ip link set can0 up type can bitrate 500000 "
                    "dbitrate 2000000 fd on" if self.fd else "a socketcan interface must be up: ip link set can0 "
                    "up type can bitrate 500000")
            raise TransportOpenError(f"cannot open {'CAN FD' if self.fd else 'classic CAN'} bus {where}: "
                                     f"{type(exc).__name__}: {exc} ({hint})") from None

    def close(self) -> None:
        if self._bus is not None:
            try:
                self._bus.shutdown()
            finally:
                self._bus = None

    # -- sending -----------------------------------------------------------------------------
    def send(self, kind: str, seq: int, t: float, values: np.ndarray, u_applied: np.ndarray | None = None) -> None:
        if kind not in SENDS[self.role]:
            raise ValueError(f"a {self.role} does not send {kind!r} (it sends {SENDS[self.role]})")
        vals = float_list(values)
        expected = self.n_u if kind == "u" else self.n_y
        if len(vals) != expected:
            raise ValueError(f"{kind} has {expected} values here, got {len(vals)}")
        if not (all_finite(vals) and math.isfinite(t)):
            raise ValueError(f"refusing to send non-finite {kind}: t={t}, values={vals}")
        applied = float_list(() if u_applied is None or kind != "y" else u_applied)
        if len(vals) + len(applied) > self.capacity or not all_finite(applied):
            applied = []  # no room (or nothing sound) to read back: the frame goes without it
        layout = self._layouts[kind]
        counter = self._next_counter(layout.frame_id)
        data = _packfloat_list(layout.frame_id, counter, seq, self.stream, float(t), vals, applied, self.key)
        frames = [data] if self.tap is None else self.tap.outgoing(kind, data)
        if all([self._put(layout.frame_id, frame) for frame in frames]):
            self.counters.sent += 1
        if kind == "u":
            self._reply.remember(seq, t, vals)

    def codec(self) -> CanCodec:
        """How a fault injector reads and forges this transport's frames."""
        return CanCodec(self)

    def send_status(self, status: dict) -> None:
        if self.role != "controller":
            raise ValueError(f"only the controller publishes status, not a {self.role}")
        self._send_frame(self._layouts["status"], status_signals(status, self.stream))

    def _send_frame(self, layout: _Layout, signals: dict) -> None:
        signals["Counter"] = self._next_counter(layout.frame_id)
        if self._put(layout.frame_id, layout.pack(signals)):
            self.counters.sent += 1

    def _next_counter(self, frame_id: int) -> int:
        counter = (self._tx_counter.get(frame_id, -1) + 1) & 0xFF
        self._tx_counter[frame_id] = counter
        return counter

    def _put(self, frame_id: int, data: bytes) -> bool:
        can = self._can
        if not self.fd:
            return self._put_classic(frame_id, data)
        return self._send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False, is_fd=True,
                                      bitrate_switch=self.bitrate_switch))

    def _send(self, msg) -> bool:
        try:
            self._bus.send(msg, timeout=0.05)
        except self._can.CanError:
            # A full transmit queue or a bus-off is the bus's state, not a bug here: count it and
            # go on; lockstep recovers (the gateway asks again), periodic sends again next tick.
            self.link.send_errors += 1
            return False
        return True

    def _put_classic(self, frame_id: int, data: bytes) -> bool:
        """One FD frame as its classic pieces (can_classic.py); a piece that cannot go ends the frame there."""
        can = self._can
        kind = next(k for k, lay in self._layouts.items() if lay.frame_id == frame_id)
        if len(data) != 64:  # only a fault injector makes these; classic CAN cannot carry them
            self.link.send_errors += 1
            return False
        for piece, chunk in split(kind, data):
            if not self._send(can.Message(arbitration_id=piece_id(self.node_id, kind, piece), data=chunk,
                                          is_extended_id=False, is_fd=False)):
                return False
        return True

    # -- receiving ---------------------------------------------------------------------------
    def recv(self, timeout_s: float) -> Sample | None:
        deadline = time.monotonic() + timeout_s
        while True:
            got = self._next_frame(deadline)
            if got is None:
                return None
            kind, sample = got
            if kind != "status":
                return sample

    def recv_status(self, timeout_s: float) -> dict | None:
        """Operator: the next status frame as a record (see ``status_record``), or None after ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while True:
            got = self._next_frame(deadline)
            if got is None:
                return None
            kind, fields = got
            if kind == "status":
                return status_record(fields)

    def _next_frame(self, deadline: float) -> tuple[str, object] | None:
        """The next frame that passes the frame checks: a Sample candidate, or a status frame's signals."""
        while True:
            got = self._next_raw(deadline)
            if got is None:
                return None
            kind, data = got
            self.counters.received += 1
            if len(data) > FRAME_SIZE:
                self.counters.reject("oversize")
                continue
            if len(data) != FRAME_SIZE:
                self.counters.reject("bad_length")
                continue
            layout = self._layouts[kind]
            if not layout.crc_ok(data):
                self.counters.reject("bad_crc")
                continue
            if kind == "status":
                return kind, layout.unpack(data)
            sample = self._decode_sample(kind, layout.frame_id, data)
            if sample is not None:
                return kind, sample

    def _next_raw(self, deadline: float) -> tuple[str, bytes] | None:
        """The next frame on one of our IDs as (kind, data), through the fault tap if there is one.

        Past the deadline (``recv(0)`` included) frames already on the bus are still read, up to
        POLL_FRAMES_MAX of them, so a poll finds a frame that is waiting, even one sent as pieces.
        """
        polls = 0
        while True:
            if self.tap is not None:
                self._ready.extend(self.tap.due())
            if self._ready:
                return self._ready.pop(0)
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                if polls == POLL_FRAMES_MAX:
                    return None
                polls, remaining = polls + 1, 0.0
            msg = self._bus.recv(timeout=remaining)
            if msg is None:
                return None
            if not self.fd:
                got = self._classic_frame(msg)
                if got is None:
                    continue
                if self.tap is None:
                    return got
                self._ready.extend((got[0], d) for d in self.tap.incoming(*got))
                continue
            kind = self._kind_of_id.get(msg.arbitration_id)
            if kind is None or msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id:
                continue  # someone else's traffic (virtual buses do not filter by ID)
            if len(msg.data) > FRAME_SIZE:  # only a virtual bus carries these; never copy them
                self.counters.received += 1
                self.counters.reject("oversize")
                continue
            data = bytes(msg.data)
            if self.tap is None:
                return kind, data
            self._ready.extend((kind, d) for d in self.tap.incoming(kind, data))

    def _classic_frame(self, msg) -> tuple[str, bytes] | None:
        """A classic piece into its kind's assembler: the whole FD frame when its last piece came."""
        where = self._pieces.get(msg.arbitration_id)
        if where is None or msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id:
            return None
        kind, piece = where
        asm = self._assemblers[kind]
        before = asm.incomplete
        frame = asm.add(piece, bytes(msg.data[:8]) if len(msg.data) == 8 and not msg.is_fd else b"")
        for _ in range(asm.incomplete - before):  # a frame that lost pieces, or a piece out of one
            self.counters.received += 1
            self.counters.reject("incomplete_frame")
        return None if frame is None else (kind, frame)

    def _decode_sample(self, kind: str, frame_id: int, data: bytes) -> Sample | None:
        counter, count, version, flags, seq, stream, t = _HEAD.unpack_from(data)
        if version != VERSION:
            self.counters.reject("bad_version")
            return None
        has_mac = bool(flags & FLAG_MAC)
        if has_mac != (self.key is not None) or (has_mac and not mac_ok(
                self.key, struct.pack("<I", frame_id) + data[:MAC_OFFSET], data[MAC_OFFSET:CRC_OFFSET])):
            self.counters.reject("bad_mac")
            return None
        n, m = count & 0x0F, count >> 4
        if n != (self.n_u if kind == "u" else self.n_y) or m not in (0, self.n_u) or (m and kind != "y") \
                or n + m > self.capacity:
            self.counters.reject("wrong_count")
            return None
        vals = struct.unpack_from(f"<{n + m}d", data, VALUES_OFFSET)
        if not (math.isfinite(t) and all_finite(vals)):
            self.counters.reject("non_finite")
            return None
        sample = Sample(kind=kind, seq=seq, t=t, values=np.array(vals[:n]), u_applied=np.array(vals[n:]) if m else None)
        reason = accept_sample(self._gate, self._frames, sample, stream, counter)
        if reason is None:
            return sample
        self.counters.reject(reason)
        if reason == "repeated_seq" and kind == "y" and self.role == "controller":
            cached = self._reply.reply_for(sample.seq)
            if cached is not None:
                self.send("u", *cached)
                self.link.resent += 1
        return None


class CanCodec:
    """Reads and forges this transport's sample frames, for a fault injector (sim_bridge.faults)."""

    oversize = 72  # beyond CAN FD's 64 bytes: only a virtual bus can carry it

    def __init__(self, transport: CanTransport) -> None:
        self.transport = transport

    def peek(self, frame: bytes) -> tuple[int, int, float, int] | None:
        if len(frame) != FRAME_SIZE:
            return None
        counter, _, _, _, seq, stream, t = _HEAD.unpack_from(frame)
        return stream, seq, t, counter

    def forge(self, kind: str, stream: int, seq: int, t: float, values, counter: int, *, signed: bool,
              u_applied=()) -> bytes:
        tr = self.transport
        key = tr.key if signed else (None if tr.key is None else b"\0" * 32)
        return pack_sample(tr.frame_id(kind), counter, seq, stream, t, values, u_applied, key)

    def count(self, frame: bytes) -> int:
        return frame[1] & 0x0F

    @staticmethod
    def far_ahead(seq: int, r: int) -> int:
        """A seq as far ahead as 32 bits can say (half the ring): CAN's 'seq near 2**64'."""
        return seq + 2**31 - 1 - r

    def garbage(self, rng) -> bytes:
        return bytes(rng.integers(0, 256, FRAME_SIZE, dtype=np.uint8))


# -- the status frame ------------------------------------------------------------------------
def _u32(value) -> int:
    return int(min(max(int(value or 0), 0), UINT32_MAX))


def _total(counts) -> int:
    if isinstance(counts, dict):
        return sum(_total(v) for v in counts.values())
    return int(counts or 0)


def status_signals(status: dict, stream: int) -> dict:
    """The NC_STATUS signals summarising a loop status record (runtime/loop.py, docs/protocol.md)."""
    rejected = status.get("rejected") or {}
    reason = status.get("fallback_reason")
    return {
        "Mode": 1 if status.get("mode") == "fallback" else 0,
        "Stale": 1 if status.get("stale") else 0,
        "FallbackReason": REASON_CODES.get(reason, OTHER_REASON_CODE),
        "Steps": _u32(status.get("steps")),
        "Uptime": float(status.get("uptime_s") or 0.0),
        "RejectedTransport": _u32(_total(rejected.get("transport", {}))),
        "RejectedLoop": _u32(_total(rejected.get("loop", {}))),
        "RejectedCore": _u32(_total(rejected.get("core", {}))),
        "DeadlineMisses": _u32(status.get("deadline_misses")),
        "StalePeriods": _u32(status.get("stale_periods")),
        "FallbackSteps": _u32(_total(status.get("fallback_steps", {}))),
        "LastStepUs": float(status.get("last_step_us") or 0.0),
        "MaxStepUs": float(status.get("max_step_us") or 0.0),
        "Received": _u32(status.get("received")),
        "Sent": _u32(status.get("sent")),
        "Stream": stream,
        "CRC": 0,
    }


def status_record(fields: dict) -> dict:
    """An NC_STATUS frame's signals as a record shaped like the JSON status (the summarised subset)."""
    code = int(fields["FallbackReason"])
    return {
        "format": "neuroctl.status-can/1",
        "mode": "fallback" if int(fields["Mode"]) else "model",
        "stale": bool(int(fields["Stale"])),
        "fallback_reason": REASON_NAMES.get(code, "other"),
        "steps": int(fields["Steps"]),
        "uptime_s": float(fields["Uptime"]),
        "rejected_total": {"transport": int(fields["RejectedTransport"]), "loop": int(fields["RejectedLoop"]),
                           "core": int(fields["RejectedCore"])},
        "deadline_misses": int(fields["DeadlineMisses"]),
        "stale_periods": int(fields["StalePeriods"]),
        "fallback_steps_total": int(fields["FallbackSteps"]),
        "last_step_us": float(fields["LastStepUs"]),
        "max_step_us": float(fields["MaxStepUs"]),
        "received": int(fields["Received"]),
        "sent": int(fields["Sent"]),
    }
