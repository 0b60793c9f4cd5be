"""Recorded logs as a calibration reads them: a ``smc-pin run`` log.npz, or a robot's CSV.

A CSV has a header and a row per sample: ``t`` (s), ``q_<joint>`` (rad) for every joint, and
for every joint either ``tau_<joint>`` (N·m) or ``i_<joint>`` (A, with
``calibration.torque_constants``); ``dq_<joint>`` (rad/s) are used when present. With
``calibration.transmission`` the columns are the motors' (the motor driving each joint), turned
into the joints' here: q = R⁻¹ q_motor, τ = Rᵀ τ_motor; then ``calibration.joint_offsets``
are added to q.

Timestamps with jitter are resampled onto a fixed grid at their median period (positions and
velocities by a cubic spline through the samples, torques linearly: a measured torque has noise a
spline would ring on); a gap longer than ``calibration.max_gap`` periods splits the log into
segments, each prepared on its own. :class:`Recording` says what was found.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from smc_pin.dynamics.interface import Array
from smc_pin.dynamics.robot import RobotModel
from smc_pin.errors import ConfigError
from smc_pin.setup.csv_tables import check_joint_columns, read_table
from smc_pin.setup.schema import CalibrationConfig

#: a period within this share of the median is on the grid (no resampling)
FIXED_RATE = 1e-6


@dataclass
class Segment:
    """Contiguous samples at a fixed rate, joint side."""

    t: Array
    q: Array
    tau: Array
    dq: Array | None = None


@dataclass
class Recording:
    """A log read: its segments, and what reading it found."""

    source: str
    segments: list[Segment]
    held: bool  # torques held between samples (a simulated run's) rather than sampled
    period: float
    jitter_rms: float = 0.0  # s, of the intervals about the period
    jitter_max: float = 0.0
    resampled: bool = False
    gaps: list[float] = field(default_factory=list)  # s, where the log was split

    def report(self) -> dict[str, Any]:
        return {
            "source": self.source, "rows": int(sum(len(s.t) for s in self.segments)),
            "period": self.period, "jitter_rms": self.jitter_rms, "jitter_max": self.jitter_max,
            "resampled": self.resampled, "segments": len(self.segments), "gaps_at": self.gaps,
        }  # fmt: skip


def transmission_matrix(cc: CalibrationConfig, joint_names: list[str]) -> Array | None:
    """R with q_motor = R q (None without a transmission)."""
    tc = cc.transmission
    if tc is None:
        return None
    n = len(joint_names)
    if len(tc.ratios) != n:
        raise ConfigError(
            f"calibration.transmission.ratios: {len(tc.ratios)} values for {n} joints "
            f"({', '.join(joint_names)})"
        )
    R = np.diag(np.asarray(tc.ratios, dtype=np.float64))
    for i, c in enumerate(tc.couplings):
        for key in ("motor", "joint"):
            if getattr(c, key) not in joint_names:
                raise ConfigError(
                    f"calibration.transmission.couplings[{i}].{key}: no joint "
                    f"{getattr(c, key)!r} (the robot's: {', '.join(joint_names)})"
                )
        R[joint_names.index(c.motor), joint_names.index(c.joint)] = c.ratio
    if abs(np.linalg.det(R)) < 1e-12 * float(np.prod(np.abs(np.diag(R)))):
        raise ConfigError("calibration.transmission: the motor-to-joint matrix is singular")
    return R


def motor_coupling(R: Array | None) -> Array | None:
    """S = diag(R)⁻¹ R: each motor's motion reduced to its own joint (None: the identity)."""
    if R is None:
        return None
    S = R / np.diag(R)[:, None]
    return None if np.allclose(S, np.eye(len(S)), atol=0) else S


def read_recording(path: Path, robot: RobotModel, cc: CalibrationConfig) -> Recording:
    """A log file read, converted to the joint side, checked and split into segments."""
    if not path.is_file():
        raise ConfigError(f"--from-log {path}: no such file")
    names = robot.joint_names
    if path.suffix == ".npz":
        t, q, tau, dq = _npz(path, robot)
        held = cc.torque_timing != "sampled"
    else:
        t, q, tau, dq = _csv(path, names, cc)
        held = cc.torque_timing == "held"
    _check_finite(path, t, q, tau, dq, names)
    _check_time(path, t)
    R = transmission_matrix(cc, names)
    if R is not None:
        Rinv = np.linalg.inv(R)
        q, tau = q @ Rinv.T, tau @ R
        dq = None if dq is None else dq @ Rinv.T
    if cc.joint_offsets is not None:
        if len(cc.joint_offsets) != len(names):
            raise ConfigError(
                f"calibration.joint_offsets: {len(cc.joint_offsets)} values for {len(names)} joints"
            )
        q = q + np.asarray(cc.joint_offsets)
    _check_units(path, q, robot)
    return _segments(str(path), t, q, tau, dq, held, cc.max_gap)


def _npz(path: Path, robot: RobotModel) -> tuple[Array, Array, Array, Array | None]:
    try:
        with np.load(path) as data:
            log = {k: data[k] for k in data.files}
    except (OSError, ValueError) as exc:
        raise ConfigError(f"--from-log {path}: {exc}") from None
    q = log.get("q_meas", log.get("q"))
    if q is None or q.ndim != 2 or q.shape[1] != robot.nv or "u" not in log or "t" not in log:
        raise ConfigError(
            f"--from-log {path}: not a log of {robot.name} (a smc-pin run's log.npz with t, "
            f"q_meas and u for {robot.nv} joints)"
        )
    return np.asarray(log["t"], float), np.asarray(q, float), np.asarray(log["u"], float), None


