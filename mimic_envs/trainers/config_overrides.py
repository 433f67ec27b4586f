"""Trainer configs from the outside: ``--set`` overrides checked against a config dataclass
(:func:`apply_overrides`) and ``--config`` files (:func:`read_config_file`)."""

from __future__ import annotations

import dataclasses
import json
import math
import tomllib
import types
import typing
from pathlib import Path
from typing import Any

__all__ = [
    "NON_NEGATIVE_KEYS",
    "POSITIVE_KEYS",
    "UNIT_INTERVAL_KEYS",
    "apply_overrides",
    "check_finite",
    "read_config_file",
]


POSITIVE_KEYS = frozenset({
    "total_steps", "num_envs", "num_steps", "minibatch_size", "update_epochs", "rollout_steps",
    "bc_epochs", "dataset_size", "num_workers", "num_threads", "torch_threads", "hidden_sizes",
    "learning_rate", "desired_kl", "max_grad_norm", "target_kl", "init_std", "obs_clip",
    "time_budget_s",
})  # fmt: skip
"""Config keys whose values (each entry, for a tuple) must be > 0 when set."""
NON_NEGATIVE_KEYS = frozenset({"checkpoint_every", "ent_coef", "vf_coef", "beta_decay_iterations"})
"""Config keys whose values must be >= 0 when set."""
UNIT_INTERVAL_KEYS = frozenset({"gamma", "gae_lambda"})
"""Config keys whose values must lie in [0, 1] (discount, GAE lambda)."""


def apply_overrides(cfg: Any, overrides: dict[str, Any], where: str = "config") -> Any:
    """Return a copy of dataclass ``cfg`` with ``overrides`` (nested dicts allowed) applied.

    Each value is checked against its field's type (an int where a float is expected is
    converted; a list where a tuple is expected too), and the sizes, step sizes and budgets
    of :data:`POSITIVE_KEYS` / :data:`NON_NEGATIVE_KEYS` against their sign (and every number
    against NaN and infinity), so that a bad
    ``--set`` is one line before anything is written. A config class may name its retired
    keys in a ``renamed_keys`` class attribute (old -> new); such a key is refused with the
    new name, never mapped silently.

    Raises:
        ValueError: an override names a field that does not exist (the message lists them, or
            names the key that replaced a retired one), or has the wrong type or sign.
    """
    names = {f.name: f for f in dataclasses.fields(cfg)}
    hints = typing.get_type_hints(type(cfg))
    renamed = getattr(type(cfg), "renamed_keys", {})
    changes: dict[str, Any] = {}
    for key, value in overrides.items():
        if key not in names and key in renamed:
            raise ValueError(f"{where} key {key!r} was renamed: use {renamed[key]}")
        if key not in names:
            raise ValueError(_unknown_key(key, names, where))
        current = getattr(cfg, key)
        if dataclasses.is_dataclass(current) and isinstance(value, dict):
            changes[key] = apply_overrides(current, value, where=f"{where}.{key}")
            continue
        checked = _checked_value(value, hints.get(key, Any))
        if checked is _WRONG:
            raise ValueError(
                f"{where} key {key} must be {_type_name(hints.get(key, Any))}, got {value!r}"
            )
        _check_sign(key, checked, where)
        changes[key] = checked
    return dataclasses.replace(cfg, **changes)


def _unknown_key(key: str, names: typing.Iterable[str], where: str) -> str:
    """The error line of an unknown override key: the valid keys, and the close ones."""
    from mimic_envs.envs.config import close_matches, did_you_mean

    hint = did_you_mean(close_matches(key, names))
    return f"unknown {where} key {key!r}; valid keys: {', '.join(sorted(names))}" + (
        f"; {hint}" if hint else ""
    )


_WRONG = object()
""":func:`_checked_value`'s answer for a value of the wrong type."""


