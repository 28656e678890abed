"""Where the work runs: one function mapped over a list of items, in this process, on a local process pool or
on a Ray cluster, with the results handed back as they finish and collected in the order of the items.

    backend = make_backend(workers=2)            # or make_backend(ray="local"), make_backend(ray="HOST:6379")
    try:
        results = ordered_map(fn, items, backend, on_result=lambda i, r: ...)
    finally:
        backend.close()

``fn`` must be a module-level function (the process pool pickles it by name, Ray by reference) and the items
and results picklable. ``on_result(index, result)`` runs in the calling process, in completion order, as soon as
a result arrives (the harness writes its journal and advances its progress bar there); ``ordered_map`` returns
the results in the order of ``items`` whatever the backend, so a parallel run writes exactly what a serial one
does.

Backends (``make_backend``):

- ``SerialBackend``: in this process, in order (``workers=1``);
- ``ProcessBackend(workers)``: a ``concurrent.futures.ProcessPoolExecutor`` of ``workers`` processes, started
  at once: forked from a process that has one thread (no imports or numba loading again: a worker is ready in
  milliseconds), else from a ``forkserver`` (forking a threaded process can deadlock). Scripts that use it
  need the usual ``if __name__ == "__main__":`` guard. Workers ignore SIGINT, so Ctrl-C reaches the calling
  process only, which stops the pool and keeps what has finished;
- ``RayBackend(address)``: consecutive items in Ray tasks (``num_cpus=1``; ``chunk`` items a task, by default
  ``chunk_size`` of the items left: about 16 tasks per worker over them, at most 64 items, one at the end).
  ``address="local"`` starts a Ray instance on this machine (``num_cpus=workers`` when given; it prestarts one
  worker process per CPU; without the autoscaler monitor and the log monitor where Ray lets it:
  ``_without_monitors``) and shuts it down on ``close``; any other address joins that cluster
  (``ray.init(address=...)``: ``HOST:6379``, ``ray://HOST:10001``, ``auto``); when Ray is already initialised
  in this process it is used as it is. Ray starts or joins in a background thread (seconds): the constructor
  returns at once and the driver plays the first items itself until Ray is up, then sends the rest as tasks
  and, until the first task's result is back (``driver_fill``: Ray's workers import and warm up first), plays
  the last items (``in_driver`` counts what the driver played); a map whose items the driver played all waits
  for the start before it returns. A ``HOST:PORT`` nothing answers at is refused at once; a start that fails
  stops the map at the next item (or before it returns); both as a one-line ``ValueError`` naming the address.
  A process starts Ray once: backends built while that start is open (same address and workers) share it, the
  last to close shuts it down; one for another address or worker count is a
  ``ValueError``. Ray is the optional ``[ray]`` extra, imported only here.

At most ``window`` items (Ray: tasks) are in flight at once (default 4 per worker), so a run of 100 000 episodes
holds a few dozen pending results (Ray: a few hundred), not 100 000. A task that raises stops the map: the
exception (a Ray task's original exception, not Ray's wrapper) is raised in the caller once the backend has
stopped.
"""

from __future__ import annotations

import atexit
import concurrent.futures as cf
import contextlib
import functools
import inspect
import logging
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any, Protocol, TypeVar

T = TypeVar("T")
R = TypeVar("R")

RAY_MISSING = "--ray needs the optional Ray extra: pip install 'impact-gym[ray]' (ray is not installed here)"


