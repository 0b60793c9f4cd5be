"""What a finished run's summary says beyond its metrics: the injected faults matched with the
detections (the ``faults`` block and its scalars), the warnings a reader must see (an
identification that could not be read, metrics that could not be measured, faults missed or
false alarms), and the joints that left their limits. :func:`smc_pin.apps.run.run` gathers them.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from smc_pin.dynamics.interface import Array
from smc_pin.setup.build import Setup
from smc_pin.sim.faults import fault_report
from smc_pin.sim.simulation import SimulationResult


def fault_block(setup: Setup, result: SimulationResult) -> dict[str, Any] | None:
    """The ``faults`` block: injected faults matched with the controller's detections, the false
    alarms, the thresholds and the loop's counts; None when nothing is injected or detected."""
    oc = setup.controller
    if setup.faults is None and oc.detector is None and not oc.detections:
        return None
    detector = oc.detector
    threshold = detector.threshold if detector is not None else None
    relearnt = detector.relearnt if detector is not None else []
    if threshold is None and relearnt:  # the run ended while they were learnt again
        threshold = np.asarray(relearnt[-1]["threshold"])
    report = fault_report(
        setup.faults, oc.detections, result.log, setup.robot.joint_names,
        None if threshold is None else threshold.tolist(), threshold_schedule(relearnt),
    )  # fmt: skip
    report["thresholds"] = None if threshold is None else threshold.tolist()
    decoupled = detector.threshold_decoupled if detector is not None else None
    report["thresholds_decoupled"] = None if decoupled is None else decoupled.tolist()
    report["relearnt"] = relearnt
    report["standouts"] = detector.standouts if detector is not None else []
    #: s, from when the (first) thresholds act: the warm-up's end, or the start when given
    report["thresholds_from"] = (
        detector.warmup[1] if detector is not None and detector.given is None else None
    )
    report["reactions"] = [dict(r) for r in oc.reactions_applied]
    report["bad_samples"] = oc.bad_samples
    report["missed_samples"] = oc.missed_samples
    gains = oc.actuator_gains
    report["actuator_gains"] = None if gains is None else gains.tolist()
    return report


def threshold_schedule(relearnt: list[dict[str, Any]]) -> list[tuple[float, list[float]]]:
    """(from when, thresholds) over a run whose thresholds were learnt again (``relearnt``, the
    detector's record; empty when never): the first ones from the start, each learning's result
    from its end (while it learns, the ones before it still judge what the residual can see)."""
    if not relearnt:
        return []
    schedule = [(-math.inf, list(relearnt[0]["threshold"]))]
    for e in relearnt:
        if "threshold_after" in e:
            schedule.append((float(e["until"]), list(e["threshold_after"])))
    return schedule


def fault_metrics(faults: dict[str, Any]) -> dict[str, Any]:
    """Scalars of the ``faults`` block, for sweeps: injected, loaded (a collision whose true
    torque reaches its threshold on some joint: the ones a residual can see), detected, isolated
    (to the loaded joint, an actuator's or a sensor's to its own), the longest delay, false
    alarms."""
    events = [e for e in faults["events"] if not e.get("after_end")]
    found = [e for e in events if e["detected_t"] is not None]
    return {
        "faults_injected": len(events),
        "faults_loaded": sum(e.get("loaded_joint", e["joint"]) is not None for e in events),
        "faults_detected": len(found),
        "faults_isolated": sum(
            e["detected_joint"] == e.get("loaded_joint", e["joint"]) for e in found
        ),
        "fault_delay_max": max((e["delay"] for e in found), default=None),
        "false_alarms": faults["false_alarms"],
    }


