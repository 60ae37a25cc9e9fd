"""The controller core: one sample in, one bounded input out.  No I/O, no clocks, no threads.

``ControllerCore`` is what evaluation, the trainers, the SIL bridge and the edge loop all run, so
a model behaves the same everywhere.  Per sample k:

    y[k], y_sp[k] --validate--> History.push(y, y_sp, u[k-1]) --onnxruntime--> raw
        raw --action.kind--> command (absolute: raw;  increment: u[k-1] + raw)
        command --LIMIT--> u[k]  (the one point where bounds and rate limits are enforced)

The limit, ros2_control style, sits after everything that proposes an input (the model or the
fallback) and before anything is returned:  u = clip(clip(cmd, u[k-1] - du_max, u[k-1] + du_max),
u_min, u_max).  The input bounds win over the rate limit (if u[k-1] lies outside tightened
bounds, u jumps inside at once).  ``u[k]`` is then what the history feeds back as ``u_prev``, so
the model always sees the input that was really applied.

Fallback.  The core falls back when the model output is not finite (``model_nonfinite``), the
measurement is invalid (``invalid_measurement``), there is no valid set point yet
(``no_setpoint``) or when the loop says so with ``fallback(t, reason)`` (e.g. ``stale``
measurements).  ``hold`` keeps the last applied input, ``safe`` moves towards a configured value;
both go through the same limit (so a safe value is approached at the rate limit).  While in
fallback the history keeps being fed (last valid measurement, current set point, applied input)
so that the window stays one row per sample; when valid data return, the model's output is
rate-limited from the held input: the recovery is bumpless.

Rejected inputs (wrong length, not finite, not numbers) are counted by reason, never raised: bad
data must not stop a control loop.  An invalid set point keeps the last valid one in force.

    core = ControllerCore.from_manifest("exported_models/siso_ddpg.onnx", plant_spec)
    core.reset(u0)
    u = core.update(y, y_sp, t)          # every sample
    u = core.fallback(t, "stale")        # the loop's call when no fresh measurement came
"""

from __future__ import annotations

from dataclasses import dataclass, field
from math import isfinite
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from neuroctl.runtime.action import INCREMENT
from neuroctl.runtime.fallback import INVALID_MEASUREMENT, MODEL_NONFINITE, NO_SETPOINT
from neuroctl.runtime.features import History
from neuroctl.runtime.limits import Limits, limit_floats
from neuroctl.runtime.manifest import Manifest, check_against_plant, load_manifest, open_verified_session

if TYPE_CHECKING:
    from neuroctl.runtime.plant_spec import PlantSpec

FALLBACK_MODES = ("hold", "safe")


@dataclass(frozen=True)
class FallbackPolicy:
    """``hold``: keep the last applied input; ``safe``: go to ``safe_u`` (at the rate limit)."""

    mode: str = "hold"
    safe_u: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.mode not in FALLBACK_MODES:
            raise ValueError(f"fallback mode must be one of {FALLBACK_MODES}, got {self.mode!r}")
        if self.mode == "safe" and self.safe_u is None:
            raise ValueError("fallback mode 'safe' needs safe_u")


@dataclass
class CoreCounters:
    steps: int = 0                    # update() + fallback() calls since reset
    model_steps: int = 0              # samples whose input came from the model
    fallback_steps: dict[str, int] = field(default_factory=dict)   # reason -> samples in fallback
    fallback_entries: int = 0         # model -> fallback transitions
    rejected: dict[str, int] = field(default_factory=dict)         # reason -> rejected y / y_sp
    limited: dict[str, int] = field(default_factory=dict)          # "rate" / "bounds" -> samples clipped

    def as_dict(self) -> dict[str, Any]:
        return {"steps": self.steps, "model_steps": self.model_steps, "fallback_steps": dict(self.fallback_steps),
                "fallback_entries": self.fallback_entries, "rejected": dict(self.rejected),
                "limited": dict(self.limited)}


def _bump(d: dict[str, int], key: str) -> None:
    d[key] = d.get(key, 0) + 1


