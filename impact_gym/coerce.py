"""Settings given as a dataclass or as a dict of its fields: one check of the keys, one message for both.

The env's arguments (``absorber``, ``reward``, ``randomization``, ``realism``) and a scenario accept either form;
an unknown key is a ``ValueError`` naming the setting, the keys and the accepted ones.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import fields
from typing import Any


def check_keys(name: str, given: Iterable[str], accepted: Iterable[str], prefix: str = "") -> None:
    """``ValueError`` ``"{name}: unknown key(s) [...]; accepted keys are {prefix}[...]"`` for keys not accepted."""
    accepted = list(accepted)
    unknown = sorted(set(given) - set(accepted))
    if unknown:
        raise ValueError(f"{name}: unknown key(s) {unknown}; accepted keys are {prefix}{accepted}")


def dataclass_from(cls: type, value: Any, name: str,
                   convert: Callable[[str, Any], Any] | None = None) -> Any:
    """``value`` as a ``cls``: ``None`` gives ``cls()``, an instance itself, a mapping ``cls(**mapping)`` once its
    keys are checked (``convert(key, value)`` applied to each); anything else is a ``ValueError``."""
    if value is None:
        return cls()
    if isinstance(value, cls):
        return value
    if not isinstance(value, Mapping):
        raise ValueError(f"{name} must be a {cls.__name__} or a dict, got {type(value).__name__}")
    check_keys(name, value, [f.name for f in fields(cls)])
    return cls(**{k: convert(k, v) if convert else v for k, v in value.items()})
