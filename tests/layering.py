"""The project's layer rule, checked on the source: every import (lazy ones inside functions too) points down.

physics < scenario and reward < envs < controllers < evaluation < agents < CLI (``impact_gym.fileio``, the atomic
file writes, and ``impact_gym.coerce``, settings as dataclass or dict, sit below them all). A module may import
modules of its own layer or of lower ones; the imports between modules (any layer) must have no circle. String
entry points (``register(name, entry_point="m:f")``, as Gymnasium registers envs) are not imports: that is how
the harness reaches the agents' loader.

``LAYERS`` names the modules whose layer is not their package's (``DEFAULT_LAYER``: baselines/ modules are
controllers, agents/ modules agents); a harness or CLI module must be listed, and so must every module of
``impact_gym`` itself outside ``physics`` (``check`` reports an unclassified one).
"""

from __future__ import annotations

import ast
from collections.abc import Iterable, Mapping
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
#: Source folder of each installed package (pyproject.toml: package-dir).
PACKAGE_DIRS: dict[str, str] = {"impact_gym": "impact_gym", "impact_gym.baselines": "baselines",
                                "impact_gym.agents": "agents"}

_G, _B, _A = "impact_gym", "impact_gym.baselines", "impact_gym.agents"
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("files", (f"{_G}.fileio", f"{_G}.coerce", f"{_G}.jit_cache")),
    ("physics", (f"{_G}.physics", f"{_G}.physics.params", f"{_G}.physics.gas", f"{_G}.physics.flow",
                 f"{_G}.physics.forces", f"{_G}.physics.substeps", f"{_G}.physics.guard", f"{_G}.physics.kernel")),
    ("scenario and reward", (f"{_G}.scenario", f"{_G}.envelope", f"{_G}.reward", f"{_G}.observation",
                             f"{_G}.action")),
    ("envs", (_G, f"{_G}.config", f"{_G}.realism", f"{_G}.realism_fields", f"{_G}.realism_batch", f"{_G}.sensors",
              f"{_G}.valve", f"{_G}.guard_errors", f"{_G}.absorber_batch", f"{_G}.env_facts", f"{_G}.env",
              f"{_G}.vector_env", f"{_G}.rendering")),
    ("controllers", (_B, f"{_B}.base", f"{_B}.eppc", f"{_B}.contact_fit", f"{_B}.eppc_contact", f"{_B}.hpc",
                     f"{_B}.passive", f"{_B}.oracle", f"{_B}.oracle_realism", f"{_B}.controllers")),
    ("evaluation", (f"{_B}.suites", f"{_B}.episode", f"{_B}.oracle_reference", f"{_B}.journal", f"{_B}.runfiles",
                    f"{_B}.summaries", f"{_B}.evaluate", f"{_B}.plots", f"{_B}.passive_tuning", f"{_B}.tracks",
                    f"{_B}.episode_tasks", f"{_B}.parallel", f"{_B}.seed_stats", f"{_B}.benchmark",
                    f"{_B}.track_reference", f"{_B}.output_paths", f"{_B}.run_lock")),
    ("agents", (_A, f"{_A}.algos", f"{_A}.actions", f"{_A}.features", f"{_A}.policy", f"{_A}.vec_adapter",
                f"{_A}.callbacks", f"{_A}.checkpoints", f"{_A}.zoo_config", f"{_A}.training_env", f"{_A}.train",
                f"{_A}.learning_curve", f"{_A}.loader", f"{_A}.literal_kwargs", f"{_A}.normalization",
                f"{_A}.realism_mix", f"{_A}.replay_buffer", f"{_A}.sb3_zip", f"{_A}.trust", f"{_A}.warm_start")),
    ("CLI", (f"{_B}.cli", f"{_B}.__main__", f"{_B}.benchmark_cli", f"{_A}.cli", f"{_A}.__main__")),
)
LAYER_OF: dict[str, int] = {m: i for i, (_, mods) in enumerate(LAYERS) for m in mods}
_NAMES = [name for name, _ in LAYERS]
#: Modules not listed take the layer of their package: a new module of baselines/ is a controller (a harness
#: module must be listed under "evaluation"), of agents/ an agent; impact_gym's own must be listed.
DEFAULT_LAYER: tuple[tuple[str, int], ...] = ((f"{_G}.physics.", _NAMES.index("physics")),
                                              (f"{_B}.", _NAMES.index("controllers")),
                                              (f"{_A}.", _NAMES.index("agents")))


def layer_of(module: str, explicit: Mapping[str, int] = LAYER_OF) -> int | None:
    if module in explicit:
        return explicit[module]
    return next((layer for prefix, layer in DEFAULT_LAYER if module.startswith(prefix)), None)


def package_sources(repo: Path = REPO) -> dict[str, str]:
    """``{module name: source}`` of every module of the installed packages."""
    out: dict[str, str] = {}
    for pkg, folder in PACKAGE_DIRS.items():
        for path in sorted((repo / folder).rglob("*.py")):
            parts = list(path.relative_to(repo / folder).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join([pkg, *parts])] = path.read_text()
    return out


def imports_of(module: str, source: str, known: Iterable[str], is_package: bool = False) -> set[str]:
    """The modules of ``known`` that ``module`` imports anywhere in ``source`` (inside functions too)."""
    known = set(known)
    here = module if is_package else module.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here.split(".")[: len(here.split(".")) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            names = [f"{target}.{a.name}" if f"{target}.{a.name}" in known else target for a in node.names]
        else:
            continue
        for name in names:
            # ``import impact_gym.baselines.eppc`` runs the packages on the way too; the edge that matters is the
            # deepest known module.
            while name and name not in known:
                name = name.rpartition(".")[0]
            if name and name != module:
                out.add(name)
    return out


def import_graph(sources: Mapping[str, str]) -> dict[str, set[str]]:
    packages = {m for m in sources if any(o.startswith(m + ".") for o in sources)}
    return {m: imports_of(m, src, sources, is_package=m in packages) for m, src in sources.items()}


def _cycles(graph: Mapping[str, set[str]]) -> list[list[str]]:
    """One circle through each strongly connected component with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    comps: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                comps.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return comps


def check(sources: Mapping[str, str], explicit: Mapping[str, int] = LAYER_OF) -> list[str]:
    """Every violation of the rule, one line each (empty: the sources keep it)."""
    layers = {m: layer_of(m, explicit) for m in sources}
    problems = [f"{m}: not in any layer of tests/layering.py LAYERS (add it to its layer)"
                for m in sorted(sources) if layers[m] is None]
    graph = import_graph(sources)
    for m in sorted(graph):
        for dep in sorted(graph[m]):
            lm, ld = layers.get(m), layers.get(dep)
            if lm is not None and ld is not None and ld > lm:
                problems.append(f"{m} ({_NAMES[lm]}) imports {dep} ({_NAMES[ld]}): a higher layer")
    for comp in _cycles(graph):
        problems.append(f"import circle among {', '.join(comp)}")
    return problems
