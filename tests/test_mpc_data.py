"""MPC data sets: rows, reproducibility, the closed-loop convention, profiles, and load_dataset's checks."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from neuroctl.runtime.plant_spec import load_plant_spec
from neuroctl.runtime.yamlconf import UserError
from neuroctl.sim_bridge.closed_loop import run_closed_loop
from neuroctl.sim_bridge.plant import Plant
from neuroctl.trainer.mpc import MPC
from neuroctl.trainer.mpc_data import Dataset, generate, load_dataset, save_dataset
from neuroctl.trainer.setpoints import hold_range, make_profile

PM = load_plant_spec("paper_machine")


@pytest.fixture(scope="module")
def small() -> Dataset:
    return generate(PM, "jump", 3000, seed=0)


def test_rows_and_columns(small):
    assert small.u.shape == (3000, 1) and small.y.shape == (3000, 1) and small.y_sp.shape == (3000, 1)
    assert small.u_init.shape == (1,)
    assert small.meta["plant"] == "paper_machine" and small.meta["samples"] == 3000
    assert small.meta["mpc"]["horizon"] == 20 and small.meta["mpc"]["u_max"] == [100.0]
    assert small.meta["solver"]["failed"] == 0


def test_same_seed_same_arrays_other_seed_other_arrays(small, tmp_path):
    again = generate(PM, "jump", 3000, seed=0)
    for k, v in small.arrays().items():
        np.testing.assert_array_equal(v, again.arrays()[k])
    other = generate(PM, "jump", 3000, seed=1)
    assert not np.array_equal(small.y_sp, other.y_sp)
    # Same command, same bytes (the file's sha256 can stand in a manifest).
    a, b = save_dataset(tmp_path / "a.npz", small), save_dataset(tmp_path / "b.npz", again)
    assert a.read_bytes() == b.read_bytes()


def test_recorded_like_run_closed_loop(small):
    """The generator's loop follows sim_bridge.closed_loop's convention exactly (same plant seed)."""
    noise_seed = int(np.random.SeedSequence(0).spawn(2)[1].generate_state(1)[0])
    plant = Plant(PM, seed=noise_seed, output_variance=small.meta["output_variance"], input_variance=0.0)
    traj = run_closed_loop(plant, MPC(PM).setup(), small.y_sp)
    np.testing.assert_array_equal(traj.y, small.y)
    np.testing.assert_array_equal(traj.u, small.u)
    np.testing.assert_array_equal(traj.u_rest, small.u_init)


def test_teacher_tracks_the_profile_in_the_data(small):
    # Noise is on (default variance 1e-4), yet the loop settles at every level before it changes.
    err = small.y[:, 0] - small.y_sp[:, 0]
    changes = np.flatnonzero(np.diff(small.y_sp[:, 0])) + 1
    for end in list(changes[1:]) + [3000]:
        assert np.mean(np.abs(err[end - 5:end])) < 0.05
    assert 0.005 < np.std(err[changes[0] - 10:changes[0]]) < 0.02   # noise of sigma 0.01 is there


def test_profiles_respect_their_bands():
    rng = np.random.default_rng(0)
    jump = make_profile("jump", 20000, rng, PM)[:, 0]
    assert np.all((np.abs(jump) >= 0.2) & (np.abs(jump) <= 3.0))
    holds = np.diff(np.concatenate([[0], np.flatnonzero(np.diff(jump)) + 1, [20000]]))
    assert holds[:-1].min() >= hold_range(PM)[0]
    sine = make_profile("sine", 20000, rng, PM)[:, 0]
    assert np.abs(sine).max() <= 3.0 and np.abs(np.diff(sine)).max() < 2 * np.pi * 3.0 / 10  # no jumps
    sj = make_profile("sine_and_jump", 20000, rng, PM)[:, 0]
    assert np.abs(sj).max() <= 3.0 and np.std(np.diff(sj)) > 0
    siso = load_plant_spec("siso")
    for name in ("jump", "sine", "sine_and_jump"):
        p = make_profile(name, 5000, rng, siso)
        assert p.shape == (5000, 1) and p.min() >= 0.0 and p.max() <= 10.0
    col = make_profile("jump", 5000, rng, load_plant_spec("distillation"))
    assert col.shape == (5000, 2) and np.abs(col[:, 0] - col[:, 1]).max() <= 0.5 + 1e-12


def test_reachable_levels_are_steady_outputs_inside_the_input_box_and_the_default_is_unchanged():
    """``levels="reachable"`` on an ill-conditioned 2x2 plant: about MIMO_REACHABLE_SHARE of the
    samples hold outputs K u with u inside MIMO_INPUT_FRACTION of the input box (the diagonal
    levels mostly need inputs outside it); a single-output plant and the default draw what they did."""
    from neuroctl.trainer import setpoints

    ill = load_plant_spec(str(Path(__file__).resolve().parents[1] / "suites/generality/mimo_ill_11_19.yaml"))
    gain = Plant(ill).dc_gain(nominal=True)
    centre, half = 0.5 * (ill.u_min + ill.u_max), 0.5 * setpoints.MIMO_INPUT_FRACTION * (ill.u_max - ill.u_min)

    def share_inside(levels: str) -> float:
        prof = make_profile("jump", 400000, np.random.default_rng(4), ill, levels)
        assert np.all((prof >= ill.y_min) & (prof <= ill.y_max))
        u = np.linalg.solve(gain, prof.T).T
        return float(np.mean(np.all(np.abs(u - centre) <= half * (1 + 1e-9), axis=1)))

    diagonal, reachable = share_inside("diagonal"), share_inside("reachable")
    assert diagonal < 0.1
    assert abs(reachable - diagonal - setpoints.MIMO_REACHABLE_SHARE) < 0.1
    for name in ("jump", "sine_and_jump"):
        siso = load_plant_spec("siso")
        assert np.array_equal(make_profile(name, 3000, np.random.default_rng(1), siso, "reachable"),
                              make_profile(name, 3000, np.random.default_rng(1), siso))
        col = load_plant_spec("distillation")
        assert np.array_equal(make_profile(name, 3000, np.random.default_rng(1), col, "diagonal"),
                              make_profile(name, 3000, np.random.default_rng(1), col))
    with pytest.raises(UserError, match="diagonal, reachable"):
        make_profile("jump", 10, np.random.default_rng(0), ill, "radial")
    data = generate(ill, "jump", 400, seed=2, levels="reachable")
    assert data.meta["levels"] == "reachable" and "levels" not in generate(ill, "jump", 400, seed=2).meta


def test_bad_profile_names_the_choices():
    with pytest.raises(UserError, match="jump, sine, sine_and_jump"):
        make_profile("ramp", 10, np.random.default_rng(0), PM)


def test_cli_writes_a_loadable_file_and_refuses_a_bad_profile(tmp_path):
    out = tmp_path / "pm.npz"
    cmd = [sys.executable, "-m", "neuroctl", "mpc-data", "--plant", "paper_machine", "--profile", "sine",
           "--samples", "1500", "--seed", "3", "--out", str(out), "--quiet"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    data = load_dataset(out, plant="paper_machine")
    assert data.samples == 1500 and data.meta["profile"] == "sine" and data.meta["seed"] == 3
    at = cmd.index("sine")
    r = subprocess.run(cmd[:at] + ["ramp"] + cmd[at + 1:], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "Traceback" not in r.stderr and "sine_and_jump" in r.stderr


# -- load_dataset refuses what it cannot use --------------------------------------------------
def _write_raw(path: Path, arrays: dict) -> Path:
    np.savez(path, **arrays)
    return path


def _raw(data: Dataset) -> dict:
    return {**data.arrays(), "meta": np.array(json.dumps(data.meta))}


def test_load_roundtrip(small, tmp_path):
    back = load_dataset(save_dataset(tmp_path / "ok.npz", small), plant=PM)
    np.testing.assert_array_equal(back.u, small.u)
    assert back.meta == json.loads(json.dumps(small.meta))


@pytest.mark.parametrize(("case", "match"), [
    ("missing column", "missing y_sp"),
    ("rows disagree", "disagree in length"),
    ("1-d column", "shape"),
    ("nan", "NaN/inf"),
    ("u_init shape", "u_init"),
    ("no meta json", "JSON"),
    ("other format", "format"),
    ("samples mismatch", "meta says"),
])
def test_load_rejects_bad_contents(small, tmp_path, case, match):
    raw = _raw(small)
    if case == "missing column":
        del raw["y_sp"]
    elif case == "rows disagree":
        raw["y_sp"] = raw["y_sp"][:-1]
    elif case == "1-d column":
        raw["y"] = raw["y"][:, 0]
    elif case == "nan":
        raw["y"] = raw["y"].copy()
        raw["y"][17, 0] = np.nan
    elif case == "u_init shape":
        raw["u_init"] = np.zeros(2)
    elif case == "no meta json":
        raw["meta"] = np.array("not json {")
    elif case == "other format":
        raw["meta"] = np.array(json.dumps({**small.meta, "format": "something/else"}))
    elif case == "samples mismatch":
        raw["meta"] = np.array(json.dumps({**small.meta, "samples": 5}))
    path = _write_raw(tmp_path / "bad.npz", raw)
    with pytest.raises(UserError, match=match) as err:
        load_dataset(path)
    assert str(path) in str(err.value)
    if case == "nan":
        assert "row 17" in str(err.value)


def test_load_rejects_other_plant_and_wrong_width(small, tmp_path):
    path = save_dataset(tmp_path / "pm.npz", small)
    with pytest.raises(UserError, match="made on plant 'paper_machine', but plant 'siso'"):
        load_dataset(path, plant="siso")
    with pytest.raises(UserError, match="2 inputs"):
        # A two-input plant that calls itself paper_machine: the widths give it away.
        load_dataset(path, plant=dataclasses.replace(load_plant_spec("distillation"), name="paper_machine"))


def test_load_rejects_truncated_corrupt_and_missing_files(small, tmp_path):
    good = save_dataset(tmp_path / "good.npz", small).read_bytes()
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(good[: len(good) // 2])
    with pytest.raises(UserError, match="truncated or corrupt"):
        load_dataset(truncated)
    corrupt = tmp_path / "corrupt.npz"
    flipped = bytearray(good)
    flipped[len(good) // 3] ^= 0xFF  # inside the u/y data: the zip CRC catches it
    corrupt.write_bytes(bytes(flipped))
    with pytest.raises(UserError, match="truncated or corrupt"):
        load_dataset(corrupt)
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"hello, not a zip")
    with pytest.raises(UserError, match="truncated or corrupt"):
        load_dataset(junk)
    with pytest.raises(UserError, match="no such data-set file"):
        load_dataset(tmp_path / "absent.npz")
    assert zipfile.is_zipfile(tmp_path / "good.npz")
