"""Parallel execution (baselines.parallel, baselines.episode_tasks): order, errors, and episodes that are the
same bit for bit in this process, on a local process pool and as Ray tasks (a real local Ray instance)."""

from __future__ import annotations

import json
import math
import os
import sys

import numpy as np
import pytest

from impact_gym.baselines.episode_tasks import EpisodeSpec, check_controller, play
from impact_gym.baselines.parallel import (
    RAY_MISSING,
    ProcessBackend,
    RayBackend,
    SerialBackend,
    check_workers,
    chunk_size,
    default_workers,
    import_ray,
    make_backend,
    ordered_map,
)
from impact_gym.baselines.suites import random_suite

ray = pytest.importorskip("ray", reason="the [ray] extra is part of make test (dev extra)")


@pytest.fixture(scope="module")
def ray_instance():
    """One local Ray instance for the module (start-up takes seconds); backends in this process reuse it."""
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


def record_json(rec: dict) -> str:
    """A record as the run file writes it (the wall-time ``decision_time_s`` left out)."""
    return json.dumps({k: v for k, v in rec.items() if k != "decision_time_s"}, sort_keys=True)


def same_results(a: list, b: list) -> bool:
    return len(a) == len(b) and all(
        record_json(x.record) == record_json(y.record) and x.trace.keys() == y.trace.keys()
        and all(x.trace[k].tobytes() == y.trace[k].tobytes() for k in x.trace) for x, y in zip(a, b, strict=True))


def specs() -> list[EpisodeSpec]:
    # Under lab realism every seed has its own sensor noise and valve draws: a worker that played the wrong
    # seed, or carried a controller's state over from another episode, would not give the same records.
    suite = random_suite(6, seed=40)
    return [EpisodeSpec(c, e.scenario.to_dict(), e.name, e.group, e.seed, env_kwargs={"realism": "lab"})
            for c in ("eppc", "hpc") for e in suite] + \
           [EpisodeSpec("oracle", e.scenario.to_dict(), e.name, e.group, e.seed) for e in suite[:3]]


def test_workers_argument() -> None:
    assert default_workers() >= 1
    assert isinstance(make_backend(workers=1), SerialBackend)
    for bad in (0, -1, 1.5, True, "2"):
        with pytest.raises(ValueError, match="--workers must be an integer >= 1"):
            check_workers(bad)
    with pytest.raises(ValueError, match="--ray must be"):
        make_backend(ray=" ")


def test_process_pool_keeps_the_order_and_reports_every_result() -> None:
    backend = ProcessBackend(2, window=3)
    seen: list[int] = []
    try:
        out = ordered_map(math.factorial, list(range(30, 0, -1)), backend, on_result=lambda i, r: seen.append(i))
    finally:
        backend.close()
    assert out == [math.factorial(n) for n in range(30, 0, -1)]
    assert sorted(seen) == list(range(30))


def test_a_failing_task_raises_its_own_error() -> None:
    backend = ProcessBackend(2)
    try:
        with pytest.raises(ValueError, match="math domain error"):
            ordered_map(math.sqrt, [4.0, 9.0, -1.0, 16.0], backend)
    finally:
        backend.close()


# Run in a pool worker (by ``exec``, a builtin: picklable by name in any start method): write the header and the
# first bytes of a 1 MiB result into the executor's result pipe, say so in a file, and hang, as a worker stopped
# while it sends an episode's trace would leave it.
HALF_A_RESULT = """
import os, struct, sys, time
frame = sys._getframe()
while "result_queue" not in frame.f_locals:
    frame = frame.f_back
os.write(frame.f_locals["result_queue"]._writer.fileno(), struct.pack("!i", 1 << 20) + b"x" * 16)
open({marker!r}, "w").close()
time.sleep(300)
"""


