"""The state an :class:`~smc_pin.control.ObserverController` keeps between samples, declared
once: its parts (the loop's contract, the observer's prediction, the reactions, the identification
paths) are mixins over it, each in its own module, and the controller's ``__slots__`` live here.

Slots: more than 30 instance attributes would leave CPython's attribute lookups on the generic
dict path (no split keys), and these are read on every sample.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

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
    observer_start: Any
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

    def reference_at(self, k: int) -> tuple[Array, Array, Array]:  # pragma: no cover
        """y_r, ẏ_r, ÿ_r at sample k: :class:`~smc_pin.control.ObserverController`'s."""
        raise NotImplementedError
