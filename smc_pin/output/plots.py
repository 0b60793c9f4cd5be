"""The paper's two figures from a run log: Fig. 1 (tracking) and Fig. 2 (identification)."""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter

from smc_pin.dynamics.interface import Array
from smc_pin.files import write_atomic
from smc_pin.sim.metrics import unit_label

MAX_POINTS = 1500


def _envelope(t: Array, y: Array, max_points: int = MAX_POINTS) -> tuple[Array, Array]:
    """At most ``max_points`` points per curve, keeping each bucket's min and max: a chattering
    signal keeps its envelope (plain subsampling would hide it), a smooth one looks the same."""
    n = len(t)
    if n <= max_points:
        return t, y
    buckets = max_points // 2
    size = n // buckets
    m = buckets * size
    tb = t[:m].reshape(buckets, size)
    yb = y[:m].reshape(buckets, size)
    lo, hi = yb.argmin(axis=1), yb.argmax(axis=1)
    first = np.minimum(lo, hi)
    second = np.maximum(lo, hi)
    rows = np.arange(buckets)
    tt = np.stack([tb[rows, first], tb[rows, second]], axis=1).ravel()
    yy = np.stack([yb[rows, first], yb[rows, second]], axis=1).ravel()
    return np.append(tt, t[m:]), np.append(yy, y[m:])


def _plot(ax: Axes, t: Array, y: Array, *args: Any, **kwargs: Any) -> None:
    ax.plot(*_envelope(t, y), *args, **kwargs)


_SUPERSCRIPT = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


def _power_of_ten(value: float, _pos: object = None) -> str:
    """A symlog tick label, ``±10ᵏ`` in plain text: the default mathtext labels are parsed
    anew for every figure (about 50 ms of the tracking figure's 0.3 s)."""
    if value == 0.0:
        return "0"
    exponent = np.log10(abs(value))
    if abs(exponent - round(exponent)) > 1e-9:
        return ""  # a minor tick
    sign = "−" if value < 0 else ""
    return f"{sign}10{str(int(round(exponent))).translate(_SUPERSCRIPT)}"


def _symlog(ax: Axes, linthresh: float) -> None:
    ax.set_yscale("symlog", linthresh=linthresh)
    ax.yaxis.set_major_formatter(FuncFormatter(_power_of_ten))


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    return write_atomic(path, lambda fh: fig.savefig(fh, format="png", dpi=100))


def tracking_figure(
    log: dict[str, Array],
    joint_names: list[str],
    torque_limit: Array,
    title: str = "",
    units: list[str] | None = None,
) -> Figure:
    """Fig. 1: q vs y_r, tracking errors, torques with their limits, observer errors
    (``units``: "rad" or "m" per joint; prismatic joints are in m and N)."""
    pos, force = unit_label(units, "rad", "m"), unit_label(units, "N·m", "N")
    t = log["t"]
    fig = Figure(figsize=(12, 8))
    # margins in inches (0.55 below for the t labels, 0.75 above for a title over the axes'
    # titles), as fractions of the figure
    top = 1 - (0.75 if title else 0.4) / 8
    fig.subplots_adjust(left=0.07, right=0.98, bottom=0.55 / 8, top=top, wspace=0.22, hspace=0.28)
    axes = fig.subplots(2, 2, sharex=True)
    colors = [f"C{i % 10}" for i in range(len(joint_names))]
    ax = axes[0, 0]
    for i, (name, c) in enumerate(zip(joint_names, colors, strict=True)):
        _plot(ax, t, log["q"][:, i], color=c, label=f"q {name}")
        _plot(ax, t, log["q_ref"][:, i], color=c, ls="--", lw=1, label=f"y_r {name}")
    ax.set_ylabel(f"position ({pos})")
    ax.set_title("joint positions and references")
    ax.legend(fontsize=7, ncol=2)
    ax = axes[0, 1]
    for i, (name, c) in enumerate(zip(joint_names, colors, strict=True)):
        _plot(ax, t, log["q"][:, i] - log["q_ref"][:, i], color=c, label=name)
    ax.set_ylabel(f"q − y_r ({pos})")
    ax.set_title("tracking error")
    _symlog(ax, 1e-4)
    ax.legend(fontsize=7)
    ax = axes[1, 0]
    for i, (name, c) in enumerate(zip(joint_names, colors, strict=True)):
        _plot(ax, t, log["u"][:, i], color=c, lw=1, label=name)
        if np.isfinite(torque_limit[i]):
            ax.axhline(torque_limit[i], color=c, ls=":", lw=0.8)
            ax.axhline(-torque_limit[i], color=c, ls=":", lw=0.8)
    ax.set_ylabel(f"torque ({force})")
    ax.set_xlabel("t (s)")
    ax.set_title("applied torque (dotted: limits)")
    ax.legend(fontsize=7)
    ax = axes[1, 1]
    for i, (name, c) in enumerate(zip(joint_names, colors, strict=True)):
        _plot(ax, t, log["dq_hat"][:, i] - log["dq"][:, i], color=c, label=f"x̂2 − q̇ {name}")
        _plot(ax, t, log["q_hat"][:, i] - log["q"][:, i], color=c, ls="--", lw=1,
              label=f"x̂1 − q {name}")  # fmt: skip
    ax.set_ylabel("observer error")
    ax.set_xlabel("t (s)")
    _symlog(ax, 1e-3)
    ax.set_title("observer errors")
    ax.legend(fontsize=7, ncol=2)
    if title:
        fig.suptitle(title)
    return fig


