"""``smc-pin identify``: the configured identifier replayed on a recorded log.

The log's torque is the applied torque: the controller side of the config (observer, identifier,
its payload-change detector) is fed each measured q with ``applied_torque`` = the logged torque,
so eq. (32) runs through the observer and the momentum method through its regression, exactly as
on-line; the torque the controller would have commanded is not used. The log is read as
``smc-pin calibrate --from-log`` reads it (its ``calibration`` section: currents, transmission,
offsets; jitter resampled; each segment between gaps replayed from a reset). The robot needs
its payload frame; no reference and no mesh files.

With ``identifier.payload: mass_com`` the payload's first moments are identified with its mass,
offline by least squares over the whole log
(:class:`~smc_pin.dynamics.payload_moments.PayloadMoments`: the torque the model misses,
with the identified disturbance's, zero-phase filtered with its columns, as a calibration
filters its regressor): ``payload_com`` = m·c / m.

Written: ``summary.json`` (``payload_mass``: the median of m̂ over the log's second half, kg;
``disturbance``; ``payload_com`` with ``mass_com``), ``log.npz`` (the estimate's time series),
``identification.png``, ``config.yaml`` (the resolved config).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from tqdm import tqdm

from smc_pin.apps.calibration.data import EDGE_S, lowpass, prepare, stride
from smc_pin.apps.calibration.logs import Recording, Segment, read_recording
from smc_pin.apps.results import check_out_dir
from smc_pin.dynamics.interface import Array
from smc_pin.dynamics.payload_moments import PayloadMoments
from smc_pin.dynamics.robot import RobotModel
from smc_pin.errors import ConfigError
from smc_pin.files import write_atomic, write_text_atomic
from smc_pin.setup.build import build_parts
from smc_pin.setup.control import build_events, build_observer_controller
from smc_pin.setup.loading import load_config
from smc_pin.setup.robot import build_robot


# longer than ~60 lines: the command's steps in order, each a function of its own
def identify(
    config: Path,
    log: Path,
    out: str | Path,
    overrides: Sequence[str] = (),
    echo: Callable[[str], None] = print,
    progress: bool = True,
) -> dict[str, Any]:
    """``smc-pin identify``: replay, estimate, write; returns the summary. The results folder
    is checked first and written only when the replay is done."""
    cfg, base = load_config(config, list(overrides))
    if cfg.robot.payload_frame is None:
        raise ConfigError("robot.payload_frame: identify needs the frame the payload is on")
    if not cfg.identifier.enabled:
        raise ConfigError("identifier.enabled: false: there is nothing to identify")
    robot = build_robot(cfg, base, meshes=False)
    rec = read_recording(Path(log), robot, cfg.calibration)
    out_dir = check_out_dir(out, config)
    measured = cfg.velocity.source == "measured"
    if measured and rec.segments[0].dq is None:
        raise ConfigError(
            f"velocity.source: measured, but {log} has no dq_<joint> columns (use observer or "
            "finite_difference)"
        )
    first = rec.segments[0]
    duration = float(rec.segments[-1].t[-1] - first.t[0]) + rec.period
    replay = [  # a reference is needed to build the controller side; its torque is not used
        f"reference.q={json.dumps([repr(float(x)) for x in first.q[0]])}",
        "reference.sinusoid=null", "reference.waypoints=null", "reference.cartesian=null",
        "reference.file=null", "reference.check_limits=false",
        f"sim.control_dt={rec.period!r}", f"sim.duration={duration!r}", "plant.q0=null",
        "detection.enabled=false",
    ]  # fmt: skip
    cfg, base = load_config(config, [*overrides, *replay])
    parts, reference, _ = build_parts(cfg, base, meshes=False)
    controller, warnings = build_observer_controller(parts, reference)
    controller.events = events = build_events(parts)
    rows = sum(len(s.t) for s in rec.segments)
    t_all, p_all, raw_all = np.empty(rows), np.empty((rows, len(parts.p0))), np.full(rows, np.nan)
    i = 0
    bar = tqdm(total=rows, desc="identifying", leave=False, disable=not progress, mininterval=0.5)
    for seg in rec.segments:
        controller.reset(seg.q[0], float(seg.t[0]))
        for k in range(len(seg.t)):
            # logged as smc-pin run logs it: the estimate the sample starts from
            t_all[i], p_all[i] = seg.t[k], controller.p_hat
            raw = getattr(controller.identifier, "p_raw", None)
            if raw is not None:
                raw_all[i] = raw[0]
            controller.update(float(seg.t[k]), seg.q[k],
                              velocity=seg.dq[k] if measured and seg.dq is not None else None,
                              applied_torque=seg.tau[k])  # fmt: skip
            i += 1
        bar.update(len(seg.t))
    bar.close()
    late = t_all >= t_all[0] + 0.5 * (t_all[-1] - t_all[0])
    summary: dict[str, Any] = {
        "robot": robot.name, "log": rec.report(), "method": cfg.identifier.method,
        "payload_frame": cfg.robot.payload_frame, "model": _model_name(cfg),
        "payload_mass": float(np.median(p_all[late, 0])),
        "payload_mass_spread": float(np.percentile(p_all[late, 0], 90)
                                     - np.percentile(p_all[late, 0], 10)),
        "disturbance": np.median(p_all[late, 1:], axis=0).tolist(),
        "payload_events": [e.as_dict() for e in events.events] if events is not None else [],
        "ill_conditioned_steps": int(controller.ill_conditioned_steps),
        "warnings": warnings,
    }  # fmt: skip
    if cfg.identifier.payload == "mass_com":
        com_hat = getattr(controller.identifier, "com_hat", None)
        summary["payload_com_online"] = None if com_hat is None else [float(c) for c in com_hat]
        model = parts.model
        assert isinstance(model, RobotModel)
        # the disturbance the replay identified acts besides the logged torque
        d_torque = p_all[:, 1:] @ parts.scenario.disturbance_input.T
        summary |= payload_moments(model, rec, cfg.calibration.filter_hz, d_torque)
    out_dir.mkdir(parents=True, exist_ok=True)
    write_atomic(out_dir / "log.npz", lambda fh: np.savez_compressed(
        fh, t=t_all, p_hat=p_all, m_raw=raw_all))  # fmt: skip
    write_text_atomic(out_dir / "config.yaml", yaml.safe_dump(cfg.to_dict(), sort_keys=False))
    _figure(out_dir, t_all, p_all, summary)
    write_text_atomic(out_dir / "summary.json", json.dumps(summary, indent=2) + "\n")
    echo(format_identification(summary))
    echo(f"results: {out_dir}")
    return summary


def _model_name(cfg: Any) -> str:
    if cfg.model.calibration:
        return f"calibrated ({cfg.model.calibration})"
    return f"nominal (model.error {cfg.model.error:g})"


def payload_moments(
    model: RobotModel, rec: Recording, filter_hz: float, known: Array | None = None
) -> dict[str, Any]:
    """[m, m c] by least squares over the log: the torque the model (payload at 0) misses,
    with ``known`` (rows × n, e.g. the identified disturbance's, which acts besides the logged
    torque), against the payload's columns,
    both zero-phase filtered; the log's edges left out."""
    moments = PayloadMoments(model)
    lhs, rhs = [], []
    start = 0
    for seg in rec.segments:
        rows_known = None if known is None else known[start : start + len(seg.t)]
        start += len(seg.t)
        if seg.t[-1] - seg.t[0] < 2 * EDGE_S + 1.0:
            continue
        rows, cols = _moment_equations(model, moments, seg, rec.held, filter_hz, rows_known)
        lhs.append(cols)
        rhs.append(rows)
    if not lhs:
        raise ConfigError("identifier.payload: mass_com: the log is too short for the batch fit")
    A, b = np.concatenate(lhs), np.concatenate(rhs)
    p, *_ = np.linalg.lstsq(A, b, rcond=None)
    s = np.linalg.svd(A / np.linalg.norm(A, axis=0), compute_uv=False)
    m = float(p[0])
    return {
        "payload_mass_batch": m,
        "payload_com": (p[1:] / m).tolist() if m > 0 else None,
        "payload_first_moments": p[1:].tolist(),
        "payload_moments_condition_number": float(s[0] / s[-1]),
        "payload_moments_residual_rms": float(np.sqrt(np.mean((b - A @ p) ** 2))),
    }


