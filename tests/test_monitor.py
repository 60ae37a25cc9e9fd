"""The pieces of 'neuroctl monitor' and the set-point rule it shares with 'neuroctl setpoint'."""

from __future__ import annotations

import asyncio
from pathlib import Path

import numpy as np
import pytest
import yaml
from neuroctl.runtime.deploy import SetpointLimits, load_deploy
from neuroctl.runtime.loop import build_loop
from neuroctl.runtime.plant_spec import load_plant_spec, parse_plant_spec
from neuroctl.runtime.yamlconf import ConfigError, load_yaml
from transport_helpers import free_endpoint

from neuroctl.cli import main
from neuroctl.monitor.loopinfo import LoopInfo
from neuroctl.monitor.state import MonitorState
from neuroctl.monitor.trends import TrendBuffer
from neuroctl.operator import check_setpoint, operator_transport, ramp_time

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "exported_models" / "siso_ddpg.onnx"   # a real model, no torch needed to make it
LIMITS = SetpointLimits(np.array([0.0, -1.0]), np.array([10.0, 1.0]), np.array([0.5, np.inf]))


def neuroctl(capsys, *args: str) -> tuple[int, str, str]:
    """The CLI in this process (a subprocess costs seconds of imports): exit code, stdout, stderr."""
    try:
        rc = main(list(args))
    except SystemExit as exc:  # --help
        rc = exc.code
    out = capsys.readouterr()
    return rc, out.out, out.err


# --- the set-point rule, one implementation -----------------------------------------------------

def test_check_setpoint_names_the_rule_the_signal_and_the_range():
    assert check_setpoint([5.0, 0.0], LIMITS, ["level", "temp"]) is None
    assert check_setpoint([11.0, 0.0], LIMITS, ["level", "temp"]) == "setpoint_range: level = 11 outside [0, 10]"
    assert check_setpoint([5.0, 2.0, 1.0], LIMITS).startswith("setpoint_length: 3 value(s) given, the loop has 2")
    assert check_setpoint([5.0, float("nan")], LIMITS).startswith("setpoint_nonfinite")


def write_deploy(folder: Path, **sections) -> Path:
    data = {"model": str(SHIPPED), "plant": "siso",
            "transport": {"kind": "zenoh", "listen": [free_endpoint()]},   # built, never opened here
            "setpoint": {"min": [0.0], "max": [10.0]}, "timing": {"mode": "periodic", "ts": 1.0},
            "initial_u": [0.0], **sections}
    path = folder / "deploy.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_the_loop_and_the_operator_refuse_the_same_set_points(tmp_path: Path):
    cfg = load_deploy(write_deploy(tmp_path))
    loop = build_loop(cfg)
    for values in ([5.0], [10.0], [10.5], [-0.1], [1.0, 2.0], [float("inf")]):
        here = check_setpoint(values, cfg.setpoint)
        there = loop.setpoint.offer(np.array(values))
        assert (here is None) == (there is None) and (here is None or here.startswith(there)), values


def test_ramp_time_is_the_slowest_output_at_its_max_rate():
    assert ramp_time([6.0, 0.5], [2.0, 0.0], LIMITS) == pytest.approx(8.0)   # 4 units at 0.5/s; the other steps
    assert ramp_time([6.0, 0.5], None, LIMITS) == 0.0                        # the first set point is in force at once


# --- the deploy file from the operator's side ----------------------------------------------------

def test_operator_connects_where_the_controller_listens(tmp_path: Path):
    deploy = write_deploy(tmp_path, transport={"kind": "zenoh", "prefix": "plant/l1", "listen": ["tcp/0.0.0.0:7999"]})
    t = operator_transport(load_deploy(deploy))
    assert (t.role, t.prefix, t.listen, t.connect) == ("operator", "plant/l1", [], ["tcp/127.0.0.1:7999"])
    deploy = write_deploy(tmp_path, transport={"kind": "zenoh", "mode": "client", "connect": ["tcp/10.0.0.2:7447"]})
    t = operator_transport(load_deploy(deploy))
    assert (t.mode, t.listen, t.connect) == ("client", [], ["tcp/10.0.0.2:7447"])


def test_setpoint_with_config_refuses_out_of_range_before_sending(tmp_path: Path, capsys):
    deploy = write_deploy(tmp_path)
    rc, _, err = neuroctl(capsys, "setpoint", "--config", str(deploy), "--timeout", "0.5", "12")
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "setpoint_range: y = 12 outside [0, 10]" in lines[0], err
    rc, _, err = neuroctl(capsys, "setpoint", "--config", str(deploy), "--timeout", "0.5", "5")  # nobody listens
    assert rc == 1 and "no controller subscribed" in err


