"""Typed configuration: a YAML mapping validated by a pydantic model, its first error as one line.

The engine knows no study: pipeline.yaml names the profile's model (`profile_schema:`) and each
registry's (`registries:`), and the engine calls `validate(data, Model, file)`. Validation is
pydantic's, in strict JSON mode, so YAML's types mean what they say: 2.5 is not an integer, true
is not 1, a list is a tuple of its length. The result is the model's JSON dump with every default
filled in: leaving a default out and writing it out give the same data, hence the same cache keys.

A pydantic error becomes one ConfigError naming the dotted field (`train.optimizer.lr`,
`wheels[1].radius`), what is wrong in the project's words, and the fix (the known keys, the key to
add). Unions of models told apart by a field (`kind`) report inside the member that the value names.
"""

from __future__ import annotations

import difflib
import json
import types
import typing
from typing import Any, Literal, Union

from pydantic import BaseModel, TypeAdapter, ValidationError

from .errors import ConfigError

_NAMES = {str: "a string", int: "an integer", float: "a number", bool: "true or false", type(None): "null"}
# what a `Field(pattern=...)` means, as a message says it (engine/config.py registers its own)
PATTERN_FORMS: dict[str, str] = {}
_BOUNDS = {
    "greater_than_equal": ("ge", "at least"),
    "greater_than": ("gt", "greater than"),
    "less_than_equal": ("le", "at most"),
    "less_than": ("lt", "less than"),
}


def validate(data: Any, schema: type[BaseModel], file, prefix: str = "") -> dict:
    """The validated data (defaults filled in, JSON types), or ConfigError(file, field, problem, fix)
    on the first problem; `prefix` is put before every field name (a registry entry's name)."""
    try:
        text = json.dumps(data, default=str)
    except (TypeError, ValueError) as exc:  # YAML that is not JSON-shaped (e.g. a set)
        raise ConfigError(str(file), prefix or "top level", f"not representable as plain data: {exc}") from None
    try:
        model = TypeAdapter(schema).validate_json(text, strict=True)
    except ValidationError as exc:
        raise _as_config_error(exc, schema, data, str(file), prefix) from None
    return model.model_dump(mode="json", by_alias=True)


def parse(data: dict, schema: type[BaseModel]) -> BaseModel:
    """The typed model of data that `validate` returned (no second round of checks needed)."""
    return TypeAdapter(schema).validate_json(json.dumps(data), strict=True)


def describe(tp) -> str:
    """A type as the error message says it: "an integer", "a list of strings", "one of 'a', 'b'"."""
    tp = _unwrap(tp)
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if tp in _NAMES:
        return _NAMES[tp]
    if _is_model(tp) or tp is dict or origin is dict:
        return "a mapping"
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in args)
    if origin in (Union, types.UnionType):
        return " or ".join(describe(a) for a in args)
    if origin is list or tp is list:
        return f"a list of {_plural(args[0])}" if args else "a list"
    if origin is tuple:
        return f"a list of {len(args)} items ({', '.join(describe(a) for a in args)})"
    if tp is Any:
        return "any value"
    return getattr(tp, "__name__", str(tp))


def _plural(tp) -> str:
    word = {str: "strings", int: "integers", float: "numbers", bool: "true/false values"}.get(_unwrap(tp))
    return word or ("mappings" if describe(tp) == "a mapping" else f"items each {describe(tp)}")


def _unwrap(tp):
    """Annotated[X, ...] -> X."""
    while typing.get_origin(tp) is typing.Annotated:
        tp = typing.get_args(tp)[0]
    return tp


def _is_model(tp) -> bool:
    return isinstance(tp, type) and issubclass(tp, BaseModel)


def _members(tp) -> list:
    tp = _unwrap(tp)
    if typing.get_origin(tp) in (Union, types.UnionType):
        return [m for a in typing.get_args(tp) for m in _members(a)]
    return [tp]


def _tag_field(models: list[type[BaseModel]]) -> str | None:
    """The field whose one-value Literal tells the members of a union of models apart (`kind`)."""
    if len(models) < 2:
        return None
    for name in models[0].model_fields:
        if all(
            name in m.model_fields
            and typing.get_origin(_unwrap(m.model_fields[name].annotation)) is Literal
            and len(typing.get_args(_unwrap(m.model_fields[name].annotation))) == 1
            for m in models
        ):
            return name
    return None


