"""A small typed-config validator: a YAML mapping checked against a tree of dataclasses.

The engine knows no study: a pipeline names its profile schema (`profile_schema:` in
pipeline.yaml) and the engine calls `validate(data, schema, file)`. Annotations understood:
str, int, float (an int is accepted), bool (never taken for an int), `X | None`, `A | B` (a
union of dataclasses is told apart by a Literal field they share, such as `kind`), `list[X]`,
`tuple[X, Y]` (a YAML list of that length), `dict[str, X]` (free keys: suites, encoders),
`Literal[...]`, `Any` and nested dataclasses. A field with a default may be left out.
Per-field ranges: `dataclasses.field(metadata={"min": 1})`; also "max" (inclusive), "gt",
"lt" (exclusive) and "choices". Every problem is one ConfigError naming the dotted field.
"""

from __future__ import annotations

import dataclasses
import difflib
import types
import typing
from typing import Any, Literal, Union

from .errors import ConfigError

_NAMES = {str: "a string", int: "an integer", float: "a number", bool: "true or false", type(None): "null"}


def validate(data: dict, schema: type, file) -> None:
    """Raise ConfigError(file, "<dotted.field>", problem, fix) on the first problem in `data`."""
    _check(data, schema, str(file), "")


def describe(tp) -> str:
    """A type as the error message says it: "an integer", "a list of strings", "one of 'a', 'b'"."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if tp in _NAMES:
        return _NAMES[tp]
    if dataclasses.is_dataclass(tp) or tp is dict or origin is dict:
        return "a mapping"
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in args)
    if origin in (Union, types.UnionType):
        return " or ".join(describe(a) for a in args)
    if origin is list or tp is list:
        return f"a list of {_plural(args[0])}" if args else "a list"
    if origin is tuple:
        return f"a list of {len(args)} items ({', '.join(describe(a) for a in args)})"
    return getattr(tp, "__name__", str(tp))


def _plural(tp) -> str:
    word = {str: "strings", int: "integers", float: "numbers", bool: "true/false values"}.get(tp)
    return word or ("mappings" if describe(tp) == "a mapping" else f"items each {describe(tp)}")


def _fail(file: str, where: str, value, expected) -> typing.NoReturn:
    raise ConfigError(file, where or "top level", f"must be {describe(expected)}, got {type(value).__name__} {value!r}")


def _check(value, tp, file: str, where: str) -> None:
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if tp is Any:
        return
    if dataclasses.is_dataclass(tp):
        return _check_dataclass(value, tp, file, where)
    if origin in (Union, types.UnionType):
        return _check_union(value, tp, args, file, where)
    if origin is Literal:
        if value not in args or type(value) not in {type(a) for a in args}:  # True is not Literal[1]
            _fail(file, where, value, tp)
        return
    if tp is float:
        if not isinstance(value, int | float) or isinstance(value, bool):
            _fail(file, where, value, tp)
        return
    if tp in (str, int, bool, type(None)):
        if not isinstance(value, tp) or (tp is int and isinstance(value, bool)):
            _fail(file, where, value, tp)
        return
    if origin is list or tp is list:
        if not isinstance(value, list):
            _fail(file, where, value, tp)
        for i, item in enumerate(value if args else ()):
            _check(item, args[0], file, f"{where}[{i}]")
        return
    if origin is tuple:  # fixed length: tuple[int, int] is a YAML list of two integers
        if not isinstance(value, list | tuple) or len(value) != len(args):
            _fail(file, where, value, tp)
        for i, (item, item_tp) in enumerate(zip(value, args, strict=False)):
            _check(item, item_tp, file, f"{where}[{i}]")
        return
    if origin is dict or tp is dict:
        if not isinstance(value, dict):
            _fail(file, where, value, tp)
        key_tp, value_tp = args or (Any, Any)
        for key, item in value.items():
            _check(key, key_tp, file, f"{where}.{key}" if where else str(key))
            _check(item, value_tp, file, f"{where}.{key}" if where else str(key))
        return
    raise TypeError(f"schema: unsupported annotation {tp!r} at {where or 'top level'}")


def _check_union(value, tp, args, file: str, where: str) -> None:
    if value is None and type(None) in args:
        return
    options = [a for a in args if a is not type(None)]
    classes = [a for a in options if dataclasses.is_dataclass(a)]
    if classes and len(classes) == len(options) and len(classes) > 1:  # a tagged union
        tag = _tag(classes)
        if not isinstance(value, dict):
            _fail(file, where, value, tp)
        choices = {typing.get_args(typing.get_type_hints(c)[tag])[0]: c for c in classes}
        if tag not in value:
            raise ConfigError(file, f"{where}.{tag}", "missing required key", f"one of {list(choices)}")
        if value[tag] not in choices:
            _fail(file, f"{where}.{tag}", value[tag], Literal[tuple(choices)])
        return _check_dataclass(value, choices[value[tag]], file, where, f" ({tag}: {value[tag]})")
    inside = []  # the errors of the options shaped like the value (a mapping for a mapping...)
    for option in options:
        try:
            return _check(value, option, file, where)
        except ConfigError as err:
            shape = _shape(option)
            if shape is not None and isinstance(value, shape):
                inside.append(err)
    if len(inside) == 1:
        raise inside[0]  # e.g. a bad field inside the one mapping option: reported as it is
    _fail(file, where, value, tp)


def _shape(tp) -> type | None:
    if dataclasses.is_dataclass(tp) or tp is dict or typing.get_origin(tp) is dict:
        return dict
    if tp is list or typing.get_origin(tp) in (list, tuple):
        return list
    return None


def _tag(classes: list[type]) -> str:
    """The field that tells the members of a union of dataclasses apart: a one-value Literal in each."""
    hints = [typing.get_type_hints(c) for c in classes]
    for name in hints[0]:
        if all(typing.get_origin(h.get(name)) is Literal and len(typing.get_args(h[name])) == 1 for h in hints):
            return name
    raise TypeError(f"schema: {[c.__name__ for c in classes]} share no one-value Literal field to tell them apart")


def _check_dataclass(value, cls: type, file: str, where: str, variant: str = "") -> None:
    if not isinstance(value, dict):
        _fail(file, where, value, cls)
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    at = (lambda key: f"{where}.{key}") if where else str
    for key in value:
        if key not in fields:
            close = difflib.get_close_matches(str(key), list(fields), n=1)
            problem = "unknown key" + (f"; did you mean '{close[0]}'?" if close else "")
            raise ConfigError(
                file, at(key), problem, f"known keys under {where or 'the top level'}{variant}: {sorted(fields)}"
            )
    for name, f in fields.items():
        if name not in value:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise ConfigError(file, at(name), "missing required key", f"add '{name}' ({describe(hints[name])})")
            continue
        _check(value[name], hints[name], file, at(name))
        _check_range(value[name], f.metadata, file, at(name))


def _check_range(value, meta, file: str, where: str) -> None:
    """A field's bounds (metadata); those of a mapping field apply to each of its values."""
    if value is None or not meta:
        return
    if isinstance(value, dict):
        for key, item in value.items():
            _check_range(item, meta, file, f"{where}.{key}")
        return
    if "choices" in meta and value not in meta["choices"]:
        raise ConfigError(file, where, f"must be one of {list(meta['choices'])}, got {value!r}")
    tests = (
        ("min", lambda b: value >= b, "at least"),
        ("max", lambda b: value <= b, "at most"),
        ("gt", lambda b: value > b, "greater than"),
        ("lt", lambda b: value < b, "less than"),
    )
    for key, ok, words in tests:
        if key in meta and not ok(meta[key]):
            raise ConfigError(file, where, f"must be {words} {meta[key]}, got {value!r}")
