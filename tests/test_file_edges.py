"""File edges of the harness: output paths checked before a run, the run lock, figure names, run ids."""

from __future__ import annotations

import contextlib
import json
import multiprocessing
import os
import sys
import time
from pathlib import Path

import pytest
from faults import read_only_dir

from impact_gym.baselines.output_paths import check_distinct, check_output_dir, check_output_file
from impact_gym.baselines.plots import figure_names
from impact_gym.baselines.run_lock import RunLocked, lock_path, run_lock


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
        (tmp_path / ("n" * 300 + ".json"), "invalid path (File name too long)"),
    ]
    ro = read_only_dir()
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
    ro = read_only_dir()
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


def _hold_fork_and_die(out: str, ready, orphan_pid) -> None:
    """Takes the lock, forks a worker (as a forked process pool does) that outlives it, dies without clean-up."""
    with run_lock(out):
        pid = os.fork()
        if pid == 0:  # the orphan-to-be: alive for a while after its parent is killed
            time.sleep(60)
            os._exit(0)
        orphan_pid.value = pid
        ready.set()
        time.sleep(60)


@pytest.mark.skipif(not hasattr(os, "fork"), reason="fork only")
def test_a_killed_runs_orphaned_workers_do_not_hold_its_lock(tmp_path: Path) -> None:
    """A forked worker's copy of the lock descriptor would keep the lock of a killed run alive while the worker
    lives (``fault_attacks``: every kill during the episodes refused the --resume as a live run); forked children
    close their copies, so the killed run's lock is free at once."""
    out = tmp_path / "run.json"
    ctx = multiprocessing.get_context("fork")
    ready, orphan = ctx.Event(), ctx.Value("i", 0)
    proc = ctx.Process(target=_hold_fork_and_die, args=(str(out), ready, orphan))
    proc.start()
    try:
        assert ready.wait(30)
        proc.kill()
        t0 = time.monotonic()  # not join(): the orphan holds the process's sentinel pipe open
        while proc.exitcode is None and time.monotonic() - t0 < 30:
            time.sleep(0.01)
        assert proc.exitcode == -9
        os.kill(orphan.value, 0)  # the worker is still alive
        with run_lock(out):
            assert json.loads(lock_path(out).read_text())["pid"] == os.getpid()
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.kill(orphan.value, 9)


# --------------------------------------------------------------------------------------------- the CLI


def _scenarios(tmp_path: Path, n: int = 2) -> Path:
    p = tmp_path / "scenarios.json"
    p.write_text(json.dumps([{"name": "light fast", "mass": 3.5, "velocity": 5.5},
                             {"name": "light/fast", "mass": 7.0, "velocity": 4.0, "damping": 30.0}][:n]))
    return p


def _one_line(capsys, *needles: str) -> str:
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("impact-gym: error:")]
    assert len(lines) == 1 and "Traceback" not in err, err
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    return lines[0]


def test_bad_output_paths_fail_before_the_run(tmp_path: Path, capsys, monkeypatch) -> None:
    from impact_gym.baselines import evaluate as evaluate_mod
    from impact_gym.baselines.cli import main

    def no_run(*a, **kw):
        raise AssertionError("the run started")

    monkeypatch.setattr(evaluate_mod, "evaluate", no_run)
    scen = _scenarios(tmp_path)
    (tmp_path / "file").write_text("x")
    (tmp_path / "dir").mkdir()
    common = ["compare", "--controllers", "passive", "--scenarios", str(scen), "--no-progress"]
    cases = [
        (["--out", str(tmp_path / "dir")], ["--out", "is a directory"]),
        (["--csv", str(tmp_path / "dir")], ["--csv", "is a directory"]),
        (["--markdown", str(tmp_path / "file" / "t.md")], ["--markdown", "is a file, not a directory"]),
        (["--plots", str(tmp_path / "file")], ["--plots", "not a directory"]),
        (["--out", str(tmp_path / ("n" * 240 + ".json"))], ["--out", "too long"]),
        (["--out", str(tmp_path / "a.json"), "--csv", str(tmp_path / "a.json")], ["the same file as --out"]),
        (["--out", str(scen)], ["the same file as --scenarios"]),
    ]
    ro = read_only_dir()
    if ro is not None:
        cases += [(["--out", str(ro / "r.json")], ["--out", "cannot write in"]),
                  (["--plots", str(ro / "figs")], ["--plots", "cannot write in"])]
    for extra, needles in cases:
        assert main([*common, *extra]) == 2, extra
        _one_line(capsys, *needles)
    assert main(["demo", "--out", str(tmp_path / "file"), "--episodes", "1", "--no-progress"]) == 2
    _one_line(capsys, "--out", "not a directory")
    assert main(["plot", "--run", str(tmp_path / "x.json"), "--out", str(tmp_path / "file")]) == 2
    _one_line(capsys, "--out", "not a directory")


