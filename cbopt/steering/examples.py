"""The worked examples (Fig 2b's cycle) and their JSON summaries."""

from __future__ import annotations

import json
import math
import pathlib
from collections.abc import Mapping

import numpy as np

from ..system import cb_system
from .feedback import (
    FeedbackResult,
    hold_station,
)
from .shooting import (
    ShootingOptions,
    SteeringResult,
    steer_to_station,
)
from .stations import (
    branch_station,
)

__all__ = [
    "FIG2B",
    "feedback_example",
    "transient_example",
    "write_summary",
]

# ------------------------------------------------------------------ examples
PI = math.pi
FIG2B = ("1>2,2>3,3>1,4>1", (PI / 3, PI / 4, 5 * PI / 12, PI / 6))


def transient_example(hessian: str = "exact") -> SteeringResult:
    """Fig 2b: agent 4 moved from its 60 deg station to the unstable 200 deg one in t = 6.

    Agent 4 starts on its Fig 2b station (alpha_4 = pi/6, 60 deg behind agent 1)
    and is steered with ``|u_4| <= 3`` and arcs and clearances >= 0.2 in 20
    segments; on the way it must get past agent 3 (150 deg behind agent 1).
    """
    system = cb_system(*FIG2B)
    x0 = branch_station(system, 4, alpha=PI / 6).equilibrium.full_state()
    options = ShootingOptions(segments=20, hessian=hessian, method="rk")
    return steer_to_station(
        system, 4, x0, math.radians(200.0), 6.0, u_max=3.0, safety_distance=0.2, options=options
    )


def feedback_example(design: str = "shape", t_final: float = 60.0) -> FeedbackResult:
    """Fig 2b's cycle with agent 4 held 200 deg behind agent 1 (alpha* = 100 deg)."""
    return hold_station(cb_system(*FIG2B), 4, math.radians(200.0), design=design, t_final=t_final)


def write_summary(result: SteeringResult | FeedbackResult, path) -> pathlib.Path:
    """Write ``result.as_dict()`` as JSON (non-finite numbers as strings)."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(_jsonable(result.as_dict()), indent=2) + "\n")
    return path


def _jsonable(obj):
    if isinstance(obj, Mapping):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return str(obj)
    if isinstance(obj, np.generic):
        return _jsonable(obj.item())
    return obj
