"""The state an :class:`~smc_pin.control.ObserverController` keeps between samples, declared
once: its parts (the loop's contract, the observer's prediction, the reactions, the identification
paths) are mixins over it, each in its own module, and the controller's ``__slots__`` live here,
with the state's initial values (:meth:`LoopState._clear_samples`), what a loop reads of it, and
the checks of the settings it is built from.

Slots: more than 30 instance attributes would leave CPython's attribute lookups on the generic
dict path (no split keys), and these are read on every sample.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from smc_pin.control.gains import GainLike
from smc_pin.control.velocity import VELOCITY_SOURCES
from smc_pin.dynamics.interface import Array

if TYPE_CHECKING:  # types only: the mixins import nothing of each other
    from smc_pin.control.base import Controller, Identifier, Reference
    from smc_pin.control.decoupled import DecoupledResidual
    from smc_pin.control.detection import Detection, FaultDetector
    from smc_pin.control.events import PayloadChangeDetector, PayloadEvent
    from smc_pin.control.identifier import EstimateFilter
    from smc_pin.control.measurement_check import Mask, MeasurementCheck
    from smc_pin.control.momentum import MomentumResidual
    from smc_pin.control.observer import SlidingObserver
    from smc_pin.control.stiction import StictionAllowance
    from smc_pin.control.velocity import FilteredDifference


PAIRINGS = ("consistent", "current")
#: reference samples evaluated at once (vectorised), ahead of the samples that use them
REFERENCE_BLOCK = 4096


@dataclass
class ObserverStart:
    """The observer's initial state: x̂1(0) (None: the first measured q), x̂2(0), Θ1(0), Θ2(0)."""

    q_hat: GainLike | None = None
    dq_hat: GainLike = 0.0
    theta1: GainLike = -10.0
    theta2: GainLike = -100.0