def default_workers() -> int:
    """The cores this process may run on (``os.sched_getaffinity``; ``os.cpu_count`` where there is none)."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except AttributeError:  # not on Linux
        return max(os.cpu_count() or 1, 1)


def check_workers(workers: Any) -> int:
    """``workers`` as an integer >= 1; ``ValueError`` naming the field otherwise."""
    if not isinstance(workers, int) or isinstance(workers, bool) or workers < 1:
        raise ValueError(f"--workers must be an integer >= 1, got {workers!r}")
    return workers


def check_optional_count(name: str, value: Any) -> int | None:
    """``value`` (``window``, ``chunk``) as ``None`` or an integer >= 1; ``ValueError`` naming ``name``."""
    if value is not None and (not isinstance(value, int) or isinstance(value, bool) or value < 1):
        raise ValueError(f"{name} must be an integer >= 1 or None, got {value!r}")
    return value


class Backend(Protocol):
    """Runs ``fn`` on every item; yields ``(index, result)`` in completion order."""

    workers: int

    def imap_unordered(self, fn: Callable[[T], R], items: Sequence[T]) -> Iterator[tuple[int, R]]: ...

    def close(self) -> None: ...


class SerialBackend:
    """Every item in this process, in order."""

    workers = 1

    def imap_unordered(self, fn: Callable[[T], R], items: Sequence[T]) -> Iterator[tuple[int, R]]:
        for i, item in enumerate(items):
            yield i, fn(item)

    def close(self) -> None:
        pass


def _worker_init() -> None:
    # Ctrl-C goes to the whole process group: only the parent handles it (it stops the pool, keeps the results).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # A SIGTERM handler inherited from the parent (Ray's: sys.exit) would turn close(kill=True)'s terminate into
    # a SystemExit that the executor catches inside the task, and the worker would play on: SIGTERM kills.
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    os.environ.setdefault("OMP_NUM_THREADS", "1")


def _context(preload: Sequence[str]) -> Any:
    """``fork`` from a process with one thread (the workers start at once, with everything imported), else
    ``forkserver`` with ``preload`` imported in the server (forking a threaded process can deadlock), else
    ``spawn``."""
    methods = mp.get_all_start_methods()
    if "fork" in methods and threading.active_count() == 1:
        return mp.get_context("fork")
    if "forkserver" in methods:
        ctx = mp.get_context("forkserver")
        if preload:
            ctx.set_forkserver_preload(list(preload))
        return ctx
    return mp.get_context("spawn")


class ProcessBackend:
    """A pool of ``workers`` local processes (module docstring)."""

    def __init__(self, workers: int, window: int | None = None, preload: Sequence[str] = ()) -> None:
        self.workers = check_workers(workers)
        self.window = check_optional_count("window", window) or 4 * self.workers
        self._pool = cf.ProcessPoolExecutor(max_workers=self.workers, mp_context=_context(preload),
                                            initializer=_worker_init)
        # Start the workers now (a forked pool starts them all at its first task), before the caller starts
        # threads of its own (a progress bar).
        for fut in [self._pool.submit(os.getpid) for _ in range(self.workers)]:
            fut.result()

    def imap_unordered(self, fn: Callable[[T], R], items: Sequence[T]) -> Iterator[tuple[int, R]]:
        pending: dict[cf.Future, int] = {}
        todo = iter(enumerate(items))
        try:
            while True:
                for i, item in todo:
                    pending[self._pool.submit(fn, item)] = i
                    if len(pending) >= self.window:
                        break
                if not pending:
                    return
                done, _ = cf.wait(pending, return_when=cf.FIRST_COMPLETED)
                for fut in done:
                    yield pending.pop(fut), fut.result()
        except BaseException:
            self.close(kill=True)
            raise

    def close(self, kill: bool = False) -> None:
        """Stop the pool; ``kill``: without waiting for the episodes in progress (an interruption)."""
        if kill:
            # The executor has no public way to stop running tasks; their results are not wanted any more.
            procs = list(getattr(self._pool, "_processes", {}).values())
            for proc in procs:
                proc.terminate()
            for proc in procs:
                proc.join(timeout=10.0)
            # A worker stopped while it wrote a result (an episode's trace: long) leaves half a message in the
            # result pipe, and the executor's thread, which shutdown joins, waits for the rest forever. With the
            # workers gone, closing this process' copy of the pipe's writing end turns that wait into an
            # end-of-file, which the executor takes for a broken pool and stops.
            writer = getattr(getattr(self._pool, "_result_queue", None), "_writer", None)
            if writer is not None:
                writer.close()
        self._pool.shutdown(wait=True, cancel_futures=True)


def import_ray() -> Any:
    """The ``ray`` module, or a ``ValueError`` with the one-line install hint when the extra is missing."""
    try:
        import ray
    except ImportError as exc:
        raise ValueError(RAY_MISSING) from exc
    return ray


def _call_chunk(fn: Callable[[T], R], items: Sequence[T]) -> tuple[list[R], BaseException | None]:
    """The results of a chunk's items up to the first that raises, and that exception (None if none did): the
    items before it are kept (a journalled run does not play them again)."""
    out: list[R] = []
    for item in items:
        try:
            out.append(fn(item))
        except Exception as exc:  # noqa: BLE001 - handed to the driver, which raises it after the results
            return out, exc
    return out, None


def chunk_size(n_items: int, workers: int, per_worker: int = 16, largest: int = 64) -> int:
    """Items per Ray task when ``n_items`` are left: about ``per_worker`` tasks per worker over them, at most
    ``largest``, at least one. Taken anew for every task, so the chunks shrink to one item at the end of a run
    and the last ones leave little idle time."""
    return max(1, min(largest, n_items // (per_worker * max(workers, 1))))


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def _check_reachable(address: str, timeout_s: float = 5.0) -> None:
    """A ``HOST:PORT`` or ``ray://HOST:PORT`` address that nothing answers at is a one-line ``ValueError`` now
    (Ray itself retries such an address for minutes); other forms (``auto``) are Ray's to resolve."""
    import socket

    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not host or not port.isdigit():
        return
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s).close()
    except OSError as exc:
        raise ValueError(f"--ray {address}: no Ray cluster answers there ({_first_line(exc)})") from None