def identification_figure(
    log: dict[str, Array], title: str = "", joint_names: list[str] | None = None
) -> Figure:
    """Fig. 2: m̂_p vs m_p(t) and d̂ vs d(t) (raw estimate and the fed-back, filtered one); the
    payload changes detected on-line as vertical lines; the momentum residual r per joint, when
    the run has one."""
    t = log["t"]
    k = log["p_true"].shape[1] - 1
    rows = 1 + k + ("residual" in log)
    height = 3.2 * rows
    fig = Figure(figsize=(10, height))
    # margins in inches (the t label below, the title above), as fractions of the figure
    top = 1 - (0.6 if title else 0.25) / height
    fig.subplots_adjust(left=0.09, right=0.98, bottom=0.55 / height, top=top, hspace=0.15)
    axes = np.atleast_1d(fig.subplots(rows, 1, sharex=True))
    labels = ["payload m_p (kg)"] + [f"disturbance d{j + 1} (N·m)" for j in range(k)]
    # (the event column is a boolean mask, typed as the log's float arrays)
    events = t[np.asarray(log["payload_event"], dtype=bool)] if "payload_event" in log else t[:0]
    for j, ax in enumerate(axes[: 1 + k]):
        _plot(ax, t, log["p_hat"][:, j], color="C0", lw=0.8, label="estimate")
        _plot(ax, t, log["p_fb"][:, j], color="C1", lw=1.2, label="fed back to the controller")
        _plot(ax, t, log["p_true"][:, j], color="k", ls="--", lw=1.2, label="true")
        ax.set_ylabel(labels[j])
    for i, te in enumerate(events):  # the payload changes detected on-line
        axes[0].axvline(te, color="C3", lw=1.0, ls=":", label="change detected" if i == 0 else None)
    for ax in axes[: 1 + k]:
        ax.legend(fontsize=8)
    if "residual" in log:
        ax = axes[-1]
        n = log["residual"].shape[1]
        names = joint_names if joint_names is not None and len(joint_names) == n else None
        for j in range(n):
            _plot(ax, t, log["residual"][:, j], lw=0.8,
                  label=names[j] if names else f"joint {j + 1}")  # fmt: skip
        ax.set_ylabel("momentum residual r (N·m)")
        ax.legend(fontsize=7, ncol=min(7, log["residual"].shape[1]))
    axes[-1].set_xlabel("t (s)")
    if title:
        fig.suptitle(title)
    return fig