class LoopState:
    """What the controller side holds (see :class:`~smc_pin.control.ObserverController`)."""

    __slots__ = (
        "controller", "observer", "identifier", "reference", "period", "n", "n_p",
        "torque_limit", "_neg_limit", "p0", "feedback", "observer_feedback", "velocity_source",
        "velocity_cutoff_hz", "pairing", "consistent", "observer_start", "time_tolerance",
        "_from_observer", "_adaptive", "t0", "k", "u", "u_cmd", "velocity", "well_conditioned",
        "_velocity_filter", "_previous", "_dq_hat_prev", "_ref_first", "_ref_len", "_ref",
        "_t_tol", "p_hat", "p_fed", "residual", "compensate_residual", "events",
        "residual_torque", "_momentum", "_momentum_path", "_residual_after", "_after_observer",
        "max_missed_samples", "max_bad_samples", "detector", "reactions", "accommodate",
        "on_detection", "compliant_damping", "detections", "missed_samples", "repeated_samples",
        "bad_samples", "bad_torque_samples", "_bad_run", "_sensor_detection", "_dt_velocity",
        "mode", "stopped", "reactions_applied", "_hold", "_gain", "_bias",
        "_special", "_shape", "_zeros", "_applied_prev", "event", "_measurement",
        "_measurement_mode", "_settle_k", "_history", "_last_step", "_max_blind_samples",
        "_decoupler",
        "_fed_before", "_held", "_held_until", "_stiction", "_pinned", "_rejoin", "_untrusted",
    )  # fmt: skip

    # the parts
    controller: Controller
    observer: SlidingObserver
    identifier: Identifier | None
    reference: Reference
    residual: MomentumResidual | None
    events: PayloadChangeDetector | None
    detector: FaultDetector | None
    _decoupler: DecoupledResidual | None
    _stiction: StictionAllowance | None
    _fed_before: deque[tuple[int, Array, Array]] | None
    _held: bool
    _held_until: int
    feedback: EstimateFilter
    observer_feedback: EstimateFilter
    on_detection: Callable[[Detection], None] | None
    _measurement: MeasurementCheck | None
    _measurement_mode: str
    _settle_k: int
    _max_blind_samples: int
    #: per sample, what the observer's step took: (x̂, Θ before it, q, u, p̂ fed, r), while
    #: some joint's value repeats (a freeze's replay reaches back to the sample before its
    #: first repeat), else empty
    _history: deque[tuple[Array, Array, Array, Array, Array, Array]] | None
    #: the last sample's entry while no value repeats (outside the deque: its clear and append
    #: are the common sample's cost); the deque's first when a value starts repeating
    _last_step: tuple[Array, Array, Array, Array, Array, Array] | None
    # settings
    period: float
    n: int
    n_p: int
    torque_limit: Array
    _neg_limit: Array
    p0: Array
    velocity_source: str
    velocity_cutoff_hz: float
    pairing: str
    consistent: bool
    observer_start: ObserverStart
    time_tolerance: float
    _t_tol: float
    _from_observer: bool
    _adaptive: bool
    compensate_residual: bool
    _momentum: bool
    _momentum_path: bool
    _residual_after: bool
    _after_observer: Callable[[Array, Array, Array, Array, int], None]
    max_missed_samples: int
    max_bad_samples: int
    reactions: dict[str, str]
    accommodate: bool
    compliant_damping: Array
    _shape: tuple[int]
    _zeros: Array
    # per sample
    t0: float
    k: int
    u: Array
    u_cmd: Array
    velocity: Array
    well_conditioned: bool
    _velocity_filter: FilteredDifference | None
    _previous: tuple[Array, Array, Array] | None
    _dq_hat_prev: Array
    _ref_first: int
    _ref_len: int
    _ref: tuple[Array, Array, Array]
    p_hat: Array
    p_fed: Array
    residual_torque: Array
    _applied_prev: Array
    event: PayloadEvent | None
    # the loop's contract, detections and reactions
    detections: list[Detection]
    missed_samples: int
    repeated_samples: int
    bad_samples: int
    bad_torque_samples: int
    _bad_run: int
    _sensor_detection: Detection | None
    _dt_velocity: float
    mode: str
    stopped: bool
    #: the reactions that took effect, in order: ``{"t", "kind", "mode"}`` (the sample's time,
    #: the detection kind that caused it, the reaction); a blind stop's kind is ``sensor``
    reactions_applied: list[dict[str, float | str]]
    _hold: Array | None
    #: per joint, where a locked joint is held (NaN: free); None: none locked
    _pinned: Array | None
    #: the joint whose torque balance the identifier leaves out while its accommodated gain is
    #: refined (a mask); None: every joint's is in
    _untrusted: Mask | None
    #: released locked joints blending back to their reference: (joint, from t, for s, from q)
    _rejoin: list[tuple[int, float, float, float]]
    _gain: Array | None
    #: N·m per joint the actuators add to their command (identified biases), None: none
    _bias: Array | None
    _special: bool

    def _clear_samples(self) -> None:
        """No sample yet: the loop's memory of the last one, and the reference block."""
        n = self.n
        self.k = 0
        self.u, self.u_cmd = np.zeros(n), np.zeros(n)
        self.well_conditioned = True
        self._previous: tuple[Array, Array, Array] | None = None
        self._dq_hat_prev = np.zeros(n)
        self._ref: tuple[Array, Array, Array] = (np.empty((0, n)),) * 3
        self._ref_first, self._ref_len = 0, 0
        self.residual_torque = np.zeros(n)
        self._applied_prev = np.zeros(n)
        self.event = None
        self.detections = []
        if self._history is not None:  # a replay never reaches back before the reset
            self._history.clear()
        self._last_step = None
        self.missed_samples = self.repeated_samples = self.bad_samples = self._bad_run = 0
        self.bad_torque_samples = 0  # an applied_torque NaN or infinite on some joint
        self._sensor_detection: Detection | None = None
        self._settle_k = 0
        self._dt_velocity = self.period
        self.mode, self.stopped = "normal", False
        self.reactions_applied = []
        self._hold: Array | None = None
        self._pinned: Array | None = None
        self._rejoin: list[tuple[int, float, float, float]] = []
        self._gain: Array | None = None
        self._bias: Array | None = None
        self._untrusted: Mask | None = None
        self._special = False  # a reaction or an accommodation is active

    # -- state ---------------------------------------------------------------------------------
    @property
    def q_hat(self) -> Array:
        """x̂1: the observer's estimate of q at the next sample."""
        return self.observer.q_hat

    @property
    def dq_hat(self) -> Array:
        """x̂2: the observer's estimate of q̇ at the next sample."""
        return self.observer.dq_hat

    @property
    def theta1(self) -> Array:
        return self.observer.theta1

    @property
    def theta2(self) -> Array:
        return self.observer.theta2

    @property
    def eta(self) -> Array:
        """The controller's switching gain η (eq. 15) for the next sample."""
        return self.controller.eta

    @property
    def s_c(self) -> Array:
        """The sliding surface Ŝ_c of the last sample (eq. 12)."""
        return self.controller.s_c

    def _refresh_estimates(self) -> None:
        """``p_hat`` and ``p_fed``: plain attributes (read every sample by a logging loop)."""
        if self._adaptive:
            self.p_hat = self.p_fed = self.controller.p_hat
        else:
            self.p_hat = self.identifier.p_hat if self.identifier is not None else self.p0
            self.p_fed = self.feedback.value

    @property
    def actuator_gains(self) -> Array | None:
        """The actuators' identified gains the command is divided by (None: no accommodation)."""
        return None if self._gain is None else self._gain.copy()

    @property
    def ill_conditioned_steps(self) -> int:
        return self.identifier.ill_conditioned_steps if self.identifier is not None else 0

    @property
    def t(self) -> float:
        """The time of the next expected :meth:`update`."""
        return self.t0 + self.k * self.period

    def reference_at(self, k: int) -> tuple[Array, Array, Array]:
        """y_r, ẏ_r, ÿ_r at sample k, k T after the loop's start (evaluated ahead in
        vectorised blocks)."""
        i = k - self._ref_first
        y, dy, ddy = self._ref
        if not 0 <= i < len(y):
            self._ref_first = first = k - k % REFERENCE_BLOCK
            t: Array = np.arange(first, first + REFERENCE_BLOCK, dtype=np.float64) * self.period
            self._ref = y, dy, ddy = self.reference.sample(t)
            self._ref_len = len(y)
            i = k - first
        return y[i], dy[i], ddy[i]


