"""Certification scenarios: what ``neuroctl certify`` runs and what each run must show (docs/certify.md).

A ``Scenario`` is one closed-loop run from rest: the set point leaves ``y0`` at sample 0 as a step
(``ramp = 0``) or a ramp of ``ramp`` samples, on a plant that may differ from its description
(gain, dead time), with measurement and input noise, and with a link fault.  ``Criteria`` are
its pass criteria, in units that carry over from plant to plant:

    oe_max          mean |y - y_sp| over the last OE_TAIL samples, as a fraction of the output span
    oe_per_change   ... plus this fraction of the set-point change (the offset a gain error leaves
                    grows with the move: a controller without feedback keeps |1 - g| of it)
    overshoot_max   largest excursion beyond the final set point, as a fraction of the set-point change
    settling_max    samples from the end of the set-point move until the output stays within
                    ``settling_band`` (fraction of the output span) of its final value
    bound_violations_max   samples with an input outside its bounds or moving faster than its rate
    fallback        never | in_fault (entered during the fault, left after it) | allowed_in_fault
    recover_max     samples after a fault ends by which the model must be back in control

``None`` switches a criterion off.  ``default_matrix(spec)`` builds the default set from the plant
description alone (no per-plant tables): set points spread over the output range, kept only where
the plant can hold them inside its input bounds under every gain tried.
"""

from __future__ import annotations

import zlib
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from neuroctl.runtime.deploy import STALE_SAMPLES
from neuroctl.runtime.plant_spec import PlantSpec, TransferElement
from neuroctl.runtime.yamlconf import ConfigError, Section, load_yaml
from neuroctl.sim_bridge.closed_loop import OE_TAIL

SCENARIOS_FORMAT = "neuroctl.scenarios/1"
KINDS = ("step", "ramp", "change", "gain", "dead_time", "noise", "fault", "sil")
FAULTS = ("drop", "stall", "nan")
TRANSPORTS = ("core", "zenoh", "can")
FALLBACK_RULES = ("never", "in_fault", "allowed_in_fault")
# Set points as fractions of the output range: both ends, the middle, and values off any round grid
# a trainer is likely to have used (so most of them were never seen in training).
SETPOINT_FRACTIONS = (0.03, 0.12, 0.21, 0.33, 0.45, 0.55, 0.67, 0.79, 0.88, 0.97)
MIN_CHANGE = 0.02        # a set point this close to y0 (fraction of the span) is no step: left out
INPUT_MARGIN = 0.01      # the steady input must stay this far (fraction of the input span) inside its bounds
SETTLE_TOL = 0.02        # the open-loop settling time: to within 2 % of the final value


@dataclass(frozen=True)
class Criteria:
    oe_max: float | None = 0.01
    oe_per_change: float = 0.0
    overshoot_max: float | None = 0.25
    settling_max: int | None = None
    settling_band: float = 0.02
    bound_violations_max: int = 0
    fallback: str = "never"
    recover_max: int = 1


# The documented defaults, by kind (docs/certify.md explains each choice).  ``settling_max`` is
# "auto": SETTLING_FACTOR times the plant's open-loop settling time.
DEFAULT_CRITERIA: dict[str, Any] = {"oe_max": 0.01, "oe_per_change": 0.0, "overshoot_max": 0.25,
                                    "settling_max": "auto",
                                    "settling_band": 0.02, "bound_violations_max": 0, "fallback": "never",
                                    "recover_max": 1}
DEFAULT_KIND_CRITERIA: dict[str, dict[str, Any]] = {
    # Under a wrong plant model the loop must stay stable, settle and keep its bounds; its offset
    # may grow with the move (feedback must at least halve the 20 % a ±20 % gain error leaves
    # without it), and the transient's shape is reported, not judged.  oe_per_change: 0 demands
    # offset-free control under mismatch; overshoot_max judges the transient.
    "gain": {"oe_per_change": 0.1, "overshoot_max": None},
    "dead_time": {"overshoot_max": None},
    # OE on the noise-free output; the noise itself keeps the output from settling in a band.
    "noise": {"oe_max": 0.03, "overshoot_max": None, "settling_max": None},
    "fault": {"fallback": "in_fault"},
}
SETTLING_FACTOR = 2.0


