"""Imitation learning: export parity, tiny real trainings through the CLI, and the data errors.

Real files throughout: data sets are made by the real MPC teacher through ``neuroctl mpc-data``,
models are exported through ``trainer.export`` and run by the runtime's ``ControllerCore`` under
onnxruntime.  Budgets are tiny (one or two epochs on 2,000 samples).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("onnxruntime")
pytest.importorskip("osqp")

from neuroctl.runtime.controller import ControllerCore  # noqa: E402
from neuroctl.runtime.features import FeatureSpec  # noqa: E402
from neuroctl.runtime.plant_spec import load_plant_spec  # noqa: E402
from neuroctl.sim_bridge.closed_loop import run_closed_loop, run_metrics, setpoint_schedule  # noqa: E402
from neuroctl.sim_bridge.plant import Plant  # noqa: E402
from neuroctl.trainer.export import ExportRecord, export_policy, sha256_file  # noqa: E402
from neuroctl.trainer.imitation.train import ARCHS  # noqa: E402

from neuroctl.cli import main as cli  # noqa: E402

PLANT = "paper_machine"


def _random_windows(rng: np.random.Generator, n: int, window: int) -> np.ndarray:
    """[u_prev, y, y_sp] windows over the whole operating range (u up to 80 for SP 10)."""
    level = rng.uniform(-10, 10, size=(n, 1, 1))
    base = np.concatenate([8 * level, level, level + rng.uniform(-3, 3, size=(n, 1, 1))], axis=-1)
    return (base + rng.normal(scale=[2.0, 0.3, 0.1], size=(n, window, 3))).astype(np.float32)


@pytest.fixture(scope="module")
def spec():
    return load_plant_spec(PLANT)


@pytest.fixture(scope="module")
def mpc_data(tmp_path_factory) -> str:
    """2,000 closed-loop samples of the real MPC teacher (jumps in the published [-3, 3] band)."""
    path = tmp_path_factory.mktemp("data") / "pm_jump.npz"
    rc = cli(["mpc-data", "--plant", PLANT, "--profile", "jump", "--samples", "2000", "--seed", "3",
              "--out", str(path), "--quiet"])
    assert rc == 0
    return str(path)


@pytest.mark.parametrize("arch", sorted(ARCHS))
def test_export_parity_torch_vs_onnxruntime(arch, spec, tmp_path):
    import onnxruntime as ort

    mod = ARCHS[arch]
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    policy = mod.build(1, 1, mod.WINDOW)
    fit = _random_windows(rng, 4096, mod.WINDOW)
    actions = rng.normal(size=(4096, 1)) * 3.0
    policy.fit_normalisation(fit, actions)
    if hasattr(policy, "init_linear_path"):
        policy.init_linear_path(fit, actions)
    features = FeatureSpec(signals=mod.SIGNALS, window=mod.WINDOW, n_u=1, n_y=1)
    out = tmp_path / f"{arch}.onnx"
    export_policy(policy, out, plant=spec, features=features, action_kind=mod.ACTION_KIND,
                  record=ExportRecord(algorithm="imitation", command="test", seed=0, duration_s=0.0, arch=arch),
                  normalisation=policy.describe_normalisation())
    x = _random_windows(np.random.default_rng(1), 512, mod.WINDOW)
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    got = ort.InferenceSession(str(out), opts, providers=["CPUExecutionProvider"]).run(None, {"features": x})[0]
    with torch.no_grad():
        want = policy(torch.from_numpy(x)).numpy()
    assert got.shape == (512, 1)
    assert np.max(np.abs(got - want) / (1 + np.abs(want))) <= 1e-5


def test_lstmsnn_rests_exactly_on_any_set_point_and_only_there():
    """Integral action by construction: du = 0 at rest with zero error, whatever the level; not elsewhere."""
    torch.manual_seed(0)
    policy = ARCHS["lstmsnn"].build(1, 1)
    with torch.no_grad():
        for p in policy.parameters():  # random, non-trivial weights everywhere
            p.normal_(0, 0.5)
        at_rest = torch.tensor([[[8 * lv, lv, lv]] * 5 for lv in (-3.0, 0.0, 2.0, 10.0)])
        assert torch.all(policy(at_rest) == 0)
        offset = torch.tensor([[[80.0, 9.5, 10.0]] * 5])  # at rest but 0.5 below the set point
        assert torch.all(policy(offset) != 0)


def test_lstmsnn_bound_indicators_keep_exact_rest_change_the_move_only_near_a_bound_and_export(spec, tmp_path):
    """Point 6 of the LSTMSNN docstring on a 2x2 model with random weights: at rest on the set point
    du is exactly 0 also with an input on its bound; with an error left over, the move differs on
    the bound and within the band, not beyond it; torch and onnxruntime agree across the band."""
    import onnxruntime as ort

    mod = ARCHS["lstmsnn"]
    torch.manual_seed(0)
    policy = mod.build(2, 2, 5, bounds=(np.array([-10.0, -5.0]), np.array([10.0, 5.0])))
    with torch.no_grad():
        for p in policy.parameters():
            p.normal_(0, 0.5)

    def rest(u, y, sp):  # rows [u1, u2, y1, y2, sp1, sp2], the same on all 5 rows
        return torch.tensor([[[*u, *y, *sp]] * 5], dtype=torch.float32)

    with torch.no_grad():
        for u in ([10.0, -3.0], [-10.0, 5.0], [2.0, 0.0]):
            assert torch.all(policy(rest(u, [1.0, -1.0], [1.0, -1.0])) == 0)
        move = {u1: policy(rest([u1, 0.0], [1.0, -1.0], [1.2, -0.7]))[0] for u1 in (10.0, 9.5, 9.0, 8.0, 0.0)}
    band = 20.0 * mod.BOUND_BAND  # within the band below u_max = 10
    assert 10.0 - band < 9.5 and 9.0 == 10.0 - band
    assert not torch.allclose(move[10.0], move[9.0]) and not torch.allclose(move[9.5], move[9.0])
    assert torch.equal(move[9.0], move[8.0]) and torch.equal(move[8.0], move[0.0])

    rng = np.random.default_rng(1)
    x = np.concatenate([rng.uniform(-11, 11, (512, 1, 1)) + rng.normal(0, 0.3, (512, 5, 1)),
                        rng.uniform(-5.5, 5.5, (512, 1, 1)) + rng.normal(0, 0.2, (512, 5, 1)),
                        rng.normal(0, 1.0, (512, 5, 4))], axis=-1).astype(np.float32)
    features = FeatureSpec(signals=mod.SIGNALS, window=5, n_u=2, n_y=2)
    out = tmp_path / "bounds.onnx"
    export_policy(policy, out, plant=load_plant_spec("distillation"), features=features, action_kind=mod.ACTION_KIND,
                  record=ExportRecord(algorithm="imitation", command="test", seed=0, duration_s=0.0, arch="lstmsnn"),
                  normalisation=policy.describe_normalisation())
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    got = ort.InferenceSession(str(out), opts, providers=["CPUExecutionProvider"]).run(None, {"features": x})[0]
    with torch.no_grad():
        want = policy(torch.from_numpy(x)).numpy()
    assert np.max(np.abs(got - want) / (1 + np.abs(want))) <= 1e-5


def _train(arch: str, data: list[str], out, *extra: str) -> int:
    return cli(["train", "imitation", "--arch", arch, "--plant", PLANT, "--data", *data, "--out", str(out),
                "--epochs", "1", *extra])


@pytest.mark.parametrize("arch", ["lstmsnn", "nn", "lstm"])
def test_tiny_training_via_cli_gives_a_model_the_runtime_runs(arch, mpc_data, spec, tmp_path):
    out = tmp_path / f"pm_{arch}.onnx"
    assert _train(arch, [mpc_data], out, "--seed", "1") == 0
    mpath = tmp_path / f"pm_{arch}.manifest.json"
    assert (tmp_path / f"pm_{arch}.loss.png").stat().st_size > 1000
    manifest = json.loads(mpath.read_text())
    tr = manifest["training"]
    assert tr["arch"] == arch and tr["seed"] == 1 and tr["duration_s"] > 0
    assert tr["datasets"] == [{"file": mpc_data, "sha256": sha256_file(mpc_data), "samples": 2000, "profile": "jump"}]
    assert tr["command"].startswith(f"neuroctl train imitation --arch {arch} --plant {PLANT} --data ")
    assert tr["metrics"]["validation_windows"] == 200 and tr["metrics"]["epochs_run"] == 1
    assert manifest["action"]["kind"] == ("increment" if arch == "lstmsnn" else "absolute")

    core = ControllerCore.from_manifest(out, plant_spec=spec)
    plant = Plant(spec)
    traj = run_closed_loop(plant, core, setpoint_schedule(2.0, 150, 1))
    m = run_metrics(traj, spec.u_min, spec.u_max, spec.du_max)
    assert np.all(np.isfinite(traj.u)) and m["bound_violations"] == 0
    assert core.counters.model_steps == 150
    if arch == "lstmsnn":
        # Even on this budget the structure shows: SP 5 lies outside the data (|SP| <= 3) and the
        # plant gain is 20 % off, yet the output settles on the set point.
        for gain in (1.0, 0.8, 1.2):
            traj = run_closed_loop(Plant(spec, gain_scale=gain), core, setpoint_schedule(5.0, 300, 1))
            assert run_metrics(traj, spec.u_min, spec.u_max, spec.du_max)["oe"][0] < 0.02


def test_truncated_data_file_is_a_clear_error(mpc_data, tmp_path, capsys):
    bad = tmp_path / "cut.npz"
    raw = open(mpc_data, "rb").read()
    bad.write_bytes(raw[: len(raw) // 2])
    assert _train("nn", [str(bad)], tmp_path / "m.onnx") == 2
    err = capsys.readouterr().err
    assert "cut.npz" in err and "truncated" in err and "Traceback" not in err
    assert not (tmp_path / "m.onnx").exists()


def test_data_of_another_plant_is_a_clear_error(tmp_path, capsys):
    other = tmp_path / "siso.npz"
    assert cli(["mpc-data", "--plant", "siso", "--profile", "jump", "--samples", "200", "--out", str(other),
                "--quiet"]) == 0
    capsys.readouterr()
    assert _train("lstmsnn", [str(other)], tmp_path / "m.onnx") == 2
    err = capsys.readouterr().err
    assert "siso" in err and PLANT in err and "Traceback" not in err


def test_window_longer_than_data_is_a_clear_error(mpc_data, tmp_path, capsys):
    short = tmp_path / "short.npz"
    assert cli(["mpc-data", "--plant", PLANT, "--profile", "jump", "--samples", "3", "--out", str(short),
                "--quiet"]) == 0
    capsys.readouterr()
    # The good file first: every file is checked, not only the first.
    assert _train("lstm", [mpc_data, str(short)], tmp_path / "m.onnx", "--window", "5") == 2
    err = capsys.readouterr().err
    assert "short.npz" in err and "3 samples" in err and "window of 5" in err and "Traceback" not in err


def test_not_an_mpc_data_file_is_a_clear_error(tmp_path, capsys):
    other = tmp_path / "random.npz"
    np.savez(other, x=np.zeros(3))
    assert _train("nn", [str(other)], tmp_path / "m.onnx") == 2
    err = capsys.readouterr().err
    assert "random.npz" in err and "Traceback" not in err
    missing = tmp_path / "nope.npz"
    assert _train("nn", [str(missing)], tmp_path / "m.onnx") == 2
    assert "nope.npz" in capsys.readouterr().err
    shutil.rmtree(tmp_path, ignore_errors=True)


def test_moves_censored_by_a_limit_cost_only_when_the_model_falls_short():
    import torch
    from neuroctl.trainer.imitation.train import Run, censored_error, limit_signs

    u = np.array([[5.0], [10.0], [10.0], [7.0], [0.0], [2.0]])
    run = Run("x", "", u, np.zeros((6, 1)), np.zeros((6, 1)), np.array([0.0]))
    # bounds [0, 10], rate 5: at u_max twice, rate-limited up at k = 0, down to u_min at k = 4
    # (by the bound; the move of 7 is also more than the rate allows, so that is the rate limit too).
    signs = limit_signs(run, np.array([0.0]), np.array([10.0]), np.array([5.0]))
    assert signs[:, 0].tolist() == [1.0, 1.0, 1.0, 0.0, -1.0, 0.0]
    pred, target = torch.tensor([[9.0], [4.0], [-1.0]]), torch.tensor([[5.0], [5.0], [0.0]])
    err = censored_error(pred, target, torch.tensor([[1.0], [1.0], [-1.0]]))
    assert err[:, 0].tolist() == [0.0, -1.0, 0.0]       # beyond the limit: free; short of it: counted
    assert censored_error(pred, target, None)[:, 0].tolist() == [4.0, -1.0, -1.0]


def test_lstmsnn_window_spans_the_dead_time_and_early_stopping_waits():
    from neuroctl.runtime.plant_spec import load_plant_spec, parse_plant_spec
    from neuroctl.trainer.imitation.train import Hyperparameters, default_window

    assert default_window("lstmsnn", load_plant_spec("paper_machine")) == 5     # the shipped model's
    data = {"name": "d8", "ts": 1.0, "inputs": ["u"], "outputs": ["y"],
            "model": {"type": "discrete_tf", "num": [0.1], "den": [1, -0.9], "delay": 8},
            "input_bounds": {"min": [-10], "max": [10]}, "output_range": {"min": [-1], "max": [1]}}
    assert default_window("lstmsnn", parse_plant_spec(data, "d8.yaml")) == 10  # 9 states (8 of dead time) + 1
    assert default_window("nn", parse_plant_spec(data, "d8.yaml")) == 1
    hp = Hyperparameters.for_arch("lstmsnn", epochs=20)
    assert hp.patience >= 4 and hp.min_epoch_fraction * hp.epochs >= 10 and hp.censor_at_limits


def test_setpoint_history_erase_keeps_the_present_and_rewrites_only_past_set_points():
    from neuroctl.trainer.imitation.train import erase_setpoint_history

    spec = FeatureSpec(signals=("u_prev", "y", "y_sp", "e"), window=4, n_u=1, n_y=1, ts=1.0)
    rng = np.random.default_rng(3)
    u, y, sp = rng.normal(size=(3, 2000, 4, 1))
    x = np.concatenate([u, y, sp, sp - y], axis=-1)
    out = erase_setpoint_history(spec, x, 0.5, seed=7)
    changed = np.any(out != x, axis=(1, 2))
    assert 0.45 < changed.mean() < 0.55                       # about the fraction asked for
    assert np.array_equal(out[:, -1], x[:, -1])               # the present row is never touched
    assert np.array_equal(out[:, :, :2], x[:, :, :2])         # nor the inputs and outputs
    assert np.all(out[changed, :, 2] == out[changed, -1:, 2])  # past set points = the present one
    assert np.allclose(out[:, :, 3], out[:, :, 2] - out[:, :, 1])  # and the error follows
    assert np.array_equal(erase_setpoint_history(spec, x, 0.5, seed=7), out)  # seeded
    assert erase_setpoint_history(spec, x, 0.0, seed=7) is x


def test_dagger_labels_the_states_the_student_reaches_with_the_teachers_moves(spec):
    """One DAgger round with an untrained (zero) student: it never moves, so every window it
    meets has u[k-1] at rest while the error stays; the teacher's label there is its move from
    that state, which a fresh teacher given the same window's history must reproduce."""
    import torch
    from neuroctl.trainer.imitation import dagger
    from neuroctl.trainer.mpc import MPC

    features = FeatureSpec(signals=("u_prev", "y", "y_sp"), window=5, n_u=1, n_y=1, ts=spec.ts)
    student = ARCHS["lstmsnn"].build(1, 1, 5)           # all weights zero: du = 0 everywhere
    bounds = (np.asarray(spec.u_min), np.asarray(spec.u_max), np.asarray(spec.du_max))
    x, a, c = dagger.collect(student, spec, features, seed=0, bounds=bounds)
    steps = dagger.rollout_length(spec)
    assert x.shape == (dagger.ROLLOUTS * steps, 5, 3) and a.shape == c.shape == (dagger.ROLLOUTS * steps, 1)
    first = x[:steps]                                   # copy 0
    assert np.all(first[:, :, 0] == first[0, 0, 0])     # the student never moved u
    assert np.all(first[0] == first[0, -1])             # start-up window: padded with the first row
    # The teacher's label at k, recomputed by a teacher that saw the same y and u history.
    teacher = MPC(spec).setup()
    teacher.reset(first[0, -1, :1])
    for k in range(40):
        move = teacher.update(first[k, -1, 1:2], first[k, -1, 2:3]) - first[k, -1, 0]
        teacher.applied(first[k, -1, :1])
        assert move == pytest.approx(a[k], abs=1e-9)
    assert np.abs(a[:steps]).max() > 0                   # the error is there, so the teacher acts
    with torch.no_grad():
        assert float(torch.abs(student(torch.as_tensor(x[:100], dtype=torch.float32))).max()) == 0.0


