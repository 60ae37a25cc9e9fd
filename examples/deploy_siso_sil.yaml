# neuroctl deploy file: the SISO plant's DDPG controller against the simulated plant on this machine,
# ten times faster than real time, with a status record every sample for 'neuroctl monitor'.
#
#   neuroctl run --config examples/deploy_siso_sil.yaml &
#   neuroctl sim --plant siso --transport zenoh --prefix neuroctl/siso --realtime --time-scale 0.1 &
#   neuroctl monitor --config examples/deploy_siso_sil.yaml          # then open http://127.0.0.1:8050/
#
# Every key is explained in docs/deploy.md; docs/monitor.md shows the page.

model: ../exported_models/siso_ddpg.onnx
plant: siso
trust:
  public_keys: [keys/neuroctl-demo.pub]   # the DEMO key that signs the shipped models (keys/README.md)

transport:
  kind: zenoh
  prefix: neuroctl/siso
  mode: peer
  listen: [tcp/127.0.0.1:7447]     # the controller is the hub: the plant and the monitor connect here

bounds:
  u_min: [0.0]
  u_max: [90.0]
  du_max: [20.0]                   # largest move per sample

setpoint:
  min: [0.0]
  max: [10.0]
  max_rate: [0.5]                  # an operator's step becomes a ramp of 0.5 units per second
  initial: [2.0]

fallback:
  mode: hold
  stale_timeout_s: 3.0

timing:
  mode: periodic
  ts: 1.0
  time_scale: 0.1                  # 0.1 wall seconds per plant second; sim --time-scale must match

initial_u: [0.0]

status:
  period_s: 1.0                    # one status record per sample: every sample on the monitor's trends
