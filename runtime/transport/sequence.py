"""Sequence checks and the lockstep reply cache, shared by the Zenoh and CAN transports.

Every sample carries ``(stream, seq)``: ``stream`` is a random id its sender picks when it
opens, ``seq`` increases by one per sample of that kind.  A receiver accepts each sample once,
in order.  Every frame also carries a rolling frame counter (+1 per frame put on the wire,
re-sends included), so a receiver sees frames lost, repeated or reordered beneath the samples.

No single frame can take a link over (docs/protocol.md, "Streams and takeover"):

- a frame with a new stream id is only a *candidate*; the candidate replaces the current stream
  after ``ADOPT_AFTER`` consecutive in-order frames of it, or at once when the current stream
  has been silent (no accepted frame) for ``silence_s``;
- a seq more than ``MAX_SEQ_JUMP`` ahead of the last accepted one is rejected (``seq_jump``) and
  is a candidate in the same way, so one forged seq near 2**64 cannot lock the real sender out;
- a stream the receiver has left behind stays refused (``stale_stream``), so a stale frame from
  a dead sender cannot rewind the sequence.
"""

from __future__ import annotations

import random
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

RETIRED_STREAMS_KEPT = 8
ADOPT_AFTER = 3          # consecutive in-order frames of a candidate stream before it is adopted
MAX_SEQ_JUMP = 1000      # a larger step forward within a stream is a candidate, not adopted at once
DEFAULT_SILENCE_S = 3.0  # a silent current stream gives way at once after this (wall seconds)


def new_stream_id() -> int:
    """A random non-zero uint32, different for every open of a sender (0 means 'unknown')."""
    return random.SystemRandom().randrange(1, 2**32)


@dataclass
class LinkStats:
    """What a transport sees beyond accept/reject: gaps in the frame counter, restarts, resends."""

    lost: int = 0      # frames that never arrived (gaps in the frame counter; late arrivals taken back)
    late: int = 0      # frames that arrived after a later one (reordered or delayed)
    restarts: int = 0  # a sender came back with a new stream id (adopted)
    resent: int = 0    # lockstep: cached replies sent again for a repeated request
    send_errors: int = 0  # CAN: frames the bus refused (e.g. a full transmit queue)

    def as_dict(self) -> dict[str, int]:
        return {"lost": self.lost, "late": self.late, "restarts": self.restarts, "resent": self.resent,
                "send_errors": self.send_errors}


class FrameCounter:
    """Per-kind rolling frame counter check: repeats rejected, gaps counted lost, late ones taken back.

    ``check`` says whether a frame is a repeat; ``commit`` records it once the sample layer has
    decided the frame belongs to the current stream (a forged frame must not move the counter).
    """

    WINDOW = 32  # counters behind the newest that may still arrive late

    def __init__(self, stats: LinkStats, modulus: int) -> None:
        self.stats, self.modulus = stats, modulus
        self._last: dict[str, tuple[int, int]] = {}     # kind -> (stream, newest counter)
        self._missing: dict[str, set[int]] = {}

    def is_repeat(self, kind: str, stream: int, counter: int) -> bool:
        last = self._last.get(kind)
        if last is None or last[0] != stream:
            return False
        gap = (counter - last[1]) % self.modulus
        if gap == 0:
            return True
        if gap < self.modulus // 2:
            return False
        return counter not in self._missing.get(kind, ())  # behind: only a frame we missed may come late

    def is_behind(self, kind: str, counter: int) -> bool:
        last = self._last.get(kind)
        return last is not None and (counter - last[1]) % self.modulus >= self.modulus // 2

    def commit(self, kind: str, stream: int, counter: int) -> None:
        last = self._last.get(kind)
        missing = self._missing.setdefault(kind, set())
        if last is None or last[0] != stream:
            self._last[kind] = (stream, counter)
            missing.clear()
            return
        gap = (counter - last[1]) % self.modulus
        if gap >= self.modulus // 2:  # a late frame we had counted lost
            missing.discard(counter)
            self.stats.lost -= 1
            self.stats.late += 1
            return
        for i in range(1, min(gap, self.WINDOW + 1)):
            missing.add((last[1] + i) % self.modulus)
        self.stats.lost += gap - 1
        self._last[kind] = (stream, counter)
        if len(missing) > self.WINDOW:
            newest = counter
            missing.intersection_update({(newest - i) % self.modulus for i in range(1, self.WINDOW + 1)})


