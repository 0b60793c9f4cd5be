"""A sweep's report: sweep.md (a table of every run, the best and worst first) and one plot of
the main metric against each swept key."""

from __future__ import annotations

import math
import re
from functools import partial
from pathlib import Path
from typing import IO, Any

import numpy as np

from smc_pin.files import write_atomic, write_rows_csv, write_text_atomic


# -- reporting -------------------------------------------------------------------------------------
def write_report(out: Path, rows: list[dict[str, Any]], keys: list[str], metric: str) -> list[Path]:
    files = [write_rows_csv(out / "sweep.csv", rows)]
    ok = [r for r in rows if not r.get("error") and isinstance(r.get(metric), (int, float))
          and math.isfinite(r[metric])]  # fmt: skip
    failed = [r for r in rows if r.get("error")]
    ok.sort(key=lambda r: r[metric])
    cols = [f"set:{k}" for k in keys]
    head = ["run", *cols, metric]
    head += [h for h in ("tracking_max_max", "control_tv_per_s_max", "payload_error_rms")
             if h != metric]  # fmt: skip
    lines = [f"# Sweep: {len(rows)} runs, {len(failed)} failed; sorted by {metric}", ""]

    def table(title: str, sel: list[dict[str, Any]]) -> None:
        lines.extend([f"## {title}", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)])
        for r in sel:
            lines.append("| " + " | ".join(_cell(r.get(h, "")) for h in head) + " |")
        lines.append("")

    if len(ok) <= 10:  # best and worst would list the same rows
        table("All runs, best first", ok)
    else:
        table("Best", ok[:5])
        table("Worst", ok[::-1][:5])
    if failed:
        lines += ["## Failed", "", "| run | " + " | ".join(cols) + " | error |",
                  "|" + "---|" * (len(cols) + 2)]  # fmt: skip
        for r in failed:
            cells = " | ".join(_cell(r.get(c, "")) for c in cols)
            lines.append(f"| {r['run']} | {cells} | {str(r['error']).replace('|', '/')} |")
    lines += _fault_lines(ok)
    files.append(write_text_atomic(out / "sweep.md", "\n".join(lines) + "\n"))
    files += _plots(out, ok, keys, metric)
    return files


#: s, the delays the faults section counts detections within
FAULT_WINDOWS = (0.01, 0.03, 0.1)
#: the columns the faults section sums (a row resumed from an older run may lack one)
FAULT_COLUMNS = ("faults_injected", "faults_loaded", "faults_detected", "faults_isolated",
                 "false_alarms")  # fmt: skip


def _fault_lines(rows: list[dict[str, Any]]) -> list[str]:
    """The faults section of ``sweep.md``: what the runs' detection found, summed over the runs
    (none when no run has a ``faults`` block)."""
    runs = [r for r in rows if all(isinstance(r.get(k), int) for k in FAULT_COLUMNS)]
    if not runs:
        return []
    older = sum("faults_injected" in r for r in rows) - len(runs)
    faulty = [r for r in runs if r["faults_injected"] > 0]
    injected = sum(r["faults_injected"] for r in faulty)
    lines = ["## Faults", "", "| | runs | % |", "|---|---|---|"]

    def row(label: str, n: int, of: int) -> None:
        if of:  # a row of no runs says nothing
            lines.append(f"| {label} | {n} of {of} | {100 * n / of:.0f} |")

    def every(key: str, within: float = math.inf) -> int:
        """The fault runs where ``key`` counts every injected fault (detected: within s)."""
        return sum(r[key] == r["faults_injected"] and (r["fault_delay_max"] or 0.0) <= within
                   for r in faulty)  # fmt: skip

    row("runs with an injected fault", len(faulty), len(runs))
    row("every fault seen on a joint's residual (loaded)", every("faults_loaded"), len(faulty))
    row("every fault detected", every("faults_detected"), len(faulty))
    for window in FAULT_WINDOWS:
        row(f"every fault detected within {1000 * window:g} ms",
            every("faults_detected", window), len(faulty))  # fmt: skip
    row("every fault isolated", every("faults_isolated"), len(faulty))
    row("fault runs with a false alarm", sum(r["false_alarms"] > 0 for r in faulty), len(faulty))
    clean = [r for r in runs if r["faults_injected"] == 0]
    row("fault-free runs with a false alarm", sum(r["false_alarms"] > 0 for r in clean), len(clean))
    delays = [r["fault_delay_max"] for r in faulty if r["fault_delay_max"] is not None]
    lines += [
        "",
        f"{injected} faults injected, {sum(r['false_alarms'] for r in runs)} false alarms.",
    ]
    if older:
        lines.append(f"{older} runs without every column of this section are left out of it.")
    if delays:
        median, p95 = 1000 * np.percentile(delays, [50, 95])
        lines.append(f"Delay (a run's longest), median / p95: {median:.1f} / {p95:.1f} ms.")
    return [*lines, ""]


def _cell(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _save_png(fig: Any, fh: IO[bytes]) -> None:
    fig.savefig(fh, format="png")


def _plots(out: Path, rows: list[dict[str, Any]], keys: list[str], metric: str) -> list[Path]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    paths = []
    for key in keys:
        xs, ys = [], []
        for r in rows:
            x = r.get(f"set:{key}")
            if isinstance(x, (int, float)) and not isinstance(x, bool):
                xs.append(x)
                ys.append(r[metric])
        if not xs:
            continue
        fig = Figure(figsize=(6, 4))
        FigureCanvasAgg(fig)
        ax = fig.subplots()
        ax.scatter(xs, ys, s=18)
        ax.set_xlabel(key)
        ax.set_ylabel(metric)
        if min(ys) > 0 and max(ys) / min(ys) > 100:
            ax.set_yscale("log")
        ax.set_title(f"{metric} against {key}")
        fig.subplots_adjust(left=0.16, bottom=0.14, right=0.97, top=0.9)
        name = f"sweep_{re.sub(r'[^A-Za-z0-9_.-]', '_', key)}.png"
        paths.append(write_atomic(out / name, partial(_save_png, fig)))
    return paths
