"""The configuration schema: every section and key of a YAML config, typed and validated
(pydantic). Allowed names of the extension points come from their registries; reading a file and
its overrides is :mod:`smc_pin.setup.loading`.

One class per config section and a docstring per key (the configuration reference's source).
The reference's sections, the faults and their detection and the calibration have modules of
their own (:mod:`~smc_pin.setup.schema_motion`, :mod:`~smc_pin.setup.schema_faults`,
:mod:`~smc_pin.setup.schema_calibration`); every name is importable from here.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import (
    BeforeValidator,
    Field,
    model_validator,
)

from smc_pin.control.base import CONTROLLERS, IDENTIFIERS
from smc_pin.control.velocity import VelocitySource
from smc_pin.setup.schema_calibration import (  # noqa: F401  (the schema's names, in one place)
    CalibrationConfig,
    CouplingConfig,
    TransmissionConfig,
)
from smc_pin.setup.schema_faults import (  # noqa: F401
    ActuatorFaultConfig,
    CollisionFaultConfig,
    DetectionConfig,
    FaultConfig,
    ReactionConfig,
    SensorFaultConfig,
)
from smc_pin.setup.schema_motion import (  # noqa: F401
    CartesianConfig,
    ReferenceConfig,
    SinusoidConfig,
    WaypointsConfig,
)
from smc_pin.setup.schema_types import (  # noqa: F401
    GAIN_LIMIT,
    Gain,
    NegativeGain,
    NonNegativeGain,
    NonPositiveGain,
    PositiveGain,
    SignalText,
    _gain_check,
    _registered,
    _renamed,
    _Section,
    _yaml_off,
)
from smc_pin.sim.plants import PLANTS


class RobotConfig(_Section):
    urdf: str = Field(
        description="URDF path (relative to the config file), 'two_link', or a robot name"
    )
    package_dirs: list[str] = Field(default_factory=list)
    """Folders searched for the URDF's package:// meshes (relative to the config)."""
    payload_frame: str | None = None
    """The frame the payload is attached to (`smc-pin robots NAME` suggests one); a run needs
    one, a calibration from a log without a payload does not."""
    payload_com: list[float] = Field(
        default_factory=lambda: [0.0, 0.0, 0.0], min_length=3, max_length=3
    )
    """m, the payload's centre of mass in the payload frame."""
    payload_inertia: list[list[float]] | None = None
    """kg·m²/kg, the payload's normalised 3 × 3 inertia about its COM (default: a point)."""
    friction: NonNegativeGain | None = None
    """N·m·s/rad, viscous friction F per joint (default: the URDF's <dynamics damping>)."""
    torque_limit: (
        Annotated[
            float | list[float],
            _gain_check(lambda v: v > 0, "positive (inf for no limit)", bounded=False),
        ]
        | None
    ) = None
    """N·m, the saturation u_max per joint (default: the URDF's effort limits; inf for none)."""
    locked_joints: list[str] = Field(default_factory=list)
    """Joints locked at 0 and removed from the model."""


class ModelConfig(_Section):
    dynamics: Literal["plant", "urdf", "paper_closed_form"] = "plant"
    """The controller's model: `plant` (the plant's), `urdf` (the URDF even beside the closed-form
    plant) or `paper_closed_form` (eqs. 42-45, the two-link only)."""
    error: float = Field(0.0, gt=-1.0, le=1.0)
    """Relative error of every inertial parameter of the controller's model (seeded, uniform in
    ±error)."""
    seed: int | None = None
    """Seed of the model error (null: a fixed default)."""
    #: a folder written by ``smc-pin calibrate`` (or its calibration.yaml): the controller's,
    #: observer's and identifier's model take its parameters; model.error is not applied on top
    calibration: str | None = None
    #: a nominal URDF other than the plant's (a CAD model against the "real" robot), relative to
    #: the config; model.error applies on top of it
    urdf: str | None = None


