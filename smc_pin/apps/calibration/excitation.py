"""The calibration's excitation: a finite Fourier series per joint around the start,
q_i(t) = c_i + Σ_l A_il sin(2π l f0 t + φ_il), scaled inside the position, velocity and torque
limits; of ``calibration.candidates`` random draws, the one whose regressor (on the nominal model)
is best conditioned."""

from __future__ import annotations

import json
import math

import numpy as np

from smc_pin.dynamics.interface import Array
from smc_pin.dynamics.parameters import Layout, layout, regressor
from smc_pin.dynamics.robot import RobotModel
from smc_pin.setup.schema import Config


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
        "reference.waypoints=null", "reference.cartesian=null", "reference.file=null",
        "reference.check_limits=true",
        "controller.type=computed_torque", "controller.residual_compensation=false",
        "identifier.enabled=false", "identifier.events.enabled=false",
        f"plant.payload_mass={cfg.calibration.payload_mass}",
        f"plant.disturbance={json.dumps(['0'] * k)}",
        f"plant.q0={json.dumps(q0.tolist())}", f"plant.dq0={json.dumps(dq0.tolist())}",
        f"sim.duration={cfg.calibration.duration}", "metrics.after=0", "model.calibration=null",
    ]  # fmt: skip
