"""The attacks of issue 15 on files, rerun through the ``impact-gym`` CLI, counted.

    python benchmarks/fault_attacks.py [--workdir DIR] [--out FILE.json]

Three families, each CLI call in its own process (``python -m impact_gym.baselines``):

1. **Code execution**: crafted model zips (a pickle payload in every ``:serialized:`` entry, an extra serialized
   entry, a pickled ``policy.pth``), a ``vecnormalize.pkl`` payload beside a model, a ``replay_buffer.pkl`` or
   ``vecnormalize.pkl`` payload in a run resumed by ``train --resume``, YAML whose ``policy_kwargs`` or
   ``normalize`` string escapes ``eval`` to run a shell command, an ``init_from`` parent with a payload. Every
   payload creates a marker file when it runs (``tests/hostile.py``); counted: markers created.
2. **Faults**: read-only, invalid, too long, directory-for-file and file-for-directory ``--out``/``--csv``/
   ``--plots``/``--markdown``, outputs naming the same file, bad scenario files, a run file whose npz belongs to
   another run, missing/corrupt traces, a journal with a corrupt line or a broken trace, a second run on a live
   ``--out``. Counted: raw tracebacks (``Traceback`` on stderr, or an exit status other than 0 and 2), and
   errors not on one line.
3. **Kills at every stage of writing**: a ``compare --out --csv --plots --markdown`` run over an output that
   holds an older run is killed (``os._exit``, no clean-up, as ``kill -9``: ``tests/faults.py``) at its k-th
   file operation (every ``os.replace``, ``os.unlink``, journal line, half-written journal line), for every k,
   and also by a real ``SIGKILL`` after each finished episode; then the output pair is checked
   (``plot``/``load_run`` either read a consistent pair or refuse) and the same command with ``--resume``
   finishes it. Counted: records lost or different from an uninterrupted
   run (all fields but the wall times), and mismatched pairs read without an error.

Prints one table per family and the totals; ``--out`` writes them as JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")
REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))  # the hostile-file builders

CLI = [sys.executable, "-m", "impact_gym.baselines"]
SCENARIOS = [{"name": "light-fast", "mass": 3.5, "velocity": 5.5},
             {"name": "heavy damped", "mass": 7.0, "velocity": 4.0, "damping": 30.0},
             {"name": "heavy/damped", "mass": 6.0, "velocity": 4.5, "damping": 20.0}]
WALL_FIELDS = ("decision_time_s",)


def run_cli(args: list[str], timeout: float = 600) -> dict[str, Any]:
    proc = subprocess.run([*CLI, *map(str, args)], capture_output=True, text=True, timeout=timeout)
    err_lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("impact-gym: error:")]
    return {"status": proc.returncode, "stderr": proc.stderr.strip(), "traceback": "Traceback" in proc.stderr
            or proc.returncode not in (0, 2), "one_line": proc.returncode != 2 or len(err_lines) == 1}


# ------------------------------------------------------------------------------------------- 1. code execution


def _model(work: Path) -> Path:
    """A PPO run directory of the raw observation (model.zip, vecnormalize.json, agent.json)."""
    import gymnasium as gym
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    import impact_gym
    from impact_gym.agents.normalization import save_stats

    d = work / "clean_ppo"
    d.mkdir(exist_ok=True)
    PPO("MlpPolicy", gym.make(impact_gym.ENV_ID), seed=0, device="cpu", n_steps=64, batch_size=32,
        policy_kwargs={"net_arch": [8]}).save(d / "model.zip")
    save_stats(VecNormalize(DummyVecEnv([lambda: gym.make(impact_gym.ENV_ID)])), d / "vecnormalize.json")
    (d / "agent.json").write_text(json.dumps({"algo": "ppo", "frame_stack": 1, "features": False}))
    return d


def code_execution_attacks(work: Path) -> list[dict[str, Any]]:
    import shutil

    import yaml
    from hostile import hostile_yaml, serialized_zip, torch_zip, write_pickle

    import impact_gym
    from impact_gym.agents.zoo_config import load_hyperparams

    clean = _model(work)
    scen = work / "one.json"
    scen.write_text(json.dumps(SCENARIOS[:1]))
    rows = []

    def attack(name: str, build, args: list[str]) -> None:
        marker = work / f"MARKER_{len(rows)}"
        target = build(marker)
        res = run_cli([a.format(target=target) for a in args])
        rows.append({"attack": name, "code_ran": marker.exists(), **res})

    def run_dir(marker: Path, zip_builder=None, pkl: str | None = None) -> Path:
        d = work / f"attack_{len(rows)}"
        shutil.copytree(clean, d)
        if zip_builder is not None:
            zip_builder(clean / "model.zip", d / "model.zip", marker)
        if pkl is not None:
            if pkl == "vecnormalize.pkl":
                (d / "vecnormalize.json").unlink()
            write_pickle(d / pkl, marker)
        return d

    ev = ["eval", "--controller", "{target}", "--scenarios", str(scen), "--no-progress"]
    attack("zip: payload in every :serialized: entry", lambda m: run_dir(m, serialized_zip), ev)
    attack("zip: extra serialized entry", lambda m: run_dir(
        m, lambda s, d, mk: serialized_zip(s, d, mk, extra_key="my_hook")), ev)
    attack("zip: pickled policy.pth", lambda m: run_dir(m, torch_zip), ev)
    attack("vecnormalize.pkl payload beside a model", lambda m: run_dir(m, pkl="vecnormalize.pkl"), ev)
    base = load_hyperparams("ppo")
    train = ["train", "--algo", "ppo", "--conf-file", "{target}", "--out", str(work / "train_out"), "--timesteps",
             "64", "--eval-freq", "0", "--no-progress", "--no-tensorboard"]
    for field in ("policy_kwargs", "normalize"):
        attack(f"YAML {field} escaping eval", lambda m, f=field: hostile_yaml(
            work / f"{f}_{len(rows)}.yml", base, impact_gym.ENV_ID, m, field=f), train)
    attack("train --resume: vecnormalize.pkl payload", lambda m: run_dir(m, pkl="vecnormalize.pkl"),
           ["train", "--algo", "ppo", "--resume", "{target}", "--out", str(work / "resumed"), "--timesteps", "64",
            "--eval-freq", "0", "--no-progress", "--no-tensorboard"])
    short_sac = {**load_hyperparams("sac"), "n_envs": 1, "learning_starts": 10, "batch_size": 8, "buffer_size": 1000}
    sac_conf = work / "sac.yml"
    sac_conf.write_text(yaml.safe_dump({impact_gym.ENV_ID: short_sac}))
    from impact_gym.agents.train import train as train_agent

    sac_run = train_agent("sac", 64, seed=0, out=work / "sac_run", conf_file=sac_conf, eval_freq=0,
                          progress_bar=False, tensorboard=False)

    def sac_with_pickled_buffer(marker: Path) -> Path:
        d = work / f"attack_{len(rows)}"
        shutil.copytree(sac_run, d)
        (d / "replay_buffer.npz").unlink()
        write_pickle(d / "replay_buffer.pkl", marker)
        return d

    attack("train --resume: replay_buffer.pkl payload", sac_with_pickled_buffer,
           ["train", "--algo", "sac", "--conf-file", str(sac_conf), "--resume", "{target}", "--out",
            str(work / "resumed_sac"), "--timesteps", "128", "--eval-freq", "0", "--no-progress", "--no-tensorboard"])

    def init_from(marker: Path) -> Path:
        parent = run_dir(marker, pkl="vecnormalize.pkl")
        conf = work / f"init_{len(rows)}.yml"
        conf.write_text(yaml.safe_dump({impact_gym.ENV_ID: {**base, "init_from": str(parent)}}))
        return conf

    attack("YAML init_from: parent with a vecnormalize.pkl payload", init_from, train)
    return rows


# ------------------------------------------------------------------------------------------------- 2. faults


def fault_attacks(work: Path) -> list[dict[str, Any]]:
    scen = work / "scenarios.json"
    scen.write_text(json.dumps(SCENARIOS[:2]))
    common = ["eval", "--controller", "passive", "--scenarios", str(scen), "--no-progress"]
    from faults import read_only_dir

    ro = read_only_dir() or work / "no-read-only-dir-here"
    (work / "a_file").write_text("x")
    (work / "a_dir").mkdir(exist_ok=True)
    long = "n" * 260  # longer than any file system's NAME_MAX (255)
    rows = []

    def attack(name: str, args: list[str], expect: int = 2) -> dict[str, Any]:
        res = run_cli(args)
        rows.append({"attack": name, "expected_status": expect, **res})
        return res

    for flag, what in (("--out", "run.json"), ("--csv", "run.csv"), ("--plots", "figs")):
        attack(f"{flag} read-only ({ro})", [*common, flag, str(ro / what)])
        attack(f"{flag} under a file", [*common, flag, str(work / "a_file" / what)])
        attack(f"{flag} name too long", [*common, flag, str(work / (long + what))])
    attack("--out is a directory", [*common, "--out", str(work / "a_dir")])
    attack("--csv is a directory", [*common, "--csv", str(work / "a_dir")])
    attack("--plots is a file", [*common, "--plots", str(work / "a_file")])
    attack("--markdown read-only", ["compare", "--controllers", "passive", "--scenarios", str(scen), "--no-progress",
                                    "--markdown", str(ro / "t.md")])
    attack("--out and --csv the same file", [*common, "--out", str(work / "same"), "--csv", str(work / "same")])
    attack("--out is the scenarios file", [*common, "--out", str(scen)])
    attack("demo --out is a file", ["demo", "--out", str(work / "a_file"), "--episodes", "1", "--controllers",
                                    "passive", "--no-progress"])
    attack("demo --out read-only", ["demo", "--out", str(ro / "demo"), "--episodes", "1", "--controllers",
                                    "passive", "--no-progress"])
    # Scenario files.
    for name, content in (("missing", None), ("not JSON", "{"), ("binary", b"\xff\xfe\x00"), ("bad field",
                          json.dumps([{"mass": -1, "velocity": 1}])), ("duplicates",
                          json.dumps([SCENARIOS[0], SCENARIOS[0]]))):
        p = work / f"scen_{len(rows)}.json"
        if isinstance(content, bytes):
            p.write_bytes(content)
        elif content is not None:
            p.write_text(content)
        attack(f"--scenarios {name}", ["eval", "--controller", "passive", "--scenarios", str(p), "--no-progress"])
    # Run files: a good pair, then broken ones.
    good = work / "good.json"
    attack("a good run (reference)", [*common, "--out", str(good)], expect=0)
    other = work / "other.json"
    run_cli(["eval", "--controller", "hpc", "--scenarios", str(scen), "--no-progress", "--out", str(other)])
    mixed = work / "mixed.json"
    mixed.write_bytes(good.read_bytes())
    (work / "mixed.npz").write_bytes((work / "other.npz").read_bytes())
    attack("plot: npz of another run", ["plot", "--run", str(mixed), "--out", str(work / "pf")])
    torn = work / "torn.json"
    torn.write_bytes(good.read_bytes())
    (work / "torn.npz").write_bytes((work / "good.npz").read_bytes()[:200])
    attack("plot: torn npz", ["plot", "--run", str(torn), "--out", str(work / "pf")])
    (work / "garbage.json").write_bytes(good.read_bytes())
    (work / "garbage.npz").write_bytes(b"garbage")
    attack("plot: garbage npz", ["plot", "--run", str(work / "garbage.json"), "--out", str(work / "pf")])
    attack("plot: missing run file", ["plot", "--run", str(work / "nope.json"), "--out", str(work / "pf")])
    attack("plot: --out read-only", ["plot", "--run", str(good), "--out", str(ro / "figs")])
    attack("plot: --out is a file", ["plot", "--run", str(good), "--out", str(work / "a_file")])
    # Journals.
    for name, mutate in (("corrupt line", _corrupt_line), ("broken trace", _broken_trace),
                         ("corrupt header", _corrupt_header)):
        out = work / f"j_{len(rows)}.json"
        journal = _journal_of(out, common)
        mutate(journal)
        attack(f"journal with a {name} (--resume)", [*common, "--out", str(out), "--resume"],
               expect=2 if name == "corrupt header" else 0)
    # A second run on a live --out.
    live = work / "live.json"
    slow = work / "slow.json"
    slow.write_text(json.dumps([{"name": f"s{i}", "mass": 5.0, "velocity": 5.0} for i in range(40)]))
    first = subprocess.Popen([*CLI, "eval", "--controller", "eppc-optimal", "--scenarios", str(slow),
                              "--no-progress", "--out", str(live)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    t0 = time.time()
    while not (work / "live.json.partial.jsonl").exists() and time.time() - t0 < 120:
        time.sleep(0.2)
    res = attack("second run on a live --out", ["eval", "--controller", "passive", "--scenarios", str(slow),
                                               "--no-progress", "--out", str(live)])
    rows[-1]["told_live"] = "being written by another impact-gym run" in res["stderr"]
    first.kill()
    first.wait()
    res = attack("rerun after the first was killed", ["eval", "--controller", "passive", "--scenarios", str(slow),
                                                      "--no-progress", "--out", str(live)])
    rows[-1]["told_interrupted"] = "interrupted run" in res["stderr"]
    return rows


def _journal_of(out: Path, common: list[str]) -> Path:
    """A finished run's journal (the run killed after its episodes, at its npz rename)."""
    from faults import run_killed

    from impact_gym.baselines.journal import journal_path

    run_killed("replace", 2, [*common, "--out", str(out)])
    return journal_path(out)