def test_io_errors_during_a_run_are_one_line_with_the_way_on(tmp_path: Path, capsys, monkeypatch) -> None:
    """A disk that fills up while the outputs are written: one line, exit 2, the journal kept for --resume."""
    import errno

    from impact_gym.baselines import runfiles
    from impact_gym.baselines.cli import main

    def full(*a, **kw):
        raise OSError(errno.ENOSPC, "No space left on device", str(tmp_path / "run.csv"))

    monkeypatch.setattr(runfiles, "save_csv", full)
    args = ["eval", "--controller", "passive", "--scenarios", str(_scenarios(tmp_path)), "--no-progress",
            "--out", str(tmp_path / "run.json"), "--csv", str(tmp_path / "run.csv")]
    assert main(args) == 2
    _one_line(capsys, "No space left on device", "--resume")
    monkeypatch.undo()
    assert main([*args, "--resume"]) == 0
    assert (tmp_path / "run.csv").is_file() and not (tmp_path / "run.json.partial.jsonl").exists()


def test_run_files_are_bound_by_their_run_id(tmp_path: Path, capsys) -> None:
    from impact_gym.baselines.cli import main
    from impact_gym.baselines.runfiles import load_run

    scen = _scenarios(tmp_path)
    for name, ctrl in (("a", "passive"), ("b", "hpc")):
        assert main(["eval", "--controller", ctrl, "--scenarios", str(scen), "--no-progress", "--out",
                     str(tmp_path / f"{name}.json")]) == 0
    a, b = load_run(tmp_path / "a.json"), load_run(tmp_path / "b.json")
    assert a.meta["run_id"] != b.meta["run_id"]
    # b's traces beside a's records (a kill between the two renames): refused, by plot too.
    (tmp_path / "a.npz").write_bytes((tmp_path / "b.npz").read_bytes())
    with pytest.raises(ValueError, match="are of different runs"):
        load_run(tmp_path / "a.json")
    assert main(["plot", "--run", str(tmp_path / "a.json"), "--out", str(tmp_path / "figs")]) == 2
    _one_line(capsys, "different runs")
    assert not (tmp_path / "figs").exists() or not list((tmp_path / "figs").iterdir())
    # A torn or foreign npz: one line.
    for content in ((tmp_path / "b.npz").read_bytes()[:300], b"not an npz"):
        (tmp_path / "a.npz").write_bytes(content)
        assert main(["plot", "--run", str(tmp_path / "a.json"), "--out", str(tmp_path / "figs")]) == 2
        _one_line(capsys, "a.npz")
    # Files from before run ids (neither has one) are read as before.
    data = json.loads((tmp_path / "b.json").read_text())
    del data["meta"]["run_id"]
    (tmp_path / "old.json").write_text(json.dumps(data))
    import numpy as np

    with np.load(tmp_path / "b.npz") as z:
        np.savez(tmp_path / "old.npz", **{k: z[k] for k in z.files if k != "run_id"})
    assert len(load_run(tmp_path / "old.json").traces) == len(b.traces)


