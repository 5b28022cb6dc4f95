"""A CSV table with a header, read for error messages that name file, line and column.

Shared by the mission CSV reader and the robot-log importer.  Lines are physical lines of
the file (1 is the header); columns are field numbers from 1.  Blank lines are skipped.
Fields may be quoted as the ``csv`` module (RFC 4180) allows.
"""
from __future__ import annotations

import csv
import io
import re
from dataclasses import dataclass

import numpy as np

from cvtplan.messages.errors import InputError, suggest
from cvtplan.missions._files import decode_utf8
from cvtplan.missions.values import show_value

# A plain decimal number: no underscores, hex, "inf" or "nan" (float() would accept those).
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")


@dataclass(frozen=True)
class Table:
    """Header names and data rows, each row with its line number."""

    source: str
    header: tuple[str, ...]
    lines: tuple[int, ...]
    rows: tuple[tuple[str, ...], ...]

    def column(self, name: str) -> int:
        """Index (from 0) of a header name; unknown names suggest near ones."""
        if name not in self.header:
            raise InputError(f"{self.source}:1: no column {name!r}{suggest(name, self.header)}; "
                             f"the header has: {', '.join(self.header)}")
        return self.header.index(name)

    def where(self, row: int, col: int) -> str:
        """``source:line:column`` of a cell (row and col from 0)."""
        return f"{self.source}:{self.lines[row]}:{col + 1}"

    def cell_error(self, row: int, col: int, allowed: str) -> InputError:
        return InputError(f"{self.where(row, col)}: value {show_value(self.rows[row][col])} in column "
                          f"{self.header[col]}: {allowed}")

    def numbers(self, col: int, allowed: str) -> np.ndarray:
        """Column ``col`` as floats; a cell that is not a plain decimal is an error.

        Finite-ness is left to the caller's rule (1e400 parses to inf and fails there).
        """
        out = np.empty(len(self.rows))
        for r, row in enumerate(self.rows):
            cell = row[col].strip()
            if not _NUMBER.fullmatch(cell):
                raise self.cell_error(r, col, allowed)
            out[r] = float(cell)
        return out

    def strings(self, col: int) -> list[str]:
        return [row[col].strip() for row in self.rows]


def read_table(text: str, source: str) -> Table:
    """Parse CSV ``text``: a header line, then rows with as many fields as the header."""
    lines: list[int] = []
    rows: list[tuple[str, ...]] = []
    header: tuple[str, ...] | None = None
    reader = csv.reader(io.StringIO(text, newline=""), strict=True)
    try:
        for fields in reader:
            if not fields or (len(fields) == 1 and not fields[0].strip()):
                continue
            if header is None:
                header = tuple(f.strip() for f in fields)
                _check_header(header, source, reader.line_num)
                continue
            if len(fields) != len(header):
                raise InputError(f"{source}:{reader.line_num}: {len(fields)} values, expected "
                                 f"{len(header)} ({','.join(header)})")
            lines.append(reader.line_num)
            rows.append(tuple(fields))
    except csv.Error as e:
        raise InputError(f"{source}:{reader.line_num}: not valid CSV ({e})") from None
    if header is None:
        raise InputError(f"{source}: empty file: expected a header line")
    return Table(source, header, tuple(lines), tuple(rows))


def _check_header(header: tuple[str, ...], source: str, line: int) -> None:
    for col, name in enumerate(header):
        if not name:
            raise InputError(f"{source}:{line}:{col + 1}: empty column name in the header")
        if header.index(name) != col:
            raise InputError(f"{source}:{line}:{col + 1}: column {name!r} appears twice")


def table_from_bytes(data: bytes, source: str) -> Table:
    return read_table(decode_utf8(data, source), source)
