"""The journal of a resumable evaluation run: every finished episode appended as it ends.

Journal (resumable runs): ``evaluate(..., journal=PATH)`` appends every finished episode to ``PATH`` (the CLI
uses ``journal_path(out)`` = ``FILE.json.partial.jsonl`` beside its output), one JSON object per line, each
line flushed to the operating system before the next result is taken (a killed or crashed process loses none),
and the file fsynced with the first line written at least ``FSYNC_INTERVAL_S`` (1 s) after the last fsync, and
on close (an operating-system crash or power cut loses the lines since the last fsync, which a resumed run
plays again; an fsync per episode made the driver's cost per result the limit of a large parallel run,
docs/scale.md):

- line 1, ``{"type": "header", "format": "impact-gym evaluation journal", "version": 1, ...}``: what the run is
  (``JOURNAL_IDENTITY``: the suite (every entry's name, group, seed and scenario), the controllers and the
  SHA-256 of their model files, the
  per-controller suite restriction, the control period [s], the realism (as ``RealismParams`` fields), the
  other env arguments, whether traces are kept);
- ``{"type": "reference", "index": i, "scenario_name": ..., "oracle_peak_force": ...,
  "track_reference_peak_force": ...}``: the oracle's and the track reference's peaks on suite entry ``i`` (so a
  resumed run does not play the reference episodes again);
- ``{"type": "episode", "record": {...}, "trace_npz": ...}``: one finished episode: its record (before
  ``trace_index``; non-finite floats as JSON ``NaN``/``Infinity``, so they come back exactly) and its trace,
  the bytes of an npz (arrays ``TRACE_FIELDS``) in base64, inside the same line (``null`` without
  traces): record and trace are written together or not at all.

Every line ends with ``"sha256": "<16 hex digits>"``, the first 16 hex digits of the SHA-256 of the line's
text before that field (``{...`` up to the comma), so a line changed on disk (a flipped bit, a broken trace, a
hand edit) is recognised (format version 2; version 1 journals had no checksums and are refused).

``resume=True`` reloads the journal (a torn last line, cut off mid-write, is dropped; any other line whose
checksum, JSON or content is wrong is skipped with a ``JournalWarning`` naming it, and the episode or reference
it held is played again; the journal is then rewritten without it), refuses one written for
another run (``ValueError`` naming the fields that differ), takes the episodes it holds, keyed by
(controller, scenario name, seed), and plays only the others; the records come out in the order of an
uninterrupted run and equal its records (up to the wall-time ``decision_time_s``). Without ``resume`` an
existing journal is an error (resume it or delete it). ``evaluate`` leaves the journal in place; whoever writes
the final files removes it afterwards (``remove_journal``; the CLI does so once its outputs are written).
"""

from __future__ import annotations

import base64
import dataclasses
import hashlib
import io
import json
import os
import re
import time
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from impact_gym.fileio import atomic_write

from .episode import EpisodeResult
from .suites import SuiteEntry

JOURNAL_SUFFIX = ".partial.jsonl"
#: The least time [s] between two fsyncs of the journal while it is written (module docstring).
FSYNC_INTERVAL_S = 1.0
JOURNAL_FORMAT = "impact-gym evaluation journal"
JOURNAL_VERSION = 2
_CHECK = re.compile(rb'^(\{.*), "sha256": "([0-9a-f]{16})"\}$')

#: Header fields that must match for ``evaluate(..., resume=True)`` to take a journal's episodes.
JOURNAL_IDENTITY: tuple[str, ...] = ("suite", "controllers", "model_files", "suites_for", "control_period_s",
                                     "realism", "env_kwargs", "keep_traces")


def journal_path(out: str | Path) -> Path:
    """The journal of a run written to ``out`` (``FILE.json`` -> ``FILE.json.partial.jsonl``, beside it)."""
    out = Path(out)
    return out.with_name(out.name + JOURNAL_SUFFIX)


def remove_journal(path: str | Path) -> None:
    """Delete a journal once the final files are written (no error if there is none)."""
    Path(path).unlink(missing_ok=True)


def _json_default(x: Any) -> Any:
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return dataclasses.asdict(x)
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (set, frozenset)):
        return sorted(x, key=repr)
    return repr(x)


def _jsonable(x: Any) -> Any:
    """``x`` as it comes back from JSON (tuples to lists, dataclasses to dicts), for comparing headers."""
    return json.loads(json.dumps(x, default=_json_default))


class JournalWarning(UserWarning):
    """A journal line was skipped (its episode is played again)."""


def journal_line(obj: dict[str, Any]) -> str:
    """One journal line (no newline): ``obj`` as JSON with its checksum as the last field."""
    body = json.dumps(obj, default=_json_default)
    head = body[:-1]
    return f'{head}, "sha256": "{hashlib.sha256(head.encode()).hexdigest()[:16]}"}}'


