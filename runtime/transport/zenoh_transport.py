"""Zenoh transport: samples as ``runtime.wire`` frames on ``<prefix>/{setpoint,y,u}``, status as JSON.

Each subscriber has a Zenoh FIFO channel and one daemon thread that moves raw payloads into one
queue; ``recv`` decodes and checks them on the caller's thread, so the counters have one writer.
(A Python *callback* would run on a non-daemon thread that Zenoh keeps until the subscriber is
undeclared, and a process that forgot ``close`` would then hang at exit.)
Sessions use explicit endpoints and no multicast scouting: a controller must never pick up a
plant it was not told about (docs/protocol.md, "Zenoh configuration").
"""

from __future__ import annotations

import json
import logging
import math
import queue
import threading
import time
from collections import deque
from collections.abc import Sequence

import numpy as np
from neuroctl.runtime import wire
from neuroctl.runtime.transport.base import ROLES, Counters, Sample, Transport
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

DEFAULT_PREFIX = "neuroctl"
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
DEFAULT_CONNECT_TIMEOUT_S = 30.0  # client mode: how long open() waits for a router
QUEUE_SIZE = 256   # payloads waiting for recv; beyond this they are dropped and counted
CHANNEL_SIZE = 64  # Zenoh's own FIFO per subscriber (samples, each up to the router's size limit)
MAX_STATUS_SIZE = 65536

SENDS = {"controller": ("u",), "plant": ("y",), "operator": ("setpoint",)}
RECEIVES = {"controller": ("y", "setpoint"), "plant": ("u",), "operator": ()}
STATUS_KEY = "status"
_log = logging.getLogger("neuroctl.runtime.transport")


def key_for(prefix: str, kind: str) -> str:
    return f"{prefix}/{kind}"


def zenoh_config(listen: Sequence[str], connect: Sequence[str], mode: str = "peer",
                 multicast_scouting: bool = False, config_file: str | None = None):
    """A ``zenoh.Config`` that listens and connects only where told; multicast scouting off by default.

    ``config_file`` (``transport.zenoh_config``: a Zenoh JSON5 file with TLS, access control, ...)
    is read first and ours laid on top of it: the keys set here always win (docs/protocol.md,
    "Zenoh configuration"), so such a file cannot turn scouting on or open another listener.
    """
    import zenoh

    cfg = zenoh.Config.from_file(str(config_file)) if config_file else zenoh.Config()
    cfg.insert_json5("mode", json.dumps(mode))
    cfg.insert_json5("listen/endpoints", json.dumps(list(listen)))
    cfg.insert_json5("connect/endpoints", json.dumps(list(connect)))
    cfg.insert_json5("scouting/multicast/enabled", json.dumps(multicast_scouting))
    # Retry a connect every 0.1 s at first (default 1 s), so whichever side starts first, the
    # link comes up soon after the other; open() does not fail on a peer that is not up yet.
    cfg.insert_json5("connect/retry", json.dumps({"period_init_ms": 100, "period_max_ms": 1000,
                                                  "period_increase_factor": 2}))
    return cfg


