"""DDPG pieces: inverted gradients, replay memory, the actor's structure, and train -> ONNX -> runtime."""

import json
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
import torch
from neuroctl.trainer.ddpg import PAPER, PRESETS, OUNoise, ReplayMemory, build_networks, invert_gradients
from neuroctl.trainer.env import action_bounds

P_MIN, P_MAX = torch.tensor([0.0]), torch.tensor([100.0])


def inv(grad: float, a: float, mode: str) -> float:
    return float(invert_gradients(torch.tensor([grad]), torch.tensor([a]), P_MIN, P_MAX, mode)[0])


def test_full_inversion_formula_inside_and_at_the_bounds():
    # Inside: a push up is scaled by the room left above, a push down by the room left below.
    assert inv(2.0, 25.0, "full") == pytest.approx(2.0 * 0.75)
    assert inv(-2.0, 25.0, "full") == pytest.approx(-2.0 * 0.25)
    # At the upper bound a push further up vanishes; a push back down passes whole.
    assert inv(3.0, 100.0, "full") == pytest.approx(0.0)
    assert inv(-3.0, 100.0, "full") == pytest.approx(-3.0)
    assert inv(-3.0, 0.0, "full") == pytest.approx(0.0)
    assert inv(3.0, 0.0, "full") == pytest.approx(3.0)
    # Outside: the push further out is inverted (points back inside).
    assert inv(1.0, 110.0, "full") == pytest.approx(-0.1)
    assert inv(-1.0, -20.0, "full") == pytest.approx(0.2)


def test_outside_mode_leaves_the_gradient_alone_inside_and_at_the_bounds():
    for a in (0.0, 25.0, 50.0, 99.0, 100.0):
        for g in (-2.0, 2.0):
            assert inv(g, a, "outside") == pytest.approx(g)
    assert inv(1.0, 110.0, "outside") == pytest.approx(-0.1)        # same factor as full outside
    assert inv(-1.0, 110.0, "outside") == pytest.approx(-1.1)
    assert inv(-1.0, -20.0, "outside") == pytest.approx(0.2)
    assert inv(5.0, 40.0, "none") == 5.0


def test_inversion_uses_per_sample_bounds():
    g = torch.tensor([[1.0, 1.0], [1.0, -1.0]])
    a = torch.tensor([[5.0, 0.0], [12.0, 0.0]])
    lo, hi = torch.tensor([[-10.0, -5.0], [-10.0, 0.0]]), torch.tensor([[10.0, 5.0], [10.0, 10.0]])
    out = invert_gradients(g, a, lo, hi, "full")
    torch.testing.assert_close(out, torch.tensor([[0.25, 0.5], [-0.1, 0.0]]))


def test_replay_memory_capacity_wraparound_sampling_and_seed():
    def fill(mem, start, n):
        mem.add(obs=np.full((n, 3), start + np.arange(n)[:, None], np.float32), act=np.zeros((n, 1)),
                rew=start + np.arange(n, dtype=np.float32), next_obs=np.zeros((n, 3)), done=np.zeros(n),
                lo=np.zeros((n, 1)), hi=np.ones((n, 1)), next_lo=np.zeros((n, 1)), next_hi=np.ones((n, 1)))

    mem = ReplayMemory(5, obs_dim=3, act_dim=1, seed=7)
    fill(mem, 0, 3)
    assert len(mem) == 3 and mem.pos == 3
    fill(mem, 3, 4)                                       # 7 added to a ring of 5
    assert len(mem) == 5 and mem.pos == 2
    assert sorted(mem.data["rew"].tolist()) == [2, 3, 4, 5, 6]   # 0 and 1 overwritten
    assert mem.data["rew"][0] == 5 and mem.data["rew"][1] == 6
    b = mem.sample(16)
    assert b["obs"].shape == (16, 3) and b["act"].shape == (16, 1) and b["rew"].shape == (16,)
    assert b["obs"].dtype == torch.float32
    assert set(b["rew"].tolist()) <= {2.0, 3.0, 4.0, 5.0, 6.0}
    torch.testing.assert_close(b["obs"][:, 0], b["rew"])     # fields of one transition stay together
    mem2 = ReplayMemory(5, obs_dim=3, act_dim=1, seed=7)
    fill(mem2, 0, 3)
    fill(mem2, 3, 4)
    torch.testing.assert_close(mem2.sample(16)["rew"], b["rew"])


