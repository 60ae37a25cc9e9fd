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
import math
import queue
import threading
import time
from collections.abc import Sequence

import numpy as np
from neuroctl.runtime import wire
from neuroctl.runtime.transport.base import ROLES, Counters, Sample, Transport
from neuroctl.runtime.transport.errors import TransportOpenError
from neuroctl.runtime.transport.sequence import LinkStats, ReplyCache, SequenceGate, new_stream_id

DEFAULT_PREFIX = "neuroctl"
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
QUEUE_SIZE = 4096  # samples waiting for recv; beyond this they are dropped and counted

SENDS = {"controller": ("u",), "plant": ("y",), "operator": ("setpoint",)}
RECEIVES = {"controller": ("y", "setpoint"), "plant": ("u",), "operator": ()}
STATUS_KEY = "status"


def key_for(prefix: str, kind: str) -> str:
    return f"{prefix}/{kind}"


def zenoh_config(listen: Sequence[str], connect: Sequence[str], mode: str = "peer",
                 multicast_scouting: bool = False):
    """A ``zenoh.Config`` that listens and connects only where told; multicast scouting off by default."""
    import zenoh

    cfg = zenoh.Config()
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
        multicast_scouting: bool = False,
    ) -> None:
        if role not in ROLES:
            raise ValueError(f"role must be one of {ROLES}, got {role!r}")
        if not listen and not connect:
            raise ValueError("a Zenoh transport needs at least one listen or connect endpoint")
        self.role, self.prefix, self.n_u, self.n_y = role, prefix.rstrip("/"), n_u, n_y
        self.listen, self.connect, self.mode = list(listen), list(connect), mode
        self.multicast_scouting = multicast_scouting
        self.counters = Counters()
        self.link = LinkStats()
        self.stream = new_stream_id()
        self._gate = SequenceGate(self.link)
        self._reply = ReplyCache()
        self._inbox: queue.Queue[tuple[str, bytes]] = queue.Queue(QUEUE_SIZE)
        self._overflow = 0
        self._overflow_seen = 0
        self._overflow_lock = threading.Lock()
        self._session = None
        self._publishers: dict[str, object] = {}
        self._subscribers: list[object] = []
        self._pumps: list[threading.Thread] = []

    # -- lifecycle ---------------------------------------------------------------------------
    def open(self) -> None:
        import zenoh
        from zenoh.handlers import FifoChannel

        try:
            self._session = zenoh.open(zenoh_config(self.listen, self.connect, self.mode, self.multicast_scouting))
        except zenoh.ZError as exc:
            raise TransportOpenError(f"cannot open a Zenoh session (listen {self.listen}, connect "
                                     f"{self.connect}, mode {self.mode}): {exc}") from None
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
                sub = self._session.declare_subscriber(key_for(self.prefix, kind), FifoChannel(QUEUE_SIZE))
                self._subscribers.append(sub)
                pump = threading.Thread(target=self._pump, args=(kind, sub.handler), daemon=True,
                                        name=f"zenoh-{self.role}-{kind}")
                pump.start()
                self._pumps.append(pump)
        except BaseException:
            self.close()
            raise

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
        inbox = self._inbox
        while True:
            try:
                data = handler.recv().payload.to_bytes()
            except Exception:  # ZError "channel is empty and closed": undeclared, we are done
                return
            try:
                inbox.put_nowait((kind, data))
            except queue.Full:
                with self._overflow_lock:
                    self._overflow += 1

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
    def send(self, kind: str, seq: int, t: float, values: np.ndarray) -> None:
        if kind not in SENDS[self.role]:
            raise ValueError(f"a {self.role} does not send {kind!r} (it sends {SENDS[self.role]})")
        payload = wire.encode(kind, seq, t, values, self.stream)
        self._publishers[kind].put(payload)
        self.counters.sent += 1
        if kind == "u":
            self._reply.remember(seq, t, values)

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
        self._account_overflow()
        try:
            return self._inbox.get(timeout=max(0.0, deadline - time.monotonic()))
        except queue.Empty:
            return None

    def _account_overflow(self) -> None:
        with self._overflow_lock:
            new, self._overflow_seen = self._overflow - self._overflow_seen, self._overflow
        for _ in range(new):
            self.counters.reject("queue_full")

    def _accept(self, kind: str, data: bytes) -> Sample | None:
        """Decode and check one payload that arrived on ``<prefix>/<kind>``; None if rejected."""
        self.counters.received += 1
        try:
            sample = wire.decode(data)
        except wire.WireError as exc:
            self.counters.reject(exc.reason)
            return None
        if sample.kind != kind:
            self.counters.reject("kind_mismatch")
            return None
        if sample.values.size != (self.n_u if kind == "u" else self.n_y):
            self.counters.reject("wrong_count")
            return None
        reason, _ = self._gate.check(kind, sample.stream, sample.seq)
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