def test_dagger_dither_moves_the_input_within_its_limits_and_the_teacher_labels_each_state(spec):
    """Dithered rollouts: the zero student's input now moves, never past its bounds or rate limit,
    and each label is still the move of a teacher that saw the same (dithered) history."""
    from neuroctl.trainer.imitation import dagger
    from neuroctl.trainer.mpc import MPC

    features = FeatureSpec(signals=("u_prev", "y", "y_sp"), window=5, n_u=1, n_y=1, ts=spec.ts)
    student = ARCHS["lstmsnn"].build(1, 1, 5)           # du = 0: every move is the dither's
    bounds = (np.asarray(spec.u_min), np.asarray(spec.u_max), np.asarray(spec.du_max))
    x, a, _ = dagger.collect(student, spec, features, seed=0, bounds=bounds, dither=0.2)
    first = x[:dagger.rollout_length(spec)]
    u = first[:, -1, 0]                                 # row k holds u[k-1]
    moves = np.diff(u)
    assert np.all(np.abs(moves) <= spec.du_max[0] + 1e-9)
    assert np.all((u >= spec.u_min[0] - 1e-9) & (u <= spec.u_max[0] + 1e-9))
    assert np.std(moves) > 0.1 * spec.du_max[0]
    teacher = MPC(spec).setup()
    teacher.reset(first[0, -1, :1])
    for k in range(40):
        move = teacher.update(first[k, -1, 1:2], first[k, -1, 2:3]) - first[k, -1, 0]
        teacher.applied(first[k + 1, -1, :1])
        assert move == pytest.approx(a[k], abs=1e-9)


