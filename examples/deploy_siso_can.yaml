# neuroctl deploy file: the SISO plant's DDPG controller over CAN (SocketCAN).
#
#   sudo ip link set can0 up type can bitrate 500000 dbitrate 2000000 fd on   # CAN FD
#   neuroctl run --config examples/deploy_siso_can.yaml --check
#   neuroctl run --config examples/deploy_siso_can.yaml
#
# Every key is explained in docs/deploy.md (the transport keys and frame layout in
# docs/protocol.md).  Unknown keys are refused.  Relative paths are relative to this file.

# The ONNX model; siso_ddpg.manifest.json must lie beside it (sha256 and graph are checked).
model: ../exported_models/siso_ddpg.onnx

# Required: refuse a model made for another plant (name, ts, sizes, bounds).
plant: siso

# Run only a model signed by one of these keys (its MODEL.sig.json, made by `neuroctl sign`): an
# unsigned model, or any change to the ONNX file or its manifest, is refused.  This is the DEMO
# key that signs the shipped models (examples/keys/README.md); a plant lists its own keys.
trust:
  public_keys: [keys/neuroctl-demo.pub]

# The CAN bus: passed as is to the transport layer.
transport:
  kind: can
  interface: socketcan             # python-can interface; 'virtual' for a test without hardware
  channel: can0
  node_id: 1                       # frame IDs = the DBC's IDs + 16 * node_id: up to 64 loops per bus
  # bitrate: 500000                # only where the interface sets it (not for socketcan)
  # data_bitrate: 2000000          # CAN FD data phase
  # bitrate_switch: true

# Tighter input limits than the manifest's (optional; looser is an error).
bounds:
  du_max: [10.0]                   # at most 10 units of input per sample

setpoint:
  min: [0.0]
  max: [10.0]
  max_rate: [0.5]                  # ramp set-point steps at 0.5 units per second

fallback:
  mode: safe                       # on NaN output or stale measurements go to safe_u ...
  safe_u: [0.0]                    # ... at the rate limit
  stale_timeout_s: 3.0

timing:
  mode: periodic
  ts: 1.0
  time_scale: 1.0

initial_u: [0.0]

status:
  period_s: 1.0

# The gate: the model needs a passing certificate for this plant beside it
# (siso_ddpg.certificate.json, from 'neuroctl certify'; docs/certify.md).  This is the default;
# 'required: false' runs without one and says so at every start.
certify:
  required: true