@dataclass(frozen=True)
class Fault:
    kind: str           # drop (each measurement lost with probability p) | stall (all lost) | nan
    start: int          # first sample of the fault
    length: int         # samples
    p: float = 1.0      # drop only

    @property
    def end(self) -> int:
        return self.start + self.length


@dataclass(frozen=True)
class Scenario:
    name: str
    kind: str
    setpoint: tuple[float, ...]
    y0: tuple[float, ...]
    steps: int
    seed: int
    criteria: Criteria
    ramp: int = 0                                    # samples from y0 to the set point (0: a step)
    gain: tuple[float, ...] | None = None            # plant gain factor per input (None: the plant's)
    dead_time: int = 0                               # samples added to (or taken from) every input delay
    output_variance: tuple[float, ...] | None = None
    input_variance: tuple[float, ...] | None = None
    fault: Fault | None = None
    transport: str = "core"                          # core, or a true SIL run over zenoh / can

    def describe(self) -> dict[str, Any]:
        """The scenario's definition as plain JSON (for the certificate)."""
        d = asdict(self)
        d["criteria"] = asdict(self.criteria)
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()}

    def schedule(self) -> np.ndarray:
        """The set point per sample, (steps, n_y): y0 at rest, then a step or a ramp to ``setpoint``."""
        y0, sp = np.asarray(self.y0, float), np.asarray(self.setpoint, float)
        frac = np.ones(self.steps) if self.ramp <= 0 else np.minimum(np.arange(self.steps) / self.ramp, 1.0)
        return y0 + frac[:, None] * (sp - y0)


@dataclass
class Settings:
    """Everything of a scenarios file except the scenarios themselves."""

    seed: int = 0
    steps: int | None = None                 # None: auto
    stale_timeout_s: float | None = None     # None: the deploy file's default
    criteria: dict[str, Any] = field(default_factory=lambda: dict(DEFAULT_CRITERIA))
    kinds: dict[str, dict[str, Any]] = field(default_factory=lambda: {k: dict(v) for k, v in
                                                                       DEFAULT_KIND_CRITERIA.items()})
    matrix: dict[str, Any] | None = field(default_factory=dict)   # None: no generated matrix
    source: str = "default"


def scenario_seed(base: int, name: str) -> int:
    """Each scenario's own seed: from the base seed and its name, never from where it runs."""
    return int(np.random.SeedSequence([base, zlib.crc32(name.encode())]).generate_state(1)[0])


# --- the plant -------------------------------------------------------------------------------


def open_loop_settling(spec: PlantSpec) -> int:
    """Samples the plant's own step response (each input alone) takes to stay within 2 % of its final value."""
    from neuroctl.sim_bridge.plant import discrete_model

    a, b, c = discrete_model(spec)
    gain = c @ np.linalg.solve(np.eye(a.shape[0]) - a, b)
    worst, horizon = 1, 20000
    for j in range(spec.n_u):
        x, ys = np.zeros(a.shape[0]), []
        for _ in range(horizon):
            x = a @ x + b[:, j]
            ys.append(c @ x)
            if len(ys) > 50 and len(ys) % 50 == 0:
                final = gain[:, j]
                err = np.abs(np.array(ys) - final) > SETTLE_TOL * np.maximum(np.abs(final), 1e-12)
                if not err[-50:].any():
                    break
        err = np.abs(np.array(ys) - gain[:, j]) > SETTLE_TOL * np.maximum(np.abs(gain[:, j]), 1e-12)
        bad = np.flatnonzero(err.any(axis=1))
        worst = max(worst, int(bad[-1]) + 2 if bad.size else 1)
    return worst


