"""The env's action: the valve opening as a number ``a`` in [-1, 1], ``A_v = (a + 1) / 2 * A_max`` [m^2].

Every map between an action and a valve area (the envs, the controllers' ``predict``, the agents' valve maps and
features) goes through these three functions.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def action_to_area(action: Any, valve_area_max_m2: float) -> Any:
    """``A_v = (a + 1) / 2 * A_max`` [m^2] (arrays or numbers)."""
    return (action + 1.0) * 0.5 * valve_area_max_m2


def fraction_to_action(fraction: Any) -> Any:
    """The action of an opening given as a fraction of ``A_max`` (in [0, 1]): ``2 f - 1``."""
    return 2.0 * fraction - 1.0


def area_to_action(area_m2: Any, valve_area_max_m2: float) -> Any:
    """The action of a valve area [m^2], the area clipped to ``[0, A_max]`` first (the inverse of
    ``action_to_area`` within the range)."""
    fraction = area_m2 / valve_area_max_m2
    if isinstance(fraction, float):  # one decision of a controller: plain floats, no array machinery per call
        return fraction_to_action(min(max(fraction, 0.0), 1.0))
    return fraction_to_action(np.clip(fraction, 0.0, 1.0))