class SequenceGate:
    """Per-kind order and takeover check.  ``modulus`` (e.g. 2**32 on CAN) unwraps a truncated seq."""

    def __init__(self, stats: LinkStats, modulus: int | None = None, *, silence_s: float = DEFAULT_SILENCE_S,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.stats, self.modulus, self.silence_s, self.clock = stats, modulus, silence_s, clock
        self._stream: dict[str, int] = {}
        self._last: dict[str, int] = {}
        self._heard: dict[str, float] = {}              # kind -> when the current stream was last accepted
        self._candidate: dict[str, tuple[int, int, int]] = {}  # kind -> (stream, last seq, frames seen)
        self._retired: dict[str, list[int]] = {}

    def check(self, kind: str, stream: int, seq: int) -> tuple[str | None, int]:
        """``(reason, seq64)``: reason None to accept, else the counter name to reject under."""
        now = self.clock()
        current = self._stream.get(kind)
        if current is None:
            return self._adopt(kind, stream, seq, now)
        if stream != current:
            if stream in self._retired.get(kind, ()):
                return "stale_stream", seq
            return self._candidate_frame(kind, stream, seq, now, "new_stream")
        last = self._last[kind]
        if self.modulus is not None:
            seq = self._unwrap(last, seq)
        if seq == last:
            return "repeated_seq", seq
        if seq < last:
            return "out_of_order", seq
        if seq - last > MAX_SEQ_JUMP:
            return self._candidate_frame(kind, stream, seq, now, "seq_jump")
        self._last[kind], self._heard[kind] = seq, now
        self._candidate.pop(kind, None)
        return None, seq

    def is_current(self, kind: str, stream: int) -> bool:
        return self._stream.get(kind) == stream

    def _candidate_frame(self, kind: str, stream: int, seq: int, now: float, reason: str):
        if now - self._heard.get(kind, now) >= self.silence_s:
            return self._adopt(kind, stream, seq, now)
        cand = self._candidate.get(kind)
        if cand is not None and cand[0] == stream:
            seq = self._unwrap(cand[1], seq) if self.modulus is not None else seq
            count = cand[2] + 1 if seq == cand[1] + 1 else (cand[2] if seq == cand[1] else 1)
        else:
            count = 1
        if count >= ADOPT_AFTER:
            return self._adopt(kind, stream, seq, now)
        self._candidate[kind] = (stream, seq, count)
        return reason, seq

    def _adopt(self, kind: str, stream: int, seq: int, now: float) -> tuple[None, int]:
        old = self._stream.get(kind)
        if old is not None and old != stream:
            retired = self._retired.setdefault(kind, [])
            retired.append(old)
            del retired[:-RETIRED_STREAMS_KEPT]
            self.stats.restarts += 1
        self._stream[kind], self._last[kind], self._heard[kind] = stream, seq, now
        self._candidate.pop(kind, None)
        return None, seq

    def _unwrap(self, last: int, seq: int) -> int:
        """Serial-number arithmetic (RFC 1982): the 64-bit seq nearest to ``last`` with these low bits."""
        m = self.modulus
        forward = (seq - last) % m
        return last + forward if forward < m // 2 else last - ((last - seq) % m)


class ReplyCache:
    """Lockstep: remember the last reply so a repeated request (y[k] again) gets it again.

    A plant gateway that hears no u[k] re-publishes y[k]; the controller must answer with the
    same u[k] and must not run its model twice on one sample (its history would shift).
    """

    def __init__(self) -> None:
        self._last: tuple[int, float, np.ndarray] | None = None

    def remember(self, seq: int, t: float, values: np.ndarray) -> None:
        self._last = (seq, t, np.array(values, dtype=float))

    def reply_for(self, seq: int) -> tuple[int, float, np.ndarray] | None:
        """The cached ``(seq, t, values)`` if it answers request ``seq``, else None."""
        return self._last if self._last is not None and self._last[0] == seq else None


def accept_sample(gate: SequenceGate, frames: FrameCounter, sample, stream: int, counter: int) -> str | None:
    """The frame-counter and sequence checks of one decoded sample, in that order; None to accept.

    The counter state moves only for a frame the sequence layer places in the current stream
    (accepted, a re-sent sample, an older one arriving late), so a candidate frame (new stream, seq
    jump) cannot move it.  Sets
    ``sample.seq`` to the unwrapped 64-bit seq.
    """
    kind = sample.kind
    if frames.is_repeat(kind, stream, counter):
        return "repeated_frame"
    reason, sample.seq = gate.check(kind, stream, sample.seq)
    # An older sample moves the counter only as a late frame (its counter behind): one with a fresh
    # counter is a forgery or a bug, and must not make the next real frame look repeated.
    if reason is None or reason == "repeated_seq" or (reason == "out_of_order" and frames.is_behind(kind, counter)):
        frames.commit(kind, stream, counter)
    return reason
