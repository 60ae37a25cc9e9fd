"""neuroctl.trainer: the workstation side (MPC teacher, imitation, DDPG, ONNX export).

Importing it registers the tracking task with gymnasium, where gymnasium is installed, so
``gymnasium.make("neuroctl/Tracking-v0", plant="siso")`` works (``trainer.env.make_tracking_env``
builds it; the env module itself loads only when an env is made).
"""

ENV_ID = "neuroctl/Tracking-v0"


def _register_env() -> None:
    try:
        import gymnasium
    except ModuleNotFoundError:  # the runtime and sim extras have no gymnasium
        return
    if ENV_ID not in gymnasium.envs.registry:
        gymnasium.register(id=ENV_ID, entry_point="neuroctl.trainer.env:make_tracking_env")


_register_env()
