"""Set-point sequences for the MPC teacher's closed-loop data sets (docs/imitation.md).

Three families, each a function ``(n, rng, spec) -> (n, n_y)``:

- ``jump``: piecewise-constant random levels, each held long enough for the loop to settle;
- ``sine``: sine segments with periods drawn log-uniformly in [10, 1000] samples, each segment
  starting where the last ended (no jumps);
- ``sine_and_jump``: a jump sequence with a smaller sine on top, clipped to the band.

Levels: for ``paper_machine`` the published training range, magnitudes in [0.2, 3] with either
sign (so set points 5 and 10 lie outside the data, as in the paper).  For any other plant the
band is the description's ``output_range`` and there is no excluded zone.  On a multivariable
plant output 0 follows the family and every other output stays within 10 % of the range of it,
because an ill-conditioned plant (the distillation column) cannot reach arbitrary combinations.

Those ``diagonal`` levels lie along the weak direction of some ill-conditioned plants and leave
their strong direction unvisited: set points there came out far from anything the model had seen.
With ``levels="reachable"`` a third of the levels of a multivariable jump are instead steady
outputs K u of inputs drawn uniformly inside ``MIMO_INPUT_FRACTION`` of the input box, which lands
mostly in the plant's strong direction, whichever it is.  (Levels drawn along K's weak input
direction as well were tried and made the learnt controllers worse: docs/generality.md.)
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from neuroctl.runtime.plant_spec import PlantSpec
from neuroctl.runtime.yamlconf import UserError
from neuroctl.sim_bridge.plant import Plant, discrete_model

PERIOD_RANGE = (10.0, 1000.0)       # sine periods, samples (thesis)
PUBLISHED_LEVELS = {"paper_machine": (0.2, 3.0)}  # |level| in [lo, hi], either sign
MIMO_SPREAD = 0.1                   # other outputs within this fraction of the range of output 0
LEVELS = ("diagonal", "reachable")
MIMO_REACHABLE_SHARE = 1 / 3        # with levels="reachable": MIMO jump levels drawn as steady outputs K u
MIMO_INPUT_FRACTION = 0.85          # ... of inputs inside this fraction of the input box, about its centre
MIMO_CANDIDATES = 64                # inputs drawn for one such level before keeping the diagonal one


def settle_samples(spec: PlantSpec) -> int:
    """Rough open-loop 98 % settling time in samples: pure delays plus 4 time constants."""
    a, _, _ = discrete_model(spec)
    mags = np.abs(np.linalg.eigvals(a)) if a.size else np.zeros(0)
    delays = int(np.sum(mags < 1e-9))          # shift-register states of input delays
    slow = float(mags.max(initial=0.0))
    tail = math.log(0.02) / math.log(slow) if 1e-9 < slow < 1.0 else 0.0
    return int(math.ceil(delays + tail))


def hold_range(spec: PlantSpec) -> tuple[int, int]:
    """Hold times of a jump: at least three settling times (>= 20 samples), at most 4x that."""
    lo = max(20, 3 * settle_samples(spec))
    return lo, 4 * lo


def band(spec: PlantSpec) -> tuple[float, float, float]:
    """``(lo, hi, dead)`` for output 0: levels in [lo, hi] with abs(level) >= dead."""
    if spec.name in PUBLISHED_LEVELS:
        dead, top = PUBLISHED_LEVELS[spec.name]
        return -top, top, dead
    return float(spec.y_min[0]), float(spec.y_max[0]), 0.0


def _holds(n: int, rng: np.random.Generator, spec: PlantSpec) -> np.ndarray:
    """Segment boundaries [0, b1, ..., n] with random hold times."""
    lo, hi = hold_range(spec)
    bounds = [0]
    while bounds[-1] < n:
        bounds.append(min(n, bounds[-1] + int(rng.integers(lo, hi + 1))))
    return np.array(bounds)


def _level(rng: np.random.Generator, lo: float, hi: float, dead: float) -> float:
    if dead <= 0.0:
        return float(rng.uniform(lo, hi))
    # Either side of the excluded zone, each with probability 1/2 (a symmetric band here).
    mag = rng.uniform(dead, max(abs(lo), abs(hi)))
    return float(mag if rng.random() < 0.5 else -mag)


def jump(n: int, rng: np.random.Generator, spec: PlantSpec, levels: str = "diagonal") -> np.ndarray:
    lo, hi, dead = band(spec)
    out = np.empty(n)
    b = _holds(n, rng, spec)
    for s, e in zip(b[:-1], b[1:]):
        out[s:e] = _level(rng, lo, hi, dead)
    out = _spread(out, n, rng, spec)
    if spec.n_y > 1 and levels == "reachable":
        _reachable_levels(out, b, rng, spec)
    return out


def _reachable_levels(out: np.ndarray, bounds: np.ndarray, rng: np.random.Generator, spec: PlantSpec) -> None:
    """Replace about MIMO_REACHABLE_SHARE of the holds [bounds[i], bounds[i+1]) of ``out`` by a
    steady output K u inside the output range, u inside MIMO_INPUT_FRACTION of the input box; a
    hold none of whose MIMO_CANDIDATES inputs gives an output inside the range keeps its level."""
    try:
        gain = Plant(spec).dc_gain(nominal=True)
    except np.linalg.LinAlgError:  # an integrating plant has no steady outputs to draw
        return
    u_lo, u_hi = np.asarray(spec.u_min, float), np.asarray(spec.u_max, float)
    mid, half = 0.5 * (u_lo + u_hi), 0.5 * MIMO_INPUT_FRACTION * (u_hi - u_lo)
    for s, e in zip(bounds[:-1], bounds[1:]):
        if rng.random() >= MIMO_REACHABLE_SHARE:
            continue
        u = rng.uniform(mid - half, mid + half, size=(MIMO_CANDIDATES, spec.n_u))
        y = u @ gain.T
        inside = np.flatnonzero(np.all((y >= spec.y_min) & (y <= spec.y_max), axis=1))
        if inside.size:
            out[s:e] = y[inside[0]]


def _wave(n: int, rng: np.random.Generator, lo: float, hi: float, v: float, min_len: int) -> np.ndarray:
    """Sine segments in [lo, hi], each 1 to 3 periods long (>= min_len), joined without jumps at v."""
    half = 0.5 * (hi - lo)
    out = np.empty(n)
    k = 0
    while k < n:
        period = float(math.exp(rng.uniform(math.log(PERIOD_RANGE[0]), math.log(PERIOD_RANGE[1]))))
        length = min(n - k, max(min_len, int(period * rng.uniform(1.0, 3.0))))
        amp = float(rng.uniform(0.1, 1.0)) * half
        # Centre c such that the wave stays in [lo, hi] and passes through v (continuity);
        # the interval is never empty because v is in [lo, hi] and amp <= half.
        c = float(rng.uniform(max(lo + amp, v - amp), min(hi - amp, v + amp)))
        phase = math.asin(max(-1.0, min(1.0, (v - c) / amp)))
        if rng.random() < 0.5:          # enter on the falling half of the wave as often
            phase = math.pi - phase
        seg = c + amp * np.sin(2 * math.pi * np.arange(1, length + 1) / period + phase)
        out[k:k + length] = seg
        v = float(seg[-1])
        k += length
    return out


def sine(n: int, rng: np.random.Generator, spec: PlantSpec, levels: str = "diagonal") -> np.ndarray:
    """``levels`` concerns jumps only: a sine's outputs move together whatever it says."""
    lo, hi, _ = band(spec)
    start = float(rng.uniform(lo + 0.25 * (hi - lo), hi - 0.25 * (hi - lo)))
    return _spread(_wave(n, rng, lo, hi, start, hold_range(spec)[0]), n, rng, spec)


