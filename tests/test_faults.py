"""Fault and attack injection (sim_bridge/faults.py) through neuroctl sil, on both transports.

Lockstep makes every run with faults comparable to the clean one bit for bit: faults on the wire
may cost re-publications, never a different trajectory.
"""

import os
from pathlib import Path

import numpy as np
import pytest
from neuroctl.runtime.plant_spec import load_plant_spec
from neuroctl.runtime.yamlconf import UserError
from neuroctl.sim_bridge.faults import parse_faults
from neuroctl.sim_bridge.sil import LinkOptions, run_sil

MODEL = Path(__file__).parents[1] / "exported_models" / "siso_ddpg.onnx"
SPEC = load_plant_spec("siso")


def sil(transport: str, steps: int, faults: str | None = None, key: Path | None = None, seed: int = 1):
    link = LinkOptions(parse_faults(faults) if faults else None, key, seed)
    return run_sil(SPEC, "siso", MODEL, transport, [[5.0]], steps, None, None, seed=seed, link=link)


@pytest.fixture(scope="module")
def clean():
    return sil("can", 60)


def test_bad_specs_are_one_line_errors():
    for text in ("drop", "drop=1.5", "bogus=0.1", "delay=-1", "stall=20", "stall=0@5", "drop=0.1,drop=0.2"):
        with pytest.raises(UserError):
            parse_faults(text)
    spec = parse_faults("drop=0.2,delay=2,stall=20@100")
    assert (spec.drop, spec.delay, spec.stall) == (0.2, 2, (20, 100))


def test_can_every_wire_fault_is_counted_and_the_run_is_unchanged(clean):
    faults = "drop=0.2,dup=0.05,reorder=0.05,delay=1,nan=0.05,garbage=0.05,oversize=0.05"
    a, b = sil("can", 60, faults), sil("can", 60, faults)
    ref = clean.trajectories[0]
    for res in (a, b):
        traj = res.trajectories[0]
        assert traj.y.tobytes() == ref.y.tobytes() and traj.u.tobytes() == ref.u.tobytes()
        assert res.report["runs"][0]["bound_violations"] == 0
    f = a.report["faults"]
    for kind in ("drop", "dup", "reorder", "nan", "garbage", "oversize"):
        assert f["injected"][kind] > 0
        # What is still held back when the run ends never arrives: allow those few.
        assert f["injected"][kind] - 3 <= f["seen_by_receivers"][kind] <= f["injected"][kind], kind


def test_zenoh_spoofing_with_a_link_key_changes_nothing(clean, tmp_path):
    key = tmp_path / "link.key"
    key.write_bytes(os.urandom(32))
    key.chmod(0o600)
    res = sil("zenoh", 60, "spoof=0.2", key)
    assert res.trajectories[0].y.tobytes() == clean.trajectories[0].y.tobytes()
    sides = res.report["transport"]["runs"][0]
    bad_mac = sides["plant_side"]["rejected"].get("bad_mac", 0) + sides["controller_side"]["rejected"].get("bad_mac", 0)
    assert res.report["faults"]["injected"]["spoof"] > 0 and bad_mac > 0


def test_can_spoofing_without_a_key_locks_nobody_out(clean):
    res = sil("can", 60, "spoof=0.2")
    sides = res.report["transport"]["runs"][0]
    rejected = {**sides["plant_side"]["rejected"]}
    for k, v in sides["controller_side"]["rejected"].items():
        rejected[k] = rejected.get(k, 0) + v
    assert rejected.get("new_stream", 0) + rejected.get("seq_jump", 0) > 0
    assert sides["plant_side"]["restarts"] == 0 and sides["controller_side"]["restarts"] == 0
    assert np.array_equal(res.trajectories[0].y, clean.trajectories[0].y)


def test_can_a_stalled_plant_is_seen_within_three_samples():
    res = sil("can", 40, "stall=8@20")
    stall = res.report["transport"]["runs"][0]["faults"]["stall"]
    assert stall["samples"] == 8 and stall["resumed_at"] == 28
    assert 0 < stall["fallback_entered_after_samples"] <= 3
    assert stall["fallback_left_after_samples"] <= 1
    assert res.report["runs"][0]["bound_violations"] == 0


def test_bad_fault_link_key_and_limit_options_are_one_line_errors(tmp_path):
    import subprocess
    import sys

    short = tmp_path / "short.key"
    short.write_bytes(b"x" * 5)
    short.chmod(0o600)
    sil_args = ["sil", "--plant", "siso", "--model", str(MODEL), "--transport", "can", "--setpoint", "5"]
    for args, why in ((sil_args + ["--faults", "bogus=1"], "is not KIND=VALUE"),
                      (sil_args + ["--link-key", str(short)], "expected exactly 32 bytes"),
                      (["sim", "--plant", "siso", "--transport", "can", "--can-interface", "virtual",
                        "--u-limits", "5"], "expected LO:HI")):
        out = subprocess.run([sys.executable, "-m", "neuroctl", *args], capture_output=True, text=True, timeout=120)
        assert out.returncode == 2 and "Traceback" not in out.stderr, out.stderr
        assert len(out.stderr.strip().splitlines()) == 1 and why in out.stderr, out.stderr
