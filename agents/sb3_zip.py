"""An SB3 model zip loaded as data: no pickled entry of it runs.

An SB3 ``model.zip`` holds ``data`` (JSON of the algorithm's attributes; those JSON cannot hold, such as the
spaces, the policy class and the schedules, are cloudpickled into ``":serialized:"`` entries, which SB3's
``load`` unpickles) and the network tensors (``*.pth``, which SB3 >= 2.4 and torch 2.13 read with
``torch.load(weights_only=True)``: tensors and plain containers only; ``check_tensors`` reads each so
first, whatever SB3 version is installed). ``data_only_objects`` gives SB3 a
replacement (``custom_objects``) for *every* serialized entry, so ``json_to_data`` never reaches cloudpickle:

- ``observation_space``, ``action_space``: rebuilt from the readable fields SB3 writes beside the pickle
  (``dtype``, ``_shape``, ``low``, ``high`` as numpy prints them); ``Box`` spaces only; bounds exactly as printed
  (numpy prints 8 decimals: exact for the bounds of this project, -1, 1, +-inf);
- ``policy_class``: the algorithm's own policy whose module and class attributes the readable fields name;
- ``policy_kwargs``: its readable items, classes (activation, optimiser) through the whitelist of
  ``impact_gym.agents.literal_kwargs``;
- schedules (``learning_rate``, ``lr_schedule``, ``clip_range``, ``clip_range_vf``), buffers, action noise,
  ``train_freq``, ``target_entropy``, the last observations: constants or SB3's defaults. A model so loaded
  predicts exactly as the original (same tensors, same spaces); training it further takes its schedules from
  the hyperparameter file (``impact_gym.agents.train`` passes them as ``overrides``).

An entry none of these covers is refused (``UntrustedFileError``, naming it); ``trust_model=True`` loads the
file with SB3's own unpickling instead, with a warning (``impact_gym.agents.trust``).
"""

from __future__ import annotations

import json
import re
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from .literal_kwargs import LiteralError, resolve_class
from .trust import TRUST_HINT, UntrustedFileError, warn_trusted

MAX_DATA_BYTES = 64 * 2**20  # the JSON part of a model; ours are ~20 kB
_BOX_TYPES = ("<class 'gymnasium.spaces.box.Box'>", "<class 'gym.spaces.box.Box'>")
_DTYPES = ("float16", "float32", "float64", "int8", "int16", "int32", "int64", "uint8", "uint16", "uint32")
_CONSTANT = re.compile(r"ConstantSchedule\(val=([-+0-9.eE]+|inf)\)$")
#: Entries that only training uses: SB3 rebuilds them (``None``) or they start empty.
_TRAINING_STATE = {"_last_obs": None, "_last_episode_starts": None, "_last_original_obs": None,
                   "ep_info_buffer": None, "ep_success_buffer": None, "rollout_buffer_class": None,
                   "replay_buffer_class": None, "rollout_buffer_kwargs": {}, "replay_buffer_kwargs": {},
                   "action_noise": None, "clip_range_vf": None}


def read_data(path: Path) -> dict[str, Any]:
    """The ``data`` JSON of an SB3 zip (no unpickling)."""
    try:
        with zipfile.ZipFile(path) as zf:
            info = zf.getinfo("data")
            if info.file_size > MAX_DATA_BYTES:
                raise ValueError(f"{path}: its data entry is {info.file_size} bytes (at most {MAX_DATA_BYTES})")
            data = json.loads(zf.read(info))
    except (zipfile.BadZipFile, KeyError, OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path} is not a loadable SB3 model ({type(exc).__name__}: {exc})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path} is not a loadable SB3 model (its data is not a JSON object)")
    return data


def _array(text: Any, shape: tuple[int, ...], dtype: str, where: str) -> np.ndarray:
    if not isinstance(text, str) or "..." in text:
        raise UntrustedFileError(f"{where}: bounds not readable as data ({str(text)[:40]!r}); {TRUST_HINT}")
    try:
        values = [float(tok) for tok in text.replace("[", " ").replace("]", " ").split()]
    except ValueError:
        raise UntrustedFileError(f"{where}: bounds not readable as data ({text[:40]!r}); {TRUST_HINT}") from None
    if len(values) != int(np.prod(shape)):
        raise UntrustedFileError(f"{where}: {len(values)} bounds for shape {shape}; {TRUST_HINT}")
    return np.array(values, dtype=np.float64).astype(dtype).reshape(shape)


def _box(entry: dict[str, Any], where: str):
    from gymnasium.spaces import Box

    if entry.get(":type:") not in _BOX_TYPES:
        raise UntrustedFileError(f"{where}: a space of type {entry.get(':type:')} is only loadable by unpickling; "
                                 f"{TRUST_HINT}")
    dtype, shape = entry.get("dtype"), entry.get("_shape")
    if dtype not in _DTYPES or not isinstance(shape, list) or not all(isinstance(s, int) and s > 0 for s in shape):
        raise UntrustedFileError(f"{where}: dtype {dtype!r} / shape {shape!r} not readable; {TRUST_HINT}")
    shape_t = tuple(shape)
    low, high = (_array(entry.get(k), shape_t, dtype, f"{where}.{k}") for k in ("low", "high"))
    return Box(low=low, high=high, shape=shape_t, dtype=dtype)


