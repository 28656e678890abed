"""Crafted hostile files: each would create ``marker`` if the project ran code from it.

Used by ``tests/test_untrusted_files.py`` and ``benchmarks/fault_attacks.py``. Every builder's payload is live:
the tests first show that the plain loader (``pickle.loads``, SB3's ``load``, ``torch.load`` without
``weights_only``, the former ``eval`` of ``policy_kwargs``) does create the marker.
"""

from __future__ import annotations

import base64
import json
import pickle
import zipfile
from pathlib import Path

import yaml


class _Payload:
    """Unpickling this calls ``exec`` with code that creates the marker file."""

    def __init__(self, marker: Path) -> None:
        self.code = f"open({str(marker)!r}, 'w').close()"

    def __reduce__(self):
        return (exec, (self.code,))


def pickle_payload(marker: Path) -> bytes:
    return pickle.dumps(_Payload(marker))


def write_pickle(path: Path, marker: Path) -> Path:
    path.write_bytes(pickle_payload(marker))
    return path


def _rewrite_zip(src: Path, dst: Path, replace: dict[str, bytes]) -> Path:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            zout.writestr(item, replace.get(item.filename, zin.read(item.filename)))
    return dst


def serialized_zip(src: Path, dst: Path, marker: Path, extra_key: str | None = None) -> Path:
    """``src`` with the payload in every ``:serialized:`` entry of its data (readable fields kept), and
    optionally in a new serialized entry ``extra_key``."""
    with zipfile.ZipFile(src) as zf:
        data = json.loads(zf.read("data"))
    blob = base64.b64encode(pickle_payload(marker)).decode()
    for entry in data.values():
        if isinstance(entry, dict) and ":serialized:" in entry:
            entry[":serialized:"] = blob
    if extra_key:
        data[extra_key] = {":type:": "<class 'function'>", ":serialized:": blob}
    return _rewrite_zip(src, dst, {"data": json.dumps(data).encode()})


def torch_zip(src: Path, dst: Path, marker: Path) -> Path:
    """``src`` whose ``policy.pth`` is a torch file of the payload."""
    import io

    import torch

    buf = io.BytesIO()
    torch.save(_Payload(marker), buf)
    return _rewrite_zip(src, dst, {"policy.pth": buf.getvalue()})


#: A policy_kwargs string that escapes ``eval(spec, {"__builtins__": {}}, {"dict": dict, "nn": nn})``.
ESCAPE = ("dict(net_arch=[c for c in ().__class__.__base__.__subclasses__() if c.__name__ == 'catch_warnings']"
          "[0]()._module.__builtins__['__import__']('os').system('touch {marker}'))")


def escape_string(marker: Path) -> str:
    return ESCAPE.format(marker=marker)


def hostile_yaml(path: Path, base: dict, env_id: str, marker: Path, field: str = "policy_kwargs") -> Path:
    """An rl-zoo3 hyperparameter file whose ``field`` string would run a shell command under ``eval``."""
    path.write_text(yaml.safe_dump({env_id: {**base, field: escape_string(marker)}}))
    return path
