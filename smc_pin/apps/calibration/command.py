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

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from smc_pin.apps.calibration.data import (
    EDGE_S,
    filter_window,
    measurements_of_log,
    prepare,
    residual_rms,
    stack,
    stride,
)
from smc_pin.apps.calibration.excitation import excitation_overrides, plan_excitation
from smc_pin.apps.calibration.logs import (
    Recording,
    motor_coupling,
    read_recording,
    transmission_matrix,
)
from smc_pin.apps.calibration.report import (
    format_calibration,
    validation_figure,
    write_calibration,
)
from smc_pin.apps.results import check_out_dir
from smc_pin.apps.run import run
from smc_pin.dynamics.interface import Array, BoolArray
from smc_pin.dynamics.parameters import Fit, Layout, fit, layout, nominal_parameters, per_joint_rms
from smc_pin.dynamics.physical import (
    body_problems,
    clip_noise,
    make_physical,
    physical_fit,
    unexcited,
)
from smc_pin.dynamics.robot import RobotModel
from smc_pin.errors import ConfigError
from smc_pin.setup.build import build, load_setup
from smc_pin.setup.loading import load_config
from smc_pin.setup.robot import build_models, build_robot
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
    params = nominal_parameters(robot, lay.armature, lay.offset)
    plant = setup.plant
    if cfg.plant.engine == "mujoco":
        params[lay.index("coulomb")] = plant.frictionloss
        if lay.armature:
            params[lay.index("armature")] = plant.armature
    elif cfg.plant.coulomb_friction == "off":
        params[lay.index("coulomb")] = 0.0
    return params


Datasets = dict[str, tuple[Array, Array, BoolArray]]