class ControllerCore:
    """Runs one manifest's model under limits and a fallback policy (see the module docstring)."""

    def __init__(self, manifest: Manifest, session, *, limits: Limits | None = None,
                 fallback: FallbackPolicy | None = None) -> None:
        self.manifest = manifest
        self.n_u, self.n_y = manifest.n_u, manifest.n_y
        outer = Limits.from_manifest(manifest)
        self.limits = outer if limits is None else limits
        looser = self.limits.looser_than(outer)
        if looser:
            raise ValueError(f"limits may only tighten the manifest's bounds ({manifest.path}): " + "; ".join(looser))
        self.fallback_policy = fallback or FallbackPolicy()
        if self.fallback_policy.safe_u is not None:
            safe = np.asarray(self.fallback_policy.safe_u, float).reshape(-1)
            if safe.shape != (self.n_u,) or not np.all(np.isfinite(safe)):
                raise ValueError(f"safe_u must be {self.n_u} finite numbers, got {safe.tolist()}")
            self._safe_u = safe
        else:
            self._safe_u = None
        self._sess = session
        self._increment = manifest.action_kind == INCREMENT
        self.history = History(manifest.features)
        self._model = _BoundModel(session, manifest, self.history)
        # The limit arithmetic runs on Python floats (``limit_floats``: faster for a few inputs).
        self._u_min = self.limits.u_min.tolist()
        self._u_max = self.limits.u_max.tolist()
        self._du_max = self.limits.du_max.tolist()
        self._safe_list = None if self._safe_u is None else self._safe_u.tolist()
        self._u: list[float] = [0.0] * self.n_u   # u[k-1] before a step, u[k] after
        self._y: list[float] = [0.0] * self.n_y    # last valid measurement
        self._sp: list[float] = [0.0] * self.n_y   # set point in force
        self.counters = CoreCounters()
        self.mode = "model"
        self.fallback_reason: str | None = None
        self.last_t: float | None = None
        self.last_raw: list[float] | None = None   # the model's last output, for status and debugging
        self._have_y = self._have_sp = False

    @classmethod
    def from_manifest(cls, path: str | Path, plant_spec: PlantSpec | None = None, *, limits: Limits | None = None,
                      fallback: FallbackPolicy | None = None, intra_op_threads: int = 1,
                      verify_blob=None) -> ControllerCore:
        """Load ``path`` (.onnx or .manifest.json), verify sha256 and graph, optionally check the plant.

        ``verify_blob(manifest, onnx_bytes)`` may refuse the model first (the deploy file's
        signature check).  Raises ``ConfigError`` (naming the file and key) when anything does not match.
        """
        manifest = load_manifest(path)
        if plant_spec is not None:
            check_against_plant(manifest, plant_spec)
        session = open_verified_session(manifest, intra_op_threads=intra_op_threads, verify_blob=verify_blob)
        return cls(manifest, session, limits=limits, fallback=fallback)

    # --- state -------------------------------------------------------------------------------

    def warm_up(self) -> None:
        """Run the graph once on every binding, then forget it: before the clock, not on it.

        onnxruntime plans and allocates on a binding's first runs; a periodic loop that paid for
        that on its first ticks would miss them.  Counters, history and u are untouched; the
        model's state is zeroed again.
        """
        self._model.warm_up()

    def reset(self, u0) -> None:
        """Start a run from rest with ``u0`` applied before the first sample; counters restart."""
        self._restart_from(u0, "u0")
        self.counters = CoreCounters()
        self.mode, self.fallback_reason, self.last_t, self.last_raw = "model", None, None, None
        self._have_y = self._have_sp = False

    def seed_input(self, u_applied) -> None:
        """Take ``u_applied`` (the plant's readback) as u[k-1] before the first model step.

        The history fills its window from the first row it is given, whose ``u_prev`` is then this
        value, so both the rate limit and the model start from what the actuator really holds.
        Outside the bounds it is kept as is: the bounds win at the next limit (as after a reset).
        """
        self._restart_from(u_applied, "u_applied")

    def _restart_from(self, u_prev, name: str) -> None:
        """u[k-1] := ``u_prev`` (checked), with an empty history and the model's state cleared."""
        u = np.asarray(u_prev, float).reshape(-1)
        if u.shape != (self.n_u,) or not np.all(np.isfinite(u)):
            raise ValueError(f"{name} must be {self.n_u} finite numbers, got {u.tolist()}")
        self._u = u.tolist()
        self.history.reset()
        self._model.reset()

    @property
    def u(self) -> np.ndarray:
        """The input applied last."""
        return np.array(self._u)

    def status(self) -> dict[str, Any]:
        return {"mode": self.mode, "fallback_reason": self.fallback_reason, "u": list(self._u),
                **self.counters.as_dict()}

    # --- the step ------------------------------------------------------------------------------

    def update(self, y, y_sp, t: float) -> np.ndarray:
        """Sample k: read y[k] and y_sp[k], return u[k] (a fresh array) to apply over [k, k+1)."""
        n = self.n_y
        sp = _checked(y_sp, n, self.counters.rejected, "setpoint")
        if sp is not None:
            self._sp, self._have_sp = sp, True
        yv = _checked(y, n, self.counters.rejected, "y")
        if yv is None:
            return self._fallback_step(t, INVALID_MEASUREMENT, pushed=False)
        self._y, self._have_y = yv, True
        if not self._have_sp:
            return self._fallback_step(t, NO_SETPOINT, pushed=False)
        self.history.push(yv, self._sp, self._u)
        raw = self._model.step()
        self.last_raw = raw
        cmd = [p + r for p, r in zip(self._u, raw)] if self._increment else raw
        for v in cmd:
            if not isfinite(v):
                return self._fallback_step(t, MODEL_NONFINITE, pushed=True)
        self._limit(cmd)
        c = self.counters
        c.steps += 1
        c.model_steps += 1
        self.mode, self.fallback_reason, self.last_t = "model", None, t
        return np.array(self._u)

    def fallback(self, t: float, reason: str) -> np.ndarray:
        """Sample k without a usable measurement: the fallback input (limited), history still fed."""
        return self._fallback_step(t, reason, pushed=False)

    def _fallback_step(self, t: float, reason: str, *, pushed: bool) -> np.ndarray:
        if not pushed and self._have_y and self._have_sp:
            # One row per sample even without news, so the window's u_prev rows stay the inputs
            # really applied and the model resumes on a coherent window.  A stateful model steps
            # its state over the same row (its output unused), so on recovery it holds exactly
            # what the windowed form would compute from the window.
            self.history.push(self._y, self._sp, self._u)
            self._model.advance()
        self._limit(list(self._u) if self.fallback_policy.mode == "hold" else self._safe_list)
        c = self.counters
        c.steps += 1
        _bump(c.fallback_steps, reason)
        if self.mode != "fallback":
            c.fallback_entries += 1
        self.mode, self.fallback_reason, self.last_t = "fallback", reason, t
        return np.array(self._u)

    def _limit(self, cmd: list[float]) -> None:
        """THE limit point: ``runtime.limits``' rule (rate limit around u[k-1], then the bounds); sets u[k]."""
        self._u, rate_hit, bound_hit = limit_floats(cmd, self._u, self._u_min, self._u_max, self._du_max)
        if rate_hit:
            _bump(self.counters.limited, "rate")
        if bound_hit:
            _bump(self.counters.limited, "bounds")