class _QuietThreadedInit(logging.Filter):
    """Drops ray.init's warning that a thread cannot set its SIGTERM handler (``RayBackend`` sets it)."""

    def filter(self, record: logging.LogRecord) -> bool:
        return "SIGTERM handler is not set" not in record.getMessage()


_QUIET_THREADED_INIT = _QuietThreadedInit()  # one instance: ``addFilter`` adds it once however many backends


def _exit_on_sigterm(signum: int, frame: Any) -> None:
    sys.exit(signum)


class _RayStart:
    """A Ray instance run from a background thread, so the driver works while Ray starts (``RayBackend``):
    ``ray.init`` there, then the thread waits for ``stop`` and shuts Ray down. It must live as long as Ray: Ray
    starts its processes with ``PR_SET_PDEATHSIG``, which kills them when the thread that started them ends.
    ``ready()`` says whether the start has finished and raises its error, one line naming the address."""

    def __init__(self, ray: Any, address: str, kwargs: dict[str, Any], env: dict[str, str] | None = None) -> None:
        self.address = address
        # Environment entries for the processes Ray starts, where the user has not set them; ``stop`` removes them.
        self._env_set = [name for name in (env or {}) if name not in os.environ]
        for name in self._env_set:
            os.environ[name] = (env or {})[name]
        self.error: BaseException | None = None
        self.seconds: float | None = None  # how long ray.init took
        self._done = threading.Event()
        self._stop = threading.Event()
        self._sigterm_set = False  # whether this start installed the SIGTERM handler (``stop`` restores it)
        if threading.current_thread() is threading.main_thread() and \
                signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
            # What ray.init does in the main thread: SIGTERM exits through the atexit hooks (Ray's shutdown).
            signal.signal(signal.SIGTERM, _exit_on_sigterm)
            self._sigterm_set = True
        logging.getLogger("ray._private.worker").addFilter(_QUIET_THREADED_INIT)
        self._thread = threading.Thread(target=self._run, args=(ray, kwargs), name="ray-start", daemon=True)
        self._thread.start()

    def _run(self, ray: Any, kwargs: dict[str, Any]) -> None:
        t0 = time.perf_counter()
        try:
            with _without_monitors(ray) if self.address == "local" else contextlib.nullcontext():
                ray.init(**kwargs)
        except BaseException as exc:  # noqa: BLE001 - raised in the driver by ready()
            self.error = exc
        self.seconds = time.perf_counter() - t0
        self._done.set()
        if self.error is None:
            self._stop.wait()
            if ray.is_initialized():
                if self.address == "local":
                    _stop_autoscaler_monitor(ray)
                ray.shutdown()

    def ready(self, timeout_s: float | None = 0.0) -> bool:
        """Whether Ray is up (after waiting up to ``timeout_s``; ``None``: until it is); ``ValueError`` if the
        start failed."""
        if not self._done.wait(timeout_s):
            return False
        if self.error is not None:
            what = "Ray did not start" if self.address == "local" else "cannot connect to a Ray cluster there"
            raise ValueError(f"--ray {self.address}: {what} ({_first_line(self.error)})") from None
        return True

    def stop(self, wait: bool = True) -> None:
        """Shut Ray down (a start still under way finishes first) and wait for it (``wait=False``: only begin
        it; ``join`` waits); the SIGTERM handler this start installed back to the default (only from the main
        thread, and only if it is still this one's)."""
        self._stop.set()
        if wait:
            self.join()

    def join(self) -> None:
        """Wait for the shutdown that ``stop`` began, then restore what the start changed."""
        self._thread.join()
        for name in self._env_set:
            os.environ.pop(name, None)
        self._env_set = []
        if self._sigterm_set and threading.current_thread() is threading.main_thread() and \
                signal.getsignal(signal.SIGTERM) is _exit_on_sigterm:
            signal.signal(signal.SIGTERM, signal.SIG_DFL)
        self._sigterm_set = False