# longer than ~60 lines: the command's steps in order; each step is a function of its own
def calibrate(
    config: Path,
    out: str | Path,
    overrides: Sequence[str] = (),
    from_log: Path | Sequence[Path] | None = None,
    echo: Callable[[str], None] = print,
    progress: bool = True,
    validate_on: Path | None = None,
) -> dict[str, Any]:
    """``smc-pin calibrate``: plan, run (or read), fit, validate, write; returns the summary.

    ``from_log``: one recorded log or several (stacked); each is fitted on its first half and
    validated on the rest, unless ``validate_on`` names a log of its own for validation. The
    results folder is checked first and created only when there is something to write."""
    cfg, base = load_config(config, list(overrides))
    if cfg.model.calibration:
        raise ConfigError("model.calibration: calibrate from the nominal model (set it to null)")
    single = isinstance(from_log, (str, Path))
    logs = [Path(from_log)] if single else [Path(p) for p in from_log or []]  # type: ignore[arg-type, union-attr]
    simulated = not logs
    if validate_on is not None and simulated:
        raise ConfigError("--validate-on: only with --from-log (a simulation validates itself)")
    setup: Any = None
    if simulated:
        setup = build(cfg, base)
        robot, model = setup.robot, setup.controller_model
    else:  # offline: the robot only (no reference, no payload frame, no meshes)
        robot = build_robot(cfg, base, offline=True)
        model = build_models(cfg, robot, base, offline=True)[1]
    if not isinstance(model, RobotModel):
        raise ConfigError(
            "calibration needs a URDF model (model.dynamics: paper_closed_form is not)"
        )
    cc = cfg.calibration
    if cc.payload_mass and robot.payload_frame is None:
        raise ConfigError("calibration.payload_mass: a known payload needs robot.payload_frame")
    coupling = motor_coupling(transmission_matrix(cc, robot.joint_names))
    lay = layout(model, cc.armature, cc.offset, coupling)
    out_dir = check_out_dir(out, config)
    # the excitations, in the order they are drawn: the validation one is the second whatever
    # the number fitted (its data do not depend on calibration.excitations)
    names = ["fit", "validation", *(f"fit_{i}" for i in range(2, cc.excitations + 1))]
    steps = 2 * len(names) + 1 if simulated else 2
    bar = tqdm(total=steps, desc="calibrating", leave=False, disable=not progress)
    plans: dict[str, tuple[list[str], float]] = {}
    recordings: list[Recording] = []
    if simulated:
        datasets, period = _simulated(
            config, overrides, cfg, setup, model, names, plans, bar.update
        )
    else:
        datasets, period, recordings = _logged(logs, validate_on, robot, model, cfg, lay)
        bar.update(1)
    _check_motion(datasets, robot.joint_names, cc.min_velocity)
    fitted = [name for name in datasets if name.startswith("fit")]
    # the fitted excitations stacked: the systematic errors of one trajectory (without sensor
    # noise, a floor of their own) are then less of a pattern the parameters can take up
    Y, taus, used = (
        np.concatenate(parts) for parts in zip(*(datasets[f] for f in fitted), strict=True)
    )
    nominal = nominal_parameters(model, cc.armature, cc.offset)
    window = filter_window(cc.filter_hz, period, stride(cc.filter_hz, period))
    result = fit(Y, taus, nominal, robot.nv, used=used, outlier_threshold=cc.outlier_threshold,
                 outlier_window=window)  # fmt: skip
    consistency = _consistent(result, lay, cc)
    result.residual_rms = per_joint_rms(taus - Y @ result.parameters, robot.nv,
                                        used & ~result.outliers)  # fmt: skip
    problems = body_problems(result.parameters, lay)
    bar.update(1)
    bar.close()
    validation = datasets["validation"]
    summary = _summary(cfg, robot.name, robot.joint_names, result, nominal, used, validation,
                       problems, plans if simulated else None, logs)  # fmt: skip
    summary["consistency"] = consistency
    if result.unconstrained is not None:  # the cost of consistency, per joint
        summary["residual_rms_unconstrained"] = per_joint_rms(
            taus - Y @ result.unconstrained, robot.nv, used & ~result.outliers
        ).tolist()
        summary["validation_residual_rms_unconstrained"] = residual_rms(
            validation, result.unconstrained, robot.nv).tolist()  # fmt: skip
    if recordings:
        summary["logs"] = [r.report() for r in recordings]
        summary["validation_source"] = str(validate_on) if validate_on else "second halves"
    if simulated:
        truth = plant_parameters(cfg, setup, lay)
        summary["validation_residual_rms_plant"] = residual_rms(
            validation, truth, robot.nv
        ).tolist()
    summary["warnings"] = _plant_warnings(cfg) if simulated else []
    summary["warnings"] += _consistency_warnings(consistency, problems)
    nominal_problems = model.physical_problems()
    if nominal_problems:
        summary["warnings"].append("the nominal model is not physical (the URDF's bodies): "
                                   + "; ".join(nominal_problems[:3]))  # fmt: skip
    out_dir.mkdir(parents=True, exist_ok=True)
    write_calibration(out_dir, cfg, robot, model, result, lay, summary, plans)
    validation_figure(out_dir, robot, *validation[:2], nominal, result.parameters)
    echo(format_calibration(summary))
    for warning in summary["warnings"]:
        echo(f"warning: {warning}")
    echo(f"results: {out_dir}")
    return summary


def _consistent(result: Fit, lay: Layout, cc: Any) -> dict[str, Any]:
    """``result.parameters`` made physical (``calibration.physical``; else left as fitted,
    friction noise below 0 clipped): first by a move where the data see nothing (the
    unconstrained optimum kept, when a physical point of it exists), else by the constrained
    fit (:func:`~smc_pin.dynamics.physical.physical_fit`). What was done, for the summary."""
    unconstrained = result.parameters.copy()
    info: dict[str, Any] = {"physical": cc.physical, "prior_weight": cc.prior_weight,
                            "unexcited": unexcited(result, lay)}  # fmt: skip
    if not cc.physical:
        result.parameters = clip_noise(unconstrained, lay, result.parameter_std)
        return info | {"method": "unconstrained", "cost_increase": 0.0}
    moved = clip_noise(make_physical(result, lay), lay, result.parameter_std)
    if not body_problems(moved, lay):
        result.parameters = moved
        return info | {"method": "null space", "cost_increase": 0.0}
    result.unconstrained = unconstrained
    solved = physical_fit(result, lay, cc.prior_weight)
    result.parameters = solved.parameters
    return info | {"method": "conic", "cost_increase": solved.cost_increase,
                   "converged": solved.converged, "solver": solved.message}  # fmt: skip


