"""The CVT efficiency table (``cvt.efficiency_table``) read from its CSV file.

The parameters read it when they are made (:class:`cvtplan.parameters.params.CvtParams`,
at load time or when built in Python), so that the physics
(:func:`cvtplan.models.transmission.cvt_efficiency`) and the symbolic NLP built on it only
evaluate the table they are given (:class:`cvtplan.models.transmission.EfficiencyTable`,
its B-spline), never open a file.  The format is the class's docstring; every error names
``file:line:column``.
"""
from __future__ import annotations

import math
import os

import numpy as np

from cvtplan.messages.errors import InputError
from cvtplan.messages.shown import distinct
from cvtplan.models.transmission import TABLE_MIN_ROWS, EfficiencyTable
from cvtplan.runtime.files import decode_utf8, read_bytes


def _table_error(path, line: int, column: int, text: str) -> Exception:
    return InputError(f"{path}:{line}:{column}: {text}")


def read_efficiency_table(path: str | os.PathLike, ratio_min: float, ratio_max: float,
                          min_efficiency: float) -> EfficiencyTable:
    """Read and validate a CVT efficiency table (see :class:`EfficiencyTable`).

    Every error names ``file:line:column``: a missing column, a bad number, a ratio not
    strictly increasing or not > 0, an efficiency outside [0.01, 1], fewer than
    :data:`TABLE_MIN_ROWS` rows, a ratio range that does not cover [ratio_min, ratio_max];
    in a 2-D table a torque < 0, torques not strictly increasing within a ratio's rows, or
    a ratio whose torques differ from the first ratio's.  ``min_efficiency``: the lowest
    efficiency accepted (the floor of ``cvt.efficiency``,
    :data:`cvtplan.parameters.params.MIN_CVT_EFFICIENCY`).
    """
    text = decode_utf8(read_bytes(path, "CVT efficiency table"), str(path))
    rows = [(n, line) for n, line in enumerate(text.splitlines(), start=1)
            if line.strip() and not line.lstrip().startswith("#")]
    if not rows:
        raise _table_error(path, 1, 1, "empty CVT efficiency table: expected a header 'ratio,efficiency'")
    head_line, head = rows[0]
    names = [c.strip().lower() for c in head.split(",")]
    if names == ["ratio", "efficiency"]:
        columns = ("ratio", "efficiency")
    elif names == ["ratio", "input_torque_nm", "efficiency"]:
        columns = ("ratio", "input_torque_Nm", "efficiency")
    else:
        raise _table_error(path, head_line, 1, f"header {head.strip()!r}: expected 'ratio,efficiency' "
                                               "or 'ratio,input_torque_Nm,efficiency'")
    two_d = len(columns) == 3
    parsed = []  # (line, {name: (value, column)})
    for n, line in rows[1:]:
        cells = line.split(",")
        if len(cells) != len(columns):
            raise _table_error(path, n, 1, f"{len(cells)} columns: expected {len(columns)} ({','.join(columns)})")
        col, values = 1, {}
        for name, cell in zip(columns, cells, strict=True):
            at = col + len(cell) - len(cell.lstrip())
            try:
                x = float(cell)
            except ValueError:
                x = math.nan
            if not math.isfinite(x):
                raise _table_error(path, n, at, f"{name} {cell.strip()!r}: must be a finite number")
            values[name] = (x, at)
            col += len(cell) + 1
        r, rc = values["ratio"]
        e, ec = values["efficiency"]
        if r <= 0:
            raise _table_error(path, n, rc, f"ratio {r:g}: must be > 0")
        if not min_efficiency <= e <= 1:   # the floor of cvt.efficiency
            raise _table_error(path, n, ec, f"efficiency {e:g}: must be >= {min_efficiency:g} and <= 1 "
                                            "(below 1 % no motor moves the robot)")
        if two_d and values["input_torque_Nm"][0] < 0:
            t, tc = values["input_torque_Nm"]
            raise _table_error(path, n, tc, f"input_torque_Nm {t:g}: must be >= 0")
        parsed.append((n, values))
    ratios, etas, lines, torques = [], [], [], None
    block: list = []  # the torques of the current ratio's rows
    for n, values in parsed:
        r, rc = values["ratio"]
        new_ratio = not ratios or r != ratios[-1] or not two_d
        if new_ratio and ratios and r <= ratios[-1]:
            shown, previous = distinct(r, ratios[-1], 6)
            raise _table_error(path, n, rc, f"ratio {shown}: must be above the previous row's "
                                            f"{previous} (ratios strictly increasing)")
        if two_d:
            t, tc = values["input_torque_Nm"]
            if new_ratio:
                if ratios and torques is None:
                    torques = list(block)
                if ratios and block != torques:
                    raise _table_error(path, lines[-1], 1, f"ratio {ratios[-1]:g}: torques {block} differ "
                                                           f"from the first ratio's {torques} (a full grid)")
                block = []
                etas.append([])
            elif t <= block[-1]:
                shown, previous = distinct(t, block[-1], 6)
                raise _table_error(path, n, tc, f"input_torque_Nm {shown}: must be above the previous "
                                                f"row's {previous} for ratio {r:g} (strictly increasing)")
            block.append(t)
            etas[-1].append(values["efficiency"][0])
        else:
            etas.append(values["efficiency"][0])
        if new_ratio:
            ratios.append(r), lines.append(n)
        else:
            lines[-1] = n
    if two_d and ratios:
        if torques is None:
            torques = list(block)
        if block != torques:
            raise _table_error(path, lines[-1], 1, f"ratio {ratios[-1]:g}: torques {block} differ "
                                                   f"from the first ratio's {torques} (a full grid)")
        if len(torques) < TABLE_MIN_ROWS:
            raise _table_error(path, parsed[0][0], 1, f"{len(torques)} torques per ratio: the smooth "
                                                      f"(cubic B-spline) interpolation needs at least {TABLE_MIN_ROWS}")
    if len(ratios) < TABLE_MIN_ROWS:
        raise _table_error(path, rows[-1][0], 1, f"{len(ratios)} {'ratios' if two_d else 'rows'}: the smooth "
                                                 f"(cubic B-spline) interpolation needs at least {TABLE_MIN_ROWS}")
    if ratios[0] > ratio_min * (1 + 1e-12):
        raise _table_error(path, parsed[0][0], 1, f"ratio {ratios[0]:g}: the table must cover "
                                                  f"cvt.ratio_min = {ratio_min:g} (start at or below it)")
    if ratios[-1] < ratio_max * (1 - 1e-12):
        raise _table_error(path, parsed[-1][0], 1, f"ratio {ratios[-1]:g}: the table must cover "
                                                   f"cvt.ratio_max = {ratio_max:g} (end at or above it)")
    return EfficiencyTable(str(path), ratios, np.array(etas), lines, torques)


_TABLES: dict = {}


def efficiency_table(path: str | os.PathLike, ratio_min: float, ratio_max: float,
                     min_efficiency: float) -> EfficiencyTable:
    """:func:`read_efficiency_table`, cached by path, file size and modification time."""
    try:
        st = os.stat(path)
    except OSError:  # read_efficiency_table names the file and the reason
        return read_efficiency_table(path, ratio_min, ratio_max, min_efficiency)
    key = (str(path), st.st_size, st.st_mtime_ns, ratio_min, ratio_max, min_efficiency)
    table = _TABLES.get(key)
    if table is None:
        if len(_TABLES) > 32:
            _TABLES.clear()
        table = _TABLES[key] = read_efficiency_table(path, ratio_min, ratio_max, min_efficiency)
    return table
