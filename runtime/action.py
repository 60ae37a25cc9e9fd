"""What a model's output means: the manifest's ``action.kind``.

    absolute    the output is the input u[k] itself
    increment   the output is a move: u[k] = u[k-1] + output

Either way the command then goes through the limit rule (``runtime.limits``), so an increment
model can never move faster than du_max.  The exporter writes one of these kinds, the runtime
reads it, and the trainers' environment interprets its actions with ``command``.
"""

from __future__ import annotations

import numpy as np

ABSOLUTE = "absolute"
INCREMENT = "increment"
ACTION_KINDS = (ABSOLUTE, INCREMENT)


def check_action_kind(kind: str) -> str:
    if kind not in ACTION_KINDS:
        raise ValueError(f"action kind must be one of {', '.join(ACTION_KINDS)}, got {kind!r}")
    return kind


def command(output: np.ndarray, u_prev: np.ndarray, kind: str) -> np.ndarray:
    """The command a model's output stands for, before the limit rule."""
    return u_prev + output if kind == INCREMENT else output
