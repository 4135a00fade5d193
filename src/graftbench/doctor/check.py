"""One line of the doctor's report (`Check`) and the units its lines print sizes in."""

from __future__ import annotations

import dataclasses
from pathlib import Path

GB = 1e9  # the paper prints decimal gigabytes


@dataclasses.dataclass
class Check:
    name: str
    status: str  # "ok", "fail" or "skip" (not checked here, and why)
    detail: str
    fix: str = ""

    @property
    def failed(self) -> bool:
        return self.status == "fail"

    def line(self) -> str:
        mark = {"ok": "ok", "fail": "FAIL", "skip": "--"}[self.status]
        return f"{mark:<4}  {self.name:<10}  {self.detail}" + (f" (fix: {self.fix})" if self.fix else "")

    def sentence(self) -> str:
        return f"{self.name}: {self.detail}" + (f" (fix: {self.fix})" if self.fix else "")


def fmt_gb(n: float) -> str:
    return f"{n / GB:.1f} GB"


def shown_path(path: Path) -> Path:
    """`path` relative to the working directory where it lies under it, as a line prints it."""
    try:
        return Path(path).resolve().relative_to(Path.cwd().resolve())
    except ValueError:
        return Path(path)