def fault_warnings(faults: dict[str, Any]) -> list[str]:
    out = [
        f"detection: the {e['kind']} fault at t = {e['t']:.3f} s was not detected"
        for e in faults["events"] if e["detected_t"] is None and not e.get("after_end")
    ]  # fmt: skip
    for e in faults.get("relearnt", []):
        again = f"thresholds learnt again over [{e['t']:.3f}, {e['until']:.3f}] s" + _raised(e)
        if e.get("cause") == "offset":
            out.append(
                f"detection: a sensor offset detected at t = {e['detection_t']:.3f} s was taken "
                f"as measured (the model now runs at a posture off by it); {again}"
            )
            continue
        if e.get("cause") == "locked":
            out.append(
                f"detection: a joint locked (still since t = {e['detection_t']:.3f} s) is held "
                f"where it stopped, its torque zero; {again}"
            )
            continue
        if e.get("cause") == "released":
            out.append(
                f"detection: a locked joint moved again at t = {e['detection_t']:.3f} s "
                f"(released): controlled again, its reference blended back to its own; {again}, "
                "never below those before the lock"
            )
            continue
        out.append(
            f"detection: a collision detection opened at t = {e['detection_t']:.3f} s was still "
            f"open at {e['t']:.3f} s: no transient (a contact held that long, or the residual's "
            "floor on a motion the warm-up did not see: a model error; calibrate the model, "
            f"widen detection.warmup or set detection.relearn_after); {again}"
        )
    for e in faults.get("standouts", []):
        ratio = e["ratio"]
        times = (
            f"{ratio:.3g} times its peak over the rest of the window"
            if math.isfinite(ratio) else "where the rest of the window has none"
        )  # fmt: skip
        out.append(
            f"detection: over the thresholds' learning window [{e['window'][0]:.3f}, "
            f"{e['window'][1]:.3f}] s the residual on {e['joint']} peaked at {e['peak']:.3g} N·m "
            f"in [{e['t'][0]:.3f}, {e['t'][1]:.3f}] s, {times}: something a fault-free, "
            "settled floor does not have (a contact, a payload change, a start-up transient) "
            "set its threshold to "
            f"{e['threshold']:.3g} N·m where the rest gives {e['threshold_rest']:.3g}; move "
            "detection.warmup to a settled, fault-free span or give detection.threshold"
        )
    out += [reaction_warning(r) for r in faults.get("reactions", []) if r["mode"] != "stop"]
    if faults["false_alarms"]:
        first = faults["false_alarm_detections"][0]
        out.append(
            f"detection: {faults['false_alarms']} false alarm(s), the first a {first['kind']} on "
            f"{first['joint_name']} at t = {first['t']:.3f} s (raise detection.factor or give "
            "detection.threshold)"
        )
    return out


#: what each reaction does to the arm, for its warning
_REACTION_EFFECT = {
    "hold": "the reference frozen where the arm was",
    "compliant": "gravity and payload compensation only",
}


def reaction_warning(reaction: dict[str, Any]) -> str:
    """The warning of a reaction that took effect (``hold`` or ``compliant``; a ``stop`` ends the
    run and says so): from then on the arm does not follow its reference."""
    return (
        f"detection: the reaction '{reaction['mode']}' took effect at t = {reaction['t']:.3f} s "
        f"(a {reaction['kind']} detection): {_REACTION_EFFECT[str(reaction['mode'])]} from then "
        "on, to the run's end; the tracking metrics over that span measure the reaction, not "
        f"the controller (detection.reaction.{reaction['kind']}: none to keep tracking)"
    )


def _raised(relearnt: dict[str, Any]) -> str:
    """How far a relearning raised the thresholds on r: its largest factor and joint."""
    if relearnt.get("interrupted") is not None:
        again = relearnt["interrupted"]
        return f" (interrupted before they were set: learnt again from t = {again:.3f} s)"
    if relearnt.get("threshold_after") is None:
        return " (the run ended before they were set)"
    return f", up to {relearnt['raised_by']:.3g} times what they were ({relearnt['raised_most']})"


