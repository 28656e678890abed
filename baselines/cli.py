"""The ``impact-gym`` command line (also ``python -m impact_gym.baselines``).

Subcommands:

- ``eval --controller NAME|PATH.zip``: one controller on a suite; prints the summary table.
- ``compare --controllers a,b,c``: several controllers on the same suite; one table of per controller x
  scenario group mean peak-force ratio (to the oracle, 1.0 = the realisable optimum), its maximum,
  bottom-outs, mean return, hold-phase force spread, residual energy and decision time.
- ``plot --run FILE.json --out DIR``: one PNG per scenario from a saved run (its traces are in the companion
  ``FILE.npz`` that ``eval``/``compare --out FILE.json`` write beside the JSON).
- ``demo --out DIR``: the project's main job: ``compare`` of all baselines (and the shipped agents, with the
  ``[rl]`` extra) on the paper suite and a random
  suite (50 episodes, seed 0), writing ``table.md`` (markdown, for the README), ``table.txt``, ``run.json`` +
  ``run.npz``, ``run.csv`` and ``figures/`` (every paper scenario, the first random ones) to ``DIR``.
- ``train``: registered by the agents package when importable (``impact_gym.agents.cli.add_train_parser``).
- ``benchmark --track ideal|lab|harsh|all``: every registered controller on a track's held-out suite, its table
  (track ratio against ``oracle-realism``, ideal-oracle ratio, bottom-outs, residual energy, decision time) and
  ``--leaderboard FILE.md`` (``impact_gym.baselines.benchmark_cli``; ``docs/tracks.md``).

Suite options (``eval``, ``compare``): ``--suite {paper,random,paper+random}``, ``--episodes N`` and ``--seed S``
(random suite: scenario ``i`` is the draw of ``env.reset(seed=S + i)``), ``--scenarios FILE.json`` (a JSON list
of scenario dicts, each optionally with a ``"name"``; overrides ``--suite``), ``--control-period S`` [s],
``--realism PROFILE|JSON`` (the controllers' env; the oracle reference stays ideal, the track reference
``oracle-realism`` plays the same realism draw: both ratios are in every record). Every scenario of a suite is
played with its own ``env.reset`` seed (``impact_gym.baselines.suites.SuiteEntry.seed``: its index in the paper suite
or
the file, ``S + i`` for random scenario ``i``), so under ``--realism`` each scenario gets its own sensor noise,
valve and fault draws, the same on every run and for every controller.
Outputs: ``--out FILE.json`` (records + companion ``.npz`` traces), ``--csv FILE.csv``, ``--plots DIR``. Every
results file (JSON, npz, CSV, markdown, the demo's tables) is written atomically (a temporary file in the same
directory renamed over the target: ``impact_gym.fileio.atomic_write``), so an interrupted run never leaves a
torn file.

Resuming (``eval``/``compare`` with ``--out FILE.json``, ``demo``): while the run goes on, every finished episode is
appended to the journal ``FILE.json.partial.jsonl`` (``DIR/run.json.partial.jsonl`` for ``demo``; format in
``impact_gym.baselines.journal``: a header line saying what the run is, then one line per episode with its record
and its trace), flushed per episode (fsynced every second). After an interruption (Ctrl-C, a crash, a killed job)
the same command with ``--resume`` skips the (controller, scenario, seed) episodes the journal holds and plays the
rest; it refuses a journal written for another suite, other controllers, another control period or realism. Once the
final files are written the journal is deleted. Without ``--resume`` an existing journal is an error (resume, or
delete it to start over); ``--resume`` with no journal just runs.

Execution (``eval``, ``compare``, ``demo``): ``--workers N`` local processes (default ``$IMPACT_GYM_WORKERS``,
else one per core; 1: in this process), ``--ray local|ADDRESS`` Ray tasks (the ``[ray]`` extra); the records,
their order, the journal and ``--resume`` are those of a serial run (``docs/scale.md``).

Errors (unknown controller, bad scenario file, missing run file...) print one line ``impact-gym: error: ...``
and exit with status 2.

Model files are data (``docs/security.md``): ``eval``/``compare``/``demo`` load an SB3 zip without unpickling
any of it and its normalisation from ``vecnormalize.json``; ``--trust-model`` also accepts pickled content (a
third-party ``vecnormalize.pkl``, zip entries only unpickling reads), printing one warning line per file.

Extending: another package adds a subcommand with a function ``add_<name>_parser(subparsers)`` that creates
its parser and sets ``func`` (``args -> exit status``) with ``set_defaults``; list it in ``PLUGIN_PARSERS``
(imported lazily, skipped when the module is not importable).
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .parallel import add_backend_arguments, backend_kwargs, deferred_ray_shutdown

#: (module, function) pairs that add subcommands when importable (``train`` from the agents package).
PLUGIN_PARSERS: tuple[tuple[str, str], ...] = (("impact_gym.agents.cli", "add_train_parser"),
                                               ("impact_gym.agents.cli", "add_sweep_parser"),
                                               ("impact_gym.agents.cli", "add_tune_parser"),
                                               ("impact_gym.baselines.benchmark_cli", "add_benchmark_parser"))

DEMO_CONTROLLERS: tuple[str, ...] = ("oracle", "oracle-realism", "eppc", "eppc-contact", "eppc-robust", "eppc-optimal",
                                     "hpc", "hpc-analog", "hpc-robust", "passive", "passive-tuned", "pretrained",
                                     "pretrained-ppo", "pretrained-robust")


def _demo_controllers() -> tuple[str, ...]:
    """The demo's default controllers: the shipped agents only where the ``[rl]`` extra is installed and their
    files are there."""
    import importlib.util

    from .controllers import model_file

    rl = importlib.util.find_spec("stable_baselines3") is not None
    return tuple(c for c in DEMO_CONTROLLERS if model_file(c) is None or (rl and model_file(c).is_file()))
DEMO_RANDOM_EPISODES = 50
DEMO_RANDOM_FIGURES = 6


class CLIError(Exception):
    """A user error: printed without a traceback, exit status 2."""


def _console():
    """The console of the tables: the terminal's width (rich wraps the table's cells to fit), or, printing into
    a file or pipe, ``COLUMNS`` or 176 columns, so logs keep one line per row."""
    from rich.console import Console

    if sys.stdout.isatty():
        return Console()
    return Console(width=int(os.environ.get("COLUMNS", "0") or 0) or 176)


def _add_realism_arg(p: Any) -> None:
    p.add_argument("--realism", default=None, metavar="PROFILE|JSON",
                   help="sensors/valve/faults/leakage: ideal (default), lab, harsh, or a JSON dict of RealismParams "
                        "fields (optionally with \"profile\"); the oracle reference stays ideal")


def _env_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    spec = getattr(args, "realism", None)
    if spec is None:
        return {}
    if spec.lstrip().startswith("{"):
        import json

        try:
            spec = json.loads(spec)
        except json.JSONDecodeError as exc:
            raise CLIError(f"--realism: not valid JSON ({exc})") from exc
    from impact_gym.realism import RealismParams

    try:
        RealismParams.from_any(spec)
    except ValueError as exc:
        raise CLIError(f"--realism: {exc}") from exc
    return {"realism": spec}


def _add_trust_arg(p: Any) -> None:
    p.add_argument("--trust-model", action="store_true",
                   help="also load pickled content of model files (a third-party vecnormalize.pkl, zip entries only "
                        "unpickling reads): a pickle can run any code, use only for files you trust "
                        "(docs/security.md)")


def _add_suite_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("scenarios")
    g.add_argument("--suite", default="paper", choices=["paper", "random", "paper+random"],
                   help="scenario suite (default: paper = all paper presets)")
    g.add_argument("--episodes", type=int, default=50, help="number of random scenarios (random suite; default 50)")
    g.add_argument("--seed", type=int, default=0, help="seed of the random suite (default 0)")
    g.add_argument("--scenarios", metavar="FILE.json", default=None,
                   help="JSON list of scenario dicts (keys of impact_gym.scenario, optional 'name'); overrides --suite")
    _add_trust_arg(p)
    g.add_argument("--control-period", type=float, default=None, metavar="S",
                   help="control period [s] (default: the env's, 1e-4)")
    _add_realism_arg(g)
    o = p.add_argument_group("outputs")
    o.add_argument("--out", metavar="FILE.json", default=None,
                   help="write the records (JSON) and the traces (companion FILE.npz)")
    o.add_argument("--csv", metavar="FILE.csv", default=None, help="write the records as CSV")
    o.add_argument("--plots", metavar="DIR", default=None, help="write one figure per scenario to DIR")
    o.add_argument("--no-progress", action="store_true", help="no progress bar")
    _add_resume_arg(o)
    add_backend_arguments(p.add_argument_group("execution (docs/scale.md)"))


def _add_resume_arg(p: Any) -> None:
    p.add_argument("--resume", action="store_true",
                   help="finish an interrupted run: keep the episodes of the journal OUT.partial.jsonl beside the "
                        "output (same suite, controllers, control period and realism) and play only the rest")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="impact-gym",
        description="Evaluate controllers of the pneumatic shock absorber testbed (impact-gym).",
    )
    from impact_gym import __version__

    parser.add_argument("--version", action="version", version=f"impact-gym {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    p = sub.add_parser("eval", help="evaluate one controller on a suite")
    p.add_argument("--controller", required=True, help="registry name (eppc, hpc, oracle, ...) or PATH.zip")
    _add_suite_args(p)
    p.set_defaults(func=cmd_eval)

    p = sub.add_parser("compare", help="compare controllers on a suite (one table)")
    p.add_argument("--controllers", required=True, help="comma-separated names or model paths")
    _add_suite_args(p)
    p.add_argument("--markdown", metavar="FILE.md", default=None, help="also write the table as markdown")
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser("plot", help="figures from a saved run (JSON + companion .npz)")
    p.add_argument("--run", required=True, metavar="FILE.json", help="run file written by eval/compare --out")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory for the PNG figures")
    p.add_argument("--scenario", action="append", default=None, help="only this scenario (repeatable)")
    p.set_defaults(func=cmd_plot)

    p = sub.add_parser("demo", help="all baselines on the paper and a random suite: tables, JSON, CSV, figures")
    p.add_argument("--out", default="results/demo", metavar="DIR", help="output directory (default results/demo)")
    p.add_argument("--episodes", type=int, default=DEMO_RANDOM_EPISODES,
                   help=f"random scenarios (default {DEMO_RANDOM_EPISODES})")
    p.add_argument("--seed", type=int, default=0, help="seed of the random suite (default 0)")
    p.add_argument("--controllers", default=",".join(_demo_controllers()),
                   help="comma-separated controllers (default: all baselines, and the shipped agents with [rl])")
    p.add_argument("--random-figures", type=int, default=DEMO_RANDOM_FIGURES,
                   help=f"figures for the first N random scenarios (default {DEMO_RANDOM_FIGURES})")
    p.add_argument("--control-period", type=float, default=None, metavar="S", help="control period [s]")
    _add_realism_arg(p)
    _add_trust_arg(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    _add_resume_arg(p)
    add_backend_arguments(p)
    p.set_defaults(func=cmd_demo)

    for module, func in PLUGIN_PARSERS:
        try:
            adder = getattr(importlib.import_module(module), func)
        except (ImportError, AttributeError):
            continue
        adder(sub)
    return parser


# --------------------------------------------------------------------------------------------- commands


def _suite(args: argparse.Namespace):
    from .suites import build_suite

    if args.episodes is not None and args.episodes < 1:
        raise CLIError(f"--episodes must be >= 1, got {args.episodes}")
    return build_suite(args.suite, episodes=args.episodes, seed=args.seed, scenarios_file=args.scenarios)


def _write_outputs(run: Any, args: argparse.Namespace, console: Any) -> None:
    from .runfiles import save_csv, save_run

    if args.out:
        npz = save_run(run, args.out)
        console.print(f"wrote {args.out}" + (f" (traces: {npz})" if npz else ""))
    if args.csv:
        save_csv(run.records, args.csv)
        console.print(f"wrote {args.csv}")
    if args.plots:
        from .plots import plot_run

        paths = plot_run(run, args.plots)
        console.print(f"wrote {len(paths)} figure(s) to {args.plots}")


def _check_outputs(args: argparse.Namespace) -> None:
    """Every output path of ``eval``/``compare`` writable, before the run starts (``output_paths``)."""
    from .journal import JOURNAL_SUFFIX
    from .output_paths import check_distinct, check_output_dir, check_output_file
    from .run_lock import LOCK_SUFFIX
    from .runfiles import companion_npz

    outs: dict[str, Path | None] = {}
    if args.out:
        outs["--out"] = check_output_file(args.out, "--out", companions=(JOURNAL_SUFFIX, LOCK_SUFFIX))
        outs["--out's traces"] = check_output_file(companion_npz(args.out), "--out's traces file")
    for flag, attr in (("--csv", "csv"), ("--markdown", "markdown")):
        if getattr(args, attr, None):
            outs[flag] = check_output_file(getattr(args, attr), flag)
    if args.plots:
        check_output_dir(args.plots, "--plots")
    check_distinct(outs, inputs={"--scenarios": Path(args.scenarios) if args.scenarios else None})


def _output_lock(out: str | Path | None):
    """The run lock of ``out`` (``run_lock``): a second run on a live output is refused, an interrupted one's
    journal is resumable."""
    import contextlib

    from .run_lock import run_lock

    return contextlib.nullcontext() if out is None else run_lock(out)


def _journal(args: argparse.Namespace, out: str | Path | None) -> Path | None:
    """The journal of a run writing ``out`` (``None``: no output path, no journal); kept on ``args`` for the
    interruption message of ``main``."""
    from .journal import journal_path

    if out is None:
        if getattr(args, "resume", False):
            raise CLIError("--resume needs --out FILE.json: the journal of a run is kept beside its output")
        return None
    args.journal = journal_path(out)
    return args.journal


def _run_and_report(controllers: list[str], args: argparse.Namespace, title: str) -> tuple[Any, list[dict]]:
    from .evaluate import evaluate
    from .summaries import summarize, summary_table

    console = _console()
    suite = _suite(args)
    journal = _journal(args, args.out)
    run = evaluate(controllers, suite, control_period_s=args.control_period, progress=not args.no_progress,
                   keep_traces=bool(args.out or args.plots), env_kwargs=_env_kwargs(args), journal=journal,
                   resume=args.resume, trust_model=args.trust_model,
                   **backend_kwargs(args))
    if run.meta.get("resumed_episodes"):
        console.print(f"resumed: {run.meta['resumed_episodes']} episode(s) from {journal}")
    rows = summarize(run.records)
    console.print(summary_table(rows, title=title, width=console.width))
    _write_outputs(run, args, console)
    return run, rows


def _done(args: argparse.Namespace) -> None:
    """Every output is written: the journal has served."""
    from .journal import remove_journal

    if getattr(args, "journal", None) is not None:
        remove_journal(args.journal)


def cmd_eval(args: argparse.Namespace) -> int:
    _check_outputs(args)
    with _output_lock(args.out):
        _run_and_report([args.controller], args, f"impact-gym eval: {args.controller}")
        _done(args)
    return 0


def _split(spec: str) -> list[str]:
    names = [s.strip() for s in spec.split(",") if s.strip()]
    if not names:
        raise CLIError("--controllers: give at least one controller name (comma-separated)")
    return names


def cmd_compare(args: argparse.Namespace) -> int:
    from impact_gym.fileio import atomic_write

    from .summaries import summary_markdown

    names = _split(args.controllers)
    _check_outputs(args)
    with _output_lock(args.out):
        _, rows = _run_and_report(names, args, "impact-gym compare")
        if args.markdown:
            with atomic_write(args.markdown) as fh:
                fh.write(summary_markdown(rows))
        _done(args)
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    from .output_paths import check_output_dir
    from .plots import plot_run
    from .runfiles import load_run

    check_output_dir(args.out, "--out")
    run = load_run(args.run, traces=True)
    paths = plot_run(run, args.out, scenarios=args.scenario)
    if args.scenario and not paths:
        raise CLIError(f"none of the scenarios {args.scenario} is in {args.run}")
    _console().print(f"wrote {len(paths)} figure(s) to {args.out}")
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from .output_paths import check_output_dir

    console = _console()
    out = check_output_dir(args.out, "--out")
    names = _split(args.controllers)
    if args.episodes < 1:
        raise CLIError(f"--episodes must be >= 1, got {args.episodes}")
    out.mkdir(parents=True, exist_ok=True)
    with _output_lock(out / "run.json"):
        return _demo(args, out, names, console)


def _demo(args: argparse.Namespace, out: Path, names: list[str], console: Any) -> int:
    from impact_gym.fileio import atomic_write

    from .evaluate import evaluate
    from .plots import plot_run
    from .runfiles import save_csv, save_run
    from .suites import build_suite
    from .summaries import summarize, summary_markdown, summary_table

    suite = build_suite("paper+random", episodes=args.episodes, seed=args.seed)
    t0 = time.perf_counter()
    journal = _journal(args, out / "run.json")
    run = evaluate(names, suite, control_period_s=args.control_period, progress=not args.no_progress,
                   env_kwargs=_env_kwargs(args), journal=journal, resume=args.resume, trust_model=args.trust_model,
                   **backend_kwargs(args))
    if run.meta.get("resumed_episodes"):
        console.print(f"resumed: {run.meta['resumed_episodes']} episode(s) from {journal}")
    run.meta["suite"] = f"paper (all {sum(e.group.startswith('paper') for e in suite)} presets) + random " \
                        f"({args.episodes} scenarios, seed {args.seed})"
    rows = summarize(run.records)
    title = (f"impact-gym demo: {len(names)} controllers, paper presets + {args.episodes} random scenarios "
             f"(seed {args.seed}); peak ratio = peak force / oracle's (1.0 = realisable optimum)")
    table = summary_table(rows, title=title, width=console.width)
    console.print(table)
    md = [f"<!-- impact-gym demo: {run.meta['suite']}; written by `impact-gym demo` -->", "",
          "Peak-force ratio: a controller's peak total force over the privileged oracle's on the same scenario "
          "(1.0 = the realisable optimum). Bottom-outs: episodes in which the objects reached the end stop with "
          "more than 2 % of the impact energy, a failed absorption whatever its ratio (rows with any are marked "
          "*). "
          "Hold force spread: std / mean of the total force while it is held (impact_gym.baselines.episode).", "",
          summary_markdown(rows)]
    with atomic_write(out / "table.md") as fh:
        fh.write("\n".join(md))
    from rich.console import Console

    with atomic_write(out / "table.txt") as fh:
        Console(file=fh, width=200, force_terminal=False, color_system=None).print(table)
    npz = save_run(run, out / "run.json")
    save_csv(run.records, out / "run.csv")
    paper = [e.name for e in suite if e.group.startswith("paper")]
    rand = [e.name for e in suite if e.group.startswith("random")][: max(args.random_figures, 0)]
    figs = plot_run(run, out / "figures", scenarios=paper + rand)
    _done(args)
    console.print(f"wrote {out / 'table.md'}, {out / 'table.txt'}, {out / 'run.json'} (+ {npz.name if npz else '-'}),"
                  f" {out / 'run.csv'} and {len(figs)} figures in {out / 'figures'} "
                  f"({time.perf_counter() - t0:.0f} s)")
    return 0


def one_line(exc: BaseException | str) -> str:
    """A message on one line (library errors, e.g. torch's, span several)."""
    return " ".join(str(exc).split())


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:  # noqa: ANN001
    print(f"impact-gym: warning: {one_line(message)}", file=sys.stderr)


def _resume_hint(args: argparse.Namespace) -> str:
    journal = getattr(args, "journal", None)
    if journal is None or not Path(journal).is_file():
        return ""
    return (f"; the finished episodes are kept in {journal}: run the same command with --resume to play only the "
            "rest")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``impact-gym`` console script; returns the exit status."""
    import warnings

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("MPLBACKEND", "Agg")
    parser = build_parser()
    args = parser.parse_args(list(argv) if argv is not None else None)
    try:
        with warnings.catch_warnings(), deferred_ray_shutdown():  # Ray stops while the command writes its files
            warnings.showwarning = _show_warning
            status = args.func(args)
    except (CLIError, ValueError) as exc:
        print(f"impact-gym: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except OSError as exc:  # every I/O error (disk full, permissions, a file gone...): one line, and the way on
        print(f"impact-gym: error: {one_line(exc)}{_resume_hint(args)}", file=sys.stderr)
        return 2
    except FloatingPointError as exc:  # the kernel refused a step (``guard_errors.PhysicsGuardError``): a bug to report
        print(f"impact-gym: error: {one_line(exc)}{_resume_hint(args)}", file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        print(f"impact-gym: interrupted{_resume_hint(args)}", file=sys.stderr)
        return 130
    return int(status or 0)


