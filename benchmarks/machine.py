"""What the benchmarks record about the machine they ran on (for the JSON beside their tables)."""

from __future__ import annotations

import os
import platform
import sys
from typing import Any


def machine_info(load_before: tuple[float, ...], load_after: tuple[float, ...], **extra: Any) -> dict[str, Any]:
    import gymnasium as gym
    import numba
    import numpy as np

    import impact_gym

    return {
        "impact_gym": impact_gym.__version__,
        "cpu_count": os.cpu_count(),
        **extra,
        "load_average_before": load_before,
        "load_average_after": load_after,
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "gymnasium": gym.__version__,
        "numpy": np.__version__,
        "numba": numba.__version__,
        "omp_num_threads": os.environ.get("OMP_NUM_THREADS"),
    }