def sine_and_jump(n: int, rng: np.random.Generator, spec: PlantSpec, levels: str = "diagonal") -> np.ndarray:
    """A jump sequence plus a sine of at most a quarter of the band's half-width, kept in the band."""
    lo, hi, _ = band(spec)
    base = jump(n, rng, spec, levels)
    q = 0.125 * (hi - lo)
    wave = _wave(n, rng, -q, q, 0.0, hold_range(spec)[0])
    return np.clip(base + wave[:, None], _col(spec, "y_min", lo), _col(spec, "y_max", hi))


def _col(spec: PlantSpec, which: str, first: float) -> np.ndarray:
    v = np.array(getattr(spec, which), float)
    v[0] = first
    return v


def _spread(y0: np.ndarray, n: int, rng: np.random.Generator, spec: PlantSpec) -> np.ndarray:
    """(n,) profile of output 0 -> (n, n_y): other outputs within MIMO_SPREAD of it, in range."""
    out = np.empty((n, spec.n_y))
    out[:, 0] = y0
    b = _holds(n, rng, spec) if spec.n_y > 1 else np.array([0, n])
    for i in range(1, spec.n_y):
        width = float(spec.y_max[i] - spec.y_min[i]) * MIMO_SPREAD
        for s, e in zip(b[:-1], b[1:]):
            out[s:e, i] = y0[s:e] + rng.uniform(-width, width)
        out[:, i] = np.clip(out[:, i], spec.y_min[i], spec.y_max[i])
    return out


PROFILES: dict[str, Callable[..., np.ndarray]] = {
    "jump": jump, "sine": sine, "sine_and_jump": sine_and_jump,
}


def make_profile(name: str, n: int, rng: np.random.Generator, spec: PlantSpec, levels: str = "diagonal") -> np.ndarray:
    """Set points y_sp[0..n-1], shape (n, n_y), of the family ``name`` (``levels``: module docstring)."""
    if name not in PROFILES:
        raise UserError(f"unknown set-point profile {name!r}; choose one of: {', '.join(PROFILES)}")
    if levels not in LEVELS:
        raise UserError(f"unknown set-point levels {levels!r}; choose one of: {', '.join(LEVELS)}")
    if n < 1:
        raise UserError(f"a profile needs at least 1 sample, got {n}")
    out = PROFILES[name](n, rng, spec, levels)
    return np.ascontiguousarray(out.reshape(n, spec.n_y))