def _moment_equations(
    model: RobotModel, moments: PayloadMoments, seg: Segment, held: bool, filter_hz: float,
    known: Array | None,
) -> tuple[Array, Array]:  # fmt: skip
    s = prepare(seg.t, seg.q, seg.tau, filter_hz, seg.dq, held)
    N, n = s.q.shape
    missed = np.empty((N, n))
    cols = np.empty((N, 4 * n))
    dry = model.coulomb_friction
    for k in range(N):
        q, v, a = s.q[k], s.v[k], s.a[k]
        sign = np.where(np.abs(v) > 1e-3, np.sign(v), 0.0)
        missed[k] = -(model.inverse_dynamics(q, v, a) + model.friction * v + dry * sign)
        cols[k] = moments.columns(q, v, a).ravel()
    lowpass(cols, s, triangle=True)
    tau = lowpass(s.tau.copy(), s, triangle=not s.held)
    if known is not None:  # it acts with the logged torque: u + B_d d = H q̈ + ... (eq. 5)
        missed += known
    missed = lowpass(missed, s, triangle=True) + tau
    edge = int(round(EDGE_S / s.period))
    keep = slice(edge, N - edge, stride(filter_hz, s.period))
    return missed[keep].ravel(), cols[keep].reshape(-1, 4)