def test_an_interrupted_pool_stops_even_with_half_a_result_in_its_pipe(tmp_path) -> None:
    # The executor's thread waits for the rest of that message; close(kill=True) (Ctrl-C, a failing episode)
    # must still return, not hang in the executor's shutdown.
    import threading
    import time

    marker = tmp_path / "written"
    backend = ProcessBackend(1)
    backend._pool.submit(exec, HALF_A_RESULT.format(marker=str(marker)))
    deadline = time.monotonic() + 60
    while not marker.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert marker.exists()
    closer = threading.Thread(target=backend.close, kwargs={"kill": True}, daemon=True)
    closer.start()
    closer.join(60)
    assert not closer.is_alive(), "ProcessBackend.close(kill=True) hung"


def test_episodes_are_identical_in_process_and_on_a_pool() -> None:
    items = specs()
    serial = ordered_map(play, items, SerialBackend())
    backend = make_backend(workers=2)
    try:
        pooled = ordered_map(play, items, backend)
    finally:
        backend.close()
    assert [r.record["seed"] for r in pooled] == [s.seed for s in items]
    assert len({r.record["peak_force"] for r in serial}) > 3  # different episodes, not one repeated
    assert same_results(serial, pooled)


def test_episodes_are_identical_as_ray_tasks(ray_instance) -> None:
    items = specs()
    backend = make_backend(ray="local")  # Ray is initialised (the fixture): used as it is, not shut down
    try:
        assert backend.workers == 2
        remote = ordered_map(play, items, backend)
        with pytest.raises(ValueError, match="math domain error"):  # the task's own exception, not Ray's wrapper
            ordered_map(math.sqrt, [1.0, -1.0], backend)
    finally:
        backend.close()
    assert ray_instance.is_initialized()
    assert same_results(ordered_map(play, items, SerialBackend()), remote)


def test_ray_chunks_keep_the_order_and_every_item(ray_instance) -> None:
    # Consecutive items share a task; results come back per item, in the items' order, none lost or repeated,
    # whatever the chunk (1, one that does not divide the items, more than all of them); a failing item in a
    # chunk still raises its own exception.
    items = list(range(-23, 0))
    for chunk in (1, 4, 7, 50, None):
        backend = RayBackend("local", chunk=chunk)
        seen: list[int] = []
        try:
            out = ordered_map(abs, items, backend, on_result=lambda i, r, seen=seen: seen.append(i))
            with pytest.raises(ValueError, match="math domain error"):
                ordered_map(math.sqrt, [4.0, 1.0, -1.0, 9.0], backend)
        finally:
            backend.close()
        assert out == [abs(x) for x in items] and sorted(seen) == list(range(len(items)))
    # The items of a failing chunk before the failure still come back (a journalled run keeps them).
    backend = RayBackend("local", chunk=4)
    got: list[int] = []
    try:
        with pytest.raises(ValueError, match="math domain error"):
            ordered_map(math.sqrt, [4.0, 1.0, -1.0, 9.0], backend, on_result=lambda i, r: got.append(i))
    finally:
        backend.close()
    assert got == [0, 1]
    with pytest.raises(ValueError, match="chunk must be an integer >= 1 or None, got 0"):
        RayBackend("local", chunk=0)
    assert [chunk_size(n, 2) for n in (1, 31, 32, 640, 10**6)] == [1, 1, 1, 20, 64]


DESCENDANTS = """
def descendants(root=None):
    # {pid: command line} of the descendants of this process (or of root): Ray's GCS, raylet, agents, workers
    kids = {}
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{pid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
            with open(f"/proc/{pid}/cmdline") as f:
                cmd = f.read().replace(chr(0), " ")
        except OSError:
            continue
        if fields[0] != "Z":  # a zombie has exited
            kids.setdefault(int(fields[1]), {})[int(pid)] = cmd
    out, todo = {}, [root or os.getpid()]
    while todo:
        for pid, cmd in kids.get(todo.pop(), {}).items():
            out[pid] = cmd
            todo.append(pid)
    return out
"""

_HELPERS: dict = {"os": os}
exec(DESCENDANTS, _HELPERS)  # the scripts' helper, here too (Linux /proc)
descendants = _HELPERS["descendants"]


