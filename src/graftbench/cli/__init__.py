"""The `graftbench` command line. Kept free of heavy imports so that a no-op run is instant.

parser.py declares the verbs and options, commands.py does what each verb says; here is the one
place a failure becomes one line and an exit code (docs/errors.md).
"""

from __future__ import annotations

import errno
import os
import sys
import warnings

from ..engine.errors import GraftbenchError
from ..engine.overrides import parse_sets
from .parser import build_parser

__all__ = ["build_parser", "main", "parse_sets"]


def _say(message: str, code: int) -> int:
    """The one line a failure prints (a multi-line message is joined)."""
    lines = [line.strip() for line in str(message).splitlines() if line.strip()]
    print("graftbench: " + "; ".join(lines), file=sys.stderr)
    return code


_OS_FIXES = {
    errno.ENOSPC: "free space or point --store elsewhere",
    errno.EDQUOT: "free space or point --store elsewhere",
    errno.EACCES: "make it writable, or point --store / --results elsewhere",
    errno.EPERM: "make it writable, or point --store / --results elsewhere",
    errno.EROFS: "the filesystem is read-only: point --store / --results elsewhere",
}


def main(argv: list[str] | None = None) -> int:
    """Every failure is one line on stderr and the exit code of its class (docs/errors.md);
    argparse's own usage errors keep argparse's message and exit code 2."""
    # peft warns at import that transformers < 5.6 is deprecated: lerobot 0.6.1 pins the
    # transformers it works with, so the warning is not the user's business (every worker inherits this)
    os.environ.setdefault("PYTHONWARNINGS", "ignore::FutureWarning:peft.import_utils")
    warnings.filterwarnings("ignore", category=FutureWarning, module="peft.import_utils")
    args = build_parser().parse_args(argv)
    try:
        args.overrides = parse_sets(getattr(args, "set", None))
        return args.func(args)
    except GraftbenchError as exc:
        return _say(str(exc), exc.exit_code)
    except KeyboardInterrupt:
        return _say("interrupted (Ctrl-C); what had finished is kept; run the command again to resume", 130)
    except BrokenPipeError:  # `graftbench status | head`: the reader left; not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except OSError as exc:
        where = exc.filename or "a file being written"
        if exc.filename2:
            where = f"{where} -> {exc.filename2}"
        fix = _OS_FIXES.get(exc.errno, "check the path and its filesystem, or point --store elsewhere")
        return _say(f"{where}: {exc.strerror or exc} (fix: {fix})", 4)
