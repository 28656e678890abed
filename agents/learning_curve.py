"""Learning-curve figure of a training run: return and peak-force ratio vs. env steps, EPPC beside it.

    python -m impact_gym.agents.learning_curve RUN_DIR [RUN_DIR ...] --out curve.png

Reads each run's ``learning_curve.json`` (written by ``SuiteEvalCallback``: the policy and EPPC on the same
fixed-seed suite of the default randomization).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def plot_learning_curves(run_dirs: list[Path], out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_r, ax_p) = plt.subplots(1, 2, figsize=(11, 4))
    eppc = None
    for run in run_dirs:
        curve = json.loads((Path(run) / "learning_curve.json").read_text())
        meta_path = Path(run) / "agent.json"
        algo = json.loads(meta_path.read_text()).get("algo", "?") if meta_path.is_file() else "?"
        label = f"{algo}: {Path(run).name}"
        steps = [c["timesteps"] / 1e6 for c in curve]
        ax_r.plot(steps, [c["mean_return"] for c in curve], "o-", label=label)
        ax_p.plot(steps, [c["mean_peak_force_ratio"] for c in curve], "o-", label=label)
        eppc = curve[-1]
    if eppc is not None:
        ax_r.axhline(eppc["eppc_mean_return"], color="k", ls="--", label="EPPC (same suite)")
        ax_p.axhline(eppc["eppc_mean_peak_force_ratio"], color="k", ls="--", label="EPPC (same suite)")
    ax_p.axhline(1.0, color="0.5", lw=0.8)
    ax_r.set_xlabel("env steps [millions]")
    ax_p.set_xlabel("env steps [millions]")
    ax_r.set_ylabel("mean return")
    ax_p.set_ylabel("mean peak force / oracle's")
    ax_p.set_ylim(0.95, min(3.0, ax_p.get_ylim()[1]))
    for ax in (ax_r, ax_p):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("impact-gym: learning curves on the fixed-seed evaluation suite (default randomization)")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", type=Path)
    p.add_argument("--out", type=Path, default=Path("learning_curve.png"))
    args = p.parse_args(argv)
    print(plot_learning_curves(args.runs, args.out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())


def plot_curve_bands(bands: dict[str, dict[str, dict[str, list[float]]]], out: Path) -> Path:
    """Learning curves of a sweep: per configuration, the IQM over seeds with its 95 % bootstrap band
    (``agents.sweep.curve_bands``), return and peak-force ratio side by side."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for name, metrics in bands.items():
        for ax, metric in zip(axes, ("return", "peak_force_ratio"), strict=True):
            band = metrics[metric]
            steps = [s / 1e6 for s in band["steps"]]
            (line,) = ax.plot(steps, band["iqm"], "o-", ms=3, label=f"{name} ({max(band['n'], default=0)} seeds)")
            ax.fill_between(steps, band["ci_low"], band["ci_high"], color=line.get_color(), alpha=0.25, lw=0)
    for ax, label in zip(axes, ("return (IQM over seeds)", "peak force / oracle's (IQM over seeds)"), strict=True):
        ax.set_xlabel("env steps [millions]")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("impact-gym sweep: learning curves, IQM over seeds and 95 % bootstrap band")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