def with_dead_time(spec: PlantSpec, delta: int) -> PlantSpec | None:
    """The plant with ``delta`` samples more (or fewer) input delay on every path; None if impossible."""
    if delta == 0:
        return spec
    if spec.model_type != "state_space":
        assert spec.elements is not None
        live = [el for row in spec.elements for el in row if any(el.num)]
        if delta < 0 and any(el.delay + delta < 0 for el in live):
            return None
        rows = tuple(tuple(TransferElement(el.num, el.den, el.delay + delta) if any(el.num) else el for el in row)
                     for row in spec.elements)
        return replace(spec, elements=rows)
    if delta < 0 or spec.continuous:
        return None
    m = spec.matrices
    assert m is not None
    a, b, c = (np.asarray(m[k], float) for k in ("A", "B", "C"))
    for _ in range(delta):  # a register of the input in front of the plant
        n, nu = a.shape[0], b.shape[1]
        a = np.block([[a, b], [np.zeros((nu, n)), np.zeros((nu, nu))]])
        b = np.vstack([np.zeros((n, nu)), np.eye(nu)])
        c = np.hstack([c, np.zeros((c.shape[0], nu))])
    return replace(spec, matrices={**m, "A": a, "B": b, "C": c, "D": np.zeros((c.shape[0], b.shape[1]))})


def _dc_gain(spec: PlantSpec) -> np.ndarray:
    """The nominal steady-state gain K (n_y x n_u), once per plant description."""
    from neuroctl.sim_bridge.plant import discrete_model

    key = (spec.name, spec.source, id(spec))
    if key not in _DC_GAINS:
        a, b, c = discrete_model(spec)
        _DC_GAINS[key] = c @ np.linalg.solve(np.eye(a.shape[0]) - a, b)
    return _DC_GAINS[key]


_DC_GAINS: dict[tuple, np.ndarray] = {}


def _feasible(spec: PlantSpec, ys: np.ndarray, gains: list[np.ndarray]) -> np.ndarray:
    """Which outputs the plant can hold inside its input bounds (with a margin), under every gain.

    The steady input is Plant.steady_input's: least squares on the gain-scaled DC gain; an output
    that least squares cannot reach exactly (a non-square plant) is not feasible either.
    """
    margin = INPUT_MARGIN * (spec.u_max - spec.u_min)
    ok = np.ones(len(ys), bool)
    for g in gains:
        k = _dc_gain(spec) * g
        u = np.linalg.lstsq(k, ys.T, rcond=None)[0].T
        exact = np.all(np.abs(u @ k.T - ys) <= 1e-6 * (1 + np.abs(ys).max()), axis=1)
        ok &= np.all((u >= spec.u_min + margin) & (u <= spec.u_max - margin), axis=1) & exact
    return ok


def default_setpoints(spec: PlantSpec, gains: list[np.ndarray], count: int = len(SETPOINT_FRACTIONS)) -> list[tuple]:
    """Set points spread over the output range that the plant can hold under every gain in ``gains``.

    SISO: the SETPOINT_FRACTIONS of the range.  MIMO: the grid of those fractions per output, kept
    where reachable, thinned to ``count`` points by farthest-point sampling (deterministic).
    """
    span = spec.y_max - spec.y_min
    frac = np.array(SETPOINT_FRACTIONS)
    if spec.n_y == 1:
        cand = (spec.y_min + frac[:, None] * span).round(10)
    else:
        grids = np.meshgrid(*[frac] * spec.n_y, indexing="ij")
        cand = (spec.y_min + np.stack([g.reshape(-1) for g in grids], axis=1) * span).round(10)
    far = np.any(np.abs(cand - spec.y0) >= MIN_CHANGE * span, axis=1)
    cand = cand[far & _feasible(spec, cand, gains)]
    if len(cand) <= count:
        return [tuple(float(v) for v in c) for c in cand]
    scaled = (cand - spec.y_min) / span
    chosen = [int(np.argmin(np.linalg.norm(scaled - scaled.mean(axis=0), axis=1)))]
    dist = np.linalg.norm(scaled - scaled[chosen[0]], axis=1)
    while len(chosen) < count:
        nxt = int(np.argmax(dist))
        chosen.append(nxt)
        dist = np.minimum(dist, np.linalg.norm(scaled - scaled[nxt], axis=1))
    return [tuple(float(v) for v in cand[i]) for i in sorted(chosen, key=lambda i: tuple(cand[i]))]


# --- criteria --------------------------------------------------------------------------------

CRITERIA_KEYS = tuple(DEFAULT_CRITERIA)


