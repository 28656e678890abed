"""Numba's on-disk cache, keyed on the whole project's source.

Why: numba invalidates a cached function only when *its own* file changes, but our compiled functions inline
compiled code from other modules (the controllers' models call the physics kernel). After an edit of
``physics/kernel.py`` a cached EPPC would silently keep the old physics. So every cache lives in a directory
named after a digest of all the project's ``.py`` files: any source change starts a fresh cache.

The base directory is ``NUMBA_CACHE_DIR`` if the user set one, else ``$XDG_CACHE_HOME/impact-gym/numba``
(``~/.cache/...``). Old digests' directories are left for the user to delete (they are never read again).
If the base is not writable, numba falls back to its own ``__pycache__`` caches, with the limitation above.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent


def _source_files() -> list[Path]:
    """The package's sources; in a source checkout also the mapped ``baselines/`` and ``agents/`` folders."""
    roots = [_PACKAGE]
    if (_PACKAGE.parent / "pyproject.toml").is_file():  # editable install: package-dir maps the siblings in
        roots += [_PACKAGE.parent / "baselines", _PACKAGE.parent / "agents"]
    return sorted(p for root in roots if root.is_dir() for p in root.rglob("*.py"))


def source_digest() -> str:
    """SHA-256 over the relative paths and contents of the project's sources (16 hex digits)."""
    digest = hashlib.sha256()
    for path in _source_files():
        digest.update(str(path.relative_to(_PACKAGE.parent)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def configure() -> str:
    """Point numba's cache at this source's directory before any ``cache=True`` function is defined."""
    from numba.core import config

    base = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"), "impact-gym", "numba")
    config.CACHE_DIR = os.path.join(base, source_digest())
    return config.CACHE_DIR


CACHE_DIR: str = configure()  # on import: ``impact_gym/__init__`` imports this module first
