"""The report's tables as LaTeX fragments (booktabs), written by the stats stage.

Each function takes what `stats.json` holds and returns one `table` environment (a section: a few);
the report `\\input`s them from `generated/`. Missing cells (not run, e.g. under --only) print as a
dash. Encoders and backbones are printed by their registry names (`display`); which encoders and
seed a table is about comes in as arguments (freeze.yaml's `study` block, passed by the stats stage).

By what it renders: results.py (the study's tables), calibration.py (the planted-order section),
power.py (the power section); format.py holds how a value, a name and a table are printed.
"""

from __future__ import annotations

from .calibration import calibration_section
from .format import backbone_name, cell_names, enc, esc, fmt, pct, tabular
from .power import POWER_SOURCES, POWER_TESTS, power_table
from .results import (
    bootstrap_table,
    confound_table,
    directional_table,
    latency_table,
    main_table,
    native_table,
    pairs_table,
    rank_table,
    sanity_table,
    seeds_table,
    verification_table,
)

__all__ = [
    "POWER_SOURCES",
    "POWER_TESTS",
    "backbone_name",
    "bootstrap_table",
    "calibration_section",
    "cell_names",
    "confound_table",
    "directional_table",
    "enc",
    "esc",
    "fmt",
    "latency_table",
    "main_table",
    "native_table",
    "pairs_table",
    "pct",
    "power_table",
    "rank_table",
    "sanity_table",
    "seeds_table",
    "tabular",
    "verification_table",
]
