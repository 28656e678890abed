"""A lock per output: a live run is told apart from an interrupted one.

A run writing ``FILE.json`` holds ``FILE.json.lock`` (``fcntl.flock``, exclusive) from before its journal is
opened until its outputs are written. The kernel drops the lock when the process ends, however it ends (a
crash, ``kill -9``, a power cut), so a lock that can be taken means no run is writing there: a journal left
beside it is an interrupted run's (``--resume``). A lock that cannot be taken means a live run: the second run
is refused, told its pid, host and start time, before it touches anything. The lock file holds that
description (JSON) for the message; the run removes it when it ends (a killed run leaves it, unlocked).

POSIX only (``fcntl``); where it is missing the lock is a no-op and the journal rules alone apply.
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import time
from collections.abc import Iterator
from pathlib import Path

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None  # type: ignore[assignment]

LOCK_SUFFIX = ".lock"


class RunLocked(ValueError):
    """Another live run is writing the same output."""


_HELD: set[int] = set()  # this process's lock descriptors


def close_inherited_locks() -> None:
    """In a forked child: close its copies of the parent's lock descriptors. An ``flock`` belongs to the open file,
    which a copy keeps open: the pool workers of a killed run (orphans for a while) would hold its output's lock,
    and ``--resume`` would be refused as if the run were alive. The parent's own descriptor keeps the lock."""
    for fd in list(_HELD):
        with contextlib.suppress(OSError):
            os.close(fd)
    _HELD.clear()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=close_inherited_locks)


def lock_path(out: str | Path) -> Path:
    out = Path(out)
    return out.with_name(out.name + LOCK_SUFFIX)


def _holder(path: Path) -> str:
    try:
        info = json.loads(path.read_text())
        started = time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime(float(info["started"])))
        return f"pid {int(info['pid'])} on {info['host']}, started {started}"
    except (OSError, ValueError, KeyError, TypeError):
        return "a process whose description is unreadable"


@contextlib.contextmanager
def run_lock(out: str | Path) -> Iterator[Path]:
    """Hold the lock of output ``out`` for the ``with`` block; ``RunLocked`` if a live run holds it."""
    path = lock_path(out)
    if fcntl is None:  # pragma: no cover
        yield path
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise RunLocked(f"{out} is being written by another impact-gym run now ({_holder(path)}): wait for it "
                            "to finish, or choose another output") from None
        except BaseException:
            os.close(fd)
            raise
        # The file may have been removed (and re-created) by a run that ended between our open and flock: the
        # lock must be on the file the path names now.
        try:
            same = os.fstat(fd).st_ino == os.stat(path).st_ino
        except FileNotFoundError:
            same = False
        if same:
            _HELD.add(fd)
            break
        os.close(fd)
    try:
        os.ftruncate(fd, 0)
        os.write(fd, json.dumps({"pid": os.getpid(), "host": socket.gethostname(), "started": time.time()}).encode())
        yield path
    finally:
        with contextlib.suppress(OSError):
            os.unlink(path)  # still holding the lock: a run that opened this file will see it gone and retry
        _HELD.discard(fd)
        os.close(fd)
