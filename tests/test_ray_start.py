"""RayBackend's background start against a stand-in ``ray`` module (deterministic: the test decides when Ray is
"up"), and the local pool's SIGTERM handling after a Ray start. The real engine: tests/test_parallel.py."""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys
import threading
from types import SimpleNamespace
from typing import Any

import pytest

from impact_gym.baselines import parallel
from impact_gym.baselines.parallel import ProcessBackend, RayBackend, ordered_map

NICENESS = "RAY_worker_niceness"  # Ray's environment variable for its worker_niceness config entry


class Ref:
    """A stand-in object reference (hashable, as Ray's): a task's value, computed when it was sent."""

    def __init__(self, value: Any) -> None:
        self.value = value


class FakeRay:
    """The part of ``ray`` that ``RayBackend`` uses; ``init`` runs ``on_init`` (block, fail) before Ray is up.
    ``played`` lists the items the "Ray tasks" played."""

    def __init__(self, on_init=None) -> None:
        self.on_init = on_init
        self.held = threading.Event()  # cleared: the tasks' results are not back yet (``wait`` with a timeout)
        self.held.set()
        self.chunks: list[int] = []  # the items of each task sent
        self.init_calls = 0
        self.shutdowns = 0
        self.up = False
        self.played: list[Any] = []
        self.exceptions = SimpleNamespace(RayTaskError=type("RayTaskError", (Exception,), {}))

    def is_initialized(self) -> bool:
        return self.up

    def init(self, **kwargs: Any) -> None:
        self.init_calls += 1
        self.kwargs = kwargs
        self.niceness_env = os.environ.get(NICENESS)
        if self.on_init is not None:
            self.on_init()
        self.up = True

    def shutdown(self) -> None:
        self.up = False
        self.shutdowns += 1

    def cluster_resources(self) -> dict[str, float]:
        return {"CPU": 2.0}

    def remote(self, **options: Any):
        def wrap(chunk_fn):
            def send(fn, items):
                self.played.extend(items)
                self.chunks.append(len(items))
                return Ref(chunk_fn(fn, items))
            return SimpleNamespace(remote=send)
        return wrap

    def put(self, value: Any) -> Any:
        return value

    def wait(self, refs: list, num_returns: int, timeout: float | None = None) -> tuple[list, list]:
        if not self.held.wait(timeout):
            return [], refs
        return refs[:num_returns], refs[num_returns:]

    def get(self, ref: Ref) -> Any:
        return ref.value

    def cancel(self, ref: Ref, force: bool) -> None:
        pass


@pytest.fixture
def fake_ray(monkeypatch):
    """``RayBackend`` on a ``FakeRay`` (built by the test with its ``on_init``); no start left open after."""
    made: list[FakeRay] = []

    def install(on_init=None) -> FakeRay:
        fake = FakeRay(on_init)
        monkeypatch.setattr(parallel, "import_ray", lambda: fake)
        made.append(fake)
        return fake

    yield install
    assert parallel._shared_start is None, "a test left a Ray start open"


def test_one_start_per_process_shared_by_backends_and_stopped_by_the_last(fake_ray) -> None:
    go = threading.Event()
    fake = fake_ray(on_init=go.wait)
    first = RayBackend("local", workers=2)
    second = RayBackend("local", workers=2)  # while the first one's start is under way
    with pytest.raises(ValueError) as err:
        RayBackend("auto")
    assert str(err.value) == "--ray auto: this process already runs Ray for --ray local (workers=2); close " \
                             "that backend first"
    with pytest.raises(ValueError, match=r"^--ray local: this process already runs Ray for --ray local"):
        RayBackend("local", workers=1)
    go.set()
    assert first.workers == 2 and fake.init_calls == 1
    first.close()
    first.close()  # idempotent: does not count as the second backend's close
    assert fake.up and fake.shutdowns == 0  # the second backend still uses it
    assert ordered_map(abs, [-1, -2, -3], second) == [1, 2, 3] and fake.played == [-1, -2, -3]
    second.close()
    assert not fake.up and fake.shutdowns == 1
    third = RayBackend("auto")  # after the last close a new start is allowed
    third.close()
    assert fake.init_calls == 2
    logger = logging.getLogger("ray._private.worker")
    assert sum(isinstance(f, parallel._QuietThreadedInit) for f in logger.filters) == 1  # added once


