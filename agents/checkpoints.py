"""Training checkpoints: the model, the normalisation statistics (``vecnormalize.json``), the metadata and, for
off-policy algorithms, the replay buffer (``replay_buffer.npz``) of a run directory, each written through a
temporary file and a rename, so an interrupted run leaves no torn file and ``--resume DIR`` continues where it
stopped.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from impact_gym.fileio import atomic_replace

from .normalization import JSON_NAME, save_stats


def save_checkpoint(model: Any, venv: Any, out: Path, meta: dict[str, Any], replay: bool) -> None:
    """Model, normalisation, metadata (and replay buffer) into the run directory ``out``, each written atomically."""
    out.mkdir(parents=True, exist_ok=True)
    atomic_replace(out / "model.zip", lambda p: model.save(str(p)))
    atomic_replace(out / JSON_NAME, lambda p: save_stats(venv, p))
    if replay and getattr(model, "replay_buffer", None) is not None:
        from .replay_buffer import NPZ_NAME, save_buffer

        atomic_replace(out / NPZ_NAME, lambda p: save_buffer(model.replay_buffer, p))
    meta = {**meta, "num_timesteps": int(model.num_timesteps)}
    atomic_replace(out / "agent.json", lambda p: p.write_text(json.dumps(meta, indent=2)))
