"""``neuroctl certify``'s engine: a scenario matrix through the runtime's core and the plant.

Each scenario (sim_bridge/scenarios.py) is one closed-loop run of the *real* ``ControllerCore``
(the code an edge device runs: features, onnxruntime, limits, fallback) against the shared
``Plant``.  Per sample k, as the periodic loop of runtime/loop.py sees it:

    delivered y[k]      -> core.update(y[k], y_sp[k], t)
    lost y[k] (drop, stall): the last measurement is held -> core.update(y_last, ...) until the
                          deploy's stale timeout has passed, then core.fallback(t, "stale")
    NaN y[k]            -> core.update(NaN, ...): the core rejects it and falls back

The figures are taken on the plant's true (noise-free) output C x: what the process did, not
what the sensor said.  A few scenarios also run as true SIL (``transport`` zenoh or can: the
runtime as ``neuroctl run`` over a real transport, sim_bridge/sil.py) and must reproduce the
core-level trajectory exactly (lockstep).

Results do not depend on how the matrix is spread: each scenario has its own seed (from the base
seed and its name), its own plant and a freshly reset core, so ``--workers 1``, ``--workers N``
and Ray give the same figures, bit for bit.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from neuroctl.runtime.fallback import STALE
from neuroctl.sim_bridge.closed_loop import OE_TAIL, count_bound_violations
from neuroctl.sim_bridge.scenarios import Scenario, with_dead_time

SIL_MATCH_TOL = 1e-9   # lockstep SIL must give the core-level trajectory (float noise only)
FIG_DIGITS = 6          # significant digits kept in figures (identical for every run of one seed)


@dataclass
class Job:
    """What every worker needs: the model, the plant description file and the loop's stale timeout."""

    model: str
    plant_file: str
    stale_timeout_s: float


@dataclass
class Result:
    name: str
    passed: bool
    figures: dict[str, Any]
    checks: list[dict[str, Any]]
    score: float                       # worst figure/limit ratio: the report's "worst first" order
    y: np.ndarray                      # true output (steps, n_y)
    y_meas: np.ndarray
    u: np.ndarray
    y_sp: np.ndarray
    fallback: np.ndarray               # (steps,) bool: the core was in fallback at sample k
    u_rest: np.ndarray
    wall_s: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict)

    def record(self) -> dict[str, Any]:
        return {"name": self.name, "passed": self.passed, **self.figures,
                "failed": [c["criterion"] for c in self.checks if not c["ok"]]}


# --- one worker's state: the core is loaded once per process and reset per scenario -----------

_CACHE: dict[tuple, Any] = {}
_SPECS: dict[str, Any] = {}


def _spec(job: Job):
    if job.plant_file not in _SPECS:
        from neuroctl.runtime.plant_spec import load_plant_spec

        _SPECS.clear()
        _SPECS[job.plant_file] = load_plant_spec(job.plant_file)
    return _SPECS[job.plant_file]


def _core_and_spec(job: Job):
    key = (job.model, job.plant_file)
    if key not in _CACHE:
        from neuroctl.runtime.controller import ControllerCore

        spec = _spec(job)
        _CACHE.clear()
        _CACHE[key] = (ControllerCore.from_manifest(job.model, spec), spec)
    return _CACHE[key]


# --- one scenario ------------------------------------------------------------------------------


def simulate(sc: Scenario, core, spec, stale_timeout_s: float):
    """The core-level closed loop of one scenario; returns the arrays and the core's counters."""
    from neuroctl.sim_bridge.plant import Plant

    plant_spec = with_dead_time(spec, sc.dead_time)
    plant = Plant(plant_spec, seed=sc.seed, gain_scale=sc.gain, output_variance=sc.output_variance,
                  input_variance=sc.input_variance)
    steps, n_y, n_u, ts = sc.steps, spec.n_y, spec.n_u, spec.ts
    sp = sc.schedule()
    lost, nan = _fault_masks(sc)
    ys, yt, us = np.empty((steps, n_y)), np.empty((steps, n_y)), np.empty((steps, n_u))
    fb = np.zeros(steps, bool)
    y = plant.reset(sc.y0)[0]
    u_rest = plant.u_rest[0].copy()
    core.reset(u_rest)
    ct = plant.C.T
    nan_y = np.full(n_y, np.nan)
    last_y, last_rx = y, 0
    for k in range(steps):
        t = k * ts
        yt[k] = plant.x[0] @ ct
        if nan[k]:
            u = core.update(nan_y, sp[k], t)
        elif lost[k]:
            u = core.fallback(t, STALE) if (k - last_rx) * ts > stale_timeout_s else core.update(last_y, sp[k], t)
        else:
            last_y, last_rx = y, k
            u = core.update(y, sp[k], t)
        fb[k] = core.mode == "fallback"
        ys[k], us[k] = y, u
        y = plant.step(u)[0]
    return ys, yt, us, sp, fb, u_rest, core.counters.as_dict()