def test_ou_noise_is_seeded_correlated_and_resets():
    n1 = OUNoise((1, 1), 0.15, 0.3, np.random.default_rng(0))
    n2 = OUNoise((1, 1), 0.15, 0.3, np.random.default_rng(0))
    x1 = np.array([n1.sample() for _ in range(2000)]).ravel()
    x2 = np.array([n2.sample() for _ in range(2000)]).ravel()
    np.testing.assert_array_equal(x1, x2)
    assert np.corrcoef(x1[:-1], x1[1:])[0, 1] > 0.7
    n1.reset()
    assert n1.x[0, 0] == 0.0


def test_paper_defaults_are_the_published_values():
    assert (PAPER.actor_lr, PAPER.critic_lr, PAPER.tau, PAPER.gamma) == (1e-4, 1e-4, 1e-3, 0.99)
    assert (PAPER.batch_size, PAPER.replay_size, PAPER.hidden) == (128, 50_000, (400, 300))
    assert PAPER.batch_norm and PAPER.invert == "full" and (PAPER.ou_theta, PAPER.ou_sigma) == (0.15, 0.3)
    assert (PAPER.episodes, PAPER.episode_steps, PAPER.hold_steps) == (500, 200, 5)


def random_bias_free_actor(cfg):
    """The column's actor under ``cfg`` with every weight drawn from N(0, 1), and its features."""
    from neuroctl.runtime.plant_spec import load_plant_spec

    spec = load_plant_spec("distillation")
    fs = cfg.features(spec)
    lo, hi = action_bounds(spec, cfg.task())
    actor, _ = build_networks(cfg, spec, fs, lo, hi)
    for p in actor.net.parameters():
        torch.nn.init.normal_(p)
    return actor, fs


def test_bias_free_increment_actor_is_exactly_zero_at_zero_error():

    cfg = PRESETS["distillation"]
    actor, fs = random_bias_free_actor(cfg)
    w = torch.randn(8, fs.window, fs.width) * 10
    e = [i for i, s in enumerate(fs.signals) if s == "e"][0] * 2
    w[:, :, e:e + 2] = 0.0                                  # any level, input and set point; no error
    assert torch.all(actor(w) == 0.0)
    with pytest.raises(ValueError):
        replace(cfg, actor_signals=("y", "e")).check()


def test_moves_made_view_is_zero_at_rest_and_sees_the_moves():

    cfg = replace(PRESETS["distillation"], window=5, actor_signals=("e", "du"))
    cfg.check()
    actor, fs = random_bias_free_actor(cfg)
    e = [i for i, s in enumerate(fs.signals) if s == "e"][0] * 2
    u = [i for i, s in enumerate(fs.signals) if s == "u_prev"][0] * 2
    w = torch.randn(8, fs.window, fs.width) * 10
    w[:, :, e:e + 2] = 0.0
    w[:, :, u:u + 2] = w[:, :1, u:u + 2]                    # the same input held over the window
    assert torch.all(actor(w) == 0.0)
    w[:, 2, u] += 1.0                                        # one move made two samples ago
    assert torch.all(actor(w).abs().sum(1) > 0)


