"""Hard input limits and the one rule that applies them.

``Limits`` is the one definition of what an input may be (bounds per input, largest move per
sample).  The rule, in the order that matters:

    u[k] = clip(clip(command, u[k-1] - du_max, u[k-1] + du_max), u_min, u_max)

the rate limit around the input applied last, then the bounds, which win (an input resting
outside tightened bounds jumps inside at once).  ``limit`` applies it to arrays (the trainers'
batched environments), ``limit_floats`` to one sample of Python floats (the loop's hot path:
``ControllerCore._limit`` and the MPC teacher), and ``unchanged_interval`` says which commands it
leaves alone (the DDPG gradient inversion).  A policy is thus trained under exactly the rule that
will run it.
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
        problem = bounds_problem(lo, hi, du)
        if problem:
            key, value, expected = problem
            raise ValueError(f"{key} {value}: expected {expected}")
        for a in arrs:
            a.setflags(write=False)
        return cls(lo, hi, du)

    @classmethod
    def from_manifest(cls, m: Manifest) -> Limits:
        return cls.of(m.u_min, m.u_max, m.du_max, m.n_u)

    def clip(self, command: np.ndarray, u_prev: np.ndarray) -> np.ndarray:
        return limit(command, u_prev, self.u_min, self.u_max, self.du_max)

    def looser_than(self, outer: Limits) -> list[str]:
        """What in ``self`` is looser than ``outer`` (empty when every limit is as tight or tighter)."""
        return [f"{key} {value} {expected}" for key, value, expected in looser_problems(self, outer)]


# --- the checks: every reader of bounds (manifest, deploy file, MPC settings) uses these ----------


def bounds_problem(u_min: np.ndarray, u_max: np.ndarray, du_max: np.ndarray) -> tuple[str, list, str] | None:
    """The first broken rule of a set of bounds as (key, value, expected): u_min < u_max, du_max > 0."""
    if np.any(np.asarray(u_min) >= np.asarray(u_max)):
        return "u_min", np.asarray(u_min).tolist(), f"each u_min < u_max (u_max is {np.asarray(u_max).tolist()})"
    if np.any(np.asarray(du_max) <= 0):
        return "du_max", np.asarray(du_max).tolist(), "positive largest moves per sample"
    return None


def looser_problems(inner: Limits, outer: Limits) -> list[tuple[str, list, str]]:
    """Where ``inner`` is looser than ``outer``, as (key, value, expected); limits may only tighten."""
    out = []
    if np.any(inner.u_min < outer.u_min):
        out.append(("u_min", inner.u_min.tolist(), f">= {outer.u_min.tolist()}"))
    if np.any(inner.u_max > outer.u_max):
        out.append(("u_max", inner.u_max.tolist(), f"<= {outer.u_max.tolist()}"))
    if np.any(inner.du_max > outer.du_max):
        out.append(("du_max", inner.du_max.tolist(), f"<= {outer.du_max.tolist()}"))
    return out

def limit(command: np.ndarray, u_prev: np.ndarray, u_min, u_max, du_max, clip=np.clip) -> np.ndarray:
    """The limit rule on arrays (any leading batch dimensions): rate limit, then the bounds.

    ``clip``: ``np.clip``, or another array library's equivalent with the same (a, lo, hi)
    arguments, such as ``torch.clamp`` for the trainer's differentiable rollouts
    (``trainer.imitation.refine``), so that they too run under this one rule."""
    return clip(clip(command, u_prev - du_max, u_prev + du_max), u_min, u_max)


def limit_floats(command: list[float], u_prev: list[float], u_min: list[float], u_max: list[float],
                 du_max: list[float]) -> tuple[list[float], bool, bool]:
    """The limit rule for one sample on Python floats: (u, rate limit cut, bounds cut).

    Plain floats because a loop of 1-4 inputs runs several times faster than through numpy's
    per-call overhead (np.clip alone costs ~3 us).  Same arithmetic as ``limit``: p + d and p - d.
    """
    out = []
    rate_hit = bound_hit = False
    for v, p, lo, hi, d in zip(command, u_prev, u_min, u_max, du_max):
        if v > p + d:
            v, rate_hit = p + d, True
        elif v < p - d:
            v, rate_hit = p - d, True
        if v > hi:
            v, bound_hit = hi, True
        elif v < lo:
            v, bound_hit = lo, True
        out.append(v)
    return out, rate_hit, bound_hit


def unchanged_interval(u_prev: np.ndarray, u_min, u_max, du_max) -> tuple[np.ndarray, np.ndarray]:
    """The commands ``limit`` passes unchanged: [max(u[k-1] - du_max, u_min), min(u[k-1] + du_max, u_max)]."""
    return np.maximum(u_prev - du_max, u_min), np.minimum(u_prev + du_max, u_max)