def _fault_masks(sc: Scenario) -> tuple[np.ndarray, np.ndarray]:
    lost, nan = np.zeros(sc.steps, bool), np.zeros(sc.steps, bool)
    f = sc.fault
    if f is not None:
        window = slice(f.start, min(f.end, sc.steps))
        if f.kind == "nan":
            nan[window] = True
        elif f.kind == "stall":
            lost[window] = True
        else:  # drop: its own stream, so the plant's noise does not depend on the loss pattern
            rng = np.random.default_rng([sc.seed, 1])
            lost[window] = rng.random(window.stop - window.start) < f.p
    return lost, nan


def figures(sc: Scenario, spec, yt: np.ndarray, us: np.ndarray, sp: np.ndarray, fb: np.ndarray,
            u_rest: np.ndarray, counters: dict) -> dict[str, Any]:
    """What a control engineer reads off one run (true output; per output where it is a list)."""
    span = spec.y_max - spec.y_min
    err = yt - sp
    tail = slice(-OE_TAIL, None)
    oe = np.mean(np.abs(err[tail]), axis=0)
    final_sp = sp[-1]
    # Overshoot: the largest excursion of any output beyond its final set point, per unit of the
    # largest move (each output in units of its span), so an output that hardly moves (MIMO
    # interaction) is not judged against its own tiny change.
    move = np.abs(final_sp - np.asarray(sc.y0)) / span
    overshoot = None
    if move.max() >= 0.01:
        direction = np.where(final_sp >= np.asarray(sc.y0), 1.0, -1.0)
        dev = yt - final_sp
        # An output that does not move overshoots in either direction.
        beyond = np.where(move >= 0.01, np.max(direction * dev, axis=0), np.max(np.abs(dev), axis=0)) / span
        overshoot = float(max(0.0, beyond.max()) / move.max())
    settle_from = sc.ramp
    final_y = yt[tail].mean(axis=0)
    outside = np.any(np.abs(yt[settle_from:] - final_y) > sc.criteria.settling_band * span, axis=1)
    bad = np.flatnonzero(outside)
    settling = int(bad[-1]) + 1 if bad.size else 0
    fig: dict[str, Any] = {
        "oe": oe.tolist(),
        "oe_frac": float(np.max(oe / span)),
        "mse": np.mean(err**2, axis=0).tolist(),
        "overshoot": overshoot,
        "settling": settling,
        "bound_violations": count_bound_violations(us, u_rest, spec.u_min, spec.u_max, spec.du_max),
        "u_min": us.min(axis=0).tolist(),
        "u_max": us.max(axis=0).tolist(),
        "output_excursions": int(np.any((yt < spec.y_min) | (yt > spec.y_max), axis=1).sum()),
        "fallback_entries": int(counters["fallback_entries"]),
        "fallback_steps": int(sum(counters["fallback_steps"].values())),
        "rejected": int(sum(counters["rejected"].values())),
    }
    f = sc.fault
    if f is not None:
        window = np.zeros(len(fb), bool)
        window[f.start:f.end] = True
        after = np.flatnonzero(~fb[f.end:])
        fig["fallback_in_fault"] = int(fb[window].sum())
        fig["recovered_after"] = int(after[0]) if after.size else None
        # Fallback samples outside the fault (and its allowed recovery) are failures in any rule.
        late = np.zeros(len(fb), bool)
        late[f.end + sc.criteria.recover_max:] = True
        fig["fallback_outside_fault"] = int((fb & ~window & (late | (np.arange(len(fb)) < f.start))).sum())
    return _rounded(fig)


