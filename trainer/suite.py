"""Train and evaluate one algorithm on every plant of a suite: one job per plant, run anywhere.

A **suite file** (YAML, written by ``neuroctl plants generate``) lists plant descriptions, paths
relative to the file, and the set points to test each at::

    name: generality
    generated_by: neuroctl plants generate --family mix --count 24 --seed 11 --out suites/generality
    plants:
    - {plant: fopdt_11_00.yaml, family: fopdt, setpoints: [[0.5], [1.2], [1.8]]}

A **job** is one plant with one algorithm and one budget (``JobSpec``): a plain, picklable record.
``run_job`` does the whole thing in the process it is given, from the seed alone:

    lstmsnn   the MPC teacher's three closed-loop data sets (jump, sine, sine_and_jump), the
              LSTMSNN trained on them (trainer.imitation), exported to ONNX
    ddpg      settings derived from the plant (trainer.ddpg_settings: no preset), trained,
              exported to ONNX

then both are evaluated like ``neuroctl eval``: the exported ONNX model in the runtime's
``ControllerCore`` against the MPC teacher, from rest at y0, at each set point of the suite.
The result (metrics, pass/fail against the goals, time) is one JSON file per plant; an existing
file for the same job is reused, so an interrupted suite resumes where it stopped.

Jobs are independent and seeded, with one torch thread each, so a job gives the same numbers in
this process, in a local process pool or on a Ray worker; ``run_suite`` picks the executor, then
writes ``results.json``, ``results.md`` (the table) and one plot per plant.

Goals, per plant: OE <= 0.002 x the output's span on every output and set point (both
algorithms); for the LSTMSNN also MSE <= 1.05 x the MPC's (the sum over outputs of MSE / span^2).
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from neuroctl.runtime.yamlconf import ConfigError, Section, UserError, load_yaml

ALGOS = ("lstmsnn", "ddpg")
OE_FRACTION = 0.002     # goal: OE <= this x output span
MSE_RATIO = 1.05        # goal (imitation): MSE <= this x the MPC teacher's
EVAL_STEPS_GROWTH = 8   # an eval run is lengthened (x2 at a time) up to this factor until the MPC has settled
PROFILES = ("jump", "sine", "sine_and_jump")
# The imitation recipe for a plant of one's own (docs/own-plant.md gives the same commands).
# The jump set is recorded without measurement noise: the step transients, which decide the
# closed-loop MSE, are then learnt from exact outputs.  With noisy outputs in the window, least
# squares shrinks the learnt law towards zero (errors in variables) and the first moves of small
# steps came out timid.  The sine sets keep the noise the model must tolerate in service.
PROFILE_OUTPUT_VARIANCE = {"jump": 0.0}     # the others: mpc-data's default
IMITATION_EPOCHS = 20                       # when --epochs is not given
IMITATION_BATCH = 128                       # 4x the optimiser steps of the default 512 per epoch
# Half the windows see only the present set point (trainer.imitation.train.erase_setpoint_history):
# every eval run starts at rest with the set point already away from the output, a window the
# model otherwise never met in training, and its first moves there were timid.
IMITATION_SETPOINT_HISTORY_ERASE = 0.5
# Three DAgger rounds (trainer.imitation.dagger): behaviour cloning alone left a limit cycle on
# plants with long dead time and a tight rate limit, states its teacher's data never shows.
IMITATION_DAGGER_ROUNDS = 3
# Single-output plants, against the limit cycle on long dead time (docs/generality.md, "What
# changed"): twice the derived window (the derived one, state + 1 rows, reads the state through a
# high-gain inverse), and DAgger rollouts dithered by 0.2 x the rate limit (the teacher's answer to
# fast input motion; on 2x2 plants it was worse where tried).
IMITATION_SISO = {"window_scale": 2, "dagger_dither": 0.2}
# Plants with several outputs: the model also sees where each input lies against its bounds
# (lstmsnn docstring, point 6), and a third of the jump levels are reachable steady outputs K u
# (trainer.setpoints), which visit the strong direction of an ill-conditioned plant.  They keep
# the derived window: twice it passed mimo_ill_11_03 but failed 11_19 and 11_23 (docs/generality.md).
# Then 200 steps of closed-loop refinement (trainer.imitation.refine): on the slow ill-conditioned
# plants a move's small error leaves the weak direction behind, which only the closed loop shows.
IMITATION_MIMO = {"bound_features": True, "refine_steps": 200}
MIMO_LEVELS = "reachable"


def shape_options(n_y: int, epochs: int = IMITATION_EPOCHS) -> dict:
    """The recipe's ``Hyperparameters`` that depend on the plant's number of outputs; a budget of
    ``epochs`` epochs refines in proportion, so a tiny one refines briefly."""
    if n_y == 1:
        return IMITATION_SISO
    return {**IMITATION_MIMO, "refine_steps": refine_steps(epochs)}


def refine_steps(epochs: int) -> int:
    """The recipe's closed-loop refinement steps for a job of ``epochs`` epochs."""
    return max(1, round(IMITATION_MIMO["refine_steps"] * epochs / IMITATION_EPOCHS))


