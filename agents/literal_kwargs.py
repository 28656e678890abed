"""Hyperparameter expressions read as data: the ``policy_kwargs`` and ``normalize`` strings of rl-zoo3 YAML.

rl-zoo3 writes ``policy_kwargs: "dict(net_arch=[64, 64], activation_fn=nn.ReLU)"`` and runs ``eval`` on it;
a YAML file is data, so here the string is parsed (``ast``) and only a literal grammar is accepted: numbers,
strings, ``True``/``False``/``None``, lists, tuples, ``{...}`` dicts with string keys, ``dict(key=value, ...)``
and a whitelist of class names (``CLASSES``: torch activation functions and optimisers, SB3 feature
extractors), written ``nn.ReLU``, ``th.nn.ReLU``, ``torch.nn.ReLU`` or by name (``"ReLU"``) in a YAML-native
mapping. Anything else (a call, an attribute, a subscript, a comprehension, a lambda) is refused with one line
naming the field and the offending piece; nothing of the string is ever executed.

``check_zoo_section`` vets a whole section for rl-zoo3 itself (``impact-gym tune`` hands the file to it, and it
``eval``s those strings and imports the wrapper, callback and policy classes it names).
"""

from __future__ import annotations

import ast
from typing import Any

#: The class names a hyperparameter may use: name -> (module, attribute), imported only when used.
CLASSES: dict[str, tuple[str, str]] = {
    **{name: ("torch.nn", name) for name in ("ReLU", "Tanh", "ELU", "LeakyReLU", "GELU", "SiLU", "SELU", "Mish",
                                             "Sigmoid", "Softplus", "Identity")},
    **{name: ("torch.optim", name) for name in ("Adam", "AdamW", "SGD", "RMSprop")},
    **{name: ("stable_baselines3.common.torch_layers", name) for name in ("FlattenExtractor", "NatureCNN",
                                                                          "CombinedExtractor")},
}
#: Module prefixes a class name may be written with (``nn.ReLU``, ``th.optim.Adam``).
_PREFIXES = ("", "nn.", "th.nn.", "torch.nn.", "optim.", "th.optim.", "torch.optim.")


class LiteralError(ValueError):
    """A hyperparameter expression outside the literal grammar (one line, names the field)."""


def resolve_class(name: str, field: str) -> type:
    """The whitelisted class ``name`` (``ReLU``, ``nn.ReLU``, ``torch.nn.modules.activation.ReLU``...)."""
    import importlib

    short = name.rsplit(".", 1)[-1]
    if short not in CLASSES:
        raise LiteralError(f"{field}: class {name!r} is not allowed; accepted: {sorted(CLASSES)}")
    module, attr = CLASSES[short]
    cls = getattr(importlib.import_module(module), attr)
    # A full path (as SB3 writes it) must be the class's own module path, not a look-alike.
    if "." in name and name not in {p + short for p in _PREFIXES} and name != f"{cls.__module__}.{short}":
        raise LiteralError(f"{field}: class {name!r} is not allowed; accepted: {sorted(CLASSES)}")
    return cls


def _value(node: ast.AST, field: str) -> Any:
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float, str, bool, type(None))):
        return node.value
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        inner = _value(node.operand, field)
        if isinstance(inner, (int, float)) and not isinstance(inner, bool):
            return -inner if isinstance(node.op, ast.USub) else inner
    if isinstance(node, (ast.List, ast.Tuple)):
        items = [_value(e, field) for e in node.elts]
        return items if isinstance(node, ast.List) else tuple(items)
    if isinstance(node, ast.Dict):
        out = {}
        for k, v in zip(node.keys, node.values, strict=True):
            key = _value(k, field) if k is not None else None
            if not isinstance(key, str):
                raise LiteralError(f"{field}: dict keys must be strings, got {ast.unparse(k) if k else '**'}")
            out[key] = _value(v, field)
        return out
    if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict"
            and not node.args and all(kw.arg is not None for kw in node.keywords)):
        return {kw.arg: _value(kw.value, field) for kw in node.keywords}
    if isinstance(node, (ast.Name, ast.Attribute)):
        dotted = _dotted(node)
        if dotted is not None and dotted.rsplit(".", 1)[-1] in CLASSES:
            return resolve_class(dotted, field)
    raise LiteralError(f"{field}: {ast.unparse(node)[:80]!r} is not a literal (accepted: numbers, strings, "
                       f"True/False/None, lists, dicts, dict(...), and the classes {sorted(CLASSES)})")