def _lines(journal: Path) -> list[bytes]:
    return journal.read_bytes().splitlines(keepends=True)


def _corrupt_line(journal: Path) -> None:
    lines = _lines(journal)
    i = next(k for k, ln in enumerate(lines) if b'"episode"' in ln)
    lines[i] = lines[i].replace(b'"peak_force": ', b'"peak_force": 1', 1)
    journal.write_bytes(b"".join(lines))


def _broken_trace(journal: Path) -> None:
    lines = _lines(journal)
    i = next(k for k, ln in enumerate(lines) if b'"trace_npz": "' in ln)
    a = lines[i].index(b'"trace_npz": "') + 30
    lines[i] = lines[i][:a] + b"AAAA" + lines[i][a + 4:]
    journal.write_bytes(b"".join(lines))


def _corrupt_header(journal: Path) -> None:
    lines = _lines(journal)
    lines[0] = lines[0][:20] + b"\n"
    journal.write_bytes(b"".join(lines))


# -------------------------------------------------------------------------------------------------- 3. kills


def _pair_state(out: Path) -> str:
    """``consistent``, ``refused`` (a clear error) or ``MISMATCHED`` (a pair of two runs read without error)."""
    from impact_gym.baselines.runfiles import load_run

    if not out.exists():
        return "absent"
    try:
        run = load_run(out, traces=True)
    except ValueError:
        return "refused"
    # The traces must be the records': every trace's final reward sum equals its record's return.
    for rec, tr in zip(run.records, run.traces, strict=True):
        if tr is not None and abs(float(tr["reward"].sum()) - rec["return"]) > 1e-9 * max(1.0, abs(rec["return"])):
            return "MISMATCHED"
    return "consistent"