def missing_metrics(setup: Setup, result: SimulationResult) -> list[str]:
    """Why a run that stopped before ``metrics.after`` has no metrics (printed as ``-``, null in
    summary.json), when the settings alone do not already say it."""
    after, dt = setup.config.metrics.after, setup.settings.control_dt
    stopped = result.steps * dt
    if stopped > after or after >= setup.settings.duration:  # measured, or said by the build
        return []
    why = "was interrupted" if result.interrupted else "diverged" if result.diverged else "stopped"
    return [
        f"metrics: none measured: the run {why} at t = {stopped:.3f} s, before metrics.after = "
        f"{after:g} s (every metric is null)"
    ]


#: more ill-conditioned identification samples than this share is said
ILL_CONDITIONED_WARN = 0.2


def estimate_warnings(setup: Setup, log: dict[str, Array], summary: dict[str, Any]) -> list[str]:
    """Say when the identification could not be read: mostly ill-conditioned, or an estimate
    that never left p̂(0) (its error is then not a measurement: it is set to null)."""
    oc, out = setup.controller, []
    steps = max(len(log["t"]), 1)
    if oc.identifier is not None and oc.ill_conditioned_steps > ILL_CONDITIONED_WARN * steps:
        out.append(
            f"identifier: {oc.ill_conditioned_steps} of {steps} samples "
            f"({100 * oc.ill_conditioned_steps / steps:.0f}%) were ill-conditioned (the estimate "
            "was held); the disturbance channels and the payload are not separable on this "
            "motion (excite more joints, or use fewer channels)"
        )
    if not len(log["t"]):
        return out
    still = np.all(log["p_hat"] == log["p_hat"][0], axis=0)
    names = ["payload"] + [f"disturbance d{j + 1}" for j in range(len(still) - 1)]
    if setup.config.identifier.enabled and np.any(still):
        out.append(
            "identifier: the estimate of "
            + ", ".join(n for n, s in zip(names, still, strict=True) if s)
            + " never left p̂(0): its error is not reported (null)"
        )
        if still[0]:
            summary["payload_error_rms"] = float("nan")
            summary["payload_error_mean"] = float("nan")
        for j in np.flatnonzero(still[1:]):
            summary["disturbance_error_rms"][j] = float("nan")
    return out


#: a joint saturated on more than this share of the samples after ``metrics.after`` is said
SATURATION_WARN = 0.01


def saturation_warnings(summary: dict[str, Any], joint_names: list[str]) -> list[str]:
    """Say which joints the torque limits held on more than ``SATURATION_WARN`` of the measured
    samples: the controller's bounds (eqs. 12-18) assume the torque it asks for, and the
    tracking and identification figures are then those of a saturated loop."""
    shares = summary.get("saturation_fraction") or []
    worst = [(s, name) for s, name in zip(shares, joint_names, strict=False)
             if s is not None and s > SATURATION_WARN]  # fmt: skip
    if not worst:
        return []
    listed = ", ".join(f"{name} on {100 * s:.0f}%" for s, name in sorted(worst, reverse=True))
    return [
        f"torque saturated after t = {summary.get('metrics_after_s', 0.0):g} s: {listed} of the "
        "samples; the controller's bounds assume the torque it asks for, so the tracking and "
        "identification figures are those of a saturated loop (lower the gains or the "
        "reference's accelerations, or check robot.torque_limit)"
    ]


def limit_excursions(log: dict[str, Array], setup: Setup) -> list[dict[str, Any]]:
    """Each joint that left its position limits: the first time and the largest excess."""
    robot, out = setup.robot, []
    q, t = log["q"], log["t"]
    low, high = robot.position_lower, robot.position_upper
    limited = high > low
    excess = np.maximum(low - q, q - high) * limited
    for j in np.flatnonzero(np.any(excess > 1e-6, axis=0)):
        k = int(np.argmax(excess[:, j] > 1e-6))
        out.append({"joint": robot.joint_names[j], "t": float(t[k]),
                    "by": float(excess[:, j].max())})  # fmt: skip
    return out