_START_LOCK = threading.RLock()
_shared_start: _RayStart | None = None  # the one Ray start of this process (at most one: ``RayBackend``)
_shared_key: tuple[str, int | None] | None = None  # its (address, workers)
_shared_users = 0  # the open backends using it; the last one to close stops it
_deferring = False  # within ``deferred_ray_shutdown``: the last close begins the shutdown, the exit waits for it
_stopping: list[_RayStart] = []  # shutdowns begun and not waited for yet


def _join_stopping() -> None:
    """Wait for the shutdowns begun by ``deferred_ray_shutdown``'s closes (at exit, and before a new start)."""
    with _START_LOCK:
        while _stopping:
            _stopping.pop().join()


@contextlib.contextmanager
def deferred_ray_shutdown() -> Iterator[None]:
    """Within this block (a command of the ``impact-gym`` CLI), the last Ray backend's ``close`` only begins
    Ray's shut-down (0.1-0.6 s: its processes are stopped one by one), which then runs in Ray's thread while
    the command writes its files; the process waits for it at exit (``atexit``, before Ray's own exit hook), or
    before a new Ray start, so no Ray process outlives the command."""
    global _deferring
    previous, _deferring = _deferring, True
    try:
        yield
    finally:
        _deferring = previous


def _acquire_start(ray: Any, address: str, workers: int | None) -> _RayStart | None:
    """The process' Ray start for ``address`` and ``workers``, shared (reference-counted) with any other open
    backend of the same ones; ``None`` when Ray was initialised by someone else (used as it is). A second start
    for another address or worker count while one is open is a ``ValueError``: one Ray per process."""
    global _shared_start, _shared_key, _shared_users
    with _START_LOCK:
        _join_stopping()  # a Ray still shutting down is not one to use, nor one to start beside
        if _shared_start is not None:
            if _shared_key != (address, workers):
                raise ValueError(f"--ray {address}: this process already runs Ray for --ray {_shared_key[0]} "
                                 f"(workers={_shared_key[1]}); close that backend first")
            _shared_users += 1
            return _shared_start
        if ray.is_initialized():
            return None
        kwargs: dict[str, Any] = {"include_dashboard": False, "logging_level": logging.WARNING,
                                  "log_to_driver": False}
        if address == "local":
            # A fresh instance on this machine, never one that happens to be running; it prestarts one worker
            # process per CPU. Its workers run at this process' priority, as the local pool's do (Ray's default
            # adds 15 to their niceness: on a shared machine they would get a fraction of the CPU the pool's
            # workers get). Set through Ray's environment variable for its config entry, which a Ray without
            # that entry ignores (an unknown ``_system_config`` key stops its GCS: ray.init fails after 30 s).
            kwargs.update(address="local", num_cpus=workers)
            env = {"RAY_worker_niceness": "0"}
        else:
            _check_reachable(address)
            kwargs.update(address=address)
            env = {}
        _shared_start, _shared_key, _shared_users = _RayStart(ray, address, kwargs, env), (address, workers), 1
        return _shared_start


def _release_start() -> None:
    """One backend fewer on the shared start; the last one stops Ray (``_RayStart.stop``)."""
    global _shared_start, _shared_key, _shared_users
    with _START_LOCK:
        _shared_users -= 1
        if _shared_users > 0 or _shared_start is None:
            return
        start, _shared_start, _shared_key = _shared_start, None, None
        if not _deferring:
            start.stop()
            return
        start.stop(wait=False)
        if not _stopping:
            atexit.register(_join_stopping)  # registered after ray.init's own hook, so it runs before it
        _stopping.append(start)


