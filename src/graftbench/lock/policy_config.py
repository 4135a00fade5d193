"""A released checkpoint's config.json read as the installed lerobot reads it (draccus)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from ..engine.errors import ConfigError


def _json(path: Path, at: str, rel: str) -> dict:
    """A repository's JSON file (`rel` in it), or one line naming it."""
    try:
        doc = json.loads(Path(path).read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{at}/{rel}", "", f"not JSON ({exc})", "check the repository") from None
    if not isinstance(doc, dict):
        raise ConfigError(f"{at}/{rel}", "", "not a JSON object", "check the repository")
    return doc


def check_policy_config(config: Path, at: str) -> dict:
    """A checkpoint's config.json through the installed lerobot's config class, as
    `PreTrainedConfig.from_pretrained` (draccus) decodes it at load time. A field the class does
    not know (saved by a newer lerobot) or a required one it lacks is one line naming them;
    the fields it lacks that have defaults are recorded (`defaulted`: lerobot fills them)."""
    import importlib.metadata
    import logging

    import draccus
    import lerobot.policies  # noqa: F401  (registers every policy type)
    from lerobot.configs.policies import PreTrainedConfig

    version = importlib.metadata.version("lerobot")
    where = f"{at}/config.json"
    fix = (
        f"lock a commit of {at.split('@')[0]} saved by lerobot {version} or older, "
        f"or upgrade lerobot (uv.lock) to the version that saved it"
    )
    doc = _json(config, at, "config.json")
    try:
        cls = PreTrainedConfig.get_choice_class(doc.get("type"))
    except Exception:
        raise ConfigError(
            where, "type", f"{doc.get('type')!r} is not a policy type of lerobot {version}", fix
        ) from None
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(doc) - {"type"} - set(fields))
    missing = sorted(
        name
        for name, f in fields.items()
        if name not in doc and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
    )
    if unknown or missing:
        whose = f"lerobot {version}'s {cls.__name__}"
        if unknown and missing:
            problem = f"unknown to {whose}: {', '.join(unknown)}; required by it and missing: {', '.join(missing)}"
        else:
            problem = (
                f"unknown to {whose} (saved by a newer lerobot?)" if unknown else f"required by {whose} and missing"
            )
        raise ConfigError(where, ", ".join(unknown + missing), problem, fix)
    previous = logging.root.manager.disable
    logging.disable(logging.WARNING)  # lerobot warns that the config's device is absent here
    try:
        PreTrainedConfig.from_pretrained(Path(config).parent)
    except (draccus.utils.DraccusException, ValueError, TypeError, KeyError) as exc:
        first = next((line for line in str(exc).splitlines() if line.strip()), type(exc).__name__)
        raise ConfigError(where, "", f"lerobot {version}'s {cls.__name__} does not decode it: {first}", fix) from None
    finally:
        logging.disable(previous)
    return {"class": cls.__name__, "lerobot": version, "defaulted": sorted(set(fields) - set(doc))}
