"""neuroctl sil: a model in the real runtime against the simulated plant, over a real transport."""

from __future__ import annotations

import argparse

HELP = "software-in-the-loop: the runtime and the simulated plant over Zenoh or CAN, scored like 'eval'"
DESCRIPTION = """\
Run the deployed runtime ('neuroctl run', the code an edge device runs) against the simulated
plant ('neuroctl sim's bridge) over a real transport, in lockstep, once per set point, and score
each run exactly like 'neuroctl eval': the same JSON (MSE, OE, input range, bound violations),
plus what the transport did (steps per second, messages re-published, lost and rejected).

Lockstep makes the run deterministic: the plant publishes y[k] and waits for u[k], so the
trajectory equals the in-process simulation bit for bit, and MSE/OE equal 'eval's.

  --transport zenoh  the runtime is a separate process ('neuroctl run --config <generated deploy
                     file>', listening on a free loopback port, multicast scouting off); the plant
                     bridge runs here and connects to it.
  --transport can    a python-can 'virtual' bus (in-process): the runtime's loop and the bridge
                     are two threads here, exchanging the CAN FD frames of runtime/neuroctl.dbc.

Each run starts the plant at rest at --y0 and the runtime on the plant's resting input, with
the set point in force from the first sample (as 'eval' does).  Everything started is stopped
at the end, on an error and on Ctrl-C.

examples:
  neuroctl sil --plant siso --model exported_models/siso_ddpg.onnx --transport zenoh --setpoint 5
  neuroctl sil --plant siso --model exported_models/siso_ddpg.onnx --transport can --setpoint 2 5 8 \\
      --steps 300 --json
  neuroctl sil --plant distillation --model exported_models/distillation_ddpg.onnx --transport can \\
      --setpoint 2.5,2 --steps 1000 --plot sil.png
  neuroctl sil --plant siso --model exported_models/siso_ddpg.onnx --transport zenoh --setpoint 5 --gain-scale 1.2

--json prints eval's object {"plant", "model", "steps", "runs": [...]} plus "transport":
{"type", "steps_per_s", "republished", "lost", "rejected", "runs": [per-run detail]}.
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--plant", required=True, help="shipped plant name (see 'neuroctl plants') or a plant YAML path")
    p.add_argument("--model", required=True, metavar="PATH.onnx", help="exported model, its manifest beside it")
    p.add_argument("--transport", required=True, choices=("zenoh", "can"), help="how the runtime and plant talk")
    p.add_argument("--setpoint", required=True, nargs="+", metavar="SP",
                   help="one or more constant set points, one run each; MIMO: comma tuple, e.g. 2.5,2")
    p.add_argument("--steps", type=int, default=1000, help="samples per run (default 1000)")
    p.add_argument("--y0", default=None, metavar="Y", help="start at rest at this output (comma tuple for MIMO)")
    p.add_argument("--gain-scale", default=None, metavar="G", help="plant gain factor (one, or one per input)")
    p.add_argument("--output-noise", type=float, default=None, metavar="VAR", help="output noise variance")
    p.add_argument("--input-noise", type=float, default=None, metavar="VAR", help="input noise variance")
    p.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")
    p.add_argument("--plot", metavar="FILE.png", default=None, help="draw every run's output and input")
    p.add_argument("--json", action="store_true", help="print the report as JSON")


def main(args: argparse.Namespace) -> int:
    import json
    import signal
    import tempfile
    from pathlib import Path

    from neuroctl.cmd_eval import check_in_range, parse_tuple
    from neuroctl.cmd_sim import plant_from_args
    from runtime.yamlconf import UserError
    from sim_bridge.closed_loop import format_table, plot_trajectories, report, run_metrics
    from sim_bridge.plant import Plant

    if args.steps < 1:
        raise UserError(f"--steps must be at least 1, got {args.steps}")
    spec, _, y0, gain = plant_from_args(args)
    setpoints = [parse_tuple(sp, spec.n_y, "set point") for sp in args.setpoint]
    for sp in setpoints:
        check_in_range(sp, spec, "set point")
    model = Path(args.model)
    if model.suffix != ".onnx" or not model.is_file():
        raise UserError(f"--model {args.model!r}: expected an existing .onnx file with its manifest beside it")

    # SIGTERM (e.g. from a test harness) unwinds like Ctrl-C, so the finally blocks stop everything.
    signal.signal(signal.SIGTERM, _raise_interrupt)
    runs, trajs, details = [], [], []
    with tempfile.TemporaryDirectory(prefix="neuroctl-sil-") as tmp:
        def new_plant() -> Plant:
            # A fresh plant per run with the same seed, like eval: each run sees the same noise.
            return Plant(spec, seed=args.seed, gain_scale=gain, output_variance=args.output_noise,
                         input_variance=args.input_noise)

        for i, sp in enumerate(setpoints):
            deploy = _deploy_data(model, args.plant, spec, sp, _resting_input(spec, gain, y0))
            run_one = _run_zenoh if args.transport == "zenoh" else _run_can
            run, controller_side = run_one(Path(tmp), i, deploy, new_plant, spec, args.steps, y0, sp)
            trajs.append(run.trajectory)
            runs.append(run_metrics(run.trajectory, spec.u_min, spec.u_max, spec.du_max))
            details.append({"setpoint": sp, "plant_side": run.summary(), "controller_side": controller_side})
    rep = report(spec.name, args.model, args.steps, runs, transport=_transport_figures(args.transport, details))
    if args.plot:
        labels = ["SP " + ",".join(f"{v:g}" for v in sp) for sp in setpoints]
        plot_trajectories(trajs, labels, args.plot, title=f"SIL {spec.name} / {args.model} / {args.transport}",
                          ts=spec.ts, output_names=list(spec.outputs), input_names=list(spec.inputs))
    if args.json:
        print(json.dumps(rep))
    else:
        print(format_table(rep))
        t = rep["transport"]
        print(f"transport {t['type']} (lockstep): {', '.join(f'{v:.0f}' for v in t['steps_per_s'])} steps/s; "
              f"y re-published {t['republished']}, messages lost {t['lost']}, rejected {t['rejected']}")
        if args.plot:
            print(f"plot: {args.plot}")
    return 0


PORT_ATTEMPTS = 3


def _raise_interrupt(*_) -> None:
    raise KeyboardInterrupt


def _resting_input(spec, gain, y0) -> list[float]:
    """The plant's input at rest at y0 (Plant.u_rest after reset), from a probe plant of the same
    gain, so the bridge's own plant (and its noise sequence) is reset exactly once, as in eval."""
    from sim_bridge.plant import Plant

    probe = Plant(spec, gain_scale=gain, output_variance=0.0, input_variance=0.0)
    probe.reset(y0)
    return probe.u_rest[0].tolist()


def _deploy_data(model, plant_arg: str, spec, setpoint: list[float], initial_u: list[float]) -> dict:
    """A deploy file for the runtime: lockstep, set point in force from the start, resting input."""
    from sim_bridge.plant_spec import resolve_plant_path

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

    from runtime.transport.zenoh_transport import ZenohTransport
    from runtime.yamlconf import UserError
    from sim_bridge.bridge import BridgeError, PlantBridge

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

    from runtime.loop import build_loop
    from runtime.transport.can_transport import CanTransport
    from runtime.yamlconf import UserError
    from sim_bridge.bridge import BridgeError, PlantBridge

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
    from runtime.deploy import parse_deploy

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
