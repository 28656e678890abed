"""File edges of the harness: output paths checked before a run, the run lock, figure names, run ids."""

from __future__ import annotations

import json
import multiprocessing
import os
import sys
import time
from pathlib import Path

import pytest

from impact_gym.baselines.output_paths import check_distinct, check_output_dir, check_output_file
from impact_gym.baselines.plots import figure_names
from impact_gym.baselines.run_lock import RunLocked, lock_path, run_lock


def _read_only_dir() -> Path | None:
    """A directory nothing can be created in, even as root (sysfs); ``None`` where there is none."""
    for d in (Path("/sys"), Path("/proc")):
        try:
            fd = os.open(d / "impact-gym-probe", os.O_CREAT | os.O_WRONLY, 0o644)
        except OSError:
            return d
        os.close(fd)
        os.unlink(d / "impact-gym-probe")
    return None


def test_output_file_checks(tmp_path: Path) -> None:
    assert check_output_file(tmp_path / "new" / "deeper" / "run.json", "--out") == tmp_path / "new" / "deeper" / \
        "run.json"
    assert not (tmp_path / "new").exists()  # checking creates nothing
    (tmp_path / "run.json").write_text("{}")
    check_output_file(tmp_path / "run.json", "--out")  # an existing file is replaced atomically later
    cases = [
        (tmp_path, "is a directory; expected a file path"),
        ("", "empty path"),
        (str(tmp_path / "a\0b.json"), "NUL byte"),
        (tmp_path / "run.json" / "x.json", "is a file, not a directory"),
        (tmp_path / ("n" * 250 + ".json"), "too long for the file system"),
    ]
    ro = _read_only_dir()
    if ro is not None:
        cases.append((ro / "run.json", "cannot write in"))
    for path, needle in cases:
        with pytest.raises(ValueError, match="--out") as err:
            check_output_file(path, "--out", companions=(".partial.jsonl",))
        assert needle in str(err.value) and "\n" not in str(err.value)


def test_output_dir_checks(tmp_path: Path) -> None:
    check_output_dir(tmp_path / "figs" / "deeper", "--plots")
    (tmp_path / "file").write_text("x")
    with pytest.raises(ValueError, match="--plots .*exists and is not a directory"):
        check_output_dir(tmp_path / "file", "--plots")
    with pytest.raises(ValueError, match="--plots .*is a file, not a directory"):
        check_output_dir(tmp_path / "file" / "figs", "--plots")
    ro = _read_only_dir()
    if ro is not None:
        with pytest.raises(ValueError, match="cannot write in"):
            check_output_dir(ro / "figs", "--plots")


def test_outputs_must_be_distinct(tmp_path: Path) -> None:
    a = tmp_path / "run.json"
    check_distinct({"--out": a, "--csv": tmp_path / "run.csv", "--plots": None})
    with pytest.raises(ValueError, match="--csv .*the same file as --out"):
        check_distinct({"--out": a, "--csv": tmp_path / "." / "run.json"})
    with pytest.raises(ValueError, match="--out .*the same file as --scenarios"):
        check_distinct({"--out": a}, inputs={"--scenarios": a})


def test_figure_names_are_distinct() -> None:
    names = ["x y", "x_y", "x/y", "X_Y", "single-nominal", ".", "..", "a" * 300]
    files = figure_names(names)
    assert len(set(map(str.casefold, files.values()))) == len(names)
    assert files["x_y"] == "x_y.png" and files["single-nominal"] == "single-nominal.png"
    assert all(not f.startswith(".") and "/" not in f and len(f) < 120 for f in files.values())
    assert figure_names(["x y"]) == {"x y": files["x y"]}  # a name's file does not depend on the others


def _hold(out: str, ready, release) -> None:
    with run_lock(out):
        ready.set()
        release.wait(30)


def test_run_lock_tells_a_live_run_from_an_ended_one(tmp_path: Path) -> None:
    out = tmp_path / "run.json"
    ctx = multiprocessing.get_context("spawn" if sys.platform == "darwin" else "fork")
    ready, release = ctx.Event(), ctx.Event()
    proc = ctx.Process(target=_hold, args=(str(out), ready, release))
    proc.start()
    try:
        assert ready.wait(30)
        busy = rf"being written by another impact-gym run now \(pid {proc.pid} on "
        with pytest.raises(RunLocked, match=busy), run_lock(out):
            pass
    finally:
        release.set()
        proc.join(30)
    with run_lock(out):  # the holder ended: free again
        assert json.loads(lock_path(out).read_text())["pid"] == os.getpid()
    assert not lock_path(out).exists()
    # A killed holder (no clean exit) leaves its file but not its lock.
    ready2 = ctx.Event()
    proc = ctx.Process(target=_hold, args=(str(out), ready2, ctx.Event()))
    proc.start()
    assert ready2.wait(30)
    proc.kill()
    proc.join(30)
    assert lock_path(out).exists()
    t0 = time.monotonic()
    with run_lock(out):
        pass
    assert time.monotonic() - t0 < 5
