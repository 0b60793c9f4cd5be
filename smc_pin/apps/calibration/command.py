"""``smc-pin calibrate``: identify the robot's own dynamics, so that payload identification is
unbiased.

1. Plan an excitation (:mod:`.excitation`).
2. Run it on the config's plant (any engine) with the payload fixed at
   ``calibration.payload_mass`` and no disturbance, tracked by computed torque on the nominal
   model, with the config's sensor (noise, quantisation): or read a recorded log instead.
3. Turn the measurements into equations (:mod:`.data`).
4. Fit the parameters (:mod:`smc_pin.dynamics.parameters`): inertial, viscous and dry friction,
   armature when asked; the minimum-norm correction of the nominal within what the data
   identify, each joint's equations weighted by its residual; each fitted body checked for
   physical consistency.
5. Validate on a second excitation (another draw) not used for fitting: the torque residual of
   the nominal, the calibrated and (in simulation) the plant's own parameters, the last being the
   floor that the sensor noise sets. Write the results (:mod:`.report`)."""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from smc_pin.apps.calibration.data import (
    DECIMATE,
    filter_window,
    measurements_of_csv,
    measurements_of_log,
    prepare,
    residual_rms,
    stack,
)
from smc_pin.apps.calibration.excitation import excitation_overrides, plan_excitation
from smc_pin.apps.calibration.report import (
    format_calibration,
    validation_figure,
    write_calibration,
)
from smc_pin.apps.results import check_out_dir
from smc_pin.apps.run import run
from smc_pin.dynamics.interface import Array, BoolArray
from smc_pin.dynamics.parameters import (
    Fit,
    Layout,
    body_problems,
    clip_noise,
    fit,
    layout,
    make_physical,
    nominal_parameters,
)
from smc_pin.dynamics.robot import RobotModel
from smc_pin.errors import ConfigError
from smc_pin.files import write_text_atomic
from smc_pin.setup.build import build, load_setup
from smc_pin.setup.loading import load_config
from smc_pin.setup.schema import Config
from smc_pin.sim.references import ExpressionReference


# -- the command ---------------------------------------------------------------------------
def _simulate(cfg_path: Path, overrides: list[str]) -> dict[str, Array]:

    setup = load_setup(cfg_path, overrides)
    result, summary = run(setup)
    if summary["diverged"]:
        raise ConfigError(
            f"calibration: the excitation run diverged: {summary['divergence_reason']}"
        )
    return result.log


def plant_parameters(cfg: Config, setup: Any, lay: Layout) -> Array:
    """The plant's own parameters in the layout (simulation only: the floor)."""
    robot = setup.robot
    params = nominal_parameters(robot, lay.armature)
    n, off = robot.nv, lay.n_inertial
    plant = setup.plant
    if cfg.plant.engine == "mujoco":
        params[off + n : off + 2 * n] = plant.frictionloss
        if lay.armature:
            params[off + 2 * n :] = plant.armature
    elif cfg.plant.coulomb_friction == "off":
        params[off + n : off + 2 * n] = 0.0
    return params


Datasets = dict[str, tuple[Array, Array, BoolArray]]