def _checked(value, n: int, rejected: dict[str, int], what: str) -> list[float] | None:
    """``value`` as n finite floats, or None after counting why not (type, length, non-finite)."""
    if type(value) is np.ndarray and value.dtype.kind == "f":
        vals = value.ravel().tolist()   # the common case: skip the conversion
    else:
        try:
            vals = np.asarray(value, dtype=float).ravel().tolist()
        except (TypeError, ValueError, OverflowError):  # OverflowError: an int beyond a double
            _bump(rejected, f"{what}_type")
            return None
    if len(vals) != n:
        _bump(rejected, f"{what}_length")
        return None
    for v in vals:
        if not isfinite(v):
            _bump(rejected, f"{what}_nonfinite")
            return None
    return vals


class _BoundModel:
    """The session with its inputs and outputs bound once to preallocated buffers.

    ``session.run`` builds a feed dict, validates names and allocates an output per call; for
    a graph of a few microseconds that is a third of the step.  Here every input and output is
    an ``OrtValue`` over memory we own, bound once per History window view (the window slides
    over a buffer, so there is one view per offset) and, for a stateful graph, per state
    buffer: the states are double-buffered, step k reads set k % 2 and writes the other, so
    no state is ever copied.  Names, types and shapes were checked when the session opened.
    """

    def __init__(self, session, manifest: Manifest, history: History) -> None:
        from onnxruntime import OrtValue

        self._history = history
        self._run = session._sess.run_with_iobinding  # the public wrapper only forwards to it
        self._out = np.zeros((1, manifest.n_u), np.float32)
        self._out_row = self._out[0]
        out_value = OrtValue.ortvalue_from_numpy(self._out)
        states = manifest.state
        self._state = [[np.zeros(st.shape, np.float32) for st in states] for _ in range(2)]
        self._prime = manifest.state_prime_steps
        self._values = [out_value]  # OrtValues must outlive the bindings that use them
        self._bindings: list[list] = []   # [state set][window offset]
        for side in range(2 if states else 1):
            per_offset = []
            for view in history.views:
                b = session.io_binding()
                v = OrtValue.ortvalue_from_numpy(view)
                b.bind_ortvalue_input(manifest.input_name, v)
                b.bind_ortvalue_output(manifest.output_name, out_value)
                self._values.append(v)
                for st, now, nxt in zip(states, self._state[side], self._state[1 - side]):
                    vi, vo = OrtValue.ortvalue_from_numpy(now), OrtValue.ortvalue_from_numpy(nxt)
                    b.bind_ortvalue_input(st.input, vi)
                    b.bind_ortvalue_output(st.output, vo)
                    self._values += [vi, vo]
                per_offset.append(b._iobinding)
            self._bindings.append(per_offset)
        self._side = 0
        self._stateful = bool(states)
        self._fresh = True

    def warm_up(self) -> None:
        for per_offset in self._bindings:
            for binding in per_offset:
                self._run(binding, None)
        self.reset()

    def reset(self) -> None:
        for buffers in self._state:
            for a in buffers:
                a.fill(0.0)
        self._side, self._fresh = 0, True

    def _run_once(self) -> None:
        self._run(self._bindings[self._side][self._history.offset], None)
        if self._stateful:
            self._side ^= 1

    def advance(self) -> None:
        """Run the graph on the window just pushed (its output unused): the state follows the rows."""
        if self._stateful:
            self.step()

    def step(self) -> list[float]:
        """The model's output for the window just pushed, as floats."""
        if self._fresh:
            # The windowed form pads the first window with copies of its first row, i.e. a plant
            # resting there forever; the state reaches the same point after prime_steps runs.
            self._fresh = False
            for _ in range(self._prime):
                self._run_once()
        self._run_once()
        return self._out_row.tolist()
