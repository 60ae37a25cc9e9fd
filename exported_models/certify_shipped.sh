#!/usr/bin/env bash
# Certificates of the shipped models: 'neuroctl run' refuses a model without a passing one for its
# plant.  The default scenario matrix, base seed 0: a rerun gives the same figures.  A failing
# certificate (exit status 1) is written and kept: it names the scenarios the model fails, and the
# gate refuses that model.  Signed with the demo signing key the examples trust, where it exists.
#
#   bash exported_models/certify_shipped.sh        (or: make certificates)
#
# Re-run it whenever a shipped ONNX file, manifest or plant description changes: the certificate
# records their sha256.
set -euo pipefail
cd "$(dirname "$0")/.."
NEUROCTL=${NEUROCTL:-neuroctl}
KEY=${SIGNING_KEY:-examples/keys/neuroctl-demo.key}
sign=()
if [ -f "$KEY" ]; then sign=(--signing-key "$KEY"); fi
mkdir -p out/certify
for pair in siso:siso_ddpg distillation:distillation_ddpg paper_machine:paper_machine_lstmsnn \
            paper_machine:paper_machine_nn paper_machine:paper_machine_lstm; do
  plant=${pair%%:*}
  model=${pair#*:}
  status=0
  "$NEUROCTL" certify --plant "$plant" --model "exported_models/$model.onnx" --seed 0 --workers "${WORKERS:-2}" \
    --report "out/certify/$model" "${sign[@]}" || status=$?
  if [ "$status" -gt 1 ]; then exit "$status"; fi
done