def _consistency_warnings(info: dict[str, Any], problems: list[str]) -> list[str]:
    out = []
    if problems:
        why = ("calibration.physical: false" if not info["physical"]
               else f"the constrained fit failed: {info.get('solver')}")  # fmt: skip
        out.append(f"the fit written is not physically consistent ({why}): "
                   + "; ".join(problems[:4]))  # fmt: skip
    elif info.get("converged") is False:
        out.append(f"the constrained fit may be inaccurate ({info['solver']})")
    if info["method"] == "conic" and not problems:
        out.append(
            "no physical robot fits the data as well as the unconstrained fit: the physical "
            f"one costs {100 * info['cost_increase']:.3g}% more weighted residual "
            "(residual_rms_unconstrained beside residual_rms_calibrated, per joint)"
        )
    return out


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
    paths: list[Path], validate_on: Path | None, robot: RobotModel, model: RobotModel,
    cfg: Config, lay: Layout,
) -> tuple[Datasets, float, list[Recording]]:  # fmt: skip
    """Recorded logs made into equations: each fitted on its first half and validated on the
    rest, or fitted whole and validated on ``validate_on``; the sampling period and what was
    read."""
    cc = cfg.calibration

    def equations(rec: Recording) -> tuple[Array, Array, BoolArray]:
        parts = []
        for seg in rec.segments:
            if seg.t[-1] - seg.t[0] < 2 * EDGE_S + 10 * rec.period * stride(
                cc.filter_hz, rec.period
            ):
                continue  # too short to keep anything past its edges
            samples = prepare(seg.t, seg.q, seg.tau, cc.filter_hz, seg.dq, rec.held)
            parts.append(stack(model, samples, cc.payload_mass, cc.armature, cc.min_velocity,
                               lay.offset, lay.coupling))  # fmt: skip
        if not parts:
            raise ConfigError(
                f"--from-log {rec.source}: no stretch of the log is longer than "
                f"{2 * EDGE_S:g} s (the filter's edges), after splitting at gaps of more than "
                f"{cc.max_gap:g} periods (calibration.max_gap)"
            )
        Y, tau, used = (np.concatenate(x) for x in zip(*parts, strict=True))
        return Y, tau, used

    recordings = [read_recording(p, robot, cc) for p in paths]
    datasets: Datasets = {}
    held_out = []
    for i, rec in enumerate(recordings):
        Y, tau, used = equations(rec)
        name = "fit" if i == 0 else f"fit_{i + 1}"
        if validate_on is None:  # fit on the first half, check on the rest
            half = (len(tau) // robot.nv) // 2 * robot.nv
            datasets[name] = (Y[:half], tau[:half], used[:half])
            held_out.append((Y[half:], tau[half:], used[half:]))
        else:
            datasets[name] = (Y, tau, used)
    if validate_on is not None:
        recordings.append(read_recording(Path(validate_on), robot, cc))
        held_out.append(equations(recordings[-1]))
    datasets["validation"] = tuple(  # type: ignore[assignment]
        np.concatenate(x) for x in zip(*held_out, strict=True)
    )
    return datasets, recordings[0].period, recordings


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
    plans: dict[str, tuple[list[str], float]] | None, logs: list[Path],
) -> dict[str, Any]:  # fmt: skip
    """The calibration's summary.json (the plant's floor is added by the caller)."""
    cc, n = cfg.calibration, len(joint_names)
    fitted = [name for name in (plans or {}) if name.startswith("fit")]
    return {
        "robot": robot_name,
        "joint_names": joint_names,
        "source": ", ".join(str(p) for p in logs) if logs else "simulation",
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