# longer than ~60 lines: the command's steps in order; each step is a function of its own
def calibrate(
    config: Path,
    out: str | Path,
    overrides: Sequence[str] = (),
    from_log: Path | None = None,
    echo: Callable[[str], None] = print,
    progress: bool = True,
) -> dict[str, Any]:
    """``smc-pin calibrate``: plan, run (or read), fit, validate, write; returns the summary.

    The results folder is checked first and created only when there is something to write."""
    cfg, base = load_config(config, list(overrides))
    if cfg.model.calibration:
        raise ConfigError("model.calibration: calibrate from the nominal model (set it to null)")
    setup = build(cfg, base)
    robot, model = setup.robot, setup.controller_model
    if not isinstance(model, RobotModel):
        raise ConfigError(
            "calibration needs a URDF model (model.dynamics: paper_closed_form is not)"
        )
    cc = cfg.calibration
    lay = layout(model, cc.armature)
    out_dir = check_out_dir(out, config)
    # the excitations, in the order they are drawn: the validation one is the second whatever
    # the number fitted (its data do not depend on calibration.excitations)
    names = ["fit", "validation", *(f"fit_{i}" for i in range(2, cc.excitations + 1))]
    steps = 2 * len(names) + 1 if from_log is None else 2
    bar = tqdm(total=steps, desc="calibrating", leave=False, disable=not progress)
    plans: dict[str, tuple[list[str], float]] = {}
    simulated = from_log is None
    if from_log is None:
        datasets, period = _simulated(
            config, overrides, cfg, setup, model, names, plans, bar.update
        )
    else:
        datasets, period = _logged(Path(from_log), robot, model, cfg)
        bar.update(1)
    _check_motion(datasets, robot.joint_names, cc.min_velocity)
    fitted = [name for name in datasets if name.startswith("fit")]
    # the fitted excitations stacked: the systematic errors of one trajectory (without sensor
    # noise, a floor of their own) are then less of a pattern the parameters can take up
    Y, taus, used = (
        np.concatenate(parts) for parts in zip(*(datasets[f] for f in fitted), strict=True)
    )
    nominal = nominal_parameters(model, cc.armature)
    result = fit(Y, taus, nominal, robot.nv, used=used, outlier_threshold=cc.outlier_threshold,
                 outlier_window=filter_window(cc.filter_hz, period, DECIMATE))  # fmt: skip
    # moved within what the data cannot see; a friction or armature at noise below 0 is 0
    result.parameters = clip_noise(make_physical(result, lay), lay, result.parameter_std)
    problems = body_problems(result.parameters, lay)
    bar.update(1)
    bar.close()
    validation = datasets["validation"]
    summary = _summary(cfg, robot.name, robot.joint_names, result, nominal, used, validation,
                       problems, plans if simulated else None, from_log)  # fmt: skip
    if simulated:
        truth = plant_parameters(cfg, setup, lay)
        summary["validation_residual_rms_plant"] = residual_rms(
            validation, truth, robot.nv
        ).tolist()
    summary["warnings"] = _plant_warnings(cfg) if simulated else []
    out_dir.mkdir(parents=True, exist_ok=True)
    if problems:
        write_text_atomic(out_dir / "summary.json", json.dumps(summary, indent=2) + "\n")
        raise ConfigError(
            "calibration: a fitted body is physically impossible: "
            + "; ".join(problems)
            + f" (the data identify {result.rank} combinations; excite more, or calibrate with "
            "a payload; summary.json was written)" + "".join(f"; {w}" for w in summary["warnings"])
        )
    write_calibration(out_dir, cfg, robot, model, result, lay, summary, plans)
    validation_figure(out_dir, robot, *validation[:2], nominal, result.parameters)
    echo(format_calibration(summary))
    for warning in summary["warnings"]:
        echo(f"warning: {warning}")
    echo(f"results: {out_dir}")
    return summary


def _simulated(
    config: Path, overrides: Sequence[str], cfg: Config, setup: Any, model: RobotModel,
    names: list[str], plans: dict[str, tuple[list[str], float]], tick: Callable[[int], Any],
) -> tuple[Datasets, float]:  # fmt: skip
    """Each excitation planned (into ``plans``), run on the config's plant and made into
    equations; and the sampling period."""
    cc, robot = cfg.calibration, setup.robot
    rng = np.random.default_rng(cc.seed)
    datasets: Datasets = {}
    period = cfg.sim.control_dt
    for name in names:
        expressions, cond, _ = plan_excitation(cfg, robot, model, setup.q0, rng)
        if cond > cc.max_condition:
            raise ConfigError(
                f"calibration: the best of {cc.candidates} excitations has a condition "
                f"number of {cond:.3g} (at most calibration.max_condition = "
                f"{cc.max_condition:g}): raise calibration.candidates or harmonics, or widen "
                "the motion (calibration.amplitude)"
            )
        plans[name] = (expressions, cond)
        y0, dy0, _ = ExpressionReference(expressions).sample(np.zeros(1))
        extra = excitation_overrides(cfg, expressions, y0[0], dy0[0])
        log = _simulate(config, [*overrides, *extra])
        tick(1)
        samples = prepare(*measurements_of_log(log), cc.filter_hz)
        period = samples.period
        datasets[name] = stack(model, samples, cc.payload_mass, cc.armature, cc.min_velocity)
        tick(1)
    return datasets, period


