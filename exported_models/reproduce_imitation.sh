#!/usr/bin/env bash
# Rebuild the three shipped paper-machine imitation models from scratch (docs/imitation.md):
#   1. three closed-loop data sets of the MPC teacher, 100,000 samples each, into data/ (git-ignored);
#   2. LSTMSNN, NN-only and LSTM-only trained on all three, exported with their manifests and
#      loss curves to exported_models/.
# Everything is seeded: the data sets are byte-identical on every run (their sha256 is recorded in
# each manifest), and training uses seed 0 on one CPU thread.
#
#   bash exported_models/reproduce_imitation.sh            (or: make models-imitation)
#   NEUROCTL=".venv/bin/python -m neuroctl" bash exported_models/reproduce_imitation.sh
set -euo pipefail
cd "$(dirname "$0")/.."

if [[ -z "${NEUROCTL:-}" ]]; then
    if command -v neuroctl >/dev/null 2>&1; then NEUROCTL=neuroctl; else NEUROCTL=".venv/bin/python -m neuroctl"; fi
fi
DATA=(data/pm_jump.npz data/pm_sine.npz data/pm_sine_and_jump.npz)

start=$(date +%s)
seed=1
for profile in jump sine sine_and_jump; do
    $NEUROCTL mpc-data --plant paper_machine --profile "$profile" --samples 100000 --seed "$seed" \
        --out "data/pm_${profile}.npz" --quiet
    seed=$((seed + 1))
done
data_done=$(date +%s)

for arch in lstmsnn nn lstm; do
    $NEUROCTL train imitation --arch "$arch" --plant paper_machine --data "${DATA[@]}" \
        --out "exported_models/paper_machine_${arch}.onnx" --seed 0
done
end=$(date +%s)
echo "data sets: $((data_done - start)) s, training of the three models: $((end - data_done)) s"
