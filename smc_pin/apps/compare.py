"""``smc-pin compare``: several controllers (and velocity sources) on one scenario, side by side."""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from smc_pin.apps.results import prepare_out_dir
from smc_pin.apps.run import build, run
from smc_pin.control.base import CONTROLLERS
from smc_pin.control.velocity import VELOCITY_SOURCES
from smc_pin.errors import ConfigError
from smc_pin.files import write_atomic, write_rows_csv, write_text_atomic
from smc_pin.setup.loading import load_config
from smc_pin.sim.metrics import flatten_summary

#: The summary metrics that become columns (per-joint ones get one column per joint).
COLUMNS = (
    "tracking_rms", "tracking_max", "velocity_error_rms", "control_tv_per_s", "max_abs_torque",
    "saturation_fraction", "payload_error_rms", "disturbance_error_rms", "ill_conditioned_steps",
    "diverged", "steps", "loop_wall_time_s",
)  # fmt: skip


def _split(text: str | None, allowed: Sequence[str], what: str) -> list[str]:
    if not text:
        return []
    items = [x.strip() for x in text.split(",") if x.strip()]
    bad = [x for x in items if x not in allowed]
    if bad:
        raise ConfigError(f"--{what}: unknown {bad[0]!r} (allowed: {', '.join(allowed)})")
    return items


def compare(
    config: Path,
    controllers: Sequence[str] = CONTROLLERS.names(),
    velocities: Sequence[str] = ("observer",),
    overrides: Sequence[str] = (),
    progress: Callable[[str], None] | None = None,
) -> list[dict[str, Any]]:
    """Run every (controller, velocity source) pair on the config's scenario.

    Returns one record per run with its label, summary and log; a run that fails to build is a
    record with its error (the others still run).
    """
    records: list[dict[str, Any]] = []
    for controller in controllers:
        for velocity in velocities:
            label = controller if len(velocities) == 1 else f"{controller}/{velocity}"
            extra = [f"controller.type={controller}", f"velocity.source={velocity}"]
            if progress:
                progress(label)
            try:
                cfg, base = load_config(config, [*overrides, *extra])
                setup = build(cfg, base)
                result, summary = run(setup)
            except ConfigError as exc:
                records.append({"label": label, "controller": controller, "velocity": velocity,
                                "error": str(exc)})  # fmt: skip
                continue
            records.append({
                "label": label, "controller": controller, "velocity": velocity, "error": "",
                "summary": summary, "log": result.log, "joint_names": setup.robot.joint_names,
                "robot": setup.robot.name,
                "torque_limit": setup.torque_limit,
            })  # fmt: skip
    return records


def _row(record: dict[str, Any]) -> dict[str, Any]:
    row: dict[str, Any] = {
        "run": record["label"], "controller": record["controller"],
        "velocity": record["velocity"], "error": record["error"],
    }  # fmt: skip
    summary = record.get("summary")
    if summary is None:
        return row
    picked = {key: summary[key] for key in (*COLUMNS, "joint_names")}
    row.update(flatten_summary(picked))
    return row


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.4g}"
    return str(v)


def write_comparison(out: Path, records: list[dict[str, Any]], title: str) -> list[Path]:
    """comparison.csv (every column), comparison.md (the headline ones) and overlay plots."""
    out.mkdir(parents=True, exist_ok=True)
    rows = [_row(r) for r in records]
    files = [write_rows_csv(out / "comparison.csv", rows)]
    head = ["run", "tracking_max_max", "tracking_rms_max", "control_tv_per_s_max",
            "max_abs_torque_max", "saturation_fraction_max", "payload_error_rms",
            "disturbance_error_rms_max", "diverged"]  # fmt: skip
    lines = [f"# {title}", "", "Metrics over t ≥ metrics.after; `_max` is the worst joint. "
             "Every column, per joint, is in comparison.csv.", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]  # fmt: skip
    for row in rows:
        if row["error"]:
            lines.append(f"| {row['run']} | error: {row['error'].splitlines()[0]} |")
        else:
            lines.append("| " + " | ".join(_fmt(row.get(h, "")) for h in head) + " |")
    files.append(write_text_atomic(out / "comparison.md", "\n".join(lines) + "\n"))
    files += _overlay_plots(out, [r for r in records if not r["error"]], title)
    json_rows = [{k: v for k, v in r.items() if k not in ("log", "torque_limit")} for r in records]
    files.append(write_text_atomic(out / "comparison.json", json.dumps(json_rows, indent=1,
                                   default=float) + "\n"))  # fmt: skip
    return files


