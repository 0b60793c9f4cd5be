"""``smc-pin init ROBOT [--out FILE]``: a starter config for any shipped or given URDF.

What it fills in from the URDF: gripper joints (finger, jaw, claw, gripper in the name) locked,
the suggested payload frame, a payload of 5% of the arm's mass (at most 1 kg), a sinusoid per
joint around the middle of its range, inside its position and velocity limits and, by RNEA with
the payload, within half its torque limit, starting at rest; a disturbance d(t) scaled to the
lightest joint's inertia; the controller's gains those the shipped arms run with (the momentum
identifier, the per-joint residual). Every value carries a comment saying what to change.
"""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import numpy as np

from smc_pin.dynamics import load_robot
from smc_pin.dynamics.robot import RobotModel
from smc_pin.errors import ConfigError
from smc_pin.files import write_text_atomic

GRIPPER_WORDS = ("finger", "gripper", "jaw", "claw")
#: share of each joint's torque limit the reference may need (with the payload)
TORQUE_SHARE = 0.5
#: d(t)'s amplitude per kg·m² of the lightest joint's inertia: the shipped Panda's (0.2 N·m on
#: its wrist's 0.0067 kg·m²); at most DISTURBANCE_MAX N·m
DISTURBANCE_PER_INERTIA = 30.0
DISTURBANCE_MAX = 0.05
#: detection.min_threshold at most this share of the largest torque the reference needs (the
#: default 0.05 N·m is more than a finger's or a hobby arm's whole torque: a 3-joint finger
#: peaks at 0.19 N·m, and its thresholds, floored there, saw no loss of half its torque)
THRESHOLD_SHARE = 0.025
MIN_THRESHOLD = 0.05


def gripper_joints(robot: RobotModel) -> list[str]:
    """The joints of a gripper (by name), if locking them leaves at least two."""
    found = [j for j in robot.joint_names if any(w in j.lower() for w in GRIPPER_WORDS)]
    return found if robot.nv - len(found) >= 2 else []


def _fmt(values: np.ndarray, digits: int = 4) -> str:
    return "[" + ", ".join(f"{float(v):.{digits}g}" for v in values) + "]"


def _reference(robot: RobotModel, payload: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, str]:
    """(offset, amplitude, frequency, where the offset is) of a sinusoid per joint inside the
    limits."""
    n = robot.nv
    low, high = robot.position_lower, robot.position_upper
    finite = np.isfinite(low) & np.isfinite(high) & (high > low)
    span = np.where(finite, high - low, 2 * math.pi)
    lo, hi = np.where(finite, low, 0.0), np.where(finite, high, 0.0)
    middle = np.where(finite & (span <= 2 * math.pi), 0.5 * (lo + hi), 0.0)
    # the zero posture moved inside the range (an arm hanging or upright, not held sideways)
    near_zero = np.where(finite, np.clip(0.0, lo + 0.1 * span, hi - 0.1 * span), 0.0)
    frequency = np.round(np.linspace(0.2, 0.45, n), 3)
    base = np.minimum(0.15 * np.minimum(span, 2 * math.pi), 0.5)
    vmax = np.where(robot.velocity_limit > 0, robot.velocity_limit, np.inf)
    base = np.minimum(base, 0.5 * vmax / (2 * math.pi * frequency))
    inner = (
        np.where(finite, lo + 0.1 * span, -math.pi),
        np.where(finite, hi - 0.1 * span, math.pi),
    )
    postures = (
        ("the middle of each joint's range", lambda: middle),
        ("the zero posture, moved inside the ranges", lambda: near_zero),
        ("the posture gravity loads least", lambda: _least_gravity(robot, payload, *inner)),
    )
    for where, posture in postures:
        offset = posture()
        room = np.where(finite, np.minimum(offset - lo, hi - offset), np.inf)
        amplitude = _fit_torque(robot, payload, offset, np.minimum(base, 0.9 * room), frequency)
        if amplitude is not None:
            return offset, amplitude, frequency, where
    raise ConfigError(
        f"init: {robot.name} needs more than {TORQUE_SHARE:g} of a joint's torque limit to hold "
        "its mid-range, its zero posture and the posture gravity loads least: write "
        "reference.sinusoid.offset by hand"
    )


def _least_gravity(
    robot: RobotModel, payload: float, low: np.ndarray, high: np.ndarray
) -> np.ndarray:
    """The posture within [low, high] whose gravity torque (with the payload) takes the least of
    the torque limits (a heavy arm hanging rather than held out), rounded to 3 decimals."""
    from scipy.optimize import minimize  # scipy imports in 0.2 s: only for the heavy arms

    def load(q: np.ndarray) -> float:
        return float(np.sum((robot.gravity(q, payload) / robot.torque_limit) ** 2))

    start = np.clip(np.zeros(robot.nv), low, high)
    found = minimize(load, start, method="L-BFGS-B", bounds=list(zip(low, high, strict=True)))
    return np.round(np.clip(found.x, low, high), 3)