def data_levels(n_y: int) -> str:
    """How the recipe's data sets draw their jump levels (``neuroctl mpc-data --levels``)."""
    return "diagonal" if n_y == 1 else MIMO_LEVELS


def _flags(options: dict) -> str:
    """``Hyperparameters`` overrides as ``neuroctl train imitation`` flags."""
    return "".join(f" --{key.replace('_', '-')}" + ("" if value is True else f" {value}")
                   for key, value in options.items())


def recipe(algo: str, n_y: int) -> dict:
    """The suite's fixed training choices for ``algo`` on a plant with ``n_y`` outputs; part of a
    job's key, so a result made with another recipe is not reused."""
    if algo != "lstmsnn":
        return {}
    fixed = {"output_variance": PROFILE_OUTPUT_VARIANCE, "epochs": IMITATION_EPOCHS, "batch": IMITATION_BATCH,
             "setpoint_history_erase": IMITATION_SETPOINT_HISTORY_ERASE, "dagger_rounds": IMITATION_DAGGER_ROUNDS}
    levels = {} if data_levels(n_y) == "diagonal" else {"levels": data_levels(n_y)}  # keeps older keys valid
    return fixed | shape_options(n_y) | levels


# -- the suite file ----------------------------------------------------------------------------
@dataclass(frozen=True)
class SuitePlant:
    name: str
    path: str                                   # absolute path of the plant YAML
    family: str
    setpoints: tuple[tuple[float, ...], ...]
    held_out: bool = False


@dataclass(frozen=True)
class Suite:
    name: str
    path: str
    plants: tuple[SuitePlant, ...]


def load_suite(path: str | Path) -> Suite:
    """Read and check a suite file; every plant is loaded, so a bad one fails here in one line."""
    from neuroctl.runtime.plant_spec import load_plant_spec

    path = Path(path)
    top = Section(load_yaml(path), path)
    top.unknown_keys(("name", "generated_by", "description", "plants"))
    raw = top.raw("plants")
    if not isinstance(raw, list) or not raw:
        raise top.error("plants", raw, "a non-empty list of {plant, setpoints} entries")
    plants = []
    for i, item in enumerate(raw):
        if not isinstance(item, dict):
            raise top.error(f"plants[{i}]", item, "a mapping with keys plant, setpoints (family, held_out optional)")
        sec = Section(item, path, f"plants[{i}].")
        sec.unknown_keys(("plant", "family", "setpoints", "held_out"))
        file = (path.parent / sec.get_str("plant")).resolve()
        if not file.exists():
            raise sec.error("plant", sec.raw("plant"), f"a plant YAML next to the suite file ({file} does not exist)")
        spec = load_plant_spec(file)
        sps = sec.raw("setpoints")
        if (not isinstance(sps, list) or not sps or any(not isinstance(s, list) or len(s) != spec.n_y for s in sps)
                or any(isinstance(v, bool) or not isinstance(v, (int, float)) for s in sps for v in s)):
            raise sec.error("setpoints", sps, f"a list of set points with {spec.n_y} numbers each")
        arr = np.array(sps, float)
        if np.any(arr < spec.y_min) or np.any(arr > spec.y_max):
            raise sec.error("setpoints", sps,
                            f"values inside the output range {spec.y_min.tolist()}..{spec.y_max.tolist()}")
        plants.append(SuitePlant(spec.name, str(file), sec.get_str("family", "other"),
                                 tuple(tuple(float(v) for v in s) for s in sps), sec.get_bool("held_out", False)))
    names = [p.name for p in plants]
    if len(set(names)) != len(names):
        raise top.error("plants", names, "plants with distinct names")
    return Suite(top.get_str("name", path.stem), str(path), tuple(plants))