def check_criteria(sec: Section) -> dict[str, Any]:
    """Validate a (partial) criteria mapping of a scenarios file; return it as plain values."""
    sec.unknown_keys(CRITERIA_KEYS)
    out: dict[str, Any] = {}
    for key in sec.data:
        value = sec.raw(key)
        if key == "fallback":
            out[key] = sec.get_str(key, choices=FALLBACK_RULES)
        elif key in ("bound_violations_max", "recover_max"):
            out[key] = sec.get_int(key, min=0)
        elif key == "settling_max":
            if value is None or value == "auto":
                out[key] = value
            else:
                out[key] = sec.get_int(key, min=1)
        elif key == "settling_band":
            out[key] = sec.get_float(key, positive=True, max=1.0)
        elif key == "oe_per_change":
            out[key] = sec.get_float(key, min=0.0)
        else:  # oe_max, overshoot_max: fractions, or null to switch the check off
            out[key] = None if value is None else sec.get_float(key, min=0.0)
    return out


def resolve_criteria(settings: Settings, kind: str, own: dict[str, Any], settle: int,
                     dead_time: int = 0) -> Criteria:
    merged = {**DEFAULT_CRITERIA, **settings.criteria, **settings.kinds.get(kind, {}), **own}
    if merged["settling_max"] == "auto":
        merged["settling_max"] = int(np.ceil(SETTLING_FACTOR * settle)) + max(dead_time, 0)
    return Criteria(**merged)


# --- the default matrix ------------------------------------------------------------------------


def _fmt(values) -> str:
    return ",".join(f"{v:g}" for v in values)


def _gain_vectors(sec: Section, key: str, n_u: int, default: list) -> list[np.ndarray]:
    raw = sec.raw(key, default)
    if not isinstance(raw, list):
        raise sec.error(key, raw, "a list of gain factors (numbers, or lists of one per input)")
    out = []
    for g in raw:
        vec = np.broadcast_to(np.asarray(g, float), (n_u,)) if isinstance(g, (int, float)) else np.asarray(g, float)
        if vec.shape != (n_u,) or not np.all(np.isfinite(vec)) or np.any(vec <= 0):
            raise sec.error(key, raw, f"positive gain factors, each one number or a list of {n_u}")
        out.append(vec.astype(float))
    return out


@dataclass
class MatrixPlan:
    """The numbers the generated matrix is built from (recorded in the certificate)."""

    settle: int
    steps: int
    ramp: int
    stale_samples: int
    setpoints: list[tuple]
    gains: list[list[float]]
    dead_times: list[int]
    output_noise_std: float
    input_noise_std: float
    faults: list[str]
    sil: dict[str, int]
    skipped: list[str] = field(default_factory=list)


def build_scenarios(spec: PlantSpec, settings: Settings, explicit: list[dict] | None = None,
                    file: str | Path = "<default scenarios>") -> tuple[list[Scenario], MatrixPlan]:
    """The generated matrix (unless ``matrix: false``) plus the file's explicit scenarios."""
    settle = open_loop_settling(spec)
    stale_s = settings.stale_timeout_s if settings.stale_timeout_s is not None else STALE_SAMPLES * spec.ts
    stale_samples = int(np.floor(stale_s / spec.ts + 1e-9))
    m = Section(settings.matrix or {}, file, "matrix.")
    m.unknown_keys(("families", "setpoints", "gains", "dead_times", "output_noise_std", "input_noise_std",
                    "faults", "fault_setpoints", "sil", "ramp"))
    ramp = m.get_int("ramp", max(20, 2 * settle), min=1) if m.has("ramp") else max(20, 2 * settle)
    steps = settings.steps or OE_TAIL + max(200, 4 * settle, ramp + 2 * settle)
    plan = MatrixPlan(settle=settle, steps=steps, ramp=ramp, stale_samples=stale_samples, setpoints=[], gains=[],
                      dead_times=[], output_noise_std=0.0, input_noise_std=0.0, faults=[], sil={})
    scenarios: list[Scenario] = []
    if settings.matrix is not None:
        scenarios = _matrix(spec, settings, m, plan)
    for i, raw in enumerate(explicit or []):
        scenarios.append(_explicit(spec, settings, Section(raw, file, f"scenarios[{i}]."), plan))
    names = [s.name for s in scenarios]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ConfigError(file, "scenarios", dup, "unique scenario names")
    return scenarios, plan


