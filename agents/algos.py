"""The SB3 algorithms an agent can be trained with, by name (``--algo``)."""

from __future__ import annotations

ALGOS = ("ppo", "sac", "td3", "tqc")


def algo_class(name: str):
    """The SB3 (or sb3-contrib) class of an algorithm name."""
    name = name.lower()
    if name == "tqc":
        from sb3_contrib import TQC

        return TQC
    import stable_baselines3 as sb3

    classes = {"ppo": sb3.PPO, "sac": sb3.SAC, "td3": sb3.TD3}
    if name not in classes:
        raise ValueError(f"algo must be one of {list(ALGOS)}, got {name!r}")
    return classes[name]