def test_the_driver_plays_until_ray_is_up_then_ray_the_rest_each_item_once(fake_ray) -> None:
    go = threading.Event()
    fake = fake_ray(on_init=go.wait)
    backend = RayBackend("local", workers=2, chunk=2)
    in_driver: list[int] = []

    def fn(x: int) -> int:
        if not fake.played:  # not yet sent to Ray: the driver plays it
            in_driver.append(x)
        if x == 2:  # Ray is "up" after the driver's third item
            go.set()
            backend._start._done.wait()
        return 10 * x

    try:
        assert ordered_map(fn, list(range(9)), backend) == [10 * x for x in range(9)]
    finally:
        backend.close()
    assert backend.in_driver == 3 and in_driver == [0, 1, 2]
    assert fake.played == list(range(3, 9))  # every other item once, as Ray tasks


def test_until_rays_first_result_the_driver_plays_the_last_items(fake_ray) -> None:
    # Ray is up after the driver's first item; its first task's result is back only after the driver played
    # two more items, from the back; then Ray plays the rest, each item once.
    go = threading.Event()
    fake = fake_ray(on_init=go.wait)
    fake.held.clear()
    backend = RayBackend("local", workers=2, window=1, chunk=2)
    in_driver: list[int] = []

    def fn(x: int) -> int:
        if x not in fake.played:
            in_driver.append(x)
        if x == 0:
            go.set()
            backend._start._done.wait()
        if len(in_driver) == 3:
            fake.held.set()
        return 10 * x

    try:
        assert ordered_map(fn, list(range(9)), backend) == [10 * x for x in range(9)]
        assert not backend.driver_fill  # off from Ray's first result on: a second map is all Ray tasks
        assert ordered_map(fn, [1, 2, 3], backend) == [10, 20, 30]
    finally:
        backend.close()
    assert in_driver == [0, 8, 7] and backend.in_driver == 3
    assert fake.played == [1, 2, 3, 4, 5, 6, 1, 2, 3]


def test_ray_tasks_shrink_to_one_item_at_the_end(fake_ray) -> None:
    fake = fake_ray()
    backend = RayBackend("local", workers=2)
    try:
        backend._start.ready(None)  # Ray is up: every item is a Ray task
        assert ordered_map(abs, list(range(-300, 0)), backend) == list(range(300, 0, -1))
    finally:
        backend.close()
    assert sum(fake.chunks) == 300 and fake.played == list(range(-300, 0))
    assert fake.chunks[0] == 300 // 32 and fake.chunks == sorted(fake.chunks, reverse=True)
    assert fake.chunks[-60:] == [1] * 60  # fewer than 64 items left: one a task


def test_a_local_start_skips_the_monitors_where_ray_lets_it(fake_ray) -> None:
    # Ray's private RayParams takes no_monitor / include_log_monitor: during ray.init (the local start only) it
    # gets them as defaults, and has its own constructor back after. Without it (another Ray), the start is the
    # plain one.
    class RayParams:
        def __init__(self, num_cpus=None, no_monitor=False, include_log_monitor=None) -> None:
            self.no_monitor, self.include_log_monitor = no_monitor, include_log_monitor

    made: list[Any] = []
    fake = fake_ray(on_init=lambda: made.append(RayParams(num_cpus=2)))
    fake._private = SimpleNamespace(parameter=SimpleNamespace(RayParams=RayParams))
    original = RayParams.__init__
    RayBackend("local").close()
    RayBackend("auto").close()  # joins a cluster: nothing to change there
    assert [(p.no_monitor, p.include_log_monitor) for p in made] == [(True, False), (False, None)]
    assert RayParams.__init__ is original and RayParams(include_log_monitor=True).include_log_monitor is True
    with parallel._without_monitors(SimpleNamespace()) as lean:  # no ray._private: the plain start
        assert lean is False
    del RayParams.__init__  # a RayParams without those parameters: left alone
    with parallel._without_monitors(fake) as lean:
        assert lean is False


