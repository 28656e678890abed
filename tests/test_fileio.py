"""impact_gym.fileio.atomic_replace: a path-taking writer's file appears whole or not at all."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from impact_gym.fileio import atomic_replace


def test_the_writer_gets_a_temporary_path_with_the_target_suffix(tmp_path: Path) -> None:
    seen = []

    def write(p: Path) -> None:
        seen.append(p)
        np.savez(p, x=np.arange(3))  # np.savez appends .npz to a path without it

    target = tmp_path / "sub" / "buffer.npz"
    atomic_replace(target, write)
    assert seen[0].parent == target.parent and seen[0].suffix == ".npz" and seen[0] != target
    with np.load(target) as z:
        assert z["x"].tolist() == [0, 1, 2]
    assert sorted(p.name for p in target.parent.iterdir()) == ["buffer.npz"]


def test_a_failing_writer_leaves_the_old_file(tmp_path: Path) -> None:
    target = tmp_path / "agent.json"
    target.write_text("old")

    def write(p: Path) -> None:
        p.write_text("half")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic_replace(target, write)
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["agent.json"]
