"""Hard input limits: the bounds per input and the largest move per sample.

``Limits`` is the one definition of what an input may be; ``ControllerCore._limit`` is where it is
applied in the loop, and the trainers' environment and MPC teacher clip with ``Limits.clip`` so
that a policy is trained under exactly the rule that will run it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from neuroctl.runtime.manifest import Manifest


@dataclass(frozen=True)
class Limits:
    """Hard input limits: bounds per input and the largest move per sample (du_max, > 0)."""

    u_min: np.ndarray
    u_max: np.ndarray
    du_max: np.ndarray

    @classmethod
    def of(cls, u_min, u_max, du_max, n_u: int) -> Limits:
        arrs = [np.array(np.broadcast_to(np.asarray(v, float), (n_u,))) for v in (u_min, u_max, du_max)]
        lo, hi, du = arrs
        if not all(np.all(np.isfinite(a)) for a in arrs):
            raise ValueError("limits must be finite")
        if np.any(lo >= hi):
            raise ValueError(f"each u_min must be < u_max, got {lo.tolist()} and {hi.tolist()}")
        if np.any(du <= 0):
            raise ValueError(f"du_max must be > 0, got {du.tolist()}")
        for a in arrs:
            a.setflags(write=False)
        return cls(lo, hi, du)

    @classmethod
    def from_manifest(cls, m: Manifest) -> Limits:
        return cls.of(m.u_min, m.u_max, m.du_max, m.n_u)

    def looser_than(self, outer: Limits) -> list[str]:
        """What in ``self`` is looser than ``outer`` (empty when every limit is as tight or tighter)."""
        out = []
        if np.any(self.u_min < outer.u_min):
            out.append(f"u_min {self.u_min.tolist()} below {outer.u_min.tolist()}")
        if np.any(self.u_max > outer.u_max):
            out.append(f"u_max {self.u_max.tolist()} above {outer.u_max.tolist()}")
        if np.any(self.du_max > outer.du_max):
            out.append(f"du_max {self.du_max.tolist()} above {outer.du_max.tolist()}")
        return out
