"""The simulated closed loop: a plant and the measurement-driven ObserverController.

At each control sample t_k = k T:

1. the sensor measures q(t_k) (noise, encoder quantisation: the simulation's side);
2. :meth:`ObserverController.update` computes the saturated torque from that measurement
   (velocity source, controller, observer, identifier and feedback filters); with a control
   delay, the torque that reaches the motors now is the one computed ``delay`` samples ago;
3. the plant (its own model of the robot, the true time-varying m_p(t), d(t)) advances over
   [t_k, t_k + T] with that torque held (zero-order hold).

The loop logs every sample and stops at the first non-finite value or a state beyond
``state_bound``, and says which. The ``measured`` velocity source hands the controller the
plant's true velocity (for reference only: no robot has it).
"""

from __future__ import annotations

import gc
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from smc_pin.control.events import PayloadChangeDetector
from smc_pin.control.observer_controller import ObserverController
from smc_pin.dynamics.interface import Array
from smc_pin.sim.faults import FaultInjector
from smc_pin.sim.plants import Plant
from smc_pin.sim.sensors import DelayLine, PositionSensor


@dataclass
class LoopSettings:
    """What the simulation adds to the controller: horizon, sensor realism, divergence bound."""

    duration: float = 10.0
    control_dt: float = 1e-3
    state_bound: float = 1e3
    measured_velocity: bool = False  # hand the controller the plant's true velocity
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
    #: the controller's reaction ``stop`` ended the run
    stopped: bool = False
    loop_wall_time_s: float = 0.0


