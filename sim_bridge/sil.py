"""Software in the loop: the real runtime against the simulated plant, over a real transport.

One lockstep run per set point.  Over Zenoh the runtime is a child process (`neuroctl run` with a
generated deploy file, listening on a free loopback port) and the plant bridge runs here; over CAN
both are threads on one in-process python-can ``virtual`` bus.  Everything started is stopped at the
end, on an error and on Ctrl-C.  ``neuroctl sil`` is the command-line face of ``run_sil``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

PORT_ATTEMPTS = 3


@dataclass
class SilResult:
    """What ``run_sil`` measured: eval's report (plus ``transport``) and each run's trajectory."""

    report: dict
    trajectories: list = field(default_factory=list)


def run_sil(spec, plant_arg: str, model: Path, transport: str, setpoints: list[list[float]], steps: int, y0,
            gain, *, seed: int = 0, output_noise: float | None = None,
            input_noise: float | None = None) -> SilResult:
    """One lockstep run per set point through the runtime and the bridge, scored like ``eval``."""
    import tempfile

    from neuroctl.sim_bridge.closed_loop import report, run_metrics
    from neuroctl.sim_bridge.plant import Plant

    runs, trajs, details = [], [], []
    with tempfile.TemporaryDirectory(prefix="neuroctl-sil-") as tmp:
        def new_plant() -> Plant:
            # A fresh plant per run with the same seed, like eval: each run sees the same noise.
            return Plant(spec, seed=seed, gain_scale=gain, output_variance=output_noise,
                         input_variance=input_noise)

        for i, sp in enumerate(setpoints):
            deploy = _deploy_data(model, plant_arg, spec, sp, _resting_input(spec, gain, y0))
            run_one = _run_zenoh if transport == "zenoh" else _run_can
            run, controller_side = run_one(Path(tmp), i, deploy, new_plant, spec, steps, y0, sp)
            trajs.append(run.trajectory)
            runs.append(run_metrics(run.trajectory, spec.u_min, spec.u_max, spec.du_max))
            details.append({"setpoint": sp, "plant_side": run.summary(), "controller_side": controller_side})
    rep = report(spec.name, str(model), steps, runs, transport=_transport_figures(transport, details))
    return SilResult(rep, trajs)


def _resting_input(spec, gain, y0) -> list[float]:
    """The plant's input at rest at y0 (Plant.u_rest after reset), from a probe plant of the same
    gain, so the bridge's own plant (and its noise sequence) is reset exactly once, as in eval."""
    from neuroctl.sim_bridge.plant import Plant

    probe = Plant(spec, gain_scale=gain, output_variance=0.0, input_variance=0.0)
    probe.reset(y0)
    return probe.u_rest[0].tolist()


def _deploy_data(model, plant_arg: str, spec, setpoint: list[float], initial_u: list[float]) -> dict:
    """A deploy file for the runtime: lockstep, set point in force from the start, resting input."""
    from neuroctl.runtime.plant_spec import resolve_plant_path

    return {
        "model": str(model.resolve()),
        "plant": str(resolve_plant_path(plant_arg).resolve()),
        "setpoint": {"initial": list(setpoint)},
        "timing": {"mode": "lockstep", "ts": spec.ts},
        "initial_u": list(initial_u),
        "status": {"period_s": 0},
    }


def _check_resting_input(run, deploy: dict) -> None:
    if run.trajectory.u_rest.tolist() != deploy["initial_u"]:
        raise RuntimeError(f"the bridge's resting input {run.trajectory.u_rest.tolist()} differs from the "
                           f"runtime's initial_u {deploy['initial_u']}")


class _PortTaken(Exception):
    """The free port we picked was taken before the runtime could listen on it: pick another."""


def _run_zenoh(tmp, i: int, deploy: dict, new_plant, spec, steps: int, y0, sp):
    """The runtime as a child process listening on a free loopback port; the bridge connects to it."""
    for _ in range(PORT_ATTEMPTS - 1):
        try:
            return _run_zenoh_once(tmp, i, deploy, new_plant(), spec, steps, y0, sp)
        except _PortTaken:
            continue
    return _run_zenoh_once(tmp, i, deploy, new_plant(), spec, steps, y0, sp)


def _run_zenoh_once(tmp, i: int, deploy: dict, plant, spec, steps: int, y0, sp):
    import os
    import subprocess
    import sys

    import yaml
    from neuroctl.runtime.transport.zenoh_transport import ZenohTransport
    from neuroctl.runtime.yamlconf import UserError
    from neuroctl.sim_bridge.bridge import BridgeError, PlantBridge

    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    prefix = f"neuroctl/sil/{os.getpid()}-{i}"
    deploy = {**deploy, "transport": {"kind": "zenoh", "prefix": prefix, "listen": [endpoint]}}
    config = tmp / f"deploy_{i}.yaml"
    config.write_text(yaml.safe_dump(deploy, sort_keys=False))
    _validate(deploy, config)
    out_path, err_path = tmp / f"runtime_{i}.out", tmp / f"runtime_{i}.err"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    with open(out_path, "w") as out, open(err_path, "w") as err:
        proc = subprocess.Popen([sys.executable, "-m", "neuroctl", "run", "--config", str(config)],
                                stdout=out, stderr=err, stdin=subprocess.DEVNULL, env=env,
                                preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None)
    try:
        transport = ZenohTransport("plant", prefix, spec.n_u, spec.n_y, connect=[endpoint])
        transport.open()
        try:
            bridge = PlantBridge(plant, transport, should_stop=lambda: proc.poll() is not None)
            run = bridge.run_lockstep(steps, y0, y_sp=sp)
        except BridgeError as exc:
            if proc.poll() is not None:
                why = _last_line(err_path)
                if "Address already in use" in why:
                    raise _PortTaken from None
                raise UserError(f"the runtime exited (status {proc.returncode}) before the run ended: {why}") from None
            raise UserError(str(exc)) from None
        finally:
            transport.close()
    finally:
        _stop_process(proc)
    _check_resting_input(run, deploy)
    return run, _controller_side(_last_json(out_path))


def _run_can(tmp, i: int, deploy: dict, new_plant, spec, steps: int, y0, sp):
    """The runtime's loop in a thread and the bridge here, on one in-process python-can virtual bus."""
    plant = new_plant()
    import os
    import threading

    from neuroctl.runtime.loop import build_loop
    from neuroctl.runtime.transport.can_transport import CanTransport
    from neuroctl.runtime.yamlconf import UserError
    from neuroctl.sim_bridge.bridge import BridgeError, PlantBridge

    channel = f"neuroctl-sil-{os.getpid()}-{i}"
    deploy = {**deploy, "transport": {"kind": "can", "interface": "virtual", "channel": channel}}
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
    try:
        transport = CanTransport("plant", spec.n_u, spec.n_y, interface="virtual", channel=channel)
        transport.open()
        try:
            bridge = PlantBridge(plant, transport, should_stop=lambda: not thread.is_alive())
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
    link = getattr(loop.transport, "link", None)
    return run, _controller_side(status, link.as_dict() if link is not None else None)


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


def _free_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _die_with_parent() -> None:
    """In the child, before exec: get SIGTERM if this process dies, even by SIGKILL (Linux)."""
    import ctypes
    import signal

    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):
        pass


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
