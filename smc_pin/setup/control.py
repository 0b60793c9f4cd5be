"""The controller side of a config: observer, controller, identifier, residual and feedback
filters, assembled into an :class:`~smc_pin.control.ObserverController`.

The controller and the identifier are looked up in their registries
(:data:`~smc_pin.control.base.CONTROLLERS`, :data:`~smc_pin.control.base.IDENTIFIERS`); the
tables below say how each class takes its settings from the config."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from smc_pin.control import (
    AdaptiveSmoothSMC,
    ComputedTorque,
    ConstantGainSMC,
    EstimateFilter,
    ProjectedIdentifier,
    SignSMC,
    SlidingObserver,
    SlotineLi,
    TanhSMC,
)
from smc_pin.control.base import CONTROLLERS, IDENTIFIERS, Controller, Identifier, Reference
from smc_pin.control.events import PayloadChangeDetector
from smc_pin.control.gains import GainLike, diag_gain
from smc_pin.control.identifier import TorqueBalance
from smc_pin.control.momentum import (
    MomentumIdentifier,
    MomentumRegression,
    MomentumResidual,
    residual_gain_for_damping,
    residual_loop_damping,
)
from smc_pin.control.observer_controller import ObserverController, ObserverStart
from smc_pin.dynamics.interface import Array, DynamicsModel
from smc_pin.errors import ConfigError
from smc_pin.setup.common import Parts, _guard, _vector
from smc_pin.setup.detection import build_detector, build_measurement_check, build_stiction
from smc_pin.setup.schema import Config


# -- observer, controller, identifier ----------------------------------------------------------
def build_observer(cfg: Config, model: DynamicsModel, b_d: Array) -> SlidingObserver:
    """The sliding observer (``observer``), its sampled stability checked against ``sim``."""
    oc = cfg.observer
    observer: SlidingObserver = _guard(
        "observer",
        lambda: SlidingObserver(
            model, gamma1=oc.gamma1, gamma2=oc.gamma2, k=oc.k, lambda1=oc.lambda1,
            lambda2=oc.lambda2, rho1=oc.rho1, rho2=oc.rho2, disturbance_input=b_d,
            use_disturbance=oc.use_disturbance, integrator=oc.integrator,
        ),
    )  # fmt: skip
    # Forward Euler of the observer's linear part is stable only if Γ2 T < Γ1 (its discrete poles
    # have |z|² = 1 − Γ1 T + Γ2 T²); the Θ terms help only while they are large.
    gamma1, gamma2 = observer.gamma
    unstable = gamma2 * cfg.sim.control_dt >= gamma1
    if np.any(unstable):
        j = int(np.argmax(unstable))
        raise ConfigError(
            f"observer.gamma2: gamma2 * control_dt = {gamma2[j] * cfg.sim.control_dt:g} "
            f"is not below gamma1 = {gamma1[j]:g} (joint {model.joint_names[j]!r}): the "
            "sampled observer is unstable. Raise gamma1, lower gamma2 or shorten sim.control_dt."
        )
    return observer


def controller_psi_bound(cfg: Config, n: int) -> str | None:
    """ψ T must stay well below 1: the sampled PD (ψ², 2ψ) loses stability near ψ T ≈ 0.6."""
    psi = _vector(cfg.controller.psi, n, "controller.psi")
    worst = float(np.max(psi)) * cfg.sim.control_dt
    if worst >= 0.5:
        return (
            f"controller.psi: psi * control_dt = {worst:g} (at most 0.5): a sampled loop at "
            f"{1 / cfg.sim.control_dt:g} Hz cannot hold a {np.max(psi):g} rad/s bandwidth"
        )
    return None


def parameter_bounds(cfg: Config, k: int) -> tuple[list[float], list[float], list[float]]:
    """p̂(0), p_min, p_max of [m_p, d1..dk]: the config's, or 0, [0, −inf...], [inf...]."""
    ic = cfg.identifier
    p0 = ic.p0 if ic.p0 is not None else [0.0] * (1 + k)
    p_min = ic.p_min if ic.p_min is not None else [0.0] + [-math.inf] * k
    p_max = ic.p_max if ic.p_max is not None else [math.inf] * (1 + k)
    for key, arr in (("p0", p0), ("p_min", p_min), ("p_max", p_max)):
        if len(arr) != 1 + k:
            raise ConfigError(
                f"identifier.{key}: expected {1 + k} values "
                f"[m_p, {'d1' if k == 1 else f'd1..d{k}'}], got {len(arr)}"
            )
    return list(p0), list(p_min), list(p_max)


