"""freeze.yaml, the pre-registration, read generically: its axes and values, the registering
axis and its restrictions, later additions, and the profile's bindings to its constants."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING, Any

from . import schema
from .config import _File, _load_yaml, get_path, has_path
from .errors import ConfigError

if TYPE_CHECKING:
    from .config import Profile


class FreezeModel(_File):
    study: dict[str, Any] = {}  # the study's own vocabulary: passed to the stages, not read by the engine
    axes: dict[str, list]  # axis -> pre-registered values, in cell-id order
    registered_by: str  # the axis whose value (a key of `protocols`) restricts the others
    default: dict[str, Any]  # the registering axis' value of a cell that names none
    protocols: dict[str, dict[str, list] | None]  # value of the registering axis -> {axis: allowed values}
    additions: list[dict[str, Any]] = []  # values registered after the freeze, for the cells matching `where`
    protocol_constants: dict[str, Any] = {}
    bindings: dict[str, str] = {}  # constant -> the profile key it fixes


@dataclasses.dataclass
class Freeze:
    """The pre-registration, read generically: axes and their values, the registering axis (whose
    value restricts the others), its default, and values added after the freeze for some cells."""

    path: Path
    data: dict

    @property
    def registered_by(self) -> str:
        return self.data["registered_by"]

    @property
    def axes(self) -> list[str]:
        """Every study axis, in cell-id order: the declared axes, then the registering axis."""
        return [*self.data["axes"], self.registered_by]

    def registered_values(self) -> list:
        return list(self.data["protocols"])

    def allowed(self, cell: dict, axis: str) -> list:
        """Pre-registered values of `axis` for a cell whose earlier axes are set (additions may
        depend on them: the robustness seed only for the encoders it was added for)."""
        if axis == self.registered_by:
            return self.registered_values()
        value = cell.get(self.registered_by, self.data["default"][self.registered_by])
        restriction = (self.data["protocols"].get(value) or {}).get(axis)
        allowed = list(self.data["axes"][axis] if restriction is None else restriction)
        for add in self.data.get("additions") or []:
            if add["axis"] == axis and all(
                cell.get(a, self.data["default"].get(a)) in vals for a, vals in add.get("where", {}).items()
            ):
                allowed += [v for v in add["values"] if v not in allowed]
        return allowed

    def violation(self, cell: dict) -> str | None:
        """Why a cell is outside the freeze list, or None if it is pre-registered."""
        if not any(a in cell for a in self.axes):
            return None  # not a study cell (e.g. a cache keyed by other axes)
        reg = self.registered_by
        value = cell.get(reg, self.data["default"][reg])
        if value not in self.data["protocols"]:
            return f"{reg} '{value}' is not pre-registered ({sorted(self.data['protocols'])})"
        for axis in self.data["axes"]:
            if axis in cell:
                allowed = self.allowed(cell, axis)
                if cell[axis] not in allowed:
                    return f"{axis}={cell[axis]} is not pre-registered for {reg} {value} (allowed: {allowed})"
        return None


def load_freeze(path: Path) -> Freeze:
    data = schema.validate(_load_yaml(path), FreezeModel, path)
    reg, axes = data["registered_by"], list(data["axes"])
    if data["default"].get(reg) not in data["protocols"]:
        raise ConfigError(path, f"default.{reg}", f"{data['default'].get(reg)!r} is not one of protocols")
    for name, proto in data["protocols"].items():
        for axis in proto or {}:
            if axis not in axes:
                raise ConfigError(path, f"protocols.{name}.{axis}", "not an axis", f"axes are {axes}")
    order = [reg, *axes]  # the registering axis is fixed first, then the axes in order
    for i, add in enumerate(data.get("additions") or []):
        where = f"additions[{i}]"
        if not isinstance(add, dict) or add.get("axis") not in axes or not isinstance(add.get("values"), list):
            raise ConfigError(path, where, "needs axis (one of axes) and values (a list)")
        for a in add.get("where", {}):
            if a not in order or order.index(a) >= order.index(add["axis"]):
                raise ConfigError(
                    path, f"{where}.where.{a}", f"must be an axis that comes before '{add['axis']}'", f"order: {order}"
                )
    return Freeze(path=path, data=data)


def check_bindings(freeze: Freeze, profile: Profile) -> list[dict]:
    """Compare the profile's protocol values with the frozen constants.

    A difference is an error unless the profile declares it under ``freeze_overrides`` with a
    reason; declared deviations are returned so that every artifact can be stamped with them.
    """
    overrides = profile.data.get("freeze_overrides", {}) or {}
    deviations = []
    for const, profile_key in (freeze.data.get("bindings") or {}).items():
        frozen = get_path(freeze.data["protocol_constants"], const, freeze.path, f"protocol_constants.{const}")
        parent = profile_key.rsplit(".", 1)[0]
        if "." in profile_key and not has_path(profile.data, parent):
            continue  # an entry the profile does not configure (an encoder it never runs): nothing to bind
        actual = profile.get(profile_key, f"{profile_key} (bound to freeze constant {const})")
        if actual == frozen:
            continue
        overridden = [
            k
            for k in profile.overrides
            if k == profile_key or profile_key.startswith(k + ".") or k.startswith(profile_key + ".")
        ]
        if const not in overrides and overridden:
            # an undeclared deviation given on the command line: allowed, labelled exploratory
            deviations.append(
                {
                    "constant": const,
                    "frozen": frozen,
                    "profile": actual,
                    "profile_key": profile_key,
                    "reason": f"--set {overridden[0]} (undeclared)",
                    "exploratory": True,
                }
            )
            continue
        if const not in overrides:
            raise ConfigError(
                profile.path,
                profile_key,
                f"{actual!r} differs from the frozen {const}={frozen!r} in {freeze.path.name}",
                f"use the frozen value, or declare 'freeze_overrides: {{{const}: <reason>}}'",
            )
        deviations.append(
            {
                "constant": const,
                "frozen": frozen,
                "profile": actual,
                "profile_key": profile_key,
                "reason": overrides[const],
                "exploratory": False,
            }
        )
    for const in overrides:
        if const not in (freeze.data.get("bindings") or {}):
            raise ConfigError(
                profile.path,
                f"freeze_overrides.{const}",
                "not a bound freeze constant",
                f"bound constants: {sorted(freeze.data.get('bindings') or {})}",
            )
    return deviations