class RayBackend:
    """Consecutive items in Ray tasks (module docstring)."""

    def __init__(self, address: str = "local", workers: int | None = None, window: int | None = None,
                 chunk: int | None = None) -> None:
        ray = import_ray()
        self._ray = ray
        self.chunk = check_optional_count("chunk", chunk)
        self._window = check_optional_count("window", window)
        self._workers = check_workers(workers) if workers is not None else None
        self.in_driver = 0  # items the driver played itself while Ray was starting or warming up
        self._task = ray.remote(num_cpus=1, max_retries=0)(_call_chunk)
        # None: Ray was initialised already by someone else (used as it is, left running).
        self._start: _RayStart | None = _acquire_start(ray, address, self._workers)
        # Whether the driver plays the last items itself while no Ray result has come back yet (Ray's workers
        # import the project and load numba's caches first: about a second); off after the first result.
        self.driver_fill = self._start is not None

    @property
    def workers(self) -> int:
        """The cluster's CPUs (known once Ray is up: this waits for it)."""
        if self._start is not None:
            self._start.ready(None)
        return max(int(self._ray.cluster_resources().get("CPU", 1)), 1)

    def imap_unordered(self, fn: Callable[[T], R], items: Sequence[T]) -> Iterator[tuple[int, R]]:
        # While Ray starts (seconds) the driver plays the first items itself, one at a time, checking between
        # them; the rest go out as Ray tasks of consecutive items (``chunk``, default ``chunk_size`` of what is
        # left): Ray's cost is per task, an episode's is ~0.1 s, so one task an item wastes time.
        first = 0
        if self._start is not None:
            while first < len(items) and not self._start.ready():
                yield first, fn(items[first])
                first += 1
                self.in_driver += 1
            # Every item played here, or Ray is up: either way the start is waited for (``close`` would wait
            # for it too) and a failed one raised, so a run never ends quietly on a failed start.
            self._start.ready(None)
            if first == len(items):
                return
        yield from self._remote_map(fn, items, first)

    def _remote_map(self, fn: Callable[[T], R], items: Sequence[T], first: int) -> Iterator[tuple[int, R]]:
        ray = self._ray
        workers = self.workers
        window = self._window or 4 * workers
        fn_ref = ray.put(fn)
        # items[lo:hi] are not handed out yet: Ray tasks take them from the front, in chunks that shrink with
        # what is left (the last tasks are short, so no worker idles long at the end); until Ray's first result
        # is back the driver plays from the back, one at a time.
        lo, hi = first, len(items)
        pending: dict[Any, int] = {}
        try:
            while True:
                while lo < hi and len(pending) < window:
                    size = min(self.chunk or chunk_size(hi - lo, workers), hi - lo)
                    pending[self._task.remote(fn_ref, items[lo:lo + size])] = lo
                    lo += size
                if not pending:
                    return
                if self.driver_fill and lo < hi and not ray.wait(list(pending), num_returns=1, timeout=0)[0]:
                    hi -= 1
                    self.in_driver += 1
                    yield hi, fn(items[hi])
                    continue
                done, _ = ray.wait(list(pending), num_returns=1)
                self.driver_fill = False
                for ref in done:
                    start = pending.pop(ref)
                    try:
                        results, error = ray.get(ref)
                    except ray.exceptions.RayTaskError as exc:
                        cause = getattr(exc, "cause", None)
                        raise (cause if isinstance(cause, BaseException) else exc) from None
                    for k, result in enumerate(results):
                        yield start + k, result
                    if error is not None:
                        raise error
        finally:
            for ref in pending:
                ray.cancel(ref, force=True)

    def close(self) -> None:
        """Let go of Ray: the last open backend of the process' start shuts it down. Idempotent."""
        if self._start is not None:
            self._start = None
            _release_start()


