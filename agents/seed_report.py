"""Seed statistics of trained configurations on the held-out tracks, beside the scripted controllers.

    python -m impact_gym.agents.seed_report --config robust='runs/robust/seed*' --config residual='runs/res/seed*' \
        --baselines ideal=base/ideal.json,lab=base/lab.json,harsh=base/harsh.json --out docs/agents_robust

Inputs: the runs' ``track_eval.json`` (``agents/seed_eval.py``) and, per track, ``impact-gym compare --out``
files of the scripted controllers and ``oracle-realism`` on that track's held-out suite (same seeds). The track
ratio of an episode is its peak force over ``oracle-realism``'s on the same scenario and realism draw (the
reference of the tracks, ``impact_gym.baselines.tracks``; under ``ideal`` it is the oracle). Per
configuration and track, each seed's final policy gives one mean ratio, one mean return and one bottom-out
count over the suite; over the seeds: interquartile mean and 95 % percentile-bootstrap interval of the IQM
(``impact_gym.baselines.seed_stats``). Writes ``OUT.json`` (every number), ``OUT.md`` (the table) and
``OUT_curves.png`` (learning curves: the seeds' IQM and its 95 % band of the mean track ratio against env steps).
"""

from __future__ import annotations

import argparse
import glob
import json
from pathlib import Path
from typing import Any

import numpy as np

from impact_gym.baselines.seed_stats import curve_band, seed_summary

REFERENCE = "oracle-realism"


def load_baselines(paths: Path | list[Path]) -> dict[str, dict[int, dict[str, Any]]]:
    """``controller -> seed -> record`` of one or more ``impact-gym compare --out`` files of the same suite."""
    paths = [paths] if isinstance(paths, (str, Path)) else list(paths)
    out: dict[str, dict[int, dict[str, Any]]] = {}
    for path in paths:
        data = json.loads(Path(path).read_text())
        for r in data["records"] if isinstance(data, dict) else data:
            out.setdefault(r["controller"], {})[int(r["seed"])] = r
    if REFERENCE not in out:
        raise ValueError(f"{paths}: no {REFERENCE!r} records (the track reference); run compare with it")
    return out


def _episode_stats(records: list[dict[str, Any]], ref_peak: dict[int, float]) -> dict[str, float]:
    missing = [r["seed"] for r in records if int(r["seed"]) not in ref_peak]
    if missing:
        raise ValueError(f"no reference peak for seeds {missing[:5]}: the baselines are of another suite")
    ratio = [r["peak_force"] / ref_peak[int(r["seed"])] for r in records]
    return {"ratio": float(np.mean(ratio)), "return": float(np.mean([r["return"] for r in records])),
            "bottom_outs": int(sum(bool(r["bottomed_out"]) for r in records)), "n": len(records)}


def scripted_rows(baselines: dict[str, dict[int, dict[str, Any]]]) -> dict[str, dict[str, float]]:
    ref = {s: r["peak_force"] for s, r in baselines[REFERENCE].items()}
    return {name: {**_episode_stats(list(recs.values()), ref),
                   "privileged": bool(next(iter(recs.values())).get("privileged", False))}
            for name, recs in baselines.items()}


def config_rows(runs: list[Path], baselines: dict[str, dict[int, dict[str, Any]]], track: str) -> dict[str, Any]:
    ref = {s: r["peak_force"] for s, r in baselines[REFERENCE].items()}
    finals, curves_ratio, curves_return = [], [], []
    for run in runs:
        by_step = json.loads((run / "track_eval.json").read_text())["tracks"][track]
        steps = sorted(by_step, key=int)
        stats = [_episode_stats(by_step[s], ref) for s in steps]
        finals.append({"run": str(run), "steps": int(steps[-1]), **stats[-1]})
        curves_ratio.append(([int(s) for s in steps], [x["ratio"] for x in stats]))
        curves_return.append(([int(s) for s in steps], [x["return"] for x in stats]))
    return {
        "seeds": finals,
        "ratio": seed_summary([f["ratio"] for f in finals]),
        "return": seed_summary([f["return"] for f in finals]),
        "bottom_outs": seed_summary([float(f["bottom_outs"]) for f in finals]),
        "curve_ratio": curve_band(curves_ratio),
        "curve_return": curve_band(curves_return),
    }


def report(configs: dict[str, list[Path]], baselines: dict[str, Path | list[Path]]) -> dict[str, Any]:
    out: dict[str, Any] = {"tracks": {}}
    for track, path in baselines.items():
        base = load_baselines(path)
        out["tracks"][track] = {"scripted": scripted_rows(base),
                                "configs": {name: config_rows(runs, base, track) for name, runs in configs.items()}}
    return out