def _fit_torque(robot: RobotModel, payload: float, offset: np.ndarray, amplitude: np.ndarray,
                frequency: np.ndarray) -> np.ndarray | None:  # fmt: skip
    """The amplitudes shrunk until the motion needs at most TORQUE_SHARE of each torque limit;
    None when even the posture needs more."""
    for _ in range(30):  # within TORQUE_SHARE of the torque limits, with the payload
        worst = _peak_torques(robot, payload, offset, amplitude, frequency) / robot.torque_limit
        if np.all(worst <= TORQUE_SHARE):
            return amplitude
        amplitude = amplitude * np.where(worst > TORQUE_SHARE, 0.7, 1.0)
    return None


def _peak_torques(robot: RobotModel, payload: float, offset: np.ndarray, amplitude: np.ndarray,
                  frequency: np.ndarray) -> np.ndarray:  # fmt: skip
    """Each joint's largest |τ| over 10 s of the sinusoid (inverse dynamics, the payload on)."""
    t = np.linspace(0.0, 10.0, 400)
    arg = 2 * math.pi * frequency * t[:, None] - 0.5 * math.pi
    q = offset + amplitude * np.sin(arg)
    dq = amplitude * 2 * math.pi * frequency * np.cos(arg)
    ddq = -amplitude * (2 * math.pi * frequency) ** 2 * np.sin(arg)
    tau = np.array([robot.inverse_dynamics(q[k], dq[k], ddq[k], payload)
                    for k in range(t.size)])  # fmt: skip
    return np.asarray(np.max(np.abs(tau), axis=0))


def _coulomb_velocity(robot: RobotModel, offset: np.ndarray, period: float = 1e-3) -> float:
    """plant.coulomb_velocity that keeps the URDF's smooth dry friction non-stiff for RK4 at
    the control period (h F_c / (v_s H_jj) ≤ 1), at least the default 0.01 rad/s."""
    H = np.diag(robot.mass_matrix(offset))
    need = period * robot.coulomb_friction / np.maximum(H, 1e-12)
    return float(f"{max(0.01, float(np.max(need))):.2g}")


def _damping(robot: RobotModel, offset: np.ndarray, period: float = 1e-3) -> np.ndarray | None:
    """Viscous friction lowered where the URDF's is stiffer than explicit integration at the
    control period can take (h F / H_jj above 0.5: the observer's Euler step and the plant's RK4
    diverge), or None when none is."""
    H = np.diag(robot.mass_matrix(offset))
    cap = 0.5 * H / period
    return np.minimum(robot.friction, cap) if np.any(robot.friction > cap) else None


def _disturbance(robot: RobotModel, offset: np.ndarray) -> tuple[float, float]:
    """(d(t)'s amplitude, the lightest joint's inertia at ``offset``): the same disturbance
    relative to the arm's lightest joint on every arm (a hobby arm's wrist moves 1e-4 kg·m²)."""
    lightest = float(np.min(np.diag(robot.mass_matrix(offset))))
    return float(f"{min(DISTURBANCE_MAX, DISTURBANCE_PER_INERTIA * lightest):.2g}"), lightest