def _verified(line: bytes) -> dict[str, Any]:
    """A journal line's object; ``ValueError`` if its checksum does not match its text."""
    match = _CHECK.match(line.rstrip(b"\r\n"))
    if match is None:
        raise ValueError("no checksum")
    if hashlib.sha256(match.group(1)).hexdigest()[:16] != match.group(2).decode():
        raise ValueError("checksum mismatch")
    obj = json.loads(match.group(1) + b"}")
    if not isinstance(obj, dict):
        raise ValueError("not a JSON object")
    return obj


def _model_fingerprints(names: Sequence[str]) -> dict[str, str]:
    """SHA-256 of the model file behind each controller that is one (a path or a shipped agent), so a journal is
    not resumed with a policy that training has overwritten since."""
    import hashlib

    from .controllers import model_file, scripted_controllers

    out = {}
    for name in names:
        if name in scripted_controllers():
            continue
        path = model_file(name) or Path(name)
        path = path / "model.zip" if path.is_dir() else path
        out[name] = hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else "missing"
    return out


def journal_header(entries: Sequence[SuiteEntry], seeds: Sequence[int], names: Sequence[str],
                    suites_for: dict[str, set[str]] | None, control_period_s: float, env_kwargs: dict[str, Any],
                    keep_traces: bool) -> dict[str, Any]:
    from impact_gym.realism import RealismParams

    identity = {
        "suite": [{"name": e.name, "group": e.group, "seed": s, "scenario": e.scenario.to_dict()}
                  for e, s in zip(entries, seeds, strict=True)],
        "controllers": list(names),
        "model_files": _model_fingerprints(names),
        "suites_for": None if suites_for is None else {k: sorted(v) for k, v in sorted(suites_for.items())},
        "control_period_s": float(control_period_s),
        "realism": dataclasses.asdict(RealismParams.from_any(env_kwargs.get("realism"))),
        "env_kwargs": {k: v for k, v in sorted(env_kwargs.items()) if k != "realism"},
        "keep_traces": bool(keep_traces),
    }
    return _jsonable({"type": "header", "format": JOURNAL_FORMAT, "version": JOURNAL_VERSION, **identity})


def _encode_trace(trace: dict[str, np.ndarray]) -> str:
    # Stored, not deflated: float64 traces deflate by ~25 % only, at 6x the time (4 ms an episode), and the
    # journal is temporary; both kinds load (``np.load``).
    buf = io.BytesIO()
    np.savez(buf, **trace)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _decode_trace(text: str) -> dict[str, np.ndarray]:
    with np.load(io.BytesIO(base64.b64decode(text))) as z:
        return {k: z[k] for k in z.files}


def _short(x: Any, n: int = 160) -> str:
    text = json.dumps(x)
    return text if len(text) <= n else text[: n - 3] + "..."


def _header_of(path: Path, line: bytes, restart: str) -> dict[str, Any]:
    """The header of a journal; ``ValueError`` (the run cannot be identified) if it is not a valid one."""
    try:
        return_value = _verified(line)
    except ValueError:
        try:
            old = json.loads(line)
        except ValueError:
            old = None
        if isinstance(old, dict) and old.get("format") == JOURNAL_FORMAT and old.get("version") != JOURNAL_VERSION:
            raise ValueError(f"journal {path}: format version {old.get('version')!r}, this impact-gym writes "
                             f"{JOURNAL_VERSION}: {restart}") from None
        raise ValueError(f"journal {path}: its header line is corrupt or missing (it says what run the journal "
                         f"is of): {restart}") from None
    if return_value.get("format") != JOURNAL_FORMAT or return_value.get("version") != JOURNAL_VERSION:
        raise ValueError(f"journal {path}: not an impact-gym evaluation journal of version {JOURNAL_VERSION}: "
                         f"{restart}")
    return return_value


