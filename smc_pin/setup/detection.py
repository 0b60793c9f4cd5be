"""The controller side's fault detection from a config (``detection``): the detector on the
momentum residual, the residual's loop an actuator's gain is fitted on, the dry-friction
allowance and the measurement check."""

from __future__ import annotations

import math

from smc_pin.control.detection import FaultDetector
from smc_pin.control.gains import diag_gain
from smc_pin.control.measurement_check import MeasurementCheck
from smc_pin.control.residual_response import ResidualResponse
from smc_pin.control.stiction import StictionAllowance
from smc_pin.dynamics.interface import Array, DynamicsModel, dry_friction_of
from smc_pin.setup.common import _guard
from smc_pin.setup.schema import Config

#: s of residual and torque an actuator's gain is fitted over at most (the residual's impulse
#: response is sampled as long)
RESPONSE_SPAN = 0.4


def _residual_lag(cfg: Config) -> float:
    """The momentum residual's first-order factor per sample, 1 − e^{−K_O T}: what the detector
    and the stiction allowance follow r's lag with."""
    return 1.0 - math.exp(-cfg.identifier.residual_gain * cfg.sim.control_dt)


def build_detector(
    cfg: Config, model: DynamicsModel, b_d: Array | None = None
) -> FaultDetector | None:
    """The fault detector on the momentum residual (``detection``), None when off."""
    dc = cfg.detection
    if not dc.enabled:
        return None
    return _guard(
        "detection",
        lambda: FaultDetector(
            joint_names=model.joint_names, period=cfg.sim.control_dt,
            threshold=dc.threshold, warmup=(dc.warmup[0], dc.warmup[1]), factor=dc.factor,
            min_threshold=dc.min_threshold, hysteresis=dc.hysteresis, persist=dc.persist,
            alignment=dc.alignment, decoupled=dc.decoupled, disturbance_input=b_d,
            residual_lag=_residual_lag(cfg), relearn_after=dc.relearn_after,
            relearn_window=dc.relearn_window,
            residual_response=_residual_response(cfg, model.nv),
        ),
    )  # fmt: skip


def _residual_response(cfg: Config, n: int) -> ResidualResponse | None:
    """The residual's loop when the observer is told r and r is taken at its velocity (the
    third-order loop an actuator's gain is fitted on: see
    :mod:`~smc_pin.control.residual_response`); None otherwise (the first-order fit)."""
    if not (cfg.controller.residual_compensation and cfg.velocity.source == "observer"):
        return None
    T = cfg.sim.control_dt
    return ResidualResponse.told_observer(
        diag_gain(cfg.observer.gamma1, n, "gamma1"),
        diag_gain(cfg.observer.gamma2, n, "gamma2"),
        cfg.identifier.residual_gain,
        T,
        max(2, round(RESPONSE_SPAN / T)),
    )


def build_stiction(cfg: Config, model: DynamicsModel) -> StictionAllowance | None:
    """The dry friction a reversal may leave in the residual (``detection.stiction_band``),
    None when detection is off, the band null or the model has no dry friction."""
    dc = cfg.detection
    dry = dry_friction_of(model)
    if not dc.enabled or dc.stiction_band is None or dry is None:
        return None
    return StictionAllowance(
        dry, band=dc.stiction_band,
        residual_lag=_residual_lag(cfg),
    )  # fmt: skip


def warmup_warnings(cfg: Config) -> list[str]:
    """A warm-up (``detection.warmup``, with learnt thresholds) that does not end within the
    run, and the injected faults (``plant.faults``) that act within it: its floor is learnt on
    them (the thresholds come out too high for the rest of the run) and nothing is detected
    before it ends."""
    dc = cfg.detection
    if not dc.enabled or dc.threshold is not None:
        return []
    start, end = dc.warmup
    out = []
    if end >= cfg.sim.duration:
        out.append(
            f"detection.warmup: [{start:g}, {end:g}] s does not end before sim.duration = "
            f"{cfg.sim.duration:g} s: the thresholds are never learnt, and nothing but a bad "
            "sample is detected in this run; end the warm-up earlier, or give "
            "detection.threshold"
        )
    for i, fc in enumerate(cfg.plant.faults or []):
        until = math.inf if fc.duration is None else fc.t + fc.duration
        if fc.t < end and until > start:
            out.append(
                f"plant.faults[{i}]: the {fc.kind} fault at t = {fc.t:g} s acts within "
                f"detection.warmup [{start:g}, {end:g}] s: the thresholds are learnt on it (too "
                f"high for the rest of the run) and nothing is detected before {end:g} s; inject "
                "it after the warm-up, or give detection.threshold"
            )
    return out


def build_measurement_check(cfg: Config, n: int) -> MeasurementCheck | None:
    """Frozen and jumping measurements and locked joints (``detection.freeze_distance``,
    ``detection.jump``, ``detection.lock_distance``), armed after the warm-up; None when
    detection is off or all are null."""
    dc = cfg.detection
    if not dc.enabled or (
        dc.freeze_distance is None and dc.jump is None and dc.lock_distance is None
    ):
        return None
    return MeasurementCheck(
        n, freeze_distance=dc.freeze_distance, jump=dc.jump,
        max_jump_samples=dc.max_bad_samples, start=dc.warmup[1],
        lock_distance=dc.lock_distance,
    )  # fmt: skip
