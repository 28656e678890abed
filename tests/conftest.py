"""Test session set-up: refuse to run on a stale install instead of failing in every module."""

from __future__ import annotations

import importlib.util
import os

import pytest


def pytest_configure(config: pytest.Config) -> None:
    # baselines/ and agents/ install as impact_gym.baselines and impact_gym.agents (pyproject's package-dir); an
    # editable install made before that mapping cannot import them.
    if importlib.util.find_spec("impact_gym.baselines") is None:
        pytest.exit("impact_gym.baselines is not importable: the install predates the package layout of "
                    "pyproject.toml; re-install it (python -m pip install --no-deps -e .)", returncode=4)


# impact-gym eval/compare/demo default to one worker process per core (docs/scale.md); the suite runs them in
# its own process (pytest -n 2 already uses the cores), the parallel tests pass --workers themselves.
os.environ.setdefault("IMPACT_GYM_WORKERS", "1")
