"""Typed configs: presets as dataclasses, overridden by a YAML/JSON file, then by flags.

One mechanism for every stage: ``resolve(cls, preset, file, overrides, sets)`` builds the
preset's dataclass, applies the file's keys, then the ``--set key=value`` pairs (dotted keys
reach nested configs: ``world.gripper_force=12``), then the non-``None`` flag overrides, and
validates (each config's ``__post_init__`` raises :class:`ConfigError`). ``to_dict`` gives
the JSON-able form saved beside every artifact.

Errors name the problem in one line: a misspelt key gets the closest known keys ("did you
mean 'world.gripper_force'?"), a YAML or JSON syntax error its line and column.
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import types
import typing
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, TypeVar, cast

from graspsrl.errors import ConfigError

T = TypeVar("T")

PRESETS = ("tiny", "cpu", "paper")


def check_preset(preset: str) -> str:
    if preset not in PRESETS:
        raise ConfigError(f"unknown preset {preset!r}; known: {', '.join(PRESETS)}")
    return preset


def load_file(path: str | Path) -> dict[str, Any]:
    """Read a YAML or JSON mapping; a missing or malformed file is a ConfigError (a syntax
    error names its line and column, 1-based)."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"config file not found: {p}")
    text = p.read_text()
    try:
        if p.suffix.lower() == ".json":
            data = json.loads(text)
        else:
            import yaml

            data = yaml.safe_load(text)
    except Exception as exc:  # noqa: BLE001 - any parse error becomes one line
        raise ConfigError(f"cannot parse config file {p}: {parse_error(exc)}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"config file {p} must hold a mapping, got {type(data).__name__}")
    return data


def parse_error(exc: Exception) -> str:
    """``line L, column C: PROBLEM`` of a YAML or JSON syntax error (1-based, as editors
    count), else the error's first line."""
    line = column = None
    problem = ""
    mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
    if mark is not None:  # yaml.MarkedYAMLError
        line, column = mark.line + 1, mark.column + 1
        problem = str(getattr(exc, "problem", None) or "")
        context = getattr(exc, "context", None)
        if context:
            problem = f"{problem} ({context})" if problem else str(context)
    elif isinstance(exc, json.JSONDecodeError):
        line, column, problem = exc.lineno, exc.colno, exc.msg
    if line is None:
        return (str(exc).splitlines() or [type(exc).__name__])[0]
    return f"line {line}, column {column}: {problem or type(exc).__name__}"


def did_you_mean(key: str, known: Sequence[str]) -> str:
    """`` (did you mean 'x'?)`` for the closest of ``known`` to ``key``, or ``""``."""
    close = difflib.get_close_matches(key, list(known), n=1, cutoff=0.6)
    if not close:
        return ""
    return " (did you mean " + " or ".join(repr(c) for c in close) + "?)"


def parse_sets(items: Sequence[str] | None) -> dict[str, Any]:
    """``["world.gripper_force=12", "episodes=4"]`` -> ``{"world": {"gripper_force": 12},
    "episodes": 4}``: ``--set`` pairs as the nested mapping a config file would hold.

    Values are read as YAML scalars or lists (``12`` an int, ``0.5`` a float, ``true`` a
    bool, ``[1, 2]`` a list, anything else the text itself); a pair without ``=`` or with an
    empty key is a ConfigError.
    """
    import yaml

    out: dict[str, Any] = {}
    for item in items or ():
        key, eq, text = item.partition("=")
        parts = key.strip().split(".")
        if not eq or not all(p.strip() for p in parts):
            raise ConfigError(
                f"--set expects KEY=VALUE (dotted keys: world.gripper_force=12), got {item!r}"
            )
        try:
            value = yaml.safe_load(text) if text.strip() else ""
        except yaml.YAMLError:
            value = text
        node = out
        for i, part in enumerate(parts[:-1]):
            child = node.setdefault(part, {})
            if not isinstance(child, dict):
                raise ConfigError(f"--set {'.'.join(parts[: i + 1])} is both a value and a section")
            node = child
        if isinstance(node.get(parts[-1]), dict):
            raise ConfigError(f"--set {key} is both a value and a section")
        node[parts[-1]] = value
    return out


def take_section(values: Mapping[str, Any], name: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """``(values[name], the rest)``: split the ``world.*`` of ``--set`` pairs off from the
    keys of a config that holds no world (``rl train``'s world is its own)."""
    rest = {k: v for k, v in values.items() if k != name}
    section = values.get(name, {})
    if not isinstance(section, Mapping):
        raise ConfigError(f"--set {name} must be a section ({name}.KEY=VALUE)")
    return dict(section), rest


def _coerce(name: str, tp: Any, value: Any, *, stored: bool = False) -> Any:
    """Coerce a JSON/YAML value to the field's annotated type (nested dataclasses included).

    ``stored``: the value was read back from an artifact (:func:`from_dict`), so a nested config
    with a ``stored_base`` classmethod (a versioned config: the world) fills missing fields
    from the version the stored dict names, not from today's defaults.
    """
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None:
            return None
        return _coerce(name, args[0], value, stored=stored)
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        if not isinstance(value, Mapping):
            raise ConfigError(f"{name} must be a mapping")
        if stored:
            return from_dict(tp, value)
        return replace(tp(), value, prefix=f"{name}.")
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{name} must be a list, got {value!r}")
        targs = typing.get_args(tp)
        inner = targs[0] if targs else Any
        return tuple(_coerce(name, inner, v) for v in value)
    scalar = _SCALARS.get(tp)
    return scalar(name, value) if scalar is not None else value


def _as_bool(name: str, value: Any) -> bool:
    if isinstance(value, bool):
        return value
    raise ConfigError(f"{name} must be true or false, got {value!r}")


def _as_int(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int | float) or int(value) != value:
        raise ConfigError(f"{name} must be an integer, got {value!r}")
    return int(value)


def _as_float(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{name} must be a number, got {value!r}")
    return float(value)


def _as_str(name: str, value: Any) -> str:
    if not isinstance(value, str):
        raise ConfigError(f"{name} must be a string, got {value!r}")
    return value


_SCALARS: dict[Any, Callable[[str, Any], Any]] = {
    bool: _as_bool,
    int: _as_int,
    float: _as_float,
    str: _as_str,
}


def replace(cfg: T, values: Mapping[str, Any], *, prefix: str = "") -> T:
    """Return ``cfg`` with ``values`` applied; unknown keys and bad types are ConfigErrors."""
    assert dataclasses.is_dataclass(cfg)
    rebase = getattr(cfg, "rebase", None)
    if callable(rebase):  # a versioned config: a version key selects that version's settings
        cfg = rebase(dict(values))
    hints = typing.get_type_hints(type(cfg))
    fields = {f.name for f in dataclasses.fields(cast(Any, cfg))}
    changes: dict[str, Any] = {}
    for key, value in values.items():
        if key not in fields:
            name = f"{prefix}{key}"
            hint = did_you_mean(name, [f"{prefix}{f}" for f in sorted(fields)])
            known = "" if hint else f"; known: {', '.join(sorted(fields))}"
            raise ConfigError(f"unknown config key {name!r}{hint}{known}")
        current = getattr(cfg, key)
        if dataclasses.is_dataclass(current) and isinstance(value, Mapping):
            # a section merges into the value it overrides (a preset's world keeps its
            # other fields), as a file's keys merge into the preset
            changes[key] = replace(current, value, prefix=f"{prefix}{key}.")
        else:
            changes[key] = _coerce(f"{prefix}{key}", hints[key], value)
    try:
        return dataclasses.replace(cfg, **changes)  # type: ignore[type-var]
    except (TypeError, ValueError) as exc:
        raise ConfigError(str(exc)) from None


def resolve(
    factory: Callable[[str], T],
    preset: str,
    file: str | Path | None = None,
    overrides: Mapping[str, Any] | None = None,
    sets: Sequence[str] | Mapping[str, Any] | None = None,
) -> T:
    """Preset → file → ``--set`` pairs → flags (``None`` flags are ignored). Validation runs
    at each step. ``sets``: ``KEY=VALUE`` strings (see :func:`parse_sets`) or their mapping."""
    cfg = factory(check_preset(preset))
    if file is not None:
        cfg = replace(cfg, load_file(file))
    values = sets if isinstance(sets, Mapping) else parse_sets(sets)
    if values:
        cfg = replace(cfg, values)
    if overrides:
        cfg = replace(cfg, {k: v for k, v in overrides.items() if v is not None})
    return cfg


def to_dict(cfg: Any) -> dict[str, Any]:
    """JSON-able dict of a (nested) dataclass config; tuples become lists."""
    return json.loads(json.dumps(dataclasses.asdict(cfg)))


def from_dict(cls: type[T], data: Mapping[str, Any]) -> T:
    """Rebuild a config saved by :func:`to_dict` (validated like any other).

    A class with a ``stored_base(data)`` classmethod (the versioned world) supplies the values
    of fields the stored dict lacks; other classes use their defaults.
    """
    hints = typing.get_type_hints(cls)
    kwargs = {k: _coerce(k, hints[k], v, stored=True) for k, v in data.items() if k in hints}
    base = getattr(cls, "stored_base", None)
    try:
        if callable(base):
            return dataclasses.replace(base(dict(data)), **kwargs)
        return cls(**kwargs)
    except (TypeError, ValueError) as exc:
        raise ConfigError(str(exc)) from None


def require(cond: bool, message: str) -> None:
    """Raise :class:`ConfigError` with ``message`` unless ``cond``."""
    if not cond:
        raise ConfigError(message)
