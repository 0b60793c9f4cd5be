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

import gc
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from smc_pin.control import AdaptiveSmoothSMC, EstimateFilter, ProjectedIdentifier, SlidingObserver
from smc_pin.control.controller import saturate
from smc_pin.dynamics.interface import Array, DynamicsModel
from smc_pin.sim.references import Reference
from smc_pin.sim.sensors import DelayLine, FilteredDifference, PositionSensor
from smc_pin.sim.signals import Signal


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
    velocity_source: str = "observer"  # observer | finite_difference | oracle
    velocity_cutoff_hz: float = 50.0
    noise_std: Array | float = 0.0  # rad, per joint
    quantization: Array | float = 0.0  # rad per encoder count, per joint
    delay: int = 0  # whole control periods
    seed: int = 0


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
    """One RK4 step of q̈ = H⁻¹(τ + B_d d − F q̇ − C q̇ − G); m_p/ext at t, t + h/2, t + h.

    The increments are taken on the velocity alone (k_q of a stage is the v of the stage before),
    which is the same RK4 with half the array arithmetic; and since v2 + v3 = 2v + (h/2)(a1 + a2)
    and v4 = v + h a3, the position increment v + 2(v2 + v3) + v4 is 6v + h (a1 + a2 + a3).
    """
    F, fd = model.friction, model.forward_dynamics
    u1 = tau + ext[1]
    half = 0.5 * h
    a1 = fd(q, v, tau + ext[0] - F * v, m_p[0])
    v2 = v + half * a1
    a2 = fd(q + half * v, v2, u1 - F * v2, m_p[1])
    v3 = v + half * a2
    a3 = fd(q + half * v2, v3, u1 - F * v3, m_p[1])
    v4 = v + h * a3
    a4 = fd(q + h * v3, v4, tau + ext[2] - F * v4, m_p[2])
    a23 = a2 + a3
    q_next = q + h * (v + (h / 6.0) * (a1 + a23))
    v_next = v + (h / 6.0) * (a1 + 2.0 * a23 + a4)
    return q_next, v_next


