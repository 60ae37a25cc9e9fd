"""What each deviation from the paper's DDPG is worth: the preset with one change undone at a time.

Each variant trains for the same number of environment steps (not minutes: the machine is shared,
so step counts compare fairly where wall time does not) with the same seed, and is judged the way
the shipped models are: the greedy target actor from rest on the preset's set points every
``eval_every`` steps.  Reported: the step of the first passing evaluation (worst OE <= 0.02), the
share of evaluations passed after it, the best and the last worst-OE.

    .venv/bin/python bench/ddpg_ablations.py --plant siso --steps 30000 --seed 0
    .venv/bin/python bench/ddpg_ablations.py --plant distillation --steps 20000 --only absolute_like_siso

appends to bench/results/ddpg_ablations.json (one record per plant, variant and seed).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from dataclasses import replace
from pathlib import Path

import torch
from neuroctl.runtime.plant_spec import load_plant_spec
from neuroctl.trainer.ddpg import PAPER, PRESETS, train

ROOT = Path(__file__).resolve().parents[1]

# name -> overrides of the plant's preset (strings, as `neuroctl train ddpg --set` takes them)
VARIANTS: dict[str, dict[str, dict[str, str]]] = {
    "siso": {
        "preset": {},
        "paper_defaults": {k: str(getattr(PAPER, k)) for k in
                           ("batch_norm", "ou_sigma_final", "error_scale", "invert", "critic_lr")},
        "with_batch_norm": {"batch_norm": "true"},
        "no_sigma_decay": {"ou_sigma_final": "0.3"},
        "error_scale_1": {"error_scale": "1"},
        "full_inversion": {"invert": "full"},
        "critic_lr_1e-4": {"critic_lr": "1e-4"},
        "online_actor_eval": {"eval_policy": "online"},
        "increment_bias_free": {"action_kind": "increment", "du_limit": "100",
                                "signals": '["y", "y_sp", "u_prev", "e"]', "window": "2", "actor_signals": '["e"]',
                                "actor_bias": "false"},
    },
    "distillation": {
        "preset": {},
        "absolute_like_siso": {"action_kind": "absolute", "du_limit": "none", "signals": '["y", "e"]', "window": "1",
                               "actor_signals": "none", "decouple": "false", "actor_bias": "true",
                               "episode_steps": "200", "gamma": "0.95"},
        "absolute_e_int": {"action_kind": "absolute", "du_limit": "none", "signals": '["y", "e", "e_int"]',
                           "window": "1", "e_int_limit": "100", "actor_signals": "none", "decouple": "false",
                           "actor_bias": "true", "episode_steps": "200"},
        "no_decoupler": {"decouple": "false"},
        "with_biases": {"actor_bias": "true", "actor_signals": "none"},
        "episode_200": {"episode_steps": "200"},
        "gamma_0.99": {"gamma": "0.99"},
    },
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--plant", default="siso", choices=tuple(VARIANTS))
    ap.add_argument("--steps", type=int, default=30_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--only", nargs="*", default=None, help="variant names (default: all)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    spec = load_plant_spec(args.plant)
    path = ROOT / "bench" / "results" / "ddpg_ablations.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    for name, over in VARIANTS[args.plant].items():
        if args.only and name not in args.only:
            continue
        cfg = replace(PRESETS[args.plant].override(over), max_steps=args.steps, minutes=None, episodes=10**9,
                      stop_after_passes=0, seed=args.seed)
        t0 = time.perf_counter()
        r = train(cfg, spec, progress=False)
        fp = r.first_pass
        after = [e for e in r.evals if fp and e["step"] >= fp["step"]]
        rec = {"plant": args.plant, "variant": name, "overrides": over, "seed": args.seed, "steps": r.steps,
               "episodes": r.episodes, "wall_s": round(time.perf_counter() - t0, 1), "loadavg": os.getloadavg(),
               "first_pass_step": fp["step"] if fp else None,
               "passed_after_first": f"{sum(e['passed'] for e in after)}/{len(after)}" if after else "0/0",
               "best_worst_oe": r.best["worst_oe"], "best_step": r.best["step"],
               "final_worst_oe": r.final["worst_oe"], "final_oe": r.final["oe"],
               "worst_oe_per_eval": [round(e["worst_oe"], 5) for e in r.evals]}
        print(json.dumps({k: rec[k] for k in ("variant", "seed", "first_pass_step", "passed_after_first",
                                              "best_worst_oe", "final_worst_oe", "wall_s")}), flush=True)
        # Re-read before writing: several runs of this script may append concurrently.
        data = json.loads(path.read_text()) if path.exists() else []
        data = [d for d in data if (d["plant"], d["variant"], d["seed"], d["steps"]) !=
                (args.plant, name, args.seed, r.steps)] + [rec]
        path.write_text(json.dumps(data, indent=1) + "\n")


if __name__ == "__main__":
    main()
