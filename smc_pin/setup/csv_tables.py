"""CSV tables of numbers with a header (a robot's log, a trajectory from another planner), read
with every bad row and column named: what ``calibrate --from-log``, ``identify`` and
``reference.file`` share."""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from smc_pin.dynamics.interface import Array
from smc_pin.errors import ConfigError


def read_table(path: Path, where: str, comments: bool = False) -> tuple[list[str], Array]:
    """(header, rows × columns of float64) of a CSV; ``comments``: lines starting with ``#``
    skipped. A row of the wrong length or a field that is not a number is named by its row
    and line; ``where`` starts each message."""
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            lines = (line for line in fh if not (comments and line.startswith("#")))
            reader = csv.reader(lines)
            head = [h.strip() for h in next(reader, [])]
            rows = list(reader)
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{where}: {exc}") from None
    if len(rows) < 2:
        raise ConfigError(f"{where}: a header and at least two rows are needed")
    try:
        return head, np.array(rows, dtype=np.float64)
    except ValueError:
        pass
    for k, row in enumerate(rows):  # the first bad row, named
        if len(row) != len(head):
            raise ConfigError(f"{where}: row {k + 1} (line {k + 2}) has {len(row)} fields, the "
                              f"header {len(head)}")  # fmt: skip
        for h, x in zip(head, row, strict=True):
            try:
                float(x)
            except ValueError:
                raise ConfigError(f"{where}: row {k + 1} (line {k + 2}), column {h}: {x!r} is "
                                  "not a number") from None  # fmt: skip
    raise ConfigError(f"{where}: not a table of numbers")  # pragma: no cover - numpy's own


def check_joint_columns(
    head: Sequence[str], prefixes: Sequence[str], joint_names: Sequence[str], where: str
) -> None:
    """Every column ``t`` or ``<prefix>_<joint>`` of a joint the robot has (named otherwise)."""
    if "t" not in head:
        raise ConfigError(f"{where}: no column t; the header is {', '.join(head[:8])}")
    kinds = ", ".join(f"{p}_<joint>" for p in prefixes[:-1]) + f" or {prefixes[-1]}_<joint>"
    for h in head:
        prefix, _, joint = h.partition("_")
        if h != "t" and (prefix not in prefixes or joint not in joint_names):
            why = (f"the robot has no joint {joint!r}" if prefix in prefixes
                   else f"not t, {kinds}")  # fmt: skip
            raise ConfigError(
                f"{where}: column {h!r}: {why} (its joints: {', '.join(joint_names)})"
            )