@contextlib.contextmanager
def _without_monitors(ray: Any) -> Iterator[bool]:
    """While ``ray.init`` starts a local instance: without the autoscaler monitor and the log monitor, two of
    the Python processes it starts (0.4-0.5 CPU-s each, on a 2-core machine a quarter of a second of the run
    each), which one machine with ``log_to_driver=False`` does not use (nothing to autoscale, no worker output
    to forward). ``ray.init`` has no option for them; Ray's own ``RayParams`` has (``no_monitor``,
    ``include_log_monitor``: what ``ray start --no-monitor --include-log-monitor=False`` sets), so its
    constructor gets them as defaults for the duration. That class is private: where it is not there or has not
    those parameters (another Ray version), this yields False and Ray starts them as usual."""
    params = getattr(getattr(getattr(ray, "_private", None), "parameter", None), "RayParams", None)
    try:
        names = set(inspect.signature(params.__init__).parameters) if isinstance(params, type) else set()
    except (TypeError, ValueError):
        names = set()
    if not {"no_monitor", "include_log_monitor"} <= names:
        yield False
        return
    original = params.__init__

    @functools.wraps(original)
    def lean_init(self: Any, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("no_monitor", True)
        kwargs.setdefault("include_log_monitor", False)
        original(self, *args, **kwargs)

    params.__init__ = lean_init
    try:
        yield True
    finally:
        params.__init__ = original


def _stop_autoscaler_monitor(ray: Any) -> None:
    """Kill the autoscaler monitor of a Ray instance this process started before ``ray.shutdown`` (when
    ``_without_monitors`` could not keep it from starting): it ignores the SIGTERM that shutdown sends and costs
    a 1 s timeout; on one machine it has nothing to do. (Ray's private node API: if it has moved, shutdown just
    takes that second.)"""
    try:
        node = ray._private.worker._global_node
        for info in node.all_processes.get("monitor", []) if node is not None else []:
            info.process.kill()
            info.process.wait(timeout=1.0)
    except Exception:  # noqa: BLE001 - an optimisation only
        pass


def make_backend(workers: int | None = None, ray: str | None = None, preload: Sequence[str] = ()) -> Backend:
    """``ray`` an address (or ``"local"``): a ``RayBackend``; else ``workers`` processes (default: the cores),
    ``SerialBackend`` for one. ``preload``: modules the process pool's workers import at start."""
    if ray is not None:
        if not isinstance(ray, str) or not ray.strip():
            raise ValueError(f"--ray must be 'local' or a Ray cluster address (HOST:PORT, ray://HOST:PORT, auto), "
                             f"got {ray!r}")
        return RayBackend(ray.strip(), workers)
    workers = default_workers() if workers is None else check_workers(workers)
    return SerialBackend() if workers == 1 else ProcessBackend(workers, preload=preload)


def ordered_map(fn: Callable[[T], R], items: Sequence[T], backend: Backend,
                on_result: Callable[[int, R], None] | None = None) -> list[R]:
    """``[fn(x) for x in items]`` on ``backend``; ``on_result(index, result)`` as each one finishes."""
    out: list[Any] = [None] * len(items)
    for i, res in backend.imap_unordered(fn, items):
        out[i] = res
        if on_result is not None:
            on_result(i, res)
    return out


WORKERS_ENV = "IMPACT_GYM_WORKERS"


def add_backend_arguments(p: Any) -> None:
    """``--workers N`` and ``--ray ADDRESS`` on a command's parser (``backend_kwargs`` reads them back)."""
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help=f"local worker processes (default: ${WORKERS_ENV} if set, else the machine's cores; 1: in "
                        "this process); with --ray local: the CPUs of the local Ray instance")
    p.add_argument("--ray", default=None, metavar="ADDRESS",
                   help="run the tasks on Ray: 'local' starts Ray on this machine, else a cluster address "
                        "(HOST:6379, ray://HOST:10001, auto); needs the [ray] extra")


def backend_kwargs(args: Any) -> dict[str, Any]:
    """``{"workers", "ray"}`` for ``make_backend`` from parsed ``add_backend_arguments`` options; without
    ``--workers`` the local pool takes ``$IMPACT_GYM_WORKERS`` (checked), else the cores."""
    workers, ray = getattr(args, "workers", None), getattr(args, "ray", None)
    if workers is None and ray is None and os.environ.get(WORKERS_ENV):
        text = os.environ[WORKERS_ENV]
        try:
            workers = int(text)
        except ValueError:
            workers = text
        if not isinstance(workers, int) or workers < 1:
            raise ValueError(f"${WORKERS_ENV} must be an integer >= 1, got {text!r}")
    if workers is not None:
        check_workers(workers)
    return {"workers": workers, "ray": ray}