def format_identification(summary: dict[str, Any]) -> str:
    lines = [
        f"{'identification of ' + summary['robot']:30s}{summary['method']} on "
        f"{summary['log']['source']} ({summary['log']['rows']} rows)",
        f"{'payload_mass (kg)':30s}{summary['payload_mass']:.4g}  (median over the second "
        f"half; 10-90% spread {summary['payload_mass_spread']:.3g})",
        f"{'disturbance':30s}" + ", ".join(f"{d:.4g}" for d in summary["disturbance"]),
        f"{'payload_events':30s}{len(summary['payload_events'])}",
    ]
    if "payload_com" in summary:
        com = summary["payload_com"]
        lines.append(f"{'payload_mass_batch (kg)':30s}{summary['payload_mass_batch']:.4g}")
        shown = ", ".join(f"{c:.4g}" for c in com) if com is not None else "-"
        lines.append(f"{'payload_com (m)':30s}{shown}")
    return "\n".join(lines)


def _figure(out_dir: Path, t: Array, p: Array, summary: dict[str, Any]) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, 4.5))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    ax1.plot(t, p[:, 0], "C0", lw=1.0, label="m̂_p")
    ax1.axhline(summary["payload_mass"], color="k", lw=0.8, ls="--",
                label=f"median of the second half: {summary['payload_mass']:.3g} kg")  # fmt: skip
    ax1.set_ylabel("payload (kg)")
    ax1.legend(fontsize=8)
    for j in range(1, p.shape[1]):
        ax2.plot(t, p[:, j], lw=1.0, label=f"d̂{j}")
    ax2.set_ylabel("disturbance (N·m)")
    ax2.set_xlabel("t (s)")
    if p.shape[1] > 1:
        ax2.legend(fontsize=8)
    fig.suptitle(f"{summary['robot']}: {summary['method']} identification on a recorded log")
    return write_atomic(
        out_dir / "identification.png", lambda fh: fig.savefig(fh, format="png", dpi=90)
    )