def check_loop_settings(
    *, velocity_source: str, pairing: str, period: float, velocity_cutoff_hz: float,
    time_tolerance: float, max_missed_samples: int, max_bad_samples: int, max_blind: float,
    residual: MomentumResidual | None, compensate_residual: bool,
    detector: FaultDetector | None, stiction: StictionAllowance | None,
    identifier: Identifier | None,
) -> None:  # fmt: skip
    """The :class:`~smc_pin.control.ObserverController`'s settings: each in its range, and
    each part given with the parts it needs."""
    if velocity_source not in VELOCITY_SOURCES:
        raise ValueError(
            f"velocity source {velocity_source!r}: allowed {', '.join(VELOCITY_SOURCES)}"
        )
    if pairing not in PAIRINGS:
        raise ValueError(f"pairing {pairing!r}: allowed {', '.join(PAIRINGS)}")
    if not period > 0:
        raise ValueError(f"period must be positive, got {period}")
    if not velocity_cutoff_hz > 0:
        raise ValueError("velocity cutoff_hz must be positive")
    if not 0 < time_tolerance < 0.5:
        raise ValueError(f"time_tolerance must be in (0, 0.5) periods, got {time_tolerance}")
    if max_missed_samples < 0 or max_bad_samples < 0:
        raise ValueError("max_missed_samples and max_bad_samples must be >= 0")
    if not max_blind > 0:
        raise ValueError(f"max_blind must be positive (s), got {max_blind}")
    for name, given in (("compensate_residual", compensate_residual), ("detector", detector)):
        if given and residual is None:
            raise ValueError(f"{name} needs a residual (a MomentumResidual)")
    if stiction is not None and detector is None:
        raise ValueError("stiction needs a detector (it only changes what the detector sees)")
    if (
        residual is not None
        and residual.after_identifier
        and getattr(residual.regression, "identifier", None) is not identifier
    ):
        raise ValueError("a residual on eq. (32)'s regression needs that identifier")


def torque_limits(torque_limit: GainLike, n: int) -> Array:
    """u_max per joint: one value for all, or n; each positive (inf for no limit)."""
    limit = np.asarray(torque_limit, dtype=np.float64)
    out = np.full(n, float(limit)) if limit.ndim == 0 else limit.copy()
    if out.shape != (n,) or np.any(~(out > 0)):
        raise ValueError(f"torque_limit: expected {n} positive values (inf for no limit)")
    return out