ControllerBuilder = Callable[[type[Any], Parts], Controller]


def _adaptive_smc(cls: type[AdaptiveSmoothSMC], parts: Parts) -> Controller:
    cc = parts.cfg.controller
    c = cls(
        parts.model, k=cc.k, lambda_c=cc.lambda_, rho_c=cc.rho, psi=cc.psi,
        disturbance_input=parts.b_d, disturbance_feedforward=cc.disturbance_feedforward,
    )  # fmt: skip
    c.reset(cc.eta0)
    return c


def _computed_torque(cls: type[ComputedTorque], parts: Parts) -> Controller:
    cc = parts.cfg.controller
    return cls(
        parts.model, psi=cc.psi, disturbance_input=parts.b_d,
        disturbance_feedforward=cc.disturbance_feedforward,
    )  # fmt: skip


def _constant_smc(cls: type[ConstantGainSMC], parts: Parts) -> Controller:
    cc = parts.cfg.controller
    return cls(
        parts.model, psi=cc.psi, gain=cc.gain, k=cc.k, disturbance_input=parts.b_d,
        disturbance_feedforward=cc.disturbance_feedforward,
    )  # fmt: skip


def _slotine_li(cls: type[SlotineLi], parts: Parts) -> Controller:
    cc, model = parts.cfg.controller, parts.model
    if cc.kd == "auto":
        H = model.mass_matrix(parts.q0, float(parts.p0[0]))
        kd: GainLike = diag_gain(cc.psi, model.nv, "psi") * np.diag(H)
    else:
        kd = cc.kd
    return cls(
        model, psi=cc.psi, kd=kd, gamma=cc.adapt_gamma, disturbance_input=parts.b_d,
        p0=parts.p0, p_min=parts.p_min, p_max=parts.p_max,
    )  # fmt: skip


#: how each registered controller class takes its settings from ``controller``
CONTROLLER_SETTINGS: dict[type[Controller], ControllerBuilder] = {
    AdaptiveSmoothSMC: _adaptive_smc,
    ComputedTorque: _computed_torque,
    SignSMC: _constant_smc,
    TanhSMC: _constant_smc,
    SlotineLi: _slotine_li,
}


def _paper_identifier(cls: type[ProjectedIdentifier], parts: Parts) -> Identifier:
    return cls(
        parts.model, disturbance_input=parts.b_d, p0=parts.p0, p_min=parts.p_min,
        p_max=parts.p_max, min_rcond=parts.cfg.identifier.min_rcond,
    )  # fmt: skip


def _momentum_identifier(cls: type[MomentumIdentifier], parts: Parts) -> Identifier:
    mc = parts.cfg.identifier.momentum
    return cls(
        parts.model, disturbance_input=parts.b_d, period=parts.cfg.sim.control_dt,
        p0=parts.p0, p_min=parts.p_min, p_max=parts.p_max, tau=mc.tau, window=mc.window,
        min_rcond=parts.cfg.identifier.min_rcond,
        first_moments=parts.cfg.identifier.payload == "mass_com",
    )  # fmt: skip


#: how each registered identifier class takes its settings from ``identifier``
IDENTIFIER_SETTINGS: dict[type[Identifier], Callable[[type[Any], Parts], Identifier]] = {
    ProjectedIdentifier: _paper_identifier,
    MomentumIdentifier: _momentum_identifier,
}


def build_controller(parts: Parts) -> Controller:
    """The registered controller ``controller.type``, from its settings."""
    cls = CONTROLLERS[parts.cfg.controller.type]
    return CONTROLLER_SETTINGS[cls](cls, parts)


def build_identifier(parts: Parts) -> Identifier:
    """The registered identifier ``identifier.method``, from its settings."""
    cls = IDENTIFIERS[parts.cfg.identifier.method]
    return IDENTIFIER_SETTINGS[cls](cls, parts)


#: below this damping ratio the observer-residual loop rings after every step of the torque the
#: model misses (a grasp, a release, a collision), and a warning says so
MIN_RESIDUAL_DAMPING = 0.2