# -- one job -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Budget:
    """How much each job may do (counted in samples, epochs and steps, never in wall time)."""

    samples: int = 30_000          # lstmsnn: per data set (three sets per plant)
    epochs: int | None = None      # lstmsnn: None = the trainer's default
    ddpg_steps: int | None = None  # ddpg: None = the derived settings' stop rule
    eval_steps: int | None = None  # None: max(1000, 3 x the open-loop settling time)


@dataclass(frozen=True)
class JobSpec:
    algo: str
    plant: SuitePlant
    seed: int
    budget: Budget
    out_dir: str                   # where this plant's model, data and result go

    def key(self) -> str:
        """What the result depends on: a finished result with the same key is reused."""
        n_y = len(self.plant.setpoints[0])
        text = json.dumps({"algo": self.algo, "plant": asdict(self.plant) | {"path": Path(self.plant.path).name},
                           "plant_sha256": hashlib.sha256(Path(self.plant.path).read_bytes()).hexdigest(),
                           "seed": self.seed, "budget": asdict(self.budget), "recipe": recipe(self.algo, n_y)},
                          sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    @property
    def result_path(self) -> Path:
        return Path(self.out_dir) / f"{self.plant.name}.result.json"


def _eval_steps(spec, budget: Budget) -> int:
    from neuroctl.trainer.setpoints import settle_samples

    return budget.eval_steps or int(max(1000, 3 * settle_samples(spec)))


def _train_lstmsnn(job: JobSpec, spec, work: Path) -> tuple[Path, dict]:
    from neuroctl.trainer.imitation.train import Hyperparameters, train_imitation
    from neuroctl.trainer.mpc_data import DEFAULT_OUTPUT_VARIANCE, generate, save_dataset

    data = []
    for i, profile in enumerate(PROFILES):
        path = work / f"{spec.name}_{profile}.npz"
        variance = PROFILE_OUTPUT_VARIANCE.get(profile, DEFAULT_OUTPUT_VARIANCE)
        save_dataset(path, generate(spec, profile, job.budget.samples, seed=job.seed * 10 + i + 1,
                                    output_variance=variance, levels=data_levels(spec.n_y)))
        data.append(str(path))
    epochs = job.budget.epochs or IMITATION_EPOCHS
    hp = Hyperparameters.for_arch("lstmsnn", seed=job.seed, epochs=epochs, batch_size=IMITATION_BATCH,
                                  setpoint_history_erase=IMITATION_SETPOINT_HISTORY_ERASE,
                                  dagger_rounds=min(IMITATION_DAGGER_ROUNDS, epochs - 1),
                                  **shape_options(spec.n_y, epochs))
    out = work / f"{spec.name}_lstmsnn.onnx"
    command = (f"neuroctl suite run {job.plant.name}: neuroctl mpc-data --samples {job.budget.samples}"
               f" --levels {data_levels(spec.n_y)} (x3 profiles,"
               f" jump with --output-noise 0); neuroctl train imitation --arch lstmsnn --seed {job.seed}"
               f" --epochs {epochs} --batch-size {IMITATION_BATCH}"
               f" --setpoint-history-erase {IMITATION_SETPOINT_HISTORY_ERASE}"
               f" --dagger-rounds {hp.dagger_rounds}")
    command += _flags(shape_options(spec.n_y, epochs))
    res = train_imitation("lstmsnn", job.plant.path, data, str(out), hp, "cpu", command)
    for d in data:  # the data sets are reproducible from the seed; keep the result folder small
        Path(d).unlink()
    return out, {k: res[k] for k in ("best_epoch", "epochs_run", "dagger_windows")}


def _train_ddpg(job: JobSpec, spec, work: Path) -> tuple[Path, dict]:
    from dataclasses import replace

    from neuroctl.trainer.ddpg import export, train
    from neuroctl.trainer.ddpg_settings import check_config, derive_config

    cfg, why = derive_config(spec, seed=job.seed)
    if job.budget.ddpg_steps:
        cfg = replace(cfg, max_steps=job.budget.ddpg_steps)
    cfg = check_config(cfg, spec)
    out = work / f"{spec.name}_ddpg.onnx"
    result = train(cfg, spec, progress=False, log_path=out.with_name(out.stem + ".train.jsonl"))
    command = f"neuroctl train ddpg --plant {Path(job.plant.path).name} --seed {job.seed}" + (
        f" --steps {job.budget.ddpg_steps}" if job.budget.ddpg_steps else "") + f" --out {out.name}"
    export(result, spec, out, command=command, preset="auto", extra_hyperparameters={"derived_from": why})
    return out, {"env_steps": result.steps, "episodes": result.episodes, "best_step": result.best.get("step"),
                 "first_pass": result.first_pass}


TRAINERS: dict[str, Callable] = {"lstmsnn": _train_lstmsnn, "ddpg": _train_ddpg}


def evaluate_model(model: str | Path, spec, setpoints, steps: int) -> list[dict]:
    """The model and the MPC teacher at each set point from rest (``neuroctl eval``'s runs).

    OE is an offset, so it is read once the teacher has settled: where the MPC's own OE after
    ``steps`` samples is above the goal (an ill-conditioned plant's weak direction can creep for
    thousands of samples), both runs are repeated twice as long, up to ``EVAL_STEPS_GROWTH`` times
    ``steps``; each run records the length it used."""
    from neuroctl.sim_bridge.closed_loop import run_closed_loop, run_metrics, setpoint_schedule
    from neuroctl.sim_bridge.plant import Plant
    from neuroctl.trainer.controllers import make_controller

    span = spec.y_max - spec.y_min

    def run(ctl: str, sp, n: int) -> tuple[dict, Any]:
        traj = run_closed_loop(Plant(spec, seed=0), make_controller(ctl, spec), setpoint_schedule(sp, n, spec.n_y))
        m = run_metrics(traj, spec.u_min, spec.u_max, spec.du_max)
        m["mse_norm"] = float(np.sum(np.array(m["mse"]) / span**2))
        at_bound = (traj.u <= spec.u_min + 1e-6 * (spec.u_max - spec.u_min)) | (
            traj.u >= spec.u_max - 1e-6 * (spec.u_max - spec.u_min))
        m["samples_at_bound"] = int(np.any(at_bound, axis=1).sum())
        return m, traj

    runs = []
    for sp in setpoints:
        n = steps
        mpc, mpc_traj = run("mpc", sp, n)
        while np.max(np.array(mpc["oe"]) / span) > OE_FRACTION and n < EVAL_STEPS_GROWTH * steps:
            n *= 2
            mpc, mpc_traj = run("mpc", sp, n)
        ours, traj = run(str(model), sp, n)
        row: dict[str, Any] = {"setpoint": list(sp), "steps": n}
        for who, m, t in (("mpc", mpc, mpc_traj), ("model", ours, traj)):
            row[who] = m
            row[f"{who}_y"] = t.y.tolist()
            row[f"{who}_u"] = t.u.tolist()
        row["oe_over_span"] = float(np.max(np.array(row["model"]["oe"]) / span))
        row["mse_ratio"] = row["model"]["mse_norm"] / max(row["mpc"]["mse_norm"], 1e-300)
        runs.append(row)
    return runs


def judge(algo: str, runs: list[dict]) -> dict:
    worst_oe = max(r["oe_over_span"] for r in runs)
    worst_ratio = max(r["mse_ratio"] for r in runs)
    ok_oe = worst_oe <= OE_FRACTION
    ok_mse = worst_ratio <= MSE_RATIO
    violations = sum(r["model"]["bound_violations"] for r in runs)
    passed = ok_oe and violations == 0 and (ok_mse if algo == "lstmsnn" else True)
    return {"worst_oe_over_span": worst_oe, "worst_mse_ratio": worst_ratio, "oe_ok": ok_oe, "mse_ok": ok_mse,
            "bound_violations": violations, "passed": passed,
            "mpc_bound_active": any(r["mpc"]["samples_at_bound"] > 0 for r in runs)}


def run_job(job: JobSpec) -> dict:
    """Train, export and evaluate one plant; write and return its result (reused when already there)."""
    import torch
    from neuroctl.runtime.plant_spec import load_plant_spec

    if job.result_path.exists():
        old = json.loads(job.result_path.read_text())
        if old.get("key") == job.key():
            return old
    torch.set_num_threads(1)
    work = Path(job.out_dir)
    work.mkdir(parents=True, exist_ok=True)
    spec = load_plant_spec(job.plant.path)
    t0 = time.perf_counter()
    cpu0 = time.process_time()
    model, train_info = TRAINERS[job.algo](job, spec, work)
    train_s, train_cpu_s = time.perf_counter() - t0, time.process_time() - cpu0
    steps = _eval_steps(spec, job.budget)
    runs = evaluate_model(model, spec, job.plant.setpoints, steps)
    result = {"key": job.key(), "algo": job.algo, "plant": job.plant.name, "family": job.plant.family,
              "held_out": job.plant.held_out, "seed": job.seed, "budget": asdict(job.budget),
              "eval_steps": steps, "model": model.name, "training": train_info,
              "summary": judge(job.algo, runs), "runs": runs,
              "cost": {"train_wall_s": round(train_s, 1), "train_cpu_s": round(train_cpu_s, 1),
                       "loadavg": [round(x, 2) for x in os.getloadavg()], "host": os.uname().nodename}}
    tmp = job.result_path.with_suffix(".tmp")
    tmp.write_text(json.dumps(result) + "\n")
    tmp.replace(job.result_path)   # atomic: a crash never leaves a half-written result to resume from
    return result


# -- executors and the report --------------------------------------------------------------------
# One thread for every numerical library in every worker, whichever executor starts it: the same
# arithmetic in the same order, so the same numbers (and no oversubscribed cores).
SINGLE_THREAD_ENV = {k: "1" for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}

def _pool_map(jobs: list[JobSpec], workers: int, on_done: Callable[[dict], None]) -> list[dict]:
    if workers <= 1:
        return [_done(run_job(j), on_done) for j in jobs]
    import multiprocessing as mp
    import signal

    # spawn: a fresh interpreter per worker, as a Ray worker is (no forked torch or OSQP state);
    # it inherits this environment, so its libraries start single-threaded.
    os.environ.update(SINGLE_THREAD_ENV)
    # A service manager stops the runner with SIGTERM, to this process only: turned into an
    # exception, it leaves the with-block, whose Pool.terminate() stops the workers too (they
    # would otherwise train on, orphaned).  Finished plants are on disk; a rerun resumes.
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        with mp.get_context("spawn").Pool(workers) as pool:
            done = {r["plant"]: _done(r, on_done) for r in pool.imap_unordered(run_job, jobs)}
    finally:
        signal.signal(signal.SIGTERM, previous)
    return [done[j.plant.name] for j in jobs]


def _raise_terminated(signum, frame) -> None:
    raise SystemExit(128 + signum)


def _ray_map(jobs: list[JobSpec], address: str, workers: int, on_done: Callable[[dict], None]) -> list[dict]:
    try:
        import ray
    except ModuleNotFoundError:
        raise UserError("--ray needs the 'ray' package: pip install 'neuroctl[cluster]'") from None
    started = not ray.is_initialized()
    if started:
        _ray_init(ray, address, workers)
    try:
        remote = ray.remote(num_cpus=1)(run_job)
        refs = {remote.remote(j): j for j in jobs}
        done: dict[str, dict] = {}
        pending = list(refs)
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            res = ray.get(ready[0])
            done[res["plant"]] = _done(res, on_done)
        return [done[j.plant.name] for j in jobs]
    finally:
        if started:
            ray.shutdown()


def _ray_init(ray, address: str, workers: int, tries: int = 3) -> None:
    """Start (``local``) or join a Ray instance.  Ray gives a new node 30 s to register, which a
    heavily loaded machine can miss; a local start is retried."""
    for attempt in range(tries):
        try:
            if address == "local":
                os.environ.update(SINGLE_THREAD_ENV)   # the local raylet and its workers inherit it
                ray.init(num_cpus=max(1, workers), include_dashboard=False, log_to_driver=False,
                         object_store_memory=80 * 1024**2, configure_logging=False)
            else:
                ray.init(address=address, log_to_driver=False, configure_logging=False,
                         runtime_env={"env_vars": SINGLE_THREAD_ENV})
            return
        except Exception as exc:  # noqa: BLE001 - ray raises a bare Exception for a startup timeout
            ray.shutdown()
            if address != "local" or attempt == tries - 1:
                raise UserError(f"--ray {address}: could not {'start' if address == 'local' else 'join'} Ray: "
                                f"{str(exc).splitlines()[0]}") from None


def _done(res: dict, on_done: Callable[[dict], None]) -> dict:
    on_done(res)
    return res


@dataclass
class SuiteRun:
    suite: Suite
    algo: str
    out: Path
    results: list[dict] = field(default_factory=list)


def plan(suite: Suite, algo: str, out: str | Path, seed: int, budget: Budget,
         only: list[str] | None = None) -> list[JobSpec]:
    if algo not in ALGOS:
        raise UserError(f"--algo: got {algo!r}, expected one of {', '.join(ALGOS)}")
    names = {p.name for p in suite.plants}
    unknown = sorted(set(only or []) - names)
    if unknown:
        raise UserError(f"--plants: {', '.join(unknown)} not in suite {suite.name} ({', '.join(sorted(names))})")
    out_dir = Path(out) / algo
    return [JobSpec(algo, p, seed, budget, str(out_dir)) for p in suite.plants if not only or p.name in only]


def run_suite(jobs: list[JobSpec], *, workers: int = 1, ray_address: str | None = None,
              on_done: Callable[[dict], None] = lambda r: None) -> list[dict]:
    if ray_address:
        return _ray_map(jobs, ray_address, workers, on_done)
    return _pool_map(jobs, workers, on_done)


TABLE_HEAD = ("| plant | family | set points | MPC bound active | worst OE / span | worst MSE / MPC's | "
              "violations | passed |\n|---|---|---|---|---|---|---|---|")


def table_rows(results: list[dict]) -> list[str]:
    rows = []
    for r in results:
        s = r["summary"]
        sps = "; ".join(",".join(f"{v:g}" for v in run["setpoint"]) for run in r["runs"])
        name = r["plant"] + (" (held out)" if r.get("held_out") else "")
        rows.append(f"| {name} | {r['family']} | {sps} | {'yes' if s['mpc_bound_active'] else 'no'} | "
                    f"{s['worst_oe_over_span']:.2e} | {s['worst_mse_ratio']:.4f} | {s['bound_violations']} | "
                    f"{'yes' if s['passed'] else 'no'} |")
    return rows


def markdown(results: list[dict], title: str) -> str:
    """The results table (deterministic for the same seeds) and, after it, the cost table (not)."""
    passed = sum(r["summary"]["passed"] for r in results)
    lines = [f"# {title}", "", f"{passed} of {len(results)} plants passed.", "", TABLE_HEAD, *table_rows(results),
             "", "## Cost (wall and CPU seconds of training; depends on the machine and its load)", "",
             "| plant | train wall s | train CPU s | load average | training |", "|---|---|---|---|---|"]
    for r in results:
        c = r["cost"]
        lines.append(f"| {r['plant']} | {c['train_wall_s']} | {c['train_cpu_s']} | {c['loadavg'][0]} | "
                     f"{json.dumps(r['training'])} |")
    return "\n".join(lines) + "\n"


def plot_result(res: dict, path: Path) -> None:
    """Outputs and inputs of the model (solid) and the MPC teacher (dotted) at every set point."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = res["runs"]
    n_y, n_u = len(runs[0]["setpoint"]), len(runs[0]["model_u"][0])
    fig, axes = plt.subplots(n_y + n_u, 1, figsize=(8, 2.2 * (n_y + n_u)), sharex=True)
    axes = np.atleast_1d(axes)
    shown = min(len(runs[0]["model_y"]), 300)
    for k, run in enumerate(runs):
        color = f"C{k}"
        y, u = np.array(run["model_y"])[:shown], np.array(run["model_u"])[:shown]
        ym, um = np.array(run["mpc_y"])[:shown], np.array(run["mpc_u"])[:shown]
        t = np.arange(shown)
        for i in range(n_y):
            axes[i].plot(t, y[:, i], color=color, lw=1.2, label=f"SP {run['setpoint'][i]:g}" if i == 0 else None)
            axes[i].plot(t, ym[:, i], ":", color=color, lw=1.2)
            axes[i].axhline(run["setpoint"][i], color=color, lw=0.6, ls="--")
        for j in range(n_u):
            axes[n_y + j].step(t, u[:, j], where="post", color=color, lw=1.0)
            axes[n_y + j].step(t, um[:, j], ":", where="post", color=color, lw=1.0)
    for i in range(n_y):
        axes[i].set_ylabel(f"y{i + 1}")
        axes[i].grid(alpha=0.3)
    for j in range(n_u):
        axes[n_y + j].set_ylabel(f"u{j + 1}")
        axes[n_y + j].grid(alpha=0.3)
    axes[0].legend(fontsize=7, title=f"{res['algo']} solid, MPC dotted", title_fontsize=7)
    axes[-1].set_xlabel(f"sample (first {shown} of {res['eval_steps']})")
    s = res["summary"]
    fig.suptitle(f"{res['plant']} ({res['family']}), {res['algo']}: worst OE/span {s['worst_oe_over_span']:.1e}, "
                 f"MSE/MPC {s['worst_mse_ratio']:.3f}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def write_report(results: list[dict], out: str | Path, algo: str, suite: Suite) -> dict[str, Path]:
    out_dir = Path(out) / algo
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "plots").mkdir(exist_ok=True)
    for r in results:
        plot_result(r, out_dir / "plots" / f"{r['plant']}.png")
    slim = [{k: v for k, v in r.items() if k != "runs"}
            | {"runs": [{k: v for k, v in run.items() if not k.endswith(("_y", "_u"))} for run in r["runs"]]}
            for r in results]
    paths = {"json": out_dir / "results.json", "md": out_dir / "results.md"}
    paths["json"].write_text(json.dumps({"suite": suite.name, "algo": algo, "results": slim}, indent=1) + "\n")
    paths["md"].write_text(markdown(results, f"{suite.name}: {algo}"))
    return paths


__all__ = ["Budget", "ConfigError", "JobSpec", "Suite", "load_suite", "plan", "run_job", "run_suite", "write_report"]
