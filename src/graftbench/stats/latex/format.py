"""How the report's LaTeX prints a value, a name and a table: the shared helpers of every table."""

from __future__ import annotations

from ...engine import registry
from ...graft.encoders import display_name


def backbone_name(name: str) -> str:
    """A backbone as tables print it (registry/backbones.yaml `display.name`; LaTeX)."""
    display = registry.section("backbones", name, "display")
    return display["name"] if display else name


def fmt(x, digits: int = 4, signed: bool = False) -> str:
    if x is None:
        return "--"
    if isinstance(x, str):
        return x
    return f"{x:+.{digits}f}" if signed else f"{x:.{digits}f}"


def pct(x) -> str:
    return "--" if x is None else f"{100 * x:+.1f}\\%"


def esc(text: str) -> str:
    """`text` with LaTeX's `_` and `%` escaped."""
    return text.replace("_", r"\_").replace("%", r"\%")


def tabular(columns: str, header: list[str], rows: list[list[str]], caption: str, label: str) -> str:
    body = "\n".join(" & ".join(r) + r" \\" for r in rows) or r"\multicolumn{%d}{c}{(no rows)} \\" % len(header)
    return (
        f"\\begin{{table}}[ht]\n\\centering\\small\n\\caption{{{caption}}}\\label{{{label}}}\n"
        f"\\begin{{tabular}}{{{columns}}}\n\\toprule\n{' & '.join(header)} \\\\\n\\midrule\n{body}\n"
        f"\\bottomrule\n\\end{{tabular}}\n\\end{{table}}\n"
    )


def enc(name: str | None) -> str:
    """An encoder by its registry display name, escaped."""
    return esc(display_name(name))


def cell_names(key: str) -> tuple[str, str]:
    """(backbone as printed, suite) of a \"backbone/suite[/...]\" key."""
    backbone, suite = key.split("/")[:2]
    return backbone_name(backbone), suite
