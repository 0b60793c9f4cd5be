"""A run's log as one CSV (``smc-pin export``)."""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Any

import numpy as np

from smc_pin.files import write_text_atomic


def log_to_csv(log: dict[str, Any], joint_names: list[str], path: Path) -> Path:
    """The logged signals of a run as one CSV, a row per control sample: ``t`` and each signal
    per joint (``q[joint]``, ...) or per estimate channel (``p_hat[m_p]``, ``p_hat[d1]``, ...)."""
    n_rows = len(log["t"])
    columns: dict[str, Any] = {"t": log["t"]}
    for key, arr in log.items():
        arr = np.asarray(arr)
        if key == "t" or arr.shape[:1] != (n_rows,):
            continue
        if arr.ndim == 1:
            columns[key] = arr
        else:
            labels: list[str]
            if key.startswith("p_"):  # the estimate's channels [m_p, d1, ...]
                labels = ["m_p", *(f"d{i}" for i in range(1, arr.shape[1]))]
            elif arr.shape[1] == len(joint_names):
                labels = list(joint_names)
            else:
                labels = [str(j) for j in range(arr.shape[1])]
            for j, label in enumerate(labels):
                columns[f"{key}[{label}]"] = arr[:, j]
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(columns)
    data = np.column_stack([np.asarray(v, dtype=float) for v in columns.values()])
    writer.writerows(data.tolist())
    return write_text_atomic(path, buf.getvalue())
