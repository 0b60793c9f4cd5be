"""The faults a run injects (``plant.faults``) and their detection (``detection``, with its
``reaction``): sections of :mod:`smc_pin.setup.schema`, where a config's names are imported
from."""

from __future__ import annotations

from typing import Annotated, Literal, get_args

from pydantic import Field, model_validator

from smc_pin.control.lock_test import LOCK_DISTANCE
from smc_pin.control.reactions import Reaction
from smc_pin.control.thresholds import RELEARN_AFTER
from smc_pin.setup.schema_types import NonNegativeGain, PositiveGain, _Section


class CollisionFaultConfig(_Section):
    """A collision: a force at a frame, a half-sine over ``duration``."""

    kind: Literal["collision"]
    """Which fault this is."""
    t: float = Field(ge=0)
    """s, the contact's start."""
    duration: float = Field(gt=0, le=60)
    """s, the length of the half-sine."""
    frame: str
    """The frame the force acts at (its origin, or ``point`` in it)."""
    force: list[float] = Field(min_length=3, max_length=3)
    """N, the peak force in the world frame (its direction only, when ``magnitude`` is given)."""
    magnitude: float | None = Field(None, gt=0)
    """N, the peak force's norm: ``force`` scaled to it (null: ``force`` as given). A sweep can
    then draw a direction uniform on the sphere, ``force`` of three ``normal(0, 1)``, and its
    magnitude apart."""
    point: list[float] = Field(default_factory=lambda: [0.0, 0.0, 0.0], min_length=3, max_length=3)
    """m, where the force acts, in the frame's coordinates."""

    @model_validator(mode="after")
    def _direction(self) -> CollisionFaultConfig:
        if self.magnitude is not None and not any(self.force):
            raise ValueError("force is [0, 0, 0]: with magnitude it gives the direction")
        return self

    def peak_force(self) -> tuple[float, float, float]:
        """N, the peak force in the world frame: ``force``, scaled to ``magnitude`` if given."""
        fx, fy, fz = self.force
        if self.magnitude is None:
            return fx, fy, fz
        scale = self.magnitude / (fx * fx + fy * fy + fz * fz) ** 0.5
        return fx * scale, fy * scale, fz * scale


class ActuatorFaultConfig(_Section):
    """An actuator delivering ``gain`` times its command plus ``bias``, or locked."""

    kind: Literal["actuator"]
    """Which fault this is."""
    t: float = Field(ge=0)
    """s, the fault's start."""
    joint: str
    """The joint, by name."""
    gain: float = Field(1.0, ge=0, le=10)
    """The share of the command the actuator delivers (0.5: half its torque)."""
    bias: float = 0.0
    """N·m, a constant torque added."""
    locked: bool = False
    """The joint's brake holds it where it is (the command has no effect)."""
    duration: float | None = Field(None, gt=0)
    """s, how long it lasts (null: to the end)."""


class SensorFaultConfig(_Section):
    """A joint's measurement gone wrong."""

    kind: Literal["sensor"]
    """Which fault this is."""
    t: float = Field(ge=0)
    """s, the fault's start."""
    joint: str
    """The joint, by name."""
    mode: Literal["nan", "freeze", "offset"] = "nan"
    """``nan`` (no value), ``freeze`` (held at its value at t) or ``offset`` (plus ``value``)."""
    value: float = 0.0
    """rad, the offset of ``mode: offset``."""
    duration: float | None = Field(None, gt=0)
    """s, how long it lasts (null: to the end)."""


FaultConfig = Annotated[
    CollisionFaultConfig | ActuatorFaultConfig | SensorFaultConfig, Field(discriminator="kind")
]
#: the tags of ``FaultConfig``'s union (``plant.faults[i].kind``)
FAULT_CONFIG_KINDS: tuple[str, ...] = tuple(
    get_args(c.model_fields["kind"].annotation)[0]
    for c in (CollisionFaultConfig, ActuatorFaultConfig, SensorFaultConfig)
)


class ReactionConfig(_Section):
    """What the controller does on a detection, per kind."""

    collision: Reaction = "none"
    """On a collision: ``none``, ``hold`` (the reference frozen where the arm is), ``compliant``
    (gravity and payload compensation only) or ``stop`` (zero torque; the run ends, results
    written)."""
    payload: Reaction = "none"
    """On a payload change (the identifier follows it in any case)."""
    actuator: Reaction = "none"
    """On an actuator fault (its gain is accommodated in any case, see ``accommodate``)."""
    sensor: Reaction = "hold"
    """After ``max_bad_samples`` non-finite measurements in a row."""


