"""Fault and attack injection on the wire between a plant gateway and the controller.

``FaultInjector`` sits in the plant's transport (Zenoh or CAN) as its ``tap``: every frame the
plant puts on the wire (y, towards the controller) and every frame it takes off the wire (u,
from the controller) passes through it as bytes, before any check of ours, so the receiving
ends see exactly what a faulty network or an attacker would give them.  Both directions, both
transports, one implementation.

The faults (``--faults SPEC``, a comma list; P a probability per frame, K a count):

    drop=P       the frame is lost
    dup=P        the frame arrives twice
    reorder=P    the frame arrives right after the next frame sent in that direction
    delay=K      every frame arrives K ticks late (a tick: one frame the plant sends; in lockstep the
                 plant re-publishes y until u comes, so each sample waits for a few re-publications)
    nan=P        a copy of the frame with NaN values (CRC and MAC valid: a faulty sender) arrives too
    garbage=P    random bytes arrive too
    oversize=P   a 1 MiB payload arrives too (CAN: a 72-byte frame, which only a virtual bus carries)
    stall=K@STEP the plant stops answering for K samples from sample STEP (its process hangs;
                 the process plant keeps moving on the held input); see ``PlantBridge``
    spoof=P      a forged frame arrives too: a new stream id (forged y = the top of the output range
                 towards the controller, forged u = the top of the input range towards the plant),
                 a replay of an earlier frame, or the real stream with a seq near 2**64 (CAN: 2**31
                 ahead).  Without the link key only; with a key the forgery's MAC is a guess.

The injector is armed by the bridge once the first input has come back (the link is up: before
that, frames are lost whatever anyone does).  Every decision is drawn from a generator seeded by
``(seed, direction, seq, attempt)``: the same frames meet the same faults, and a lockstep run's
trajectory is the clean run's, bit for bit.  How many frames there are depends on how often the
gateway re-published while waiting, which depends on timing: the counts vary a little between
runs, the trajectory does not.  ``injected`` counts what was done, by kind.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np
from neuroctl.runtime.yamlconf import UserError

PROBABILITY_KINDS = ("drop", "dup", "reorder", "nan", "garbage", "oversize", "spoof")
KINDS = PROBABILITY_KINDS + ("delay", "stall")
DIRECTION = {"y": 1, "u": 2, "setpoint": 3}
REPLAY_KEPT = 16
SPOOF_KINDS = ("new_stream", "replay", "seq_jump")


@dataclass(frozen=True)
class FaultSpec:
    """What to inject; all zero (the default) injects nothing."""

    drop: float = 0.0
    dup: float = 0.0
    reorder: float = 0.0
    nan: float = 0.0
    garbage: float = 0.0
    oversize: float = 0.0
    spoof: float = 0.0
    delay: int = 0
    stall: tuple[int, int] | None = None  # (samples, from sample)
    text: str = ""

    @property
    def active(self) -> bool:
        return any(getattr(self, k) for k in PROBABILITY_KINDS) or self.delay > 0 or self.stall is not None

    @property
    def on_wire(self) -> bool:
        """Whether anything acts on frames (stall acts on the plant, not on the wire)."""
        return any(getattr(self, k) for k in PROBABILITY_KINDS) or self.delay > 0


def parse_faults(text: str, flag: str = "--faults") -> FaultSpec:
    """``drop=0.2,delay=2,stall=20@100`` -> FaultSpec; a bad item is one UserError line."""
    values: dict = {}
    for item in (part.strip() for part in text.split(",")):
        if not item:
            continue
        name, sep, value = item.partition("=")
        if not sep or name not in KINDS:
            raise UserError(f"{flag} {text!r}: {item!r} is not KIND=VALUE with KIND one of {', '.join(KINDS)}")
        if name in values:
            raise UserError(f"{flag} {text!r}: {name} is given twice")
        values[name] = _parse_value(text, flag, name, value)
    known = {f.name for f in fields(FaultSpec)}
    return FaultSpec(**{k: v for k, v in values.items() if k in known}, text=text)


def _parse_value(text: str, flag: str, name: str, value: str):
    if name == "stall":
        samples, at, start = value.partition("@")
        if not (at and samples.isdigit() and start.isdigit() and int(samples) > 0):
            raise UserError(f"{flag} {text!r}: stall={value!r}: expected K@STEP, e.g. stall=20@100 "
                            "(K >= 1 samples from sample STEP)")
        return int(samples), int(start)
    if name == "delay":
        if not value.isdigit():
            raise UserError(f"{flag} {text!r}: delay={value!r}: expected a whole number of samples >= 0")
        return int(value)
    try:
        p = float(value)
    except ValueError:
        p = math.nan
    if not 0.0 <= p <= 1.0:
        raise UserError(f"{flag} {text!r}: {name}={value!r}: expected a probability in [0, 1]")
    return p


@dataclass
class _Held:
    due: int        # the tick from which it may go
    order: int      # when it was sent: frames go in this order
    kind: str
    frame: bytes
    reordered: bool = False  # goes only after a frame sent later than itself


@dataclass
class _Lane:
    """One direction of the link: frames held back, and reordered ones waiting to be overtaken."""

    held: list[_Held] = field(default_factory=list)
    swap: list[_Held] = field(default_factory=list)


@dataclass
class FaultInjector:
    """The tap of one plant-side transport: ``attach`` it, run, then read ``injected``."""

    spec: FaultSpec
    seed: int = 0
    forged_y: np.ndarray | None = None   # the values a forged y carries (default: 1e3)
    forged_u: np.ndarray | None = None
    injected: dict[str, int] = field(default_factory=dict)
    spoofed: dict[str, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        # Off until ``arm``: frames sent before the other end listens are lost whatever we do,
        # and faults on them would be counted as injected but never seen.
        self.armed = False
        self.tick = 0
        self._order = 0
        self._out, self._in = _Lane(), _Lane()
        self._attempts: dict[tuple[int, int], int] = {}
        self._recent: dict[str, list[bytes]] = {}
        self.codec = None

    def attach(self, transport) -> FaultInjector:
        self.codec = transport.codec()
        transport.tap = self
        return self

    def arm(self) -> None:
        self.armed = True

    def stalled(self, k: int) -> bool:
        """Whether the plant gateway hangs at sample ``k``."""
        if self.spec.stall is None:
            return False
        samples, start = self.spec.stall
        return start <= k < start + samples

    # -- the tap's interface (called by the transport) -----------------------------------------
    def outgoing(self, kind: str, frame: bytes) -> list[bytes]:
        """What goes on the wire now when the plant sends ``frame``."""
        if not self.armed:
            return [frame]
        self.tick += 1
        return [h.frame for h in self._pass(kind, frame, self._out)]

    def incoming(self, kind: str, frame: bytes) -> list[bytes]:
        """What the plant's transport gets now of a frame that arrived from the controller."""
        if not self.armed:
            return [frame]
        return [h.frame for h in self._pass(kind, frame, self._in)]

    def due(self) -> list[tuple[str, bytes]]:
        """Incoming frames held back whose tick has come."""
        if not self._in.held:
            return []
        return [(h.kind, h.frame) for h in self._release(self._in)]

    # -- one frame -------------------------------------------------------------------------------
    def _pass(self, kind: str, frame: bytes, lane: _Lane) -> list[_Held]:
        spec = self.spec
        head = self.codec.peek(frame)
        rng = self._rng(kind, head)
        extra = [_Held(0, 0, kind, f) for f in self._extras(kind, frame, head, rng)]
        self._remember(kind, frame)
        if rng.random() < spec.drop:
            self._count("drop")
            return extra + self._release(lane)
        copies = [frame]
        if rng.random() < spec.dup:
            self._count("dup")
            copies.append(frame)
        reordered = rng.random() < spec.reorder
        if reordered:
            self._count("reorder")
        if spec.delay:
            self._count("delay")
        self._order += 1
        lane.held.extend(_Held(self.tick + spec.delay, self._order, kind, c, reordered) for c in copies)
        return extra + self._release(lane)

    def _release(self, lane: _Lane) -> list[_Held]:
        """The held frames whose tick has come, in send order; a reordered one after a later frame."""
        ready = sorted((h for h in lane.held if h.due <= self.tick), key=lambda h: h.order)
        lane.held = [h for h in lane.held if h.due > self.tick]
        out = []
        for h in ready:
            if h.reordered:
                lane.swap.append(h)
                continue
            out.append(h)
            out.extend(w for w in lane.swap if w.order < h.order)
            lane.swap = [w for w in lane.swap if w.order >= h.order]
        return out

    def _extras(self, kind: str, frame: bytes, head, rng) -> list[bytes]:
        """Frames that arrive in front of this one: NaN copies, garbage, oversize, forgeries."""
        spec, codec, out = self.spec, self.codec, []
        r_nan, r_garbage, r_oversize, r_spoof = rng.random(4)
        if r_nan < spec.nan and head is not None:
            stream, seq, t, counter = head
            out.append(codec.forge(kind, stream, seq, t, self._values(kind, math.nan, frame), counter, signed=True))
            self._count("nan")
        if r_garbage < spec.garbage:
            out.append(codec.garbage(rng))
            self._count("garbage")
        if r_oversize < spec.oversize:
            out.append(b"NC" + bytes(codec.oversize - 2))
            self._count("oversize")
        if r_spoof < spec.spoof and head is not None:
            out.append(self._forgery(kind, head, frame, rng))
            self._count("spoof")
        return out

    def _forgery(self, kind: str, head, frame: bytes, rng) -> bytes:
        stream, seq, t, counter = head
        how = SPOOF_KINDS[int(rng.integers(len(SPOOF_KINDS)))]
        recent = self._recent.get(kind, [])
        if how == "replay" and len(recent) > 1:
            self.spoofed["replay"] = self.spoofed.get("replay", 0) + 1
            return recent[int(rng.integers(len(recent) - 1))]  # an earlier frame, verbatim
        if how == "seq_jump":
            self.spoofed["seq_jump"] = self.spoofed.get("seq_jump", 0) + 1
            far = getattr(self.codec, "far_ahead", lambda s, r: 2**64 - 1 - r)(seq, int(rng.integers(16)))
            return self.codec.forge(kind, stream, far, t, self._values(kind, None, frame), counter + 1, signed=False)
        self.spoofed["new_stream"] = self.spoofed.get("new_stream", 0) + 1
        fake_stream = int(rng.integers(1, 2**32))
        return self.codec.forge(kind, fake_stream, int(rng.integers(0, 2)) * seq, t, self._values(kind, None, frame),
                                0, signed=False)

    def _values(self, kind: str, fill: float | None, frame: bytes) -> np.ndarray:
        n = self.codec.count(frame)
        if fill is not None:
            return np.full(n, fill)
        forged = self.forged_u if kind == "u" else self.forged_y
        return np.full(n, 1e3) if forged is None else np.resize(np.asarray(forged, float), n)

    def _rng(self, kind: str, head) -> np.random.Generator:
        seq = 0 if head is None else head[1] % 2**63
        key = (DIRECTION.get(kind, 0), seq)
        attempt = self._attempts.get(key, 0)
        self._attempts[key] = attempt + 1
        if len(self._attempts) > 4096:
            self._attempts = {key: attempt + 1}
        return np.random.default_rng([self.seed, DIRECTION.get(kind, 0), seq, attempt])

    def _remember(self, kind: str, frame: bytes) -> None:
        recent = self._recent.setdefault(kind, [])
        recent.append(frame)
        del recent[:-REPLAY_KEPT]

    def count(self, kind: str) -> None:
        self._count(kind)

    def _count(self, kind: str) -> None:
        self.injected[kind] = self.injected.get(kind, 0) + 1

    def summary(self) -> dict:
        out = {"spec": self.spec.text, "seed": self.seed, "injected": dict(sorted(self.injected.items()))}
        if self.spoofed:
            out["spoofed"] = dict(sorted(self.spoofed.items()))
        return out


# Which receiver counters show each fault (a frame the receiver never saw cannot be named by it:
# a dropped frame shows as a gap in the frame counter, a reordered one as a late frame).
SEEN_AS = {
    "drop": ("lost",),
    "dup": ("repeated_frame",),
    "reorder": ("late",),  # overtaken by the next frame: seen late
    "nan": ("non_finite",),
    "garbage": ("bad_magic", "bad_length", "bad_crc", "bad_version", "bad_kind"),
    "oversize": ("oversize",),
    "spoof": ("new_stream", "stale_stream", "seq_jump", "repeated_frame", "out_of_order", "bad_mac"),
}


def seen_by_receivers(sides: list[dict]) -> dict[str, int]:
    """For each fault kind, what the receiving ends counted under the reasons that show it."""
    seen: dict[str, int] = {}
    for kind, names in SEEN_AS.items():
        total = 0
        for side in sides:
            rejected = side.get("rejected") or {}
            total += sum(int(rejected.get(n, 0)) for n in names) + sum(int(side.get(n, 0) or 0) for n in names
                                                                       if n in ("lost", "late"))
        seen[kind] = total
    return seen
