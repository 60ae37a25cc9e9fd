"""Software in the loop: the real runtime against the simulated plant, over a real transport.

One lockstep run per set point.  Over Zenoh the runtime is a child process (`neuroctl run` with a
generated deploy file, listening on a free loopback port) and the plant bridge runs here; over CAN
both are threads on one in-process python-can ``virtual`` bus.  Everything started is stopped at the
end, on an error and on Ctrl-C.  ``neuroctl sil`` is the command-line face of ``run_sil``.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from pathlib import Path

PORT_ATTEMPTS = 3
FAULT_RETRY_S = 0.005  # with faults on the wire the bridge asks again soon: a drop costs 5 ms, not 200
STALL_PACE_S = 0.1     # wall seconds per hung sample (the runtime's receive wait is 50 ms)
STALL_STALE_SAMPLES = 2  # the stall runs' stale timeout, in samples


@dataclass
class LinkOptions:
    """What sits on the link: injected faults (``sim_bridge.faults``) and the link key file."""

    faults: object = None           # a FaultSpec, or None
    key_file: Path | None = None
    seed: int = 0
    can_fd: bool = True             # CAN: FD frames, or classic 8-byte frames (runtime/neuroctl_classic.dbc)

    @property
    def key(self) -> bytes | None:
        from neuroctl.runtime.transport.auth import load_link_key

        return None if self.key_file is None else load_link_key(self.key_file, "--link-key")

    @property
    def stall(self) -> bool:
        return self.faults is not None and self.faults.stall is not None


@dataclass
class SilResult:
    """What ``run_sil`` measured: eval's report (plus ``transport``) and each run's trajectory."""

    report: dict
    trajectories: list = field(default_factory=list)


def run_sil(spec, plant_arg: str, model: Path, transport: str, setpoints: list[list[float]], steps: int, y0,
            gain, *, seed: int = 0, output_noise: float | None = None,
            input_noise: float | None = None, link: LinkOptions | None = None, du_max: float | None = None,
            kill_runtime_at: int | None = None) -> SilResult:
    """One lockstep run per set point through the runtime and the bridge, scored like ``eval``.

    ``du_max`` tightens the runtime's rate limit (its deploy file's ``bounds.du_max``) for every
    input, and bound violations are then counted against it.  ``kill_runtime_at`` (Zenoh only):
    before y[STEP] the runtime process gets SIGKILL and a new one is started with the same deploy
    file; the plant keeps holding u[STEP-1] and reports it, and the new runtime must take over
    bumplessly from that readback.
    """
    import tempfile

    import numpy as np
    from neuroctl.sim_bridge.closed_loop import report, run_metrics
    from neuroctl.sim_bridge.plant import Plant

    link = link or LinkOptions(seed=seed)
    runs, trajs, details = [], [], []
    with tempfile.TemporaryDirectory(prefix="neuroctl-sil-") as tmp:
        def new_plant() -> Plant:
            # A fresh plant per run with the same seed, like eval: each run sees the same noise.
            return Plant(spec, seed=seed, gain_scale=gain, output_variance=output_noise,
                         input_variance=input_noise)

        for i, sp in enumerate(setpoints):
            deploy = _deploy_data(model, plant_arg, spec, sp, _resting_input(spec, gain, y0), link)
            if du_max is not None:
                deploy["bounds"] = {"du_max": [float(du_max)] * spec.n_u}
            if transport == "zenoh":
                run, controller_side, injector, watch = _run_zenoh(Path(tmp), i, deploy, new_plant, spec, steps, y0,
                                                                   sp, link, kill_runtime_at)
            else:
                run, controller_side, injector, watch = _run_can(Path(tmp), i, deploy, new_plant, spec, steps, y0,
                                                                 sp, link)
            trajs.append(run.trajectory)
            limit = spec.du_max if du_max is None else np.minimum(spec.du_max, du_max)
            runs.append(run_metrics(run.trajectory, spec.u_min, spec.u_max, limit))
            detail = {"setpoint": sp, "plant_side": run.summary(), "controller_side": controller_side}
            if injector is not None:
                detail["faults"] = _faults_detail(injector, run, controller_side, watch)
            details.append(detail)
    extra = {"transport": _transport_figures(transport, details)}
    if link.faults is not None:
        extra["faults"] = _faults_total(link, details)
    rep = report(spec.name, str(model), steps, runs, **extra)
    return SilResult(rep, trajs)


def _faults_detail(injector, run, controller_side: dict, watch) -> dict:
    from neuroctl.sim_bridge.faults import seen_by_receivers

    out = injector.summary()
    out["seen_by_receivers"] = seen_by_receivers([run.transport, controller_side])
    if run.stall is not None:
        out["stall"] = _stall_timing(run.stall, watch)
    return out


def _stall_timing(stall: dict, watch) -> dict:
    """When the controller flagged the hang (its status records) and when it answered again."""
    pace = STALL_PACE_S
    out = {"from": stall["from"], "samples": stall["samples"], "resumed_at": stall.get("resumed_at")}
    entered = next((t for t, stale in watch.events if stale and t >= stall["start_wall"]), None)
    out["fallback_entered_after_samples"] = None if entered is None else round((entered - stall["start_wall"]) / pace,
                                                                               2)
    left = next((t for t, stale in watch.events if not stale and entered is not None and t > entered), None)
    out["fallback_left_after_samples"] = None if left is None else round(max(0.0, left - stall["end_wall"]) / pace,
                                                                         2)
    if "answered_wall" in stall:
        out["model_answered_after_samples"] = round((stall["answered_wall"] - stall["end_wall"]) / pace, 2)
    return out


def _faults_total(link: LinkOptions, details: list[dict]) -> dict:
    injected: dict[str, int] = {}
    seen: dict[str, int] = {}
    for d in details:
        f = d.get("faults") or {}
        for k, v in f.get("injected", {}).items():
            injected[k] = injected.get(k, 0) + v
        for k, v in f.get("seen_by_receivers", {}).items():
            seen[k] = seen.get(k, 0) + v
    out = {"spec": link.faults.text, "seed": link.seed, "injected": dict(sorted(injected.items())),
           "seen_by_receivers": {k: seen[k] for k in sorted(seen) if k in injected},
           "link_key": link.key_file is not None}
    return out


def _resting_input(spec, gain, y0) -> list[float]:
    """The plant's input at rest at y0 (Plant.u_rest after reset), from a probe plant of the same
    gain, so the bridge's own plant (and its noise sequence) is reset exactly once, as in eval."""
    from neuroctl.sim_bridge.plant import Plant

    probe = Plant(spec, gain_scale=gain, output_variance=0.0, input_variance=0.0)
    probe.reset(y0)
    return probe.u_rest[0].tolist()


