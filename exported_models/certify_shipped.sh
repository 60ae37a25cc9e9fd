#!/usr/bin/env bash
# Certificates of the shipped models: 'neuroctl run' refuses a model without a passing one for its
# plant.  The default scenario matrix, base seed 0: a rerun gives the same figures.  A failing
# certificate (exit status 1) is written and kept: it names the scenarios the model fails, and the
# gate refuses that model.  Signed with the demo signing key the examples trust, where it exists.
#
#   bash exported_models/certify_shipped.sh        (or: make certificates)
#   REPORTS=1 bash exported_models/certify_shipped.sh   also writes out/certify/NAME/report.md
#
# Re-run it whenever a shipped ONNX file, manifest or plant description changes: the certificate
# records their sha256.
set -euo pipefail
cd "$(dirname "$0")/.."
NEUROCTL=${NEUROCTL:-neuroctl}
KEY=${SIGNING_KEY:-examples/keys/neuroctl-demo.key}
sign=()
if [ -f "$KEY" ]; then sign=(--signing-key "$KEY"); fi
report=()
for pair in siso:siso_ddpg distillation:distillation_ddpg paper_machine:paper_machine_lstmsnn \
            paper_machine:paper_machine_nn paper_machine:paper_machine_lstm; do
  plant=${pair%%:*}
  model=${pair#*:}
  if [ -n "${REPORTS:-}" ]; then report=(--report "out/certify/$model"); fi
  stamp=$(mktemp)
  status=0
  "$NEUROCTL" certify --plant "$plant" --model "exported_models/$model.onnx" --seed 0 --workers "${WORKERS:-2}" \
    ${report[@]+"${report[@]}"} ${sign[@]+"${sign[@]}"} || status=$?
  # 1 is a failing certificate only if one was written (a crash exits 1 too)
  if [ "$status" -gt 1 ] || [ ! "exported_models/$model.certificate.json" -nt "$stamp" ]; then
    echo "certify_shipped.sh: $model: neuroctl certify failed (exit $status) without writing a certificate" >&2
    rm -f "$stamp"
    exit 2
  fi
  rm -f "$stamp"
done