def _journal_after_episodes(tmp_path: Path, args: list[str]) -> Path:
    from faults import run_killed

    from impact_gym.baselines.journal import journal_path

    assert run_killed("replace", 2, args)  # dies at the npz rename: every episode is in the journal
    return journal_path(Path(args[args.index("--out") + 1]))


@pytest.mark.parametrize("damage", ["checksum", "trace", "not json"])
def test_a_corrupt_journal_line_costs_its_episode_only(tmp_path: Path, damage: str, capsys, monkeypatch) -> None:
    from faults import comparable_records

    from impact_gym.baselines import episode_tasks
    from impact_gym.baselines.cli import main

    common = ["compare", "--controllers", "passive,hpc", "--scenarios", str(_scenarios(tmp_path)), "--no-progress"]
    assert main([*common, "--out", str(tmp_path / "ref.json")]) == 0
    args = [*common, "--out", str(tmp_path / "run.json")]
    journal = _journal_after_episodes(tmp_path, args)
    lines = journal.read_bytes().splitlines(keepends=True)
    i = next(n for n, ln in enumerate(lines) if b'"controller": "hpc"' in ln)
    if damage == "checksum":
        lines[i] = lines[i].replace(b'"return": -', b'"return": -1', 1)
    elif damage == "trace":
        a = lines[i].index(b'"trace_npz": "') + 40
        lines[i] = lines[i][:a] + b"!!!!" + lines[i][a + 4:]
    else:
        lines[i] = b"{ broken\n"
    journal.write_bytes(b"".join(lines))
    played = []
    real = episode_tasks.run_episode  # where every backend's worker plays an episode

    def spy(*a, **kw):
        played.append((kw["controller_name"], kw["scenario_name"]))
        return real(*a, **kw)

    monkeypatch.setattr(episode_tasks, "run_episode", spy)
    assert main([*args, "--resume"]) == 0
    err = capsys.readouterr().err
    assert f"impact-gym: warning: journal {journal}: line {i + 1} is corrupt" in err and "Traceback" not in err
    assert [p for p in played if p[0] != "oracle"] == [("hpc", "light fast")]  # only the damaged episode again
    assert comparable_records(tmp_path / "run.json") == comparable_records(tmp_path / "ref.json")
    assert not journal.exists()


def test_a_corrupt_journal_header_is_refused(tmp_path: Path, capsys) -> None:
    from impact_gym.baselines.cli import main

    args = ["eval", "--controller", "passive", "--scenarios", str(_scenarios(tmp_path)), "--no-progress",
            "--out", str(tmp_path / "run.json")]
    journal = _journal_after_episodes(tmp_path, args)
    lines = journal.read_bytes().splitlines(keepends=True)
    journal.write_bytes(lines[0][:30] + b"\n" + b"".join(lines[1:]))
    assert main([*args, "--resume"]) == 2
    _one_line(capsys, "header line is corrupt", "delete it to start over")


def test_a_live_run_is_told_apart_from_an_interrupted_one(tmp_path: Path, capsys) -> None:
    from impact_gym.baselines.cli import main

    out = tmp_path / "run.json"
    args = ["eval", "--controller", "passive", "--scenarios", str(_scenarios(tmp_path)), "--no-progress",
            "--out", str(out)]
    ctx = multiprocessing.get_context("fork")
    ready, release = ctx.Event(), ctx.Event()
    holder = ctx.Process(target=_hold, args=(str(out), ready, release))
    holder.start()
    try:
        assert ready.wait(30)
        assert main(args) == 2
        _one_line(capsys, "being written by another impact-gym run now", f"pid {holder.pid}")
        assert not (tmp_path / "run.json.partial.jsonl").exists()  # refused before anything was written
    finally:
        release.set()
        holder.join(30)
    _journal_after_episodes(tmp_path, args)  # a run killed after its episodes
    assert main(args) == 2
    _one_line(capsys, "an interrupted run of this output left it", "--resume")
    assert main([*args, "--resume"]) == 0