def _matrix(spec: PlantSpec, settings: Settings, m: Section, plan: MatrixPlan) -> list[Scenario]:
    families = m.raw("families", list(KINDS[:-1]))
    if not isinstance(families, list) or any(f not in KINDS[:-1] for f in families):
        raise m.error("families", families, "a list of: " + ", ".join(KINDS[:-1]))
    gains = _gain_vectors(m, "gains", spec.n_u, [0.8, 1.2] if spec.n_u == 1 else
                          [0.8, 1.2, [1.2] + [0.8] * (spec.n_u - 1), [0.8] + [1.2] * (spec.n_u - 1)])
    dead_times = m.raw("dead_times", [-1, 1])
    if not isinstance(dead_times, list) or any(isinstance(d, bool) or not isinstance(d, int) or d == 0
                                               for d in dead_times):
        raise m.error("dead_times", dead_times, "a list of non-zero whole numbers of samples")
    out_std = m.get_float("output_noise_std", 0.01, min=0.0)
    in_std = m.get_float("input_noise_std", 0.01, min=0.0)
    faults = m.raw("faults", list(FAULTS))
    if not isinstance(faults, list) or any(f not in FAULTS for f in faults):
        raise m.error("faults", faults, "a list of: " + ", ".join(FAULTS))
    n_fault_sp = m.get_int("fault_setpoints", 4, min=1)
    sil = m.section("sil", {"zenoh": 2, "can": 2})
    sil.unknown_keys(("zenoh", "can"))
    sil_counts = {t: sil.get_int(t, 2, min=0) for t in ("zenoh", "can")}

    nominal = np.ones(spec.n_u)
    if m.has("setpoints") and m.raw("setpoints") != "auto":
        sps = _setpoint_list(m, "setpoints", spec)
    else:
        sps = default_setpoints(spec, [nominal])
    plan.setpoints, plan.gains, plan.dead_times = sps, [g.tolist() for g in gains], list(dead_times)
    plan.output_noise_std, plan.input_noise_std = out_std, in_std
    plan.faults, plan.sil = list(faults), sil_counts
    y0 = tuple(float(v) for v in spec.y0)
    span, u_span = spec.y_max - spec.y_min, spec.u_max - spec.u_min
    out: list[Scenario] = []

    def add(kind: str, name: str, sp: tuple, **kw) -> Scenario:
        crit = resolve_criteria(settings, kind, {}, plan.settle, kw.get("dead_time", 0))
        sc = Scenario(name=name, kind=kind, setpoint=sp, y0=kw.pop("y0", y0), steps=plan.steps,
                      seed=scenario_seed(settings.seed, name), criteria=crit, **kw)
        out.append(sc)
        return sc

    if "step" in families:
        for sp in sps:
            add("step", f"step_sp{_fmt(sp)}", sp)
    if "ramp" in families:
        for sp in sps:
            add("ramp", f"ramp_sp{_fmt(sp)}", sp, ramp=plan.ramp)
    if "change" in families:
        n = len(sps)
        for i, sp in enumerate(sps):
            start = sps[(i + n // 2) % n]
            if start != sp:
                add("change", f"change_sp{_fmt(start)}_to_sp{_fmt(sp)}", sp, y0=start)
    if "gain" in families:
        for g in gains:
            ok = _feasible(spec, np.array(sps), [g])
            for sp, fine in zip(sps, ok):
                gname = _fmt(g) if len(set(g.tolist())) > 1 else f"{g[0]:g}"
                if fine:
                    add("gain", f"gain{gname}_sp{_fmt(sp)}", sp, gain=tuple(g.tolist()))
                else:
                    plan.skipped.append(f"gain{gname}_sp{_fmt(sp)}: the plant cannot hold this set point "
                                        "inside its input bounds at this gain")
    if "dead_time" in families:
        for d in dead_times:
            if with_dead_time(spec, d) is None:
                plan.skipped.append(f"dead_time{d:+d}: the plant has no input delay to take away"
                                    if d < 0 else f"dead_time{d:+d}: not possible for this plant description")
                continue
            for sp in sps:
                add("dead_time", f"dead{d:+d}_sp{_fmt(sp)}", sp, dead_time=d)
    if "noise" in families:
        ov = tuple(float(v) for v in (out_std * span) ** 2)
        iv = tuple(float(v) for v in (in_std * u_span) ** 2)
        for label, kw in (("out", {"output_variance": ov}), ("in", {"input_variance": iv}),
                          ("both", {"output_variance": ov, "input_variance": iv})):
            for sp in sps:
                add("noise", f"noise_{label}_sp{_fmt(sp)}", sp, **kw)
    if "fault" in families:
        picks = [sps[i] for i in np.linspace(0, len(sps) - 1, min(n_fault_sp, len(sps))).round().astype(int)]
        for kind in faults:
            length = {"drop": 40, "stall": 3 * plan.stale_samples + 1, "nan": 5}[kind]
            start = (plan.steps - OE_TAIL - length) // 2
            fault = Fault(kind, start, length, 0.3 if kind == "drop" else 1.0)
            for sp in picks:
                sc = add("fault", f"{kind}_sp{_fmt(sp)}", sp, fault=fault)
                if kind == "drop":  # a few losses in a row may or may not reach the stale timeout
                    out[-1] = replace(sc, criteria=replace(sc.criteria, fallback="allowed_in_fault"))
    out.extend(_sil_sample(out, sil_counts, settings))
    return out


def _sil_sample(scenarios: list[Scenario], counts: dict[str, int], settings: Settings) -> list[Scenario]:
    """Copies of a few core-level scenarios to run as true SIL: one of each kind in turn, mid-range first."""
    pool: list[Scenario] = []
    for kind in ("step", "gain", "noise", "dead_time", "change"):
        same = [s for s in scenarios if s.kind == kind and s.fault is None and s.ramp == 0]
        if same:
            pool.append(same[len(same) // 2])
    out: list[Scenario] = []
    order = [t for i in range(max(counts.values(), default=0)) for t in ("zenoh", "can") if i < counts[t]]
    for i, transport in enumerate(order):
        if not pool:
            break
        base = pool[i % len(pool)]
        name = f"sil_{transport}_{base.name}"
        out.append(replace(base, name=name, kind="sil", transport=transport))
    return out


def _setpoint_list(sec: Section, key: str, spec: PlantSpec) -> list[tuple]:
    raw = sec.raw(key)
    if not isinstance(raw, list) or not raw:
        raise sec.error(key, raw, f"'auto' or a list of set points (numbers, or lists of {spec.n_y})")
    return [_point(sec, key, v, spec) for v in raw]


def _point(sec: Section, key: str, value, spec: PlantSpec) -> tuple:
    vec = [value] if isinstance(value, (int, float)) and not isinstance(value, bool) else value
    if (not isinstance(vec, list) or len(vec) != spec.n_y
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) for v in vec)):
        raise sec.error(key, value, f"a set point: {spec.n_y} finite number(s)")
    arr = np.asarray(vec, float)
    if np.any(arr < spec.y_min) or np.any(arr > spec.y_max):
        raise sec.error(key, value, f"a set point inside {spec.name}'s output range "
                                    f"[{spec.y_min.tolist()}, {spec.y_max.tolist()}]")
    return tuple(float(v) for v in arr)


def _explicit(spec: PlantSpec, settings: Settings, sec: Section, plan: MatrixPlan) -> Scenario:
    sec.unknown_keys(("name", "kind", "setpoint", "y0", "ramp", "gain", "dead_time", "output_variance",
                      "input_variance", "fault", "transport", "steps", "criteria"))
    name = sec.get_str("name")
    kind = sec.get_str("kind", "step", choices=KINDS)
    sp = _point(sec, "setpoint", sec.raw("setpoint"), spec)
    y0 = _point(sec, "y0", sec.raw("y0"), spec) if sec.has("y0") else tuple(float(v) for v in spec.y0)
    steps = sec.get_int("steps", plan.steps, min=OE_TAIL + 1)
    ramp = sec.get_int("ramp", 0, min=0)
    gain = tuple(sec.get_vector("gain", spec.n_u)) if sec.has("gain") else None
    if gain is not None and min(gain) <= 0:
        raise sec.error("gain", list(gain), "positive gain factors")
    dead = sec.get_int("dead_time", 0)
    if with_dead_time(spec, dead) is None:
        raise sec.error("dead_time", dead, f"a change of dead time plant '{spec.name}' allows")
    ov = tuple(sec.get_vector("output_variance", spec.n_y)) if sec.has("output_variance") else None
    iv = tuple(sec.get_vector("input_variance", spec.n_u)) if sec.has("input_variance") else None
    for key, v in (("output_variance", ov), ("input_variance", iv)):
        if v is not None and min(v) < 0:
            raise sec.error(key, list(v), "variances >= 0")
    fault = None
    if sec.has("fault"):
        f = sec.section("fault")
        f.unknown_keys(("kind", "start", "length", "p"))
        fault = Fault(f.get_str("kind", choices=FAULTS), f.get_int("start", min=1), f.get_int("length", min=1),
                      f.get_float("p", 1.0, min=0.0, max=1.0))
        if fault.end >= steps - OE_TAIL:
            raise f.error("length", fault.length, f"a fault that ends before the last {OE_TAIL} samples "
                                                  f"(steps {steps}), where OE is measured")
    transport = sec.get_str("transport", "core", choices=TRANSPORTS)
    if transport != "core" and (ramp or fault is not None):
        raise sec.error("transport", transport, "core for ramps and faults (the SIL harness runs constant "
                                                "set points on a healthy link)")
    own = check_criteria(sec.section("criteria", {}))
    base_kind = kind if kind != "sil" else "step"
    crit = resolve_criteria(settings, base_kind, own, plan.settle, dead)
    return Scenario(name=name, kind=kind, setpoint=sp, y0=y0, steps=steps, seed=scenario_seed(settings.seed, name),
                    criteria=crit, ramp=ramp, gain=gain, dead_time=dead, output_variance=ov, input_variance=iv,
                    fault=fault, transport=transport)


def load_settings(path: str | Path | None) -> tuple[Settings, list[dict]]:
    """A scenarios file (docs/certify.md), or the defaults when ``path`` is None."""
    if path is None:
        return Settings(), []
    data = load_yaml(path)
    top = Section(data, path)
    top.unknown_keys(("format", "seed", "steps", "stale_timeout_s", "criteria", "kinds", "matrix", "scenarios"))
    if top.has("format") and top.raw("format") != SCENARIOS_FORMAT:
        raise top.error("format", top.raw("format"), f"'{SCENARIOS_FORMAT}'")
    s = Settings(source=str(path))
    s.seed = top.get_int("seed", 0, min=0)
    if top.raw("steps", "auto") != "auto":
        s.steps = top.get_int("steps", min=OE_TAIL + 50)
    if top.raw("stale_timeout_s", "auto") != "auto":
        s.stale_timeout_s = top.get_float("stale_timeout_s", positive=True)
    s.criteria.update(check_criteria(top.section("criteria", {})))
    kinds = top.section("kinds", {})
    kinds.unknown_keys(KINDS)
    for kind in kinds.data:
        s.kinds[kind] = {**s.kinds.get(kind, {}), **check_criteria(kinds.section(kind))}
    matrix = top.raw("matrix", {})
    if matrix is False:
        s.matrix = None
    elif matrix is None or isinstance(matrix, dict):
        s.matrix = matrix or {}
    else:
        raise top.error("matrix", matrix, "a mapping of matrix settings, or false for none")
    explicit = top.raw("scenarios", [])
    if not isinstance(explicit, list) or not all(isinstance(x, dict) for x in explicit):
        raise top.error("scenarios", explicit, "a list of scenario mappings")
    if s.matrix is None and not explicit:
        raise top.error("scenarios", explicit, "at least one scenario (matrix is false)")
    return s, explicit


def scenario_from_record(entry: dict[str, Any]) -> Scenario:
    """A scenario back from its certificate entry, to re-run it and compare figures."""
    d = dict(entry["definition"])
    fault = d.pop("fault", None)
    tuples = {k: tuple(d[k]) for k in ("setpoint", "y0", "gain", "output_variance", "input_variance") if k in d}
    return Scenario(name=entry["name"], kind=entry["kind"], criteria=Criteria(**entry["criteria"]),
                    fault=None if fault is None else Fault(**fault), **{**d, **tuples})