def faults_figure(
    log: dict[str, Array], faults: dict[str, Any], joint_names: list[str], title: str = ""
) -> Figure:
    """The momentum residual per joint with its detection threshold (dashed; in steps when the
    thresholds were learnt again, none while they were), the injected faults (shaded) and the
    detections (vertical lines, labelled by kind)."""
    t, r = log["t"], log.get("residual")
    n = len(joint_names)
    height = 1.1 * n + 1.2
    fig = Figure(figsize=(10, height))
    top = 1 - (0.6 if title else 0.3) / height
    fig.subplots_adjust(left=0.15, right=0.98, bottom=0.5 / height, top=top, hspace=0.12)
    axes = np.atleast_1d(fig.subplots(n, 1, sharex=True))
    steps = _threshold_steps(faults, float(t[0]) if len(t) else 0.0,
                             float(t[-1]) if len(t) else 0.0)  # fmt: skip
    colors = {"collision": "C3", "actuator": "C1", "sensor": "C4", "payload": "C2"}
    for j, ax in enumerate(axes):
        if r is not None:
            _plot(ax, t, r[:, j], color="C0", lw=0.8)
        if "tau_ext" in log:
            _plot(ax, t, log["tau_ext"][:, j], color="k", lw=0.8, ls=":")
        for start, end, threshold in steps:
            for sign in (1, -1):
                ax.hlines(sign * threshold[j], start, end, color="0.5", ls="--", lw=0.8)
        ax.set_ylabel(joint_names[j], fontsize=6, rotation=0, ha="right", va="center")
        ax.tick_params(labelsize=7)
        for e in faults["events"]:
            end = e["t"] + 0.05 if e["kind"] != "collision" else e["t"] + 0.1
            ax.axvspan(e["t"], end, color=colors.get(e["kind"], "0.8"), alpha=0.15, lw=0)
        for d in faults["detections"]:
            ax.axvline(d["t"], color=colors.get(d["kind"], "k"), lw=1.0)
    for d in faults["detections"]:
        axes[0].annotate(d["kind"], (d["t"], 1.0), xycoords=("data", "axes fraction"),
                         fontsize=7, color=colors.get(d["kind"], "k"), va="bottom")  # fmt: skip
    axes[-1].set_xlabel("t (s)")
    axes[0].set_title("momentum residual r (N·m, blue), true external torque (dotted), "
                      "thresholds (dashed); injected faults shaded", fontsize=8)  # fmt: skip
    if title:
        fig.suptitle(title)
    return fig


def _threshold_steps(
    faults: dict[str, Any], t0: float, t_end: float
) -> list[tuple[float, float, list[float]]]:
    """(from, to, thresholds on r) over the run: from ``faults["thresholds_from"]`` (the
    warm-up's end; the start when absent), the final ones throughout, or in steps around each
    time they were learnt again (``faults["relearnt"]``; none over its window)."""
    final = faults.get("thresholds")
    if final is None:
        return []
    steps, start = [], max(t0, faults.get("thresholds_from") or t0)
    for e in faults.get("relearnt") or []:
        steps.append((start, min(e["t"], t_end), e["threshold"]))
        start = e.get("interrupted") or e["until"]  # (learnt again before they were set)
    if start < t_end:
        steps.append((start, t_end, final))
    return steps


FIGURES = ("tracking", "identification", "faults")


def warm_up() -> None:
    """Load what the first figure of a process pays for (fonts, glyph caches, the PNG writer)
    by drawing a small figure into memory."""

    fig = Figure(figsize=(2, 2))
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    ax.plot([0.0, 1.0], [1e-5, 1.0], label="q − y_r")
    _symlog(ax, 1e-4)
    ax.set_title("x̂2 (N·m)")
    ax.legend(fontsize=7)
    fig.suptitle("warm-up")
    fig.savefig(io.BytesIO(), format="png", dpi=100)


def write_figures(
    out_dir: Path,
    log: dict[str, Array],
    joint_names: list[str],
    torque_limit: Array,
    title: str,
    which: tuple[str, ...] = FIGURES,
    units: list[str] | None = None,
    faults: dict[str, Any] | None = None,
) -> list[Path]:
    """Write ``tracking.png``, ``identification.png`` and (with ``faults``, the summary's
    block) ``faults.png`` into ``out_dir``, those of ``which``."""
    files = []
    if "tracking" in which:
        fig = tracking_figure(log, joint_names, torque_limit, title, units)
        files.append(_save(fig, out_dir / "tracking.png"))
    if "identification" in which:
        fig = identification_figure(log, title, joint_names)
        files.append(_save(fig, out_dir / "identification.png"))
    if "faults" in which and faults is not None:
        fig = faults_figure(log, faults, joint_names, title)
        files.append(_save(fig, out_dir / "faults.png"))
    return files
