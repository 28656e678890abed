"""Files written all at once or not at all, and JSON files read with errors that say where they break.

Atomic writes: every results file (run JSON, its npz, CSV, the CLI's markdown and text tables) is written with
``atomic_write``: to a temporary file in the target's directory, flushed and fsynced, then renamed over the
target (``os.replace``), so an interrupted or crashed run leaves the old file or the new one, never a torn one.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any


def read_json_file(path: Path, what: str) -> Any:
    """A JSON file's content; ``ValueError`` naming ``what``, the path and where the JSON breaks."""
    if not path.is_file():
        raise ValueError(f"{what} {path}: no such file")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{what} {path}: not valid JSON: {exc.msg} at line {exc.lineno} column "
                         f"{exc.colno}") from exc
    except UnicodeDecodeError as exc:
        raise ValueError(f"{what} {path}: not a text (UTF-8) file: {exc}") from exc


def _current_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _current_umask()


@contextlib.contextmanager
def atomic_write(path: str | Path, mode: str = "w", **open_kwargs: Any) -> Iterator[Any]:
    """``with atomic_write(path) as fh: ...``: write ``path`` all at once or not at all.

    ``fh`` is a temporary file in ``path``'s directory (created with it); on a clean exit it is flushed, fsynced
    and renamed over ``path`` (``os.replace``: atomic on POSIX), on any exception (``KeyboardInterrupt`` too) it
    is removed and ``path`` is left as it was. ``mode`` ``"w"`` (text, ``open_kwargs`` as for ``open``) or
    ``"wb"``. The file gets the usual permissions (``0o666`` less the umask), not ``mkstemp``'s ``0o600``.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_write: mode must be 'w' or 'wb', got {mode!r}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, mode, **open_kwargs) as fh:
            os.fchmod(fh.fileno(), 0o666 & ~_UMASK)
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    _fsync_dir(path.parent)


def _fsync_dir(directory: Path) -> None:
    # Make a rename or a new file durable (best effort: not every platform or file system allows it).
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def atomic_replace(path: str | Path, write: Callable[[Path], None]) -> None:
    """Write ``path`` all at once or not at all, through a writer that takes a path (``model.save``, ``np.savez``).

    ``write(tmp)`` writes a temporary file in ``path``'s directory whose name ends with ``path``'s suffix (writers
    that append one, as SB3 does ``.zip`` and numpy ``.npz``, leave it); it is then fsynced and renamed over
    ``path``. On any exception the temporary file is removed and ``path`` left as it was (``atomic_write``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=f".tmp{path.suffix}")
    os.close(fd)
    tmp = Path(name)
    try:
        write(tmp)
        os.chmod(tmp, 0o666 & ~_UMASK)
        with tmp.open("rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    _fsync_dir(path.parent)