def test_the_own_plant_recipe_via_cli_records_dagger_and_erasing(mpc_data, spec, tmp_path, capsys):
    """docs/own-plant.md's flags, on a tiny budget: both are recorded and the rounds really ran."""
    from neuroctl.trainer.imitation.train import Hyperparameters, dagger_epochs

    assert dagger_epochs(Hyperparameters(epochs=20, dagger_rounds=3)) == [5, 10, 15]
    from neuroctl.trainer.imitation.train import default_window

    out = tmp_path / "d.onnx"
    assert cli(["train", "imitation", "--arch", "lstmsnn", "--plant", PLANT, "--data", mpc_data, "--out", str(out),
                "--epochs", "3", "--setpoint-history-erase", "0.5", "--dagger-rounds", "1", "--window-scale", "2",
                "--dagger-dither", "0.2", "--bound-features", "--quiet"]) == 0
    manifest = json.loads((tmp_path / "d.manifest.json").read_text())
    tr = manifest["training"]
    assert tr["hyperparameters"]["dagger_rounds"] == 1 and tr["hyperparameters"]["setpoint_history_erase"] == 0.5
    assert "--window-scale 2 --setpoint-history-erase 0.5 --dagger-rounds 1 --dagger-dither 0.2" in tr["command"]
    assert tr["hyperparameters"]["dagger_dither"] == 0.2
    assert tr["hyperparameters"]["bound_features"] is True and tr["command"].endswith("--bound-features --device auto")
    assert tr["metrics"]["dagger_windows"] > 0 and tr["metrics"]["epochs_run"] == 3
    assert manifest["features"]["window"] == 2 * default_window("lstmsnn", spec) == tr["hyperparameters"]["window"]
    for bad in (["--setpoint-history-erase", "1.5"], ["--dagger-rounds", "3"], ["--window-scale", "0"],
                ["--window", "4", "--window-scale", "2"], ["--dagger-dither", "1.5"], ["--dagger-dither", "0.2"]):
        capsys.readouterr()
        assert _train("lstmsnn", [mpc_data], tmp_path / "x.onnx", *bad) == 2
        err = capsys.readouterr().err
        assert bad[0] in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    capsys.readouterr()
    assert _train("nn", [mpc_data], tmp_path / "x.onnx", "--bound-features") == 2
    err = capsys.readouterr().err
    assert "--bound-features" in err and "'nn'" in err and len(err.strip().splitlines()) == 1
    core = ControllerCore.from_manifest(tmp_path / "d.onnx", plant_spec=spec)
    traj = run_closed_loop(Plant(spec), core, setpoint_schedule(2.0, 150, 1))
    assert np.all(np.isfinite(traj.u))
    assert run_metrics(traj, spec.u_min, spec.u_max, spec.du_max)["bound_violations"] == 0


def test_teacher_labels_ride_along_the_models_own_loop():
    """bench/teacher_labels.py: with the MPC itself in charge, the riding teacher (observer kept on
    the applied inputs) must say exactly what was done; with the shipped LSTMSNN it must not."""
    from neuroctl.bench.teacher_labels import labels

    at = {0, 3, 10, 40}
    same = labels("paper_machine", "mpc", [2.0], 41, at)
    assert [r["k"] for r in same] == sorted(at)
    for r in same:
        assert np.allclose(r["model_du"], r["teacher_du"], atol=1e-9)
    model = str(Path(__file__).parents[1] / "exported_models" / "paper_machine_lstmsnn.onnx")
    rows = labels("paper_machine", model, [2.0], 41, at)
    assert rows[0]["y"] == same[0]["y"] and rows[0]["teacher_du"] == pytest.approx(same[0]["teacher_du"])
    assert any(not np.allclose(r["model_du"], r["teacher_du"], atol=1e-9) for r in rows)
