"""Parallel evaluation: ``impact-gym compare`` with ``--workers 1``, ``--workers 2`` and ``--ray local``, measured in
one run, with the records and traces checked identical.

    python benchmarks/bench_parallel.py [--episodes 150] [--controllers eppc,hpc,passive,oracle] [--repeats 2]
                                        [--out results/bench_parallel.json]

Each variant is the real command line in a fresh process (``python -m impact_gym.baselines compare ... --out``:
interpreter start, imports, worker start-up, numba cache loads, Ray start-up and shut-down all counted), timed
from outside; the variants are interleaved within each repeat so they share the machine's load, and the
fastest repeat of each is reported (the least disturbed). Every variant's run file is compared with the serial
one: every record field but the wall-time ``decision_time_s`` as JSON text, and every trace array of the npz
byte for byte.

Also measured, for the projection in docs/scale.md: the serial cost of one episode (wall time of the serial
run over its episodes), Ray's start-up on this machine and its per-task overhead (no-op tasks on the local
instance, submitted and gathered as the harness does); and where each backend's fixed seconds go
(``startup_s``: ``--workers 2`` and ``--ray local``, each in a fresh process: the driver's imports, the
backend's start, the workers' warm-up, the shut-down; ``startup_probe``).

Goals (issue 16): ``--workers 2`` at least 1.7 x faster than ``--workers 1`` on the 2-core machine;
``--ray local`` within 25 % of ``--workers 2``. The machine is shared: the JSON records the load average
before and after, and the ratios are only as good as the load allowed.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from machine import machine_info  # benchmarks/machine.py, beside this script

os.environ.setdefault("OMP_NUM_THREADS", "1")

VARIANTS: dict[str, list[str]] = {"workers-1": ["--workers", "1"], "workers-2": ["--workers", "2"],
                                  "ray-local": ["--ray", "local", "--workers", "2"]}


def run_variant(args: argparse.Namespace, flags: list[str], out: Path) -> float:
    cmd = [sys.executable, "-m", "impact_gym.baselines", "compare", "--controllers", args.controllers, "--suite",
           "random", "--episodes", str(args.episodes), "--seed", str(args.seed), "--realism", args.realism,
           "--no-progress", "--out", str(out), *flags]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def run_file(path: Path) -> tuple[list[str], dict[str, bytes]]:
    import numpy as np

    data = json.loads(path.read_text())
    recs = [json.dumps({k: v for k, v in r.items() if k != "decision_time_s"}, sort_keys=True)
            for r in data["records"]]
    with np.load(path.with_suffix(".npz")) as z:
        arrays = {k: z[k].tobytes() for k in z.files if k != "run_id"}
    return recs, arrays


def process_age_s() -> float:
    """Seconds since this process started (Linux ``/proc``; 0 elsewhere): the interpreter's own start-up."""
    try:
        with open(f"/proc/{os.getpid()}/stat") as f:
            ticks = int(f.read().rsplit(")", 1)[1].split()[19])
        with open("/proc/uptime") as f:
            return float(f.read().split()[0]) - ticks / os.sysconf("SC_CLK_TCK")
    except OSError:
        return 0.0


