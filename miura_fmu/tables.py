"""The package's one CSV writer and reader: tidy tables, one row a record, a header of column names.

Writing (`write_csv`, `CsvAppender` for rows that arrive one at a time, `replace_rows` for the rows
of one kind in a file that other writers share): each cell by `format_value`, so that floats
round-trip exactly (``repr``) unless a number of significant digits is asked for (the paper
studies' CSVs use 7 to stay small); booleans as ``True``/``False``; None as an empty cell.
Reading (`read_csv`): rows as dicts of text, or with the values parsed back (`parse_row`): the
boolean columns of `BOOL_COLUMNS` as bool, the counts of `INT_COLUMNS` as int, the text
columns of `TEXT_COLUMNS` as text, every other cell as a float where it is one, else as text.
"""
from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np

#: columns read back as bool
BOOL_COLUMNS = frozenset({"settled", "fold_through", "bistable"})
#: columns read back as int
INT_COLUMNS = frozenset({"N", "status_code", "rhs_evaluations", "steps"})
#: columns read back as text even where they look like a number
TEXT_COLUMNS = frozenset({"status", "message", "warnings"})


def format_value(v: Any, digits: int | None = None) -> str:
    """One cell: floats by ``repr`` (exact) or with `digits` significant digits, ints and bools as written."""
    if isinstance(v, (bool, np.bool_)):
        return str(bool(v))
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        v = float(v)
        return repr(v) if digits is None or not math.isfinite(v) else f"{v:.{digits}g}"
    return "" if v is None else str(v)


def _cells(row: Mapping | Sequence, columns: Sequence[str], digits: int | None) -> list[str]:
    values = [row.get(c) for c in columns] if isinstance(row, Mapping) else list(row)
    if len(values) != len(columns):
        raise ValueError(f"a row has {len(values)} values for {len(columns)} columns ({', '.join(columns)})")
    return [format_value(v, digits) for v in values]


def write_csv(path: str | Path, rows: Iterable[Mapping | Sequence], columns: Sequence[str], *,
              digits: int | None = None) -> Path:
    """Write `rows` (mappings looked up by column, or sequences in column order) under a header of `columns`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(columns)
        for r in rows:
            w.writerow(_cells(r, columns, digits))
    return path


class CsvAppender:
    """Rows appended to a CSV file one at a time, each flushed (a killed run keeps every finished row).

    The header is written first if the file is new or empty. Use as a context manager."""

    def __init__(self, path: str | Path, columns: Sequence[str], *, digits: int | None = None):
        self.path, self.columns, self.digits = Path(path), list(columns), digits
        new = not self.path.exists() or self.path.stat().st_size == 0
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = open(self.path, "a", newline="")
        self._writer = csv.writer(self._fh)
        if new:
            self._write(self.columns)

    def _write(self, cells: list[str]) -> None:
        self._writer.writerow(cells)
        self._fh.flush()

    def append(self, row: Mapping | Sequence) -> None:
        self._write(_cells(row, self.columns, self.digits))

    def close(self) -> None:
        self._fh.close()

    def __enter__(self) -> "CsvAppender":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def read_records(source: str | Path | Iterable[str], *, comments: bool = False) -> list[list[str]]:
    """The rows of a CSV file (or of its lines) as lists of text, header first; with `comments`,
    blank rows and rows whose first cell starts with ``#`` are left out."""
    if isinstance(source, (str, Path)):
        with open(source, newline="") as fh:
            rows = list(csv.reader(fh))
    else:
        rows = list(csv.reader(source))
    if comments:
        rows = [r for r in rows if r and any(c.strip() for c in r) and not r[0].lstrip().startswith("#")]
    return rows


def parse_cell(column: str, text: str) -> Any:
    """One cell's value back from its text (see the module docstring)."""
    if column in BOOL_COLUMNS:
        return text == "True"
    if column in TEXT_COLUMNS:
        return text
    if column in INT_COLUMNS:
        try:
            return int(float(text))
        except ValueError:
            return text
    try:
        return float(text)
    except ValueError:
        return text


def parse_row(row: Mapping[str, str]) -> dict:
    """A row of text (as `read_csv(..., parse=False)` gives it) with its values parsed."""
    return {k: parse_cell(k, v) for k, v in row.items()}


def column(rows: Sequence[Mapping], key: str, scale: float = 1.0) -> np.ndarray:
    """The values of one column of `rows` as floats (NaN where missing or empty), times `scale`."""
    return np.array([float(r[key]) if r.get(key) not in (None, "") else np.nan for r in rows]) * scale


def read_csv(path: str | Path, *, parse: bool = True) -> list[dict]:
    """The rows of a CSV file as dicts keyed by the header: values parsed (`parse_row`) or as text."""
    records = read_records(path)
    if not records:
        return []
    header = records[0]
    rows = [dict(zip(header, r + [""] * (len(header) - len(r)))) for r in records[1:] if r]
    return [parse_row(r) for r in rows] if parse else rows


def replace_rows(path: str | Path, rows: Iterable[Mapping | Sequence], columns: Sequence[str], *,
                 replaces: Callable[[dict], bool], first: bool = False, digits: int | None = None) -> Path:
    """Rewrite the CSV file at `path` with `rows` in place of the rows of one kind: an old row (a dict of
    text, as `read_csv(..., parse=False)` gives it) for which `replaces(row)` is true is dropped, every
    other old row is kept as it was written, before the new rows (after them with `first`). A missing
    file is an empty one; the header is `columns`."""
    path = Path(path)
    kept = [r for r in (read_csv(path, parse=False) if path.exists() else []) if not replaces(r)]
    rows = list(rows)
    return write_csv(path, rows + kept if first else kept + rows, columns, digits=digits)


__all__ = ["write_csv", "CsvAppender", "replace_rows", "read_csv", "read_records", "parse_row", "parse_cell", "format_value", "column",
           "BOOL_COLUMNS", "INT_COLUMNS", "TEXT_COLUMNS"]