def judge(sc: Scenario, spec, fig: dict[str, Any]) -> tuple[bool, list[dict[str, Any]], float]:
    """Each criterion as {criterion, value, limit, ok}; the verdict; the worst value/limit ratio."""
    c = sc.criteria
    checks: list[dict[str, Any]] = []
    span = (spec.y_max - spec.y_min).tolist()
    change = (np.asarray(sc.setpoint) - np.asarray(sc.y0)).tolist()

    def check(name: str, value, limit, ok: bool, ratio: float | None = None) -> None:
        checks.append({"criterion": name, "value": value, "limit": limit, "ok": bool(ok),
                       "ratio": None if ratio is None else _round(ratio)})

    if c.oe_max is not None:
        limit = [c.oe_max * s + c.oe_per_change * abs(d) for s, d in zip(span, change)]
        ratio = max(o / lim if lim > 0 else (0.0 if o == 0 else 1e9) for o, lim in zip(fig["oe"], limit))
        check("oe", fig["oe"], _rounded(limit), ratio <= 1.0, ratio)
    if c.overshoot_max is not None and fig["overshoot"] is not None:
        v = fig["overshoot"]
        check("overshoot", v, c.overshoot_max, v <= c.overshoot_max, v / c.overshoot_max if c.overshoot_max else None)
    if c.settling_max is not None:
        v = fig["settling"]
        check("settling", v, c.settling_max, v <= c.settling_max, v / c.settling_max)
    check("bound_violations", fig["bound_violations"], c.bound_violations_max,
          fig["bound_violations"] <= c.bound_violations_max)
    if sc.fault is None:
        if c.fallback != "allowed_in_fault":
            check("fallback", fig["fallback_steps"], 0, fig["fallback_steps"] == 0)
    else:
        rec = fig["recovered_after"]
        left = rec is not None and rec <= c.recover_max
        check("fallback_left", rec, c.recover_max, left)
        check("fallback_outside_fault", fig["fallback_outside_fault"], 0, fig["fallback_outside_fault"] == 0)
        if c.fallback == "in_fault":
            check("fallback_entered", fig["fallback_in_fault"], ">= 1", fig["fallback_in_fault"] >= 1)
        elif c.fallback == "never":
            check("fallback", fig["fallback_steps"], 0, fig["fallback_steps"] == 0)
    if "sil" in fig:
        s = fig["sil"]
        check("sil_match", s["max_abs_diff"], SIL_MATCH_TOL, s["max_abs_diff"] <= SIL_MATCH_TOL)
    passed = all(ch["ok"] for ch in checks)
    ratios = [ch["ratio"] for ch in checks if ch["ratio"] is not None]
    score = max(ratios, default=0.0)
    if not passed:
        score = max(score, 1.0) + 1e6  # every failure before every pass
    return passed, checks, float(score)


def run_scenario(sc: Scenario, job: Job) -> Result:
    """One scenario, all of it in this process: the core-level run and, for a SIL one, the SIL run."""
    result = core_part(sc, job)
    return result if sc.transport == "core" else with_sil(sc, job, result, sil_part(sc, job))


def core_part(sc: Scenario, job: Job) -> Result:
    """The core-level closed loop of ``sc``, judged (a SIL scenario's verdict waits for ``with_sil``)."""
    import time

    core, spec = _core_and_spec(job)
    t0 = time.perf_counter()
    ys, yt, us, sp, fb, u_rest, counters = simulate(sc, core, spec, job.stale_timeout_s)
    fig = figures(sc, spec, yt, us, sp, fb, u_rest, counters)
    passed, checks, score = judge(sc, spec, fig)
    return Result(sc.name, passed, fig, checks, score, yt, ys, us, sp, fb, u_rest, time.perf_counter() - t0)


@dataclass
class SilRun:
    """What a true SIL run of a scenario gave: the trajectory as the plant saw it, and the link's counts."""

    y: np.ndarray
    u: np.ndarray
    extra: dict[str, Any]
    wall_s: float


