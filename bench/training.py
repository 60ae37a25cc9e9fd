"""Training cost of the shipped models, read from what their trainings recorded (no training here).

Imitation: the manifest's ``training.duration_s`` (the whole command: loading, fitting, export,
parity check), epochs run and best epoch.  DDPG: the ``*.train.jsonl`` log's first evaluation that
met the goal (``first_pass``: environment steps and wall seconds to the goal) and the whole run.
"""

from __future__ import annotations

import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "exported_models"


def _ddpg_log(path: Path) -> dict:
    end = None
    for line in path.read_text().splitlines():
        try:
            rec = json.loads(line)
        except ValueError:
            continue
        if isinstance(rec, dict) and rec.get("type") == "end":
            end = rec
    if end is None:
        return {"log": path.name, "finished": False}
    first = end.get("first_pass") or {}
    return {"log": path.name, "finished": True, "stop": end.get("stop"), "env_steps": end.get("steps"),
            "wall_s": round(float(end.get("duration_s") or 0.0), 1),
            "steps_to_goal": first.get("step"), "wall_s_to_goal": first.get("time_s")}


def run(quick: bool = False, folder: Path = ROOT) -> dict:
    out = {}
    for mpath in sorted(folder.glob("*.manifest.json")):
        try:
            m = json.loads(mpath.read_text())
        except ValueError:
            continue
        tr = m.get("training") or {}
        name = mpath.name[: -len(".manifest.json")]
        row = {"algorithm": tr.get("algorithm"), "arch": tr.get("arch"), "duration_s": tr.get("duration_s"),
               "command": tr.get("command")}
        metrics = tr.get("metrics") or {}
        if tr.get("algorithm") == "imitation":
            row.update(epochs_run=metrics.get("epochs_run"), best_epoch=metrics.get("best_epoch"),
                       train_windows=metrics.get("train_windows"))
        log = mpath.with_name(name + ".train.jsonl")
        if log.exists():
            row.update(_ddpg_log(log))
        out[name] = row
    return out