def starter_config(source: str) -> str:
    """The YAML text of a starter config for ``source`` (a shipped robot's name or a URDF)."""
    probe = load_robot(source)
    locked = gripper_joints(probe)
    robot = load_robot(source, locked_joints=locked)
    frame = robot.suggested_payload_frame()
    robot = load_robot(source, payload_frame=frame, locked_joints=locked)
    mass = sum(float(robot.model.inertias[j].mass) for j in range(1, robot.model.njoints))
    payload = float(f"{min(1.0, 0.05 * mass):.2g}")
    offset, amplitude, frequency, where = _reference(robot, payload)
    urdf = source if not Path(source).suffix else str(Path(source).resolve())
    damping = _damping(robot, offset)
    d_amplitude, lightest = _disturbance(robot, offset)
    ranges = zip(robot.joint_names, robot.position_lower, robot.position_upper, strict=True)
    no_range = [j for j, lo, hi in ranges if not hi > lo]
    limits_line = (
        f"  check_limits: false             # the URDF gives {', '.join(no_range)} no range\n"
        "                                  # (lower = upper): write their limits, remove this\n"
        if no_range
        else ""
    )
    momentum_line = (
        "  momentum: {tau: 0.1, window: 0.5}   # as many joints as unknowns (m_p, d): a 0.5 s "
        "window makes the estimate a fit, not a solve\n"
        if robot.nv <= 2
        else "  momentum: {tau: 0.1}\n"
    )
    friction_line = ""
    if damping is not None:
        friction_line = (
            f"  friction: {_fmt(damping, 3)}   # N·m·s/rad: the URDF's damping, lowered where "
            "it is stiffer than a 1 kHz loop integrates (set yours, or a smaller "
            "sim.control_dt)\n"
        )
    if damping is not None:
        robot = load_robot(source, payload_frame=frame, locked_joints=locked, friction=damping)
    v_s = _coulomb_velocity(robot, offset)
    friction = (
        f"  coulomb_velocity: {v_s:g}   # rad/s: the URDF's dry friction smoothed, not stiff "
        "for RK4 at 1 kHz\n"
        if v_s > 0.01
        else ""
    )
    limits = ", ".join(f"{x:.3g}" for x in robot.torque_limit)
    peak = float(np.max(_peak_torques(robot, payload, offset, amplitude, frequency)))
    # a period of the slowest joint: a warm-up over part of it left the decoupled residual's
    # floor unseen at other postures (fault-free false alarms on 9 of 30 starter runs, 15 arms
    # with and without encoder noise; none over a period)
    warm_end = 0.5 + math.ceil(2.0 / float(np.min(frequency))) / 2.0
    duration = warm_end + 10.0
    duration_line = (
        f"{'  duration: ' + format(duration, 'g'):<34}# s: the warm-up, then 10 s detected\n"
    )
    warmup_line = (
        f"{'  warmup: [0.5, ' + format(warm_end, 'g') + ']':<34}# s: the thresholds learnt over "
        "a period of the slowest\n                                  # joint's motion (every "
        "posture it visits): inject faults after\n"
    )
    floor = float(f"{min(MIN_THRESHOLD, THRESHOLD_SHARE * peak):.2g}")
    floor_line = (
        f"{'  min_threshold: ' + format(floor, 'g'):<34}# N·m, the thresholds' floor: "
        f"{THRESHOLD_SHARE:g} of the largest torque\n"
        f"                                  # the reference needs ({peak:.2g} N·m; "
        f"the default {MIN_THRESHOLD:g} is more)\n"
        if floor < MIN_THRESHOLD
        else ""
    )
    joints = "\n".join(
        textwrap.wrap(
            f"Joints: {', '.join(robot.joint_names)}.",
            95,
            initial_indent="# ",
            subsequent_indent="# ",
        )  # fmt: skip
    )
    return f"""# Starter config for {robot.name} ({robot.nv} joints) written by `smc-pin init`.
{joints}
# Run it with `smc-pin run THIS_FILE`; change what the comments say, then see
# docs/howto/other-robots.md for gains and docs/reference/config.md for every key.
robot:
  urdf: {urdf}
  payload_frame: {frame}          # where the payload sits (`smc-pin robots {source}` lists frames)
  locked_joints: {locked}         # fixed at their neutral value (a gripper's fingers)
  payload_com: [0.0, 0.0, 0.0]    # m, the payload's COM in payload_frame: set yours
{friction_line}  # torque limits from the URDF (N·m): {limits}; override with robot.torque_limit
model:
  error: 0.1                      # the controller's model 10% off (the paper's test); 0: exact
plant:
  payload_mass: "{payload:g}"     # kg: 5% of the arm's {mass:.3g} kg (an expression of t works)
  disturbance: ["{d_amplitude:g}*sin(2*t)"]   # N·m on every joint: the paper's d(t), scaled to the
                                  # lightest joint ({lightest:.2g} kg·m²)
{friction}reference:
{limits_line}  sinusoid:                       # around {where}, starting at rest
    offset: {_fmt(offset)}
    amplitude: {_fmt(amplitude)}   # inside the limits, at most {TORQUE_SHARE:g} of the torque
    frequency: {_fmt(frequency)}   # Hz
    phase: -1.5707963267948966
observer:                         # the gains the shipped arms run with
  gamma1: 400
  gamma2: 40000
  k: 10
  theta1_0: -10
  theta2_0: -100
controller:
  residual_compensation: true     # reject per joint what the model misses
  psi: 20
  k: 1
  eta0: -5
identifier:
  method: momentum                # no acceleration needed; robust to encoder noise
{momentum_line}  residual_gain: 150              # 1/s, below observer.gamma1
  p0: [0.0, 0.0]
  p_min: [0.0, -10.0]
  p_max: [{max(10.0, 10 * payload):g}, 10.0]            # kg, N·m: the estimate's bounds
  feedback:
    controller: {{mode: lowpass, tau: 0.01}}
    observer: {{mode: lowpass, tau: 0.02}}
sim:
{duration_line}detection:
  enabled: true                   # collisions, actuator faults, bad samples (docs: Faults)
{warmup_line}  relearn_window: 1.0             # s: learnt again over this after a fault moves the
                                  # residual's floor (a lock, an offset)
{floor_line}"""


def write_starter(source: str, out: Path | None) -> Path | None:
    """Write the starter config to ``out`` (never over an existing file); print it when None."""
    text = starter_config(source)
    if out is None:
        print(text, end="")
        return None
    if out.exists():
        raise ConfigError(f"--out {out}: the file exists; choose another name")
    return write_text_atomic(out, text)