class ClosedLoop:
    """One closed-loop run: time-only signals precomputed, the log preallocated.

    :meth:`control` is one control sample (controller, saturation, observer, identifier and the
    feedback filters), :meth:`advance_plant` integrates the plant over one period, :meth:`run`
    loops over both. The benchmark times the first two separately.
    """

    def __init__(
        self,
        plant: Plant,
        controller: AdaptiveSmoothSMC,
        observer: SlidingObserver,
        identifier: ProjectedIdentifier | None,
        feedback: EstimateFilter,
        observer_feedback: EstimateFilter,
        reference: Reference,
        settings: LoopSettings,
    ) -> None:
        if settings.pairing not in ("consistent", "current"):
            raise ValueError(f"pairing {settings.pairing!r}: allowed consistent, current")
        if settings.velocity_source not in ("observer", "finite_difference", "oracle"):
            raise ValueError(
                f"velocity source {settings.velocity_source!r}: allowed observer, "
                "finite_difference, oracle"
            )
        self.plant, self.controller, self.observer = plant, controller, observer
        self.identifier, self.feedback, self.observer_feedback = (
            identifier, feedback, observer_feedback,
        )  # fmt: skip
        self.settings = settings
        self.consistent = settings.pairing == "consistent"
        T = self.T = settings.control_dt
        N = self.N = int(round(settings.duration / T))
        n = plant.model.nv
        sub = self.substeps = settings.substeps
        self.h = T / sub
        tk = np.arange(N) * T
        # Everything that depends on time alone is evaluated once, vectorised.
        self.y_r, self.dy_r, self.ddy_r = reference.sample(tk)
        t_half = np.arange(2 * sub * N + 1) * (self.h / 2)  # every RK4 stage time
        m_true = np.broadcast_to(plant.payload_mass(t_half), t_half.shape).astype(np.float64)
        d_true = _signals_on(plant.disturbance, t_half)
        ext_true = d_true @ plant.disturbance_input.T  # B_d d(t), (len(t_half), n)
        # the plant reads three stage values per RK4 substep: Python floats and a list of rows
        # index faster than numpy scalars and 2-D slicing
        self._m_stages: list[float] = m_true.tolist()
        self._ext_stages: list[Array] = list(ext_true)
        n_p = 1 + plant.disturbance_input.shape[1]
        self.log: dict[str, Array] = {
            "t": tk,
            "q_ref": self.y_r,
            "dq_ref": self.dy_r,
            "ddq_ref": self.ddy_r,
            "p_true": np.column_stack([m_true[:: 2 * sub][:N], d_true[:: 2 * sub][:N]]),
            "well_conditioned": np.ones(N, dtype=bool),
        }
        for name in ("q", "dq", "q_hat", "dq_hat", "u", "u_cmd", "theta1", "theta2", "eta", "s_c"):
            self.log[name] = np.full((N, n), np.nan)
        for name in ("p_hat", "p_fb"):
            self.log[name] = np.full((N, n_p), np.nan)
        self.p0 = feedback.value.copy()
        self._neg_limit = -plant.torque_limit
        self.q = plant.q0.astype(np.float64).copy()
        self.v = plant.dq0.astype(np.float64).copy()
        self._dq_hat_prev = observer.dq_hat
        noisy = np.any(np.asarray(settings.noise_std) > 0) or np.any(
            np.asarray(settings.quantization) > 0
        )
        self.sensor = (
            PositionSensor(
                np.broadcast_to(settings.noise_std, (n,)),
                np.broadcast_to(settings.quantization, (n,)),
                seed=settings.seed,
            )
            if noisy
            else None
        )
        self.source = settings.velocity_source
        self.velocity_filter = (
            FilteredDifference(settings.velocity_cutoff_hz, self.q)
            if self.source == "finite_difference"
            else None
        )
        self.delay = DelayLine(settings.delay, n) if settings.delay else None
        self._previous: tuple[Array, Array, Array] | None = None  # (q_m, v_c, u) of sample k−1
        if self.sensor is not None or self.source != "observer":
            self.log["q_meas"] = np.full((N, n), np.nan)
            self.log["dq_used"] = np.full((N, n), np.nan)

    @property
    def bytes_per_step(self) -> int:
        """Memory of the preallocated log per control sample."""
        return sum(a.nbytes for a in self.log.values()) // max(self.N, 1)

    def control(self, k: int) -> Array:
        """Control sample k from the measured q(t_k): returns the applied (saturated) torque."""
        log, T = self.log, self.T
        observer, controller, identifier = self.observer, self.controller, self.identifier
        q = self.q if self.sensor is None else self.sensor.measure(self.q)
        dq_hat_k = observer.dq_hat  # x̂2[k]: the observer's step below replaces its state
        if self.source == "observer":
            v_c = dq_hat_k
        elif self.velocity_filter is not None:
            v_c = self.velocity_filter.step(q, T)
        else:  # the true velocity: an oracle, for reference only
            v_c = self.v
        p_ctrl, p_obs = self.feedback.value, self.observer_feedback.value
        u_cmd = controller.step(
            q, v_c, self.y_r[k], self.dy_r[k], self.ddy_r[k], T, p_ctrl[0], p_ctrl[1:]
        )
        u = saturate(u_cmd, self.plant.torque_limit, self._neg_limit)
        if self.delay is not None:
            u = self.delay.push(u)  # what reaches the motors now was computed `delay` ago
        if "q_meas" in log:
            log["q_meas"][k], log["dq_used"][k] = q, v_c
        log["q"][k], log["dq"][k] = self.q, self.v
        log["q_hat"][k], log["dq_hat"][k] = observer.q_hat, dq_hat_k
        log["theta1"][k], log["theta2"][k] = observer.theta1, observer.theta2
        log["eta"][k], log["s_c"][k] = controller.eta, controller.s_c
        log["u"][k], log["u_cmd"][k] = u, u_cmd
        log["p_fb"][k] = p_ctrl
        log["p_hat"][k] = identifier.p_hat if identifier is not None else self.p0

        observer.step(q, u, T, p_obs[0], p_obs[1:])
        if self.source != "observer":
            # identification on the velocity the controller uses: the backward difference at k
            # paired with the sample it was taken from, k − 1 (the "consistent" pairing)
            if identifier is not None and self._previous is not None:
                q_prev, v_prev, u_prev = self._previous
                p_hat = identifier.step(q_prev, v_prev, (v_c - v_prev) / T, u_prev)
                log["well_conditioned"][k] = identifier.last_well_conditioned
                self.feedback.step(p_hat, T)
                self.observer_feedback.step(p_hat, T)
            self._previous = (q, v_c.copy(), u)
        elif identifier is not None and (self.consistent or k > 0):
            if self.consistent:
                a = (observer.dq_hat - dq_hat_k) / T
            else:
                a = (dq_hat_k - self._dq_hat_prev) / T
            p_hat = identifier.step(q, dq_hat_k, a, u)
            log["well_conditioned"][k] = identifier.last_well_conditioned
            self.feedback.step(p_hat, T)
            self.observer_feedback.step(p_hat, T)
        self._dq_hat_prev = dq_hat_k
        return u

    def advance_plant(self, k: int, u: Array) -> None:
        """Integrate the plant over [t_k, t_k + T] with the torque held (RK4, ``substeps``)."""
        m, ext, h = self._m_stages, self._ext_stages, self.h
        base = 2 * self.substeps * k
        q, v = self.q, self.v
        for j in range(self.substeps):
            i = base + 2 * j
            q, v = _rk4_step(
                self.plant.model, q, v, u, h, (m[i], m[i + 1], m[i + 2]),
                (ext[i], ext[i + 1], ext[i + 2]),
            )  # fmt: skip
        self.q, self.v = q, v

    def check(self, k: int, u_cmd: Array) -> str:
        """Why the state after sample k is unacceptable, or ``""``."""
        bound, obs = self.settings.state_bound, self.observer
        # Fast path: a sum of squares within bound² puts every entry within the bound, and is
        # NaN or inf when any entry is; only a failing state pays for the detailed check.
        # (ndarray.dot: half the call cost of the @ operator on these short vectors)
        q, v, x_hat = self.q, self.v, obs.x_hat.ravel()
        energy = q.dot(q) + v.dot(v) + x_hat.dot(x_hat)
        if energy <= bound * bound and math.isfinite(u_cmd.dot(u_cmd)):
            return ""
        return _check(self.settings.state_bound, float(self.log["t"][k]) + self.T,
                      self.plant.model.joint_names, {
            "q": self.q, "dq": self.v, "q_hat": self.observer.q_hat,
            "dq_hat": self.observer.dq_hat, "u": u_cmd,
        })  # fmt: skip

    def run(
        self, callbacks: Sequence[Callable[[int, dict[str, Array]], None]] = ()
    ) -> SimulationResult:
        result = SimulationResult(log=self.log, steps=0)
        start = time.perf_counter()
        k = 0
        # The loop allocates only short-lived arrays and lists, and holds no cycles: a pause of the
        # cyclic garbage collector would only add latency spikes (the p99 of the step).
        gc_was_enabled = gc.isenabled()
        gc.disable()
        try:
            for k in range(self.N):
                u = self.control(k)
                self.advance_plant(k, u)
                result.steps = k + 1
                reason = self.check(k, self.log["u_cmd"][k])
                if reason:
                    result.diverged, result.reason = True, reason
                    break
                for callback in callbacks:
                    callback(k, self.log)
        except KeyboardInterrupt:
            result.interrupted = True
            result.reason = f"interrupted at t = {self.log['t'][k]:.4f} s"
        finally:
            if gc_was_enabled:
                gc.enable()
        result.loop_wall_time_s = time.perf_counter() - start
        if result.steps < self.N:
            for key, arr in self.log.items():
                self.log[key] = arr[: result.steps]
        return result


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
    loop = ClosedLoop(
        plant, controller, observer, identifier, feedback, observer_feedback, reference, settings
    )
    return loop.run(callbacks)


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
