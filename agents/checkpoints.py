"""Training checkpoints: the model, the normalisation statistics (``vecnormalize.json``), the metadata and, for
off-policy algorithms, the replay buffer (``replay_buffer.npz``) of a run directory, each written through a
temporary file and a rename, so an interrupted run leaves no torn file and ``--resume DIR`` continues where it
stopped.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from .normalization import JSON_NAME, save_stats


def _atomic_write(path: Path, write) -> None:
    tmp = path.with_name(path.name + ".tmp")
    write(tmp)
    os.replace(tmp, path)


def save_run(model: Any, venv: Any, out: Path, meta: dict[str, Any], replay: bool) -> None:
    """Model, normalisation, metadata (and replay buffer) into ``out``, each written atomically."""
    out.mkdir(parents=True, exist_ok=True)
    # SB3 appends ".zip" unless the name ends with it, so the temporary name keeps the suffix.
    tmp_model = out / "model.tmp.zip"
    model.save(str(tmp_model))
    os.replace(tmp_model, out / "model.zip")
    _atomic_write(out / JSON_NAME, lambda p: save_stats(venv, p))
    if replay and getattr(model, "replay_buffer", None) is not None:
        from .replay_buffer import NPZ_NAME, save_buffer

        # np.savez appends ".npz" to a path without it: the temporary name keeps the suffix.
        tmp = out / "replay_buffer.tmp.npz"
        save_buffer(model.replay_buffer, tmp)
        os.replace(tmp, out / NPZ_NAME)
    meta = {**meta, "num_timesteps": int(model.num_timesteps)}
    _atomic_write(out / "agent.json", lambda p: p.write_text(json.dumps(meta, indent=2)))