def _residual_damping_warnings(parts: Parts, observer: SlidingObserver, gain: float) -> list[str]:
    """A warning when the loop s³ + Γ1 s² + Γ2 s + K_O Γ2 is lightly damped on a joint."""
    gamma1, gamma2 = observer.gamma
    damping = [residual_loop_damping(g1, g2, gain) for g1, g2 in zip(gamma1, gamma2, strict=True)]
    j = int(np.argmin(damping))
    if damping[j] >= MIN_RESIDUAL_DAMPING:
        return []
    where = (
        f"identifier.residual_gain: the observer told the residual is the loop s³ + Γ1 s² + "
        f"Γ2 s + K_O Γ2, damped {damping[j]:.2f} on joint {parts.model.joint_names[j]!r} "
        f"(Γ1 = {gamma1[j]:g}, Γ2 = {gamma2[j]:g}, K_O = {gain:g} 1/s): it rings after each "
        "step of the torque the model misses (a grasp, a release, a collision); "
    )
    best = min(residual_gain_for_damping(g1, g2, MIN_RESIDUAL_DAMPING)
               for g1, g2 in zip(gamma1, gamma2, strict=True))  # fmt: skip
    if best > 0:
        return [where + f"residual_gain <= {best:.3g} gives {MIN_RESIDUAL_DAMPING:g}"]
    return [where + "the observer's own gains are that lightly damped (raise observer.gamma1)"]


def build_residual(
    parts: Parts, identifier: Identifier | None, observer: SlidingObserver
) -> tuple[MomentumResidual | None, list[str]]:
    """The momentum residual: fed back with ``controller.residual_compensation``, and logged
    whenever the momentum identifier computes its regression anyway."""
    cfg = parts.cfg
    shared: MomentumRegression | TorqueBalance | None = None
    if isinstance(identifier, MomentumIdentifier):
        shared = identifier.regression
    elif (
        isinstance(identifier, ProjectedIdentifier)
        and cfg.velocity.source == "observer"
        and cfg.identifier.pairing == "consistent"
    ):
        shared = TorqueBalance(identifier)  # eq. (32)'s regression: no model call of its own
    # logged whenever the momentum identifier computes its regression anyway; eq. (32)'s costs
    # the residual a few operations a sample: built when it is used
    wanted = cfg.controller.residual_compensation or cfg.detection.enabled
    if not wanted and not isinstance(shared, MomentumRegression):
        return None, []
    gain, T = cfg.identifier.residual_gain, cfg.sim.control_dt
    if cfg.controller.residual_compensation and gain * T > 1.0:
        raise ConfigError(
            f"identifier.residual_gain: residual_gain * control_dt = {gain * T:g} (at most 1): "
            f"a residual sampled at {1 / T:g} Hz cannot follow {gain:g} 1/s"
        )
    warnings: list[str] = []
    gamma1 = observer.gamma[0]
    if cfg.controller.residual_compensation and np.any(gain >= gamma1):
        j = int(np.argmin(gamma1))
        raise ConfigError(
            f"identifier.residual_gain: {gain:g} 1/s is not below observer.gamma1 = "
            f"{gamma1[j]:g} (joint {parts.model.joint_names[j]!r}): the observer told the "
            "residual is the loop s³ + Γ1 s² + Γ2 s + K_O Γ2, unstable for K_O ≥ Γ1. Lower "
            "identifier.residual_gain or raise observer.gamma1."
        )
    if cfg.controller.residual_compensation:
        warnings += _residual_damping_warnings(parts, observer, gain)
    residual = MomentumResidual(
        parts.model, disturbance_input=parts.b_d, period=T, gain=gain, regression=shared
    )
    return residual, warnings


def _feedback_warnings(cfg: Config, observer: SlidingObserver, names: list[str]) -> list[str]:
    fbo = cfg.identifier.feedback.observer
    if not cfg.identifier.enabled or fbo.mode == "off":
        return []
    tau_o = 0.0 if fbo.mode == "raw" else fbo.tau
    weak = tau_o * observer.gamma[0] <= 1.0
    if not np.any(weak):
        return []
    j = int(np.argmax(weak))
    return [
        f"identifier.feedback.observer: tau * gamma1 = {tau_o * observer.gamma[0][j]:g} <= 1 "
        f"on joint {names[j]!r}; the observer fed with its own estimate is a "
        "third-order loop that is stable only for tau > 1/gamma1 (expect chattering)"
    ]


