"""``smc-pin calibrate``: identify the robot's own dynamics, so that payload identification is
unbiased.

1. Plan an excitation: a finite Fourier series per joint around the config's start,
   q_i(t) = c_i + Σ_l A_il sin(2π l f0 t + φ_il), scaled inside the position, velocity and
   torque limits; of ``calibration.candidates`` random draws, the one whose regressor (on the
   nominal model) is best conditioned.
2. Run it on the config's plant (any engine) with the payload fixed at
   ``calibration.payload_mass`` and no disturbance, tracked by computed torque on the nominal
   model, with the config's sensor (noise, quantisation): or read a recorded log instead.
3. From what a robot gives, measured q and applied torque: a zero-phase low-pass of q,
   velocities and accelerations at the sample instants (differences corrected to O(T⁴)), the
   regressor at every sample, then the same low-pass on both sides of τ = Y π (the held torque
   u[k] over [t_k, t_{k+1}] is exactly (u[k−1] + u[k]) / 2 as a triangle average around t_k,
   and the regressor is turned into that average too); the edges dropped, a joint's equations
   near rest left out (dry friction there is not F_c sign(q̇)), the known payload's torque
   subtracted.
4. Fit the parameters (:mod:`smc_pin.dynamics.parameters`): inertial, viscous and dry friction,
   armature when asked; the minimum-norm correction of the nominal within what the data
   identify, each joint's equations weighted by its residual; each fitted body checked for
   physical consistency.
5. Validate on a second excitation (another draw) not used for fitting: the torque residual of
   the nominal, the calibrated and (in simulation) the plant's own parameters, the last being the
   floor that the sensor noise sets.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from lxml import etree
from tqdm import tqdm

from smc_pin.apps.run import prepare_out_dir, run
from smc_pin.dynamics.interface import Array, BoolArray
from smc_pin.dynamics.parameters import (
    Fit,
    Layout,
    armature_of,
    body_problems,
    clip_noise,
    com_inertia,
    fit,
    layout,
    make_physical,
    nominal_parameters,
    per_joint_rms,
    regressor,
)
from smc_pin.dynamics.robot import RobotModel
from smc_pin.errors import ConfigError
from smc_pin.files import write_atomic, write_text_atomic
from smc_pin.setup.build import build, load_setup
from smc_pin.setup.loading import load_config
from smc_pin.setup.schema import Config
from smc_pin.sim.references import ExpressionReference

EDGE_S = 1.0  # s dropped at each end: the tracking transient and the filter's edges
DECIMATE = 2  # every second sample into the regression
REST_WINDOW = 1.5  # filter time constants (1 / filter_hz) around a near-rest moment left out


# -- the excitation -------------------------------------------------------------------------------
def _series(t: Array, c: Array, A: Array, phase: Array, f0: float) -> tuple[Array, Array, Array]:
    """q, q̇, q̈ of the Fourier series at the times t (len(t) × n)."""
    harmonics = np.arange(1, A.shape[1] + 1)
    w = 2 * math.pi * f0 * harmonics  # (L,)
    arg = t[:, None, None] * w[None, None, :] + phase[None]  # (T, n, L)
    q = c + np.sum(A * np.sin(arg), axis=2)
    dq = np.sum(A * w * np.cos(arg), axis=2)
    ddq = -np.sum(A * w**2 * np.sin(arg), axis=2)
    return q, dq, ddq


def _expressions(c: Array, A: Array, phase: Array, f0: float) -> list[str]:
    out = []
    for i in range(len(c)):
        terms = [f"{c[i]:.17g}"]
        for m in range(A.shape[1]):
            w = 2 * math.pi * f0 * (m + 1)
            terms.append(f"{A[i, m]:.17g}*sin({w:.17g}*t + {phase[i, m]:.17g})")
        out.append(" + ".join(terms))
    return out


def plan_excitation(
    cfg: Config, robot: RobotModel, model: RobotModel, c: Array, rng: np.random.Generator
) -> tuple[list[str], float, Array]:
    """One excitation: (reference expressions, the condition number of its regressor, q0)."""
    cc, n = cfg.calibration, robot.nv
    f0, L = cc.base_frequency, cc.harmonics
    t = np.linspace(0.0, 1.0 / f0, 400, endpoint=False)
    low, high = robot.position_lower, robot.position_upper
    room = np.minimum(c - low, high - c)
    room = np.where(np.isfinite(room) & (high > low), room, 1.0)
    room = np.minimum(room, 1.0)  # at most ±1 rad around the start
    vmax = np.where(robot.velocity_limit > 0, robot.velocity_limit, np.inf)
    best: tuple[float, list[str], Array] | None = None
    lay = layout(model, cc.armature)
    for _ in range(cc.candidates):
        A = rng.uniform(0.2, 1.0, (n, L)) / np.arange(1, L + 1)
        phase = rng.uniform(0, 2 * math.pi, (n, L))
        q, dq, _ = _series(t, c, A, phase, f0)
        scale = np.min(
            np.stack([cc.amplitude * room / np.max(np.abs(q - c), axis=0),
                      cc.amplitude * vmax / np.max(np.abs(dq), axis=0)]), axis=0,
        )  # fmt: skip
        A = A * scale[:, None]
        for _ in range(20):  # inside the torque limits (of the nominal model, with the payload)
            q, dq, ddq = _series(t, c, A, phase, f0)
            tau = np.array([
                model.inverse_dynamics(q[k], dq[k], ddq[k], cc.payload_mass) for k in range(len(t))
            ])  # fmt: skip
            worst = np.max(np.abs(tau), axis=0) / model.torque_limit
            if np.all(worst <= cc.amplitude):
                break
            A = A * np.where(worst > cc.amplitude, 0.8, 1.0)[:, None]
        Y = np.vstack([regressor(model, q[k], dq[k], ddq[k], cc.armature)
                       for k in range(0, len(t), 4)])  # fmt: skip
        cond = _condition(Y, lay)
        if best is None or cond < best[0]:
            best = (cond, _expressions(c, A, phase, f0), A)
    assert best is not None
    return best[1], best[0], c


def _condition(Y: Array, lay: Layout) -> float:
    """The condition number of the column-scaled regressor on its identifiable subspace."""
    norms = np.linalg.norm(Y, axis=0)
    keep = norms > 1e-9 * max(norms.max(), 1e-300)
    s = np.linalg.svd(Y[:, keep] / norms[keep], compute_uv=False)
    rank = int(np.sum(s > 1e-8 * s[0]))
    return float(s[0] / s[rank - 1])


# -- data ----------------------------------------------------------------------------------
def excitation_overrides(cfg: Config, expressions: list[str], q0: Array, dq0: Array) -> list[str]:
    k = len(cfg.plant.disturbance)
    return [
        f"reference.q={json.dumps(expressions)}", "reference.sinusoid=null",
        "reference.waypoints=null", "reference.check_limits=true",
        "controller.type=computed_torque", "controller.residual_compensation=false",
        "identifier.enabled=false", "identifier.events.enabled=false",
        f"plant.payload_mass={cfg.calibration.payload_mass}",
        f"plant.disturbance={json.dumps(['0'] * k)}",
        f"plant.q0={json.dumps(q0.tolist())}", f"plant.dq0={json.dumps(dq0.tolist())}",
        f"sim.duration={cfg.calibration.duration}", "metrics.after=0", "model.calibration=null",
    ]  # fmt: skip


def measurements_of_log(log: dict[str, Array]) -> tuple[Array, Array, Array]:
    """(t, measured q, applied torque) of a ``smc-pin run`` log."""
    q = log["q_meas"] if "q_meas" in log else log["q"]
    return np.asarray(log["t"]), np.asarray(q), np.asarray(log["u"])


def measurements_of_csv(path: Path, joint_names: Sequence[str]) -> tuple[Array, Array, Array]:
    """(t, q, τ) from a CSV with a header ``t``, ``q_<joint>``..., ``tau_<joint>``... ."""

    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except OSError as exc:
        raise ConfigError(f"--from-log {path}: {exc}") from None
    if len(rows) < 3:
        raise ConfigError(f"--from-log {path}: a header and at least two rows are needed")
    head = [h.strip() for h in rows[0]]
    need = ["t", *(f"q_{j}" for j in joint_names), *(f"tau_{j}" for j in joint_names)]
    missing = [h for h in need if h not in head]
    if missing:
        raise ConfigError(
            f"--from-log {path}: the log's columns do not match the robot: missing "
            f"{', '.join(missing[:6])} (the robot's joints: {', '.join(joint_names)})"
        )
    try:
        data = np.array([[float(r[head.index(h)]) for h in need] for r in rows[1:]])
    except (ValueError, IndexError) as exc:
        raise ConfigError(f"--from-log {path}: a row is not numbers ({exc})") from None
    n = len(joint_names)
    return data[:, 0], data[:, 1 : 1 + n], data[:, 1 + n :]


@dataclass(frozen=True)
class Samples:
    """Measurements at every sample, ready for the regressor (see :func:`prepare`)."""

    q: Array  # (N, n) low-passed positions
    v: Array  # (N, n) velocities at the sample instants
    a: Array  # (N, n) accelerations at the sample instants
    tau: Array  # (N, n) the triangle average of the held torque around each sample
    period: float
    filter_hz: float
    lowpass: tuple[Array, Array]  # the zero-phase filter's (b, a)


def second_difference(x: Array, T: float) -> Array:
    """(x[k+1] − 2 x[k] + x[k−1]) / T² along axis 0, the end values repeated."""
    out = np.empty_like(x)
    out[1:-1] = (x[2:] - 2.0 * x[1:-1] + x[:-2]) / T**2
    out[0], out[-1] = out[1], out[-2]
    return out


def prepare(t: Array, q: Array, u: Array, filter_hz: float) -> Samples:
    """Velocities, accelerations and torques at the sample instants, from measured q and the
    torque u[k] held over [t_k, t_{k+1}].

    With a held torque, what the samples give exactly are averages over the two periods
    around t_k with triangular weights: (u[k−1] + u[k]) / 2 of the applied torque, and the
    second difference of q of the acceleration. Central differences, the usual choice, are off
    by O(T²) (q̇ by T²/6 q⃛, the triangle by T²/12 of each signal's second derivative); the error
    is tiny (1e-7 of a UR5 shoulder's torque at 1 kHz) but systematic, and least squares
    absorbs it into the parameters, where a light wrist pays for it on any other trajectory. So
    q̇ and q̈ are corrected here to the sample instants (to O(T⁴), the corrections taken on the
    low-passed signals), and :func:`stack` turns the regressor into the matching triangle
    average.
    """
    from scipy.signal import butter, filtfilt

    if len(t) < 10:
        raise ConfigError("calibration: fewer than 10 samples")
    T = float(np.median(np.diff(t)))
    if not np.allclose(np.diff(t), T, rtol=1e-6, atol=1e-9):
        raise ConfigError("calibration: the samples are not at a fixed rate")
    nyquist = 0.5 / T
    if filter_hz >= nyquist:
        raise ConfigError(f"calibration.filter_hz: {filter_hz:g} Hz is not below {nyquist:g} Hz")
    b, a = butter(4, filter_hz / nyquist)
    qf = filtfilt(b, a, q, axis=0)
    v = np.gradient(qf, T, axis=0)  # the mean of q̇ over [t_k − T, t_k + T]: q̇ + T²/6 q⃛
    v -= T**2 / 6.0 * second_difference(filtfilt(b, a, v, axis=0), T)
    acc = second_difference(qf, T)  # the triangle average of q̈: q̈ + T²/12 q⁗
    acc -= T**2 / 12.0 * second_difference(filtfilt(b, a, acc, axis=0), T)
    tau = np.vstack([u[:1], 0.5 * (u[:-1] + u[1:])])  # exactly the triangle average
    return Samples(qf, v, acc, tau, T, filter_hz, (b, a))


def _lowpass(x: Array, s: Samples, triangle: bool = False, chunk: int = 64) -> Array:
    """The zero-phase low-pass of every column of ``x`` (N × m, in place, a chunk of columns at
    a time); ``triangle``: then turned into the triangle average around each sample,
    x + T²/12 ẍ."""
    from scipy.signal import filtfilt

    b, a = s.lowpass
    for j in range(0, x.shape[1], chunk):
        block = filtfilt(b, a, x[:, j : j + chunk], axis=0)
        if triangle:
            block += s.period**2 / 12.0 * second_difference(block, s.period)
        x[:, j : j + chunk] = block
    return x


def stack(
    model: RobotModel, s: Samples, payload_mass: float, armature: bool, min_velocity: float = 0.0
) -> tuple[Array, Array, BoolArray]:
    """The stacked regressor, the torques of the links (the known payload's taken off) and
    which equations to fit.

    The regressor is computed at every sample and filtered like the torque (both sides of
    τ = Y π through the same linear filter: the equation survives), then the edges are dropped
    and every ``DECIMATE``-th sample kept. A joint's equation is left out of the fit
    (``used`` False) within ``REST_WINDOW`` filter time constants of a moment it moves slower
    than ``min_velocity``: near rest, dry friction is not F_c sign(q̇) (it sticks, or a plant
    smooths it) and the filter spreads the difference over its window."""
    N, n = s.q.shape
    size = regressor(model, s.q[0], s.v[0], s.a[0], armature).shape[1]
    Y = np.empty((N, n * size + (n if payload_mass else 0)))
    for k in range(N):
        Y[k, : n * size] = regressor(model, s.q[k], s.v[k], s.a[k], armature).ravel()
        if payload_mass:
            Y[k, n * size :] = model.inverse_dynamics_affine(s.q[k], s.v[k], s.a[k])[1]
    _lowpass(Y, s, triangle=True)  # Y at the instants → the triangle average, as the torque is
    tau = _lowpass(s.tau.copy(), s)
    if payload_mass:
        tau -= payload_mass * Y[:, n * size :]
    slow = (np.abs(s.v) < min_velocity).astype(np.uint8)
    if min_velocity > 0:
        from scipy.ndimage import maximum_filter1d

        slow = maximum_filter1d(slow, size=filter_window(s.filter_hz, s.period), axis=0)
    edge = int(round(EDGE_S / s.period))
    keep = slice(edge, N - edge, DECIMATE)
    if len(range(*keep.indices(N))) < 10:
        raise ConfigError(f"calibration: the log is too short ({(N - 1) * s.period:.3g} s)")
    return Y[keep, : n * size].reshape(-1, size), tau[keep].ravel(), slow[keep].ravel() == 0


def filter_window(filter_hz: float, period: float, stride: int = 1) -> int:
    """The samples (every ``stride``-th) left out around a near-rest moment or an outlier:
    ``REST_WINDOW`` filter time constants on each side, what the zero-phase filter spreads a
    sample over."""
    return 2 * int(round(REST_WINDOW / (filter_hz * period * stride))) + 1


def residual_rms(data: tuple[Array, Array, BoolArray], params: Array, n: int) -> Array:
    Y, tau, used = data
    return per_joint_rms(tau - Y @ params, n, used)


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


def calibrate(
    config: Path,
    out: str | Path,
    overrides: Sequence[str] = (),
    from_log: Path | None = None,
    echo: Callable[[str], None] = print,
    progress: bool = True,
) -> dict[str, Any]:
    """``smc-pin calibrate``: plan, run (or read), fit, validate, write; returns the summary."""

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
    out_dir = prepare_out_dir(out, config)
    # the excitations, in the order they are drawn: the validation one is the second whatever
    # the number fitted (its data do not depend on calibration.excitations)
    names = ["fit", "validation", *(f"fit_{i}" for i in range(2, cc.excitations + 1))]
    steps = 2 * len(names) + 1 if from_log is None else 2
    bar = tqdm(total=steps, desc="calibrating", leave=False, disable=not progress)
    rng = np.random.default_rng(cc.seed)
    datasets: dict[str, tuple[Array, Array, BoolArray]] = {}
    plans: dict[str, tuple[list[str], float]] = {}
    simulated = from_log is None
    if simulated:
        for name in names:
            expressions, cond, c = plan_excitation(cfg, robot, model, setup.q0, rng)
            if cond > cc.max_condition:
                raise ConfigError(
                    f"calibration: the best of {cc.candidates} excitations has a condition "
                    f"number of {cond:.3g} (at most calibration.max_condition = "
                    f"{cc.max_condition:g}): raise calibration.candidates or harmonics, or widen "
                    "the motion (calibration.amplitude)"
                )
            plans[name] = (expressions, cond)
            ref_t = np.zeros(1)

            y0, dy0, _ = ExpressionReference(expressions).sample(ref_t)
            log = _simulate(config, [*overrides, *excitation_overrides(cfg, expressions, y0[0],
                                                                      dy0[0])])  # fmt: skip
            bar.update(1)
            samples = prepare(*measurements_of_log(log), cc.filter_hz)
            period = samples.period
            datasets[name] = stack(model, samples, cc.payload_mass, cc.armature,
                                   cc.min_velocity)  # fmt: skip
            bar.update(1)
    else:
        assert from_log is not None
        path = Path(from_log)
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
        period = samples.period
        Y, taus, used = stack(model, samples, cc.payload_mass, cc.armature,
                              cc.min_velocity)  # fmt: skip
        half = (len(taus) // robot.nv) // 2 * robot.nv  # fit on the first half, check on the rest
        datasets = {"fit": (Y[:half], taus[:half], used[:half]),
                    "validation": (Y[half:], taus[half:], used[half:])}  # fmt: skip
        bar.update(1)
    shares = {
        name: used.reshape(-1, robot.nv).mean(axis=0) for name, (*_, used) in datasets.items()
    }
    for name, share in shares.items():
        if np.any(share < 0.1):
            j = int(np.argmin(share))
            raise ConfigError(
                f"calibration: joint {robot.joint_names[j]!r} moves faster than "
                f"calibration.min_velocity = {cc.min_velocity:g} rad/s in only "
                f"{100 * share[j]:.0f}% of the {name} data: lower it, or widen the motion"
            )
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
    summary: dict[str, Any] = {
        "robot": robot.name,
        "joint_names": robot.joint_names,
        "source": "simulation" if simulated else str(from_log),
        "condition_number": result.condition_number,
        # the worst of the fitted excitations
        "excitation_condition_number": (max(plans[n][1] for n in fitted) if simulated else None),
        "n_base_parameters": result.rank,
        "physically_consistent": not problems,
        "physical_problems": problems,
        "residual_rms_nominal": result.residual_rms_nominal.tolist(),
        "residual_rms_calibrated": result.residual_rms.tolist(),
        "validation_residual_rms_nominal": residual_rms(validation, nominal, robot.nv).tolist(),
        "validation_residual_rms_calibrated": residual_rms(
            validation, result.parameters, robot.nv
        ).tolist(),
        # of each joint's equations, those fitted: not near rest, not around an outlier
        "share_fitted": (used & ~result.outliers).reshape(-1, robot.nv).mean(axis=0).tolist(),
        "share_outliers": float(result.outliers.reshape(-1, robot.nv)[:, 0].mean()),
        "min_velocity": cc.min_velocity,
        "filter_hz": cc.filter_hz,
        "outlier_threshold": cc.outlier_threshold,
    }
    if simulated:
        truth = plant_parameters(cfg, setup, lay)
        summary["validation_residual_rms_plant"] = residual_rms(
            validation, truth, robot.nv
        ).tolist()
    summary["warnings"] = _plant_warnings(cfg) if simulated else []
    if problems:
        write_text_atomic(out_dir / "summary.json", json.dumps(summary, indent=2) + "\n")
        raise ConfigError(
            "calibration: a fitted body is physically impossible: "
            + "; ".join(problems)
            + f" (the data identify {result.rank} combinations; excite more, or calibrate with "
            "a payload; summary.json was written)" + "".join(f"; {w}" for w in summary["warnings"])
        )
    files = write_calibration(out_dir, cfg, robot, model, result, lay, summary, plans)
    files.append(_validation_figure(out_dir, robot, *validation[:2], nominal, result.parameters))
    echo(format_calibration(summary))
    for warning in summary["warnings"]:
        echo(f"warning: {warning}")
    echo(f"results: {out_dir}")
    return summary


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


def format_calibration(summary: dict[str, Any]) -> str:
    names = summary["joint_names"]
    width = max(12, *(len(n) for n in names))
    rows = [
        ("residual_rms_nominal (N·m)", "residual_rms_nominal"),
        ("residual_rms_calibrated", "residual_rms_calibrated"),
        ("validation_rms_nominal", "validation_residual_rms_nominal"),
        ("validation_rms_calibrated", "validation_residual_rms_calibrated"),
        ("validation_rms_plant", "validation_residual_rms_plant"),
        ("share_fitted", "share_fitted"),
    ]
    lines = [
        f"{'calibration of ' + summary['robot']:30s}" + "".join(f"{n:>{width + 2}s}" for n in names)
    ]
    for label, key in rows:
        if key in summary:
            lines.append(f"{label:30s}" + "".join(f"{v:>{width + 2}.4g}" for v in summary[key]))
    lines.append(f"{'base parameters':30s}{summary['n_base_parameters']}  (condition number "
                 f"{summary['condition_number']:.3g})")  # fmt: skip
    lines.append(f"{'physically consistent':30s}{summary['physically_consistent']}")
    if summary.get("share_outliers"):
        lines.append(f"{'outliers left out':30s}{100 * summary['share_outliers']:.1f}% of the "
                     "samples")  # fmt: skip
    return "\n".join(lines)


# -- files -----------------------------------------------------------------------------------------
def _bodies(params: Array, lay: Layout) -> list[dict[str, Any]]:
    out = []
    for b, joint in enumerate(lay.bodies):
        p = params[10 * b : 10 * b + 10]
        m, I_c = com_inertia(p)
        c = (p[1:4] / m) if m > 0 else np.zeros(3)
        out.append({"joint": joint, "mass": m, "com": c.tolist(),
                    "inertia": [[float(x) for x in row] for row in I_c]})  # fmt: skip
    return out


def write_calibration(
    out_dir: Path, cfg: Config, robot: RobotModel, model: RobotModel, result: Fit, lay: Layout,
    summary: dict[str, Any], plans: dict[str, tuple[list[str], float]],
) -> list[Path]:  # fmt: skip
    n, off = robot.nv, lay.n_inertial
    p = result.parameters
    arm = armature_of(p, lay)
    joints = [
        {"name": j, "viscous": float(p[off + i]), "coulomb": float(p[off + n + i]),
         "armature": float(arm[i]) if arm is not None else 0.0}
        for i, j in enumerate(robot.joint_names)
    ]  # fmt: skip
    doc = {
        "robot": robot.name,
        "computed_from": summary["source"],
        "nominal": {"model.error": cfg.model.error, "model.seed": cfg.model.seed},
        "payload_mass_during_calibration": cfg.calibration.payload_mass,
        "settings": cfg.calibration.model_dump(),  # the calibration section, resolved
        "bodies": _bodies(p, lay),
        "joints": joints,
        "base_parameters": {
            "count": result.rank,
            "values": result.base.tolist(),
            "std": result.base_std.tolist(),
            "basis_rows_over": lay.names(),
        },
        "excitation": {k: v[0] for k, v in plans.items()},
    }
    files = [
        write_text_atomic(out_dir / "calibration.yaml", yaml.safe_dump(doc, sort_keys=False)),
        write_text_atomic(out_dir / "calibrated.urdf", calibrated_urdf(robot, p, lay)),
        write_text_atomic(out_dir / "summary.json", json.dumps(summary, indent=2) + "\n"),
    ]
    report = [
        f"# Calibration of {robot.name}",
        "",
        f"From {summary['source']}; {result.rank} base parameters, condition number "
        f"{result.condition_number:.3g}; physically consistent: "
        f"{summary['physically_consistent']}.",
    ]
    keys = [k for prefix in ("residual", "validation", "share_fitted") for k in summary
            if k.startswith(prefix)]  # fmt: skip
    report += ["", "| joint | " + " | ".join(k.replace("_", " ") for k in keys) + " |"]
    report.append("|---|" + "---|" * len(keys))
    for i, j in enumerate(robot.joint_names):
        report.append(f"| {j} | " + " | ".join(f"{summary[k][i]:.4g}" for k in keys) + " |")
    report += [
        "",
        "Torque residuals in N·m rms; *validation*: a second excitation not used for fitting; "
        "*plant*: the plant's own parameters on it (the noise floor); over the equations "
        "fitted: *share fitted* of each joint's (the rest within "
        f"{REST_WINDOW / summary['filter_hz']:.3g} s of moving slower than "
        f"{summary['min_velocity']:g} rad/s"
        + (
            f", or of a sample whose residual exceeds {summary['outlier_threshold']:g} times "
            f"its joint's rms: {100 * summary['share_outliers']:.1f}% of the samples)."
            if summary["outlier_threshold"] is not None
            else ")."
        ),
        "",
        *(f"Warning: {w}\n" for w in summary.get("warnings", [])),
    ]
    files.append(write_text_atomic(out_dir / "report.md", "\n".join(report)))
    return files


def calibrated_urdf(robot: RobotModel, params: Array, lay: Layout) -> str:
    """The nominal URDF with each moving joint's child link carrying its fitted body (links
    whose inertia Pinocchio merged into it, by fixed or locked joints, lose theirs) and each
    joint's ``<dynamics damping friction>`` the fitted friction."""

    root = etree.fromstring(robot.urdf_xml.encode("utf-8"))
    joints = {j.get("name"): j for j in root.iter("joint") if j.getparent() is root}
    children: dict[str, list[Any]] = {}
    for j in joints.values():
        children.setdefault(j.find("parent").get("link"), []).append(j)
    links = {link.get("name"): link for link in root.iter("link")}
    moving = set(lay.joints)
    n, off = len(lay.joints), lay.n_inertial
    for body in _bodies(params, lay):
        joint = joints[body["joint"]]
        child = joint.find("child").get("link")
        merged, todo = [], [child]
        while todo:  # the links rigidly attached to this body
            name = todo.pop()
            merged.append(name)
            todo += [j.find("child").get("link") for j in children.get(name, [])
                     if j.get("name") not in moving]  # fmt: skip
        for name in merged:
            for inertial in links[name].findall("inertial"):
                links[name].remove(inertial)
        inertial = etree.SubElement(links[child], "inertial")
        etree.SubElement(inertial, "origin", xyz=" ".join(f"{x:.12g}" for x in body["com"]),
                         rpy="0 0 0")  # fmt: skip
        etree.SubElement(inertial, "mass", value=f"{body['mass']:.12g}")
        I = body["inertia"]
        etree.SubElement(inertial, "inertia", ixx=f"{I[0][0]:.12g}", ixy=f"{I[0][1]:.12g}",
                         ixz=f"{I[0][2]:.12g}", iyy=f"{I[1][1]:.12g}", iyz=f"{I[1][2]:.12g}",
                         izz=f"{I[2][2]:.12g}")  # fmt: skip
        links[child].insert(0, inertial)
        i = lay.joints.index(body["joint"])
        dyn = joint.find("dynamics")
        if dyn is None:
            dyn = etree.SubElement(joint, "dynamics")
        dyn.set("damping", f"{params[off + i]:.12g}")
        dyn.set("friction", f"{params[off + n + i]:.12g}")
    comment = etree.Comment(" calibrated by smc-pin calibrate: inertials and <dynamics> fitted ")
    root.insert(0, comment)
    return etree.tostring(root, encoding="unicode", pretty_print=True)


def _validation_figure(out_dir: Path, robot: RobotModel, Y: Array, tau: Array,
                       nominal: Array, params: Array) -> Path:  # fmt: skip
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    n = robot.nv
    measured = tau.reshape(-1, n)
    fig = Figure(figsize=(10, 2.0 * n))
    axes = np.atleast_1d(fig.subplots(n, 1, sharex=True))
    k = np.arange(len(measured))
    for j, ax in enumerate(axes):
        ax.plot(k, measured[:, j], "k", lw=1.0, label="measured")
        ax.plot(k, (Y @ nominal).reshape(-1, n)[:, j], "C3", lw=0.8, label="nominal model")
        ax.plot(k, (Y @ params).reshape(-1, n)[:, j], "C0", lw=0.8, ls="--", label="calibrated")
        ax.set_ylabel(f"{robot.joint_names[j]} (N·m)", fontsize=8)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("validation sample")
    fig.suptitle(f"{robot.name}: torque on the validation excitation")
    return write_atomic(
        out_dir / "validation.png", lambda fh: fig.savefig(fh, format="png", dpi=90)
    )