class ZenohTransport(Transport):
    """One role's view of a control loop on Zenoh.

    ``listen``/``connect`` are Zenoh endpoints (``tcp/127.0.0.1:7447``); a controller usually
    listens and plant gateways and operators connect to it, or everyone connects to a router.
    """

    def __init__(
        self, role: str, prefix: str = DEFAULT_PREFIX, n_u: int = 1, n_y: int = 1, *,
        listen: Sequence[str] = (), connect: Sequence[str] = (), mode: str = "peer",
        multicast_scouting: bool = False, key: bytes | None = None, silence_s: float = DEFAULT_SILENCE_S,
        config_file: str | None = None, connect_timeout_s: float = DEFAULT_CONNECT_TIMEOUT_S,
    ) -> None:
        if role not in ROLES:
            raise ValueError(f"role must be one of {ROLES}, got {role!r}")
        if not listen and not connect:
            raise ValueError("a Zenoh transport needs at least one listen or connect endpoint")
        self.role, self.prefix, self.n_u, self.n_y = role, prefix.rstrip("/"), n_u, n_y
        self.listen, self.connect, self.mode = list(listen), list(connect), mode
        self.multicast_scouting = multicast_scouting
        self.key = key
        self.config_file = config_file
        self.connect_timeout_s = connect_timeout_s
        self.counters = Counters()
        self.link = LinkStats()
        self.stream = new_stream_id()
        self.tap = None  # a fault injector (sim_bridge.faults) between this end and the wire, or None
        self._gate = SequenceGate(self.link, silence_s=silence_s)
        self._frames = FrameCounter(self.link, wire.COUNTER_MODULUS)
        self._tx_counter: dict[str, int] = {}
        self._reply = ReplyCache()
        # SimpleQueue: one C-level lock per hand-off, a third of queue.Queue's cost (Condition
        # objects in Python); the pump bounds it to QUEUE_SIZE itself.
        self._inbox: queue.SimpleQueue[tuple[str, bytes]] = queue.SimpleQueue()
        self._ready: deque[tuple[str, bytes]] = deque()
        # Largest valid payload per key, checked on the pump thread before the bytes are copied
        # out of Zenoh: an oversize flood never becomes Python objects or fills the inbox.
        self.max_size = {"y": wire.frame_size(n_y, n_u, mac=True), "u": wire.frame_size(n_u, 0, mac=True),
                         "setpoint": wire.frame_size(wire.MAX_VALUES, 0, mac=True), STATUS_KEY: MAX_STATUS_SIZE}
        self._dropped = {"queue_full": 0, "oversize": 0}
        self._dropped_seen = dict(self._dropped)
        self._dropped_total = self._dropped_total_seen = 0  # read without the lock: a fast "nothing new"
        self._overflow_lock = threading.Lock()
        self._session = None
        self._publishers: dict[str, object] = {}
        self._subscribers: list[object] = []
        self._pumps: list[threading.Thread] = []

    # -- lifecycle ---------------------------------------------------------------------------
    def open(self) -> None:
        import zenoh
        from zenoh.handlers import FifoChannel

        self._session = self._open_session(zenoh)
        try:
            for kind in SENDS[self.role]:
                # express: no batching, each sample leaves at once; REAL_TIME ahead of status.
                self._publishers[kind] = self._session.declare_publisher(
                    key_for(self.prefix, kind), express=True, priority=zenoh.Priority.REAL_TIME,
                    congestion_control=zenoh.CongestionControl.BLOCK)
            if self.role == "controller":
                self._publishers[STATUS_KEY] = self._session.declare_publisher(
                    key_for(self.prefix, STATUS_KEY), express=True)
            listens = RECEIVES[self.role] + ((STATUS_KEY,) if self.role == "operator" else ())
            for kind in listens:
                sub = self._session.declare_subscriber(key_for(self.prefix, kind), FifoChannel(CHANNEL_SIZE))
                self._subscribers.append(sub)
                pump = threading.Thread(target=self._pump, args=(kind, sub.handler), daemon=True,
                                        name=f"zenoh-{self.role}-{kind}")
                pump.start()
                self._pumps.append(pump)
        except BaseException:
            self.close()
            raise

    def _open_session(self, zenoh):
        """A session; in client mode retried until a router answers or ``connect_timeout_s`` passes.

        A peer does not need anyone to open (Zenoh retries its connects in the background); a
        client fails at once without a router, and at boot the router may simply not be up yet.
        """
        config = zenoh_config(self.listen, self.connect, self.mode, self.multicast_scouting, self.config_file)
        deadline = time.monotonic() + self.connect_timeout_s
        delay, tries = 0.1, 0
        while True:
            try:
                return zenoh.open(config)
            except zenoh.ZError as exc:
                tries += 1
                extra = f", zenoh_config {self.config_file}" if self.config_file else ""
                where = f"(listen {self.listen}, connect {self.connect}, mode {self.mode}{extra})"
                if self.mode != "client":
                    raise TransportOpenError(f"cannot open a Zenoh session {where}: {exc}") from None
                if time.monotonic() + delay > deadline:
                    raise TransportUnavailable(
                        f"no Zenoh router answered at {', '.join(self.connect)} within {self.connect_timeout_s:g} s "
                        f"({tries} tries; transport.connect_timeout_s); a service manager may retry") from None
                if tries == 1:
                    _log.warning("waiting for a Zenoh router at %s (up to %g s)", ", ".join(self.connect),
                                 self.connect_timeout_s, extra={"event": "router_wait"})
                time.sleep(delay)
                delay = min(delay * 2, 1.0)

    def close(self) -> None:
        # Undeclaring a subscriber closes its channel, which ends its pump thread; then the session.
        for sub in self._subscribers:
            _quietly(sub.undeclare)
        for pub in self._publishers.values():
            _quietly(pub.undeclare)
        # Wait for the pumps to leave Zenoh's recv: a daemon thread still inside native code when
        # the interpreter finalises is killed there, and the process aborts ("FATAL: exception
        # not rethrown") instead of exiting.
        for pump in self._pumps:
            pump.join(timeout=2.0)
        self._subscribers, self._publishers, self._pumps = [], {}, []
        if self._session is not None:
            _quietly(self._session.close)
            self._session = None

    def _pump(self, kind: str, handler) -> None:
        """Daemon thread: the subscriber's channel -> the inbox, until the subscriber is undeclared."""
        inbox, limit = self._inbox, self.max_size[kind]
        while True:
            try:
                payload = handler.recv().payload
            except Exception:  # ZError "channel is empty and closed": undeclared, we are done
                return
            if len(payload) > limit:  # ZBytes knows its length without copying
                self._count_dropped("oversize")
                continue
            if inbox.qsize() >= QUEUE_SIZE:
                self._count_dropped("queue_full")
            else:
                inbox.put((kind, payload.to_bytes()))

    def _count_dropped(self, reason: str) -> None:
        with self._overflow_lock:
            self._dropped[reason] += 1
            self._dropped_total += 1

    def wait_for_subscribers(self, kind: str, timeout_s: float) -> bool:
        """True once someone subscribes to what we publish as ``kind`` (e.g. an operator's set point)."""
        pub = self._publishers[kind]
        deadline = time.monotonic() + timeout_s
        # zenoh 1.x returns a MatchingStatus object here (its stub says bool): read .matching.
        while not getattr(pub.matching_status, "matching", False):
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.005)
        return True

    # -- sending -----------------------------------------------------------------------------
    def send(self, kind: str, seq: int, t: float, values: np.ndarray, u_applied: np.ndarray | None = None) -> None:
        if kind not in SENDS[self.role]:
            raise ValueError(f"a {self.role} does not send {kind!r} (it sends {SENDS[self.role]})")
        counter = self._tx_counter.get(kind, -1) + 1
        self._tx_counter[kind] = counter
        payload = wire.encode(kind, seq, t, values, self.stream, counter=counter, u_applied=u_applied, key=self.key)
        frames = [payload] if self.tap is None else self.tap.outgoing(kind, payload)
        for frame in frames:
            self._publishers[kind].put(frame)
        self.counters.sent += 1
        if kind == "u":
            self._reply.remember(seq, t, values)

    def codec(self) -> ZenohCodec:
        """How a fault injector reads and forges this transport's frames."""
        return ZenohCodec(self)

    def send_status(self, status: dict) -> None:
        if self.role != "controller":
            raise ValueError(f"only the controller publishes status, not a {self.role}")
        self._publishers[STATUS_KEY].put(status_json(status))

    # -- receiving ---------------------------------------------------------------------------
    def recv(self, timeout_s: float) -> Sample | None:
        deadline = time.monotonic() + timeout_s
        while True:
            item = self._next_raw(deadline)
            if item is None:
                return None
            kind, data = item
            if kind == STATUS_KEY:
                continue  # an operator's status records are read with recv_status
            sample = self._accept(kind, data)
            if sample is not None:
                return sample

    def recv_status(self, timeout_s: float) -> dict | None:
        """Operator: the next status record the controller published, or None after ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while True:
            item = self._next_raw(deadline)
            if item is None:
                return None
            kind, data = item
            if kind != STATUS_KEY:
                continue
            self.counters.received += 1
            try:
                record = json.loads(data.decode("utf-8"))
            except (UnicodeDecodeError, ValueError):
                self.counters.reject("bad_status")
                continue
            if not isinstance(record, dict):
                self.counters.reject("bad_status")
                continue
            return record

    def _next_raw(self, deadline: float) -> tuple[str, bytes] | None:
        self._account_dropped()
        while True:
            if self.tap is not None:
                self._ready.extend(self.tap.due())
            if self._ready:
                return self._ready.popleft()
            try:
                kind, data = self._inbox.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                self._account_dropped()
                return None
            self._account_dropped()  # what the pump dropped before this payload, counted first
            if self.tap is None:
                return kind, data
            self._ready.extend((kind, d) for d in self.tap.incoming(kind, data))
            if not self._ready and time.monotonic() >= deadline:
                return None

    def _account_dropped(self) -> None:
        if self._dropped_total == self._dropped_total_seen:  # the common case: one int compare, no lock
            return
        with self._overflow_lock:
            self._dropped_total_seen = self._dropped_total
            new = {r: self._dropped[r] - self._dropped_seen[r] for r in self._dropped}
            self._dropped_seen = dict(self._dropped)
        for reason, count in new.items():
            if count:
                self.counters.received += count
                self.counters.rejected[reason] = self.counters.rejected.get(reason, 0) + count

    def _accept(self, kind: str, data: bytes) -> Sample | None:
        """Decode and check one payload that arrived on ``<prefix>/<kind>``; None if rejected."""
        self.counters.received += 1
        if len(data) > self.max_size[kind]:  # frames a tap injected after the pump's check
            self.counters.reject("oversize")
            return None
        try:
            sample = wire.decode(data, self.key)
        except wire.WireError as exc:
            self.counters.reject(exc.reason)
            return None
        if sample.kind != kind:
            self.counters.reject("kind_mismatch")
            return None
        if sample.values.size != (self.n_u if kind == "u" else self.n_y) or (
                sample.u_applied is not None and sample.u_applied.size != self.n_u):
            self.counters.reject("wrong_count")
            return None
        reason = accept_sample(self._gate, self._frames, sample, sample.stream, sample.counter)
        if reason is not None:
            self.counters.reject(reason)
            if reason == "repeated_seq" and kind == "y":
                self._resend_reply(sample.seq)
            return None
        return sample

    def _resend_reply(self, seq: int) -> None:
        cached = self._reply.reply_for(seq)
        if cached is not None and self.role == "controller":
            self.send("u", *cached)
            self.link.resent += 1


class ZenohCodec:
    """Reads and forges this transport's frames, for a fault injector (sim_bridge.faults)."""

    oversize = 1 << 20  # a 1 MiB payload

    def __init__(self, transport: ZenohTransport) -> None:
        self.transport = transport

    def peek(self, frame: bytes) -> tuple[int, int, float, int] | None:
        """``(stream, seq, t, counter)`` of a frame this end sent (unchecked), or None."""
        if len(frame) < wire.MIN_SIZE:
            return None
        _, _, _, stream, seq, t, _, _, _, counter, _ = wire._HEADER.unpack_from(frame)
        return stream, seq, t, counter

    def forge(self, kind: str, stream: int, seq: int, t: float, values, counter: int, *, signed: bool,
              u_applied=()) -> bytes:
        """A frame as a sender would make it; ``signed`` with the link key (a faulty sender, not an attacker)."""
        key = self.transport.key if signed else None
        raw = wire.pack_raw(wire.KIND_CODES[kind], stream, seq % 2**64, t, values, u_applied=u_applied,
                            counter=counter, key=key)
        if not signed and self.transport.key is not None:  # an attacker's guess at a MAC
            raw = wire.pack_raw(wire.KIND_CODES[kind], stream, seq % 2**64, t, values, u_applied=u_applied,
                                counter=counter, key=b"\0" * 32)
        return raw

    def count(self, frame: bytes) -> int:
        """The number of values in a frame this end sent."""
        return wire._HEADER.unpack_from(frame)[6]

    def garbage(self, rng) -> bytes:
        return bytes(rng.integers(0, 256, int(rng.integers(1, 60)), dtype=np.uint8))  # under every size cap


def status_json(status: dict) -> bytes:
    """Strict JSON (no NaN/Infinity, which many parsers refuse): a non-finite number becomes null."""
    try:
        return json.dumps(status, allow_nan=False).encode()
    except ValueError:
        return json.dumps(_finite_or_none(status), allow_nan=False).encode()


def _finite_or_none(value):
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite_or_none(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite_or_none(v) for v in value]
    return value


def _quietly(fn) -> None:
    try:
        fn()
    except Exception:  # closing must release the rest even if one part fails
        pass
