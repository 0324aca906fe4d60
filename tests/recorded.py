"""Comparing a flight with its recording: what holds on every CPU, and what holds only on one.

A recording (``tests/data/*.json``) was made on one machine. Its outcomes, step counts and
rates (success, collision, …) are a law of the code and are compared exactly, floats of them too
(a mean of integer counts is the same bits on any CPU). Its floats are not: a float
policy's actions differ in their last bits between CPUs' matrix kernels (AVX2 against AVX-512),
and a closed loop of a few hundred control steps grows that to about 1e-4 of a path length
(5e-4 of a final distance, measured on an AMD EPYC with AVX-512 against the recording's CPU).
Floats are compared to :data:`FLOAT_TOLERANCE`, 20 times that. Determinism on one machine is
checked bit for bit by the tests that fly twice, never against a recording.
"""

from __future__ import annotations

import math
import re

FLOAT_TOLERANCE = 1e-2
"""Relative tolerance of a recorded float (with :data:`FLOAT_FLOOR` absolute, for values near 0)."""
FLOAT_FLOOR = 1e-3
"""Absolute tolerance of a recorded float: a trajectory's coordinates are stored to 4 decimals."""
_NUMBER = re.compile(r"-?\d+(?:\.(\d+))?")
_EXACT_KEY = re.compile(r".*(_rate|steps)")  # counts and their ratios: success_rate, mean_steps, …


def record_mismatches(actual, recorded, where: str = "", exact: bool = False) -> list[str]:
    """Where ``actual`` departs from ``recorded`` (nested dicts and lists of JSON values): keys,
    lengths, strings, booleans, integers and the values of counting keys (``*_rate``, ``*steps``)
    exactly, other floats to :data:`FLOAT_TOLERANCE` (every float exactly where ``exact``)."""
    if isinstance(recorded, dict):
        if not isinstance(actual, dict) or set(actual) != set(recorded):
            return [f"{where or 'record'}: keys {sorted(actual) if isinstance(actual, dict) else actual!r}, recorded {sorted(recorded)}"]
        return [m for key in recorded for m in record_mismatches(actual[key], recorded[key], f"{where}.{key}",
                                                                 exact=bool(_EXACT_KEY.fullmatch(key)))]
    if isinstance(recorded, list):
        if not isinstance(actual, list) or len(actual) != len(recorded):
            return [f"{where}: {actual!r}, recorded a list of {len(recorded)}"]
        return [m for i, (a, r) in enumerate(zip(actual, recorded)) for m in record_mismatches(a, r, f"{where}[{i}]", exact)]
    if not exact and isinstance(recorded, float) and isinstance(actual, float):
        close = math.isclose(actual, recorded, rel_tol=FLOAT_TOLERANCE, abs_tol=FLOAT_FLOOR)
        return [] if close else [f"{where}: {actual!r}, recorded {recorded!r}"]
    if type(actual) is not type(recorded) or actual != recorded:
        return [f"{where}: {actual!r}, recorded {recorded!r}"]
    return []


def table_mismatches(actual: list[str], recorded: list[str], exact_columns: tuple[int, ...]) -> list[str]:
    """Where a printed markdown table departs from its recording: the ``exact_columns`` (0-based,
    success rates) and every text cell exactly; another number may differ by one unit in its last
    printed digit, as a recorded float within :data:`FLOAT_TOLERANCE` may round to its neighbour."""
    if len(actual) != len(recorded):
        return [f"{len(actual)} rows, recorded {len(recorded)}"]
    mismatches = []
    for row, (line, before) in enumerate(zip(actual, recorded)):
        cells, recorded_cells = line.strip("|").split("|"), before.strip("|").split("|")
        if len(cells) != len(recorded_cells):
            mismatches.append(f"row {row}: {line!r}, recorded {before!r}")
            continue
        for column, (cell, recorded_cell) in enumerate(zip(cells, recorded_cells)):
            cell, recorded_cell = cell.strip(), recorded_cell.strip()
            number = _NUMBER.fullmatch(recorded_cell)
            if cell == recorded_cell:
                continue
            if number and column not in exact_columns and _NUMBER.fullmatch(cell):
                unit = 10.0 ** -len(number.group(1) or "")
                if abs(float(cell) - float(recorded_cell)) <= unit * 1.5:
                    continue
            mismatches.append(f"row {row} column {column}: {cell!r}, recorded {recorded_cell!r}")
    return mismatches


def assert_matches_record(actual, recorded) -> None:
    """:func:`record_mismatches` as an assertion that lists the first ten."""
    mismatches = record_mismatches(actual, recorded)
    assert not mismatches, "departs from its recording:\n" + "\n".join(mismatches[:10])


def assert_table_matches_record(actual: list[str], recorded: list[str], exact_columns: tuple[int, ...]) -> None:
    """:func:`table_mismatches` as an assertion that lists the first ten."""
    mismatches = table_mismatches(actual, recorded, exact_columns)
    assert not mismatches, "the table departs from its recording:\n" + "\n".join(mismatches[:10])
