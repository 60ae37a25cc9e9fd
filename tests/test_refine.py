"""Closed-loop refinement (trainer/imitation/refine.py): its rollouts are the runtime's loop, and it
makes a timid student better in closed loop as the runtime, not the refinement, measures it."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("onnxruntime")
pytest.importorskip("osqp")

from neuroctl.runtime.controller import ControllerCore  # noqa: E402
from neuroctl.runtime.features import FeatureSpec, History, windows_from_log  # noqa: E402
from neuroctl.runtime.limits import limit  # noqa: E402
from neuroctl.runtime.plant_spec import load_plant_spec  # noqa: E402
from neuroctl.sim_bridge.closed_loop import run_closed_loop, run_metrics, setpoint_schedule  # noqa: E402
from neuroctl.sim_bridge.plant import Plant  # noqa: E402
from neuroctl.trainer.imitation import lstmsnn, refine  # noqa: E402
from neuroctl.trainer.setpoints import make_profile  # noqa: E402

from neuroctl.cli import main as cli  # noqa: E402

PLANT = "paper_machine"


def _loud_student(window: int) -> torch.nn.Module:
    """A random LSTMSNN whose moves are large enough to meet the rate limit and the bounds."""
    torch.manual_seed(3)
    student = lstmsnn.build(1, 1, window)
    with torch.no_grad():
        for p in student.parameters():
            p.normal_(0.0, 0.5)
        student.a_std.fill_(3.0)
    return student


def test_a_refinement_rollout_is_the_runtime_loop_on_the_plant():
    """The torch rollout against History + runtime.limits.limit + Plant.step, sample by sample:
    the same inputs (to float32 rounding of the policy), rate limit and bounds both met."""
    spec = load_plant_spec(PLANT)
    features = FeatureSpec(signals=lstmsnn.SIGNALS, window=5, n_u=1, n_y=1, ts=spec.ts)
    student = _loud_student(5)
    loop = refine.ClosedLoop(spec, features)
    steps = 300
    y_sp = make_profile("jump", steps, np.random.default_rng(1), spec)                  # (T, 1)
    plant = Plant(spec, batch=1, seed=0, output_variance=0.0)
    y = plant.reset()
    start = refine.Start(torch.as_tensor(plant.x), None, torch.as_tensor(plant.u_rest))
    with torch.no_grad():
        u_torch, y_torch = (v[:, 0].numpy() for v in loop.run(student, start, torch.as_tensor(y_sp)[:, None]))

    history, u_prev, u_np, y_np = History(features), plant.u_rest[0].copy(), [], []
    for k in range(steps):
        row = history.push(y[0], y_sp[k], u_prev)
        with torch.no_grad():
            du = student(torch.as_tensor(row, dtype=torch.float32)).double().numpy()[0]
        u = limit(u_prev + du, u_prev, spec.u_min, spec.u_max, spec.du_max)
        y, u_prev = plant.step(u[None]), u
        u_np.append(u)
        y_np.append(y[0])
    u_np, tol = np.array(u_np), 1e-6 * float(spec.u_max[0] - spec.u_min[0])
    assert np.allclose(u_torch, u_np, rtol=1e-6, atol=tol) and np.allclose(y_torch, y_np, rtol=1e-6, atol=tol)
    moves = np.abs(np.diff(u_np[:, 0]))
    assert np.any(moves >= spec.du_max[0] - 1e-9)                        # the rate limit was met
    assert np.any((u_np <= spec.u_min + 1e-9) | (u_np >= spec.u_max - 1e-9))  # and a bound


def test_demonstrations_replay_the_teachers_plant_states():
    """Each demonstration's replayed state gives the output the teacher's own run measured next."""
    spec = load_plant_spec(PLANT)
    features = FeatureSpec(signals=lstmsnn.SIGNALS, window=5, n_u=1, n_y=1, ts=spec.ts)
    loop = refine.ClosedLoop(spec, features)
    demos = refine.demonstrations(loop, seed=0, steps=400, levels="diagonal", settings=refine.teacher_settings({}))
    assert len(demos) == refine.ROLLOUTS and all(len(d.changes) > 0 for d in demos)
    for d in demos[:2]:
        measured_next = d.window[1:, -1, 1]                      # row k+1 of the windows holds y[k+1]
        assert torch.allclose(d.y_next[:-1, 0], measured_next, atol=1e-9)
        assert torch.allclose(d.x[1:] @ loop.Ct, d.y_next[:-1], atol=1e-9)
        assert torch.equal(d.u_prev[1:], d.u[:-1])


def test_the_limit_rule_in_torch_is_the_runtimes():
    rng = np.random.default_rng(0)
    cmd, prev = rng.normal(0, 3, (200, 2)), rng.normal(0, 2, (200, 2))
    lo, hi, du = np.array([-2.0, -1.0]), np.array([2.0, 1.5]), np.array([0.5, 0.2])
    t = lambda a: torch.as_tensor(a)  # noqa: E731
    ours = limit(t(cmd), t(prev), t(lo), t(hi), t(du), clip=torch.clamp).numpy()
    assert np.array_equal(ours, limit(cmd, prev, lo, hi, du))


def _closed_loop(student, spec, features, setpoint: float, steps: int = 300) -> np.ndarray:
    """y of the student from rest at ``setpoint``, run by the runtime's History, limit rule and the
    plant (noise free): nothing of the refinement's own rollout."""
    plant, history = Plant(spec, batch=1, seed=0, output_variance=0.0), History(features)
    y, u_prev, ys = plant.reset(), plant.u_rest[0].copy(), []
    for _ in range(steps):
        with torch.no_grad():
            du = student(torch.as_tensor(history.push(y[0], [setpoint], u_prev), dtype=torch.float32))
        u_prev = limit(u_prev + du.double().numpy()[0], u_prev, spec.u_min, spec.u_max, spec.du_max)
        y = plant.step(u_prev[None])
        ys.append(y[0])
    return np.array(ys)


