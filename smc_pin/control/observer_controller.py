"""The controller side of the loop as one object driven by measurements: what a robot runs.

Each control sample t_k = t0 + k T, from the measured position q(t_k) alone:

1. the velocity the controller uses: the observer's x̂2[k] (the paper), a filtered finite
   difference of q, or a velocity the caller measured (``velocity_source="measured"``);
2. the controller's torque û (eq. 18 and its family) from q, that velocity, the reference at
   k T (timed from the loop's start, whatever the robot's clock read then) and the fed-back
   estimate [m̂_p, d̂]; η advances (eq. 15); the torque is saturated,
   ``|u_i| ≤ u_max,i``;
3. the observer advances one period with q and the applied torque (eqs. 3, 4, 11);
4. the identifier solves eq. (32) with the acceleration paired as ``pairing`` says (see
   :mod:`smc_pin.control.identifier`); what the controller and the observer are fed of it goes
   through their :class:`~smc_pin.control.identifier.EstimateFilter`. A controller that adapts its
   own estimate (``adapts_estimate``, e.g. Slotine–Li) uses that one: it is the estimate reported
   (``p_hat``, ``p_fed``); an identifier beside it feeds the observer only (without one, the
   observer is fed the controller's estimate).

:meth:`ObserverController.update` returns the torque to hold until the next sample. The object
knows nothing of plants, files or configs (:meth:`ObserverController.from_config` hands the
building to the set-up layer, wired in as ``config_builder``): a simulator, a real robot's loop
or a replay of recorded data are all clients of it.

The loop's contract, the reactions and the identification paths are mixins in their own modules,
over the state :mod:`smc_pin.control.loop_state` declares.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from smc_pin.control.base import Controller, Identifier, Reference
from smc_pin.control.decoupled import DecoupledResidual
from smc_pin.control.detection import Detection, FaultDetector
from smc_pin.control.events import PayloadChangeDetector
from smc_pin.control.gains import GainLike, diag_gain
from smc_pin.control.identification_paths import HOLD_HISTORY, IdentificationPaths
from smc_pin.control.identifier import EstimateFilter
from smc_pin.control.loop_contract import LoopContract
from smc_pin.control.loop_state import ObserverStart, check_loop_settings, torque_limits
from smc_pin.control.measurement_check import MeasurementCheck
from smc_pin.control.momentum import MomentumResidual
from smc_pin.control.observer import SlidingObserver
from smc_pin.control.reactions import _reactions
from smc_pin.control.stiction import StictionAllowance
from smc_pin.control.velocity import FilteredDifference
from smc_pin.dynamics.interface import Array

#: samples of the observer's steps kept to replay from a sensor fault's onset when the fault
#: is found late (a freeze takes ``freeze_distance`` of the reference's travel)
SAMPLE_HISTORY = 100


class ObserverController(LoopContract, IdentificationPaths):
    """Observer, controller, saturation, identifier and feedback filters, sampled at ``period``.

    Readable after each :meth:`update` (the state after sample k, used at sample k + 1; read,
    not written):
    ``q_hat``, ``dq_hat`` (x̂1, x̂2 at t_k + T), ``theta1``, ``theta2``, ``eta``, ``p_hat`` (the raw
    estimate [m̂_p, d̂]), ``p_fed`` (what the controller is fed), ``well_conditioned`` (whether
    this sample's identification was usable), ``u_cmd`` (the torque before saturation), ``u``
    (the returned torque), ``velocity`` (the velocity the controller used) and ``s_c``.

    Args:
        controller: any :class:`Controller` (its model is the robot's nominal model).
        observer: the sliding observer, on the same model.
        reference: the reference y_r(t), sampled at k T: its time is the loop's since
            :meth:`reset`'s ``t0`` (a robot's clock may read anything at the first sample).
        period: the sampling period T (s).
        torque_limit: u_max per joint (inf for none).
        identifier: None for no identification (the estimate stays at ``p0``).
        feedback: what the controller is fed of p̂.
        observer_feedback: what the observer is fed of p̂.
        velocity_source: ``observer`` | ``finite_difference`` | ``measured`` (the caller passes
            ``velocity=`` to :meth:`update`: a tachometer, or a simulator's true velocity).
        velocity_cutoff_hz: the cut-off of the filtered difference.
        pairing: ``consistent`` | ``current``, see :mod:`smc_pin.control.identifier`.
        observer_start: the observer's initial state, applied by :meth:`reset`.
        p0: p̂(0) when there is no identifier (default: the feedback filter's initial value).
        time_tolerance: how far (a fraction of T) a call's t may be from t0 + k T and still be
            that sample (scheduling jitter).
        max_missed_samples: missed samples (a call's t a few periods on) bridged by the observer
            with the torque held; a longer gap is an error.
        max_bad_samples: consecutive non-finite measurements ridden through (the observer
            predicts with the torque held) before the ``sensor`` reaction applies.
        detector: the fault detector on the momentum residual (needs ``residual``); None for no
            detection of collisions, payload changes and actuator faults (non-finite
            measurements are detected always).
        reactions: per detection kind, ``none`` | ``hold`` (the reference frozen at the current
            position) | ``compliant`` (gravity and payload compensation only) | ``stop`` (zero
            torque; ``stopped`` is set). Default: ``hold`` for a sensor fault, ``none`` else.
        compliant_damping: N·m·s/rad per joint (or one for all) that ``compliant`` adds:
            u = G(q, m̂_p) − D q̇ (q̇ the velocity the controller uses). 0: gravity and payload
            only, the arm coasts on its momentum and yields to any disturbance.
        accommodate: compensate an actuator's identified gain (within the torque limits).
        hold_on_collision: while a collision detection lasts (from its joint's residual
            crossing, 0.3 s at most), the estimate [m̂_p, d̂] the controller, the observer and
            the residual use is held at its value 30 ms before the detection opened (before
            now, when that crossing came more than 0.15 s after the opening): the identifier
            does not take a contact for a payload or a disturbance, and the residual shows the
            contact whole. Not where the joints do not outnumber the unknowns [m_p, d] (the
            two-link): there the identifier explains any torque, and a payload change taken
            for a contact was held unidentified.
        on_detection: called with each new :class:`~smc_pin.control.detection.Detection`,
            and again with it when its kind changes (a payload detection found a collision, a
            collision found an actuator fault, an actuator fault refuted).
        measurement_check: frozen and jumping joint measurements, ridden through as
            non-finite ones (:class:`~smc_pin.control.measurement_check.MeasurementCheck`);
            None for none.
        max_blind: s of bad measurements in a row after which the controller stops (zero
            torque, ``stopped``): a prediction does not hold a joint for long.
        stiction: the residual's part a joint's dry friction may leave near a velocity
            reversal, removed before the detector sees it
            (:class:`~smc_pin.control.stiction.StictionAllowance`); None for none.
    """

    __slots__ = ()  # the state's slots: smc_pin.control.loop_state

    # longer than ~60 lines: the arguments are the controller side's whole configuration, checked
    # once
    def __init__(
        self,
        *,
        controller: Controller,
        observer: SlidingObserver,
        reference: Reference,
        period: float,
        torque_limit: GainLike,
        identifier: Identifier | None = None,
        feedback: EstimateFilter | None = None,
        observer_feedback: EstimateFilter | None = None,
        velocity_source: str = "observer",
        velocity_cutoff_hz: float = 50.0,
        pairing: str = "consistent",
        observer_start: ObserverStart | None = None,
        p0: Sequence[float] | Array | None = None,
        time_tolerance: float = 0.25,
        residual: MomentumResidual | None = None,
        compensate_residual: bool = False,
        events: PayloadChangeDetector | None = None,
        max_missed_samples: int = 5,
        max_bad_samples: int = 10,
        detector: FaultDetector | None = None,
        reactions: Mapping[str, str] | None = None,
        compliant_damping: GainLike = 0.0,
        accommodate: bool = True,
        hold_on_collision: bool = True,
        on_detection: Callable[[Detection], None] | None = None,
        measurement_check: MeasurementCheck | None = None,
        max_blind: float = 0.25,
        stiction: StictionAllowance | None = None,
    ) -> None:
        check_loop_settings(
            velocity_source=velocity_source, pairing=pairing, period=period,
            velocity_cutoff_hz=velocity_cutoff_hz, time_tolerance=time_tolerance,
            max_missed_samples=max_missed_samples, max_bad_samples=max_bad_samples,
            max_blind=max_blind, residual=residual, compensate_residual=compensate_residual,
            detector=detector, stiction=stiction, identifier=identifier,
        )  # fmt: skip
        n = observer.n
        n_p = 1 + observer.disturbance_input.shape[1]
        if controller.model.nv != n:
            raise ValueError(f"controller has {controller.model.nv} joints, observer {n}")
        self.controller, self.observer, self.identifier = controller, observer, identifier
        self.reference = reference
        self.period = float(period)
        self.n, self.n_p = n, n_p
        self.torque_limit = torque_limits(torque_limit, n)
        self._neg_limit = -self.torque_limit
        if p0 is None:
            p0 = feedback.p0 if feedback is not None else np.zeros(n_p)
        self.p0 = np.asarray(p0, dtype=np.float64).copy()
        if self.p0.shape != (n_p,):
            raise ValueError(f"p0: expected {n_p} values [m_p, d...], got {self.p0.size}")
        self.feedback = feedback if feedback is not None else EstimateFilter(self.p0, mode="off")
        self.observer_feedback = (
            observer_feedback if observer_feedback is not None
            else EstimateFilter(self.p0, mode="off")
        )  # fmt: skip
        self.velocity_source = velocity_source
        self.velocity_cutoff_hz = float(velocity_cutoff_hz)
        self.pairing = pairing
        self.consistent = pairing == "consistent"
        self.observer_start = observer_start if observer_start is not None else ObserverStart()
        self.time_tolerance = float(time_tolerance)
        self._t_tol = self.time_tolerance * self.period
        self._from_observer = velocity_source == "observer"
        self._adaptive = bool(controller.adapts_estimate)
        self.residual, self.compensate_residual, self.events = (
            residual, compensate_residual, events,
        )  # fmt: skip
        self.max_missed_samples, self.max_bad_samples = (
            int(max_missed_samples),
            int(max_bad_samples),
        )
        self.detector, self.accommodate, self.on_detection = detector, accommodate, on_detection
        self._fed_before = (
            deque(maxlen=max(1, int(round(HOLD_HISTORY / self.period))))
            if detector is not None and hold_on_collision and (identifier is None or n > n_p)
            else None
        )  # (not where the joints do not outnumber the unknowns: see hold_on_collision)
        self._held, self._held_until = False, -1
        self._decoupler = (
            DecoupledResidual(residual.regression.model)
            if detector is not None and detector.decoupled and residual is not None
            else None
        )
        self._measurement, self._measurement_mode = measurement_check, ""
        self._stiction = stiction
        self._max_blind_samples = max(1, int(round(max_blind / self.period)))
        # the last samples' observer steps, to replay when a sensor fault is found late
        self._history: deque[tuple[Array, Array, Array, Array, Array, Array]] | None = (
            deque(maxlen=SAMPLE_HISTORY) if measurement_check is not None else None
        )
        self.reactions = _reactions(reactions)
        self.compliant_damping = diag_gain(compliant_damping, n, "compliant_damping")
        if np.any(~(self.compliant_damping >= 0)):
            raise ValueError("compliant_damping: every value must be >= 0 (N·m·s/rad)")
        self._shape = (n,)
        self._zeros = np.zeros(n)
        self._momentum = identifier is not None and not identifier.needs_acceleration
        # a residual on eq. (32)'s regression steps after the identifier (the path's own)
        self._residual_after = residual is not None and residual.after_identifier
        self._momentum_path = self._momentum or (residual is not None and not self._residual_after)
        self._after_observer = self._choose_path()
        self.t0 = math.nan  # the time of sample 0: none before reset
        self.velocity = np.zeros(n)
        self._velocity_filter: FilteredDifference | None = None
        self._clear_samples()
        self._refresh_estimates()  # p_hat, p_fed

    # -- construction from a config ----------------------------------------------------------
    #: what :meth:`from_config` calls: the set-up layer's builder, wired in by the package
    #: (``smc_pin/__init__.py``), so that this layer imports nothing of configs
    config_builder: ClassVar[
        Callable[[str | Path | dict[str, Any], Sequence[str]], ObserverController] | None
    ] = None

    @classmethod
    def from_config(
        cls, path: str | Path | dict[str, Any], overrides: Sequence[str] = ()
    ) -> ObserverController:
        """Built from a config file (or its mapping) exactly as ``smc-pin run`` builds it, and
        reset at the config's q0 (``plant.q0``, or the reference at t = 0): ready for
        ``update(0.0, q)``, or :meth:`reset` it at the robot's own start. ``overrides`` are
        ``--set`` strings such as ``"model.error=0"``. Sensor noise, quantisation, delay and
        the plant are the simulation's, not the controller's: they are not built here."""
        if cls.config_builder is None:  # pragma: no cover - the package always wires it
            raise RuntimeError("no config builder: import smc_pin first")
        return cls.config_builder(path, list(overrides))

    # -- the loop --------------------------------------------------------------------------------
    def reset(self, q0: Sequence[float] | Array, t0: float = 0.0) -> None:
        """Initial state: x̂1(0) = q0 unless ``observer_start.q_hat`` says otherwise, x̂2(0), Θ,
        η(0), p̂(0); the next :meth:`update` is at ``t0`` (s, on the loop's clock: a robot's
        own; the reference, the detection's warm-up and the measurement check are timed from
        it)."""
        q0 = diag_gain(q0, self.n, "q0")
        start = self.observer_start
        q_hat0 = q0 if start.q_hat is None else start.q_hat
        self.observer.reset(q_hat0, start.dq_hat, start.theta1, start.theta2)
        self.controller.reset()
        if self.identifier is not None:
            self.identifier.reset()
            self.identifier.rows = None  # every joint's balance (a lock is for one run)
        self.feedback.reset()
        self.observer_feedback.reset()
        self._velocity_filter = (
            FilteredDifference(self.velocity_cutoff_hz, q0)
            if self.velocity_source == "finite_difference"
            else None
        )
        self.t0 = float(t0)
        self._clear_samples()
        self._dq_hat_prev = self.observer.dq_hat
        for part in (self.residual, self.events, self._decoupler, self._stiction):
            if part is not None:
                part.reset()
        if self.detector is not None:
            self.detector.reset(self.t0)
        if self._fed_before is not None:
            self._fed_before.clear()
        self._held, self._held_until = False, -1
        if self._measurement is not None:
            self._measurement.reset(q0, self.reference_at(0)[0], self.t0)
        self._refresh_estimates()

    # longer than ~60 lines: the docstring is the loop's contract; the body is the per-sample hot
    # path in one piece (each call a real robot's loop would pay)
    def update(
        self,
        t: float,
        q: Sequence[float] | Array,
        *,
        velocity: Sequence[float] | Array | None = None,
        applied_torque: Sequence[float] | Array | None = None,
    ) -> Array:
        """One control sample from the measured position ``q`` at time ``t``; returns the
        saturated torque to hold until the next sample.

        ``q`` (and ``velocity``, ``applied_torque``) may be any array-like of the controller's
        n joints. ``velocity``: the measured velocity, required with
        ``velocity_source="measured"`` and ignored otherwise. ``applied_torque``: the torque that
        acts over this period when it is not the one returned (a known actuation delay, or a
        measured torque); the observer and the identifier use it (a NaN or infinite value on a
        joint is replaced by the torque returned there, counted in ``bad_torque_samples``).

        What a real loop does is part of the contract: a ``t`` within ``time_tolerance`` periods
        of the next sample is that sample; a repeated ``t`` gets the torque already computed; a
        ``t`` up to ``max_missed_samples`` periods late bridges the missed samples (the observer
        propagates with the torque held; they are counted in ``missed_samples``); a NaN or
        infinite measurement is a sensor fault, ridden through with the torque held and the
        observer predicting (``bad_samples``; after ``max_bad_samples`` in a row the
        ``sensor`` reaction applies).

        Raises:
            ValueError: before :meth:`reset`; a ``q`` of the wrong length (it names the joints);
                ``t`` before the last sample or more than ``max_missed_samples`` periods late.
        """
        k, T = self.k, self.period
        if not abs(t - (self.t0 + k * T)) <= self._t_tol:  # also before reset: t0 is NaN
            k = self._off_schedule(t)
            if k < 0:  # the sample of the last call, again
                return self.u
        if type(q) is not np.ndarray or q.dtype != np.float64 or q.shape != self._shape:
            q = self._as_joints(q, "q")
        if velocity is not None:
            velocity = self._as_joints(velocity, "velocity")
        if applied_torque is not None:
            applied_torque = self._as_joints(applied_torque, "applied_torque")
        measurement = self._measurement
        if (velocity is not None and not np.isfinite(velocity).all()) or (
            measurement is None and not math.isfinite(q.dot(q))
        ):  # (with a measurement check, the check's own test of q says whether it is finite)
            return self._ride_through(t, q)
        i = k - self._ref_first
        if 0 <= i < self._ref_len:  # the block in hand (reference_at, without the call)
            y, dy, ddy = self._ref
            y_r, dy_r, ddy_r = y[i], dy[i], ddy[i]
        else:
            y_r, dy_r, ddy_r = self.reference_at(k)
        if measurement is not None:
            # (judged against the reference the arm is driven to: under a reaction it is not
            # the user's, and a joint held still while that moves on is no locked joint)
            y_m = y_r if not self._special else self._tracked_reference(q, y_r)
            bad, mode = measurement.step(t, q, y_m)
            if bad is not None or mode or measurement.changed:  # (the common sample: none)
                q_bad = self._checked(t, q, y_r, bad, mode)
                if q_bad is not None:
                    return self._ride_through(t, q_bad, self._measurement_mode)
        if self._bad_run:
            self._end_bad_run(t)
        observer = self.observer
        dq_hat_k = observer.x_hat[1]  # x̂2[k] (the row: the property costs a call); step replaces it
        if self._from_observer:
            v_c = dq_hat_k
        elif self._velocity_filter is not None:
            v_c = self._velocity_filter.step(q, self._dt_velocity)
            self._dt_velocity = T
        else:
            if velocity is None:
                raise ValueError("velocity_source 'measured': pass velocity= to update")
            v_c = velocity
        r = self._before_control(t, q, v_c) if self._momentum_path else self.residual_torque
        p_obs = self.observer_feedback.value
        u_cmd, u, acting = self._command(q, v_c, y_r, dy_r, ddy_r, self.feedback.value, r)
        self.u_cmd, self.u, self.velocity = u_cmd, u, v_c
        applied = acting if applied_torque is None else self._applied(applied_torque, acting)

        # the observer is told the torque r estimates, as it is told d̂: r then integrates the
        # observer's correction (an extended state), which removes the observer's lag on what
        # its model misses; the loop s³ + Γ1 s² + Γ2 s + K_O Γ2 is stable for K_O < Γ1
        u_obs = applied + r if self.compensate_residual else applied
        if self._history is not None:
            self._remember((observer.x_hat, observer.theta, q, u_obs, p_obs, r))
        observer.step(q, u_obs, T, p_obs[0], p_obs[1:])
        if self._pinned is not None:
            self._pin_observer(q)
        self._after_observer(q, v_c, dq_hat_k, applied, k)
        self._dq_hat_prev = dq_hat_k
        self._applied_prev = applied
        self.k = k + 1
        if self._adaptive or self.identifier is None:
            self._refresh_estimates()
        else:  # the common case, inline
            self.p_hat, self.p_fed = self.identifier.p_hat, self.feedback.value
        if self.events is not None:
            raw = self.identifier.p_raw if self.identifier is not None else None
            self.event = self.events.step(
                t, float(self.p_hat[0]), None if raw is None else float(raw[0])
            )
        return u
