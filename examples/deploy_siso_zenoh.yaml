# neuroctl deploy file: the SISO plant's DDPG controller over Zenoh.
#
#   neuroctl run --config examples/deploy_siso_zenoh.yaml --check   # validate, start nothing
#   neuroctl run --config examples/deploy_siso_zenoh.yaml           # run until Ctrl-C / SIGTERM
#
# Every key is explained in docs/deploy.md.  Unknown keys are refused.  Relative paths are relative
# to this file.  Times are process seconds; timing.time_scale turns them into wall seconds.

# The ONNX model; its manifest (siso_ddpg.manifest.json) must lie beside it.  The runtime checks
# the model's sha256 and its ONNX graph against the manifest before it starts.
model: ../exported_models/siso_ddpg.onnx

# Required: the plant description the model must have been made for (a shipped name or a YAML
# path).  Checks the manifest's plant name, sample time, sizes and bounds against it.
plant: siso

# Run only a model signed by one of these keys (its MODEL.sig.json, made by `neuroctl sign`): an
# unsigned model, or any change to the ONNX file or its manifest, is refused.  This is the DEMO
# key that signs the shipped models (examples/keys/README.md); a plant lists its own keys.
trust:
  public_keys: [keys/neuroctl-demo.pub]

# How y (measurements), u (inputs), set points and status travel.  Passed as is to the transport
# layer; docs/protocol.md has every key and the wire format.
transport:
  kind: zenoh
  prefix: neuroctl/siso            # keys: neuroctl/siso/y, /u, /setpoint, /status
  mode: client                     # connect to a zenohd router (docs/deploy.md, "Zenoh router")
  connect: [tcp/127.0.0.1:7447]    # the router(s); several devices share one, each its own prefix
  multicast_scouting: false        # plant networks: no discovery by multicast
  # Without a router: mode: peer and listen: [tcp/127.0.0.1:7447] (or this device's plant-network
  # address; never 0.0.0.0); the plant gateway connects here.  Router: neuroctl router.
  # TLS / access control: zenoh_config: FILE.json5; link MAC: auth: {key_file: FILE} (docs/deploy.md)

# Optional input limits, each only tighter than the manifest's (looser is an error).  Enforced at
# one point after the model: the rate limit around the last input, then the bounds.
bounds:
  u_min: [0.0]                     # per input
  u_max: [90.0]
  du_max: [20.0]                   # largest move per sample

# Set points an operator may send.  Outside [min, max] -> rejected and counted in the status.
setpoint:
  min: [0.0]                       # per output; default: the plant's output range
  max: [10.0]
  max_rate: [1.0]                  # the set point in force ramps at most 1 unit per second
  initial: [0.0]                   # in force until the first set-point message (optional)

# When the model cannot be trusted: NaN output, invalid or stale measurements.
fallback:
  mode: hold                       # hold the last input; or 'safe' together with safe_u: [...]
  stale_timeout_s: 3.0             # no measurement for 3 s -> fallback, 'stale' in the status

timing:
  mode: periodic                   # a tick every ts on the wall clock; 'lockstep' for SIL
  ts: 1.0                          # must equal the manifest's sample time (and the plant's)
  time_scale: 1.0                  # wall seconds per process second (0.001: 1 ms per sample)
  # max_steps: 1000                # stop after this many steps (default: run until stopped)

# The input the actuator holds when the controller starts; the first move is rate-limited from it.
initial_u: [0.0]

status:
  period_s: 5.0                    # publish a status record every 5 s (0: only at the end)

# The gate: the model needs a passing certificate for this plant beside it
# (siso_ddpg.certificate.json, from 'neuroctl certify'; docs/certify.md).  This is the default;
# 'required: false' runs without one and says so at every start.
certify:
  required: true
