"""The one way to change a (nested) config dataclass by field name, used by the CLI's ``--env`` /
``--ppo`` options, recipes and the Python API's keyword options (``myodex.make_env(task, effort_scale=0)``).

Fields of nested dataclasses take a dotted key (``reward.effort_scale``, ``physics.arm_dynamics``)
or, where the name is unambiguous, the bare field name (``effort_scale``). All changes are applied
together, so validation sees the final combination of values.
"""

from __future__ import annotations

import dataclasses
import typing
from typing import Any, Mapping, Sequence

T = typing.TypeVar("T")


def override(config: T, changes: Mapping[str, Any]) -> T:
    """``config`` with ``changes`` (key -> value) applied; string values are parsed by field type."""
    paths = field_paths(config)
    by_name: dict[str, list[tuple[str, ...]]] = {}
    for path in paths:
        by_name.setdefault(path[-1], []).append(path)
    resolved: dict[tuple[str, ...], Any] = {}
    for key, value in changes.items():
        key = key.strip().replace("-", "_")
        matches = [tuple(key.split("."))] if "." in key else by_name.get(key, [])
        path = matches[0] if len(matches) == 1 else None
        if path not in paths:
            raise ValueError(
                f"unknown option {key!r} for {type(config).__name__}; valid: "
                f"{sorted('.'.join(p) for p in paths)} (nested fields also by their bare name where unambiguous)")
        resolved[path] = _parse(paths[path], value.strip(), key) if isinstance(value, str) else _coerce(paths[path], value)
    return _replace_paths(config, resolved)


def apply_overrides(config: T, assignments: Sequence[str]) -> T:
    """``["learning_rate=3e-4", "policy_layers=512,256"]`` applied to ``config`` (see ``override``)."""
    changes: dict[str, str] = {}
    for assignment in assignments:
        key, sep, text = assignment.partition("=")
        if not sep:
            raise ValueError(f"bad override {assignment!r} for {type(config).__name__}: expected KEY=VALUE")
        changes[key] = text
    return override(config, changes)


def field_paths(config: Any, prefix: tuple[str, ...] = ()) -> dict[tuple[str, ...], Any]:
    """Every leaf field of a (nested) dataclass instance, as a path -> type hint."""
    hints = typing.get_type_hints(type(config))
    out: dict[tuple[str, ...], Any] = {}
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if dataclasses.is_dataclass(value):
            out.update(field_paths(value, prefix + (f.name,)))
        else:
            out[prefix + (f.name,)] = hints[f.name]
    return out


def _replace_paths(config: Any, changes: dict[tuple[str, ...], Any]) -> Any:
    direct = {path[0]: value for path, value in changes.items() if len(path) == 1}
    for name in {path[0] for path in changes if len(path) > 1}:
        inner = {path[1:]: value for path, value in changes.items() if len(path) > 1 and path[0] == name}
        direct[name] = _replace_paths(getattr(config, name), inner)
    return dataclasses.replace(config, **direct)


def _coerce(hint: Any, value: Any) -> Any:
    """Python values as given, except sequences for tuple fields (JSON and callers give lists)."""
    return tuple(value) if typing.get_origin(hint) is tuple and value is not None else value


def _parse(hint: Any, text: str, key: str) -> Any:
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin is tuple:
        return tuple(_parse(args[0], part.strip(), key) for part in text.split(",") if part.strip())
    if type(None) in args:  # Optional[X]
        return None if text.lower() in ("none", "null", "") else _parse(next(a for a in args if a is not type(None)), text, key)
    if hint is bool:
        if text.lower() not in ("true", "false", "1", "0", "yes", "no"):
            raise ValueError(f"{key} expects true/false, got {text!r}")
        return text.lower() in ("true", "1", "yes")
    if hint in (int, float):
        try:
            return hint(text)
        except ValueError:
            raise ValueError(f"{key} expects {hint.__name__}, got {text!r}") from None
    return text


def from_fields(cls: type[T], values: Mapping[str, Any]) -> T:
    """``cls(**values)`` from stored (JSON) values: lists become tuples where the field is a tuple,
    and an unknown key is an error naming it."""
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = set(values) - known
    if unknown:
        raise ValueError(f"unknown {cls.__name__} key(s) {sorted(unknown)}")
    hints = typing.get_type_hints(cls)
    return cls(**{k: _coerce(hints[k], v) for k, v in values.items()})
