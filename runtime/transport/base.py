"""The one small interface every transport implements, and the sample it carries.

Roles and what they send / receive (the wire formats are in docs/protocol.md):

    role        sends                 receives
    controller  "u", status           "y", "setpoint"
    plant       "y"                   "u"
    operator    "setpoint"            status

A transport decodes and checks every message (size before anything else, length, version, CRC,
MAC on a keyed link, finite values, frame counter, sequence order and the takeover rules of
``runtime.transport.sequence``); anything it rejects is counted in ``counters`` under a reason
and dropped, never raised: bad input must not crash the loop.  Semantic checks (set-point
limits, staleness) belong to the controller core and loop, not here.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

KINDS = ("y", "u", "setpoint")
ROLES = ("controller", "plant", "operator")


@dataclass
class Sample:
    kind: str          # one of KINDS
    seq: int           # sender's sequence number (per kind, increasing)
    t: float           # sender's timestamp in seconds (wall clock, or sample time k*Ts in lockstep)
    values: np.ndarray  # float64, n_y values for "y" and "setpoint", n_u for "u"
    # y only, optional: the input the plant gateway really applied when it read this y (its
    # actuator readback), n_u values; None when the gateway does not send it.
    u_applied: np.ndarray | None = None


@dataclass
class Counters:
    received: int = 0
    sent: int = 0
    rejected: dict[str, int] = field(default_factory=dict)  # reason -> count

    def reject(self, reason: str) -> None:
        self.rejected[reason] = self.rejected.get(reason, 0) + 1

    @property
    def rejected_total(self) -> int:
        return sum(self.rejected.values())


class Transport(ABC):
    """Open once, then ``send``/``recv`` from one thread; ``close`` releases everything."""

    role: str
    counters: Counters

    @abstractmethod
    def open(self) -> None: ...

    @abstractmethod
    def close(self) -> None: ...

    @abstractmethod
    def send(self, kind: str, seq: int, t: float, values: np.ndarray, u_applied: np.ndarray | None = None) -> None:
        """Publish one sample of ``kind`` (must be one this role sends); ``u_applied`` with y only."""

    @abstractmethod
    def recv(self, timeout_s: float) -> Sample | None:
        """The next accepted sample this role receives, or None after ``timeout_s``.

        ``recv(0)`` is a poll: it returns a sample that is already waiting, else None at once.
        """

    @abstractmethod
    def send_status(self, status: dict) -> None:
        """Publish the controller's status record (controller role)."""

    def __enter__(self) -> Transport:
        self.open()
        return self

    def __exit__(self, *exc) -> None:
        self.close()