class ClosedLoop:
    """One closed-loop run: the controller and the plant reset, the log preallocated.

    :meth:`control` is one control sample (measure, update the controller, log),
    :meth:`advance_plant` integrates the plant over one period, :meth:`run` loops over both.
    The benchmark times the first two separately. ``events``: a payload-change detector run
    on the logged estimate after the loop (the same events as on-line, without their cost in
    the loop); a controller that detects them on-line is logged as it goes.
    """

    # longer than ~60 lines: the log is preallocated here, each array beside the reason it exists
    def __init__(
        self,
        controller: ObserverController,
        plant: Plant,
        settings: LoopSettings,
        q0: Array,
        dq0: Array,
        events: PayloadChangeDetector | None = None,
        faults: FaultInjector | None = None,
    ) -> None:
        if abs(controller.period - settings.control_dt) > 1e-12 * settings.control_dt:
            raise ValueError(
                f"the controller's period {controller.period:g} s is not the loop's "
                f"control_dt {settings.control_dt:g} s"
            )
        if abs(plant.period - settings.control_dt) > 1e-12 * settings.control_dt:
            raise ValueError(
                f"the plant's period {plant.period:g} s is not the loop's "
                f"control_dt {settings.control_dt:g} s"
            )
        self.controller, self.plant, self.settings = controller, plant, settings
        if events is not None and controller.events is not None:
            raise ValueError("events: the controller detects payload changes on-line already")
        self.events = events  # run on the logged estimate after the loop
        self.faults = faults
        self._braked = False  # a brake held some joint at the last period
        if faults is not None:
            faults.reset()
        T = self.T = settings.control_dt
        N = self.N = int(round(settings.duration / T))
        n = plant.nv
        controller.reset(q0)
        plant.reset(q0, dq0)
        tk: Array = np.arange(N, dtype=np.float64) * T
        y_r, dy_r, ddy_r = controller.reference.sample(tk)
        n_p = controller.n_p
        self.log: dict[str, Array] = {
            "t": tk,
            "q_ref": y_r,
            "dq_ref": dy_r,
            "ddq_ref": ddy_r,
            "p_true": plant.scenario.parameters(tk),
            "well_conditioned": np.ones(N, dtype=bool),
        }
        # x̂ and Θ are logged as they are held, (2, n) a sample: one copy each; q_hat, dq_hat,
        # theta1, theta2 are views of those
        self._x_hat_log, self._theta_log = np.full((N, 2, n), np.nan), np.full((N, 2, n), np.nan)
        self.log["q_hat"], self.log["dq_hat"] = self._x_hat_log[:, 0], self._x_hat_log[:, 1]
        self.log["theta1"], self.log["theta2"] = self._theta_log[:, 0], self._theta_log[:, 1]
        for name in ("q", "dq", "u", "u_cmd", "eta", "s_c"):
            self.log[name] = np.full((N, n), np.nan)
        for name in ("p_hat", "p_fb"):
            self.log[name] = np.full((N, n_p), np.nan)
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
        self.measured_velocity = settings.measured_velocity
        self.delay = DelayLine(settings.delay, n) if settings.delay else None
        if controller.residual is not None:
            self.log["residual"] = np.full((N, n), np.nan)
        if controller.events is not None or events is not None:
            self.log["payload_event"] = np.zeros(N, dtype=bool)  # True where one was reported
        if events is not None and controller.identifier is not None:
            # the unprojected m̂_p after each sample (NaN before the first solve): whether the
            # estimate is a mass at all (PayloadChangeDetector)
            self.log["m_raw"] = np.full(N, np.nan)
        if faults is not None:
            self.log["tau_ext"] = np.zeros((N, n))  # the true external joint torque
        if self.sensor is not None or controller.velocity_source != "observer" or faults:
            self.log["q_meas"] = np.full((N, n), np.nan)
            self.log["dq_used"] = np.full((N, n), np.nan)
        log = self.log
        # the rows control() writes, looked up once
        self._rows = tuple(log[name] for name in ("q", "dq", "p_fb", "p_hat", "eta", "s_c", "u",
                                                   "u_cmd"))  # fmt: skip
        self._extra_rows: tuple[Any, ...] = (
            log.get("q_meas"), log.get("dq_used"), log.get("residual"), log.get("payload_event"),
            log["well_conditioned"],
        )  # fmt: skip
        self._m_raw_log = log.get("m_raw")
        self._plain = (
            self.sensor is None and not self.measured_velocity and self.delay is None
            and faults is None
        )  # fmt: skip

    @property
    def bytes_per_step(self) -> int:
        """Memory of the preallocated log per control sample."""
        return sum(a.nbytes for a in self.log.values()) // max(self.N, 1)

    def control(self, k: int) -> Array:
        """Control sample k from the measured q(t_k): returns the torque applied over it."""
        oc, plant = self.controller, self.plant
        q_log, dq_log, p_fb_log, p_hat_log, eta_log, s_c_log, u_log, u_cmd_log = self._rows
        q_true, v_true = plant.q, plant.v
        # the state the sample starts from (the controller's state after sample k − 1)
        q_log[k], dq_log[k] = q_true, v_true
        observer = oc.observer
        self._x_hat_log[k], self._theta_log[k] = observer.x_hat, observer.theta
        p_fb_log[k], p_hat_log[k] = oc.p_fed, oc.p_hat
        # t_k as a Python float: the same value as log["t"][k], cheaper arithmetic
        if self._plain:
            q = q_true
            u = sent = oc.update(k * self.T, q)
        else:
            q = q_true if self.sensor is None else self.sensor.measure(q_true)
            faults, t = self.faults, k * self.T
            if faults is not None:
                q = faults.measure(t, q)
            delayed = self.delay.next if self.delay is not None else None
            u = oc.update(
                t, q, velocity=v_true if self.measured_velocity else None, applied_torque=delayed
            )
            if self.delay is not None:
                u = self.delay.push(u)  # what reaches the motors now was computed `delay` ago
            sent = u  # what the controller sends (logged); the plant gets it through the faults
            if faults is not None:
                u, self.log["tau_ext"][k] = faults.actuate(t, u, q_true)
        q_meas_log, dq_used_log, residual_log, event_log, conditioned_log = self._extra_rows
        if q_meas_log is not None:
            q_meas_log[k], dq_used_log[k] = q, oc.velocity
        controller = oc.controller
        eta_log[k], s_c_log[k] = controller.eta, controller.s_c
        u_log[k], u_cmd_log[k] = sent, oc.u_cmd
        if residual_log is not None:
            residual_log[k] = oc.residual_torque
        if oc.event is not None:
            event_log[k] = True
        if not oc.well_conditioned:
            conditioned_log[k] = False
        if self._m_raw_log is not None:
            raw = oc.identifier.p_raw if oc.identifier is not None else None
            if raw is not None:
                self._m_raw_log[k] = raw[0]
        return u

    def advance_plant(self, k: int, u: Array) -> None:
        """Integrate the plant over [t_k, t_k + T] with the torque held."""
        self.plant.advance(u)
        if self.faults is not None:
            self._brakes(k)

    def _brakes(self, k: int) -> None:
        """Locked actuators: their joints held where the lock caught them."""
        assert self.faults is not None
        held = self.faults.locked((k + 1) * self.T, self.plant.q)
        if held or self._braked:  # (a release too: the plant integrates the joint again)
            self.plant.hold_joints(held)
            self._braked = bool(held)

    def check(self, k: int, u_cmd: Array) -> str:
        """Why the state after sample k is unacceptable, or ``""``."""
        bound, obs = self.settings.state_bound, self.controller.observer
        # Fast path: a sum of squares within bound² puts every entry within the bound, and is
        # NaN or inf when any entry is; only a failing state pays for the detailed check.
        # (ndarray.dot: half the call cost of the @ operator on these short vectors)
        q, v, x_hat = self.plant.q, self.plant.v, obs.x_hat.ravel()
        energy = q.dot(q) + v.dot(v) + x_hat.dot(x_hat)
        if energy <= bound * bound and math.isfinite(u_cmd.dot(u_cmd)):
            return ""
        return _check(bound, float(self.log["t"][k]) + self.T, self.plant.joint_names, {
            "q": q, "dq": v, "q_hat": obs.q_hat, "dq_hat": obs.dq_hat, "u": u_cmd,
        })  # fmt: skip

    def run(
        self, callbacks: Sequence[Callable[[int, dict[str, Array]], None]] = ()
    ) -> SimulationResult:
        """Each callback is called as ``callback(k, log)`` after sample k is logged and
        integrated (progress bars, live viewers)."""
        result = SimulationResult(log=self.log, steps=0)
        start = time.perf_counter()
        k = 0
        # The loop allocates only short-lived arrays and lists, and holds no cycles: a pause of the
        # cyclic garbage collector would only add latency spikes (the p99 of the step).
        gc_was_enabled = gc.isenabled()
        gc.disable()
        try:
            control, advance, check, oc = (
                self.control,
                self.plant.advance,
                self.check,
                self.controller,
            )
            brakes = self._brakes if self.faults is not None else None
            for k in range(self.N):
                advance(control(k))  # advance_plant(k, ·) without its call
                if brakes is not None:
                    brakes(k)
                result.steps = k + 1
                if oc.stopped:  # the reaction "stop": the run ends here, cleanly
                    result.stopped = True
                    break
                reason = check(k, oc.u_cmd)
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
        if self.events is not None:
            self.detect_events(result.steps)
        return result

    def detect_events(self, steps: int) -> None:
        """The payload-change detector over the first ``steps`` samples: fed, as it is on-line,
        the estimate after each update (the log holds the one before: the next row, then the
        controller's last)."""
        assert self.events is not None
        m_after = np.append(self.log["p_hat"][1:steps, 0], self.controller.p_hat[0])
        raw = self.log.get("m_raw")
        flags = self.log["payload_event"]
        flags[:] = False
        flags[self.events.scan(self.log["t"][:steps], m_after[:steps],
                               None if raw is None else raw[:steps])] = True  # fmt: skip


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
