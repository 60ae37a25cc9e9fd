"""Why the loop is in fallback: one list of reasons for the core, the loop, the status record and the wire.

    model_nonfinite       the model's output is not finite (the core)
    invalid_measurement   the measurement is malformed or not finite (the core)
    no_measurement        no measurement since start, and not yet stale (the loop)
    no_setpoint           no valid set point yet (the core and the loop)
    stale                 no fresh measurement within the stale timeout (the loop)

``REASON_CODES`` are the ``FallbackReason`` values of the CAN status frame (docs/protocol.md,
runtime/neuroctl.dbc): 0 while not in fallback, ``OTHER_REASON_CODE`` for a reason not listed.
"""

from __future__ import annotations

MODEL_NONFINITE = "model_nonfinite"
INVALID_MEASUREMENT = "invalid_measurement"
NO_MEASUREMENT = "no_measurement"
NO_SETPOINT = "no_setpoint"
STALE = "stale"
REASONS = (MODEL_NONFINITE, INVALID_MEASUREMENT, NO_MEASUREMENT, NO_SETPOINT, STALE)

REASON_CODES: dict[str | None, int] = {None: 0, **{r: i for i, r in enumerate(REASONS, start=1)}}
REASON_NAMES: dict[int, str | None] = {code: name for name, code in REASON_CODES.items()}
OTHER_REASON_CODE = 255