class DetectionConfig(_Section):
    """Fault detection on the momentum residual, and the loop's tolerance of a real robot."""

    enabled: bool = False
    """Detect collisions, payload changes and actuator faults (builds the momentum residual)."""
    threshold: PositiveGain | None = None
    """N·m, one per joint or one for all; null: ``factor`` times the residual's floor over
    ``warmup``."""
    warmup: list[float] = Field(default_factory=lambda: [0.5, 1.5], min_length=2, max_length=2)
    """s, [start, end] of the fault-free, settled window the thresholds are learnt over (a
    part of it that stands out of the rest, a transient it should not have seen, is reported:
    ``faults.standouts``)."""
    relearn_window: float | None = Field(None, gt=0, le=3600)
    """s the thresholds are learnt again over, after a fault that moved the residual's floor
    (a lock, a sensor's offset, a persistent detection: ``relearn_after``), never lower than
    they were; null: the warm-up's length. A warm-up long enough to see every posture of a
    slow reference need not blind the detector that long each time."""
    factor: float = Field(4.0, gt=1, le=1000)
    """The threshold's margin over the warm-up floor."""
    min_threshold: float = Field(0.05, ge=0)
    """N·m, the smallest threshold learnt."""
    decoupled: bool = True
    """Also detect on the decoupled residual diag(H) H⁻¹ r, its thresholds learnt over
    ``warmup`` as r's are (not with a given ``threshold``): r's noise is coupled over the
    joints by H and sets the proximal joints' thresholds high; w's is each joint's own."""
    hysteresis: float = Field(0.5, gt=0, le=1)
    """A detection clears when every residual is below this share of its threshold."""
    persist: float = Field(0.03, gt=0, le=10)
    """s a single-joint residual proportional to its torque must last to be an actuator fault."""
    alignment: float = Field(0.9, gt=0, le=1)
    """|cos| between the residual and the payload column above which it is a payload change."""
    relearn_after: float | None = Field(RELEARN_AFTER, gt=0, le=3600)
    """s a collision detection may last with learnt thresholds: then it is no contact but the
    residual's floor on a motion the warm-up did not see (a model error): it closes (a false
    alarm, ``persistent``) and the thresholds are learnt again over a warm-up's length, never
    lower than they were (no detection meanwhile; said in the run's warnings); null: it stays
    open until the residuals clear, and no new detection opens meanwhile. (A sensor's lasting
    offset, taken as measured, has them learnt again too.)"""
    reaction: ReactionConfig = Field(default_factory=ReactionConfig)
    compliant_damping: NonNegativeGain = 0.0
    """N·m·s/rad, one per joint or one for all: what the ``compliant`` reaction adds to gravity
    and payload compensation, u = G(q, m̂_p) − D q̇. 0 (the issue's definition): the arm coasts
    on its momentum and yields to any disturbance; with D it drifts at d/D under a disturbance
    torque d (the UR5 after a contact: 0.31 rad with 5 N·m·s/rad, 3.1 rad without)."""
    hold_on_collision: bool = True
    """While a collision detection lasts (from its joint's residual crossing, 0.3 s at most),
    hold the estimate [m̂_p, d̂] the controller, the observer and the residual use at its value
    30 ms before the detection opened (before now, when that crossing came more than 0.15 s
    after the opening): the identifier does not take the contact for a payload or a
    disturbance (which spread it over every joint and fooled the isolation), and the residual
    shows it whole. Not where the joints do not outnumber the unknowns [m_p, d] (the two-link:
    its identifier explains any torque, and a payload change taken for a contact was held
    unidentified)."""
    accommodate: bool = True
    """Compensate an actuator's identified gain, within the torque limits."""
    max_bad_samples: int = Field(10, ge=0, le=100000)
    """Bad measurements (non-finite, frozen, jumping) in a row ridden through before the sensor
    reaction; a jump that lasts longer is an offset, taken as measured."""
    max_blind: float = Field(0.25, gt=0, le=3600)
    """s of bad measurements in a row (a joint predicted, not measured) after which the
    controller stops: zero torque, the run ends with its results."""
    freeze_distance: float | None = Field(2e-3, gt=0)
    """rad: a joint whose value repeats bit for bit while its reference travels this far is a
    frozen sensor, or five of its encoder's counts when that is more (the count read from the
    measurements before the check is armed, at ``warmup``'s end: a 12-bit encoder's five are
    7.7 mrad); null: not checked."""
    jump: float | None = Field(0.01, gt=0)
    """rad: a joint this far from its own extrapolation (the last good value plus the last good
    change per sample; no model, no observer) is a jumping sensor; null: not checked."""
    lock_distance: float | None = Field(LOCK_DISTANCE, gt=0)
    """rad: a joint that stays within a quarter of this of where it stopped (its encoder's
    noise going on, not repeating bit for bit: that is ``freeze_distance``'s frozen sensor)
    while its reference moves this far from there, its residual above its threshold (a torque
    holds it), is locked, an actuator fault (a brake, a jammed gear): detected (gain 0), its
    reference held where it stopped and no torque asked of it, until it moves again (released:
    controlled again, its reference blended back to its own); null: not checked."""
    max_missed_samples: int = Field(5, ge=0, le=100000)
    """Missed samples (a late call) bridged by the observer; a longer gap is an error."""
    stiction_band: float | None = Field(0.1, gt=0)
    """rad/s: with a model that has dry friction (F_c), a joint this slow may stick, and the
    residual's part within F_c is not taken for a fault there (and for a few of the residual's
    time constants after); null: not allowed. No effect on a model without dry friction."""