def build_events(parts: Parts) -> PayloadChangeDetector | None:
    """The payload-change detector (``identifier.events``), None when off or nothing is
    identified; the mass's bounds are the identifier's (p_min[0], p_max[0])."""
    cfg, p_min, p_max = parts.cfg, parts.p_min, parts.p_max
    ic, ec = cfg.identifier, cfg.identifier.events
    if not (ec.enabled and ic.enabled):
        return None
    return PayloadChangeDetector(
        period=cfg.sim.control_dt, threshold=ec.threshold, window=ec.window,
        smoothing=ec.smoothing, m_min=p_min[0], m_max=p_max[0],
    )  # fmt: skip


def build_observer_controller(
    parts: Parts, reference: Reference
) -> tuple[ObserverController, list[str]]:
    """The measurement-driven controller side (``observer``, ``controller``, ``identifier``,
    ``velocity``), and the warnings its settings deserve; without the payload-change detector
    (:func:`build_events`: the simulation runs it on the log, a robot's loop on-line)."""
    cfg, model = parts.cfg, parts.model
    observer = build_observer(cfg, model, parts.b_d)
    fast = controller_psi_bound(cfg, model.nv)
    if fast is not None:
        raise ConfigError(fast)
    oc = cfg.observer
    start = ObserverStart(oc.q_hat0, oc.dq_hat0, oc.theta1_0, oc.theta2_0)
    q_hat0 = parts.q0 if oc.q_hat0 is None else oc.q_hat0
    _guard("observer", lambda: observer.reset(q_hat0, oc.dq_hat0, oc.theta1_0, oc.theta2_0))
    controller = _guard("controller", lambda: build_controller(parts))
    ic = cfg.identifier
    identifier = None
    if ic.enabled:  # beside a controller that adapts its own estimate, it feeds the observer
        identifier = _guard("identifier", lambda: build_identifier(parts))
    fbc, fbo = ic.feedback.controller, ic.feedback.observer
    feedback = EstimateFilter(parts.p0, mode=fbc.mode if ic.enabled else "off", tau=fbc.tau)
    observer_feedback = EstimateFilter(
        parts.p0, mode=fbo.mode if ic.enabled else "off", tau=fbo.tau
    )
    residual, residual_warnings = build_residual(parts, identifier, observer)
    damping = _guard("detection", lambda: diag_gain(
        cfg.detection.compliant_damping, model.nv, "compliant_damping"))  # fmt: skip
    detector = build_detector(cfg, model, parts.b_d)  # (its parts' errors under `detection`)
    check = _guard("detection", lambda: build_measurement_check(cfg, model.nv))
    stiction = _guard("detection", lambda: build_stiction(cfg, model))
    controller_side = _guard(
        "velocity",
        lambda: ObserverController(
            controller=controller, observer=observer, reference=reference,
            period=cfg.sim.control_dt, torque_limit=parts.plant_model.torque_limit.copy(),
            identifier=identifier, feedback=feedback, observer_feedback=observer_feedback,
            velocity_source=cfg.velocity.source,
            velocity_cutoff_hz=cfg.velocity.cutoff_hz, pairing=ic.pairing,
            observer_start=start, p0=parts.p0, residual=residual,
            compensate_residual=cfg.controller.residual_compensation,
            detector=detector,
            reactions=cfg.detection.reaction.model_dump(),
            compliant_damping=damping,
            accommodate=cfg.detection.accommodate,
            hold_on_collision=cfg.detection.hold_on_collision,
            max_bad_samples=cfg.detection.max_bad_samples,
            max_missed_samples=cfg.detection.max_missed_samples,
            measurement_check=check,
            max_blind=cfg.detection.max_blind, stiction=stiction,
        ),
    )  # fmt: skip
    warnings = _feedback_warnings(cfg, observer, model.joint_names) + residual_warnings
    if cfg.metrics.after >= cfg.sim.duration:
        warnings.append(
            f"metrics.after: {cfg.metrics.after:g} s is not below sim.duration = "
            f"{cfg.sim.duration:g} s: no sample is measured (every metric is null); lower "
            "metrics.after"
        )
    return controller_side, warnings
