"""From a built setup to a finished run: simulate, measure, write the result files.

Building the objects from a config is :mod:`smc_pin.setup.build`; the CLI calls this module, the
algorithms never see it.

The summary's faults, warnings and limit excursions are :mod:`smc_pin.apps.run_checks`; the
result files :mod:`smc_pin.apps.results`.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from threading import Thread
from typing import Any

import numpy as np
from tqdm import tqdm

from smc_pin.apps.results import (
    format_summary,
    jsonable,
    prepare_out_dir,
    write_results,
)
from smc_pin.apps.run_checks import (
    estimate_warnings,
    fault_block,
    fault_metrics,
    fault_warnings,
    limit_excursions,
    missing_metrics,
    saturation_warnings,
)
from smc_pin.control.events import Detection
from smc_pin.dynamics.interface import Array
from smc_pin.errors import ConfigError
from smc_pin.files import write_text_atomic
from smc_pin.output.replay import write_animation
from smc_pin.setup.build import Setup, build, build_robot
from smc_pin.setup.loading import load_config
from smc_pin.sim.metrics import summarize
from smc_pin.sim.simulation import SimulationResult

__all__ = ["RunResult", "Setup", "build", "run", "run_config_file", "view_run", "write_results"]


@dataclass
class RunResult:
    setup: Setup
    sim: SimulationResult
    summary: dict[str, Any]
    out_dir: Path | None = None
    files: list[Path] = field(default_factory=list)


# longer than ~60 lines: the summary's keys are gathered in one place
def run(
    setup: Setup,
    progress: bool = False,
    callbacks: list[Callable[[int, dict[str, Array]], None]] | None = None,
) -> tuple[SimulationResult, dict[str, Any]]:
    """Simulate a built setup and summarise it."""
    bar = None
    callbacks = list(callbacks or [])
    if progress:
        total = int(round(setup.settings.duration / setup.settings.control_dt))
        bar = tqdm(total=total, unit="step", unit_scale=True, desc="simulating", leave=False)
        every = max(1, total // 200)

        def tick(k: int, log: dict[str, Array]) -> None:
            if (k + 1) % every == 0:
                bar.update(every)

        callbacks.append(tick)

    try:
        result = setup.closed_loop().run(callbacks)
    finally:
        if bar is not None:
            bar.close()
    summary = summarize(
        result.log, after=setup.config.metrics.after, torque_limit=setup.torque_limit
    )
    events = setup.events if setup.events is not None else setup.controller.events
    warnings = list(setup.warnings)
    warnings += estimate_warnings(setup, result.log, summary)
    warnings += saturation_warnings(summary, setup.robot.joint_names)
    excursions = limit_excursions(result.log, setup)
    warnings += [
        f"joint {e['joint']!r} left its position limits at t = {e['t']:.4f} s, by up to "
        f"{e['by']:.4g} ({setup.config.plant.engine} plant"
        + (", which has no joint stops)" if setup.config.plant.engine == "pinocchio" else ")")
        for e in excursions
    ]
    warnings += missing_metrics(setup, result)
    com_hat = getattr(setup.controller.identifier, "com_hat", None)
    if com_hat is not None:  # identifier.payload: mass_com
        summary["payload_com_estimate"] = [float(c) for c in com_hat]
        summary["payload_com_true"] = list(
            setup.config.plant.payload_com or setup.config.robot.payload_com
        )
    faults = fault_block(setup, result)
    if faults is not None:
        summary["faults"] = faults
        summary.update(fault_metrics(faults))
        warnings += fault_warnings(faults)
    summary.update(
        limit_excursions=excursions,
        ill_conditioned_steps=setup.controller.ill_conditioned_steps,
        ill_conditioned_fraction=setup.controller.ill_conditioned_steps / max(result.steps, 1),
        payload_events=[e.as_dict() for e in events.events] if events is not None else [],
        plant_engine=setup.config.plant.engine,
        model=describe_model(setup),
        plant=describe_plant(setup),
        diverged=result.diverged,
        divergence_reason=result.reason if result.diverged else "",
        interrupted=result.interrupted,
        stopped=result.stopped,
        steps=result.steps,
        sim_time_s=result.steps * setup.settings.control_dt,
        loop_wall_time_s=result.loop_wall_time_s,
        joint_names=setup.robot.joint_names,
        joint_units=setup.robot.joint_units,
        warnings=warnings,
        notes=list(setup.notes),
    )
    return result, summary


def describe_model(setup: Setup) -> str:
    """One line on the controller's model: nominal (with its error), another URDF, or a
    calibration."""
    mc = setup.config.model
    calibration = getattr(setup.controller_model, "calibration", None)
    if calibration:
        return (
            f"calibrated ({calibration}; model.error {mc.error:g} is the nominal it started from)"
        )
    where = f"URDF {mc.urdf}" if mc.urdf else mc.dynamics
    seed = f", seed {mc.seed}" if mc.seed is not None else ""
    return f"{where}, model.error {mc.error:g}{seed}"


def describe_plant(setup: Setup) -> str:
    """One line on what the plant is, for the summary: its engine and what it adds."""
    pc = setup.config.plant
    if pc.engine == "pinocchio":
        what = "RK4" if pc.dynamics == "urdf" else "RK4 on the paper's closed form"
        coulomb = getattr(setup.plant, "coulomb", None)
        dry = (
            f", dry friction {pc.coulomb_friction}" if coulomb is not None and coulomb.any() else ""
        )
        return f"pinocchio ({what}, {setup.config.sim.substeps} step(s) per period{dry})"
    plant: Any = setup.plant
    mc = pc.mujoco
    extras = [f"{mc.integrator}, {plant.steps} step(s) of {plant.timestep:g} s per period"]
    if plant.armature.any():
        extras.append(f"armature up to {plant.armature.max():g} kg·m²")
    if plant.frictionloss.any():
        extras.append(f"dry friction up to {plant.frictionloss.max():g} N·m")
    if mc.damping is not None:
        extras.append(f"damping up to {plant.damping.max():g} N·m·s/rad")
    extras.append("joint limits on" if plant.joint_limits else "joint limits off")
    return f"mujoco ({', '.join(extras)})"


def _simulate_live(
    setup: Setup, progress: bool, echo: Callable[[str], None]
) -> tuple[SimulationResult, dict[str, Any]]:
    """The run with a live MeshCat view; the server is closed on every way out."""
    from smc_pin.viz import LiveViewer

    vc = setup.config.viz
    m_ref = float(np.max(setup.scenario.payload(np.linspace(0, setup.settings.duration, 200))))
    with LiveViewer(
        setup.robot, ghost=vc.ghost, payload_radius=vc.payload_radius, payload_mass_ref=m_ref
    ) as viewer:
        echo(f"MeshCat viewer (local only): {viewer.url}")
        q0 = setup.q0
        m0 = float(setup.scenario.payload(np.zeros(1))[0])  # (a pick-and-place starts empty)
        viewer.show(q0, setup.reference.sample(np.zeros(1))[0][0], m0, t=0.0)
        if vc.start_delay > 0:
            echo(f"starting in {vc.start_delay:g} s (viz.start_delay)")
            time.sleep(vc.start_delay)
        streamer = viewer.streamer(
            speed=vc.speed, fps=vc.fps, detections=lambda: setup.controller.detections
        )
        result, summary = run(setup, progress=progress, callbacks=[streamer])
        if vc.hold > 0 and not result.interrupted:
            echo(f"keeping the viewer open for {vc.hold:g} s (viz.hold; Ctrl-C to stop)")
            try:
                time.sleep(vc.hold)
            except KeyboardInterrupt:
                pass
    return result, summary


def run_config_file(
    path: Path,
    out: str | Path | None = None,
    overrides: list[str] | None = None,
    progress: bool = True,
    echo: Callable[[str], None] = print,
    viz: bool | None = None,
    html: bool | None = None,
    started: float | None = None,
) -> RunResult:
    """``smc-pin run``: load, build, simulate (optionally live in MeshCat), write, summarise.

    ``started``: a ``time.perf_counter()`` stamp of the program's start (the CLI passes the
    moment smc_pin was first imported); the summary then gives ``process_time_s`` from it.
    """
    start = time.perf_counter()
    cfg, base = load_config(path, overrides)
    if viz is not None:
        cfg.viz.meshcat = viz
    if html is not None:
        cfg.viz.html = html
    setup = build(cfg, base)
    setup.resolved["viz"] = cfg.viz.model_dump(mode="json")
    out_dir = prepare_out_dir(out, Path(path))
    # Helpers warm up (imports, caches) on the other core while the loop runs, then write the
    # figures and the replay while this process writes the log; each falls back to this process.
    from smc_pin.output.background import BackgroundWriter

    helpers = {"figures": BackgroundWriter("figures", setup.resolved)}
    if cfg.viz.html:
        helpers["replay"] = BackgroundWriter("replay", setup.resolved)
    try:
        if cfg.viz.meshcat:
            result, summary = _simulate_live(setup, progress, echo)
        else:
            result, summary = run(setup, progress=progress)
        summary["wall_time_s"] = time.perf_counter() - start
        files = _write_with_helpers(out_dir, setup, result, summary, helpers, echo)
    finally:
        for helper in helpers.values():
            helper.close()
    summary["wall_time_s"] = time.perf_counter() - start
    if started is not None:
        summary["process_time_s"] = time.perf_counter() - started
    write_text_atomic(out_dir / "summary.json", json.dumps(jsonable(summary), indent=2) + "\n")
    echo(format_summary(summary))
    echo(f"results: {out_dir}")
    if (out_dir / "animation.html").is_file():
        echo(f"replay:  {out_dir / 'animation.html'} (open in any browser)")
    if result.interrupted:
        raise KeyboardInterrupt
    return RunResult(setup=setup, sim=result, summary=summary, out_dir=out_dir, files=files)


def _write_with_helpers(
    out_dir: Path,
    setup: Setup,
    result: SimulationResult,
    summary: dict[str, Any],
    helpers: dict[str, Any],
    echo: Callable[[str], None],
) -> list[Path]:
    """The result files; each figure and the replay through its helper (a thread waits on
    each), while this process writes the log; what a helper could not do is done here."""

    if result.steps <= 1:
        return write_results(out_dir, setup, result, summary)
    figure_args: dict[str, Any] = {
        "log": result.log, "joint_names": setup.robot.joint_names,
        "units": setup.robot.joint_units, "faults": summary.get("faults"),
        "torque_limit": setup.torque_limit, "title": f"{setup.robot.name}: {out_dir.name}",
    }  # fmt: skip
    which = ("tracking", "identification") + (("faults",) if "faults" in summary else ())
    jobs: dict[str, Any] = {"figures": {**figure_args, "which": which}}
    if "replay" in helpers:
        jobs["replay"] = replay_log(result.log, summary)
    problems: dict[str, str] = {}
    threads = [
        Thread(
            target=lambda k=kind: problems.__setitem__(k, helpers[k].write(out_dir, jobs[k])),
            daemon=True,  # never keeps the interpreter alive after Ctrl-C
        )
        for kind in jobs
    ]
    for thread in threads:
        thread.start()
    files = write_results(out_dir, setup, result, summary, figures=())
    for thread in threads:
        thread.join()
    for kind, problem in problems.items():
        if problem:  # do here what the helper could not
            echo(f"note: writing the {kind} in this process ({problem})")
            if kind == "replay":
                write_animation(out_dir, setup.robot, setup.config.viz, jobs["replay"])
            else:
                from smc_pin.output.plots import write_figures  # matplotlib: 0.5 s to import

                write_figures(out_dir, **jobs[kind])
    files += [out_dir / f"{name}.png" for name in jobs["figures"]["which"]]
    if "replay" in jobs:
        files.append(out_dir / "animation.html")
    return files


def view_run(
    run_dir: Path,
    speed: float = 1.0,
    hold: float | None = None,
    echo: Callable[[str], None] = print,
) -> None:
    """``smc-pin view``: replay a saved run in a live viewer."""
    from smc_pin.viz import LiveViewer

    run_dir = Path(run_dir)
    for name in ("config.yaml", "log.npz"):
        if not (run_dir / name).is_file():
            raise ConfigError(f"{run_dir} is not a results folder: {name} is missing")
    if not speed > 0:
        raise ConfigError(f"--speed must be positive, got {speed}")
    cfg, base = load_config(run_dir / "config.yaml")
    robot = build_robot(cfg, base)  # the robot alone: a replay needs no controller or plant
    with np.load(run_dir / "log.npz") as data:
        log = {k: data[k] for k in data.files}
    vc = cfg.viz
    m_ref = float(np.max(log["p_true"][:, 0])) if len(log["t"]) else 1.0
    with LiveViewer(
        robot, ghost=vc.ghost, payload_radius=vc.payload_radius, payload_mass_ref=m_ref
    ) as viewer:
        echo(f"MeshCat viewer (local only): {viewer.url}")
        if vc.start_delay > 0 and hold is None:
            time.sleep(vc.start_delay)
        viewer.play(log, speed=speed, fps=vc.fps, detections=saved_detections(run_dir))
        wait = vc.hold if hold is None else hold
        if wait == float("inf"):
            echo("replay finished; Ctrl-C to close the viewer")
        try:
            time.sleep(wait) if wait != float("inf") else _sleep_forever()
        except KeyboardInterrupt:
            pass


def saved_detections(run_dir: Path) -> list[Detection]:
    """The detections a results folder's ``summary.json`` lists (none without one)."""
    path = Path(run_dir) / "summary.json"
    if not path.is_file():
        return []
    try:
        found = (json.loads(path.read_text()).get("faults") or {}).get("detections") or []
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{path}: cannot read it ({exc})") from exc
    keys = ("t", "kind", "joint", "joint_name", "magnitude", "end_t")
    return [Detection(**{k: d.get(k) for k in keys}) for d in found]


def _sleep_forever() -> None:
    while True:
        time.sleep(3600)


def replay_log(log: dict[str, Array], summary: dict[str, Any]) -> dict[str, Array]:
    """The log for the HTML replay: with the detections to mark (``detection_marks``: t,
    end_t (NaN: still on), joint (−1: a payload change)), when there are any."""
    detections = (summary.get("faults") or {}).get("detections") or []
    if not detections:
        return log
    marks = [[d["t"], np.nan if d.get("end_t") is None else d["end_t"],
              -1 if d.get("joint") is None else d["joint"]] for d in detections]  # fmt: skip
    return {**log, "detection_marks": np.array(marks, dtype=float)}