def _checked_value(value: Any, hint: Any) -> Any:
    """``value`` as the type ``hint`` says (int -> float, list -> tuple), or :data:`_WRONG`."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if hint is Any or hint is object:
        return value
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        for arg in (a for a in args if a is not type(None)):
            checked = _checked_value(value, arg)
            if checked is not _WRONG:
                return checked
        return _WRONG
    if hint is bool:
        return value if isinstance(value, bool) else _WRONG
    if hint is int:
        return value if isinstance(value, int) and not isinstance(value, bool) else _WRONG
    if hint is float:
        ok = isinstance(value, int | float) and not isinstance(value, bool)
        return float(value) if ok else _WRONG
    if hint is str:
        return value if isinstance(value, str) else _WRONG
    if origin is tuple:
        if not isinstance(value, list | tuple):
            return _WRONG
        item = args[0] if args else Any
        items = [_checked_value(v, item) for v in value]
        return _WRONG if any(v is _WRONG for v in items) else tuple(items)
    if origin is dict or hint is dict:
        return value if isinstance(value, dict) else _WRONG
    return value  # a type this check does not know: the trainer's own checks decide


def _type_name(hint: Any) -> str:
    """How an error message names the type ``hint``."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_type_name(a) for a in args)
    if origin is tuple:
        return f"a list of {_type_name(args[0]) if args else 'values'}"
    if origin is dict or hint is dict:
        return "a JSON object"
    names = {bool: "true or false", int: "an integer", float: "a number", str: "a string",
             type(None): "null"}  # fmt: skip
    return names.get(hint, getattr(hint, "__name__", str(hint)))


def check_finite(cfg: Any, where: str = "config") -> None:
    """Refuse NaN or infinity in any float field of dataclass ``cfg`` (or float of a tuple
    field); the config classes call it when they are built.

    Raises:
        ValueError: one line naming the key.
    """
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        if any(not math.isfinite(v) for v in _numbers(value)):
            raise ValueError(f"{where} key {f.name} must be a finite number, got {value!r}")


def _numbers(value: Any) -> list[int | float]:
    """The numbers of a config value: itself, or the items of a tuple."""
    values = value if isinstance(value, tuple) else (value,)
    return [v for v in values if isinstance(v, int | float) and not isinstance(v, bool)]


def _check_sign(key: str, value: Any, where: str) -> None:
    """Refuse NaN and infinity, a size, step size or budget of :data:`POSITIVE_KEYS` that is
    not > 0 (and one of :data:`NON_NEGATIVE_KEYS` below 0)."""
    numbers = _numbers(value)
    if any(not math.isfinite(v) for v in numbers):
        raise ValueError(f"{where} key {key} must be a finite number, got {value!r}")
    if key in POSITIVE_KEYS and any(v <= 0 for v in numbers):
        raise ValueError(f"{where} key {key} must be > 0, got {value!r}")
    if key in NON_NEGATIVE_KEYS and any(v < 0 for v in numbers):
        raise ValueError(f"{where} key {key} must be >= 0, got {value!r}")
    if key in UNIT_INTERVAL_KEYS and any(not 0 <= v <= 1 for v in numbers):
        raise ValueError(f"{where} key {key} must be in [0, 1], got {value!r}")


def read_config_file(path: str | Path) -> dict[str, Any]:
    """Read trainer overrides from a ``.json`` or ``.toml`` file.

    Raises:
        FileNotFoundError: no such file.
        ValueError: another extension, a file that does not parse (the message names the
            file and where it fails), or JSON that is not an object.
    """
    path = Path(path).expanduser()
    if not path.is_file():
        raise FileNotFoundError(f"config file not found: {path}")
    if path.suffix not in (".toml", ".json"):
        raise ValueError(f"config file {path} must end in .json or .toml")
    try:
        text = path.read_text(encoding="utf-8")
        data = tomllib.loads(text) if path.suffix == ".toml" else json.loads(text)
    except UnicodeDecodeError:
        raise ValueError(f"config file {path} is not UTF-8 text") from None
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
        kind = "TOML" if path.suffix == ".toml" else "JSON"
        raise ValueError(f"config file {path} is not valid {kind}: {exc}") from None
    if not isinstance(data, dict):
        raise ValueError(
            f"config file {path} must hold a JSON object of config keys, got {type(data).__name__}"
        )
    return data
