"""Parallel execution (baselines.parallel, baselines.episode_tasks): order, errors, and episodes that are the
same bit for bit in this process, on a local process pool and as Ray tasks (a real local Ray instance)."""

from __future__ import annotations

import json
import math
import sys

import numpy as np
import pytest

from impact_gym.baselines.episode_tasks import EpisodeSpec, check_controller, play
from impact_gym.baselines.parallel import (
    RAY_MISSING,
    ProcessBackend,
    SerialBackend,
    check_workers,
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
