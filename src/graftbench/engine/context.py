"""What a stage function receives: its resolved parameters, its inputs and a folder to write into."""
from __future__ import annotations

import dataclasses
import sys
from pathlib import Path
from typing import Any, Iterable, TypeVar

from .config import get_path
from .errors import ConfigError

T = TypeVar("T")


@dataclasses.dataclass
class StageContext:
    stage: str
    cell: dict | None              # the matrix cell ({"backbone": "smolvla", ...}) or None
    cell_id: str | None
    params: dict[str, Any]         # resolved profile values, by the dotted keys pipeline.yaml lists
    inputs: dict[str, Any]         # upstream stage -> its output folder, or {cell_id: folder} for a matrix
    input_cells: dict[str, dict]   # upstream matrix stage -> {cell_id: cell}
    out: Path                      # write results here; published only if the stage returns
    profile: str
    profile_path: Path
    root: Path                     # the repository root (pipeline.yaml's folder)
    exploratory: bool
    freeze: dict
    stamp: dict                    # commit, tag, freeze digest...: for records the stage writes itself
    scratch: Path | None = None    # survives a killed attempt (checkpoints); deleted once published

    def p(self, key: str, expected: type | tuple[type, ...] | None = None) -> Any:
        """A profile value by dotted key, which must lie under one of the stage's declared params."""
        for declared, value in self.params.items():
            if key == declared:
                found = value
                break
            if key.startswith(declared + "."):
                found = get_path(value, key[len(declared) + 1:], self.profile_path, key)
                break
        else:
            raise ConfigError("pipeline.yaml", f"stages.{self.stage}.params",
                              f"stage reads '{key}' but does not declare it", f"add '{key}' to its params")
        if expected is not None and (not isinstance(found, expected) or
                                     (isinstance(found, bool) and bool not in _as_tuple(expected))):
            names = "/".join(t.__name__ for t in _as_tuple(expected))
            raise ConfigError(self.profile_path, key, f"must be {names}, got {type(found).__name__} {found!r}")
        return found

    def progress(self, iterable: Iterable[T], desc: str, total: int | None = None) -> Iterable[T]:
        from tqdm import tqdm
        return tqdm(iterable, desc=f"{self.stage} {desc}", total=total, leave=False,
                    disable=not sys.stderr.isatty())

    def log(self, message: str) -> None:
        print(f"  [{self.stage}{'/' + self.cell_id if self.cell_id else ''}] {message}", file=sys.stderr, flush=True)


def _as_tuple(t):
    return t if isinstance(t, tuple) else (t,)