class MuJoCoConfig(_Section):
    """The MuJoCo plant: what a real arm has and the controller's model does not."""

    integrator: Literal["rk4", "implicitfast", "euler"] = "rk4"
    """MuJoCo's integrator."""
    timestep: float | None = Field(None, gt=0, description="s; default control_dt / substeps")
    armature: NonNegativeGain = 0.0  # kg·m², rotor inertia reflected through the gearbox
    frictionloss: NonNegativeGain | None = None  # N·m, dry friction; None: the URDF's friction
    damping: NonNegativeGain | None = None
    """N·m·s/rad, the plant's viscous friction per joint (or one for all); null: the model's
    (``robot.friction``). A plant-only value is viscous friction the model does not know."""
    joint_limits: bool = True
    """Whether the URDF's position limits act as joint stops."""


class PlantConfig(_Section):
    engine: _registered(PLANTS) = "pinocchio"  # type: ignore[valid-type]
    """The simulated robot: `pinocchio` (RK4 on the rigid-body model) or `mujoco` (the URDF compiled
    by MuJoCo)."""
    dynamics: Literal["urdf", "paper_closed_form"] = "urdf"
    """The Pinocchio plant's dynamics: `urdf` or `paper_closed_form` (eqs. 42-45)."""
    #: the Pinocchio plant's dry friction from the URDF's <dynamics friction>: smooth or off
    coulomb_friction: Annotated[Literal["smooth", "off"], BeforeValidator(_yaml_off)] = "smooth"
    coulomb_velocity: float = Field(
        0.01, gt=0,
        description="rad/s, v_s of F_c tanh(v / v_s); the model compensates with the same "
        "when model.dynamics is plant",
    )  # fmt: skip
    mujoco: MuJoCoConfig = Field(default_factory=MuJoCoConfig)
    payload_mass: SignalText = 0.0
    """kg, the true payload mass m_p(t): a number or an expression of t."""
    payload_com: list[float] | None = Field(None, min_length=3, max_length=3)
    """m, the true payload's COM in the payload frame, when it is not ``robot.payload_com``
    (what the controller assumes): for ``identifier.payload: mass_com`` to find."""
    disturbance: list[SignalText] = Field(default_factory=lambda: [0.0], min_length=1)  # type: ignore[arg-type]
    """N·m, the true disturbance channels d(t), each a number or an expression of t."""
    disturbance_input: list[list[float]] | None = None
    """The n × k map B_d of the disturbance channels onto the joints (default: ones)."""
    q0: Gain | None = None  # None: start on the reference, y_r(0)
    dq0: Gain = 0.0
    """rad/s, the initial velocity."""
    faults: list[FaultConfig] = Field(default_factory=list)
    """Faults of the arm, its actuators and its sensors, injected on the plant side (each with
    its ``kind``: collision, actuator, sensor)."""


class ObserverConfig(_Section):
    gamma1: PositiveGain = 100.0
    """Γ1 of eq. (3), per joint (1/s)."""
    gamma2: PositiveGain = 5000.0
    """Γ2 of eq. (3), per joint (1/s²)."""
    k: float = Field(10.0, gt=0)
    """k_o of the observer's tanh switching (eq. 3)."""
    theta1_0: NegativeGain = -10.0
    """Θ1(0), < 0 (Remark 1 of the paper)."""
    theta2_0: NegativeGain = -100.0
    """Θ2(0), < 0."""
    lambda1: NonNegativeGain = 1.0
    """λ1 of the gain adaptation (eq. 4)."""
    lambda2: NonNegativeGain = 1.0
    """λ2 of the gain adaptation (eq. 4)."""
    rho1: NonNegativeGain = 1.0
    """ρ1 of the gain adaptation (eq. 4)."""
    rho2: NonNegativeGain = 1.0
    """ρ2 of the gain adaptation (eq. 4)."""
    q_hat0: Gain | None = None
    """rad, x̂1(0) (default: the first measured q)."""
    dq_hat0: Gain = 0.0
    """rad/s, x̂2(0)."""
    use_disturbance: bool = True
    """Include the B_d d̂ term in the observer's model."""
    integrator: Literal["euler", "semi_implicit"] = "euler"
    """`euler` (as on a controller board) or `semi_implicit` (stiff friction)."""


