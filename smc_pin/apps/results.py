"""A run's result files and its printed summary: the folder (never an existing non-empty one),
config.yaml, summary.json, log.npz and the figures, each written whole or not at all."""

from __future__ import annotations

import datetime as _dt
import json
import math
from pathlib import Path
from typing import IO, Any

import numpy as np
import yaml

from smc_pin.errors import ConfigError
from smc_pin.files import write_atomic, write_text_atomic
from smc_pin.setup.build import Setup
from smc_pin.sim.metrics import unit_label
from smc_pin.sim.simulation import SimulationResult


def default_out_dir(config_path: Path) -> Path:
    stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    return Path("runs") / f"{config_path.stem}-{stamp}"


def write_results(
    out_dir: Path,
    setup: Setup,
    result: SimulationResult,
    summary: dict[str, Any],
    figures: tuple[str, ...] = ("tracking", "identification", "faults"),
) -> list[Path]:
    """Write config.yaml, summary.json, log.npz and the figures, each whole or not at all."""
    files = [
        write_text_atomic(out_dir / "config.yaml", yaml.safe_dump(setup.resolved, sort_keys=False)),
    ]

    def write_npz(fh: IO[bytes]) -> None:
        # uncompressed: deflate shrinks a float log by about 10% at 20x the time (measured on the
        # two-link's 2.6 MB: 0.084 s against 0.004 s), time the figure helpers need the CPU for
        np.savez(fh, **result.log)  # type: ignore[arg-type]  # numpy's stub: allow_pickle

    files.append(write_atomic(out_dir / "log.npz", write_npz))
    if result.steps > 1 and figures:
        from smc_pin.output.plots import write_figures  # matplotlib: 0.5 s to import

        title = f"{setup.robot.name}: {out_dir.name}"
        files += write_figures(
            out_dir,
            result.log,
            setup.robot.joint_names,
            setup.torque_limit,
            title,
            figures,
            units=setup.robot.joint_units,
            faults=summary.get("faults"),
        )
    files.append(
        write_text_atomic(out_dir / "summary.json", json.dumps(jsonable(summary), indent=2) + "\n")
    )
    return files


def jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None if math.isnan(x) else ("inf" if x > 0 else "-inf")
    if isinstance(x, np.generic):
        return jsonable(x.item())
    return x


def check_out_dir(out: str | Path | None, config_path: Path) -> Path:
    """The results folder, not created yet; an existing non-empty folder is refused (never
    overwritten)."""
    out_dir = Path(out) if out is not None else default_out_dir(config_path)
    if out_dir.exists() and (not out_dir.is_dir() or any(out_dir.iterdir())):
        raise ConfigError(
            f"results folder {out_dir} already exists and is not empty; choose another --out"
        )
    return out_dir


def prepare_out_dir(out: str | Path | None, config_path: Path) -> Path:
    """The results folder (:func:`check_out_dir`), created."""
    out_dir = check_out_dir(out, config_path)
    out_dir.mkdir(parents=True, exist_ok=True)
    return out_dir