def _deploy_data(model, plant_arg: str, spec, setpoint: list[float], initial_u: list[float],
                 link: LinkOptions) -> dict:
    """A deploy file for the runtime: lockstep, set point in force from the start, resting input.

    With a stall the runtime's clock must mean something: one sample is STALL_PACE_S wall seconds,
    the stale timeout two samples, and a status record goes out four times a sample.
    """
    from neuroctl.runtime.plant_spec import resolve_plant_path

    data = {
        "model": str(model.resolve()),
        "plant": str(resolve_plant_path(plant_arg).resolve()),
        "setpoint": {"initial": list(setpoint)},
        "timing": {"mode": "lockstep", "ts": spec.ts},
        "initial_u": list(initial_u),
        "status": {"period_s": 0},
        # SIL is how a model is tested before it is certified (neuroctl certify runs its SIL sample
        # through here), so the runtime it starts does not ask for a certificate; it logs that it
        # runs without one.
        "certify": {"required": False},
    }
    if link.stall:
        data["timing"]["time_scale"] = STALL_PACE_S / spec.ts
        data["fallback"] = {"mode": "hold", "stale_timeout_s": STALL_STALE_SAMPLES * spec.ts}
        data["status"] = {"period_s": spec.ts / 4}
    return data


def _transport_extra(link: LinkOptions) -> dict:
    return {} if link.key_file is None else {"auth": {"key_file": str(Path(link.key_file).resolve())}}


