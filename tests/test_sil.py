"""neuroctl sil end to end: the real runtime, the plant bridge and a real transport, scored like eval."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from transport_helpers import small_model, until

SHIPPED_SISO = Path(__file__).parents[1] / "exported_models" / "siso_ddpg.onnx"


def siso_model() -> Path:
    # The shipped DDPG model once it exists (a real policy), else a small one exported here.
    return SHIPPED_SISO if SHIPPED_SISO.is_file() else small_model("siso")


def neuroctl_json(*args: str, env=None) -> dict:
    out = subprocess.run([sys.executable, "-m", "neuroctl", *args, "--json"], capture_output=True, text=True,
                         timeout=180, env=env)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def assert_same_scores(sil: dict, ev: dict) -> None:
    assert len(sil["runs"]) == len(ev["runs"])
    for a, b in zip(sil["runs"], ev["runs"]):
        assert a["setpoint"] == b["setpoint"] and a["bound_violations"] == b["bound_violations"]
        for key in ("mse", "oe", "u_min", "u_max"):
            assert a[key] == pytest.approx(b[key], abs=1e-9, rel=0), key


def processes_mentioning(text: str) -> list[int]:
    pids = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                cmdline = Path(f"/proc/{entry}/cmdline").read_bytes().replace(b"\0", b" ").decode()
            except OSError:
                continue
            if text in cmdline:
                pids.append(int(entry))
    return pids


@pytest.mark.parametrize("transport", ["zenoh", "can"])
def test_sil_gives_eval_scores_over_a_real_transport(transport, tmp_path):
    model = str(siso_model())
    common = ["--plant", "siso", "--model", model, "--setpoint", "5", "--steps", "300"]
    env = {**os.environ, "TMPDIR": str(tmp_path)}
    sil = neuroctl_json("sil", *common, "--transport", transport, env=env)
    ev = neuroctl_json("eval", *common)
    assert_same_scores(sil, ev)
    assert {k: sil[k] for k in ("plant", "model", "steps")} == {k: ev[k] for k in ("plant", "model", "steps")}
    t = sil["transport"]
    assert t["type"] == transport and t["timing"] == "lockstep"
    assert t["steps_per_s"][0] > 0 and t["lost"] == 0 and t["rejected"] == 0
    run = t["runs"][0]
    assert run["plant_side"]["steps"] == 300 and run["controller_side"]["steps"] == 300
    assert processes_mentioning(str(tmp_path)) == []     # the runtime it started is gone
    assert list(tmp_path.glob("neuroctl-sil-*")) == []     # and so is its generated deploy file


def test_sil_mimo_over_can_gives_eval_scores():
    model = str(small_model("distillation"))
    common = ["--plant", "distillation", "--model", model, "--setpoint", "2.5,2", "1,1.5", "--steps", "150"]
    assert_same_scores(neuroctl_json("sil", *common, "--transport", "can"), neuroctl_json("eval", *common))


def start_long_sil(tmp_path: Path) -> subprocess.Popen:
    proc = subprocess.Popen(
        [sys.executable, "-m", "neuroctl", "sil", "--plant", "siso", "--model", str(siso_model()),
         "--transport", "zenoh", "--setpoint", "5", "--steps", "100000000"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env={**os.environ, "TMPDIR": str(tmp_path)},
        # As from a terminal: SIGINT not ignored, whatever this test process inherited or was
        # left with (a child keeps an ignored SIGINT ignored, and Python then installs no
        # KeyboardInterrupt handler).
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    until(lambda: processes_mentioning(str(tmp_path)), 60, "the runtime process to start")
    time.sleep(1.0)  # let the loop run for a while
    return proc


def test_ctrl_c_stops_the_runtime_it_started(tmp_path):
    proc = start_long_sil(tmp_path)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130 and "interrupted" in err and "Traceback" not in err
    assert processes_mentioning(str(tmp_path)) == []
    assert list(tmp_path.glob("neuroctl-sil-*")) == []


def test_a_killed_sil_leaves_no_runtime_behind(tmp_path):
    proc = start_long_sil(tmp_path)
    proc.kill()  # no cleanup code runs in sil: the runtime must go by itself (parent-death signal)
    proc.communicate(timeout=30)
    try:
        until(lambda: processes_mentioning(str(tmp_path)) == [], 20, "the orphaned runtime to exit")
    except AssertionError as exc:  # a runtime that hangs in its stop writes its threads' stacks here
        errs = {p.name: p.read_text()[-3000:] for p in tmp_path.rglob("runtime_*.err")}
        raise AssertionError(f"{exc}; the runtime's stderr: {errs}") from None


def test_a_model_for_another_plant_is_one_line_error():
    other = Path(__file__).parents[1] / "exported_models" / "paper_machine_lstmsnn.onnx"
    model = other if other.is_file() else small_model("distillation")
    out = subprocess.run([sys.executable, "-m", "neuroctl", "sil", "--plant", "siso", "--model", str(model),
                          "--transport", "can", "--setpoint", "5", "--steps", "10"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1, out.stderr