class ControllerConfig(_Section):
    type: _registered(CONTROLLERS) = "adaptive_smc"  # type: ignore[valid-type]
    """The control law (a name of the controller registry)."""
    psi: PositiveGain = 20.0
    """ψ of the sliding surface (eq. 12), per joint (rad/s)."""
    k: float = Field(1.0, gt=0)
    """k_c of the k-tanh switching (eq. 18)."""
    eta0: NonPositiveGain = -5.0
    """η(0) of eq. (15), ≤ 0 (rad/s²)."""
    lambda_: NonNegativeGain = Field(1.0, alias="lambda")
    """λ_c of eq. (15)."""
    rho: NonNegativeGain = 1.0
    """ρ_c of eq. (15)."""
    disturbance_feedforward: bool = True
    """Subtract B_d d̂ from the torque (an extension of the paper)."""
    #: sign_smc / tanh_smc: the constant switching gain K (η ≡ −K), in rad/s²
    gain: NonNegativeGain = 5.0
    #: slotine_li: K_D in N·m·s/rad ("auto": ψ_i H_ii(q0)), and the adaptation gains Γ of [m_p, d]
    kd: NonNegativeGain | Literal["auto"] = "auto"
    adapt_gamma: NonNegativeGain = 20.0
    """slotine_li: Γ, the adaptation gains of [m_p, d]."""
    #: feed back −r, the momentum residual: per joint, the torque the model still misses
    residual_compensation: bool = False


class VelocityConfig(_Section):
    """Where the controller's velocity comes from."""

    source: Annotated[VelocitySource, _renamed("oracle", "measured")] = "observer"
    """The controller's velocity: `observer` (x̂2, the paper), `finite_difference` (filtered), or
    `measured` (a tachometer; in simulation the plant's true velocity)."""
    cutoff_hz: float = Field(50.0, gt=0)
    """Hz, cut-off of the filtered finite difference."""


class SensorConfig(_Section):
    """Measurement realism; each off by default."""

    noise_std: NonNegativeGain = 0.0  # rad, Gaussian, seeded
    quantization: NonNegativeGain = 0.0  # rad per encoder count
    delay: int = Field(0, ge=0, le=1000)  # whole control periods
    seed: int = 0
    """Seed of the encoder noise."""


class FeedbackConfig(_Section):
    mode: Annotated[Literal["lowpass", "raw", "off"], BeforeValidator(_yaml_off)] = "lowpass"
    """`lowpass` (first order), `raw` (the paper's literal scheme; it chatters) or `off` (p̂(0)
    throughout)."""
    tau: float = Field(0.01, gt=0)
    """s, the low-pass time constant."""


class FeedbackSection(_Section):
    controller: FeedbackConfig = Field(default_factory=FeedbackConfig)
    observer: FeedbackConfig = Field(
        default_factory=lambda: FeedbackConfig(mode="lowpass", tau=0.02)
    )


class MomentumConfig(_Section):
    """``identifier.method: momentum``: the filtered momentum balance, no acceleration."""

    tau: float = Field(0.05, gt=0, le=10, description="s, the regression's low-pass")
    window: float = Field(0.0, ge=0, le=10, description="s of summed least squares; 0: per sample")


class EventsConfig(_Section):
    """The on-line payload change detector (``payload_events`` in the summary)."""

    enabled: bool = True
    """Report payload changes (`payload_events`)."""
    threshold: float = Field(0.3, gt=0, description="kg of change within a window")
    window: float = Field(0.2, gt=0, le=10)
    """s, the window a change must happen within."""
    smoothing: float = Field(0.02, gt=0, le=10, description="s, low-pass of m̂_p before the test")


class IdentifierConfig(_Section):
    enabled: bool = True
    """Identify [m_p, d] on-line."""
    method: _registered(IDENTIFIERS) = "paper"  # type: ignore[valid-type]  # paper: eq. (32)
    """`paper` (eq. 32) or `momentum` (the filtered momentum balance; no acceleration)."""
    payload: Literal["mass", "mass_com"] = "mass"
    """`mass`: m_p at the configured ``robot.payload_com``; `mass_com`: its first moments m·c too
    (a real payload's COM is not known; the momentum method, on-line and in `smc-pin
    identify`)."""
    momentum: MomentumConfig = Field(default_factory=MomentumConfig)
    residual_gain: float = Field(50.0, gt=0, le=1e5, description="1/s, K_O of the residual")
    events: EventsConfig = Field(default_factory=EventsConfig)
    p0: list[float] | None = None
    """p̂(0) = [m_p, d1..dk] (default: zeros)."""
    p_min: list[float] | None = None
    """Lower bounds of the projection (default: [0, -inf...])."""
    p_max: list[float] | None = None
    """Upper bounds of the projection (default: inf)."""
    pairing: Literal["consistent", "current"] = "consistent"
    """Which acceleration eq. (32) pairs with a sample: `consistent` or `current` (see the
    identifier)."""
    min_rcond: float = Field(1e-3, ge=0, lt=1)
    """Samples whose column-equilibrated reciprocal condition number is below this keep the last
    estimate."""
    feedback: FeedbackSection = Field(default_factory=FeedbackSection)

    @model_validator(mode="after")
    def _moments_by_momentum(self) -> IdentifierConfig:
        if self.payload == "mass_com" and self.method != "momentum":
            raise ValueError(
                "payload: mass_com is identified by the momentum method (method: momentum); "
                f"{self.method!r} estimates the mass at the configured COM"
            )
        return self


