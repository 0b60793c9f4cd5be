"""Writing result files whole or not at all."""

from __future__ import annotations

import csv
import io
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any


def write_atomic(path: Path, write: Callable[[IO[bytes]], None]) -> Path:
    """Call ``write`` on a temporary file beside ``path``, then rename it to ``path``.

    A reader never sees a half-written file; on error the temporary file is removed and any
    earlier ``path`` is left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; results are ordinary files
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_text_atomic(path: Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` whole or not at all."""
    return write_atomic(path, lambda fh: fh.write(text.encode("utf-8")))


def write_rows_csv(path: Path, rows: list[dict[str, Any]]) -> Path:
    """A CSV of dict rows; the columns are every key, in first-seen order (blank where missing)."""
    fields: list[str] = []
    for row in rows:
        fields += [k for k in row if k not in fields]
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=fields, restval="")
    writer.writeheader()
    writer.writerows(rows)
    return write_text_atomic(path, buf.getvalue())


def log_to_csv(log: dict[str, Any], joint_names: list[str], path: Path) -> Path:
    """The logged signals of a run as one CSV, a row per control sample: ``t`` and each signal
    per joint (``q[joint]``, ...) or per estimate channel (``p_hat[m_p]``, ``p_hat[d1]``, ...)."""
    import numpy as np

    n_rows = len(log["t"])
    columns: dict[str, Any] = {"t": log["t"]}
    for key, arr in log.items():
        arr = np.asarray(arr)
        if key == "t" or arr.shape[:1] != (n_rows,):
            continue
        if arr.ndim == 1:
            columns[key] = arr
        else:
            if key.startswith("p_"):  # the estimate's channels [m_p, d1, ...]
                labels = ["m_p", *(f"d{i}" for i in range(1, arr.shape[1]))]
            else:
                labels = joint_names if arr.shape[1] == len(joint_names) else range(arr.shape[1])
            for j, label in enumerate(labels):
                columns[f"{key}[{label}]"] = arr[:, j]
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(columns)
    data = np.column_stack([np.asarray(v, dtype=float) for v in columns.values()])
    writer.writerows(data.tolist())
    return write_text_atomic(path, buf.getvalue())
