"""CAN FD transport: one 64-byte frame per sample, laid out by ``runtime/neuroctl.dbc``.

Why CAN FD and this layout (docs/protocol.md, "CAN"): values travel as IEEE doubles so a lockstep
SIL run over CAN reproduces the in-process simulation exactly; 64 data bytes hold the sequence
number, the timestamp, up to five doubles, the sender's stream id, a rolling counter and a CRC.
Classic CAN (8 bytes) could carry one double and nothing else.

Checks on every received frame, in order: length, CRC (covers the frame ID, so a frame sent on
the wrong ID fails too), rolling counter (an equal counter is a repeated frame and is rejected;
a gap counts lost frames), value count, finite values, then the sample's (stream, seq) order.
Signals are packed and unpacked by cantools from the DBC, so any CAN tool with the DBC decodes
the traffic; only the CRC is patched in after packing, at the CRC signal's position.
"""

from __future__ import annotations

import functools
import math
import struct
import time
import zlib
from pathlib import Path

import numpy as np
from neuroctl.runtime.fallback import OTHER_REASON_CODE, REASON_CODES, REASON_NAMES
from neuroctl.runtime.transport.base import ROLES, Counters, Sample, Transport
from neuroctl.runtime.transport.errors import TransportOpenError
from neuroctl.runtime.transport.sequence import LinkStats, ReplyCache, SequenceGate, new_stream_id

DBC_PATH = Path(__file__).resolve().parents[1] / "neuroctl.dbc"
MESSAGE_FOR_KIND = {"y": "NC_Y", "u": "NC_U", "setpoint": "NC_SETPOINT"}
STATUS_MESSAGE = "NC_STATUS"
NODE_ID_STRIDE = 0x10  # node n uses the DBC's IDs + 16 n, so up to 64 loops share one bus
MAX_NODE_ID = 63
MAX_VALUES = 5
INTERFACES = ("socketcan", "virtual")
SEQ_MODULUS = 2**32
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


class _Layout:
    """One DBC message and where its CRC sits, checked once when the transport opens."""

    def __init__(self, message, frame_id: int) -> None:
        crc = message.get_signal_by_name("CRC")
        if crc.length != 32 or crc.start % 8 or crc.byte_order != "little_endian":
            raise ValueError(f"{DBC_PATH.name}: {message.name}.CRC must be a byte-aligned little-endian uint32")
        self.message, self.frame_id, self.length = message, frame_id, message.length
        self.crc_offset = crc.start // 8
        self.zero_values = {f"Value{i}": 0.0 for i in range(MAX_VALUES)}

    def pack(self, signals: dict) -> bytes:
        data = bytearray(self.message.encode(signals))
        struct.pack_into("<I", data, self.crc_offset, frame_crc(self.frame_id, bytes(data[: self.crc_offset])))
        return bytes(data)

    def crc_ok(self, data: bytes) -> bool:
        (stored,) = struct.unpack_from("<I", data, self.crc_offset)
        return stored == frame_crc(self.frame_id, bytes(data[: self.crc_offset]))

    def unpack(self, data: bytes) -> dict:
        return self.message.decode(data, decode_choices=False, scaling=False)


