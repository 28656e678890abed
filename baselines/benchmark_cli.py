"""The ``impact-gym benchmark`` subcommand: every controller on the held-out suite of one track or all three.

``impact-gym benchmark --track lab`` (or ``--track all``) evaluates every registered controller (scripted,
the oracles marked privileged, the shipped agents where the ``[rl]`` extra is installed; ``--controllers a,b``
to choose) on the track's suite (``baselines.tracks``), prints the table (``baselines.benchmark``) and writes,
into ``--out DIR`` (default ``benchmark/``), ``TRACK.json`` (the records, no traces) and ``TRACK.md`` (the
table); ``--leaderboard FILE.md`` also writes the tables of the tracks run into one file (``docs/leaderboard.md``
is made with ``--track all --leaderboard docs/leaderboard.md``). Each track run is journalled beside its JSON
(``TRACK.json.partial.jsonl``), so ``--resume`` finishes an interrupted run (and keeps a finished ``TRACK.json``
of the same controllers and suite: tracks run as separate processes, then ``--track all --resume
--leaderboard FILE.md`` gathers them). ``--episodes N`` plays only the
first N scenarios of each suite (a quick look; the leaderboard is the full suites).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from .parallel import add_backend_arguments, backend_kwargs
from .tracks import TRACKS, get_track


def registered_controllers() -> list[str]:
    """Every controller of the registry that can be built here (the shipped agents need the ``[rl]`` extra)."""
    import importlib.util

    from .controllers import available_controllers, model_file

    rl = importlib.util.find_spec("stable_baselines3") is not None
    return [c for c in available_controllers() if model_file(c) is None or (rl and model_file(c).is_file())]


def cmd_benchmark(args: argparse.Namespace) -> int:
    from impact_gym.fileio import atomic_write

    from .benchmark import leaderboard_markdown, lower_bound_violations, track_markdown, track_rows
    from .evaluate import evaluate
    from .journal import journal_path, remove_journal
    from .runfiles import load_run, save_run

    tracks = list(TRACKS) if args.track == "all" else [get_track(args.track).name]
    names = [c.strip() for c in args.controllers.split(",") if c.strip()] if args.controllers else \
        registered_controllers()
    if not names:
        raise ValueError("--controllers: no controller named")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    tables: dict[str, list[dict[str, Any]]] = {}
    wall: dict[str, float] = {}
    for name in tracks:
        track = TRACKS[name]
        t0 = time.perf_counter()
        json_path = out / f"{name}.json"
        args.journal = journal_path(json_path)
        suite = track.suite(args.episodes)
        run = load_run(json_path, traces=False) if args.resume and json_path.is_file() else None
        if run is not None and (run.meta.get("track") != name or run.meta.get("controllers") != names
                                or run.meta.get("scenarios") != [e.name for e in suite]):
            run = None  # another run's file: play this one
        if run is None:
            run = evaluate(names, suite, progress=not args.no_progress, keep_traces=False,
                           env_kwargs={"realism": track.realism}, journal=args.journal, resume=args.resume,
                           **backend_kwargs(args))
            run.meta["track"] = name
            save_run(run, json_path)
        else:
            print(f"{name}: the finished run {json_path} is kept (--resume)")
        wall[name] = float(run.meta.get("wall_time_s", time.perf_counter() - t0))
        rows = track_rows(run.records)
        tables[name] = rows
        md = track_markdown(name, rows)
        with atomic_write(out / f"{name}.md") as fh:
            fh.write(md)
        remove_journal(args.journal)
        print(md)
        bad = lower_bound_violations(rows)
        print(f"{name}: {wall[name]:.0f} s; lower-bound check " + (f"VIOLATED by {', '.join(bad)}" if bad else "met"))
    if args.leaderboard:
        command = " ".join(["impact-gym benchmark --track", args.track,
                            *(["--controllers", args.controllers] if args.controllers else []),
                            *(["--episodes", str(args.episodes)] if args.episodes else []),
                            "--out", args.out, "--leaderboard", args.leaderboard])
        with atomic_write(Path(args.leaderboard)) as fh:
            fh.write(leaderboard_markdown(tables, command, wall))
        print(f"wrote {args.leaderboard}")
    return 0


def add_benchmark_parser(sub: Any) -> None:
    """Register ``benchmark`` on the ``impact-gym`` subparsers (``cli.PLUGIN_PARSERS``)."""
    p = sub.add_parser("benchmark", help="every controller on the held-out suite of a track (ideal, lab, harsh)")
    p.add_argument("--track", required=True, choices=[*TRACKS, "all"], help="the track, or all three")
    p.add_argument("--controllers", default=None, metavar="A,B,...",
                   help="controllers (registry names or model paths; default: every registered controller)")
    p.add_argument("--episodes", type=int, default=None, metavar="N",
                   help="only the first N scenarios of each suite (default: all 100)")
    p.add_argument("--out", default="benchmark", metavar="DIR", help="where TRACK.json and TRACK.md go")
    p.add_argument("--leaderboard", default=None, metavar="FILE.md", help="also write every table into one file")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--resume", action="store_true", help="finish an interrupted run from its journals")
    add_backend_arguments(p)
    p.set_defaults(func=cmd_benchmark)