def goals(rep: dict[str, Any], config: str) -> dict[str, Any]:
    """Issue 12's goals for ``config``: on lab and harsh the IQM's 95 % CI lies below the best non-privileged
    scripted controller's mean track ratio and its seeds bottom out no more (median) than that controller; on
    ideal its IQM is within 3 % of EPPC's mean."""
    out = {}
    for track, t in rep["tracks"].items():
        c = t["configs"][config]
        if track == "ideal":
            eppc = t["scripted"]["eppc"]["ratio"]
            out[track] = {"eppc_ratio": eppc, "iqm": c["ratio"]["iqm"], "met": c["ratio"]["iqm"] <= 1.03 * eppc}
            continue
        name, best = min(((n, s) for n, s in t["scripted"].items() if not s["privileged"]),
                         key=lambda kv: kv[1]["ratio"])
        median_bottom = float(np.median([f["bottom_outs"] for f in c["seeds"]]))
        out[track] = {"best_scripted": name, "best_ratio": best["ratio"], "best_bottom_outs": best["bottom_outs"],
                      "ci_high": c["ratio"]["ci_high"], "median_bottom_outs": median_bottom,
                      "met": c["ratio"]["ci_high"] < best["ratio"] and median_bottom <= best["bottom_outs"]}
    return out


def markdown(rep: dict[str, Any]) -> str:
    lines = ["| track | controller | seeds | track ratio: IQM [95 % CI] (scripted: mean) | return: IQM [95 % CI] "
             "| bottom-outs / 100 |", "|---|---|---|---|---|---|"]
    for track, t in rep["tracks"].items():
        for name, c in t["configs"].items():
            r, g, b = c["ratio"], c["return"], c["bottom_outs"]
            lines.append(f"| {track} | **{name}** | {r['n']} | {r['iqm']:.3f} [{r['ci_low']:.3f}, {r['ci_high']:.3f}] "
                         f"| {g['iqm']:.3f} [{g['ci_low']:.3f}, {g['ci_high']:.3f}] | {b['iqm']:.1f} "
                         f"({b['min']:.0f}-{b['max']:.0f}) |")
        for name, s in sorted(t["scripted"].items(), key=lambda kv: kv[1]["ratio"]):
            tag = " (privileged)" if s["privileged"] else ""
            lines.append(f"| {track} | {name}{tag} | - | {s['ratio']:.3f} | {s['return']:.3f} | {s['bottom_outs']} |")
    return "\n".join(lines) + "\n"


def plot_curves(rep: dict[str, Any], out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tracks = list(rep["tracks"])
    fig, axes = plt.subplots(2, len(tracks), figsize=(5 * len(tracks), 7), squeeze=False)
    for j, track in enumerate(tracks):
        t = rep["tracks"][track]
        for row, key in enumerate(("curve_ratio", "curve_return")):
            ax = axes[row][j]
            seen: list[float] = []
            for name, c in t["configs"].items():
                band = c[key]
                x = np.array(band["steps"]) / 1e3
                ax.plot(x, band["iqm"], "o-", label=f"{name} (IQM of {max(band['n'])} seeds)")
                ax.fill_between(x, band["ci_low"], band["ci_high"], alpha=0.25)
                seen += list(band["ci_low"]) + list(band["ci_high"])
            metric = "ratio" if row == 0 else "return"
            best = min((s for s in t["scripted"].items() if not s[1]["privileged"]), key=lambda kv: kv[1]["ratio"])
            seen.append(t["scripted"][best[0]][metric])
            # Zoomed on the agents and the best scripted controller; a scripted line off that range is named only.
            lo, hi = min(seen), max(seen)
            pad = 0.1 * (hi - lo) or 0.01 * abs(hi) or 0.01
            ax.set_ylim(lo - pad, hi + pad)
            for name in dict.fromkeys(["eppc", best[0]]):
                if name in t["scripted"]:
                    value = t["scripted"][name][metric]
                    off = "" if lo - pad <= value <= hi + pad else f": {value:.3f}, off the axis"
                    ax.axhline(value, ls="--", lw=1, color="k" if name == "eppc" else "C3",
                               label=f"{name} (scripted{off})")
            ax.set_xlabel("fine-tuning / training env steps [thousands]")
            ax.set_ylabel("mean track ratio (peak / oracle-realism's)" if row == 0 else "mean return")
            ax.set_title(f"{track} track (100 held-out scenarios)")
            ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m impact_gym.agents.seed_report",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--config", action="append", required=True, help="NAME=GLOB of run directories")
    parser.add_argument("--baselines", required=True,
                        help="TRACK=FILE.json[+FILE.json],... (impact-gym compare --out of the track's suite)")
    parser.add_argument("--out", required=True, type=Path, help="output prefix (OUT.json, OUT.md, OUT_curves.png)")
    args = parser.parse_args(argv)
    configs = {}
    for spec in args.config:
        name, _, pattern = spec.partition("=")
        runs = [Path(p) for p in sorted(glob.glob(pattern)) if (Path(p) / "track_eval.json").is_file()]
        if not runs:
            raise SystemExit(f"--config {spec}: no run directory with a track_eval.json matches {pattern!r}")
        configs[name] = runs
    baselines = {k: [Path(f) for f in v.split("+")] for k, v in (s.split("=", 1) for s in args.baselines.split(","))}
    rep = report(configs, baselines)
    rep["goals"] = {name: goals(rep, name) for name in configs}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    Path(f"{args.out}.json").write_text(json.dumps(rep, indent=1))
    Path(f"{args.out}.md").write_text(markdown(rep))
    plot_curves(rep, Path(f"{args.out}_curves.png"))
    print(markdown(rep))
    print(json.dumps(rep["goals"], indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