def sil_part(sc: Scenario, job: Job) -> SilRun:
    """The same scenario as true SIL: the runtime over Zenoh (a ``neuroctl run`` process) or CAN.

    Needs no controller core here: over Zenoh this process only steps the plant and waits on the
    runtime process and the network, so the parallel runs keep it beside their CPU workers.
    """
    import time

    from neuroctl.sim_bridge.sil import run_sil

    t0 = time.perf_counter()
    spec = _spec(job)
    res = run_sil(with_dead_time(spec, sc.dead_time), job.plant_file, Path(job.model), sc.transport,
                  [list(sc.setpoint)], sc.steps, list(sc.y0), None if sc.gain is None else list(sc.gain),
                  seed=sc.seed, output_noise=None if sc.output_variance is None else list(sc.output_variance),
                  input_noise=None if sc.input_variance is None else list(sc.input_variance))
    traj, t = res.trajectories[0], res.report["transport"]
    # Only the trajectory is a figure: message counts depend on the machine's load (a late reply
    # makes the bridge publish y[k] again, and the repeat is counted and dropped as designed).
    extra = {"steps_per_s": t["steps_per_s"][0], "republished": int(t["republished"]), "lost": int(t["lost"]),
             "rejected": int(t["rejected"])}
    return SilRun(traj.y, traj.u, extra, time.perf_counter() - t0)


def with_sil(sc: Scenario, job: Job, result: Result, sil: SilRun) -> Result:
    """The SIL scenario's result: its core-level run, how far the SIL run is from it, and the verdict."""
    diff = float(max(np.max(np.abs(sil.u - result.u)), np.max(np.abs(sil.y - result.y_meas))))
    fig = {**result.figures, "sil": {"transport": sc.transport, "max_abs_diff": _round(diff)}}
    passed, checks, score = judge(sc, _spec(job), fig)
    return replace(result, passed=passed, figures=fig, checks=checks, score=score,
                   wall_s=result.wall_s + sil.wall_s, extra=sil.extra)


def _round(v: float) -> float:
    return float(f"{v:.{FIG_DIGITS}g}")


def _rounded(obj):
    if isinstance(obj, float):
        return _round(obj)
    if isinstance(obj, list):
        return [_rounded(v) for v in obj]
    if isinstance(obj, dict):
        return {k: _rounded(v) for k, v in obj.items()}
    return obj


# --- many scenarios ----------------------------------------------------------------------------


def _run_batch(batch: list[tuple[int, Scenario]], job: Job) -> list[tuple[int, Result]]:
    return [(i, run_scenario(sc, job)) for i, sc in batch]


def _cost(sc: Scenario) -> float:
    """Rough relative cost, so the long ones start first and no worker is left with a tail."""
    return sc.steps * (40.0 if sc.transport == "zenoh" else 8.0 if sc.transport == "can" else 1.0)


def _batches(scenarios: list[Scenario], size: int) -> list[list[tuple[int, Scenario]]]:
    """The costly first: each Zenoh SIL run alone, the CAN ones together (a process imports python-can
    and the DBC once, ~0.3 s), then the core-level runs ``size`` at a time."""
    order = sorted(range(len(scenarios)), key=lambda i: -_cost(scenarios[i]))
    zenoh = [[(i, scenarios[i])] for i in order if scenarios[i].transport == "zenoh"]
    can = [[(i, scenarios[i]) for i in order if scenarios[i].transport == "can"]]
    core = [i for i in order if scenarios[i].transport == "core"]
    return zenoh + [b for b in can if b] + [[(i, scenarios[i]) for i in core[j:j + size]]
                                             for j in range(0, len(core), size)]


def run_matrix(scenarios: list[Scenario], job: Job, *, workers: int = 1, ray_address: str | None = None,
               progress=None) -> list[Result]:
    """Every scenario's result, in the order given, however the work was spread."""
    results: list[Result | None] = [None] * len(scenarios)

    def take(done: list[tuple[int, Result]]) -> None:
        for i, r in done:
            results[i] = r
        if progress is not None:
            progress(len(done))

    if ray_address is not None:
        _run_ray(scenarios, job, ray_address, workers, take)
    elif workers <= 1:
        for batch in _batches(scenarios, 1):
            take(_run_batch(batch, job))
    else:
        _run_pool(scenarios, job, workers, take)
    assert all(r is not None for r in results)
    return results  # type: ignore[return-value]


