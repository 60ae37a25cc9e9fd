"""Our DDPG against Stable-Baselines3 (TD3 or DDPG) on the same environment, side by side.

Both learn on ``trainer.env.TrackingEnv`` with the same plant, observation window, action kind,
reward and episode rules (our preset's task), for the same number of environment steps, one
torch thread each, one after the other in this process.  Both are evaluated the same way every
``eval_every`` steps (deterministic policy, from rest, ``neuroctl eval``'s 1000-sample runs on the
preset's set points, via ``trainer.env.closed_loop_batch``); both report the best evaluation (what
we ship) and the last one.  Wall time includes each one's evaluations.

SB3 runs with its own defaults (lr 1e-3, batch 256, tau 0.005, buffer 1e6, TD3's target smoothing
and delayed actor) except: [400, 300] networks as ours, Gaussian action noise 0.1 of the half
action range, and ``learning_starts`` equal to our random prefill.

    .venv/bin/python bench/sb3_vs_ddpg.py --plant siso --steps 40000 --seed 0
    .venv/bin/python bench/sb3_vs_ddpg.py --plant siso --steps 40000 --algo ddpg --seed 1

writes bench/results/sb3_vs_ddpg_<plant>_<algo>_<steps/1000>k_s<seed>.json and docs/figures/ the same .png
"""

from __future__ import annotations

import argparse
import json
import os
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
from neuroctl.runtime.plant_spec import load_plant_spec
from neuroctl.trainer.ddpg import PRESETS, train
from neuroctl.trainer.env import TrackingEnv, closed_loop_batch, limits_for

ROOT = Path(__file__).resolve().parents[1]


def run_sb3(algo: str, cfg, spec, steps: int, seed: int, eval_every: int) -> dict:
    from stable_baselines3 import DDPG, TD3
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.noise import NormalActionNoise

    features, task = cfg.features(spec), cfg.task()
    env = TrackingEnv(spec, features, task, seed=seed)
    half = (env.action_space.high - env.action_space.low) / 2
    noise = NormalActionNoise(np.zeros(spec.n_u), 0.1 * half)
    cls = {"td3": TD3, "ddpg": DDPG}[algo]
    model = cls("MlpPolicy", env, policy_kwargs={"net_arch": [400, 300]}, action_noise=noise,
                learning_starts=cfg.prefill_steps, seed=seed, device="cpu", verbose=0)
    limits = limits_for(spec, task)
    sps = np.array(cfg.eval_setpoints, float)
    evals: list[dict] = []
    t0 = time.perf_counter()

    def policy(window: np.ndarray) -> np.ndarray:
        act, _ = model.predict(window.reshape(window.shape[0], -1), deterministic=True)
        return act

    def evaluate() -> dict:
        run = closed_loop_batch(policy, spec, features, cfg.action_kind, sps, steps=cfg.eval_steps,
                                limits=limits, seed=seed)
        return {"step": model.num_timesteps, "time_s": round(time.perf_counter() - t0, 2),
                "worst_oe": float(np.max(run["oe"])), "oe": run["oe"].tolist(),
                "mean_mse": float(np.mean(run["mse"]))}

    class Every(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps % eval_every == 0:
                evals.append(evaluate())
            return True

    model.learn(total_timesteps=steps, callback=Every())
    duration = time.perf_counter() - t0
    final = evaluate()
    best = min(evals + [final], key=lambda e: e["worst_oe"])
    return {"name": f"SB3 {algo.upper()}", "steps": steps, "duration_s": duration, "best": best, "final": final,
            "evals": evals, "episodes": None}


def run_ours(cfg, spec, steps: int, seed: int) -> dict:
    c = replace(cfg, max_steps=steps, minutes=None, episodes=10**9, stop_after_passes=0, seed=seed)
    r = train(c, spec, progress=False)
    return {"name": "neuroctl DDPG", "steps": r.steps, "duration_s": r.duration_s, "best": r.best, "final": r.final,
            "evals": r.evals, "episodes": r.episodes, "first_pass": r.first_pass}


def plot(results: list[dict], path: Path, title: str, target: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.6))
    for r in results:
        ev = r["evals"]
        ax.semilogy([e["step"] for e in ev], [max(e["worst_oe"], 1e-6) for e in ev], ".-", lw=1,
                    label=f"{r['name']} ({r['duration_s'] / 60:.1f} min)")
    ax.axhline(target, color="k", ls="--", lw=0.8, label=f"OE {target}")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("worst OE over the set points")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--plant", default="siso")
    ap.add_argument("--preset", default=None, help="our preset (default: the plant's)")
    ap.add_argument("--steps", type=int, default=40_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--algo", choices=("td3", "ddpg"), default="td3")
    ap.add_argument("--only", choices=("ours", "sb3"), default=None)
    args = ap.parse_args()
    torch.set_num_threads(1)
    spec = load_plant_spec(args.plant)
    cfg = PRESETS[args.preset or args.plant]
    load0 = os.getloadavg()
    results = []
    if args.only != "sb3":
        results.append(run_ours(cfg, spec, args.steps, args.seed))
    if args.only != "ours":
        results.append(run_sb3(args.algo, cfg, spec, args.steps, args.seed, cfg.eval_every))
    tag = f"{args.plant}_{args.algo}_{args.steps // 1000}k_s{args.seed}" + (f"_{args.only}" if args.only else "")
    out = {"plant": args.plant, "steps": args.steps, "seed": args.seed, "eval_setpoints": cfg.eval_setpoints,
           "oe_target": cfg.oe_target, "loadavg_start": load0, "loadavg_end": os.getloadavg(),
           "results": [{k: v for k, v in r.items() if k != "evals"} | {"evals": r["evals"]} for r in results]}
    (ROOT / "bench" / "results").mkdir(parents=True, exist_ok=True)
    jpath = ROOT / "bench" / "results" / f"sb3_vs_ddpg_{tag}.json"
    jpath.write_text(json.dumps(out, indent=1, default=float) + "\n")
    (ROOT / "docs" / "figures").mkdir(parents=True, exist_ok=True)
    plot(results, ROOT / "docs" / "figures" / f"sb3_vs_ddpg_{tag}.png",
         f"{args.plant}: same env, {args.steps} steps, seed {args.seed}", cfg.oe_target)
    print(f"{'':<16}{'steps':>8}{'wall min':>10}{'best worst-OE':>15}{'(at step)':>10}{'final worst-OE':>16}")
    for r in results:
        print(f"{r['name']:<16}{r['steps']:>8}{r['duration_s'] / 60:>10.2f}{r['best']['worst_oe']:>15.4f}"
              f"{r['best']['step']:>10}{r['final']['worst_oe']:>16.4f}")
    print(f"load average start {load0}, end {os.getloadavg()}; wrote {jpath}")


if __name__ == "__main__":
    main()