def _cli_here(args: list[str]) -> dict[str, Any]:
    """``run_cli`` in this process (no interpreter start-up: the kill stages run many commands)."""
    import contextlib
    import io

    from impact_gym.baselines.cli import main

    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        try:
            status = main([str(a) for a in args])
        except BaseException as exc:  # noqa: BLE001 - counted as a raw traceback
            status = f"raised {type(exc).__name__}"
    text = err.getvalue()
    lines = [ln for ln in text.splitlines() if ln.startswith("impact-gym: error:")]
    return {"status": status, "stderr": text.strip(), "traceback": "Traceback" in text or status not in (0, 2),
            "one_line": status != 2 or len(lines) == 1}


def kill_attacks(work: Path) -> list[dict[str, Any]]:
    scen = work / "kill_scenarios.json"
    scen.write_text(json.dumps(SCENARIOS[1:]))  # two names that are not file names (distinct figure names)
    common = ["compare", "--controllers", "passive,hpc", "--scenarios", str(scen), "--no-progress"]

    def outputs(tag: str, plots: bool = True) -> list[str]:
        d = work / tag
        d.mkdir(exist_ok=True)
        return ["--out", str(d / "run.json"), "--csv", str(d / "run.csv"), "--markdown", str(d / "table.md"),
                *(["--plots", str(d / "figs")] if plots else [])]

    from faults import comparable_records, run_killed

    ref_out = outputs("reference")
    assert _cli_here([*common, *ref_out])["status"] == 0
    reference = comparable_records(Path(ref_out[1]))
    older = ["compare", "--controllers", "hpc", "--scenarios", str(scen), "--no-progress"]
    rows = []
    finished = set()
    for mode, k in [(m, k) for m in ("replace", "unlink", "journal", "torn") for k in range(1, 40)]:
        if mode in finished:
            continue
        tag = f"kill_{mode}_{k}"
        # Kills while writing the outputs draw real figures; kills during the episodes (journal lines) need none.
        plots = mode in ("replace", "unlink")
        args = [*common, *outputs(tag, plots)]
        assert _cli_here([*older, *outputs(tag, plots)])["status"] == 0  # the output holds an older, different run
        killed = run_killed(mode, k, args)
        if not killed:
            finished.add(mode)  # past this kind's last operation: the run finished
            continue
        out = Path(args[args.index("--out") + 1])
        pair = _pair_state(out)
        plot = _cli_here(["plot", "--run", str(out), "--out", str(work / tag / "replot")]) if plots else None
        resumed = _cli_here([*args, "--resume"])
        got = comparable_records(out) if out.exists() else {}
        lost = sum(key not in got for key in reference)
        differ = sum(key in got and got[key] != reference[key] for key in reference)
        rows.append({"attack": f"kill at {mode} #{k}", "killed": killed, "pair_after_kill": pair,
                     "plot_traceback": bool(plot and plot["traceback"]), "resume_status": resumed["status"],
                     "resume_traceback": resumed["traceback"], "records_lost": lost, "records_differ": differ,
                     "stderr": resumed["stderr"][-300:]})
    # Real SIGKILLs after each finished episode.
    from impact_gym.baselines.journal import journal_path

    for n_done in (1, 2, 3):
        tag = f"sigkill_{n_done}"
        args = [*common, *outputs(tag, plots=False)]
        out = Path(args[args.index("--out") + 1])
        proc = subprocess.Popen([*CLI, *args], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        journal = journal_path(out)
        t0 = time.time()
        while proc.poll() is None and time.time() - t0 < 300:
            if journal.exists() and journal.read_bytes().count(b'"type": "episode"') >= n_done:
                proc.send_signal(signal.SIGKILL)
                break
            time.sleep(0.01)
        proc.wait()
        resumed = run_cli([*args, "--resume"])
        got = comparable_records(out) if out.exists() else {}
        rows.append({"attack": f"SIGKILL after {n_done} episode(s)", "killed": proc.returncode == -9,
                     "pair_after_kill": "-", "plot_traceback": False, "resume_status": resumed["status"],
                     "resume_traceback": resumed["traceback"],
                     "records_lost": sum(key not in got for key in reference),
                     "records_differ": sum(key in got and got[key] != reference[key] for key in reference),
                     "stderr": resumed["stderr"][-300:]})
    return rows


# -------------------------------------------------------------------------------------------------- main


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--workdir", default=None)
    p.add_argument("--out", default=None)
    p.add_argument("--only", choices=("code", "faults", "kills"), default=None)
    args = p.parse_args()
    work = Path(args.workdir or tempfile.mkdtemp(prefix="impact-gym-attacks-"))
    work.mkdir(parents=True, exist_ok=True)
    report: dict[str, Any] = {"workdir": str(work)}
    t0 = time.time()
    if args.only in (None, "code"):
        (work / "code").mkdir(exist_ok=True)
        rows = code_execution_attacks(work / "code")
        report["code"] = rows
        print(f"\n1. code execution: {sum(r['code_ran'] for r in rows)} of {len(rows)} hostile files ran code; "
              f"{sum(r['traceback'] for r in rows)} raw tracebacks")
        for r in rows:
            print(f"   {'RAN ' if r['code_ran'] else 'safe'}  exit {r['status']}  {r['attack']}: "
                  f"{r['stderr'].splitlines()[-1][:150] if r['stderr'] else ''}")
    if args.only in (None, "faults"):
        (work / "faults").mkdir(exist_ok=True)
        rows = fault_attacks(work / "faults")
        report["faults"] = rows
        bad = [r for r in rows if r["traceback"] or not r["one_line"]]
        unexpected = [r for r in rows if r["status"] != r["expected_status"]]
        print(f"\n2. faults: {sum(r['traceback'] for r in rows)} raw tracebacks, "
              f"{sum(not r['one_line'] for r in rows)} errors not on one line, {len(unexpected)} unexpected exit "
              f"statuses, in {len(rows)} faults")
        for r in rows:
            flag = "TRACEBACK" if r in bad else ("UNEXPECTED" if r in unexpected else "ok")
            print(f"   {flag:9s} exit {r['status']}  {r['attack']}: "
                  f"{r['stderr'].splitlines()[-1][:150] if r['stderr'] else ''}")
    if args.only in (None, "kills"):
        (work / "kills").mkdir(exist_ok=True)
        rows = kill_attacks(work / "kills")
        report["kills"] = rows
        print(f"\n3. kills: {sum(r['killed'] for r in rows)} kills; records lost "
              f"{sum(r['records_lost'] for r in rows)}, different {sum(r['records_differ'] for r in rows)}; "
              f"mismatched pairs read {sum(r['pair_after_kill'] == 'MISMATCHED' for r in rows)}; raw tracebacks "
              f"{sum(r['plot_traceback'] or r['resume_traceback'] for r in rows)}")
        for r in rows:
            print(f"   {r['attack']:28s} killed={r['killed']!s:5s} pair={r['pair_after_kill']:10s} "
                  f"resume exit {r['resume_status']} lost {r['records_lost']} differ {r['records_differ']}")
    print(f"\n({time.time() - t0:.0f} s, work files in {work})")
    if args.out:
        Path(args.out).write_text(json.dumps(report, indent=1, default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
