"""`--set key=value`: command-line overrides of profile values, parsed as YAML and applied to a
copy of the profile before the schema checks it."""

from __future__ import annotations

import copy
import re
from typing import Any

from .errors import ConfigError

_FLOAT = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)[eE][+-]?\d+")  # 1e-4: YAML 1.1 reads it as a string


def parse_sets(items: list[str] | None) -> list[tuple[str, object]]:
    """`--set train.steps=500 --set data.source=/data` -> [("train.steps", 500), ("data.source", "/data")].
    Values are YAML (`true`, `null`, `[0.9, 0.99]`); an empty value is null."""
    import yaml

    out = []
    for text in items or ():
        key, eq, raw = text.partition("=")
        key = key.strip()
        if not eq or not key:
            raise ConfigError(
                "--set",
                "",
                f"'{text}' is not KEY=VALUE",
                "give a dotted profile key and a value, e.g. --set train.steps=500",
            )
        try:
            value = yaml.safe_load(raw)
        except yaml.YAMLError as exc:
            raise ConfigError(
                "--set",
                key,
                f"value {raw!r} is not valid YAML ({getattr(exc, 'problem', exc)})",
                "quote it, e.g. --set 'data.source=\"/my dir\"'",
            ) from None
        if isinstance(value, str) and _FLOAT.fullmatch(value):
            value = float(value)
        out.append((key, value))
    return out


def apply_overrides(data: dict, overrides: list[tuple[str, Any]] | None) -> dict:
    """A copy of a profile with `--set key=value` applied (the schema checks the result)."""
    data = copy.deepcopy(data)
    for dotted, value in overrides or ():
        node = data
        parts = dotted.split(".")
        for i, part in enumerate(parts[:-1]):
            if not isinstance(node.get(part), dict):
                raise ConfigError(
                    "--set",
                    dotted,
                    f"'{'.'.join(parts[:i + 1])}' is not a mapping of the profile",
                    "give the dotted key of a profile value, e.g. --set train.steps=500",
                )
            node = node[part]
        node[parts[-1]] = value
    return data