def _pick_member(tp, value):
    """The member of a union the value is meant to be: the model its tag names, else by shape."""
    members = [m for m in _members(tp) if m is not type(None)]
    models = [m for m in members if _is_model(m)]
    tag = _tag_field(models)
    if tag and isinstance(value, dict):
        for m in models:
            if value.get(tag) in typing.get_args(_unwrap(m.model_fields[tag].annotation)):
                return m
        return None  # a missing or unknown tag: reported on the tag itself
    shaped = [m for m in members if _shape(m) is not None and isinstance(value, _shape(m))]
    return shaped[0] if len(shaped) == 1 else None


def _shape(tp) -> type | None:
    tp = _unwrap(tp)
    if _is_model(tp) or tp is dict or typing.get_origin(tp) is dict:
        return dict
    if tp is list or typing.get_origin(tp) in (list, tuple):
        return list
    return None


def _as_config_error(exc: ValidationError, schema, data, file: str, prefix: str) -> ConfigError:
    """The most telling error: inside the union member the value names, else the first."""
    # an unknown key first: a misspelt key also reports the key it was meant to be as missing
    errors = sorted(exc.errors(include_url=False), key=lambda e: e["type"] != "extra_forbidden")
    for error in errors:
        found = _locate(schema, data, list(error["loc"]), error)
        if found is not None:
            return _message(error, found, file, prefix)
    return _message(errors[0], _locate(schema, data, list(errors[0]["loc"]), errors[0], lenient=True), file, prefix)


def _locate(schema, data, loc: list, error: dict, lenient: bool = False):
    """Walk pydantic's loc through the schema and the data: (dotted field, expected type, value,
    owner model, whether to say only the type) -- or None for an error raised inside a union member
    the value is not meant to be."""
    tp, value, path, owner = schema, data, "", None
    i = 0
    while i < len(loc):
        part = loc[i]
        tp, outcome = _union_member(tp, value, path, part, lenient)
        if outcome == "another member's":
            return None
        if isinstance(outcome, tuple):
            return outcome
        if outcome != "named the member":
            step = _descend(tp, value, path, owner, part, loc[i + 1] if i + 1 < len(loc) else None)
            if len(step) == 5:  # located before the end of loc
                return step
            tp, value, path, owner = step
        i += 1
    return _at_end(tp, value, path, owner, error)


def _union_member(tp, value, path: str, part, lenient: bool):
    """At a union: (the member the value is meant to be, or tp, and an outcome): None to go on,
    "named the member" when `part` is pydantic's name of it, "another member's" when the error is
    raised inside a member the value is not, or the located tag field when no member fits."""
    members = [m for m in _members(tp) if m is not type(None)]
    if len(members) <= 1:
        return tp, None
    meant = _pick_member(tp, value)
    tag = _tag_field([m for m in members if _is_model(m)])
    if meant is None and tag and isinstance(value, dict):
        return tp, (_join(path, tag), typing.Literal[_tag_values(members, tag)], value.get(tag, _MISSING), None, False)
    # pydantic names the member it tried: a tag value, a model name or a type's repr
    if isinstance(part, str) and _names_member(part, members, tag):
        if not lenient and meant is not None and not _names_member(part, [meant], tag):
            return tp, "another member's"
        return (meant if meant is not None else members[0]), "named the member"
    return (meant if meant is not None else tp), None


def _descend(tp, value, path: str, owner, part, next_part):
    """One loc step into a model, mapping, tuple or list: (type, value, path, owner) below it, or a
    located 5-tuple when the step itself is what failed (a key's type, a tuple's length)."""
    tp = _unwrap(tp)
    origin = typing.get_origin(tp)
    if _is_model(tp):
        field = tp.model_fields.get(str(part))
        below = value.get(part, _MISSING) if isinstance(value, dict) else _MISSING
        return (field.annotation if field is not None else Any), below, _join(path, str(part)), tp
    if origin is dict:
        key_tp, value_tp = typing.get_args(tp) or (str, Any)
        path = _join(path, str(part))
        if next_part == "[key]":  # the key failed its type (an unknown protocol)
            return path, key_tp, part, None, True
        return value_tp, (value.get(part, _MISSING) if isinstance(value, dict) else _MISSING), path, None
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, list | tuple) or len(value) != len(args):
            return path, tp, value, None, True  # a list of the wrong length: said of the whole
        return args[part], value[part], f"{path}[{part}]", None
    if origin is list or tp is list:
        args = typing.get_args(tp)
        ok = isinstance(value, list) and isinstance(part, int) and part < len(value)
        return (args[0] if args else Any), (value[part] if ok else _MISSING), f"{path}[{part}]", None
    return tp, value, _join(path, str(part)), owner


