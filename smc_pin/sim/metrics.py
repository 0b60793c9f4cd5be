"""Summary figures of a closed-loop run, over t ≥ ``after`` (the transient excluded)."""

from __future__ import annotations

from typing import Any

import numpy as np

from smc_pin.dynamics.interface import Array


def _rms(x: Array) -> list[float]:
    if x.shape[0] == 0:
        return [float("nan")] * x.shape[1]
    return np.sqrt(np.mean(x**2, axis=0)).tolist()


def _max_abs(x: Array) -> list[float]:
    if x.shape[0] == 0:
        return [float("nan")] * x.shape[1]
    return np.max(np.abs(x), axis=0).tolist()


def summarize(log: dict[str, Array], *, after: float, torque_limit: Array) -> dict[str, Any]:
    """The metrics of ``summary.json``; per-joint lists where the quantity is per joint.

    - ``tracking_rms``, ``tracking_max``: q − y_r (rad)
    - ``velocity_error_rms``: the observer's velocity error x̂2 − q̇ (rad/s)
    - ``velocity_tracking_rms``: q̇ − ẏ_r (rad/s)
    - ``payload_error_rms`` (kg), ``disturbance_error_rms`` (one per channel): p̂ − p
    - ``control_tv_per_s``: total variation of the applied torque per second (the chattering
      index), ``Σ |u[k+1] − u[k]| / duration``
    - ``max_abs_torque``; ``saturation_fraction``: share of samples with ``|û_i| ≥ u_max,i``
    """
    t = log["t"]
    w = t >= after
    u = log["u"][w]
    span = float(t[w][-1] - t[w][0]) if w.sum() > 1 else float("nan")
    tv = (
        (np.sum(np.abs(np.diff(u, axis=0)), axis=0) / span).tolist()
        if w.sum() > 1
        else [float("nan")] * u.shape[1]
    )
    p_err = log["p_hat"][w] - log["p_true"][w]
    sat = np.abs(log["u_cmd"][w]) >= torque_limit
    return {
        "tracking_rms": _rms(log["q"][w] - log["q_ref"][w]),
        "tracking_max": _max_abs(log["q"][w] - log["q_ref"][w]),
        "velocity_error_rms": _rms(log["dq_hat"][w] - log["dq"][w]),
        "velocity_tracking_rms": _rms(log["dq"][w] - log["dq_ref"][w]),
        "payload_error_rms": _rms(p_err[:, :1])[0],
        "disturbance_error_rms": _rms(p_err[:, 1:]),
        "payload_error_mean": float(np.mean(p_err[:, 0])) if w.any() else float("nan"),
        "disturbance_error_mean": np.mean(p_err[:, 1:], axis=0).tolist() if w.any() else [],
        "control_tv_per_s": tv,
        "max_abs_torque": _max_abs(log["u"][w]),
        "saturation_fraction": (np.mean(sat, axis=0) if w.any() else np.full(u.shape[1], np.nan))
        .astype(float)
        .tolist(),
        "saturation_fraction_all": np.mean(np.abs(log["u_cmd"]) >= torque_limit, axis=0)
        .astype(float)
        .tolist(),
        "metrics_after_s": after,
    }


def flatten_summary(summary: dict[str, Any]) -> dict[str, Any]:
    """Per-joint lists become ``key[joint]`` columns plus ``key_max``; scalars stay as they are."""
    names = summary.get("joint_names", [])
    out: dict[str, Any] = {}
    for key, value in summary.items():
        if key in ("joint_names", "warnings"):
            continue
        if isinstance(value, list):
            labels = names if len(value) == len(names) else [str(i) for i in range(len(value))]
            for name, v in zip(labels, value, strict=True):
                out[f"{key}[{name}]"] = v
            if value and all(isinstance(v, (int, float)) for v in value):
                out[f"{key}_max"] = max(value)
        else:
            out[key] = value
    return out


def predicted_identification_bias(
    plant: Any,
    log: dict[str, Array],
    disturbance_input: Array,
    error: float,
    dt: float,
    after: float,
) -> dict[str, Any]:
    """The bias a uniform relative model error ``error`` puts into p̂, predicted along a run.

    With the controller's model scaled by 1 + e and an accurate observer,
    Φ p̂ = Φ p − e (H1 a + C1 q̇ + G1 + F q̇), so p̂ − p = −e Φ⁺ (H1 a + C1 q̇ + G1 + F q̇).
    Returns the predicted and measured errors per sample (t ≥ after), the rms torque error and
    the condition numbers of Φ.
    """
    idx = np.nonzero(log["t"] >= after)[0][:-1]
    predicted, torque_err, conds = [], [], []
    for k in idx:
        q, v = log["q"][k], log["dq"][k]
        a = (log["dq"][k + 1] - v) / dt
        tau0 = plant.inverse_dynamics(q, v, a, 0.0)
        phi = np.column_stack([plant.inverse_dynamics(q, v, a, 1.0) - tau0, -disturbance_input])
        err = -error * (tau0 + plant.friction * v)
        predicted.append(np.linalg.lstsq(phi, err, rcond=None)[0])
        torque_err.append(err)
        conds.append(np.linalg.cond(phi))
    pred = np.array(predicted)
    meas = (log["p_hat"] - log["p_true"])[idx]
    return {
        "predicted": pred,
        "measured": meas,
        "torque_error_rms": np.sqrt(np.mean(np.square(torque_err), axis=0)),
        "cond": np.array(conds),
        "correlation": [
            float(np.corrcoef(pred[:, j], meas[:, j])[0, 1]) for j in range(pred.shape[1])
        ],
    }


def unit_label(units: list[str] | None, revolute: str, prismatic: str) -> str:
    """The unit of a per-joint quantity: ``revolute``, ``prismatic`` or both when mixed."""
    kinds = set(units or ["rad"])
    if kinds == {"m"}:
        return prismatic
    if kinds == {"rad"}:
        return revolute
    return f"{revolute}; {prismatic} for prismatic joints"
