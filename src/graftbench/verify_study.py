"""`graftbench verify` for this study: which checks a call asks for, and the study's own checks.

  claims     paper/released.yaml's derived claims, recomputed from its printed numbers (stats.released)
  artifacts  every published artifact re-hashed, its stamps checked (engine.verify, study-free)
  results    the profile's results log against the released cells and top-1s -- or, for a profile
             with a planted encoder order (`stats.calibration`), against that order -- its rows'
             stamps, and the fetched data re-hashed against data_hashes/ or the profile's lock

The results log and the fetched data are found by what they hold, not by a stage's name: the log
is `RESULTS_LOG` (the stage whose `collect` writes it; its rows typed as records.JoinedRow), the
data the output `DATASETS` (the stage that declares it). A check that cannot run -- no log, a damaged log, no fetched data in this
store, an unreadable released-numbers file -- is one error line naming the file or store and the
fix, before any check runs (docs/errors.md). No stage imports this module: editing it re-keys nothing.
"""

from __future__ import annotations

from pathlib import Path

from .engine.errors import ConfigError, GraftbenchError

RESULTS_LOG = "runs.jsonl"  # results/<profile>/runs.jsonl: one joined row per evaluated cell
DATASETS = "datasets.json"  # the fetched suites: folder, manifest and its digest per suite
CHECKS = ("claims", "artifacts", "results")


def wanted(only: str | None, profile_given: bool) -> set[str]:
    """The checks of `graftbench verify [--only X] [--profile P]`: the claims and artifacts, and
    with a profile named, that profile's results; `--only` one of them."""
    if only is not None:
        return {only}
    return {"claims", "artifacts", "results"} if profile_given else {"claims", "artifacts"}


def run_checks(root: Path, checks: set[str], ws=None) -> list[dict]:
    """Every row of the wanted checks; `ws` (the profile's workspace) for artifacts and results.
    The released numbers are those of the repository in use (`root`), not the package's copy."""
    from .engine.verify import artifact_rows

    released = root / "paper" / "released.yaml"
    results = results_inputs(ws) if "results" in checks else None  # refuse before any check runs
    if checks & {"claims", "results"}:
        load_released(released)
    rows: list[dict] = []
    if "claims" in checks:
        from .stats.released import verify

        rows += [r.as_dict() for r in verify(released)]
    if "artifacts" in checks:
        rows += artifact_rows(ws)
    if results is not None:
        rows += results_rows(ws, *results, released=released)
    return rows


def load_released(path: Path) -> dict:
    """paper/released.yaml, or one line saying why it cannot be read."""
    import yaml

    from .stats import released as rel

    if not path.is_file():
        raise ConfigError(
            path, "", "file not found", "verify reads the released numbers of the repository in use (--root)"
        )
    try:
        return rel.load(path)
    except yaml.YAMLError as exc:
        raise ConfigError(path, "", f"not valid YAML: {getattr(exc, 'problem', exc)}") from None
    except (KeyError, TypeError, AttributeError, ValueError) as exc:
        raise ConfigError(
            path,
            "",
            f"not a released-numbers file ({type(exc).__name__}: {exc})",
            "it needs `values:` (groups of id: printed value) and `claims:`",
        ) from None


def check_results(ws, released: Path | None = None) -> list[dict]:
    """The rows of the `results` check alone (what `verify --only results --profile P` prints)."""
    return results_rows(ws, *results_inputs(ws), released=released)


def results_inputs(ws) -> tuple[list[dict], Path]:
    """(the rows of the profile's results log, its fetched datasets.json), or the one error line
    that says which is missing or damaged and what to run."""
    from .records import read_rows

    name = ws.profile.name
    ws.stage_collecting(RESULTS_LOG)  # pipeline.yaml must collect it (a ConfigError otherwise)
    log = ws.results_dir / RESULTS_LOG
    if not log.is_file():
        raise GraftbenchError(f"{log}: no results log for profile {name}; run `graftbench run --profile {name}` first")
    rows = read_rows(log)  # each a JoinedRow; a damaged line is one ConfigError naming it
    stage = ws.stage_writing(DATASETS).name
    folder = ws.artifact_dir(stage)
    if folder is None or not (folder / DATASETS).is_file():
        missing = "is gone from" if folder is not None else "is not in"
        raise GraftbenchError(
            f"{ws.store.root}: the {stage} artifact of profile {name} ({DATASETS}, the data the results "
            f"were computed from) {missing} this store; run `graftbench run {stage} --profile {name}` "
            f"first, or pass the --store the results came from"
        )
    return rows, folder / DATASETS


def results_rows(ws, rows: list[dict], datasets: Path, released: Path | None = None) -> list[dict]:
    """The results log's rows against the released cells and top-1s (or a planted order); their
    stamps; the fetched data's digests."""
    from . import lock
    from .stats import compare as cmp

    calibration = calibration_rows(ws, rows)
    out = []
    if not calibration:  # a planted order is that profile's expected result, not the paper's table
        values = load_released(released or ws.root / "paper" / "released.yaml")["values"]
        random = cmp.random_weights(ws.profile.typed.encoders, ws.profile.typed.backbones)
        caveat = f"profile {ws.profile.name}: random weights / synthetic suites" if random else ""
        out += cmp.compare(rows, values, ws.profile.name, caveat=caveat)
    out += cmp.stamp_rows(rows, ws.freeze_digest, ws.profile.name) + calibration
    return out + cmp.data_checks(datasets, ws.root, lock.load(ws.root, ws.profile.name))


def calibration_rows(ws, rows: list[dict]) -> list[dict]:
    """A profile with a planted encoder order (stats.calibration): one row per backbone and suite,
    failing where the results log does not recover the planted order (graftbench.stats.calibration)."""
    stats = ws.profile.typed.stats
    if stats.calibration is None:
        return []
    from .stats import calibration

    return calibration.verify_rows(rows, stats.calibration, stats.bootstrap, f"results/{ws.profile.name}/{RESULTS_LOG}")


def add_tolerance(rows: list[dict], released: Path) -> None:
    """`graftbench diff` of two results logs: the released seed-noise band of a P1 cell's val_mse
    (stats.compare), where the paper prints one."""
    if not released.is_file():
        return
    from .stats import compare as cmp

    cells = cmp.released_cells(load_released(released)["values"])
    for row in rows:
        cell = dict(part.split("=", 1) for part in row["cell"].split(","))
        band = cells.get((cell.get("backbone"), cell.get("suite"), cell.get("encoder")))
        metric = (row.get("metrics") or {}).get("val_mse")
        if band and metric and cell.get("protocol") == "P1":
            metric["tolerance"] = cmp.BAND * band["std"]
