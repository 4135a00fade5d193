"""One error type for every bad input the engine reads: it names the file, the field and the fix."""
from __future__ import annotations


class GraftbenchError(Exception):
    """Base class: the CLI prints these as one line and exits non-zero, without a traceback."""

    def __reduce__(self):  # survive the trip back from a worker process (local workers, SLURM)
        return type(self), getattr(self, "_args", self.args)


class ConfigError(GraftbenchError):
    def __init__(self, file: str, field: str, problem: str, fix: str = ""):
        self.file, self.field, self.problem, self.fix = str(file), field, problem, fix
        self._args = (file, field, problem, fix)
        msg = f"{self.file}: {field}: {problem}" if field else f"{self.file}: {problem}"
        super().__init__(msg + (f" (fix: {fix})" if fix else ""))


class StageFailed(GraftbenchError):
    def __init__(self, node: str, reason: str):
        self.node = node
        self._args = (node, reason)
        super().__init__(f"stage {node} failed: {reason}")


class FreezeViolation(GraftbenchError):
    """A matrix cell outside the pre-registered freeze list, run without --exploratory."""