def _bridge(plant, transport, spec, link: LinkOptions, should_stop, step_reply_s: float | None = None):
    """The plant bridge with the link's faults on its transport; (bridge, injector or None)."""
    import numpy as np
    from neuroctl.sim_bridge.bridge import RETRY_S, PlantBridge
    from neuroctl.sim_bridge.faults import FaultInjector

    injector = None
    if link.faults is not None:
        injector = FaultInjector(link.faults, link.seed, forged_y=np.asarray(spec.y_max, float),
                                 forged_u=np.asarray(spec.u_max, float))
    retry = FAULT_RETRY_S if link.faults is not None and link.faults.on_wire else RETRY_S
    extra = {} if step_reply_s is None else {"step_reply_s": step_reply_s}
    bridge = PlantBridge(plant, transport, should_stop=should_stop, retry_s=retry, faults=injector,
                         stall_pace_s=STALL_PACE_S, **extra)
    return bridge, injector


class _StatusWatch:
    """An operator transport on a thread, noting (wall time, stale) of every status record."""

    def __init__(self, transport) -> None:
        import threading

        self.transport, self.events = transport, []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True, name="neuroctl-sil-status")

    def __enter__(self):
        self.transport.open()
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(5)
        self.transport.close()

    def _run(self) -> None:
        import time

        while not self._stop.is_set():
            record = self.transport.recv_status(0.05)
            if record is not None:
                self.events.append((time.monotonic(), bool(record.get("stale"))))


class _NoWatch:
    events: list = []

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        pass


def _check_resting_input(run, deploy: dict) -> None:
    if run.trajectory.u_rest.tolist() != deploy["initial_u"]:
        raise RuntimeError(f"the bridge's resting input {run.trajectory.u_rest.tolist()} differs from the "
                           f"runtime's initial_u {deploy['initial_u']}")


class _PortTaken(Exception):
    """The free port we picked was taken before the runtime could listen on it: pick another."""


def _run_zenoh(tmp, i: int, deploy: dict, new_plant, spec, steps: int, y0, sp, link: LinkOptions,
               kill_at: int | None = None):
    """The runtime as a child process listening on a free loopback port; the bridge connects to it."""
    for _ in range(PORT_ATTEMPTS - 1):
        try:
            return _run_zenoh_once(tmp, i, deploy, new_plant(), spec, steps, y0, sp, link, kill_at)
        except _PortTaken:
            continue
    return _run_zenoh_once(tmp, i, deploy, new_plant(), spec, steps, y0, sp, link, kill_at)


def _start_runtime(config, out_path, err_path):
    import os
    import subprocess
    import sys

    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    with open(out_path, "w") as out, open(err_path, "w") as err:
        return subprocess.Popen([sys.executable, "-m", "neuroctl", "run", "--config", str(config)],
                                stdout=out, stderr=err, stdin=subprocess.DEVNULL, env=env,
                                preexec_fn=_die_with_parent() if sys.platform.startswith("linux") else None)


