"""The ``smc-pin`` command line: it parses arguments and calls the library, nothing more."""

from __future__ import annotations

import argparse
import gc
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

import smc_pin
from smc_pin import __version__
from smc_pin.control import CONTROLLERS, VELOCITY_SOURCES
from smc_pin.dynamics import load_robot, shipped_robot_names
from smc_pin.errors import ConfigError, SmcPinError
from smc_pin.files import write_text_atomic
from smc_pin.sim.plants import PLANTS


def _cmd_urdf(args: argparse.Namespace) -> int:
    # yourdfpy (and its trimesh) only for this command
    from smc_pin.dynamics.two_link import fit_table, format_fit_table, two_link_urdf

    path = write_text_atomic(Path(args.output), two_link_urdf())
    print(f"wrote {path}")
    print("Fit of the rigid two-link arm to the paper's eqs. (42)-(45):")
    print(format_fit_table(fit_table()))
    return 0


def _cmd_robots(args: argparse.Namespace) -> int:

    if args.name is None:
        print(f"{'name':28s} {'joints':>6s}  {'suggested payload frame':28s} movable joints")
        for name in shipped_robot_names(short_only=not args.all):
            try:
                robot = load_robot(name)
            except SmcPinError as exc:
                print(f"{name:28s} {'-':>6s}  (not loadable: {exc})")
                continue
            frame = robot.suggested_payload_frame()
            print(f"{name:28s} {robot.nv:6d}  {frame:28s} {', '.join(robot.joint_names)}")
        return 0
    robot = load_robot(args.name)
    print(f"{robot.name}: {robot.nv} movable joints")
    print(
        f"{'joint':28s} {'lower':>9s} {'upper':>9s} {'velocity':>9s} {'effort':>9s} {'damping':>8s}"
    )
    for i, j in enumerate(robot.joint_names):
        print(
            f"{j:28s} {robot.position_lower[i]:9.3f} {robot.position_upper[i]:9.3f} "
            f"{robot.velocity_limit[i]:9.3f} {robot.torque_limit[i]:9.3f} {robot.friction[i]:8.3f}"
        )
    print("frames:", ", ".join(robot.frame_names))
    print(f"suggested payload frame: {robot.suggested_payload_frame()}")
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from smc_pin.apps.run import run_config_file

    result = run_config_file(
        Path(args.config),
        out=args.out,
        overrides=args.set or [],
        progress=not args.quiet,
        viz=True if args.viz else None,
        html=False if args.no_html else None,
        started=smc_pin.STARTED_AT,
    )
    return 0 if not result.summary.get("diverged") else 1


def _cmd_view(args: argparse.Namespace) -> int:
    from smc_pin.apps.run import view_run

    view_run(Path(args.run_dir), speed=args.speed, hold=args.hold)
    return 0


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from smc_pin.apps.calibration import calibrate

    if args.plan:
        from smc_pin.apps.calibration.plan import plan

        if args.from_log or args.validate_on:
            raise ConfigError("--plan: plans the excitation only (no --from-log, --validate-on)")
        plan(Path(args.config), args.out, overrides=args.set or [])
        return 0

    calibrate(
        Path(args.config), args.out, overrides=args.set or [],
        from_log=[Path(f) for f in args.from_log or []], progress=not args.quiet,
        validate_on=Path(args.validate_on) if args.validate_on else None,
    )  # fmt: skip
    return 0


def _cmd_identify(args: argparse.Namespace) -> int:
    from smc_pin.apps.identify import identify

    identify(Path(args.config), Path(args.from_log), args.out, overrides=args.set or [],
             progress=not args.quiet)  # fmt: skip
    return 0


def _cmd_init(args: argparse.Namespace) -> int:
    from smc_pin.apps.init import write_starter

    path = write_starter(args.robot, Path(args.out) if args.out else None)
    if path is not None:
        print(f"wrote {path}: smc-pin run {path}")
    return 0


def _cmd_export(args: argparse.Namespace) -> int:

    from smc_pin.output.log_csv import log_to_csv

    run_dir = Path(args.run_dir)
    for name in ("log.npz", "summary.json"):
        if not (run_dir / name).is_file():
            raise SmcPinError(f"{run_dir} is not a results folder: {name} is missing")
    with np.load(run_dir / "log.npz") as data:
        log = {k: data[k] for k in data.files}
    names = json.loads((run_dir / "summary.json").read_text()).get("joint_names", [])
    path = log_to_csv(log, names, Path(args.output) if args.output else run_dir / "log.csv")
    print(f"wrote {path} ({len(log['t'])} rows)")
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from smc_pin.apps.compare import run_compare

    run_compare(Path(args.config), args.controllers, args.velocity, args.set or [], args.out)
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from smc_pin.apps.sweep import run_sweep

    return run_sweep(
        Path(args.config), args.grid or [], args.random or [], args.seeds, args.workers,
        args.scheduler, args.out, args.keep_runs, args.set or [], args.metric,
    )  # fmt: skip