def alive(pid: int) -> bool:
    """Whether ``pid`` runs (not gone, not a zombie)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def wait_gone(pids: list[int], timeout_s: float = 5.0) -> list[int]:
    """The ``pids`` still alive after up to ``timeout_s`` (orphans are reaped by init a moment after their parent
    exits)."""
    import time

    deadline = time.monotonic() + timeout_s
    while any(alive(pid) for pid in pids) and time.monotonic() < deadline:
        time.sleep(0.1)
    return [pid for pid in pids if alive(pid)]


FRESH_START = """
import json, os, sys
from impact_gym.baselines import parallel
from impact_gym.baselines.episode_tasks import EpisodeSpec, play
from impact_gym.baselines.parallel import RayBackend, SerialBackend, ordered_map
from impact_gym.baselines.suites import random_suite
import ray
""" + DESCENDANTS + """
suite = random_suite(12, seed=40)
items = [EpisodeSpec(c, e.scenario.to_dict(), e.name, e.group, e.seed, env_kwargs={"realism": "lab"})
         for c in ("oracle-realism", "eppc", "hpc") for e in suite]
backend = RayBackend("local", workers=2)
try:
    assert not backend._start.ready()  # __init__ did not wait for Ray
    first = ordered_map(play, items, backend)  # the driver plays while Ray starts (Ray the rest, if it is up)
    in_driver = backend.in_driver
    assert backend.workers == 2  # waits for Ray
    backend.driver_fill = False  # off from Ray's first result on (forced: the driver may have played all above)
    again = ordered_map(play, items[::4], backend)
    assert backend.in_driver == in_driver  # every item a Ray task
    nice = ray.get(ray.remote(lambda: os.nice(0)).remote())  # a Ray worker's priority
    ray_processes = descendants()
    with parallel._without_monitors(ray) as lean:  # whether this Ray lets the start skip the monitors
        pass
finally:
    backend.close()
left = {pid: cmd for pid, cmd in descendants().items() if pid in ray_processes}
serial = ordered_map(play, items, SerialBackend())
def text(r):
    return json.dumps({k: v for k, v in r.record.items() if k != "decision_time_s"}, sort_keys=True)
def same(xs, ys):
    return [text(a) for a in xs] == [text(b) for b in ys] and all(
        a.trace.keys() == b.trace.keys() and all(a.trace[k].tobytes() == b.trace[k].tobytes() for k in a.trace)
        for a, b in zip(xs, ys))
print(json.dumps({"same": same(serial, first) and same(serial[::4], again), "in_driver": in_driver,
                  "items": len(items), "lean": lean, "ray_processes": list(ray_processes.values()),
                  "left_after_close": list(left.values()),
                  "nice": [os.nice(0), nice], "ray_up_after_close": ray.is_initialized()}))
"""


def test_a_fresh_local_ray_starts_in_the_background_and_the_run_is_the_serial_run() -> None:
    # A process without Ray: RayBackend("local") returns at once, the driver plays the first episodes while Ray
    # starts, Ray tasks the rest (and all of a second map); the records and traces are the serial run's, and
    # close shuts Ray down with every process it started.
    import os
    import subprocess

    out = subprocess.run([sys.executable, "-c", FRESH_START], capture_output=True, text=True, timeout=300,
                         env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["same"] and not got["ray_up_after_close"]
    # The driver played at least the first episode (ray.init takes seconds; the first check is at once) and at
    # most all of them (a loaded machine); that each item was played once and in its place is ``same``. The
    # driver's share against a start of known length: tests/test_ray_start.py (a stand-in ray).
    assert 0 < got["in_driver"] <= got["items"]
    assert got["nice"][0] == got["nice"][1]  # Ray's workers at the driver's priority, as the pool's
    assert "SIGTERM handler is not set" not in out.stderr
    procs = got["ray_processes"]
    assert any("raylet" in cmd for cmd in procs) and sum(cmd.startswith("ray::") for cmd in procs) >= 2
    monitors = [cmd for cmd in procs if "log_monitor.py" in cmd or "autoscaler/_private/monitor.py" in cmd]
    assert got["lean"] is True  # the installed Ray takes the private parameters (else the monitors start)
    assert monitors == []
    assert got["left_after_close"] == []  # nothing of Ray's left running (agents and workers included)


DEFERRED_STOP = """
import json, os
from impact_gym.baselines.parallel import RayBackend, deferred_ray_shutdown, ordered_map
from impact_gym.baselines import parallel
""" + DESCENDANTS + """
pids, deferred = [], []
with deferred_ray_shutdown():  # as the command line runs its commands
    for run in range(2):  # the second start waits for the first one's shut-down
        backend = RayBackend("local", workers=2)
        assert ordered_map(abs, list(range(-40, 0)), backend) == list(range(40, 0, -1))
        pids += list(descendants())
        backend.close()  # begins the shut-down only
        deferred.append(len(parallel._stopping))