def process_tree() -> dict[int, tuple[str, float]]:
    """{pid: (name, CPU seconds so far)} of this process' descendants (Linux ``/proc``; empty elsewhere): which
    processes a backend started and what they have cost. A Ray worker is named by its title (``ray::IDLE``), a
    Python process by its script."""
    parents: dict[int, list[int]] = {}
    info: dict[int, tuple[str, float]] = {}
    tick = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
    for pid in filter(str.isdigit, os.listdir("/proc") if os.path.isdir("/proc") else []):
        try:
            with open(f"/proc/{pid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
            with open(f"/proc/{pid}/cmdline") as f:
                argv = f.read().split("\0")
        except OSError:
            continue
        script = next((a for a in argv[1:] if a.endswith(".py")), argv[0])
        name = argv[0].split()[0] if argv[0].startswith("ray::") else os.path.basename(script)
        parents.setdefault(int(fields[1]), []).append(int(pid))
        info[int(pid)] = (name, (int(fields[11]) + int(fields[12])) / tick)
    out, todo = {}, [os.getpid()]
    while todo:
        for pid in parents.get(todo.pop(), []):
            out[pid] = info[pid]
            todo.append(pid)
    return out


def startup_probe(kind: str, workers: int = 2) -> dict[str, Any]:
    """Where a backend's fixed seconds go, in a fresh process as the command starts it (``kind``: ``workers`` or
    ``ray``): the driver's imports, the backend's start (Ray: ``ray.init``, in its background thread, waited
    for here), the workers' warm-up (imports, numba cache loads: the first round of one episode of every
    controller per worker minus the same round again), and the shut-down."""
    out = {"python_start_s": process_age_s()}
    t0 = time.perf_counter()
    from impact_gym.baselines import cli  # noqa: F401 - the command's own imports
    from impact_gym.baselines.episode_tasks import EpisodeSpec, play
    from impact_gym.baselines.parallel import make_backend, ordered_map
    from impact_gym.baselines.suites import random_suite

    out["driver_imports_s"] = time.perf_counter() - t0
    suite = random_suite(3 * workers, seed=0)  # every worker likely meets every controller in the first round
    items = [EpisodeSpec(c, e.scenario.to_dict(), e.name, e.group, e.seed,
                         env_kwargs={} if c == "oracle" else {"realism": "lab"})
             for c in ("oracle", "oracle-realism", "eppc", "hpc", "passive") for e in suite]
    t0 = time.perf_counter()
    backend = make_backend(workers=workers) if kind == "workers" else make_backend(ray="local", workers=workers)
    out["make_backend_s"] = time.perf_counter() - t0
    try:
        if kind == "ray":
            backend._start.ready(None)  # noqa: SLF001 - the probe waits, so that every item below is a Ray task
            out["ray_init_s"] = backend._start.seconds  # noqa: SLF001
            out["ray_ready_s"] = time.perf_counter() - t0
            backend.chunk = 1
            backend.driver_fill = False  # every item below a Ray task (the command's driver plays meanwhile)
        rounds = []
        for _ in range(2):
            t1 = time.perf_counter()
            ordered_map(play, items, backend)
            rounds.append(time.perf_counter() - t1)
        out["first_round_s"], out["steady_round_s"] = rounds
        out["worker_warm_up_s"] = rounds[0] - rounds[1]
        times = os.times()
        cpu: dict[str, float] = {"driver": times.user + times.system}
        for name, seconds in process_tree().values():
            cpu[name] = cpu.get(name, 0.0) + seconds
        out["processes_cpu_s"] = cpu  # what the backend's processes cost until now, by process name
    finally:
        t1 = time.perf_counter()
        backend.close()
        out["close_s"] = time.perf_counter() - t1
    return out


def ray_overheads(n_tasks: int = 2000) -> dict[str, float]:
    """Ray start-up [s] (``ray.init`` in the backend's thread) and per-task overhead [s] of no-op tasks on a
    local 2-CPU instance."""
    import ray

    from impact_gym.baselines.parallel import RayBackend, ordered_map

    backend = RayBackend("local", workers=2)
    try:
        assert backend.workers == 2  # waits for the start
        start = backend._start.seconds  # noqa: SLF001
        ordered_map(abs, list(range(-50, 0)), backend)  # workers up
        t0 = time.perf_counter()
        ordered_map(abs, list(range(-n_tasks, 0)), backend)
        per_task = (time.perf_counter() - t0) / n_tasks
    finally:
        t0 = time.perf_counter()
        backend.close()
        stop = time.perf_counter() - t0
    assert not ray.is_initialized()
    return {"ray_start_s": start, "ray_shutdown_s": stop, "ray_task_overhead_s": per_task,
            "ray_overhead_tasks": n_tasks}


def probe_in_fresh_process(kind: str) -> dict[str, Any]:
    out = subprocess.run([sys.executable, __file__, "--probe", kind], check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def driver_cost(n: int = 40) -> dict[str, float]:
    """What the driving process spends on one result [s]: its journal line with the trace (npz + base64) and the
    fsync, and without a trace; measured on real eppc episodes (what bounds a run on many machines)."""
    from impact_gym.baselines.episode_tasks import EpisodeSpec, play
    from impact_gym.baselines.journal import EvalJournal, journal_header
    from impact_gym.baselines.suites import random_suite

    suite = random_suite(n, seed=0)
    results = [play(EpisodeSpec("eppc", e.scenario.to_dict(), e.name, e.group, e.seed)) for e in suite]
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        header = journal_header(suite, [e.seed for e in suite], ["eppc"], None, 1e-4, {}, True)
        jr = EvalJournal.open(Path(tmp) / "j.jsonl", header, False)
        try:
            for label, keep in (("journal_with_trace_s", True), ("journal_without_trace_s", False)):
                t0 = time.perf_counter()
                for r in results:
                    jr.add_episode(r.record, r.trace if keep else None)
                out[label] = (time.perf_counter() - t0) / n
        finally:
            jr.close()
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=150, help="random scenarios (x controllers = episodes)")
    p.add_argument("--controllers", default="eppc,hpc,passive,oracle")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--realism", default="lab")
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--out", type=Path, default=Path("results/bench_parallel.json"))
    p.add_argument("--probe", choices=("workers", "ray"), help=argparse.SUPPRESS)  # startup_probe's own process
    args = p.parse_args(argv)
    if args.probe:
        print(json.dumps(startup_probe(args.probe)))
        return 0
    n_ctrl = len(args.controllers.split(","))
    n_episodes = args.episodes * n_ctrl
    load_before = os.getloadavg()
    times: dict[str, list[float]] = {k: [] for k in VARIANTS}
    identical: dict[str, bool] = {}
    with tempfile.TemporaryDirectory() as tmp:
        files = {k: Path(tmp) / f"{k}.json" for k in VARIANTS}
        for rep in range(args.repeats):
            for name, flags in VARIANTS.items():
                times[name].append(run_variant(args, flags, files[name]))
                print(f"repeat {rep}: {name}: {times[name][-1]:.2f} s (load {os.getloadavg()[0]:.2f})", flush=True)
            serial = run_file(files["workers-1"])
            for name in VARIANTS:
                same = run_file(files[name]) == serial
                identical[name] = identical.get(name, True) and same
    overheads = {**ray_overheads(), **driver_cost()}
    startup = {"workers-2": probe_in_fresh_process("workers"), "ray-local": probe_in_fresh_process("ray")}
    load_after = os.getloadavg()
    best = {k: min(v) for k, v in times.items()}
    result = {
        "episodes": n_episodes,
        "scenarios": args.episodes,
        "controllers": args.controllers,
        "realism": args.realism,
        "wall_time_s": times,
        "best_wall_time_s": best,
        "speedup_workers2_over_workers1": best["workers-1"] / best["workers-2"],
        "ray_local_over_workers2": best["ray-local"] / best["workers-2"],
        "identical_records_and_traces": identical,
        "serial_episode_cost_s": best["workers-1"] / n_episodes,
        **overheads,
        "startup_s": startup,
        "goals": {"speedup_workers2_min": 1.7, "ray_local_over_workers2_max": 1.25},
        "machine": machine_info(load_before, load_after, uptime=subprocess.run(
            ["uptime"], capture_output=True, text=True).stdout.strip()),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1))
    print(f"{n_episodes} episodes ({args.episodes} scenarios x {n_ctrl} controllers, realism {args.realism}); best of "
          f"{args.repeats}: workers 1 {best['workers-1']:.2f} s, workers 2 {best['workers-2']:.2f} s, ray local "
          f"{best['ray-local']:.2f} s")
    print(f"speed-up workers 2 / workers 1: {result['speedup_workers2_over_workers1']:.2f} x (goal >= 1.7); "
          f"ray local / workers 2: {result['ray_local_over_workers2']:.2f} (goal <= 1.25); identical: {identical}")
    print(f"serial cost per episode {result['serial_episode_cost_s'] * 1e3:.1f} ms; Ray start "
          f"{overheads['ray_start_s']:.1f} s, per-task overhead {overheads['ray_task_overhead_s'] * 1e3:.2f} ms; "
          "driver "
          f"per result: journal {overheads['journal_with_trace_s'] * 1e3:.2f} ms with trace, "
          f"{overheads['journal_without_trace_s'] * 1e3:.2f} ms without")
    for name, st in startup.items():
        print(f"start-up {name}: " + ", ".join(f"{k} {v:.2f}" for k, v in st.items() if isinstance(v, float)))
        print("  its processes' CPU [s]: " + ", ".join(f"{k} {v:.2f}" for k, v in st["processes_cpu_s"].items()))
    print(f"load average before {load_before}, after {load_after}; wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