def _cmd_bench(args: argparse.Namespace) -> int:
    from smc_pin.apps.bench import main as bench_main
    from smc_pin.apps.bench import parse_chains, parse_list

    bench_main(
        as_json=args.json, steps=args.steps, robots=parse_list(args.robots),
        chains=parse_chains(args.chains), cpu=args.cpu, plant=args.plant,
        overrides=args.set or [],
    )  # fmt: skip
    return 0


def _add_run(sub: Any) -> None:
    """``smc-pin run``."""
    run = sub.add_parser("run", help="simulate a config and write its results")
    run.add_argument("config", help="YAML config file")
    run.add_argument("--out", help="results folder (default runs/<config>-<UTC time>)")
    run.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override a config value, e.g. --set model.error=0 (VALUE is YAML); repeatable",
    )
    run.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    run.add_argument(
        "--viz", action="store_true", help="show the run live in MeshCat (127.0.0.1 only)"
    )
    run.add_argument("--no-html", action="store_true", help="do not write animation.html")
    run.set_defaults(func=_cmd_run)


def _add_view(sub: Any) -> None:
    """``smc-pin view``."""
    view = sub.add_parser("view", help="replay a saved run in a live MeshCat viewer")
    view.add_argument("run_dir", help="a results folder of smc-pin run")
    view.add_argument("--speed", type=float, default=1.0, help="replay speed (1 = real time)")
    view.add_argument(
        "--hold",
        type=float,
        default=float("inf"),
        help="seconds to keep the viewer open after the replay (default: until Ctrl-C)",
    )
    view.set_defaults(func=_cmd_view)


def _add_calibrate(sub: Any) -> None:
    """``smc-pin calibrate``."""
    cal = sub.add_parser("calibrate", help="identify the robot's own dynamics (base parameters)")
    cal.add_argument("config", help="YAML config file (its robot, plant, sensor, calibration)")
    cal.add_argument("--out", required=True, help="results folder (must not exist or be empty)")
    cal.add_argument("--set", action="append", metavar="KEY=VALUE", help="override (repeatable)")
    cal.add_argument(
        "--from-log", metavar="FILE", action="append",
        help="identify from recorded data: a log.npz of smc-pin run, or a CSV with t, "
        "q_<joint>..., tau_<joint>... or i_<joint>..., optionally dq_<joint>... (no "
        "simulation; repeat to stack logs)",
    )  # fmt: skip
    cal.add_argument(
        "--plan", action="store_true",
        help="plan the excitations and write them (excitation.csv...) for a robot to track; "
        "nothing is run",
    )  # fmt: skip
    cal.add_argument(
        "--validate-on",
        metavar="FILE",
        help="a log for validation only (default: the second half of each --from-log)",
    )
    cal.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    cal.set_defaults(func=_cmd_calibrate)


def _add_identify(sub: Any) -> None:
    """``smc-pin identify``."""
    ident = sub.add_parser(
        "identify", help="replay the configured identifier on a recorded log (payload, d)"
    )
    ident.add_argument("config", help="YAML config file (its robot, model, identifier)")
    ident.add_argument(
        "--from-log", required=True, metavar="FILE",
        help="a log.npz of smc-pin run, or a CSV with t, q_<joint>..., tau_<joint>... or "
        "i_<joint>... (read as smc-pin calibrate reads it)",
    )  # fmt: skip
    ident.add_argument("--out", required=True, help="results folder (must not exist or be empty)")
    ident.add_argument("--set", action="append", metavar="KEY=VALUE", help="override (repeatable)")
    ident.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    ident.set_defaults(func=_cmd_identify)


def _add_init(sub: Any) -> None:
    """``smc-pin init``."""
    init = sub.add_parser("init", help="write a starter config for a robot (a name or a URDF)")
    init.add_argument("robot", help="a shipped robot's name (smc-pin robots) or a URDF path")
    init.add_argument("--out", metavar="FILE", help="write it here (default: print it)")
    init.set_defaults(func=_cmd_init)


def _add_export(sub: Any) -> None:
    """``smc-pin export``."""
    export = sub.add_parser("export", help="write a run's log.npz as a CSV (log.csv)")
    export.add_argument("run_dir", help="a results folder of smc-pin run")
    export.add_argument("-o", "--output", help="the CSV file (default RUN_DIR/log.csv)")
    export.set_defaults(func=_cmd_export)


