"""Sequence checks and the lockstep reply cache, shared by the Zenoh and CAN transports.

Every sample carries ``(stream, seq)``: ``stream`` is a random id its sender picks when it
opens, ``seq`` increases by one per sample of that kind.  A receiver accepts each sample once,
in order; a new stream id means the sender restarted (seq starts over), and a stream it has
left behind stays refused, so a stale frame from a dead sender cannot rewind the sequence.
"""

from __future__ import annotations

import random
from dataclasses import dataclass

import numpy as np

RETIRED_STREAMS_KEPT = 8


def new_stream_id() -> int:
    """A random non-zero uint32, different for every open of a sender (0 means 'unknown')."""
    return random.SystemRandom().randrange(1, 2**32)


@dataclass
class LinkStats:
    """What a transport sees beyond accept/reject: gaps in the sequence, restarts, resends."""

    lost: int = 0      # samples (Zenoh) or frames (CAN) missing between accepted ones
    restarts: int = 0  # a sender came back with a new stream id
    resent: int = 0    # lockstep: cached replies sent again for a repeated request
    send_errors: int = 0  # CAN: frames the bus refused (e.g. a full transmit queue)

    def as_dict(self) -> dict[str, int]:
        return {"lost": self.lost, "restarts": self.restarts, "resent": self.resent,
                "send_errors": self.send_errors}


class SequenceGate:
    """Per-kind order check.  ``modulus`` (e.g. 2**32 on CAN) unwraps a truncated seq to 64 bits."""

    def __init__(self, stats: LinkStats, modulus: int | None = None) -> None:
        self.stats, self.modulus = stats, modulus
        self._stream: dict[str, int] = {}
        self._last: dict[str, int] = {}
        self._retired: dict[str, list[int]] = {}

    def check(self, kind: str, stream: int, seq: int) -> tuple[str | None, int]:
        """``(reason, seq64)``: reason None to accept, else the counter name to reject under."""
        if kind not in self._stream or stream != self._stream[kind]:
            retired = self._retired.setdefault(kind, [])
            if stream in retired:
                return "stale_stream", seq
            if kind in self._stream:
                retired.append(self._stream[kind])
                del retired[:-RETIRED_STREAMS_KEPT]
                self.stats.restarts += 1
            self._stream[kind], self._last[kind] = stream, seq
            return None, seq
        last = self._last[kind]
        if self.modulus is not None:
            seq = self._unwrap(last, seq)
        if seq == last:
            return "repeated_seq", seq
        if seq < last:
            return "out_of_order", seq
        self.stats.lost += seq - last - 1
        self._last[kind] = seq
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