#: the most samples a run may have: its log holds every one, allocated at its start (9 GB for
#: the UR5 with faults)
MAX_SAMPLES = 10_000_000


class SimConfig(_Section):
    duration: float = Field(10.0, gt=0, le=1e5)
    """s, the simulated time."""
    control_dt: float = Field(1e-3, ge=1e-5, le=1.0)
    """s, the control period T (10 µs at least: 100 kHz)."""
    substeps: int = Field(1, ge=1, le=1000)
    """Plant integration steps per control period."""
    state_bound: float = Field(1e3, gt=0)
    """A state beyond this magnitude ends the run as diverged."""

    @model_validator(mode="after")
    def _samples(self) -> SimConfig:
        samples = self.duration / self.control_dt
        if samples > MAX_SAMPLES:
            raise ValueError(
                f"duration / control_dt = {self.duration:g} / {self.control_dt:g} = "
                f"{samples:.3g} samples, more than {MAX_SAMPLES:,}: the run's log holds every "
                "sample (shorten the run or lengthen control_dt)"
            )
        return self


class VizConfig(_Section):
    meshcat: bool = False
    """Show the run live in MeshCat (a browser on 127.0.0.1)."""
    speed: float = Field(1.0, gt=0, le=1000)
    """Playback speed of the live view and the replay."""
    fps: float = Field(30.0, gt=0, le=240)
    """Hz, frames of the replay."""
    html: bool = True
    """Write animation.html, the self-contained replay."""
    ghost: bool = True
    """Show the reference as a ghost robot."""
    payload_radius: float | None = Field(None, gt=0)
    """m, the payload's sphere (default: from its mass)."""
    start_delay: float = Field(3.0, ge=0, le=600)
    """s, wait for the browser before the live view starts."""
    hold: float = Field(0.0, ge=0)
    """s, keep the live viewer open after the run."""


class MetricsConfig(_Section):
    after: float = Field(2.0, ge=0)
    """s, metrics are measured over t ≥ after (past the transient)."""


class Config(_Section):
    """A whole run. ``path`` is where it was read from (relative paths resolve against it)."""

    robot: RobotConfig
    model: ModelConfig = Field(default_factory=ModelConfig)
    plant: PlantConfig = Field(default_factory=PlantConfig)
    reference: ReferenceConfig | None = None
    """What the arm tracks (a run needs one; ``calibrate --from-log`` and ``identify`` do not)."""
    observer: ObserverConfig = Field(default_factory=ObserverConfig)
    controller: ControllerConfig = Field(default_factory=ControllerConfig)
    identifier: IdentifierConfig = Field(default_factory=IdentifierConfig)
    velocity: VelocityConfig = Field(default_factory=VelocityConfig)
    sensor: SensorConfig = Field(default_factory=SensorConfig)
    sim: SimConfig = Field(default_factory=SimConfig)
    metrics: MetricsConfig = Field(default_factory=MetricsConfig)
    viz: VizConfig = Field(default_factory=VizConfig)
    calibration: CalibrationConfig = Field(default_factory=CalibrationConfig)
    detection: DetectionConfig = Field(default_factory=DetectionConfig)

    def to_dict(self) -> dict[str, Any]:
        """The resolved config as plain data (aliases, e.g. ``lambda``, as in YAML)."""
        return self.model_dump(by_alias=True, mode="json")