# --- what the monitor knows and keeps ----------------------------------------------------------

def test_status_record_carries_sample_time_and_limits_for_operator_clients(tmp_path: Path):
    cfg = load_deploy(write_deploy(tmp_path, setpoint={"min": [0.0], "max": [8.0], "max_rate": [0.5]}))
    record = build_loop(cfg).status()
    assert record["t"] is None and record["ts"] == 1.0
    assert record["limits"]["setpoint_max"] == [8.0] and record["limits"]["setpoint_max_rate"] == [0.5]
    info = LoopInfo.from_plant(None, "test")
    assert info.learn(record) and info.ts == 1.0
    assert check_setpoint([9.0], info.setpoint_limits()) == "setpoint_range: y1 = 9 outside [0, 8]"
    unramped = build_loop(load_deploy(write_deploy(tmp_path))).status()
    assert unramped["limits"]["setpoint_max_rate"] == [None]   # strict JSON: no Infinity


def test_trend_buffer_keeps_the_newest_and_starts_over_when_the_controller_restarts():
    buf = TrendBuffer(capacity=3)
    rec = lambda k, u: {"steps": k, "t": k - 1.0, "u": [u], "y": [u / 2], "setpoint": [1.0],  # noqa: E731
                        "setpoint_target": [1.0], "mode": "model"}
    for k in range(1, 6):
        buf.add(rec(k, float(k)), 1.0)
    assert buf.add(rec(5, 5.0), 1.0) is None           # the final record repeats the last periodic one
    cols = buf.columns()
    assert cols["steps"] == [3, 4, 5] and cols["t"] == [2.0, 3.0, 4.0] and cols["u"] == [[3.0, 4.0, 5.0]]
    buf.add(rec(1, 9.0), 1.0)
    assert buf.restarts == 1 and buf.columns()["u"] == [[9.0]]
    assert buf.add({"steps": 2, "mode": "model"}, 1.0) is None   # a CAN summary has no y/u to trend


def test_a_setpoint_is_answered_from_the_controllers_status():
    async def scenario():
        state = MonitorState(LoopInfo.from_plant(None, "test"), 100)
        base = {"steps": 1, "ts": 1.0, "u": [0.0], "y": [0.0], "setpoint": [2.0], "setpoint_target": [2.0],
                "rejected": {"loop": {"setpoint_range": 1}}}
        state.on_status(base)
        ok, bad = state.expect([6.0]), state.expect([60.0])
        state.on_status({**base, "steps": 2})
        assert not ok.future.done() and not bad.future.done()
        state.on_status({**base, "steps": 3, "setpoint_target": [6.0], "rejected": {"loop": {"setpoint_range": 2}}})
        can = state.expect([7.0])
        state.on_status({"format": "neuroctl.status-can/1", "steps": 4, "mode": "model"})  # no set points in it
        return ok.future.result(), bad.future.result(), can.future.result(), len(state.trends.points)

    assert asyncio.run(scenario()) == (("accepted", None), ("refused", "setpoint_range"), ("unconfirmed", None), 3)


def test_plant_units_are_optional_and_checked(tmp_path: Path):
    assert load_plant_spec("siso").input_units == ("%",)
    assert load_plant_spec("distillation").output_units == ("", "")
    data = load_yaml(ROOT / "runtime" / "plants" / "siso.yaml")
    data["units"] = {"inputs": ["%", "kg"]}
    with pytest.raises(ConfigError, match=r"units.inputs.*a list of 1 unit strings"):
        parse_plant_spec(data, "p.yaml")


# --- the command line ----------------------------------------------------------------------------

def test_monitor_help_teaches_and_bad_options_are_one_line(capsys):
    rc, out, _ = neuroctl(capsys, "monitor", "--help")
    assert rc == 0
    for word in ("--config", "--listen", "127.0.0.1:8050", "/api/status", "examples:", "--zenoh-listen"):
        assert word in out
    for args, needle in ((["--listen", "8050"], "expected HOST:PORT"), (["--window", "0"], "--window must be > 0"),
                         (["--connect", "localhost:7447"], "--connect 'localhost:7447': expected a Zenoh endpoint")):
        rc, _, err = neuroctl(capsys, "monitor", *args)
        assert rc == 2 and needle in err, (args, err)
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_monitor_says_when_its_port_is_taken(capsys):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        rc, _, err = neuroctl(capsys, "monitor", "--connect", free_endpoint(), "--listen", f"127.0.0.1:{port}")
    assert rc == 2 and f"--listen 127.0.0.1:{port}: cannot listen there" in err, err
