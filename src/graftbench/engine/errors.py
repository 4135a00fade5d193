"""The one exception family of graftbench: every failure a user can cause or meet is a
GraftbenchError, printed by the command line as one line (file, field or cell, and the fix) with
the exit code of its class, never as a traceback.

Exit codes: 1 a stage failed or a check did not pass, 2 bad input (a file, field, flag or
value), 3 a matrix cell outside freeze.yaml, 4 the store cannot be used (unreadable format, disk
full, permissions), 130 interrupted (Ctrl-C).
"""

from __future__ import annotations


class GraftbenchError(Exception):
    """Base class: the CLI prints these as one line and exits with `exit_code`."""

    exit_code = 1

    def __reduce__(self):  # survive the trip back from a worker process (local workers, SLURM)
        return type(self), getattr(self, "_args", self.args)


class ConfigError(GraftbenchError):
    """Bad input: a file, a field of it, a flag or a value."""

    exit_code = 2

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

    exit_code = 3


class StoreError(GraftbenchError):
    """The artifact store cannot be used: another manifest format, a full disk, no permission."""

    exit_code = 4

    def __init__(self, where: str, problem: str, fix: str = ""):
        self._args = (where, problem, fix)
        super().__init__(f"{where}: {problem}" + (f" (fix: {fix})" if fix else ""))


class Interrupted(GraftbenchError):
    """Ctrl-C (or SIGTERM) while a node was running: nothing of that node was published."""

    exit_code = 130

    def __init__(self, node: str, detail: str = ""):
        self.node = node
        self._args = (node, detail)
        super().__init__(
            f"interrupted during {node}: nothing of it was published{detail}; "
            f"`graftbench run` again resumes (a train cell from its last checkpoint)"
        )
