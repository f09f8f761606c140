"""Result tables of the experiments: summary statistics, CSV and Markdown text, atomic file output.

Every experiment (`estimators.experiments.accuracy`, `..._generalization`, `..._response`) and
the benchmark write their results as one CSV (long format: one row per measured quantity),
one Markdown file (the human-readable tables) and one PNG (`estimators.evaluation.plots`) into an
output folder. Numbers are written with a fixed number of digits, so the same inputs and
seed give byte-identical files.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from estimators.io.files import atomic_write_bytes, atomic_write_text

Cell = str | int | float | None


@dataclass(frozen=True)
class Summary:
    """Median and quartiles of a sample, NaN entries ignored.

    Attributes:
        median, q25, q75: statistics of the values that are not NaN (inf counts as a value);
            NaN when there are none.
        n: number of values that are not NaN.
    """

    median: float
    q25: float
    q75: float
    n: int


def summarize(values: np.ndarray | Sequence[float]) -> Summary:
    """Median and quartiles of the non-NaN entries of `values` (any shape, flattened)."""
    v = np.asarray(values, dtype=float).ravel()
    v = v[~np.isnan(v)]
    if v.size == 0:
        return Summary(math.nan, math.nan, math.nan, 0)
    q25, median, q75 = np.percentile(v, [25.0, 50.0, 75.0])
    return Summary(float(median), float(q25), float(q75), int(v.size))


def summarize_columns(values: np.ndarray) -> list[Summary]:
    """`summarize` of every column of a (n_samples, n_columns) array."""
    return [summarize(values[:, j]) for j in range(values.shape[1])]


def format_number(value: Cell, digits: int = 4) -> str:
    """A cell as text: floats with `digits` decimals, NaN and None as empty, inf as 'inf'."""
    if value is None:
        return ""
    if isinstance(value, float | np.floating):
        v = float(value)
        if math.isnan(v):
            return ""
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return f"{v:.{digits}f}"
    return str(value)


@dataclass(frozen=True)
class Table:
    """A rectangular table of cells with named columns.

    Attributes:
        columns: column names.
        rows: one tuple of cells per row, each as long as `columns`.
    """

    columns: tuple[str, ...]
    rows: tuple[tuple[Cell, ...], ...]

    def __post_init__(self) -> None:
        for i, row in enumerate(self.rows):
            if len(row) != len(self.columns):
                raise ValueError(f"rows[{i}]: expected {len(self.columns)} cells like columns, got {len(row)}")

    def to_csv(self, digits: int = 4) -> str:
        """CSV text with a header row (cells with commas or quotes are quoted)."""
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(self.columns)
        writer.writerows([format_number(c, digits) for c in row] for row in self.rows)
        return buf.getvalue()

    def to_markdown(self, digits: int = 3) -> str:
        """A GitHub Markdown table."""
        head = "| " + " | ".join(self.columns) + " |"
        sep = "|" + "---|" * len(self.columns)
        body = ["| " + " | ".join(format_number(c, digits) or "—" for c in row) + " |" for row in self.rows]
        return "\n".join([head, sep, *body])


def write_text(path: Path, text: str) -> Path:
    """Write text atomically; returns the path."""
    atomic_write_text(path, text)
    return path


def write_bytes(path: Path, data: bytes) -> Path:
    """Write bytes through a temporary file in the same folder and a rename; returns the path."""
    atomic_write_bytes(path, data)
    return path


def check_out_dir(out: str | Path) -> Path:
    """The output folder, created if missing.

    Raises:
        ValueError: when `out` exists and is not a folder, or cannot be created.
    """
    path = Path(out)
    if path.exists() and not path.is_dir():
        raise ValueError(f"{path}: exists and is not a folder (expected an output folder)")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ValueError(f"{path}: cannot create the output folder ({err.strerror})") from None
    return path


def markdown_document(title: str, sections: Sequence[tuple[str, str]], notes: Sequence[str] = ()) -> str:
    """A Markdown document: a title, then (heading, body) sections, then notes as a list."""
    buf = io.StringIO()
    buf.write(f"# {title}\n")
    for heading, body in sections:
        buf.write(f"\n## {heading}\n\n{body.rstrip()}\n")
    if notes:
        buf.write("\n" + "\n".join(f"- {n}" for n in notes) + "\n")
    return buf.getvalue()


def error_summary_table(errors: Mapping[str, np.ndarray], fractions: Sequence[float], estimates: Sequence[str]) -> Table:
    """Long format of per-reach errors: estimate, fraction, median, q25, q75, n.

    Args:
        errors: estimate -> shape (n_reaches, len(fractions)) (m), NaN where undefined.
    """
    rows: list[tuple[Cell, ...]] = []
    for est in estimates:
        for j, f in enumerate(fractions):
            s = summarize(errors[est][:, j])
            rows.append((est, f"{f:.2f}", s.median, s.q25, s.q75, s.n))
    return Table(("estimate", "fraction_observed", "median_m", "q25_m", "q75_m", "n"), tuple(rows))


def quartiles_markdown(errors: Mapping[str, np.ndarray], fractions: Sequence[float], labels: Mapping[str, str]) -> str:
    """Medians with quartiles in brackets: one row per estimate of `labels` (shown by its label),
    one column per fraction; errors as in `error_summary_table`."""
    head = "| estimate | " + " | ".join(f"{round(f * 100)}%" for f in fractions) + " |"
    sep = "|---|" + "---|" * len(fractions)
    rows = []
    for est, label in labels.items():
        summaries = [summarize(errors[est][:, j]) for j in range(len(fractions))]
        cells = [f"{s.median:.3f} [{s.q25:.3f}–{s.q75:.3f}]" if s.n else "—" for s in summaries]
        rows.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join([head, sep, *rows])


__all__ = [
    "Cell",
    "Summary",
    "Table",
    "check_out_dir",
    "error_summary_table",
    "format_number",
    "markdown_document",
    "quartiles_markdown",
    "summarize",
    "summarize_columns",
    "write_bytes",
    "write_text",
]