class EvalJournal:
    """The append-only journal of one ``evaluate`` run (module docstring: format). ``open`` it, then
    ``add_reference`` / ``add_episode``; ``episodes`` and ``references`` hold what a resumed journal had."""

    def __init__(self, path: Path, episodes: dict[tuple[str, str, Any], list[EpisodeResult]],
                 references: dict[int, float], track_references: dict[int, float] | None = None) -> None:
        self.path = path
        self.episodes = episodes
        self.references = references
        self.track_references = {} if track_references is None else track_references
        self.n_loaded = sum(len(v) for v in episodes.values())
        self.n_written = 0
        self._fh = path.open("a", encoding="utf-8")
        self._synced_at = time.monotonic()

    @staticmethod
    def key(controller: str, scenario_name: str, seed: Any) -> tuple[str, str, Any]:
        return (controller, scenario_name, seed)

    @classmethod
    def open(cls, path: str | Path, header: dict[str, Any], resume: bool) -> EvalJournal:
        """A new journal (writes ``header``), or with ``resume`` the existing one at ``path`` (checked against
        ``header``; none there: a new one). An existing journal without ``resume`` is a ``ValueError``."""
        path = Path(path)
        if path.exists():
            if not resume:
                raise ValueError(
                    f"journal {path} exists: an interrupted run of this output left it (finished episodes "
                    "inside): pass --resume (evaluate(..., resume=True)) to finish that run, or delete the file "
                    "to start over")
            return cls._load(path, header)
        with atomic_write(path, encoding="utf-8") as fh:
            fh.write(journal_line(header) + "\n")
        return cls(path, {}, {})

    @classmethod
    def _load(cls, path: Path, header: dict[str, Any]) -> EvalJournal:
        data = path.read_bytes()
        end = data.rfind(b"\n") + 1  # complete lines only: a last line cut off mid-write is dropped
        lines = data[:end].splitlines(keepends=True)
        restart = "delete it to start over"
        stored = _header_of(path, lines[0] if lines else b"", restart)
        diff = [k for k in JOURNAL_IDENTITY if stored.get(k) != header[k]]
        if diff:
            def show(k: str, h: dict[str, Any]) -> str:
                v = h.get(k)
                return _short([e["name"] for e in v] if k == "suite" and isinstance(v, list) else v)

            details = "; ".join(f"{k}: journal {show(k, stored)}, now {show(k, header)}" for k in diff)
            raise ValueError(f"journal {path} was written for a different run ({', '.join(diff)} differ: "
                             f"{details}): resume with the same suite, controllers, control period and realism, "
                             f"or {restart}")
        episodes: dict[tuple[str, str, Any], list[EpisodeResult]] = {}
        references: dict[int, float] = {}
        track_references: dict[int, float] = {}
        good = [lines[0]]
        for n, line in enumerate(lines[1:], start=2):
            try:
                obj = _verified(line)
                kind = obj["type"]
                if kind == "reference":
                    references[int(obj["index"])] = float(obj["oracle_peak_force"])
                    if obj.get("track_reference_peak_force") is not None:
                        track_references[int(obj["index"])] = float(obj["track_reference_peak_force"])
                elif kind == "episode":
                    rec = obj["record"]
                    tr = _decode_trace(obj["trace_npz"]) if obj.get("trace_npz") is not None else None
                    k = cls.key(str(rec["controller"]), str(rec["scenario_name"]), rec["seed"])
                    episodes.setdefault(k, []).append(EpisodeResult(rec, tr))
                else:
                    raise ValueError(f"unknown line type {kind!r}")
            except Exception as exc:  # noqa: BLE001 - any damage to one line costs that line, not the run
                warnings.warn(f"journal {path}: line {n} is corrupt ({type(exc).__name__}: {_short(str(exc), 80)}); "
                              "skipped, its episode is played again", JournalWarning, stacklevel=3)
                continue
            good.append(line)
        if len(good) < len(lines) or end < len(data):  # the journal without what could not be read
            with atomic_write(path, "wb") as fh:
                fh.write(b"".join(good))
        return cls(path, episodes, references, track_references)

    def _append(self, obj: dict[str, Any]) -> None:
        self._fh.write(journal_line(obj) + "\n")
        self._fh.flush()
        if time.monotonic() - self._synced_at >= FSYNC_INTERVAL_S:
            self._sync()

    def _sync(self) -> None:
        os.fsync(self._fh.fileno())
        self._synced_at = time.monotonic()

    def add_reference(self, index: int, scenario_name: str, peak_force: float, track_peak_force: float) -> None:
        self._append({"type": "reference", "index": index, "scenario_name": scenario_name,
                      "oracle_peak_force": float(peak_force), "track_reference_peak_force": float(track_peak_force)})
        self.references[index] = float(peak_force)
        self.track_references[index] = float(track_peak_force)

    def add_episode(self, record: dict[str, Any], trace: dict[str, np.ndarray] | None) -> None:
        self._append({"type": "episode", "record": record,
                      "trace_npz": None if trace is None else _encode_trace(trace)})
        self.n_written += 1

    def close(self, discard_if_empty: bool = False) -> None:
        """Close; with ``discard_if_empty`` delete a journal that holds nothing but its header (a run that
        failed before its first result leaves nothing to resume)."""
        if not self._fh.closed:
            self._fh.flush()
            self._sync()
        self._fh.close()
        if discard_if_empty and self.n_loaded == 0 and not self.references and self.n_written == 0:
            remove_journal(self.path)