print(json.dumps({"pids": pids, "deferred": deferred}), flush=True)
"""


def test_a_deferred_shutdown_leaves_no_ray_process_after_the_command() -> None:
    # The command line's closes only begin Ray's shut-down (it runs while the command writes its files); a new
    # start waits for it, and the exit waits for the last one: none of Ray's processes outlives the command.
    import os
    import subprocess

    out = subprocess.run([sys.executable, "-c", DEFERRED_STOP], capture_output=True, text=True, timeout=300,
                         env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["deferred"] == [1, 1]  # each close left its shut-down running (the second start joined the first)
    assert len(got["pids"]) >= 2 * 5  # GCS, raylet, dashboard, 2 agents, 2 workers: per start

    assert wait_gone(got["pids"]) == []


def free_port() -> int:
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def test_an_address_nothing_answers_at_is_a_one_line_error(tmp_path, capsys, monkeypatch) -> None:
    # Ray itself retries such an address for minutes; the backend refuses it at once, before any episode.
    from impact_gym.baselines.cli import main

    monkeypatch.setattr(ray, "is_initialized", lambda: False)  # as in a fresh process (not the module's instance)

    address = f"127.0.0.1:{free_port()}"
    for bad in (address, f"ray://{address}"):
        with pytest.raises(ValueError) as err:
            RayBackend(bad)
        assert str(err.value).startswith(f"--ray {bad}: no Ray cluster answers there (") and "\n" not in str(err.value)
    out = tmp_path / "r.json"
    assert main(compare_argv(out, "--ray", address)) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"impact-gym: error: --ray {address}: no Ray cluster answers there") and "\n" not in err
    assert not out.exists() and not (tmp_path / "r.json.partial.jsonl").exists()


def test_a_failed_background_start_is_the_same_one_line_error(monkeypatch, tmp_path, capsys) -> None:
    # A start that fails in the background thread (here: ray.init raising as it does for `auto` without a
    # cluster) stops the map with one line naming the address, in the API and on the command line (exit 2).
    from impact_gym.baselines.cli import main

    def no_cluster(**kwargs):
        raise ConnectionError("Could not find any running Ray instance.\nPlease specify the one to connect to.")

    monkeypatch.setattr(ray, "is_initialized", lambda: False)
    monkeypatch.setattr(ray, "init", no_cluster)
    backend = RayBackend("auto")
    try:
        with pytest.raises(ValueError) as err:
            ordered_map(abs, list(range(-50, 0)), backend)
    finally:
        backend.close()
    assert str(err.value) == "--ray auto: cannot connect to a Ray cluster there (Could not find any running Ray " \
                             "instance.)"
    assert main(compare_argv(tmp_path / "r.json", "--ray", "auto")) == 2
    assert capsys.readouterr().err.strip() == f"impact-gym: error: {err.value}"


def test_missing_ray_is_a_one_line_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError, as without the extra
    with pytest.raises(ValueError) as err:
        import_ray()
    assert str(err.value) == RAY_MISSING and "\n" not in RAY_MISSING
    with pytest.raises(ValueError, match="pip install 'impact-gym\\[ray\\]'"):
        make_backend(ray="local")


def test_controller_check_without_building_it(tmp_path) -> None:
    check_controller("eppc")
    with pytest.raises(ValueError, match="unknown controller 'nope'"):
        check_controller("nope")
    with pytest.raises(ValueError, match="no SB3 model file"):
        check_controller(str(tmp_path / "missing.zip"))


def test_no_trace_is_sent_back_when_not_kept() -> None:
    spec = specs()[0]
    lean = play(EpisodeSpec(**{**spec.__dict__, "keep_trace": False}))
    full = play(spec)
    assert lean.trace == {} and record_json(lean.record) == record_json(full.record)
    assert np.isfinite(full.record["peak_force"])


# --------------------------------------------------------------------------------------------- the harness and CLI

def run_file(path) -> tuple[list[str], dict[str, bytes]]:
    """A run file as written: its records (JSON text, without the wall time) and its npz trace arrays (bytes;
    not the run id that binds the npz to its JSON, new every run)."""
    data = json.loads(path.read_text())
    with np.load(path.with_suffix(".npz")) as z:
        return [record_json(r) for r in data["records"]], {k: z[k].tobytes() for k in z.files if k != "run_id"}


def compare_argv(out, *extra: str) -> list[str]:
    # Three controllers and the oracle on 8 random scenarios under lab realism: every entry its own seed and
    # realism draws, the oracle reference shared by the others.
    return ["compare", "--controllers", "eppc,hpc,oracle,passive", "--suite", "random", "--episodes", "8",
            "--seed", "11", "--realism", "lab", "--no-progress", "--out", str(out), *extra]


@pytest.fixture(scope="module")
def serial_run(tmp_path_factory):
    from impact_gym.baselines.cli import main

    out = tmp_path_factory.mktemp("serial") / "run.json"
    assert main(compare_argv(out, "--workers", "1")) == 0
    return run_file(out)


def test_compare_on_two_workers_writes_the_serial_run(tmp_path, serial_run) -> None:
    from impact_gym.baselines.cli import main

    out = tmp_path / "run.json"
    assert main(compare_argv(out, "--workers", "2")) == 0
    records, traces = run_file(out)
    assert len(records) == 32 and len(traces) == 32 * 13
    assert (records, traces) == serial_run
    assert not (tmp_path / "run.json.partial.jsonl").exists()  # journal removed once the outputs are written


def test_interrupted_parallel_run_resumes_to_the_serial_run(tmp_path, serial_run, monkeypatch) -> None:
    from impact_gym.baselines import journal as journal_module
    from impact_gym.baselines.cli import main

    out = tmp_path / "run.json"
    journal = tmp_path / "run.json.partial.jsonl"
    real_add = journal_module.EvalJournal.add_episode
    calls = {"n": 0}

    def add_then_stop(self, record, trace):  # Ctrl-C after the 7th finished episode, workers still busy
        real_add(self, record, trace)
        calls["n"] += 1
        if calls["n"] == 7:
            raise KeyboardInterrupt

    monkeypatch.setattr(journal_module.EvalJournal, "add_episode", add_then_stop)
    assert main(compare_argv(out, "--workers", "2")) == 130
    monkeypatch.undo()
    lines = [json.loads(x) for x in journal.read_text().splitlines()]
    assert sum(x["type"] == "episode" for x in lines) == 7 and not out.exists()
    assert main(compare_argv(out, "--workers", "2", "--resume")) == 0
    assert run_file(out) == serial_run
    assert json.loads(out.read_text())["meta"]["resumed_episodes"] == 7


def test_ctrl_c_on_the_command_line_keeps_the_journal(tmp_path, serial_run) -> None:
    import os
    import signal
    import subprocess
    import time

    out = tmp_path / "run.json"
    journal = tmp_path / "run.json.partial.jsonl"
    cmd = [sys.executable, "-m", "impact_gym.baselines", *compare_argv(out, "--workers", "2")]
    # Many episodes, so the run is still going when it is interrupted.
    cmd[cmd.index("8")] = "40"
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "OMP_NUM_THREADS": "1"})
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        if journal.is_file() and journal.read_text().count('"type": "episode"') >= 3:
            break
        time.sleep(0.05)
    assert proc.poll() is None, "the run ended before it could be interrupted"
    proc.send_signal(signal.SIGINT)
    err = proc.communicate(timeout=120)[1]
    assert proc.returncode == 130 and "--resume" in err
    done = journal.read_text().count('"type": "episode"')
    assert 3 <= done < 160
    cmd[cmd.index("40")] = "8"  # not the same run: refused, naming what differs
    assert subprocess.run([*cmd, "--resume"], capture_output=True, text=True).returncode == 2
    cmd[cmd.index("8")] = "40"
    assert subprocess.run([*cmd, "--resume"], capture_output=True).returncode == 0
    records, _ = run_file(out)
    assert len(records) == 160 and not journal.exists()
    # The first 8 scenarios of the 40 are the serial run's 8: the same records for them (but their place in the
    # traces file).
    def placed_apart(recs: list[str]) -> list[str]:
        return [record_json({k: v for k, v in json.loads(r).items() if k != "trace_index"}) for r in recs]

    first8 = [r for r in records if json.loads(r)["seed"] < 19]
    assert placed_apart(first8) == placed_apart(serial_run[0])


def test_compare_on_ray_writes_the_serial_run(tmp_path, serial_run, ray_instance) -> None:
    from impact_gym.baselines.cli import main

    out = tmp_path / "run.json"
    assert main(compare_argv(out, "--ray", "local")) == 0
    assert run_file(out) == serial_run
    assert ray_instance.is_initialized()


RAY_OWNER = """
import logging, sys, time, ray
ray.init(address="local", num_cpus=2, include_dashboard=False, logging_level=logging.WARNING, log_to_driver=False)
print(ray.get_runtime_context().gcs_address, flush=True)
time.sleep(600)
"""


def test_compare_joining_a_running_ray_cluster_writes_the_serial_run(tmp_path, serial_run) -> None:
    # --ray ADDRESS: another process owns a Ray instance (a one-machine cluster); the command joins it (in its
    # background thread), plays there and writes the serial run; the cluster is left running.
    import os
    import subprocess

    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    owner = subprocess.Popen([sys.executable, "-c", RAY_OWNER], stdout=subprocess.PIPE, text=True, env=env)
    try:
        address = owner.stdout.readline().strip()
        assert address, "the Ray owner did not start"
        out = tmp_path / "run.json"
        cmd = [sys.executable, "-m", "impact_gym.baselines", *compare_argv(out, "--ray", address)]
        run = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env)
        assert run.returncode == 0, run.stderr
        assert run_file(out) == serial_run
        assert owner.poll() is None  # joining did not stop the cluster
        ray_pids = list(descendants(owner.pid))
    finally:
        # SIGTERM: ray.init's handler exits through ray.shutdown (a SIGKILL left Ray's two agents running).
        owner.terminate()
        try:
            owner.wait(timeout=60)
        except subprocess.TimeoutExpired:
            owner.kill()
            owner.wait(timeout=60)
    assert wait_gone(ray_pids) == []


def test_bad_workers_and_missing_ray_on_the_command_line(tmp_path, capsys, monkeypatch) -> None:
    from impact_gym.baselines.cli import main

    assert main(compare_argv(tmp_path / "r.json", "--workers", "0")) == 2
    assert "--workers must be an integer >= 1, got 0" in capsys.readouterr().err
    monkeypatch.setitem(sys.modules, "ray", None)
    assert main(compare_argv(tmp_path / "r.json", "--ray", "local")) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"impact-gym: error: {RAY_MISSING}"


def test_track_reference_runs_in_workers_as_in_process() -> None:
    # Under realism, oracle-realism's own episodes are the track references, played as tasks like the oracle's.
    from impact_gym.baselines.evaluate import evaluate

    suite = random_suite(3, seed=70)
    kwargs = {"progress": False, "env_kwargs": {"realism": "lab"}}
    one = evaluate(["oracle-realism", "hpc"], suite, workers=1, **kwargs)
    two = evaluate(["oracle-realism", "hpc"], suite, workers=2, **kwargs)
    assert [record_json(r) for r in one.records] == [record_json(r) for r in two.records]
    assert all(r["track_peak_force_ratio"] == 1.0 for r in two.records if r["controller"] == "oracle-realism")
    assert all(np.isfinite(r["track_peak_force_ratio"]) for r in two.records)