def test_tiny_training_via_cli_gives_an_actor_the_runtime_runs(tmp_path):
    from neuroctl.runtime.controller import ControllerCore
    from neuroctl.runtime.plant_spec import load_plant_spec
    from neuroctl.sim_bridge.closed_loop import run_closed_loop, run_metrics
    from neuroctl.sim_bridge.plant import Plant

    out = tmp_path / "siso_tiny.onnx"
    cmd = [sys.executable, "-m", "neuroctl", "train", "ddpg", "--plant", "siso", "--steps", "200", "--seed", "1",
           "--set", "prefill_steps=150", "--set", "eval_every=100", "--set", "eval_steps=120",
           "--quiet", "--out", str(out)]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    manifest = json.loads(out.with_name("siso_tiny.manifest.json").read_text())
    tr = manifest["training"]
    assert tr["algorithm"] == "ddpg" and tr["seed"] == 1
    # No --preset: the settings are derived from the plant and a bump test (trainer/ddpg_settings.py).
    assert tr["command"].startswith("neuroctl train ddpg --plant siso --preset auto --seed 1 --steps 200")
    assert tr["hyperparameters"]["preset"] == "auto" and tr["metrics"]["env_steps"] >= 200
    assert tr["hyperparameters"]["derived_from"]["bump_test"]["dead_time"] == [[0]]
    assert tr["hyperparameters"]["action_kind"] == "increment" and tr["hyperparameters"]["window"] == 2
    assert tr["metrics"]["episodes"] >= 1 and "worst_oe" in tr["metrics"]["best"]
    lines = [json.loads(x) for x in out.with_name("siso_tiny.train.jsonl").read_text().splitlines()]
    assert any(x["type"] == "episode" for x in lines) and sum(x["type"] == "eval" for x in lines) == 2
    assert out.with_name("siso_tiny.learning_curve.png").stat().st_size > 1000

    spec = load_plant_spec("siso")
    core = ControllerCore.from_manifest(out, spec)
    plant = Plant(spec)
    traj = run_closed_loop(plant, core, np.full((50, 1), 5.0))
    m = run_metrics(traj, spec.u_min, spec.u_max, spec.du_max)
    assert m["bound_violations"] == 0 and np.all(np.isfinite(traj.y))


def test_export_parity_of_the_distillation_actor(tmp_path):
    from neuroctl.runtime.controller import ControllerCore
    from neuroctl.runtime.plant_spec import load_plant_spec
    from neuroctl.trainer.export import ExportRecord, export_policy

    cfg = PRESETS["distillation"]
    spec = load_plant_spec("distillation")
    fs = cfg.features(spec)
    lo, hi = action_bounds(spec, cfg.task())
    actor, _ = build_networks(cfg, spec, fs, lo, hi)
    torch.manual_seed(0)
    for p in actor.net.parameters():
        torch.nn.init.normal_(p, std=0.05)
    out = tmp_path / "d.onnx"
    export_policy(actor, out, plant=spec, features=fs, action_kind="increment",
                  record=ExportRecord("ddpg", "test", 0, 0.0), normalisation="test", du_max=hi)
    import onnxruntime as ort

    sess = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"])
    x = (np.random.default_rng(1).normal(size=(64, fs.window, fs.width)) * 5).astype(np.float32)
    with torch.no_grad():
        want = actor(torch.from_numpy(x)).numpy()
    np.testing.assert_allclose(sess.run(None, {"features": x})[0], want, rtol=1e-5, atol=1e-4)
    core = ControllerCore.from_manifest(out, spec)
    core.reset(np.array([10.0, 10.0]))
    u = core.update(np.array([1.0, 1.0]), np.array([1.0, 1.0]), 0.0)   # no error: no move
    np.testing.assert_allclose(u, [10.0, 10.0])


@pytest.mark.parametrize("value,expect", [
    ("[1,2]", "expected a list of set points with 2 values each"),
    ("[[1,1,1]]", "expected a list of set points with 2 values each"),
    ("[[1,9]]", "inside the output range"),
])
def test_set_of_the_wrong_shape_is_refused_in_one_line(tmp_path, value, expect):
    cmd = [sys.executable, "-m", "neuroctl", "train", "ddpg", "--plant", "distillation", "--steps", "10",
           "--set", f"eval_setpoints={value}", "--out", str(tmp_path / "x.onnx")]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and expect in res.stderr, res.stderr


def test_derived_settings_follow_the_plant():
    from neuroctl.runtime.plant_spec import load_plant_spec
    from neuroctl.trainer.ddpg_settings import check_config, derive_config

    pm, _ = derive_config(load_plant_spec("paper_machine"))
    assert pm.window == 3 + 2 and pm.action_kind == "increment" and not pm.actor_bias  # 3 samples of dead time
    assert pm.actor_signals == ("e", "du") and pm.stop_after_passes == 1  # dead time: it sees its moves
    col, why = derive_config(load_plant_spec("distillation"))
    assert col.episode_steps == 400 and col.du_limit == 10.0 and len(col.eval_setpoints) == 4
    assert why["bump_test"]["time_constant"][0][0] == pytest.approx(75, abs=1)
    siso = check_config(replace(pm, eval_setpoints=(0.5, 5.0)), load_plant_spec("siso"))
    assert siso.eval_setpoints == ((0.5,), (5.0,))