def _csv(
    path: Path, names: list[str], cc: CalibrationConfig
) -> tuple[Array, Array, Array, Array | None]:
    head, data = read_table(path, f"--from-log {path}")
    _check_columns(path, head, names, cc)
    col = {h: data[:, i] for i, h in enumerate(head)}
    q = np.column_stack([col[f"q_{j}"] for j in names])
    if all(f"tau_{j}" in col for j in names):
        tau = np.column_stack([col[f"tau_{j}"] for j in names])
    else:
        constants = np.asarray(cc.torque_constants, dtype=np.float64)
        tau = np.column_stack([
            col[f"tau_{j}"] if f"tau_{j}" in col else constants[i] * col[f"i_{j}"]
            for i, j in enumerate(names)
        ])  # fmt: skip
    dq = None
    if all(f"dq_{j}" in col for j in names):
        dq = np.column_stack([col[f"dq_{j}"] for j in names])
    return col["t"], q, tau, dq


def _check_columns(path: Path, head: list[str], names: list[str], cc: CalibrationConfig) -> None:
    """Every column known, every joint's position and torque (or current) present."""
    where = f"--from-log {path}"
    check_joint_columns(head, ("q", "dq", "tau", "i"), names, where)
    missing = [f"q_{j}" for j in names if f"q_{j}" not in head]
    missing += [f"tau_{j}" for j in names if f"tau_{j}" not in head and f"i_{j}" not in head]
    if missing:
        raise ConfigError(
            f"{where}: the log's columns do not match the robot: missing {', '.join(missing[:6])} "
            f"(a torque may be given as a current i_<joint>; the robot's joints: "
            f"{', '.join(names)})"
        )
    currents = [h for h in head if h.startswith("i_")]
    if currents and cc.torque_constants is None:
        raise ConfigError(
            f"{where}: column {currents[0]}: a motor current needs calibration.torque_constants "
            "(N·m/A per joint)"
        )
    if cc.torque_constants is not None and len(cc.torque_constants) != len(names):
        raise ConfigError(
            f"calibration.torque_constants: {len(cc.torque_constants)} values for {len(names)} "
            "joints"
        )
    partial = [h for h in head if h.startswith("dq_")]
    if partial and len(partial) != len(names):
        raise ConfigError(f"{where}: dq_ columns for some joints only ({', '.join(partial)})")


def _check_finite(path: Path, t: Array, q: Array, tau: Array, dq: Array | None,
                  names: list[str]) -> None:  # fmt: skip
    parts = [("t", t[:, None]), ("q", q), ("tau", tau)] + ([("dq", dq)] if dq is not None else [])
    for label, x in parts:
        bad = ~np.isfinite(x)
        if bad.any():
            row, j = np.argwhere(bad)[0]
            column = label if label == "t" else f"{label}_{names[j]}"
            raise ConfigError(
                f"--from-log {path}: row {row + 1} (line {row + 2}), column {column}: not a "
                f"finite number ({int(bad.any(axis=1).sum())} such rows; drop or fill them)"
            )


def _check_time(path: Path, t: Array) -> None:
    dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        raise ConfigError(
            f"--from-log {path}: row {k + 1} (line {k + 2}): t = {t[k]:.9g} s does not come "
            f"after the row before ({t[k - 1]:.9g} s); time must increase"
        )


def _check_units(path: Path, q: Array, robot: RobotModel) -> None:
    """Positions far outside a joint's range look like degrees (or a missing transmission)."""
    low, high = robot.position_lower, robot.position_upper
    span = np.where(np.isfinite(high - low) & (high > low), high - low, 2 * np.pi)
    reach = np.max(np.abs(q - 0.5 * (np.where(np.isfinite(low), low, 0)
                                      + np.where(np.isfinite(high), high, 0))), axis=0)  # fmt: skip
    for j in np.flatnonzero(reach > np.maximum(2.0 * span, 4 * np.pi)):
        raise ConfigError(
            f"--from-log {path}: column q_{robot.joint_names[j]} reaches {reach[j]:.4g} rad from "
            f"the middle of its range ({span[j]:.3g} rad wide): degrees? (or the motor side "
            "without calibration.transmission)"
        )


def _segments(source: str, t: Array, q: Array, tau: Array, dq: Array | None, held: bool,
              max_gap: float) -> Recording:  # fmt: skip
    """Split at gaps, resample each segment onto its grid."""
    from scipy.interpolate import CubicSpline

    dt = np.diff(t)
    T = float(np.median(dt))
    cuts = np.flatnonzero(dt > max_gap * T) + 1
    bounds = [0, *cuts.tolist(), len(t)]
    inside = np.ones(dt.size, dtype=bool)
    inside[cuts - 1] = False
    deviation = dt[inside] - T
    rec = Recording(source, [], held, T,
                    jitter_rms=float(np.sqrt(np.mean(deviation**2))) if deviation.size else 0.0,
                    jitter_max=float(np.max(np.abs(deviation))) if deviation.size else 0.0,
                    gaps=[float(t[c]) for c in cuts])  # fmt: skip
    rec.resampled = rec.jitter_max > FIXED_RATE * T
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        ts = t[a:b]
        if not rec.resampled:
            rec.segments.append(Segment(ts, q[a:b], tau[a:b], None if dq is None else dq[a:b]))
            continue
        grid = ts[0] + T * np.arange(int(np.floor((ts[-1] - ts[0]) / T + 1e-9)) + 1)
        taus = np.column_stack([np.interp(grid, ts, tau[a:b, j]) for j in range(tau.shape[1])])
        dqs = None if dq is None else CubicSpline(ts, dq[a:b], axis=0)(grid)
        rec.segments.append(Segment(grid, CubicSpline(ts, q[a:b], axis=0)(grid), taus, dqs))
    return rec
