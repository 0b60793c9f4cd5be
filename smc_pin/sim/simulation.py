"""The sampled-data closed loop: plant, observer, controller and identifier wired together.

At each control sample t_k = k T:

1. the controller reads q(t_k), the observer's x̂2 and the fed-back estimate, and computes û
   (eq. 18); η advances (eq. 15); the torque is saturated, ``|u_i| ≤ u_max,i``;
2. the observer advances one period with q(t_k) and the applied torque (eqs. 3, 4, 11);
3. the identifier solves eq. (32) from the finite difference of x̂2 and the applied torque
   (``pairing``, see :mod:`smc_pin.control.identifier`); the values fed back to the controller and
   the observer go through their own :class:`EstimateFilter` (low-pass / raw / off);
4. the plant (eq. 5, the true time-varying m_p(t), d(t)) integrates over [t_k, t_k + T] with the
   torque held (zero-order hold), by RK4 with ``substeps`` steps.

The loop stops at the first non-finite value or a state beyond ``state_bound`` and reports it.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from smc_pin.control import AdaptiveSmoothSMC, EstimateFilter, ProjectedIdentifier, SlidingObserver
from smc_pin.control.controller import saturate
from smc_pin.dynamics.interface import Array, DynamicsModel
from smc_pin.sim.references import Reference
from smc_pin.sim.signals import Signal

LOG_FIELDS = (
    "t", "q", "dq", "q_ref", "dq_ref", "ddq_ref", "q_hat", "dq_hat", "u", "u_cmd", "p_hat",
    "p_fb", "p_true", "theta1", "theta2", "eta", "s_c", "well_conditioned",
)  # fmt: skip


@dataclass
class Plant:
    """The true robot (eq. 5) with its time-varying payload mass and disturbance."""

    model: DynamicsModel
    payload_mass: Signal
    disturbance: Sequence[Signal]
    disturbance_input: Array
    q0: Array
    dq0: Array
    torque_limit: Array


@dataclass
class LoopSettings:
    duration: float = 10.0
    control_dt: float = 1e-3
    substeps: int = 1
    state_bound: float = 1e3
    pairing: str = "consistent"


@dataclass
class SimulationResult:
    log: dict[str, Array]
    steps: int
    diverged: bool = False
    reason: str = ""
    interrupted: bool = False
    loop_wall_time_s: float = 0.0
    extra: dict[str, float] = field(default_factory=dict)


def _signals_on(signals: Sequence[Signal], t: Array) -> Array:
    return np.stack([np.broadcast_to(s(t), t.shape) for s in signals], axis=-1).astype(np.float64)


def _rk4_step(
    model: DynamicsModel,
    q: Array,
    v: Array,
    tau: Array,
    h: float,
    m_p: tuple[float, float, float],
    ext: tuple[Array, Array, Array],
) -> tuple[Array, Array]:
    """One RK4 step of q̈ = H⁻¹(τ + B_d d − F q̇ − C q̇ − G); m_p/ext at t, t + h/2, t + h."""
    F = model.friction

    def acc(qq: Array, vv: Array, i: int) -> Array:
        return model.forward_dynamics(qq, vv, tau + ext[i] - F * vv, m_p[i])

    k1q, k1v = v, acc(q, v, 0)
    k2q, k2v = v + 0.5 * h * k1v, acc(q + 0.5 * h * k1q, v + 0.5 * h * k1v, 1)
    k3q, k3v = v + 0.5 * h * k2v, acc(q + 0.5 * h * k2q, v + 0.5 * h * k2v, 1)
    k4q, k4v = v + h * k3v, acc(q + h * k3q, v + h * k3v, 2)
    q_next = q + (h / 6.0) * (k1q + 2 * k2q + 2 * k3q + k4q)
    v_next = v + (h / 6.0) * (k1v + 2 * k2v + 2 * k3v + k4v)
    return q_next, v_next


def simulate(
    plant: Plant,
    controller: AdaptiveSmoothSMC,
    observer: SlidingObserver,
    identifier: ProjectedIdentifier | None,
    feedback: EstimateFilter,
    observer_feedback: EstimateFilter,
    reference: Reference,
    settings: LoopSettings,
    callbacks: Sequence[Callable[[int, dict[str, Array]], None]] = (),
) -> SimulationResult:
    """Run the closed loop; the components carry their initial state (``reset`` them first).

    Each callback is called as ``callback(k, log)`` after sample k is logged and integrated
    (progress bars, live viewers).
    """
    T = settings.control_dt
    N = int(round(settings.duration / T))
    n = plant.model.nv
    sub = settings.substeps
    h = T / sub
    tk = np.arange(N) * T
    # Everything that depends on time alone is evaluated once, vectorised.
    y_r, dy_r, ddy_r = reference.sample(tk)
    t_half = np.arange(2 * sub * N + 1) * (h / 2)  # every RK4 stage time
    m_true = np.broadcast_to(plant.payload_mass(t_half), t_half.shape).astype(np.float64)
    d_true = _signals_on(plant.disturbance, t_half)
    ext_true = d_true @ plant.disturbance_input.T  # B_d d(t), (len(t_half), n)

    n_p = 1 + plant.disturbance_input.shape[1]
    log = {
        "t": tk.copy(),
        "q_ref": y_r,
        "dq_ref": dy_r,
        "ddq_ref": ddy_r,
        "p_true": np.column_stack([m_true[:: 2 * sub][:N], d_true[:: 2 * sub][:N]]),
        "well_conditioned": np.ones(N, dtype=bool),
    }
    for name in ("q", "dq", "q_hat", "dq_hat", "u", "u_cmd", "theta1", "theta2", "eta", "s_c"):
        log[name] = np.full((N, n), np.nan)
    for name in ("p_hat", "p_fb"):
        log[name] = np.full((N, n_p), np.nan)

    if settings.pairing not in ("consistent", "current"):
        raise ValueError(f"pairing {settings.pairing!r}: allowed consistent, current")
    consistent = settings.pairing == "consistent"
    p0 = feedback.value.copy()
    q, v = plant.q0.astype(np.float64).copy(), plant.dq0.astype(np.float64).copy()
    result = SimulationResult(log=log, steps=0)
    dq_hat_prev = observer.dq_hat
    start = time.perf_counter()
    k = 0
    try:
        for k in range(N):
            p_ctrl, p_obs = feedback.value, observer_feedback.value
            u_cmd = controller.step(
                q, observer.dq_hat, y_r[k], dy_r[k], ddy_r[k], T, p_ctrl[0], p_ctrl[1:]
            )
            u = saturate(u_cmd, plant.torque_limit)
            log["q"][k], log["dq"][k] = q, v
            log["q_hat"][k], log["dq_hat"][k] = observer.q_hat, observer.dq_hat
            log["theta1"][k], log["theta2"][k] = observer.theta1, observer.theta2
            log["eta"][k], log["s_c"][k] = controller.eta, controller.s_c
            log["u"][k], log["u_cmd"][k] = u, u_cmd
            log["p_fb"][k] = p_ctrl
            log["p_hat"][k] = identifier.p_hat if identifier is not None else p0

            dq_hat_k = observer.dq_hat
            observer.step(q, u, T, p_obs[0], p_obs[1:])
            if identifier is not None and (consistent or k > 0):
                if consistent:
                    a = (observer.dq_hat - dq_hat_k) / T
                else:
                    a = (dq_hat_k - dq_hat_prev) / T
                p_hat = identifier.step(q, dq_hat_k, a, u)
                log["well_conditioned"][k] = identifier.last_well_conditioned
                feedback.step(p_hat, T)
                observer_feedback.step(p_hat, T)
            dq_hat_prev = dq_hat_k

            base = 2 * sub * k
            for j in range(sub):
                i = base + 2 * j
                q, v = _rk4_step(
                    plant.model, q, v, u, h,
                    (m_true[i], m_true[i + 1], m_true[i + 2]),
                    (ext_true[i], ext_true[i + 1], ext_true[i + 2]),
                )  # fmt: skip
            result.steps = k + 1
            reason = _check(settings.state_bound, tk[k] + T, plant.model.joint_names, {
                "q": q, "dq": v, "q_hat": observer.q_hat, "dq_hat": observer.dq_hat, "u": u_cmd,
            })  # fmt: skip
            if reason:
                result.diverged, result.reason = True, reason
                break
            for callback in callbacks:
                callback(k, log)
    except KeyboardInterrupt:
        result.interrupted = True
        result.reason = f"interrupted at t = {tk[k]:.4f} s"
    result.loop_wall_time_s = time.perf_counter() - start
    if result.steps < N:
        for key, arr in log.items():
            log[key] = arr[: result.steps]
    return result


def _check(bound: float, t: float, joints: list[str], values: dict[str, Array]) -> str:
    for name, arr in values.items():
        bad = ~np.isfinite(arr)
        if name != "u":
            bad |= np.abs(arr) > bound
        if bad.any():
            j = int(np.argmax(bad))
            return (
                f"{name} of joint {joints[j]!r} is {arr[j]:.6g} at t = {t:.4f} s "
                f"({'non-finite' if not np.isfinite(arr[j]) else f'beyond the bound {bound:g}'})"
            )
    return ""