def _overlay_plots(out: Path, records: list[dict[str, Any]], title: str) -> list[Path]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from smc_pin.output.plots import _envelope

    if not records:
        return []
    names = records[0]["joint_names"]
    n = len(names)
    paths = []

    def save(fig: Figure, name: str) -> None:
        FigureCanvasAgg(fig)
        paths.append(write_atomic(out / name, lambda fh: fig.savefig(fh, format="png", dpi=90)))

    cols = min(n, 3)
    rows_ = math.ceil(n / cols)

    def error(log: dict[str, Any], j: int) -> Any:
        return np.abs(log["q"][:, j] - log["q_ref"][:, j])

    def torque(log: dict[str, Any], j: int) -> Any:
        return log["u"][:, j]

    for quantity, ylabel, fn in (
        ("tracking_error", "|q − y_r| (rad)", error),
        ("torque", "u (N·m)", torque),
    ):
        fig = Figure(figsize=(5 * cols, 3.2 * rows_))
        fig.subplots_adjust(left=0.08, right=0.98, bottom=0.1, top=0.88, hspace=0.4, wspace=0.25)
        axes = np.atleast_1d(fig.subplots(rows_, cols, squeeze=False)).ravel()
        for j in range(n):
            ax = axes[j]
            for r in records:
                ax.plot(*_envelope(r["log"]["t"], fn(r["log"], j)), lw=0.9, label=r["label"])
            ax.set_title(names[j], fontsize=9)
            ax.set_ylabel(ylabel, fontsize=8)
            if quantity == "tracking_error":
                ax.set_yscale("log")
        for ax in axes[n:]:
            ax.set_visible(False)
        axes[0].legend(fontsize=7)
        fig.suptitle(f"{title}: {quantity.replace('_', ' ')}")
        save(fig, f"{quantity}.png")
    k = records[0]["log"]["p_true"].shape[1]
    fig = Figure(figsize=(10, 3 * k))
    fig.subplots_adjust(left=0.09, right=0.98, bottom=0.1, top=0.9, hspace=0.3)
    axes = np.atleast_1d(fig.subplots(k, 1))
    for j, ax in enumerate(axes):
        for r in records:
            ax.plot(*_envelope(r["log"]["t"], r["log"]["p_hat"][:, j]), lw=0.9, label=r["label"])
        ax.plot(*_envelope(records[0]["log"]["t"], records[0]["log"]["p_true"][:, j]), "k--",
                lw=1.2, label="true")  # fmt: skip
        ax.set_ylabel("m_p (kg)" if j == 0 else f"d{j} (N·m)")
    axes[0].legend(fontsize=7)
    fig.suptitle(f"{title}: identification")
    save(fig, "identification.png")
    return paths


def run_compare(
    config: Path,
    controllers: str | None,
    velocity: str | None,
    overrides: Sequence[str],
    out: str | Path | None,
    echo: Callable[[str], None] = print,
) -> Path:
    """``smc-pin compare``."""

    ctrl = _split(controllers, CONTROLLERS.names(), "controllers") or list(CONTROLLERS)
    vel = _split(velocity, VELOCITY_SOURCES, "velocity") or ["observer"]
    load_config(config, list(overrides))  # fail early, before any run, on a bad config
    out_dir = prepare_out_dir(out, config.with_name(config.stem + "-compare"))
    records = compare(config, ctrl, vel, overrides, progress=lambda s: echo(f"running {s} ..."))
    robot = next((r["robot"] for r in records if r.get("robot")), config.stem)
    write_comparison(out_dir, records, f"{robot} ({config.name}): {', '.join(ctrl)}")
    echo((out_dir / "comparison.md").read_text())
    echo(f"results: {out_dir}")
    return out_dir
