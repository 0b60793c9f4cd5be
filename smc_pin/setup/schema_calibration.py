"""The ``calibration`` section: what ``smc-pin calibrate`` plans, reads and identifies (see
:mod:`smc_pin.setup.schema`)."""

from __future__ import annotations

import math
from typing import Literal

from pydantic import Field, field_validator

from smc_pin.setup.schema_types import _Section


class CouplingConfig(_Section):
    """One motor turning a second joint too (a coupled wrist: the TX40's motor 6 turns
    q5 + q6)."""

    motor: str
    """The joint whose motor this is, by name."""
    joint: str
    """The other joint it turns, by name."""
    ratio: float
    """Motor radians per radian of `joint` (32 for the TX40's motor 6 on q5)."""


class TransmissionConfig(_Section):
    """Gear ratios between the motors and the joints: a log's positions, velocities, torques
    and currents are then the motors' (q_motor = R q, τ = Rᵀ τ_motor)."""

    ratios: list[float] = Field(min_length=1)
    """Motor radians per joint radian, one per joint (negative: the motor turns the other
    way)."""
    couplings: list[CouplingConfig] = Field(default_factory=list)
    """Entries of R off its diagonal: a motor that turns another joint too."""

    @field_validator("ratios")
    @classmethod
    def _nonzero(cls, v: list[float]) -> list[float]:
        if any(r == 0 or not math.isfinite(r) for r in v):
            raise ValueError(f"every ratio must be finite and nonzero, got {v}")
        return v


class CalibrationConfig(_Section):
    """``smc-pin calibrate``: the excitation, and what is identified."""

    payload_mass: float = Field(0.0, ge=0, description="kg, known, during the excitation")
    armature: bool = False  # identify the armature (rotor inertia) per joint too
    duration: float = Field(20.0, gt=0, le=600, description="s of each excitation trajectory")
    #: excitation trajectories fitted (each planned and run on its own); one more validates
    excitations: int = Field(2, ge=1, le=10)
    harmonics: int = Field(5, ge=1, le=20)
    """Harmonics of each joint's Fourier-series excitation."""
    base_frequency: float = Field(0.1, gt=0, le=10)
    """Hz, the fundamental of the excitation."""
    amplitude: float = Field(0.8, gt=0, le=1, description="share of the admissible range")
    candidates: int = Field(40, ge=1, le=10000)
    """Random excitations tried; the best conditioned is run."""
    seed: int = 0
    """Seed of the candidates."""
    filter_hz: float = Field(15.0, gt=0, description="zero-phase low-pass of the measurements")
    #: rad/s: a joint's equations near a moment it moves slower than this are not fitted (dry
    #: friction near rest is not F_c sign(q̇)); 0 fits every sample
    min_velocity: float = Field(0.05, ge=0)
    """rad/s: a joint's equations near a moment it moves slower than this are not fitted (dry
    friction near rest is not F_c sign(q̇)); 0 fits every sample."""
    max_condition: float = Field(1e4, gt=1)
    """The largest condition number of the regressor accepted."""
    #: a sample whose residual on any joint exceeds this many of that joint's residual RMS is
    #: left out of the fit with the samples around it (a burst of motion above filter_hz, a
    #: glitch); null fits every sample
    outlier_threshold: float | None = Field(5.0, gt=1)
    physical: bool = True
    """Fit physically consistent parameters (every body's pseudo-inertia positive
    semi-definite, friction and armature ≥ 0); false writes the unconstrained fit."""
    prior_weight: float = Field(1e-3, gt=0, le=1)
    """How strongly what the data cannot see is kept at the nominal: moving a parameter by its
    own scale costs this share of the fit's weighted residual."""
    offset: bool = False
    """Identify a constant torque offset per joint (a current sensor's or a gravity
    compensation's bias)."""
    torque_constants: list[float] | None = None
    """N·m/A per joint (at the motor with a ``transmission``): a log's ``i_<joint>`` currents
    times these are its torques."""
    transmission: TransmissionConfig | None = None
    """The log is the motors' (positions, velocities, torques or currents)."""
    joint_offsets: list[float] | None = None
    """rad per joint, added to the log's joint positions (after the transmission): where the
    encoders' zero is not the URDF's."""
    torque_timing: Literal["auto", "held", "sampled"] = "auto"
    """``held``: each logged torque was applied until the next sample (a ``smc-pin run`` log);
    ``sampled``: measured at its instant (a robot's currents); ``auto``: held for a log.npz,
    sampled for a CSV."""
    max_gap: float = Field(10.0, ge=1.5)
    """Sampling periods: a longer gap between two rows splits the log in two."""