def _dotted(node: ast.AST) -> str | None:
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        base = _dotted(node.value)
        return None if base is None else f"{base}.{node.attr}"
    return None


def _classes_by_name(value: Any, field: str) -> Any:
    """In a YAML-native mapping, a string under a ``*_class``/``*_fn`` key names a whitelisted class."""
    if isinstance(value, dict):
        return {k: (resolve_class(v, f"{field}.{k}") if isinstance(v, str) and str(k).endswith(("_class", "_fn"))
                    else _classes_by_name(v, f"{field}.{k}")) for k, v in value.items()}
    if isinstance(value, list):
        return [_classes_by_name(v, field) for v in value]
    return value


def parse_kwargs(spec: Any, field: str) -> dict[str, Any]:
    """A keyword-argument dict from a YAML value: ``None`` -> ``{}``, a mapping (class names resolved), or a
    Python-literal string (module docstring). Raises ``LiteralError`` naming ``field`` otherwise."""
    if spec is None:
        return {}
    if isinstance(spec, dict):
        return _classes_by_name(spec, field)
    if not isinstance(spec, str):
        raise LiteralError(f"{field}: expected a mapping or a dict(...) string, got {type(spec).__name__}")
    try:
        tree = ast.parse(spec.strip(), mode="eval")
    except SyntaxError as exc:
        raise LiteralError(f"{field}: not a Python literal ({exc.msg}): {spec[:80]!r}") from None
    value = _value(tree.body, field)
    if not isinstance(value, dict):
        raise LiteralError(f"{field}: expected a dict, got {type(value).__name__}")
    return value


#: Keys rl-zoo3 runs ``eval`` on when they are strings.
ZOO_EVALUATED = ("normalize", "policy_kwargs", "replay_buffer_kwargs", "monitor_kwargs")
#: Keys rl-zoo3 imports class paths from (``policy`` when dotted), and the packages those may come from.
ZOO_IMPORTED = ("env_wrapper", "vec_env_wrapper", "callback", "policy")
TRUSTED_PACKAGES = ("impact_gym.", "stable_baselines3.", "sb3_contrib.", "rl_zoo3.", "gymnasium.wrappers.")


def _class_paths(value: Any) -> list[str]:
    """The class paths of an rl-zoo3 wrapper/callback entry: a path, a ``{path: kwargs}`` dict, or a list."""
    if value is None:
        return []
    if isinstance(value, str):
        return [value]
    if isinstance(value, dict):
        return [str(k) for k in value]
    if isinstance(value, list):
        return [p for v in value for p in _class_paths(v)]
    return [repr(value)]


def check_zoo_section(hp: dict[str, Any], where: str) -> None:
    """An rl-zoo3 section that rl-zoo3 itself may read without running code from it: its ``eval``-ed strings are
    literals (``parse_kwargs``; ``replay_buffer_class`` refused), and the classes it imports come from installed
    packages of the project's stack (``TRUSTED_PACKAGES``). ``LiteralError`` naming the field otherwise."""
    for key in ZOO_EVALUATED:
        if isinstance(hp.get(key), str):
            parse_kwargs(hp[key], f"{where}: {key}")
    if isinstance(hp.get("replay_buffer_class"), str):
        raise LiteralError(f"{where}: replay_buffer_class {hp['replay_buffer_class']!r}: rl-zoo3 would evaluate it; "
                           "not accepted")
    for key in ZOO_IMPORTED:
        paths = _class_paths(hp.get(key))
        if key == "policy":
            paths = [p for p in paths if "." in p]
        for path in paths:
            if not path.startswith(TRUSTED_PACKAGES):
                raise LiteralError(f"{where}: {key} {path!r}: rl-zoo3 would import it; accepted are classes of "
                                   f"{[p.rstrip('.') for p in TRUSTED_PACKAGES]}")
