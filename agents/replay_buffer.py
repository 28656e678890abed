"""An off-policy run's replay buffer as arrays (``replay_buffer.npz``) instead of SB3's pickle.

SB3 pickles the whole ``ReplayBuffer`` object; a resumed run (``--resume DIR``) would unpickle it. The buffer
is data: its arrays (observations, next observations, actions, rewards, dones, timeouts) and its position are
saved with ``np.savez`` and read back with ``allow_pickle=False`` into the buffer the resumed model built from
its own settings, after checking every array's shape and dtype against it. A ``replay_buffer.pkl`` of an older
run is loaded only with ``trust_model`` (``impact_gym.agents.trust``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .trust import refuse_pickle, warn_trusted

NPZ_NAME = "replay_buffer.npz"
PICKLE_NAME = "replay_buffer.pkl"
_ARRAYS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")


def save_buffer(buffer: Any, path: str | Path) -> None:
    """The buffer's arrays into ``path`` (an open file or a path ending in ``.npz``)."""
    arrays = {k: getattr(buffer, k) for k in _ARRAYS if getattr(buffer, k, None) is not None}
    np.savez(path, pos=np.int64(buffer.pos), full=np.bool_(buffer.full), **arrays)


def load_buffer(model: Any, run_dir: str | Path, trust_model: bool = False) -> bool:
    """Fill ``model.replay_buffer`` from ``run_dir`` (npz, or with trust the pickle); ``False`` when neither is
    there."""
    run_dir = Path(run_dir)
    path = run_dir / NPZ_NAME
    if not path.is_file():
        if not (run_dir / PICKLE_NAME).is_file():
            return False
        if not trust_model:
            raise refuse_pickle(run_dir / PICKLE_NAME, "a replay buffer")
        warn_trusted(run_dir / PICKLE_NAME, "the replay buffer")
        model.load_replay_buffer(str(run_dir / PICKLE_NAME))
        return True
    buffer = model.replay_buffer
    try:
        with np.load(path, allow_pickle=False) as npz:
            for key in _ARRAYS:
                mine = getattr(buffer, key, None)
                if mine is None:
                    continue
                saved = npz[key]
                if saved.shape != mine.shape or saved.dtype != mine.dtype:
                    raise ValueError(f"{path}: {key} of shape {saved.shape} and dtype {saved.dtype}, the model's "
                                     f"buffer has {mine.shape} {mine.dtype}")
                mine[...] = saved
            pos, full = int(npz["pos"]), bool(npz["full"])
    except (OSError, KeyError, EOFError) as exc:
        raise ValueError(f"{path}: not a readable replay buffer ({type(exc).__name__}: {exc})") from None
    if not 0 <= pos < buffer.buffer_size:
        raise ValueError(f"{path}: pos must be in [0, {buffer.buffer_size}), got {pos}")
    buffer.pos, buffer.full = pos, full
    return True
