"""What the monitor knows about the loop beside its status records: signal names, units, limits.

From a deploy file it knows everything (names and units from its plant description, else from
the model's manifest; bounds, rate limit and set-point limits as the controller enforces them).
With transport options only, the controller's status record fills in the sample time and the
limits (``ts``, ``limits``) and ``--plant`` the names and units; what nobody says stays unknown
(the page then draws no bound and leaves the check to the controller).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from neuroctl.runtime.deploy import DeployConfig, SetpointLimits
    from neuroctl.runtime.plant_spec import PlantSpec

LIMIT_KEYS = ("u_min", "u_max", "du_max", "setpoint_min", "setpoint_max", "setpoint_max_rate")


@dataclass
class LoopInfo:
    source: str                                  # where names and limits came from, for the page
    inputs: list[str] = field(default_factory=list)
    outputs: list[str] = field(default_factory=list)
    input_units: list[str] = field(default_factory=list)
    output_units: list[str] = field(default_factory=list)
    ts: float | None = None
    limits: dict[str, list[float | None]] | None = None   # LIMIT_KEYS; a null rate: not ramped
    limits_from_file: bool = False
    plant: str | None = None
    model: str | None = None
    transport: str = ""

    @classmethod
    def from_deploy(cls, cfg: DeployConfig, transport: str) -> LoopInfo:
        m, plant = cfg.manifest, cfg.plant
        info = cls(source=str(cfg.path), ts=cfg.timing.ts, limits_from_file=True, model=m.name,
                   plant=plant.name if plant else m.plant_name, transport=transport)
        info.inputs = list(plant.inputs if plant else m.inputs or ())
        info.outputs = list(plant.outputs if plant else m.outputs or ())
        if plant is not None:
            info.input_units, info.output_units = list(plant.input_units), list(plant.output_units)
        sp, lim = cfg.setpoint, cfg.limits
        info.limits = {"u_min": lim.u_min.tolist(), "u_max": lim.u_max.tolist(), "du_max": lim.du_max.tolist(),
                       "setpoint_min": sp.y_min.tolist(), "setpoint_max": sp.y_max.tolist(),
                       "setpoint_max_rate": [r if math.isfinite(r) else None for r in sp.max_rate.tolist()]}
        info.fill_defaults(cfg.n_u, cfg.n_y)
        return info

    @classmethod
    def from_plant(cls, plant: PlantSpec | None, transport: str) -> LoopInfo:
        info = cls(source="status records" + (f" and plant '{plant.name}'" if plant else ""), transport=transport)
        if plant is not None:
            info.plant, info.ts = plant.name, plant.ts
            info.inputs, info.outputs = list(plant.inputs), list(plant.outputs)
            info.input_units, info.output_units = list(plant.input_units), list(plant.output_units)
        return info

    def fill_defaults(self, n_u: int, n_y: int) -> None:
        """Names u1.. / y1.. and empty units wherever nobody gave them."""
        if len(self.inputs) != n_u:
            self.inputs = [f"u{j + 1}" for j in range(n_u)]
        if len(self.outputs) != n_y:
            self.outputs = [f"y{i + 1}" for i in range(n_y)]
        if len(self.input_units) != n_u:
            self.input_units = [""] * n_u
        if len(self.output_units) != n_y:
            self.output_units = [""] * n_y

    def learn(self, record: dict[str, Any]) -> bool:
        """Take the sample time, limits and sizes from a status record where no file gave them.

        True when something changed (the page then redraws its frame).
        """
        before = (self.ts, self.limits, len(self.inputs), len(self.outputs), self.model)
        ts = record.get("ts")
        if self.ts is None and _number(ts) and ts > 0:
            self.ts = float(ts)
        limits = record.get("limits")
        if not self.limits_from_file and isinstance(limits, dict):
            got = {k: limits.get(k) for k in LIMIT_KEYS}
            if all(_vector(v, nulls=k == "setpoint_max_rate") for k, v in got.items()):
                self.limits = got
        if isinstance(record.get("model"), str):
            self.model = record["model"]
        u, y = record.get("u"), record.get("y")
        n_u = len(u) if _vector(u) else len(self.inputs)
        n_y = len(y) if _vector(y) else len(self.outputs)
        self.fill_defaults(n_u, n_y)
        return before != (self.ts, self.limits, len(self.inputs), len(self.outputs), self.model)

    def setpoint_limits(self) -> SetpointLimits | None:
        """The set-point rule in force as the loop's own type, or None while unknown."""
        if self.limits is None:
            return None
        import numpy as np

        from neuroctl.runtime.deploy import SetpointLimits

        rate = [math.inf if r is None else r for r in self.limits["setpoint_max_rate"]]
        return SetpointLimits(np.array(self.limits["setpoint_min"], float),
                              np.array(self.limits["setpoint_max"], float), np.array(rate, float))

    def as_dict(self) -> dict[str, Any]:
        return {"source": self.source, "plant": self.plant, "model": self.model, "transport": self.transport,
                "ts": self.ts, "inputs": self.inputs, "outputs": self.outputs, "input_units": self.input_units,
                "output_units": self.output_units, "limits": self.limits}


def _number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _vector(v: Any, nulls: bool = False) -> bool:
    return isinstance(v, list) and bool(v) and all((nulls and x is None) or _number(x) for x in v)