def _logged(
    path: Path, robot: RobotModel, model: RobotModel, cfg: Config
) -> tuple[Datasets, float]:
    """A recorded log (a run's log.npz or a CSV) made into equations, fitted on its first half
    and validated on the rest; and its sampling period."""
    cc = cfg.calibration
    if not path.is_file():
        raise ConfigError(f"--from-log {path}: no such file")
    if path.suffix == ".npz":
        with np.load(path) as data:
            log = {k: data[k] for k in data.files}
        if log.get("q", np.zeros((0, 0))).shape[1:] != (robot.nv,):
            raise ConfigError(
                f"--from-log {path}: the log's joints do not match the robot "
                f"({robot.name}: {robot.nv} joints)"
            )
        t, q_m, u = measurements_of_log(log)
    else:
        t, q_m, u = measurements_of_csv(path, robot.joint_names)
    samples = prepare(t, q_m, u, cc.filter_hz)
    Y, taus, used = stack(model, samples, cc.payload_mass, cc.armature, cc.min_velocity)
    half = (len(taus) // robot.nv) // 2 * robot.nv  # fit on the first half, check on the rest
    datasets = {"fit": (Y[:half], taus[:half], used[:half]),
                "validation": (Y[half:], taus[half:], used[half:])}  # fmt: skip
    return datasets, samples.period


def _check_motion(datasets: Datasets, joint_names: list[str], min_velocity: float) -> None:
    """Each joint moves (faster than ``min_velocity``) in at least a tenth of each dataset."""
    n = len(joint_names)
    for name, (*_, used) in datasets.items():
        share = used.reshape(-1, n).mean(axis=0)
        if np.any(share < 0.1):
            j = int(np.argmin(share))
            raise ConfigError(
                f"calibration: joint {joint_names[j]!r} moves faster than "
                f"calibration.min_velocity = {min_velocity:g} rad/s in only "
                f"{100 * share[j]:.0f}% of the {name} data: lower it, or widen the motion"
            )


def _summary(
    cfg: Config, robot_name: str, joint_names: list[str], result: Fit, nominal: Array,
    used: BoolArray, validation: tuple[Array, Array, BoolArray], problems: list[str],
    plans: dict[str, tuple[list[str], float]] | None, from_log: Path | None,
) -> dict[str, Any]:  # fmt: skip
    """The calibration's summary.json (the plant's floor is added by the caller)."""
    cc, n = cfg.calibration, len(joint_names)
    fitted = [name for name in (plans or {}) if name.startswith("fit")]
    return {
        "robot": robot_name,
        "joint_names": joint_names,
        "source": "simulation" if from_log is None else str(from_log),
        "condition_number": result.condition_number,
        # the worst of the fitted excitations
        "excitation_condition_number": (
            max(plans[f][1] for f in fitted) if plans is not None else None
        ),
        "n_base_parameters": result.rank,
        "physically_consistent": not problems,
        "physical_problems": problems,
        "residual_rms_nominal": result.residual_rms_nominal.tolist(),
        "residual_rms_calibrated": result.residual_rms.tolist(),
        "validation_residual_rms_nominal": residual_rms(validation, nominal, n).tolist(),
        "validation_residual_rms_calibrated": residual_rms(
            validation, result.parameters, n
        ).tolist(),
        # of each joint's equations, those fitted: not near rest, not around an outlier
        "share_fitted": (used & ~result.outliers).reshape(-1, n).mean(axis=0).tolist(),
        "share_outliers": float(result.outliers.reshape(-1, n)[:, 0].mean()),
        "min_velocity": cc.min_velocity,
        "filter_hz": cc.filter_hz,
        "outlier_threshold": cc.outlier_threshold,
    }


def _plant_warnings(cfg: Config) -> list[str]:
    """What in the simulated plant the identification cannot match."""
    mj = cfg.plant.mujoco
    if cfg.plant.engine == "mujoco" and mj.integrator != "rk4":
        return [
            f"plant.mujoco.integrator = {mj.integrator} is first order: its O(timestep) error "
            "is in the data, and no rigid-body model matches it (calibrate with rk4, or a "
            "smaller plant.mujoco.timestep)"
        ]
    return []
