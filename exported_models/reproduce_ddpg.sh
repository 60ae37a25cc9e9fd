#!/usr/bin/env bash
# Rebuild the two shipped DDPG models from scratch (docs/ddpg.md) and evaluate them with the
# goal commands.  Each training run stops by itself (10 consecutive passing evaluations, or the
# preset's wall-clock limit: 10 min for siso, 15 min for distillation) and writes, beside the
# model, NAME.train.jsonl (per episode and per evaluation) and NAME.learning_curve.png.
#
#   bash exported_models/reproduce_ddpg.sh            (or: make models-ddpg)
#
# Seeded, one CPU thread.  On a machine shared with other work the wall-clock limit can cut a run
# earlier in steps than here, so the result is reproducible in steps, not always in time.
set -euo pipefail
cd "$(dirname "$0")/.."

if [[ -z "${NEUROCTL:-}" ]]; then
    if command -v neuroctl >/dev/null 2>&1; then NEUROCTL=neuroctl; else NEUROCTL=".venv/bin/python -m neuroctl"; fi
fi

$NEUROCTL train ddpg --plant siso --preset siso --seed 0 --out exported_models/siso_ddpg.onnx
$NEUROCTL train ddpg --plant distillation --preset distillation --seed 0 --out exported_models/distillation_ddpg.onnx

$NEUROCTL eval --plant siso --model exported_models/siso_ddpg.onnx \
    --setpoint 0.5 1 2 2.5 3 4 5 6 7 8 9 9.5 --steps 1000
$NEUROCTL eval --plant distillation --model exported_models/distillation_ddpg.onnx \
    --setpoint 1,1 2.5,2 3,3 4,4.5 --steps 1000