def _policy_class(entry: dict[str, Any], algo_cls: Any, where: str) -> type:
    """The algorithm's policy class that the readable fields (module, attribute names) describe."""
    fields = {k for k in entry if not k.startswith(":")}
    classes = list(dict.fromkeys(algo_cls.policy_aliases.values()))
    same_module = [c for c in classes if c.__module__ == entry.get("__module__")]
    exact = [c for c in same_module if set(vars(c)) == fields]
    if exact:
        return exact[0]
    default = algo_cls.policy_aliases.get("MlpPolicy")
    if default in same_module:
        return default
    # Not an error of trust yet: the next algorithm may own it (AgentController tries them in turn).
    raise ValueError(f"{where}: policy class of module {entry.get('__module__')!r} is not one of "
                     f"{algo_cls.__name__}'s policies (a custom policy loads only by unpickling: {TRUST_HINT})")


def _policy_kwargs(entry: dict[str, Any], where: str) -> dict[str, Any]:
    out = {}
    for key, value in entry.items():
        if key.startswith(":"):
            continue
        match = re.fullmatch(r"<class '([\w.]+)'>", value) if isinstance(value, str) else None
        try:
            out[key] = resolve_class(match.group(1), f"{where}.{key}") if match else value
        except LiteralError as exc:
            raise UntrustedFileError(f"{exc}; {TRUST_HINT}") from None
        if isinstance(value, str) and not match and value.startswith("<"):
            raise UntrustedFileError(f"{where}.{key}: {value[:60]!r} is only loadable by unpickling; {TRUST_HINT}")
    return out


def _constant(entry: dict[str, Any], default: float) -> float:
    match = _CONSTANT.match(str(entry.get("value_schedule", "")))
    return float(match.group(1)) if match else default


def data_only_objects(path: Path, algo_cls: Any, overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """SB3 ``custom_objects`` replacing every serialized entry of ``path``'s data (module docstring)."""
    from stable_baselines3.common.type_aliases import TrainFreq, TrainFrequencyUnit
    from stable_baselines3.common.utils import FloatSchedule

    data = read_data(path)
    overrides = dict(overrides or {})
    # "env" in the data would be made with gym.make (an id can name a module to import): never taken from a file.
    objects: dict[str, Any] = {"env": None}
    for key in ("observation_space", "action_space"):
        entry = data.get(key)
        if not isinstance(entry, dict):
            raise ValueError(f"{path} is not a loadable SB3 model (no {key} in its data)")
        objects[key] = _box(entry, f"{path}: {key}")
    lr_entry = data.get("lr_schedule") if isinstance(data.get("lr_schedule"), dict) else {}
    learning_rate = _constant(lr_entry, 0.0)
    for key, entry in data.items():
        if key in objects or not (isinstance(entry, dict) and ":serialized:" in entry):
            continue
        where = f"{path}: {key}"
        if key == "policy_class":
            objects[key] = _policy_class(entry, algo_cls, where)
        elif key == "policy_kwargs":
            objects[key] = _policy_kwargs(entry, where)
        elif key == "learning_rate":
            objects[key] = learning_rate
        elif key == "lr_schedule":
            objects[key] = FloatSchedule(learning_rate)
        elif key == "clip_range":
            objects[key] = _constant(entry, 0.2)
        elif key == "train_freq":
            objects[key] = TrainFreq(1, TrainFrequencyUnit.STEP)
        elif key == "target_entropy":
            objects[key] = float(-np.prod(objects["action_space"].shape))
        elif key in _TRAINING_STATE:
            objects[key] = _TRAINING_STATE[key]
        elif key not in overrides:
            raise UntrustedFileError(f"{where}: a {entry.get(':type:', 'pickled')} entry is only loadable by "
                                     f"unpickling it; {TRUST_HINT}")
    objects.update(overrides)
    return objects


def check_tensors(path: Path) -> None:
    """Every ``*.pth`` of the zip readable by ``torch.load(weights_only=True)`` (tensors and plain containers),
    whatever the installed SB3 passes to ``torch.load`` itself."""
    import io

    import torch

    with zipfile.ZipFile(path) as zf:
        for name in (n for n in zf.namelist() if n.endswith(".pth")):
            try:
                torch.load(io.BytesIO(zf.read(name)), map_location="cpu", weights_only=True)
            except Exception as exc:  # noqa: BLE001 - torch raises UnpicklingError, RuntimeError, EOFError...
                first = (str(exc).strip().splitlines() or [""])[0]
                raise UntrustedFileError(f"{path}: {name} is not a tensor file ({type(exc).__name__}: {first}); "
                                         f"{TRUST_HINT}") from None


def load_model(algo_cls: Any, path: str | Path, trust_model: bool = False, overrides: dict[str, Any] | None = None,
               **kwargs: Any) -> Any:
    """``algo_cls.load(path, **kwargs)`` with no pickled entry run (or SB3's own load, with trust)."""
    path = Path(path)
    if trust_model:
        warn_trusted(path, "the model")
        return algo_cls.load(str(path), custom_objects=overrides, **kwargs)
    objects = data_only_objects(path, algo_cls, overrides)
    check_tensors(path)
    return algo_cls.load(str(path), custom_objects=objects, **kwargs)