def test_a_failed_start_is_raised_even_when_the_driver_played_every_item(fake_ray) -> None:
    go = threading.Event()

    def no_cluster() -> None:
        go.wait()
        raise ConnectionError("Could not find any running Ray instance.\nPlease specify the one to connect to.")

    fake_ray(on_init=no_cluster)
    backend = RayBackend("auto")
    seen: list[int] = []

    def quick(x: int) -> int:
        if x == 3:
            go.set()  # the start fails after the last item was played
        return x

    try:
        with pytest.raises(ValueError) as err:
            ordered_map(quick, [1, 2, 3], backend, on_result=lambda i, r: seen.append(r))
    finally:
        backend.close()
    assert str(err.value) == "--ray auto: cannot connect to a Ray cluster there (Could not find any running Ray " \
                             "instance.)"
    assert seen == [1, 2, 3]  # what was played was handed over before the error


def test_the_sigterm_handler_a_start_installs_is_restored_by_its_stop(fake_ray) -> None:
    fake_ray()
    if threading.current_thread() is not threading.main_thread():
        pytest.skip("signal handlers are set from the main thread only")
    before = signal.signal(signal.SIGTERM, signal.SIG_DFL)
    try:
        backend = RayBackend("local")
        assert signal.getsignal(signal.SIGTERM) is parallel._exit_on_sigterm  # as ray.init in the main thread
        backend.close()
        assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL
    finally:
        signal.signal(signal.SIGTERM, before)


def test_a_local_start_runs_rays_workers_at_the_drivers_priority(fake_ray, monkeypatch) -> None:
    # Through Ray's environment variable (a Ray without that config entry ignores it), not _system_config (an
    # unknown key there stops Ray's GCS); set for the start only, and never over the user's own.
    fake = fake_ray()
    monkeypatch.delenv(NICENESS, raising=False)
    RayBackend("local").close()
    assert fake.niceness_env == "0" and "_system_config" not in fake.kwargs
    assert NICENESS not in os.environ
    RayBackend("auto").close()  # another machine's Ray: its own settings
    assert fake.niceness_env is None
    monkeypatch.setenv(NICENESS, "5")
    RayBackend("local").close()
    assert fake.niceness_env == "5" and os.environ[NICENESS] == "5"


def test_window_and_chunk_are_checked(fake_ray) -> None:
    fake_ray()
    for bad in (0, -1, 2.0, True):
        for field, kwargs in (("window", {"window": bad}), ("chunk", {"chunk": bad})):
            with pytest.raises(ValueError) as err:
                RayBackend("local", **kwargs)
            assert str(err.value) == f"{field} must be an integer >= 1 or None, got {bad!r}"
        with pytest.raises(ValueError, match=rf"^window must be an integer >= 1 or None, got {bad!r}$"):
            ProcessBackend(2, window=bad)
    assert parallel._shared_start is None  # refused before any start


KILL_AFTER_RAY = """
import signal, sys, time
from impact_gym.baselines.parallel import ProcessBackend
signal.signal(signal.SIGTERM, lambda signum, frame: sys.exit(signum))  # what ray.init leaves in the process
backend = ProcessBackend(1)
procs = list(backend._pool._processes.values())
futures = [backend._pool.submit(time.sleep, 20.0) for _ in range(3)]  # one running, the next queued
time.sleep(0.5)
t0 = time.perf_counter()
backend.close(kill=True)
print(time.perf_counter() - t0, [p.exitcode for p in procs])
"""


def test_an_interrupted_pool_stops_at_once_after_ray_set_its_sigterm_handler() -> None:
    # The workers inherit the parent's SIGTERM handler; with Ray's (sys.exit) terminate raised SystemExit in
    # the task, the executor caught it, and the worker played the queued sleeps on (20 s each).
    out = subprocess.run([sys.executable, "-c", KILL_AFTER_RAY], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    seconds, codes = out.stdout.split(maxsplit=1)
    assert codes.strip() == f"[{-signal.SIGTERM}]"  # killed by the signal, not a worker that exited by itself
    assert float(seconds) < 10.0  # not the queued 20 s sleep
