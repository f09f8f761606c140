"""What every `handover` subcommand shares: the one-line error type, plurals, progress lines, number lists."""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

__all__ = ["CliError", "check_intent_distance", "float_list", "plural", "progress_printer", "report_files"]


class CliError(Exception):
    """A user-facing error: printed as one line, exit status 2."""


def plural(n: int, word: str, words: str | None = None) -> str:
    """ "1 row", "2 rows" (`words` for an irregular plural)."""
    return f"{n} {word if n == 1 else (words or word + 's')}"


def progress_printer(args: argparse.Namespace) -> Callable[[str], None] | None:
    return (lambda line: print(line, file=sys.stderr)) if args.verbose else None


def report_files(paths: Sequence[Path], started: float) -> None:
    for path in paths:
        print(f"  {path}")
    print(f"done in {time.perf_counter() - started:.1f} s")


def check_intent_distance(value: float) -> float:
    if not 0.0 < value < 10.0:
        raise CliError(f"--intent-distance: expected metres between 0 and 10, got {value}")
    return value


def float_list(text: str) -> tuple[float, ...]:
    """Comma-separated numbers, e.g. '-60,-40,0,30' (argparse type)."""
    try:
        values = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None
    if not values:
        raise argparse.ArgumentTypeError("expected at least one number")
    return values