def test_kills_at_every_stage_of_writing_lose_and_mix_nothing(tmp_path: Path, monkeypatch) -> None:
    """A compare run (JSON, npz, CSV, figures, markdown) killed at each of its file operations in turn, over an
    output holding an older run: the pair on disk is never one run's traces under another's records (it reads
    consistently or is refused), and ``--resume`` ends with exactly the uninterrupted run's records. (Figures
    are written as placeholders through the same atomic write: drawing them would take 1-3 s each;
    ``benchmarks/fault_attacks.py`` kills runs drawing real ones.)"""
    import numpy as np
    from faults import comparable_records, run_killed

    from impact_gym.baselines import plots
    from impact_gym.baselines.cli import main
    from impact_gym.baselines.runfiles import load_run
    from impact_gym.fileio import atomic_write

    def placeholder(name, runs, out_path, **kw):
        with atomic_write(out_path, "wb") as fh:
            fh.write(name.encode())
        return out_path

    monkeypatch.setattr(plots, "plot_scenario", placeholder)

    scen = _scenarios(tmp_path)
    common = ["compare", "--controllers", "passive,hpc", "--scenarios", str(scen), "--no-progress"]

    def outputs(d: Path) -> list[str]:
        return ["--out", str(d / "run.json"), "--csv", str(d / "run.csv"), "--plots", str(d / "figs"),
                "--markdown", str(d / "t.md")]

    ref_dir = tmp_path / "ref"
    assert main([*common, *outputs(ref_dir)]) == 0
    reference = comparable_records(ref_dir / "run.json")
    stages = 0
    for mode in ("replace", "unlink", "journal", "torn"):
        for k in range(1, 40):
            d = tmp_path / f"{mode}{k}"
            older = ["compare", "--controllers", "hpc", "--scenarios", str(scen), "--no-progress"]
            assert main([*older, *outputs(d)]) == 0  # the output holds an older, different run
            if not run_killed(mode, k, [*common, *outputs(d)]):
                break
            stages += 1
            try:
                run = load_run(d / "run.json")
            except ValueError as exc:
                assert "different runs" in str(exc), exc
            else:
                for rec, tr in zip(run.records, run.traces, strict=True):
                    assert abs(float(np.sum(tr["reward"])) - rec["return"]) <= 1e-9 * max(1.0, abs(rec["return"]))
            assert main([*common, *outputs(d), "--resume"]) == 0, (mode, k)
            assert comparable_records(d / "run.json") == reference, (mode, k)
            assert len(load_run(d / "run.json").traces) == len(reference)
    assert stages >= 20


def test_journal_lines_are_flushed_at_once_and_fsynced_per_interval(tmp_path: Path, monkeypatch) -> None:
    # Every line reaches the OS when written (a killed process loses nothing: the kill tests above); the fsync,
    # which made the driver's cost per result the limit of a large run, is at most once per FSYNC_INTERVAL_S
    # and on close.
    import impact_gym.baselines.journal as journal_mod
    from impact_gym.baselines.suites import random_suite

    synced: list[int] = []
    monkeypatch.setattr(journal_mod.os, "fsync", lambda fd: synced.append(fd))
    suite = random_suite(2, seed=0)
    header = journal_mod.journal_header(suite, [e.seed for e in suite], ["eppc"], None, 1e-4, {}, False)
    path = tmp_path / "run.json.partial.jsonl"
    jr = journal_mod.EvalJournal.open(path, header, False)
    synced.clear()  # the header's atomic write syncs too
    record = {"controller": "eppc", "scenario_name": suite[0].name, "seed": suite[0].seed, "peak_force": 1.0}
    for _ in range(50):
        jr.add_episode(record, None)
    assert len(path.read_text().splitlines()) == 51  # header + 50 lines, all readable before any fsync
    assert len(synced) <= 1  # 50 appends within a second: not one fsync each
    monkeypatch.setattr(journal_mod, "FSYNC_INTERVAL_S", 0.0)
    jr.add_episode(record, None)
    assert len(synced) >= 1
    n = len(synced)
    jr.close()
    assert len(synced) == n + 1  # close syncs what is left
