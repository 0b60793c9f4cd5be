"""``smc-pin sweep``: grids and Monte Carlo draws of runs, executed on Dask's distributed engine.

Each run is a normal run (the config with a set of ``--set`` overrides). Runs are submitted to a
Dask ``LocalCluster`` (N worker processes on this machine) or to an existing scheduler; the same
code scales from a laptop to a cluster. Each finished run leaves ``runs/<id>/summary.json`` in
the output folder (and its full results with ``keep_runs``), so re-running with the same output
folder skips what is done (resume), and Ctrl-C keeps every finished row.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import logging
import math
import re
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from tqdm import tqdm

from smc_pin.apps.results import write_results
from smc_pin.apps.run import build, run
from smc_pin.apps.run_checks import fault_metrics
from smc_pin.apps.sweep_report import write_report
from smc_pin.errors import ConfigError, SmcPinError, listing, suggest
from smc_pin.files import write_text_atomic
from smc_pin.setup.build import load_setup
from smc_pin.setup.loading import load_config
from smc_pin.sim.metrics import flatten_summary


# -- the runs --------------------------------------------------------------------------------------
def split_values(text: str) -> list[str]:
    """``"1,2,[3,4]"`` -> ``["1", "2", "[3,4]"]``: commas inside brackets or quotes do not split."""
    items, depth, quote, start = [], 0, "", 0
    for i, ch in enumerate(text):
        if quote:
            quote = "" if ch == quote else quote
        elif ch in ("'", '"'):
            quote = ch
        elif ch in "[{(":
            depth += 1
        elif ch in "]})":
            depth -= 1
        elif ch == "," and depth == 0:
            items.append(text[start:i].strip())
            start = i + 1
    items.append(text[start:].strip())
    return [x for x in items if x]


def parse_grid(specs: Sequence[str]) -> dict[str, list[Any]]:
    """``["observer.k=5,10", "controller.psi=10,20"]`` -> ``{key: [values...]}`` (values YAML)."""
    grid: dict[str, list[Any]] = {}
    for spec in specs:
        if "=" not in spec:
            raise ConfigError(f"--grid {spec!r}: expected KEY=V1,V2,...")
        key, values = spec.split("=", 1)
        try:
            parsed = [yaml.safe_load(v) for v in split_values(values)]
        except yaml.YAMLError as exc:
            raise ConfigError(f"--grid {spec!r}: a value is not valid YAML ({exc})") from None
        if not parsed:
            raise ConfigError(f"--grid {spec!r}: no values")
        grid[key.strip()] = parsed
    return grid


_DIST = re.compile(r"^\s*(uniform|loguniform|normal|randint|choice)\s*\((.*)\)\s*$")


@dataclass(frozen=True)
class Distribution:
    """A random draw for ``--random KEY=DIST``: uniform(a, b), loguniform(a, b), normal(mu, s),
    randint(a, b) (inclusive), choice(v1, v2, ...). Parsed by a regular expression, never eval."""

    kind: str
    args: tuple[Any, ...]

    @staticmethod
    def parse(text: str) -> Distribution:
        m = _DIST.match(text)
        if m is None:
            raise ConfigError(
                f"--random distribution {text!r}: expected uniform(a, b), loguniform(a, b), "
                "normal(mu, sigma), randint(a, b) or choice(v1, v2, ...)"
            )
        kind = m.group(1)
        try:
            args = tuple(yaml.safe_load(x) for x in split_values(m.group(2)))
        except yaml.YAMLError as exc:
            raise ConfigError(f"--random {text!r}: {exc}") from None
        numeric = all(isinstance(a, (int, float)) and not isinstance(a, bool) for a in args)
        if kind != "choice" and (len(args) != 2 or not numeric):
            raise ConfigError(f"--random {text!r}: {kind} takes two numbers")
        if kind == "loguniform" and not (0 < args[0] < args[1]):
            raise ConfigError(f"--random {text!r}: loguniform needs 0 < a < b")
        if kind == "choice" and not args:
            raise ConfigError(f"--random {text!r}: choice needs at least one value")
        return Distribution(kind, args)

    def draw(self, rng: np.random.Generator) -> Any:
        a = self.args
        if self.kind == "uniform":
            return float(rng.uniform(a[0], a[1]))
        if self.kind == "loguniform":
            return float(math.exp(rng.uniform(math.log(a[0]), math.log(a[1]))))
        if self.kind == "normal":
            return float(rng.normal(a[0], a[1]))
        if self.kind == "randint":
            return int(rng.integers(int(a[0]), int(a[1]) + 1))
        return a[int(rng.integers(len(a)))]


def parse_random(specs: Sequence[str]) -> dict[str, Distribution]:
    out = {}
    for spec in specs:
        if "=" not in spec:
            raise ConfigError(
                f"--random {spec!r}: expected KEY=DIST, e.g. model.error=uniform(0,0.2)"
            )
        key, dist = spec.split("=", 1)
        out[key.strip()] = Distribution.parse(dist)
    return out


def plan_runs(
    grid: dict[str, list[Any]], random: dict[str, Distribution], seeds: int
) -> list[dict[str, Any]]:
    """Every run as {key: value}: the grid's Cartesian product, times ``seeds`` seeded draws.

    Draw i uses ``numpy.random.default_rng(i)`` for the random keys and sets ``sensor.seed = i``,
    so the same command gives the same runs.
    """
    keys = list(grid)
    combos = [dict(zip(keys, values, strict=True)) for values in itertools.product(*grid.values())]
    if seeds <= 0 and not random:
        return combos
    runs = []
    for combo in combos:
        for i in range(max(seeds, 1)):
            rng = np.random.default_rng(i)
            run = dict(combo)
            for key, dist in random.items():
                run[key] = dist.draw(rng)
            if seeds > 0:
                run.setdefault("sensor.seed", i)
            runs.append(run)
    return runs


def run_id(values: dict[str, Any]) -> str:
    """A stable name for a run: the hash of its overrides."""
    text = json.dumps(values, sort_keys=True, default=str)
    return hashlib.sha1(text.encode("utf-8")).hexdigest()[:12]


def overrides_of(values: dict[str, Any]) -> list[str]:
    return [f"{k}={json.dumps(v)}" for k, v in values.items()]


def execute_run(
    config: str, base_overrides: list[str], values: dict[str, Any], out_dir: str, keep: bool
) -> dict[str, Any]:
    """One run (in a Dask worker): returns its row and writes runs/<id>/summary.json."""

    rid = run_id(values)
    folder = Path(out_dir) / "runs" / rid
    row: dict[str, Any] = {"run": rid, **{f"set:{k}": v for k, v in values.items()}}
    start = time.perf_counter()
    try:
        cfg, base = load_config(Path(config), [*base_overrides, *overrides_of(values)])
        setup = build(cfg, base)
        result, summary = run(setup)
        row["error"] = summary["divergence_reason"] if summary["diverged"] else ""
        row.update(flatten_summary(summary))
        if keep:
            write_results(folder, setup, result, summary)
    except SmcPinError as exc:
        row["error"] = " / ".join(line.strip() for line in str(exc).splitlines() if line.strip())
        row["diverged"] = None
    except Exception as exc:  # a bug must not end the sweep: record it on the row
        row["error"] = f"{type(exc).__name__}: {exc}"
        row["diverged"] = None
    row["run_wall_time_s"] = time.perf_counter() - start
    write_text_atomic(folder / "summary.json", json.dumps(row, default=_json_default) + "\n")
    return row


def _finished_rows(out: Path, runs: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """The rows of the planned runs whose ``runs/<id>/summary.json`` exists in ``out``."""
    rows = {}
    for values in runs:
        rid = run_id(values)
        done = out / "runs" / rid / "summary.json"
        if done.is_file():
            rows[rid] = json.loads(done.read_text())
    return rows


def _json_default(x: Any) -> Any:
    if isinstance(x, np.generic):
        return x.item()
    return str(x)


# -- execution -------------------------------------------------------------------------------------
# longer than ~60 lines: the cluster's life (start, submit, gather, close) in one block
def sweep(
    config: Path,
    runs: list[dict[str, Any]],
    out: Path,
    *,
    base_overrides: Sequence[str] = (),
    workers: int = 2,
    scheduler: str | None = None,
    keep_runs: bool = False,
    progress: bool = True,
    echo: Callable[[str], None] = print,
) -> tuple[list[dict[str, Any]], bool]:
    """Run every planned run on Dask; returns (rows in plan order, interrupted)."""
    from dask.distributed import Client, LocalCluster, as_completed

    out.mkdir(parents=True, exist_ok=True)
    rows = _finished_rows(out, runs)
    todo = [v for v in runs if run_id(v) not in rows]
    if rows:
        echo(f"resuming: {len(rows)} of {len(runs)} runs already done in {out}")
    interrupted = False
    if todo:
        cluster = None
        if scheduler is None:
            cluster = LocalCluster(
                n_workers=workers, threads_per_worker=1, processes=True,
                host="127.0.0.1", dashboard_address=None, silence_logs=logging.ERROR,
            )  # fmt: skip
        client = Client(cluster if cluster is not None else scheduler)
        futures = []
        try:
            futures = [
                client.submit(execute_run, str(config.resolve()), list(base_overrides), v,
                              str(out.resolve()), keep_runs, key=f"run-{run_id(v)}", pure=False)
                for v in todo
            ]  # fmt: skip
            bar = None
            if progress:
                bar = tqdm(total=len(runs), initial=len(rows), unit="run", desc="sweep")
            for future in as_completed(futures):
                row = future.result()
                rows[row["run"]] = row
                if bar is not None:
                    bar.update(1)
            if bar is not None:
                bar.close()
        except KeyboardInterrupt:
            interrupted = True
            for f in futures:
                f.cancel()
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
        if interrupted:
            # A run can finish in its worker (its summary.json written whole) while its result is
            # still on the way to this process; the file on disk is the record, so keep it too.
            rows.update(_finished_rows(out, [v for v in todo if run_id(v) not in rows]))
            echo(f"interrupted: {len(rows)} of {len(runs)} runs finished and kept")
    ordered = [rows[run_id(v)] for v in runs if run_id(v) in rows]
    return ordered, interrupted


def run_sweep(
    config: Path,
    grid: Sequence[str],
    random: Sequence[str],
    seeds: int,
    workers: int,
    scheduler: str | None,
    out: str | Path | None,
    keep_runs: bool,
    overrides: Sequence[str],
    metric: str,
    echo: Callable[[str], None] = print,
) -> int:
    """``smc-pin sweep``: returns the exit code (0, or 130 when interrupted)."""

    grid_values = parse_grid(grid)
    dists = parse_random(random)
    if workers < 1:
        raise ConfigError(f"--workers must be at least 1, got {workers}")
    runs = plan_runs(grid_values, dists, seeds)
    if not runs:
        raise ConfigError("the sweep has no runs: give --grid, --random or --seeds")
    load_config(config, list(overrides))  # fail early on a bad base config
    # every swept key against the schema, before any worker starts (a typo fails every run)
    for key in [*grid_values, *dists]:
        try:
            load_config(config, [*overrides, *overrides_of({key: runs[0][key]})])
        except ConfigError as exc:
            raise ConfigError(f"--grid/--random {key!r}: {exc}") from None
    check_metric(config, list(overrides), metric)
    if out is None:
        stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
        out = Path("runs") / f"{config.stem}-sweep-{stamp}"
    out = Path(out)
    echo(f"sweep: {len(runs)} runs -> {out}")
    rows, interrupted = sweep(
        config, runs, out, base_overrides=overrides, workers=workers, scheduler=scheduler,
        keep_runs=keep_runs, echo=echo,
    )  # fmt: skip
    keys = list(grid_values) + list(dists)
    write_report(out, rows, keys, metric)
    echo((out / "sweep.md").read_text())
    echo(f"results: {out}")
    if interrupted:
        return 130
    if rows and all(r.get("error") for r in rows):
        echo(f"smc-pin sweep: every one of the {len(rows)} runs failed (sweep.md lists why)")
        return 1
    return 0


def metric_names(config: Path, overrides: list[str]) -> list[str]:
    """The numeric columns a run of ``config`` gives (from a run of a few samples, without the
    injected faults, which act later than it lasts: their columns are added)."""

    cfg, _ = load_config(config, overrides)
    probe = [*overrides, "sim.duration=0.005", "metrics.after=0"]
    if cfg.plant.faults:
        probe.append("plant.faults=[]")
    _, summary = run(load_setup(config, probe))
    flat = flatten_summary(summary)
    names = {k for k, v in flat.items() if isinstance(v, (int, float)) and k != "steps"}
    if cfg.plant.faults:
        names |= set(fault_metrics({"events": [], "false_alarms": 0}))
    return sorted(names)


def check_metric(config: Path, overrides: list[str], metric: str) -> None:
    """Refuse a ``--metric`` that no run has, listing those that exist."""
    names = metric_names(config, overrides)
    if metric not in names:
        raise ConfigError(
            f"--metric {metric!r}: no such metric.{suggest(metric, names)} "
            f"Metrics: {listing(names, 80)}"
        )