def _run_zenoh_once(tmp, i: int, deploy: dict, plant, spec, steps: int, y0, sp, link: LinkOptions,
                    kill_at: int | None = None):

    import yaml
    from neuroctl.runtime.transport.zenoh_transport import ZenohTransport
    from neuroctl.runtime.yamlconf import UserError
    from neuroctl.sim_bridge.bridge import BridgeError

    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    prefix = f"neuroctl/sil/{_run_id()}-{i}"
    deploy = {**deploy, "transport": {"kind": "zenoh", "prefix": prefix, "listen": [endpoint],
                                      **_transport_extra(link)}}
    config = tmp / f"deploy_{i}.yaml"
    config.write_text(yaml.safe_dump(deploy, sort_keys=False))
    out_path, err_path = tmp / f"runtime_{i}.out", tmp / f"runtime_{i}.err"
    # The runtime checks the deploy file as it starts (that start-up is most of a short run's
    # wall time, so the file is not checked here twice first); if it exits early, the check here
    # names a mistake in what we generated, else its own last line says why.
    procs = [_start_runtime(config, out_path, err_path)]

    def kill_and_restart(k: int) -> None:
        """Before y[kill_at]: SIGKILL (no clean stop, no last words), then a fresh runtime process."""
        nonlocal out_path, err_path
        if k != kill_at:
            return
        procs[-1].kill()
        procs[-1].wait()
        out_path, err_path = tmp / f"runtime_{i}_restart.out", tmp / f"runtime_{i}_restart.err"
        procs.append(_start_runtime(config, out_path, err_path))

    key = link.key
    watch = _StatusWatch(ZenohTransport("operator", prefix, spec.n_u, spec.n_y, connect=[endpoint], key=key)) \
        if link.stall else _NoWatch()
    try:
        transport = ZenohTransport("plant", prefix, spec.n_u, spec.n_y, connect=[endpoint], key=key)
        transport.open()
        try:
            # After a kill the new process needs as long to start as the first one did.
            bridge, injector = _bridge(plant, transport, spec, link, lambda: procs[-1].poll() is not None,
                                       step_reply_s=None if kill_at is None else 60.0)
            with watch:
                run = bridge.run_lockstep(steps, y0, y_sp=sp, before_step=kill_and_restart if kill_at else None)
        except BridgeError as exc:
            proc = procs[-1]
            if proc.poll() is not None:
                why = _last_line(err_path)
                if "Address already in use" in why:
                    raise _PortTaken from None
                _validate(deploy, config)
                raise UserError(f"the runtime exited (status {proc.returncode}) before the run ended: {why}") from None
            raise UserError(str(exc)) from None
        finally:
            transport.close()
    finally:
        for proc in procs:
            _stop_process(proc)
    _check_resting_input(run, deploy)
    side = _controller_side(_last_json(out_path))
    if kill_at is not None:
        side["killed_at_step"] = kill_at
        side["restart_log"] = [ln for ln in open(err_path).read().splitlines() if "u[k-1]" in ln][:2]
    return run, side, injector, watch


def _run_can(tmp, i: int, deploy: dict, new_plant, spec, steps: int, y0, sp, link: LinkOptions):
    """The runtime's loop in a thread and the bridge here, on one in-process python-can virtual bus."""
    plant = new_plant()
    import threading

    from neuroctl.runtime.loop import build_loop
    from neuroctl.runtime.transport.can_transport import CanTransport
    from neuroctl.runtime.yamlconf import UserError
    from neuroctl.sim_bridge.bridge import BridgeError

    channel = f"neuroctl-sil-{_run_id()}-{i}"  # python-can's virtual channels are process-wide
    deploy = {**deploy, "transport": {"kind": "can", "interface": "virtual", "channel": channel,
                                      "fd": link.can_fd, **_transport_extra(link)}}
    cfg = _validate(deploy, tmp / f"deploy_{i}.yaml")
    loop = build_loop(cfg)
    stop = threading.Event()
    result: dict = {}

    def runtime() -> None:
        try:
            result["status"] = loop.run(stop=stop)
        except BaseException as exc:  # reported by the main thread, which owns the exit status
            result["error"] = exc

    thread = threading.Thread(target=runtime, name="neuroctl-runtime", daemon=True)
    thread.start()
    key = link.key
    watch = _StatusWatch(CanTransport("operator", spec.n_u, spec.n_y, interface="virtual", channel=channel,
                                      key=key, fd=link.can_fd)) if link.stall else _NoWatch()
    try:
        transport = CanTransport("plant", spec.n_u, spec.n_y, interface="virtual", channel=channel, key=key,
                                 fd=link.can_fd)
        transport.open()
        try:
            bridge, injector = _bridge(plant, transport, spec, link, lambda: not thread.is_alive())
            with watch:
                run = bridge.run_lockstep(steps, y0, y_sp=sp)
        except BridgeError as exc:
            if "error" in result:
                raise UserError(f"the runtime stopped before the run ended: {result['error']!r}") from None
            raise UserError(str(exc)) from None
        finally:
            transport.close()
    finally:
        stop.set()
        thread.join(timeout=10)
    _check_resting_input(run, deploy)
    if "error" in result:
        raise result["error"]
    status = dict(result.get("status") or {})
    stats = getattr(loop.transport, "link", None)
    return run, _controller_side(status, stats.as_dict() if stats is not None else None), injector, watch