def _at_end(tp, value, path: str, owner, error: dict):
    """The located field once loc is walked: a union's missing or unknown tag, a tuple's length."""
    members = [m for m in _members(tp) if m is not type(None)]
    tag = _tag_field([m for m in members if _is_model(m)])
    if tag and error["type"].startswith("union_tag"):  # no tag, or one that names no member
        located = value.get(tag, _MISSING) if isinstance(value, dict) else _MISSING
        return _join(path, tag), typing.Literal[_tag_values(members, tag)], located, None, False
    if typing.get_origin(_unwrap(tp)) is tuple and error["type"] in ("too_short", "too_long", "tuple_type"):
        return path, tp, value, None, True
    return path, tp, value, owner, False


def _tag_values(members, tag) -> tuple:
    return tuple(v for m in members if _is_model(m) for v in typing.get_args(_unwrap(m.model_fields[tag].annotation)))


def _names_member(part: str, members: list, tag: str | None) -> bool:
    for m in members:
        if _is_model(m) and (
            part == m.__name__ or (tag and part in typing.get_args(_unwrap(m.model_fields[tag].annotation)))
        ):
            return True
        if not _is_model(m) and (
            part in ("str", "int", "float", "bool", "none") or part.startswith(("literal[", "tuple[", "list[", "dict["))
        ):
            rendered = {str: "str", int: "int", float: "float", bool: "bool"}.get(m)
            if rendered == part or (rendered is None and part.startswith(("literal[", "tuple[", "list[", "dict["))):
                return True
    return False


class _Missing:
    def __repr__(self) -> str:
        return "nothing"


_MISSING = _Missing()


def _join(path: str, part: str) -> str:
    return f"{path}.{part}" if path else part


def _message(error: dict, found, file: str, prefix: str) -> ConfigError:
    path, tp, value, owner, type_only = found
    where = _join(prefix, path) if path else (prefix or "top level")
    kind = error["type"]
    if kind == "extra_forbidden":
        known = sorted(owner.model_fields) if owner else []
        name = path.rsplit(".", 1)[-1]
        close = difflib.get_close_matches(name, known, n=1)
        parent = path.rsplit(".", 1)[0] if "." in path else "the top level"
        tag = _variant(owner)
        return ConfigError(
            file,
            where,
            "unknown key" + (f"; did you mean '{close[0]}'?" if close else ""),
            f"known keys under {parent}{tag}: {known}",
        )
    if type_only:
        return ConfigError(file, where, f"must be {describe(tp)}, got {type(value).__name__} {value!r}")
    if kind == "missing" or value is _MISSING:
        name = path.rsplit(".", 1)[-1]
        return ConfigError(file, where, "missing required key", f"add '{name}' ({describe(tp)})")
    if kind in _BOUNDS:
        key, words = _BOUNDS[kind]
        return ConfigError(file, where, f"must be {words} {error['ctx'][key]}, got {value!r}")
    if kind == "string_pattern_mismatch":
        pattern = error["ctx"]["pattern"]
        return ConfigError(file, where, f"{value!r} is not {PATTERN_FORMS.get(pattern, f'of the form {pattern}')}")
    if kind in ("too_short", "too_long") and typing.get_origin(_unwrap(tp)) is not tuple:
        return ConfigError(file, where, f"{error['msg'].lower()}, got {value!r}")
    if kind == "value_error" or kind == "assertion_error":
        return ConfigError(file, where, str(error.get("ctx", {}).get("error", error["msg"])))
    return ConfigError(file, where, f"must be {describe(tp)}, got {type(value).__name__} {value!r}")


def _variant(owner) -> str:
    """' (kind: synthetic)' for a member of a tagged union, so the fix names the variant's keys."""
    if owner is None:
        return ""
    for name, info in owner.model_fields.items():
        ann = _unwrap(info.annotation)
        if typing.get_origin(ann) is Literal and len(typing.get_args(ann)) == 1 and name == "kind":
            return f" ({name}: {typing.get_args(ann)[0]})"
    return ""