class CanTransport(Transport):
    """One role's view of a control loop on a CAN FD bus (python-can: socketcan, or virtual in tests)."""

    def __init__(
        self, role: str, n_u: int = 1, n_y: int = 1, *, interface: str = "socketcan", channel: str = "can0",
        node_id: int = 0, bitrate: int | None = None, data_bitrate: int | None = None, bitrate_switch: bool = True,
    ) -> None:
        if role not in ROLES:
            raise ValueError(f"role must be one of {ROLES}, got {role!r}")
        if interface not in INTERFACES:
            raise ValueError(f"interface must be one of {INTERFACES}, got {interface!r}")
        if not 0 <= node_id <= MAX_NODE_ID:
            raise ValueError(f"node_id must be 0..{MAX_NODE_ID}, got {node_id}")
        if max(n_u, n_y) > MAX_VALUES:
            raise ValueError(f"a CAN frame carries at most {MAX_VALUES} values; this loop has n_u={n_u}, "
                             f"n_y={n_y} (use the Zenoh transport)")
        self.role, self.n_u, self.n_y = role, n_u, n_y
        self.interface, self.channel, self.node_id = interface, channel, node_id
        self.bitrate, self.data_bitrate, self.bitrate_switch = bitrate, data_bitrate, bitrate_switch
        self.counters = Counters()
        self.link = LinkStats()
        self.stream = new_stream_id()
        self._gate = SequenceGate(self.link, modulus=SEQ_MODULUS)
        self._reply = ReplyCache()
        self._tx_counter: dict[int, int] = {}
        self._rx_counter: dict[int, tuple[int, int]] = {}  # frame id -> (stream, last counter)
        self._bus = None
        self._can = None  # the python-can module, imported when the bus opens
        self._layouts: dict[str, _Layout] = {}
        self._kind_of_id: dict[int, str] = {}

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
        # Filters let socketcan drop other traffic in the kernel; exact 11-bit matches.
        filters = [{"can_id": fid, "can_mask": 0x7FF, "extended": False} for fid in self._kind_of_id]
        kwargs: dict = {"fd": True, "can_filters": filters or None, "receive_own_messages": False}
        if self.bitrate is not None:
            kwargs["bitrate"] = self.bitrate
        if self.data_bitrate is not None:
            kwargs["data_bitrate"] = self.data_bitrate
        try:
            self._bus = can.Bus(interface=self.interface, channel=self.channel, **kwargs)
        except (can.CanError, OSError, ValueError) as exc:
            raise TransportOpenError(f"cannot open CAN FD bus {self.interface}:{self.channel}: {exc} (a socketcan "
                                     "interface must be up in FD mode: ip link set can0 up type can bitrate "
                                     "500000 dbitrate 2000000 fd on)") from None

    def close(self) -> None:
        if self._bus is not None:
            try:
                self._bus.shutdown()
            finally:
                self._bus = None

    # -- sending -----------------------------------------------------------------------------
    def send(self, kind: str, seq: int, t: float, values: np.ndarray) -> None:
        if kind not in SENDS[self.role]:
            raise ValueError(f"a {self.role} does not send {kind!r} (it sends {SENDS[self.role]})")
        vals = np.asarray(values, dtype=float).reshape(-1)
        expected = self.n_u if kind == "u" else self.n_y
        if vals.size != expected:
            raise ValueError(f"{kind} has {expected} values here, got {vals.size}")
        if not (np.all(np.isfinite(vals)) and math.isfinite(t)):
            raise ValueError(f"refusing to send non-finite {kind}: t={t}, values={vals.tolist()}")
        layout = self._layouts[kind]
        signals = {"Count": vals.size, "Seq": seq % SEQ_MODULUS, "Time": float(t), **layout.zero_values,
                   "Stream": self.stream, "CRC": 0}
        for i, v in enumerate(vals):
            signals[f"Value{i}"] = float(v)
        self._send_frame(layout, signals)
        if kind == "u":
            self._reply.remember(seq, t, vals)

    def send_status(self, status: dict) -> None:
        if self.role != "controller":
            raise ValueError(f"only the controller publishes status, not a {self.role}")
        self._send_frame(self._layouts["status"], status_signals(status, self.stream))

    def _send_frame(self, layout: _Layout, signals: dict) -> None:
        can = self._can
        counter = (self._tx_counter.get(layout.frame_id, -1) + 1) & 0xFF
        self._tx_counter[layout.frame_id] = counter
        signals["Counter"] = counter
        msg = can.Message(arbitration_id=layout.frame_id, data=layout.pack(signals), is_extended_id=False,
                          is_fd=True, bitrate_switch=self.bitrate_switch)
        try:
            self._bus.send(msg, timeout=0.05)
        except can.CanError:
            # A full transmit queue or a bus-off is the bus's state, not a bug here: count it and
            # go on; lockstep recovers (the gateway asks again), periodic sends again next tick.
            self.link.send_errors += 1
            return
        self.counters.sent += 1

    # -- receiving ---------------------------------------------------------------------------
    def recv(self, timeout_s: float) -> Sample | None:
        deadline = time.monotonic() + timeout_s
        while True:
            got = self._next_frame(deadline)
            if got is None:
                return None
            kind, fields = got
            if kind == "status":
                continue
            sample = self._accept(kind, fields)
            if sample is not None:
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

    def _next_frame(self, deadline: float) -> tuple[str, dict] | None:
        """The next frame that passes length, CRC and counter checks, as decoded signals."""
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return None
            msg = self._bus.recv(timeout=remaining)
            if msg is None:
                return None
            kind = self._kind_of_id.get(msg.arbitration_id)
            if kind is None or msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id:
                continue  # someone else's traffic (virtual buses do not filter by ID)
            self.counters.received += 1
            data = bytes(msg.data)
            layout = self._layouts[kind]
            if len(data) != layout.length:
                self.counters.reject("bad_length")
                continue
            if not layout.crc_ok(data):
                self.counters.reject("bad_crc")
                continue
            fields = layout.unpack(data)
            if not self._counter_ok(msg.arbitration_id, int(fields["Stream"]), int(fields["Counter"])):
                self.counters.reject("repeated_frame")
                continue
            return kind, fields

    def _counter_ok(self, frame_id: int, stream: int, counter: int) -> bool:
        """False for a repeated frame; counts the frames a gap says were lost."""
        last = self._rx_counter.get(frame_id)
        self._rx_counter[frame_id] = (stream, counter)
        if last is None or last[0] != stream:
            return True  # first frame, or the sender restarted: its counter starts anywhere
        gap = (counter - last[1]) & 0xFF
        if gap == 0:
            return False
        self.link.lost += gap - 1
        return True

    def _accept(self, kind: str, fields: dict) -> Sample | None:
        n = int(fields["Count"])
        if n != (self.n_u if kind == "u" else self.n_y):
            self.counters.reject("wrong_count")
            return None
        values = np.array([fields[f"Value{i}"] for i in range(n)], dtype=float)
        t = float(fields["Time"])
        if not (math.isfinite(t) and np.all(np.isfinite(values))):
            self.counters.reject("non_finite")
            return None
        reason, seq = self._gate.check(kind, int(fields["Stream"]), int(fields["Seq"]))
        if reason is not None:
            self.counters.reject(reason)
            if reason == "repeated_seq" and kind == "y" and self.role == "controller":
                cached = self._reply.reply_for(seq)
                if cached is not None:
                    self.send("u", *cached)
                    self.link.resent += 1
            return None
        return Sample(kind=kind, seq=seq, t=t, values=values)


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
