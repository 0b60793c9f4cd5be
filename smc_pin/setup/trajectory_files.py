"""``reference.file``: a trajectory from another planner, read into a
:class:`~smc_pin.sim.trajectory.SampledReference`.

A CSV: a header with ``t`` (s) and ``q_<joint>`` (rad) for every joint of the robot, optionally
``dq_<joint>`` and ``ddq_<joint>`` for all of them; one row per sample, at any rate. Or a run's
``log.npz``: its reference (``t``, ``q_ref``, ``dq_ref``, ``ddq_ref``), the joints those of the
``summary.json`` beside it when there is one. Joints are matched by name; every bad row or
column is named.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from smc_pin.dynamics.interface import Array
from smc_pin.errors import ConfigError
from smc_pin.setup.csv_tables import check_joint_columns, read_table


def read_trajectory(path: Path, joint_names: list[str]) -> tuple[Array, Array, Array | None,
                                                                  Array | None]:  # fmt: skip
    """(t, q, dq or None, ddq or None) of a trajectory file, joints in ``joint_names``' order."""
    where = f"reference.file: {path}"
    if not path.is_file():
        raise ConfigError(f"{where}: no such file")
    if path.suffix == ".npz":
        return _npz(path, joint_names, where)
    head, data = read_table(path, where, comments=True)
    check_joint_columns(head, ("q", "dq", "ddq"), joint_names, where)
    missing = [f"q_{j}" for j in joint_names if f"q_{j}" not in head]
    if missing:
        raise ConfigError(f"{where}: missing {', '.join(missing)} (every joint needs its q_)")
    bad = ~np.isfinite(data)
    if bad.any():
        k, c = (int(x) for x in np.argwhere(bad)[0])
        raise ConfigError(f"{where}: row {k + 1}, column {head[c]}: not a finite number")
    col = {h: data[:, i] for i, h in enumerate(head)}
    out = [
        np.column_stack([col[f"{p}_{j}"] for j in joint_names])
        if all(f"{p}_{j}" in col for j in joint_names) else None
        for p in ("q", "dq", "ddq")
    ]  # fmt: skip
    for p in ("dq", "ddq"):
        some = [h for h in head if h.startswith(p + "_")]
        if some and len(some) != len(joint_names):
            raise ConfigError(f"{where}: {p}_ columns for some joints only ({', '.join(some)})")
    if out[1] is None and out[2] is not None:
        raise ConfigError(f"{where}: ddq_ columns without dq_ columns")
    t = col["t"]
    _check_time(t, where)
    assert out[0] is not None
    return t, out[0], out[1], out[2]


def _check_time(t: Array, where: str) -> None:
    if t.size < 2:
        raise ConfigError(f"{where}: at least two rows are needed")
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        what = "repeats" if t[k] == t[k - 1] else "comes before"
        raise ConfigError(f"{where}: row {k + 1}: t = {t[k]:.9g} s {what} the row before's "
                          f"({t[k - 1]:.9g} s); time must increase")  # fmt: skip


def _npz(path: Path, joint_names: list[str], where: str) -> tuple[Array, Array, Array, Array]:
    try:
        with np.load(path) as data:
            log = {k: data[k] for k in data.files}
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{where}: {exc}") from None
    if not all(k in log for k in ("t", "q_ref", "dq_ref", "ddq_ref")):
        raise ConfigError(f"{where}: not a run's log.npz (t, q_ref, dq_ref, ddq_ref)")
    names = joint_names
    summary = path.parent / "summary.json"
    if summary.is_file():
        names = json.loads(summary.read_text(encoding="utf-8")).get("joint_names", joint_names)
    if sorted(names) != sorted(joint_names) or log["q_ref"].shape[1] != len(joint_names):
        raise ConfigError(f"{where}: its joints ({', '.join(names)}) are not the robot's "
                          f"({', '.join(joint_names)})")  # fmt: skip
    order = [names.index(j) for j in joint_names]
    t = np.asarray(log["t"], dtype=np.float64)
    _check_time(t, where)
    return t, log["q_ref"][:, order], log["dq_ref"][:, order], log["ddq_ref"][:, order]
