"""Run files: the records and traces of an evaluation run as JSON + npz, and the records as CSV.

Run files (``save_run``/``load_run``): ``FILE.json`` holds ``{"meta": ..., "records": [...]}`` and, when traces
are kept, the companion ``FILE.npz`` beside it holds the traces, array ``"{trace_index:05d}/{field}"`` for the
record whose ``trace_index`` it is (``impact_gym.baselines.plots`` reads both). Both are written atomically
(``impact_gym.fileio.atomic_write``), the npz before the JSON that names it.

The two files of a run share a run id (``meta["run_id"]`` in the JSON, array ``run_id`` in the npz; a new one
at every ``save_run``): two renames cannot be one atomic step, so a run killed between them leaves the new npz
beside the old JSON, and ``load_run`` (hence ``plot``) refuses such a pair instead of drawing one run's traces
under the other's labels. Files written before run ids existed (neither has one) are read as before.
"""

from __future__ import annotations

import csv
import json
import math
import uuid
import zipfile
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from impact_gym.fileio import atomic_write, read_json_file

from .episode import TRACE_FIELDS


@dataclass
class RunResult:
    """Records of many episodes, their traces (same order; ``None`` when not kept) and run metadata."""

    records: list[dict[str, Any]]
    traces: list[dict[str, np.ndarray] | None] = field(default_factory=list)
    meta: dict[str, Any] = field(default_factory=dict)


CSV_EXCLUDE = ("scenario",)


def json_safe(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None if math.isnan(x) else ("inf" if x > 0 else "-inf")
    if isinstance(x, dict):
        return {k: json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    if isinstance(x, (np.floating, np.integer, np.bool_)):
        return json_safe(x.item())
    return x


def companion_npz(json_path: str | Path) -> Path:
    """The traces file beside a run JSON: same name, ``.npz``."""
    return Path(json_path).with_suffix(".npz")


def save_run(run: RunResult, json_path: str | Path) -> Path | None:
    """Write ``run`` to ``json_path`` (+ the traces to ``companion_npz(json_path)``); returns the npz path.

    Both files are written atomically (``atomic_write``), the npz first."""
    json_path = Path(json_path)
    run_id = uuid.uuid4().hex
    records = []
    arrays: dict[str, np.ndarray] = {"run_id": np.array(run_id)}
    for i, (rec, tr) in enumerate(zip(run.records, run.traces or [None] * len(run.records), strict=False)):
        rec = dict(rec)
        if tr is not None:
            rec["trace_index"] = i
            for k, v in tr.items():
                arrays[f"{i:05d}/{k}"] = np.asarray(v)
        records.append(rec)
    npz = None
    if len(arrays) > 1:
        npz = companion_npz(json_path)
        with atomic_write(npz, "wb") as fh:  # the traces first: the JSON names them
            np.savez_compressed(fh, **arrays)
        meta = {**run.meta, "traces": npz.name, "run_id": run_id}
    else:
        meta = {**run.meta, "run_id": run_id}
    with atomic_write(json_path) as fh:
        fh.write(json.dumps(json_safe({"meta": meta, "records": records}), indent=1))
    return npz


def load_run(json_path: str | Path, traces: bool = True) -> RunResult:
    """Read a run JSON (and its companion ``.npz`` traces when ``traces``); clear errors for missing files."""
    json_path = Path(json_path)
    data = read_json_file(json_path, "run file")
    if not isinstance(data, dict) or "records" not in data:
        raise ValueError(f"run file {json_path}: expected an object with 'records' (written by impact-gym eval)")
    records, meta = data["records"], data.get("meta", {})
    if not isinstance(records, list) or not all(isinstance(r, dict) for r in records) or not isinstance(meta, dict):
        raise ValueError(f"run file {json_path}: 'records' must be a list of objects and 'meta' an object")
    out: list[dict[str, np.ndarray] | None] = [None] * len(records)
    if traces:
        out = _load_traces(json_path, records, meta.get("run_id"))
    return RunResult(records, out, meta)


def _load_traces(json_path: Path, records: list[dict[str, Any]], run_id: str | None) -> list[Any]:
    npz = companion_npz(json_path)
    if not npz.is_file():
        raise ValueError(f"run file {json_path}: its traces file {npz} is missing (eval/compare write it beside "
                         "the JSON)")
    out: list[dict[str, np.ndarray] | None] = [None] * len(records)
    try:
        with np.load(npz, allow_pickle=False) as z:
            npz_id = str(z["run_id"]) if "run_id" in z.files else None
            if npz_id != run_id:
                raise ValueError(f"run file {json_path} and its traces file {npz} are of different runs (run ids "
                                 f"{run_id} and {npz_id}): a run was interrupted between writing them, or one was "
                                 "copied over the other; run the command again (with --resume if its journal is "
                                 "still there)")
            for i, rec in enumerate(records):
                idx = rec.get("trace_index")
                if idx is None:
                    continue
                out[i] = {k: z[f"{int(idx):05d}/{k}"] for k in TRACE_FIELDS if f"{int(idx):05d}/{k}" in z.files}
                if not out[i]:
                    raise ValueError(f"run file {json_path}: the trace of record {i} is not in {npz}")
    except (OSError, EOFError, KeyError, TypeError, zipfile.BadZipFile, zlib.error) as exc:
        raise ValueError(f"run file {json_path}: its traces file {npz} is not readable ({type(exc).__name__}: "
                         f"{exc})") from None
    except ValueError as exc:
        if str(exc).startswith("run file"):
            raise
        raise ValueError(f"run file {json_path}: its traces file {npz} is not readable ({exc})") from None
    return out


def flat_record(rec: dict[str, Any]) -> dict[str, Any]:
    """A record for CSV: the scenario dict flattened to ``scenario.<key>`` columns."""
    out = {k: v for k, v in rec.items() if k not in CSV_EXCLUDE}
    for k, v in (rec.get("scenario") or {}).items():
        out[f"scenario.{k}"] = v
    return out


def save_csv(records: Sequence[dict[str, Any]], csv_path: str | Path) -> None:
    """One CSV row per record (``flat_record``), written atomically (``atomic_write``)."""
    rows = [flat_record(r) for r in records]
    cols: list[str] = []
    for r in rows:
        cols += [k for k in r if k not in cols]
    with atomic_write(csv_path, newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in cols})
