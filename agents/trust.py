"""What a pickled file needs before it is loaded: the user's word (``--trust-model`` / ``trust_model=True``).

A pickle (an SB3 ``:serialized:`` entry, ``vecnormalize.pkl``, ``replay_buffer.pkl``) is a program: loading it
can run any code with the user's rights. By default the project loads only data (``docs/security.md``); with
trust, it loads the pickle too and says so once per file.
"""

from __future__ import annotations

import warnings
from pathlib import Path

TRUST_HINT = "pass --trust-model (Python: trust_model=True) only if you trust whoever wrote it"


class UntrustedFileError(ValueError):
    """A file that could only be loaded by running code from it, and no trust was given."""


class TrustedPickleWarning(UserWarning):
    """A pickled file is being loaded because the user said they trust it."""


def refuse_pickle(path: str | Path, what: str) -> UntrustedFileError:
    return UntrustedFileError(f"{path}: {what} is a pickle, and loading a pickle can run any code; {TRUST_HINT}")


def warn_trusted(path: str | Path, what: str) -> None:
    warnings.warn(f"--trust-model: loading {what} {path} with pickle: a pickled file can run any code on this "
                  "machine; use this only for files you trust", TrustedPickleWarning, stacklevel=3)