def test_refinement_brings_a_timid_students_closed_loop_onto_the_teachers():
    """A student fitted to the teacher's data and then made timid (its linear path halved); 40
    steps of refinement on the closed loop alone (no imitation anchor) must bring its runs from
    rest closer to the MPC teacher's own runs, at set points nobody refined on."""
    from neuroctl.trainer.controllers import make_controller
    from neuroctl.trainer.mpc_data import generate

    spec = load_plant_spec(PLANT)
    features = FeatureSpec(signals=lstmsnn.SIGNALS, window=5, n_u=1, n_y=1, ts=spec.ts)
    ds = generate(spec, "jump", 1500, seed=3)
    x = windows_from_log(features, ds.u, ds.y, ds.y_sp, ds.u_init)
    du = ds.u - np.vstack([ds.u_init[None], ds.u[:-1]])
    torch.manual_seed(0)
    student = lstmsnn.build(1, 1, 5)
    student.fit_normalisation(x, du)
    student.init_linear_path(x, du)
    with torch.no_grad():
        student.linear_path.weight.mul_(0.5)
    timid = copy.deepcopy(student)
    result = refine.refine(student, refine.ClosedLoop(spec, features), refine.teacher_settings({}), steps=40,
                           lr=3e-3, anchor=0.0, imitation_loss=lambda rng: torch.zeros(()), seed=0,
                           levels="diagonal", demo_steps=800, horizons=3)  # the tiny budget: 3 horizons, not 8
    assert result["best_step"] > 0 and result["validation_deviation_kept"] < result["validation_deviation_imitated"]
    span = float(spec.y_max[0] - spec.y_min[0])
    for sp in (-4.0, 2.5, 7.0):
        teacher = run_closed_loop(Plant(spec, seed=0, output_variance=0.0), make_controller("mpc", spec),
                                  setpoint_schedule(sp, 300, 1)).y[1:]
        before, after = (np.mean(((_closed_loop(m, spec, features, sp)[:-1] - teacher) / span) ** 2)
                         for m in (timid, student))
        assert after < 0.5 * before, (sp, before, after)


def test_the_cli_records_the_refinement(tmp_path):
    data = str(tmp_path / "pm.npz")
    assert cli(["mpc-data", "--plant", PLANT, "--profile", "jump", "--samples", "1500", "--seed", "3",
                "--out", data, "--quiet"]) == 0
    out = tmp_path / "r.onnx"
    assert cli(["train", "imitation", "--arch", "lstmsnn", "--plant", PLANT, "--data", data, "--out", str(out),
                "--epochs", "1", "--refine-steps", "5", "--quiet"]) == 0
    training = json.loads((tmp_path / "r.manifest.json").read_text())["training"]
    r = training["metrics"]["refinement"]
    assert training["hyperparameters"]["refine_steps"] == 5 and "--refine-steps 5" in training["command"]
    assert r["validation_deviation_kept"] <= r["validation_deviation_imitated"] and r["history"]["step"][-1] == 5
    spec = load_plant_spec(PLANT)
    core = ControllerCore.from_manifest(out, plant_spec=spec)
    traj = run_closed_loop(Plant(spec), core, setpoint_schedule(2.0, 150, 1))
    assert run_metrics(traj, spec.u_min, spec.u_max, spec.du_max)["bound_violations"] == 0


def test_refinement_is_refused_where_it_cannot_run(tmp_path, capsys):
    data = str(tmp_path / "pm.npz")
    assert cli(["mpc-data", "--plant", PLANT, "--profile", "jump", "--samples", "300", "--seed", "3",
                "--out", data, "--quiet"]) == 0
    for arch, value in (("lstmsnn", "-1"), ("nn", "5")):
        capsys.readouterr()
        assert cli(["train", "imitation", "--arch", arch, "--plant", PLANT, "--data", data,
                    "--out", str(tmp_path / "x.onnx"), "--refine-steps", value, "--quiet"]) == 2
        err = capsys.readouterr().err
        assert "--refine-steps" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
