# neuroctl deploy file: the SISO plant's DDPG controller over classic CAN (8-byte frames), for
# adapters and PLCs without CAN FD, here a PEAK PCAN-USB; docs/protocol.md, "Classic CAN".
#
#   neuroctl run --config examples/deploy_siso_can_classic.yaml --check
#   neuroctl run --config examples/deploy_siso_can_classic.yaml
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
  fd: false                        # classic CAN: every frame in 8-byte pieces (runtime/neuroctl_classic.dbc)
  interface: pcan                  # any python-can interface; leave out to use python-can's own
  channel: PCAN_USBBUS1            #   configuration (CAN_INTERFACE, ~/.canrc, /etc/can.conf)
  bitrate: 500000                  # pcan sets the bit rate itself (socketcan: 'ip link' does)
  node_id: 1                       # frame IDs = the classic DBC's IDs + 0x20 * node_id: nodes 0..23
  # options: {}                    # further can.Bus keywords, passed as they are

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
