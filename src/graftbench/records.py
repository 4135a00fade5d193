"""The records that cross stages, typed once: the results row, the joined row of the results log,
and the stats record. A renamed or misspelt field fails where it is written or first read (and
in the tests), not thirty minutes into a run.

  Cell         a cell of the study's matrix (pipeline.yaml `cells:`; BaseCell and FeaturesCell
               for the bases and features matrices): what a node and its StageContext hold
  ResultRow    a Cell and what the evaluate stage writes per cell (run.json); what stats, controls and the
               bundle read from the store
  JoinedRow    a line of results/<profile>/runs.jsonl: the row joined with its provenance by the
               engine (engine/provenance.py `joined_row`: cache key, commit, freeze digest, settings,
               environment, the nodes' notes); what verify, compare, diff, inspect and the release
               bundle read
  StatsRecord  stats.json: the report's statistics, whose top-level sections the tables, the
               report and verify read by name

`read_rows(path)` reads a results log line by line and names the line that fails (a truncated
last line after a kill, a hand edit) in one ConfigError.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, ValidationError

from .engine.errors import ConfigError


class _Record(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class EpisodeSums(_Record):
    sse: float
    sae: float
    n: float


class BaseCell(_Record):
    """A cell of the `bases` matrix: one backbone's base for one suite (stages/backbone.py)."""

    backbone: str
    suite: str


class FeaturesCell(_Record):
    """A cell of the `features` matrix: one encoder's grids of one suite (stages/features.py)."""

    encoder: str
    suite: str


class Cell(_Record):
    """A cell of the `runs` matrix: the study's axes (freeze.yaml), what train and evaluate read."""

    backbone: str
    suite: str
    encoder: str
    seed: int
    protocol: str


class ResultRow(Cell):
    # offline action errors on the validation windows (raw units after the post-processor; *_norm
    # in the normalised space the policy predicts in)
    val_mse: float
    val_l1: float
    val_mse_norm: float
    val_l1_norm: float
    n_windows: int
    n_values: int
    per_episode: dict[str, EpisodeSums]
    # what trained, and for how long
    trainable_params: int
    token_grid: str | None  # "<tokens>x<width>" per camera, as the language model receives them
    steps: int
    compute_dtype: str  # the frozen weights' dtype on this run's device (recipe.precision.compute_dtype)
    # the policy config's settings the recipe fixes or depends on (backbones.loading.RECIPE_SETTINGS)
    backbone_settings: dict[str, Any]
    # which weights the candidate encoder stands for (None for the backbone's own tower)
    pretrained_tag: str | None
    hf_hub_id: str | None
    encoder_pretrained: bool | None


class JoinedRow(ResultRow):
    """A results-log line: the row plus what the engine joins to it (not part of any key)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    cache_key: str
    commit: str | None
    describe: str | None
    dirty: bool | None
    freeze_digest: str
    exploratory: bool
    profile: str
    settings: dict[str, Any]
    environment: dict[str, Any]
    environment_digest: str
    notes: dict[str, dict[str, Any]]


class StatsRecord(_Record):
    """stats.json's sections (each a mapping or list whose inside the tables read)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    profile: str
    study: dict[str, Any]
    note: str
    cells: list[dict[str, Any]]
    directional: dict[str, Any]
    rank_correlation: dict[str, Any]
    top1_transfer: dict[str, Any]
    effect_sizes: dict[str, Any]
    confounds: dict[str, Any]
    latency: dict[str, Any]
    native_anchor: dict[str, Any]
    sanity: dict[str, Any]
    p2: Any
    pooling: dict[str, Any]
    bootstrap: Any
    seed_sufficiency: Any
    released_claims: dict[str, Any]
    released_comparison: dict[str, Any]
    power: dict[str, Any]  # stats.power: the ranking tests' power at 2-10 seeds
    calibration: dict[str, Any] | None = None
    coverage: dict[str, Any]  # the registered cells the rows hold (stats.coverage)
    data: list[dict[str, Any]]
    data_ok: bool
    exploratory: bool
    from_release: bool
    source: dict[str, Any]
    generated: list[str]


def check(model: type[BaseModel], data: dict, file: str) -> dict:
    """`data` itself once it is a valid `model` (written as it is: checking changes no byte), or
    one ConfigError naming the record's file and field: a stage that writes a renamed field fails."""
    try:
        model.model_validate(data)
    except ValidationError as exc:
        error = exc.errors()[0]
        raise ConfigError(file, _field(exc), error["msg"].lower(), f"write what {model.__name__} declares") from None
    return data


def read_rows(path: Path, model: type[BaseModel] = JoinedRow) -> list[dict]:
    """Every row of a results log (JSON lines), each checked against `model`; a line that is not
    JSON, or not such a row, is one ConfigError naming the file and the line."""
    from .engine.results_log import numbered_rows

    fix = "rerun `graftbench run evaluate` to rewrite the log from the store"
    rows = []
    for number, row in numbered_rows(path, fix):
        try:
            rows.append(model.model_validate(row).model_dump(mode="json"))
        except ValidationError as exc:
            raise ConfigError(str(path), f"line {number}: {_field(exc)}", exc.errors()[0]["msg"].lower(), fix) from None
    return rows


def _field(exc: ValidationError) -> str:
    return ".".join(str(p) for p in exc.errors()[0]["loc"]) or "row"