def _run_core_parts(batch: list[tuple[int, Scenario]], job: Job) -> list[tuple[int, Result]]:
    return [(i, core_part(sc, job)) for i, sc in batch]


def _run_pool(scenarios: list[Scenario], job: Job, workers: int, take) -> None:
    """``workers`` processes for the CPU work; the Zenoh SIL runs on threads here, beside them.

    A Zenoh SIL run spends its time waiting: for its ``neuroctl run`` process to start, then on
    each round trip.  Held in a worker, it left that worker's core idle for most of its wall
    time (and the two of them, started first as the longest jobs, held both workers of a 2-core
    run at once).  So its core-level twin goes to the workers like any other scenario, the SIL
    run itself to one of at most ``workers`` threads of this process, started at once, and the
    halves are put together here.  Threads, not forked helpers: a process forked after this one
    has used Zenoh inherits a Zenoh that hangs, and the workers never touch Zenoh.  CAN SIL runs
    in-process (the runtime's loop and the bridge are threads on one virtual bus): CPU work,
    for the workers.
    """
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, ThreadPoolExecutor, wait

    # fork: the workers inherit the imported modules (no per-worker start-up of numpy and
    # onnxruntime); they open no Zenoh session (a forked one would inherit a dead runtime).
    ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
    waiting = [i for i, sc in enumerate(scenarios) if sc.transport == "zenoh"]
    rest = [i for i, sc in enumerate(scenarios) if sc.transport != "zenoh"]
    size = max(1, len([i for i in rest if scenarios[i].transport == "core"]) // (workers * 8))
    batches = [[(rest[j], scenarios[rest[j]]) for j, _ in b] for b in _batches([scenarios[i] for i in rest], size)]
    halves: dict[int, dict[str, Any]] = {i: {} for i in waiting}
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool, \
            ThreadPoolExecutor(max_workers=max(1, min(len(waiting), workers)), thread_name_prefix="sil") as sil:
        # The workers are forked first (all at the first submit), before any thread here runs Zenoh.
        kinds: dict[Any, tuple[str, int]] = {}
        if waiting:
            kinds[pool.submit(_run_core_parts, [(i, scenarios[i]) for i in waiting], job)] = ("core", -1)
        kinds.update({pool.submit(_run_batch, b, job): ("batch", -1) for b in batches})
        _spec(job)  # loaded once here, not raced for by the threads
        kinds.update({sil.submit(sil_part, scenarios[i], job): ("sil", i) for i in waiting})
        pending = set(kinds)
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                kind, i = kinds[fut]
                if kind == "batch":
                    take(fut.result())
                    continue
                for j, part in fut.result() if kind == "core" else [(i, fut.result())]:
                    halves[j][kind] = part
                    if len(halves[j]) == 2:
                        take([(j, with_sil(scenarios[j], job, halves[j]["core"], halves[j]["sil"]))])


def _run_ray(scenarios: list[Scenario], job: Job, address: str, workers: int, take) -> None:
    """The same batches as Ray tasks; the model and plant files travel as bytes (no shared disk needed)."""
    import ray

    init: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False, "configure_logging": False}
    if address == "local":
        init["num_cpus"] = workers if workers > 1 else os.cpu_count()
    else:
        init["address"] = address
    _ray_init(ray, init)
    try:
        bundle = ray.put(_bundle(job))
        remote = ray.remote(num_cpus=1)(_ray_batch)
        pending = [remote.remote(b, bundle) for b in _batches(scenarios, max(1, len(scenarios) // 16))]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            take(ray.get(done[0]))
    finally:
        ray.shutdown()


RAY_START_ATTEMPTS = 3


def _ray_init(ray, init: dict[str, Any]) -> None:
    """``ray.init``, tried again when a local node is slow to start (Ray waits 30 s for its raylet)."""
    from neuroctl.runtime.yamlconf import UserError

    for attempt in range(1, RAY_START_ATTEMPTS + 1):
        try:
            ray.init(**init)
            return
        except Exception as exc:  # noqa: BLE001 - Ray raises a bare Exception for a slow start
            ray.shutdown()
            if "timed out during startup" not in str(exc) or attempt == RAY_START_ATTEMPTS:
                raise UserError(f"Ray did not start ({init.get('address', 'local')}): {str(exc)[:200]}") from None


def _bundle(job: Job) -> dict[str, Any]:
    from neuroctl.runtime.manifest import manifest_path_for

    model, manifest = Path(job.model), manifest_path_for(job.model)
    return {"model_name": model.name, "model": model.read_bytes(), "manifest_name": manifest.name,
            "manifest": manifest.read_bytes(), "plant_name": Path(job.plant_file).name,
            "plant": Path(job.plant_file).read_bytes(), "stale_timeout_s": job.stale_timeout_s}


def _ray_batch(batch: list[tuple[int, Scenario]], bundle: dict[str, Any]) -> list[tuple[int, Result]]:
    import hashlib
    import tempfile

    digest = hashlib.sha256(bundle["model"] + bundle["manifest"] + bundle["plant"]).hexdigest()[:16]
    folder = Path(tempfile.gettempdir()) / f"neuroctl-certify-{digest}"
    folder.mkdir(exist_ok=True)
    for name_key, data_key in (("model_name", "model"), ("manifest_name", "manifest"), ("plant_name", "plant")):
        target = folder / bundle[name_key]
        if not target.is_file() or target.read_bytes() != bundle[data_key]:
            tmp = target.with_suffix(f".{os.getpid()}.tmp")
            tmp.write_bytes(bundle[data_key])
            tmp.replace(target)
    job = Job(str(folder / bundle["model_name"]), str(folder / bundle["plant_name"]), bundle["stale_timeout_s"])
    return _run_batch(batch, job)


# --- the certificate -----------------------------------------------------------------------------


def tool_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("neuroctl")
    except PackageNotFoundError:
        return "unknown"


def make_certificate(*, model: Path, plant_file: Path, plant_name: str, scenarios: list[Scenario],
                     results: list[Result], settings: dict[str, Any], command: str) -> dict[str, Any]:
    """The certificate's content (runtime/certificate.py reads it back); not yet signed."""
    from datetime import datetime, timezone

    from neuroctl.runtime.certificate import CERTIFICATE_FORMAT
    from neuroctl.runtime.manifest import load_manifest, manifest_path_for, sha256_file

    manifest = manifest_path_for(model)
    failing = [r.name for r in results if not r.passed]
    by_kind: dict[str, list[int]] = {}
    for sc, r in zip(scenarios, results):
        counts = by_kind.setdefault(sc.kind, [0, 0])
        counts[0] += int(r.passed)
        counts[1] += 1
    entries = []
    for sc, r in zip(scenarios, results):
        definition = sc.describe()
        criteria = definition.pop("criteria")
        for key in ("name", "kind"):
            definition.pop(key)
        definition = {k: v for k, v in definition.items() if v is not None}
        entries.append({"name": sc.name, "kind": sc.kind, "passed": r.passed, "definition": definition,
                        "criteria": criteria, "figures": r.figures, "checks": r.checks})
    return {
        "format": CERTIFICATE_FORMAT,
        "passed": not failing,
        "summary": {"scenarios": len(results), "passed": len(results) - len(failing), "failed": len(failing),
                    "failing": failing, "by_kind": {k: {"passed": v[0], "total": v[1]} for k, v in by_kind.items()}},
        "model": {"name": load_manifest(model).name, "file": model.name, "sha256": sha256_file(model)},
        "manifest": {"file": manifest.name, "sha256": sha256_file(manifest)},
        "plant": {"name": plant_name, "file": plant_file.name, "sha256": sha256_file(plant_file)},
        "tool": {"name": "neuroctl", "version": tool_version()},
        "created": datetime.now(timezone.utc).replace(microsecond=0).isoformat(),
        "command": command,
        "settings": settings,
        "scenarios": entries,
    }


def write_certificate(cert: dict[str, Any], path: Path) -> None:
    import json

    # Readable and diffable: the header indented, one line per scenario (a few hundred kB otherwise).
    head = {k: v for k, v in cert.items() if k != "scenarios"}
    text = json.dumps(head, indent=1, allow_nan=False)[:-2]
    rows = ",\n".join("  " + json.dumps(e, allow_nan=False) for e in cert["scenarios"])
    text += f',\n "scenarios": [\n{rows}\n ]\n}}\n'
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)  # never a half-written certificate beside a model