# longer than ~60 lines: one line per printed figure, in the order printed
def format_summary(summary: dict[str, Any]) -> str:
    """A small text table of the per-joint metrics and the scalars."""
    names = summary["joint_names"]
    units = summary.get("joint_units")
    pos, vel = unit_label(units, "rad", "m"), unit_label(units, "rad/s", "m/s")
    tv, force = unit_label(units, "N·m/s", "N/s"), unit_label(units, "N·m", "N")
    rows = [
        (f"tracking_rms ({pos})", "tracking_rms", "{:.3e}"),
        (f"tracking_max ({pos})", "tracking_max", "{:.3e}"),
        (f"velocity_error_rms ({vel})", "velocity_error_rms", "{:.3e}"),
        (f"control_tv_per_s ({tv})", "control_tv_per_s", "{:.1f}"),
        (f"max_abs_torque ({force})", "max_abs_torque", "{:.2f}"),
        ("saturation_fraction", "saturation_fraction", "{:.4f}"),
    ]
    width = max(12, *(len(n) for n in names))
    lines = [f"{'metric (t >= ' + str(summary['metrics_after_s']) + ' s)':30s}"
             + "".join(f"{n:>{width + 2}s}" for n in names)]  # fmt: skip

    def cell(fmt: str, value: Any) -> str:  # a metric of no sample: "-", not nan
        return "-" if value is None or value != value else fmt.format(value)

    for label, key, fmt in rows:
        lines.append(
            f"{label:30s}" + "".join(f"{cell(fmt, v):>{width + 2}s}" for v in summary[key])
        )
    payload = cell("{:.4f}", summary["payload_error_rms"])
    lines.append(f"{'payload_error_rms (kg)':30s}{payload}")
    d = ", ".join(cell("{:.4f}", v) for v in summary["disturbance_error_rms"])
    lines.append(f"{'disturbance_error_rms (N·m)':30s}{d}")
    lines.append(f"{'ill_conditioned_steps':30s}{summary['ill_conditioned_steps']}")
    events = summary.get("payload_events", [])
    shown = "; ".join(
        f"t = {e['t']:.3f} s: {e['from']:.3f} -> "
        + ("?" if e["to"] is None or e["to"] != e["to"] else f"{e['to']:.3f}")
        + " kg"
        for e in events
    )
    lines.append(f"{'payload_events':30s}{len(events)}" + (f"  ({shown})" if events else ""))
    faults = summary.get("faults")
    if faults is not None:
        lines.append(_fault_line(faults))
    if summary.get("model"):
        lines.append(f"{'model':30s}{summary['model']}")
    if summary.get("plant"):
        lines.append(f"{'plant':30s}{summary['plant']}")
    lines.append(
        f"{'steps':30s}{summary['steps']}  (simulated {summary['sim_time_s']:.3f} s, "
        f"loop {summary['loop_wall_time_s']:.2f} s, total {summary.get('wall_time_s', 0):.2f} s"
        + (
            f", {summary['process_time_s']:.2f} s since smc-pin started)"
            if summary.get("process_time_s")
            else ")"
        )
    )
    for note in summary.get("notes", []):
        lines.append(f"note: {note}")
    for warning in summary.get("warnings", []):
        lines.append(f"WARNING: {warning}")
    if summary["diverged"]:
        lines.append(f"DIVERGED: {summary['divergence_reason']}")
    if summary.get("stopped"):
        lines.append(
            f"STOPPED: the reaction 'stop' ended the run at t = {summary['sim_time_s']:.3f} s"
        )
    if summary.get("interrupted"):
        lines.append("INTERRUPTED: results so far were written")
    return "\n".join(lines)


def _fault_line(faults: dict[str, Any]) -> str:
    """``faults  N injected, M detected (...), K false alarms``."""
    events = faults["events"]
    shown = "; ".join(
        f"{e['kind']} t = {e['t']:.3f} s "
        + (
            "after the run's end"
            if e.get("after_end")
            else "missed"
            if e["detected_t"] is None
            else f"-> {e['detected_kind']}"
            + (f" ({e['detected_mode']})" if e.get("detected_mode") else "")
            + f" at {e['detected_t']:.3f} s on {e['detected_joint']}"
            + (f" ({e['magnitude_estimate']:.3g})" if e["magnitude_estimate"] is not None else "")
        )
        for e in events
    )
    found = sum(e["detected_t"] is not None for e in events)
    late = sum(bool(e.get("after_end")) for e in events)
    text = f"{'faults':30s}{len(events) - late} injected"
    text += f" ({late} more due after the run's end)" if late else ""
    text += f", {found} detected"
    text += f" ({shown})" if events else ""
    return text + f", {faults['false_alarms']} false alarm(s)"
