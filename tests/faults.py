"""Simulated kills at a chosen file operation, for ``tests/test_file_edges.py`` and ``benchmarks/fault_attacks.py``.

``run_killed(mode, k, argv)`` runs ``impact-gym argv`` in a forked child that dies with ``os._exit(137)`` (no
``finally``, no flush, no clean-up: what ``kill -9`` leaves) at its ``k``-th file operation of kind ``mode``:

- ``replace``: just before the k-th ``os.replace`` (every atomic write's rename: journal header, npz, JSON,
  CSV, figures, markdown);
- ``unlink``: just before the k-th ``os.unlink`` (the journal's and the lock's removal);
- ``journal``: just after the k-th journal line is written (flushed);
- ``torn``: in the middle of the k-th journal line (half of it written and fsynced).

Returns ``True`` if the child died there, ``False`` if it finished first (fewer than ``k`` such operations).
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path

MODES = ("replace", "unlink", "journal", "torn")
KILLED = 137


def _arm(mode: str, k: int) -> None:
    from impact_gym.baselines import journal as journal_mod

    count = [0]
    if mode in ("replace", "unlink"):
        real = getattr(os, mode)

        def dying(*a, **kw):
            count[0] += 1
            if count[0] == k:
                os._exit(KILLED)
            return real(*a, **kw)

        setattr(os, mode, dying)
        return
    real_append = journal_mod.EvalJournal._append

    def append(self, obj):
        count[0] += 1
        if mode == "torn" and count[0] == k:
            line = journal_mod.journal_line(obj)
            self._fh.write(line[: len(line) // 2])
            self._fh.flush()
            os.fsync(self._fh.fileno())
            os._exit(KILLED)
        real_append(self, obj)
        if mode == "journal" and count[0] == k:
            os._exit(KILLED)

    journal_mod.EvalJournal._append = append


def run_killed(mode: str, k: int, argv: Sequence[str]) -> bool:
    """``impact-gym argv`` in a child killed at its ``k``-th ``mode`` operation (module docstring)."""
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    pid = os.fork()
    if pid == 0:  # the child: never returns
        status = 1
        try:
            import contextlib
            import io

            from impact_gym.baselines.cli import main

            _arm(mode, k)
            with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
                status = main(list(argv))
        finally:
            os._exit(status)
    _, status = os.waitpid(pid, 0)
    return os.WEXITSTATUS(status) == KILLED


def comparable_records(path: os.PathLike) -> dict[tuple, dict]:
    """A run file's records keyed by (controller, scenario name, seed), without the wall-time field."""
    with open(path) as fh:
        data = json.load(fh)
    return {(r["controller"], r["scenario_name"], r["seed"]): {k: v for k, v in r.items() if k != "decision_time_s"}
            for r in data["records"]}


def read_only_dir() -> Path | None:
    """A directory nothing can be created in, even as root (sysfs); ``None`` where there is none."""
    for d in (Path("/sys"), Path("/proc")):
        try:
            fd = os.open(d / "impact-gym-probe", os.O_CREAT | os.O_WRONLY, 0o644)
        except OSError:
            return d
        os.close(fd)
        os.unlink(d / "impact-gym-probe")
    return None