def _validate(deploy: dict, path):
    """Check the generated deploy file here first: a mistake is one line, not a child's traceback."""
    from neuroctl.runtime.deploy import parse_deploy

    return parse_deploy(deploy, path)


def _controller_side(status: dict | None, link: dict | None = None) -> dict:
    if not status:
        return {"status": None}
    rejected = status.get("rejected") or {}
    out = {"steps": status.get("steps"), "received": status.get("received"), "sent": status.get("sent"),
           "rejected": rejected.get("transport", {}), "loop_rejected": rejected.get("loop", {}),
           "rejected_total": sum((rejected.get("transport") or {}).values()), "mode": status.get("mode"),
           "fallback_steps": status.get("fallback_steps"), "max_step_us": status.get("max_step_us")}
    link = link if link is not None else status.get("link")  # the loop's status carries it too
    if link:
        out.update(link)
    return out


def _transport_figures(kind: str, details: list[dict]) -> dict:
    plant = [d["plant_side"] for d in details]
    ctrl = [d["controller_side"] for d in details]
    return {
        "type": kind,
        "timing": "lockstep",
        "steps_per_s": [p["steps_per_s"] for p in plant],
        "republished": sum(p["republished_y"] for p in plant),
        "lost": sum(p.get("lost", 0) for p in plant) + sum(c.get("lost", 0) or 0 for c in ctrl),
        "rejected": sum(p["rejected_total"] for p in plant) + sum(c.get("rejected_total", 0) or 0 for c in ctrl),
        "runs": details,
    }


_RUNS = itertools.count()


def _run_id() -> str:
    """This process and a number of its own: runs on threads of one process never share a key or bus."""
    import os

    return f"{os.getpid()}-{next(_RUNS)}"


def _free_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _die_with_parent():
    """A preexec_fn (Linux): the child gets SIGTERM if this process dies, even by SIGKILL.

    Resolved here, before the fork: the forked child runs no import (this process may have other
    threads, certify's SIL runs among them).  The signal comes when the *thread* that started the
    child ends; each SIL run stops its runtime before its thread ends.
    """
    import ctypes
    import signal

    try:
        prctl = ctypes.CDLL("libc.so.6", use_errno=True).prctl
    except (OSError, AttributeError):
        return None
    return lambda: prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG = 1


def _stop_process(proc, timeout_s: float = 10.0) -> None:
    """SIGTERM (the runtime stops cleanly and prints its final status), then SIGKILL if it hangs."""
    import subprocess

    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _last_line(path) -> str:
    lines = [ln for ln in open(path).read().splitlines() if ln.strip()]
    return lines[-1] if lines else "(no output)"


def _last_json(path) -> dict | None:
    import json

    for line in reversed(open(path).read().splitlines()):
        if line.startswith("{"):
            try:
                return json.loads(line)
            except ValueError:
                return None
    return None
