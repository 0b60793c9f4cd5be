"""A sweep's report: sweep.md (a table of every run, the best and worst first) and one plot of
the main metric against each swept key."""

from __future__ import annotations

import math
import re
from functools import partial
from pathlib import Path
from typing import IO, Any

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
    files.append(write_text_atomic(out / "sweep.md", "\n".join(lines) + "\n"))
    files += _plots(out, ok, keys, metric)
    return files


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
