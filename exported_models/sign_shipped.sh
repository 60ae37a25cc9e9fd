#!/usr/bin/env bash
# Re-sign every shipped model with the DEMO key (examples/keys/README.md says why it is public).
# Run after anything changes a shipped .onnx file or manifest: `make sign-models`.
set -euo pipefail
cd "$(dirname "$0")/.."
NEUROCTL=${NEUROCTL:-neuroctl}
"$NEUROCTL" sign exported_models/*.onnx --key examples/keys/neuroctl-demo.key --signer "neuroctl demo key (not for plants)"
"$NEUROCTL" sign exported_models/*.onnx --verify examples/keys/neuroctl-demo.pub
