"""The layer rule (tests/layering.py): imports point down the layers and make no circle."""

from __future__ import annotations

from layering import check, layer_of, package_sources

_B = "impact_gym.baselines"


def test_the_package_keeps_the_layer_rule() -> None:
    assert check(package_sources()) == []


def test_every_module_is_in_a_layer() -> None:
    assert all(layer_of(m) is not None for m in package_sources())


def test_a_forbidden_import_is_reported() -> None:
    sources = package_sources()
    # The harness's registry reaching up into the agents, as baselines/controllers.py once did.
    lazy_import = "\n\ndef f():\n    from impact_gym.agents.policy import x\n"
    bad = {**sources, f"{_B}.eppc": sources[f"{_B}.eppc"] + lazy_import}
    problems = check(bad)
    assert any(p.startswith(f"{_B}.eppc (controllers) imports impact_gym.agents.policy (agents)") for p in problems)
    # A relative import from the physics up to the envs.
    bad = {**sources, "impact_gym.physics.kernel": sources["impact_gym.physics.kernel"] + "\nfrom ..env import E\n"}
    assert any("impact_gym.physics.kernel (physics) imports impact_gym.env (envs)" in p for p in check(bad))


def test_a_circle_is_reported_even_within_a_layer() -> None:
    sources = package_sources()
    bad = {**sources, f"{_B}.hpc": sources[f"{_B}.hpc"] + "\nfrom . import eppc_contact\n",
           f"{_B}.eppc": sources[f"{_B}.eppc"] + "\ndef g():\n    from .hpc import HPC\n"}
    assert any(p.startswith("import circle among") and f"{_B}.hpc" in p and f"{_B}.eppc" in p for p in check(bad))


def test_an_unclassified_module_is_reported() -> None:
    bad = {**package_sources(), "impact_gym.newthing": "import math\n"}
    assert check(bad) == ["impact_gym.newthing: not in any layer of tests/layering.py LAYERS (add it to its layer)"]
    # A new module of baselines/ is a controller unless listed: one that imports the harness is reported.
    bad = {**package_sources(), f"{_B}.newharness": "from .episode import run_episode\n"}
    assert check(bad) == [f"{_B}.newharness (controllers) imports {_B}.episode (evaluation): a higher layer"]


def test_controllers_register_by_string_and_import_on_make() -> None:
    """A controller registered by entry point is imported only when it is made (as Gymnasium's env registry)."""
    import subprocess
    import sys

    probe = """
import sys
import gymnasium as gym
import impact_gym
from impact_gym.baselines import controllers as reg
reg.register("test-passive-3mm2", "impact_gym.baselines.passive:Passive", area_m2=3e-6)
assert "impact_gym.baselines.passive" not in sys.modules
ctrl = reg.make_controller("test-passive-3mm2", gym.make(impact_gym.ENV_ID))
assert type(ctrl).__name__ == "Passive" and ctrl.area_m2 == 3e-6
try:
    reg.register("eppc", "impact_gym.baselines.hpc:HPC")
except ValueError as exc:
    assert "already registered" in str(exc)
else:
    raise AssertionError("a second registration of a name must fail")
from impact_gym.baselines.evaluate import evaluate
from impact_gym.baselines.suites import paper_suite
evaluate(["eppc", "passive"], paper_suite()[:1], progress=False, keep_traces=False)
leaked = sorted(m for m in sys.modules if m.startswith("impact_gym.agents"))
assert not leaked, f"the harness imported the agents: {leaked}"
print("ok")
"""
    res = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=600)
    assert res.returncode == 0 and res.stdout.strip() == "ok", res.stderr
