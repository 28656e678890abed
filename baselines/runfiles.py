"""Run files: the records and traces of an evaluation run as JSON + npz, and the records as CSV.

Run files (``save_run``/``load_run``): ``FILE.json`` holds ``{"meta": ..., "records": [...]}`` and, when traces
are kept, the companion ``FILE.npz`` beside it holds the traces, array ``"{trace_index:05d}/{field}"`` for the
record whose ``trace_index`` it is (``impact_gym.baselines.plots`` reads both). Both are written atomically
(``impact_gym.fileio.atomic_write``), the npz before the JSON that names it.
"""

from __future__ import annotations

import csv
import json
import math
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
    records = []
    arrays: dict[str, np.ndarray] = {}
    for i, (rec, tr) in enumerate(zip(run.records, run.traces or [None] * len(run.records), strict=False)):
        rec = dict(rec)
        if tr is not None:
            rec["trace_index"] = i
            for k, v in tr.items():
                arrays[f"{i:05d}/{k}"] = np.asarray(v)
        records.append(rec)
    npz = None
    if arrays:
        npz = companion_npz(json_path)
        with atomic_write(npz, "wb") as fh:  # the traces first: the JSON names them
            np.savez_compressed(fh, **arrays)
        meta = {**run.meta, "traces": npz.name}
    else:
        meta = dict(run.meta)
    with atomic_write(json_path) as fh:
        fh.write(json.dumps(json_safe({"meta": meta, "records": records}), indent=1))
    return npz


def load_run(json_path: str | Path, traces: bool = True) -> RunResult:
    """Read a run JSON (and its companion ``.npz`` traces when ``traces``); clear errors for missing files."""
    json_path = Path(json_path)
    data = read_json_file(json_path, "run file")
    if not isinstance(data, dict) or "records" not in data:
        raise ValueError(f"run file {json_path}: expected an object with 'records' (written by impact-gym eval)")
    records = data["records"]
    out: list[dict[str, np.ndarray] | None] = [None] * len(records)
    if traces:
        npz = companion_npz(json_path)
        if not npz.is_file():
            raise ValueError(f"run file {json_path}: its traces file {npz} is missing (eval/compare write it beside "
                             "the JSON)")
        with np.load(npz) as z:
            for i, rec in enumerate(records):
                idx = rec.get("trace_index")
                if idx is None:
                    continue
                out[i] = {k: z[f"{idx:05d}/{k}"] for k in TRACE_FIELDS if f"{idx:05d}/{k}" in z}
    return RunResult(records, out, data.get("meta", {}))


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
