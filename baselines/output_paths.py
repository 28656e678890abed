"""Output paths checked before a run starts: a run that cannot write its results fails in its first second.

``check_output_file(path, flag)`` (``--out``, ``--csv``, ``--markdown``) and ``check_output_dir(path, flag)``
(``--plots``, the demo's ``--out``) refuse, in one line naming the flag and the path: an empty or invalid
path (a NUL byte, a name too long for the file system once the temporary and journal suffixes are added), a
directory where a file is expected (or a file where a directory is), a parent that is a file, and a place
nothing can be written (read-only file system, no permission), found by creating and removing a probe file
named as ``atomic_write``'s temporary would be, in the directory itself or its nearest existing ancestor.
``check_distinct`` refuses two outputs (or an output and an input) naming the same file. Nothing is created
but the probe.
"""

from __future__ import annotations

import errno
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path

# atomic_write's temporary is ".{name}.{8 random}.tmp": 14 characters more than the name.
_TEMP_EXTRA = 14


def _invalid(flag: str, path: object, why: str) -> ValueError:
    return ValueError(f"{flag} {str(path)[:100]!r}: {why}")


def _as_path(path: str | os.PathLike, flag: str) -> Path:
    text = os.fspath(path)
    if not str(text).strip():
        raise _invalid(flag, text, "empty path")
    if "\0" in str(text):
        raise _invalid(flag, text, "invalid path (NUL byte)")
    try:
        os.stat(text)
    except FileNotFoundError:
        pass
    except OSError as exc:  # a name too long, a loop of links, a parent that is a file...
        if exc.errno != errno.ENOTDIR:
            raise _invalid(flag, text, f"invalid path ({exc.strerror})") from None
    return Path(text)


def _existing_ancestor(p: Path) -> tuple[Path, list[str]]:
    """The nearest existing ancestor of ``p`` (itself included) and the names below it that do not exist."""
    missing: list[str] = []
    p = Path(os.path.abspath(p))
    while not p.exists():
        missing.append(p.name)
        if p.parent == p:
            break
        p = p.parent
    return p, missing[::-1]


def _probe(directory: Path, names: Sequence[str], flag: str, target: Path) -> None:
    base, missing = _existing_ancestor(directory)
    if not base.is_dir():
        raise _invalid(flag, target, f"{base} is a file, not a directory")
    try:
        name_max = os.pathconf(base, "PC_NAME_MAX")
    except (OSError, ValueError, AttributeError):
        name_max = 255
    for name in missing + [n for n in names]:
        extra = _TEMP_EXTRA if name in names else 0
        if len(os.fsencode(name)) + extra > name_max:
            raise _invalid(flag, target, f"the name {name[:40]!r}... is too long for the file system "
                                         f"(at most {name_max - extra} bytes here)")
    probe_name = names[0] if names and not missing else ".impact-gym"
    try:
        fd, tmp = tempfile.mkstemp(dir=base, prefix=f".{probe_name}.", suffix=".tmp")
    except OSError as exc:
        raise _invalid(flag, target, f"cannot write in {base} ({exc.strerror or exc})") from None
    os.close(fd)
    os.unlink(tmp)


def check_output_file(path: str | os.PathLike, flag: str, companions: Sequence[str] = ()) -> Path:
    """``path`` can be written as a file (module docstring); ``companions``: suffixes of files written beside it
    (``.partial.jsonl``: the journal of ``FILE.json``), whose names are checked too."""
    p = _as_path(path, flag)
    if p.is_dir():
        raise _invalid(flag, p, "is a directory; expected a file path")
    if p.exists() and not p.is_file():
        raise _invalid(flag, p, "exists and is not a regular file")
    _probe(p.parent, [p.name] + [p.name + s for s in companions], flag, p)
    return p


def check_output_dir(path: str | os.PathLike, flag: str) -> Path:
    """``path`` is a directory that exists or can be created, and files can be written in it."""
    p = _as_path(path, flag)
    if p.exists() and not p.is_dir():
        raise _invalid(flag, p, "exists and is not a directory")
    _probe(p, [], flag, p)
    return p


def check_distinct(outputs: dict[str, Path | None], inputs: dict[str, Path | None] | None = None) -> None:
    """No two outputs, and no output and input, are the same file (``{flag: path}``; ``None`` skipped)."""
    seen: dict[str, str] = {}
    for kind, paths in (("input", inputs or {}), ("output", outputs)):
        for flag, p in paths.items():
            if p is None:
                continue
            key = os.path.normcase(os.path.realpath(p))
            if key in seen and (kind == "output"):
                raise ValueError(f"{flag} {p}: the same file as {seen[key]}; give each output its own path")
            seen.setdefault(key, f"{flag} {p}")