def _add_compare(sub: Any) -> None:
    """``smc-pin compare``."""
    cmp_ = sub.add_parser("compare", help="run several controllers on one scenario")
    cmp_.add_argument("config", help="YAML config file")
    cmp_.add_argument(
        "--controllers",
        help=f"comma-separated: {', '.join(CONTROLLERS.names())} (default: all)",
    )
    cmp_.add_argument(
        "--velocity", help=f"comma-separated velocity sources: {', '.join(VELOCITY_SOURCES)}"
    )
    cmp_.add_argument("--set", action="append", metavar="KEY=VALUE", help="override (repeatable)")
    cmp_.add_argument("--out", help="results folder (default runs/<config>-compare-<UTC time>)")
    cmp_.set_defaults(func=_cmd_compare)


def _add_sweep(sub: Any) -> None:
    """``smc-pin sweep``."""
    sw = sub.add_parser("sweep", help="grids and Monte Carlo draws of runs on Dask")
    sw.add_argument("config", help="YAML config file")
    sw.add_argument("--grid", action="append", metavar="KEY=V1,V2,...", help="a swept key")
    sw.add_argument(
        "--random", action="append", metavar="KEY=DIST",
        help="a random key: uniform(a,b), loguniform(a,b), normal(mu,s), randint(a,b), choice(...)",
    )  # fmt: skip
    sw.add_argument("--seeds", type=int, default=0, help="N seeded random draws per grid point")
    where = sw.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=2, help="LocalCluster worker processes")
    where.add_argument("--scheduler", help="address of an existing Dask scheduler")
    sw.add_argument("--out", help="results folder (re-use it to resume)")
    sw.add_argument("--keep-runs", action="store_true", help="keep every run's full results")
    sw.add_argument("--set", action="append", metavar="KEY=VALUE", help="override for all runs")
    sw.add_argument("--metric", default="tracking_max_max", help="main metric (sweep.md, plots)")
    sw.set_defaults(func=_cmd_sweep)


def _add_urdf(sub: Any) -> None:
    """``smc-pin urdf``."""
    urdf = sub.add_parser("urdf", help="generate a URDF")
    urdf.add_argument("which", choices=["two-link"], help="which robot")
    urdf.add_argument("-o", "--output", default="urdf/two_link.urdf", help="output path")
    urdf.set_defaults(func=_cmd_urdf)


def _add_robots(sub: Any) -> None:
    """``smc-pin robots``."""
    robots = sub.add_parser("robots", help="list robots shipped by example-robot-data")
    robots.add_argument("name", nargs="?", help="show one robot's joints, limits and frames")
    robots.add_argument(
        "--all", action="store_true", help="list every shipped URDF, not only short names"
    )
    robots.set_defaults(func=_cmd_robots)


def _add_bench(sub: Any) -> None:
    """``smc-pin bench``."""
    bench = sub.add_parser("bench", help="step-cost benchmark against the Pinocchio floor")
    bench.add_argument("--json", action="store_true", help="print JSON instead of a table")
    bench.add_argument("--steps", type=int, default=3000, help="timed steps per robot")
    bench.add_argument("--robots", default="two_link,ur5,panda", help="shipped configs to time")
    bench.add_argument("--chains", default="2,6,12,24,40", help="joint counts of generated chains")
    bench.add_argument("--cpu", type=int, help="pin the process to this CPU (Linux)")
    bench.add_argument(
        "--plant", default="pinocchio", choices=list(PLANTS.names()),
        help="the plant engine the full step integrates (default pinocchio)",
    )  # fmt: skip
    bench.add_argument(
        "--set", action="append", metavar="KEY=VALUE",
        help="override a value of every benchmarked config (repeatable)",
    )  # fmt: skip
    bench.set_defaults(func=_cmd_bench)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="smc-pin",
        description="Adaptive smooth sliding-mode observer-controller with payload identification "
        "on any URDF robot (Pinocchio).",
    )
    parser.add_argument("--debug", action="store_true", help="show tracebacks of errors")
    parser.add_argument("--version", action="version", version=f"smc-pin {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    for add in (
        _add_run,
        _add_view,
        _add_calibrate,
        _add_identify,
        _add_init,
        _add_export,
        _add_compare,
        _add_sweep,
        _add_urdf,
        _add_robots,
        _add_bench,
    ):
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except SmcPinError as exc:
        if args.debug:
            raise
        print(f"smc-pin: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("smc-pin: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `smc-pin robots | head`
        sys.stderr.close()
        return 0


def console() -> int:
    """The ``smc-pin`` console script: :func:`main`, then a quick exit.

    The process ends right after, and the interpreter's last garbage collection would walk
    every object the imports created (0.1–0.2 s measured); freezing them first skips that walk.
    Objects are still released and files closed as usual.
    """
    code = main()
    gc.freeze()
    return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(console())
