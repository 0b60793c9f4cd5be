"""What a robot's loop gives the ObserverController: lists, jitter, overruns, NaN samples."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from smc_pin import ObserverController
from smc_pin.apps.run import run
from smc_pin.control.events import Detection
from smc_pin.setup.build import load_setup

from .conftest import REPO

CONFIG = REPO / "configs" / "two_link.yaml"


def _oc(*overrides: str) -> ObserverController:
    return ObserverController.from_config(CONFIG, ["model.error=0", *overrides])


def test_lists_and_array_likes_are_measurements():
    a, b = _oc(), _oc()
    u_list = a.update(0.0, [0.1, -0.2])
    u_array = b.update(0.0, np.array([0.1, -0.2]))
    np.testing.assert_array_equal(u_list, u_array)
    a.update(1e-3, (0.1, -0.2))  # a tuple too


def test_a_wrong_length_names_the_joints():
    oc = _oc()
    with pytest.raises(ValueError, match=r"q has shape \(3,\), expected 2 values.*joint1, joint2"):
        oc.update(0.0, [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="not an array of numbers"):
        oc.update(0.0, ["a", "b"])
    for t in (math.nan, math.inf):  # a clock that failed: said, not a conversion error
        with pytest.raises(ValueError, match=r"t must be a finite time \(s\), got (nan|inf)"):
            oc.update(t, [0.0, 0.0])


def test_a_jittered_timestamp_is_its_sample():
    exact, jittered = _oc(), _oc()
    rng = np.random.default_rng(0)
    for k in range(50):
        q = np.array([0.01 * k, -0.02 * k])
        u1 = exact.update(k * 1e-3, q)
        u2 = jittered.update(k * 1e-3 + rng.uniform(-0.24, 0.24) * 1e-3, q)
        np.testing.assert_array_equal(u1, u2)  # the sample is at its nominal time
    assert jittered.missed_samples == 0


def test_a_repeated_timestamp_gets_the_same_torque():
    oc = _oc()
    oc.update(0.0, [0.0, 0.0])
    u = oc.update(1e-3, [0.0, 0.0]).copy()
    again = oc.update(1e-3, [0.5, 0.5])
    np.testing.assert_array_equal(u, again)
    assert oc.repeated_samples == 1 and oc.k == 2


def test_missed_samples_are_bridged_and_a_long_gap_is_refused():
    oc = _oc("identifier.method=momentum")
    for k in range(10):
        oc.update(k * 1e-3, [0.0, 0.0])
    u = oc.update(13e-3, [0.0, 0.0])  # samples 10, 11, 12 missed
    assert oc.missed_samples == 3 and oc.k == 14 and np.all(np.isfinite(u))
    with pytest.raises(ValueError, match=r"20 samples were missed.*max_missed_samples = 5"):
        oc.update(34e-3, [0.0, 0.0])
    with pytest.raises(ValueError, match="before the last sample"):
        oc.update(5e-3, [0.0, 0.0])


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_a_non_finite_sample_is_a_sensor_fault_ridden_through(bad):
    oc = _oc()
    for k in range(20):
        oc.update(k * 1e-3, [0.0, 0.0])
    held = oc.u.copy()
    u = oc.update(20e-3, [bad, 0.0])
    np.testing.assert_array_equal(u, held)  # the torque held
    assert np.all(np.isfinite(oc.q_hat)) and np.all(np.isfinite(oc.p_hat))
    u = oc.update(21e-3, [0.0, 0.0])
    assert np.all(np.isfinite(u)) and oc.bad_samples == 1
    (d,) = oc.detections
    assert (d.kind, d.joint, d.joint_name, d.t, d.end_t) == ("sensor", 0, "joint1", 0.02, 0.021)


def test_too_many_bad_samples_apply_the_sensor_reaction():
    oc = _oc()
    for k in range(5):
        oc.update(k * 1e-3, [0.1, 0.1])
    for k in range(5, 5 + oc.max_bad_samples + 2):
        oc.update(k * 1e-3, [np.nan, np.nan])
    assert oc.mode == "hold" and oc._hold is not None
    # recorded once, at the sample it took effect (the 11th bad one), with its cause
    bad_sample = 5 + oc.max_bad_samples
    assert oc.reactions_applied == [
        {"t": pytest.approx(bad_sample * 1e-3), "kind": "sensor", "mode": "hold"}
    ]
    oc.reset([0.0, 0.0])
    assert oc.reactions_applied == []


def test_a_reaction_that_took_effect_is_in_the_summary_and_warned(tmp_path):
    """A run whose sensor reaction froze the reference says so (its tracking is the hold's)."""
    setup = load_setup(
        CONFIG,
        [
            "sim.duration=3.0",
            "plant.faults=[{kind: sensor, t: 2.7, joint: joint2, mode: nan, duration: 0.02}]",
        ],
    )
    _, summary = run(setup)
    reactions = summary["faults"]["reactions"]
    assert [(r["kind"], r["mode"]) for r in reactions] == [("sensor", "hold")]
    assert reactions[0]["t"] == pytest.approx(2.7 + 1e-3 * setup.controller.max_bad_samples)
    assert any("reaction 'hold' took effect at t = 2.710 s" in w for w in summary["warnings"])
    setup = load_setup(CONFIG, ["sim.duration=3.0"])
    _, summary = run(setup)
    assert summary["faults"]["reactions"] == []
    assert not any("took effect" in w for w in summary["warnings"])


@pytest.mark.parametrize(
    "config, joint, reaction",
    [("two_link", "joint1", "hold"), ("ur5_mujoco", "shoulder_pan_joint", "compliant")],
)
def test_joints_still_under_a_reaction_are_not_taken_for_locked(config, joint, reaction):
    """After a sensor reaction the arm no longer follows the user's reference: held still (or
    let go) while that moves on, a joint is no locked one. Before, the lock test judged the
    joints against the user's reference: the two-link held from t = 3.01 s had its joints
    taken for locked and released again about once a second (five false alarms), the UR5
    let go in MuJoCo its `shoulder_pan` at 3.56 s."""
    injected = json.dumps([{"kind": "sensor", "t": 3.0, "joint": joint, "mode": "nan",
                            "duration": 0.02}])  # fmt: skip
    setup = load_setup(
        REPO / "configs" / f"{config}.yaml",
        ["sim.duration=5.0", "viz.html=false", f"detection.reaction.sensor={reaction}",
         f"plant.faults={injected}"],
    )  # fmt: skip
    _, summary = run(setup)
    assert [r["mode"] for r in summary["faults"]["reactions"]] == [reaction]
    found = [(d["kind"], d["joint_name"]) for d in summary["faults"]["detections"]]
    assert found[0] == ("sensor", joint) and all(k != "actuator" for k, _ in found), found


def _tracking_max(setup, log):
    after = log["t"] >= 2.0
    return float(np.max(np.abs(log["q"][after] - log["q_ref"][after])))


@pytest.mark.slow  # two full 10 s runs of the main job
def test_a_burst_of_five_nan_samples_costs_at_most_twice_the_tracking_error():
    """Run the shipped main job by hand with a burst of five NaN samples in the loop."""
    setup = load_setup(CONFIG)
    clean, _ = run(setup)
    base = _tracking_max(setup, clean.log)
    setup = load_setup(CONFIG)
    loop = setup.closed_loop()
    oc, plant = loop.controller, loop.plant
    t_burst = 5.0
    qs = []
    for k in range(int(round(setup.settings.duration / setup.settings.control_dt))):
        t = k * setup.settings.control_dt
        q = plant.q.copy()
        qs.append(q)
        measured = np.full_like(q, np.nan) if t_burst <= t < t_burst + 0.005 - 1e-9 else q
        plant.advance(oc.update(t, measured))
    q = np.array(qs)
    t = np.arange(len(qs)) * setup.settings.control_dt
    y_r = setup.reference.sample(t)[0]
    burst = float(np.max(np.abs(q - y_r)[t >= 2.0]))
    assert oc.bad_samples == 5 and [d.kind for d in oc.detections] == ["sensor"]
    assert burst <= 2 * base, (burst, base)


# -- frozen and jumping measurements -------------------------------------------------------
def _stepped_at(check, t, q, y):
    """The samples (index, stepped) at which ``check`` found a step (none found bad)."""
    found = []
    for k in range(len(t)):
        bad, _ = check.step(t[k], q[k], y[k])
        assert bad is None, k
        if check.stepped is not None:
            found.append((k, check.stepped))
    return found


def test_the_measurement_check_tells_a_step_below_jump_from_the_arms_own_motion():
    """A step of a few mrad (under ``jump``) is found one sample late, as an offset or as a
    glitch of one sample; an abrupt stop (a lock, an impact), a fast acceleration and a
    coarse encoder's counts at a slow reversal are not steps."""
    from smc_pin.control.measurement_check import MeasurementCheck

    T = 1e-3
    t = np.arange(0.0, 1.0, T)
    y = np.column_stack([0.3 * np.sin(2.0 * t), 0.2 * np.sin(3.0 * t)])

    def check():
        c = MeasurementCheck(2, jump=0.01, start=0.1)
        c.reset(y[0], y[0])
        return c

    assert _stepped_at(check(), t, y, y) == []  # smooth motion
    # a lasting +3 mrad offset of joint 0 from sample 500: found at 501, dated 500
    q = y.copy()
    q[500:, 0] += 3e-3
    ((k, (onset, joints, size, glitch)),) = _stepped_at(check(), t, q, y)
    assert k == 501 and onset == pytest.approx(t[500])
    assert joints.tolist() == [True, False] and size[0] == pytest.approx(3e-3, rel=0.01)
    assert not glitch.any()
    # a glitch of one sample (−4 mrad at 600): found at 601, a glitch; no step after it
    q = y.copy()
    q[600, 1] -= 4e-3
    ((k, (_, joints, size, glitch)),) = _stepped_at(check(), t, q, y)
    assert k == 601 and joints.tolist() == [False, True] and glitch.tolist() == [False, True]
    assert size[1] == pytest.approx(-4e-3, rel=0.01)
    # a glitch above half of jump (7 mrad): its value back is 14 mrad off the extrapolation,
    # beyond jump, and still a glitch, not a jump (before: ridden through as a jump for 10
    # samples, then an offset of the observer's drift)
    q = y.copy()
    q[700, 0] += 7e-3
    ((k, (_, joints, size, glitch)),) = _stepped_at(check(), t, q, y)
    assert k == 701 and glitch.tolist() == [True, False]
    # across a missed sample an offset's pattern is a glitch's (−2Δ): not told, not misread
    c, q = check(), y.copy()
    q[800:, 0] += 3e-3
    for k in range(len(t)):
        if k == 801:
            c.skip()
            continue
        c.step(t[k], q[k], y[k])
        assert c.stepped is None, k
    # a joint stopped dead at 3 rad/s (a lock, an impact: 3 mrad off the extrapolation once,
    # then none), and one accelerating at 1000 rad/s² from rest
    stop = np.column_stack([3.0 * np.minimum(t, 0.5), 500.0 * np.maximum(t - 0.7, 0.0) ** 2])
    assert _stepped_at(check(), t, stop, stop) == []
    # a 12-bit encoder's counts on a slow joint through its reversals
    count = 2 * np.pi / 4096
    slow = np.column_stack([0.05 * np.sin(6.0 * t), 0.3 * np.sin(2.0 * t)])
    assert _stepped_at(check(), t, np.round(slow / count) * count, slow) == []


@pytest.mark.slow  # three 10 s runs of the UR5
def test_an_encoder_step_below_jump_is_a_sensor_fault_not_collisions():
    """A step of 5 mrad on the UR5's elbow (a few lost counts, under ``detection.jump``), with
    encoder noise: before, missed, and the observer's velocity spike read as 4 collisions on
    the wrist (a 39 N·m residual for 2 mrad); now a sensor detection at the next sample, for
    the step and for the step back at the offset's end, no false alarm; a glitch of one sample
    the same (mode ``glitch``). The arm's tracking of the measurement is as without it."""

    def ran(fault):
        overrides = ["sensor.noise_std=1e-5", f"plant.faults={json.dumps([fault])}"]
        return run(load_setup(REPO / "configs" / "ur5.yaml", overrides))

    offset = {"kind": "sensor", "t": 5.0, "joint": "elbow_joint", "mode": "offset",
              "value": 0.005, "duration": 2.0}  # fmt: skip
    _, s = ran(offset)
    assert s["faults"]["false_alarms"] == 0
    dets = s["faults"]["detections"]
    assert [(d["kind"], d["mode"], d["joint_name"], d["t"]) for d in dets] == [
        ("sensor", "step", "elbow_joint", pytest.approx(5.001)),
        ("sensor", "step", "elbow_joint", pytest.approx(7.001)),
    ]
    assert dets[0]["magnitude"] == pytest.approx(0.005, abs=1e-4)
    assert dets[1]["magnitude"] == pytest.approx(-0.005, abs=1e-4)
    # an offset: the model at a posture off by it, the thresholds learnt again (at the step
    # and at the step back); a glitch leaves none
    assert [e["cause"] for e in s["faults"]["relearnt"]] == ["offset", "offset"]
    glitch, s = ran({**offset, "duration": 0.001})
    assert s["faults"]["false_alarms"] == 0
    assert [(d["kind"], d["mode"], d["t"]) for d in s["faults"]["detections"]] == [
        ("sensor", "glitch", pytest.approx(5.001))
    ]
    assert s["faults"]["relearnt"] == []
    clean, _ = run(load_setup(REPO / "configs" / "ur5.yaml", ["sensor.noise_std=1e-5"]))
    # the arm's tracking after the glitch is the fault-free run's
    after = clean.log["t"] >= 5.0
    error = np.abs(glitch.log["q"] - glitch.log["q_ref"])[after].max()
    assert error <= 1.5 * np.abs(clean.log["q"] - clean.log["q_ref"])[after].max()


@pytest.mark.slow  # a 10 s run of the UR5
def test_a_step_on_a_coarse_encoder_with_tachometers_freezes_no_other_joint():
    """A 14-bit encoder and tachometers (``velocity.source: measured``): the step's residual
    opens a detection at the stepped sample while slow joints sit on one count; before, those
    were taken for frozen sensors (four freezes, the hold reaction, 251 samples of one wrist
    ridden through); now the step is found at the next sample and nothing else is."""
    offset = {"kind": "sensor", "t": 5.0, "joint": "elbow_joint", "mode": "offset",
              "value": 0.005, "duration": 2.0}  # fmt: skip
    overrides = ["sensor.noise_std=1e-5", "sensor.quantization=3.835e-4",
                 "velocity.source=measured", f"plant.faults={json.dumps([offset])}"]  # fmt: skip
    _, s = run(load_setup(REPO / "configs" / "ur5.yaml", overrides))
    assert s["faults"]["false_alarms"] == 0, s["faults"]["false_alarm_detections"]
    assert [(d["mode"], d["joint_name"]) for d in s["faults"]["detections"]] == [
        ("step", "elbow_joint"),
        ("step", "elbow_joint"),
    ]


@pytest.mark.slow  # a 10 s run of the UR5
def test_an_offset_during_a_contact_leaves_the_contacts_detection_whole():
    """A 50 N push on the forearm, and 20 ms into it a 4 mrad step of the wrist_2 encoder: the
    offset's relearning waits for the contact's detection to close (before: it ended the
    detection at once, its identified torque 3.3 N·m of the true 14.8, and blinded the
    detector from then on)."""
    faults = [
        {"kind": "collision", "t": 5.0, "duration": 0.1, "frame": "forearm_link",
         "force": [0, 0, -50]},
        {"kind": "sensor", "t": 5.02, "joint": "wrist_2_joint", "mode": "offset", "value": 0.004},
    ]  # fmt: skip
    overrides = ["sensor.noise_std=1e-5", f"plant.faults={json.dumps(faults)}"]
    _, s = run(load_setup(REPO / "configs" / "ur5.yaml", overrides))
    contact, step = s["faults"]["events"]
    assert contact["detected_kind"] == "collision" and step["detected_mode"] == "step"
    assert contact["magnitude_estimate"] == pytest.approx(contact["magnitude"], rel=0.1)
    (found,) = [d for d in s["faults"]["detections"] if d["kind"] == "collision"]
    (relearnt,) = s["faults"]["relearnt"]
    assert relearnt["cause"] == "offset" and relearnt["t"] > found["end_t"] > 5.1
    assert s["faults"]["false_alarms"] == 0


def test_the_measurement_check_tells_frozen_and_jumping_from_healthy():
    from smc_pin.control.measurement_check import MeasurementCheck

    check = MeasurementCheck(2, freeze_distance=2e-3, jump=0.01, max_jump_samples=3)
    check.reset(np.zeros(2), np.zeros(2))
    q = np.zeros(2)
    # at rest, a value that repeats is an encoder at rest: healthy
    for k in range(50):
        assert check.step(k * 1e-3, q, np.zeros(2)) == (None, "")
    assert check.repeating

    # a coarse encoder (1e-3 rad counts) moving at 0.1 rad/s repeats for 10 samples, and a
    # joint swinging at 10 rad/s and 200 rad/s²: healthy
    def curve(k):  # joint 1
        return 0.5 * (1.0 - np.cos(20.0 * (k - 50) * 1e-3))  # from rest at k = 50

    for k in range(50, 150):
        y = np.array([0.1 * (k - 50) * 1e-3, curve(k)])
        measured = np.array([np.floor(y[0] / 1e-3) * 1e-3, y[1]])
        assert check.step(k * 1e-3, measured, y)[0] is None, k
    # joint 0 stops changing while its reference moves on at 1 rad/s: frozen after 2 mrad
    frozen_at = []
    for k in range(150, 160):
        y = np.array([0.01 + (k - 150) * 1e-3, curve(k)])
        bad, mode = check.step(k * 1e-3, np.array([0.0095, y[1]]), y)
        if bad is not None:
            frozen_at.append(k)
            assert mode == "freeze" and bad.tolist() == [True, False]
    assert frozen_at and frozen_at[0] <= 153 and frozen_at == list(range(frozen_at[0], 160))
    assert check.onset == pytest.approx(0.151)  # the first repeated sample
    # it changes again: released (the caller re-anchors), not a jump
    bad, _ = check.step(0.160, np.array([0.02, curve(160)]), np.zeros(2))
    assert bad is None and check.released.tolist() == [True, False]
    assert not check.repeating
    # joint 1 jumps 0.05 rad off its course: bad at once; lasting, it is an offset taken as
    # measured after max_jump_samples
    flags = []
    for k in range(161, 165):
        measured = np.array([0.02, curve(k) + 0.05])
        bad, mode = check.step(k * 1e-3, measured, np.zeros(2))
        flags.append(None if bad is None else (mode, bad.tolist()))
    assert flags == [("jump", [False, True])] * 3 + [None]
    assert check.offset is not None and check.offset.tolist() == [False, True]
    # then on its new course: healthy again
    for k in range(165, 170):
        measured = np.array([0.02, curve(k) + 0.05])
        assert check.step(k * 1e-3, measured, np.zeros(2))[0] is None, k
    with pytest.raises(ValueError, match="freeze_distance"):
        MeasurementCheck(2, freeze_distance=0.0)


def test_the_measurement_check_tells_a_locked_joint_from_a_lagging_or_frozen_one():
    """Still within its noise while its reference moves on: locked (joint 0, from t = 1 s),
    found once it has been still 0.15 s. A joint lagging its reference dwells at its own
    reversal for less (joint 1: a sinusoid 0.1 rad behind its reference); a value repeating
    bit for bit is a frozen sensor (joint 2: never locked)."""
    from smc_pin.control.lock_test import LOCK_STILL
    from smc_pin.control.measurement_check import MeasurementCheck

    T, n = 1e-3, 3
    check = MeasurementCheck(n, freeze_distance=2e-3, jump=0.01, start=0.5)
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 3.0, T)
    y = np.column_stack([0.5 * np.sin(2.0 * t), 0.5 * np.sin(2.5 * t), 0.4 * np.sin(1.5 * t)])
    q = y.copy()
    q[:, 0] = np.where(t < 1.0, y[:, 0], 0.5 * np.sin(2.0))  # locked at t = 1 s
    q[:, 1] = 0.5 * np.sin(2.5 * t - 0.2)  # 0.2 rad of phase: ~0.1 rad behind
    q[:, :2] += 1e-5 * rng.standard_normal((len(t), 2))
    q[t >= 2.0, 2] = q[np.searchsorted(t, 2.0), 2]  # frozen from t = 2 s
    check.reset(q[0], y[0])
    found, frozen = [], []
    for k, tk in enumerate(t):
        bad, mode = check.step(tk, q[k], y[k])
        if check.still is not None:  # (the controller then confirms it by the residual)
            found.append((tk, np.flatnonzero(check.still).tolist()))
            check.lock(check.still, tk, q[k])
        if mode == "freeze":
            frozen.append(tk)
    assert len(found) == 1 and found[0][1] == [0], found
    assert 1.0 + LOCK_STILL - 0.011 <= found[0][0] <= 1.0 + LOCK_STILL + 0.02  # tested each 10 ms
    assert check.stopped_at[0] == pytest.approx(0.5 * np.sin(2.0), abs=1e-3)
    assert frozen and 2.0 <= frozen[0] < 2.01 and not check.locked[2]


def test_the_measurement_checks_common_sample_gives_what_its_full_step_gives():
    """The check's short path for the common sample (no lock test due, nothing reported, no
    joint gapped, locked, repeating or jumping) against its full step at every sample, on a
    motion with every event: noise, a NaN, a glitch, a lasting offset, a
    freeze, a lock and its release. The same masks, modes, reports and state, sample by
    sample."""
    from smc_pin.control.measurement_check import NON_FINITE, MeasurementCheck

    T, n = 1e-3, 3
    rng = np.random.default_rng(11)
    t = np.arange(0.0, 3.0, T)
    y = np.column_stack([0.5 * np.sin(2.0 * t), 0.5 * np.sin(2.5 * t), 0.4 * np.sin(1.5 * t)])
    q = y + 1e-5 * rng.standard_normal(y.shape)
    held = y[np.searchsorted(t, 0.8), 0]  # locked at 0.8 s (its noise going on), released at 1.4
    q[:, 0] = np.where(t < 0.8, y[:, 0], held + np.where(t < 1.4, 0.0, 0.3 * (t - 1.4) ** 2))
    q[:, 0] += 1e-5 * rng.standard_normal(len(t))
    q[[650, 660, 661], 2] = q[[649, 659, 660], 2]  # repeated once, and twice (a coarse count)
    q[1200, 1] = np.nan
    q[1500, 2] += 0.05  # a glitch
    q[1700:, 1] += 0.03  # a lasting offset
    q[2200:2300, 2] = q[2200, 2]  # frozen 0.1 s

    class FullStep(MeasurementCheck):
        """The full step at every sample (the oracle)."""

        def step(self, t, q, y):  # type: ignore[no-untyped-def]
            d = q - self._base
            e = d - self._rate * self._gap
            if not math.isfinite(e.dot(e)):
                return None, NON_FINITE
            if self.freeze_limit is None:
                self._read_count(t, d)
            out = self._full_step(t, q, y, d, e, float(e.dot(e)))
            self.changed = any(
                x is not None for x in (self.released, self.offset, self.still, self.unlocked)
            )
            return out

    checks = [MeasurementCheck(n, max_jump_samples=3, start=0.5),
              FullStep(n, max_jump_samples=3, start=0.5)]  # fmt: skip
    for check in checks:
        check.reset(q[0], y[0])
    seen, reports = set(), set()
    for k, tk in enumerate(t):
        out = [check.step(tk, q[k], y[k]) for check in checks]
        for (bad, mode), (bad_full, mode_full) in [out]:
            assert mode == mode_full, (tk, mode, mode_full)
            assert (bad is None) == (bad_full is None) and (
                bad is None or np.array_equal(bad, bad_full)
            ), tk
            seen.add(mode)
        for check in checks:
            if out[0][1] == NON_FINITE:
                check.skip()
            if check.still is not None:
                check.lock(check.still, tk, q[k])
        a, b = checks
        for name in ("released", "offset", "still", "unlocked"):
            x, z = getattr(a, name), getattr(b, name)
            assert (x is None) == (z is None) and (x is None or np.array_equal(x, z)), (tk, name)
            if x is not None:
                reports.add(name)
        for name in (
            "count",
            "_base",
            "_rate",
            "_gap",
            "_last",
            "_y",
            "_travel",
            "_repeats",
            "frozen",
            "_jumps",
            "stopped_at",
            "stopped_t",
            "locked",
        ):
            assert np.array_equal(getattr(a, name), getattr(b, name)), (tk, name)
    assert {"", NON_FINITE, "jump", "freeze"} <= seen, seen
    assert reports == {"released", "offset", "still", "unlocked"}, reports


def test_the_measurement_check_reads_a_coarse_encoders_count_before_it_is_armed():
    """A 12-bit encoder (1.534 mrad a count): a slow joint that sticks for 55 ms sits on one
    count while its reference moves 2.8 mrad on, more than the default 2 mrad (a freeze, before)
    and less than two counts. The check reads the count before it is armed (the smallest change)
    and asks a repeat to outlast ``FREEZE_COUNTS`` counts of travel: no freeze on the slow
    joint; a frozen one found still."""
    from smc_pin.control.measurement_check import FREEZE_COUNTS, MeasurementCheck

    T, count = 1e-3, 2 * np.pi / 4096
    t = np.arange(0.0, 6.0, T)
    y = np.column_stack([0.05 * np.sin(1.5 * t), 0.5 * np.sin(2.0 * t)])
    q = np.round(y / count) * count
    stuck = (t >= 1.53) & (t < 1.585)  # (0.05 rad/s there)
    q[stuck, 0] = q[np.searchsorted(t, 1.53), 0]
    assert 2.5e-3 < abs(y[stuck, 0][-1] - y[stuck, 0][0]) < 2 * count
    q[t >= 5.0, 1] = q[np.searchsorted(t, 5.0), 1]  # the fast joint frozen from 5 s
    check = MeasurementCheck(2, start=0.5)
    check.reset(q[0] + 1e-4, y[0])  # (the reset's q is no measurement: not a count)
    freezes = []
    for k, tk in enumerate(t):
        bad, mode = check.step(tk, q[k], y[k])
        if mode == "freeze":
            freezes.append((round(tk, 3), np.flatnonzero(bad).tolist()))
    np.testing.assert_allclose(check.count, count, rtol=1e-6)
    assert check.freeze_limit is not None
    np.testing.assert_allclose(check.freeze_limit, FREEZE_COUNTS * count)
    assert freezes and all(j == [1] for _, j in freezes), freezes  # never the slow joint
    assert 5.0 <= freezes[0][0] <= 5.0 + 0.02


def test_a_locked_joint_that_moves_again_is_unlocked_at_that_sample():
    """Locked, a joint stays within its noise (never unlocked); released, it is unlocked at the
    first sample a quarter of lock_distance from where it stopped, and tested for a lock again."""
    from smc_pin.control.measurement_check import MeasurementCheck

    T = 1e-3
    check = MeasurementCheck(1, lock_distance=4e-3, start=0.0)
    rng = np.random.default_rng(5)
    t = np.arange(0.0, 2.0, T)
    q = np.where(t < 1.0, 0.3, 0.3 + 0.5 * (t - 1.0) ** 2)  # released at t = 1 s, falling
    q = q + 1e-5 * rng.standard_normal(len(t))
    y = 0.3 + 0.2 * t  # its reference moves on
    check.reset(q[:1], y[:1])
    check.lock(np.array([True]), 0.0, np.array([0.3]))
    unlocked = []
    for k, tk in enumerate(t):
        check.step(tk, q[k : k + 1], y[k : k + 1])
        if check.unlocked is not None:
            unlocked.append(tk)
    first = 1.0 + np.sqrt(1e-3 / 0.5)  # 1e-3 rad from where it stopped
    assert len(unlocked) == 1 and first - 0.002 <= unlocked[0] <= first + 0.002, unlocked
    assert not check.locked[0] and check.stopped_t[0] > unlocked[0]  # moving: stops again later


def test_a_lock_is_measured_from_where_the_joint_is_held_not_where_it_last_moved():
    """A joint moving 0.5 rad/s locks 1.94 ms after a lock test (every 10 samples): 0.97 mrad
    past where that test saw it, under the band (1 mrad) the next test moves it by. Found
    still and locked, its noise must not "release" it. Before, the release was measured from
    where it last moved by the band (here: released at 0.78 s), as the SO-101's locked elbow
    was 7 ms after its lock was found, by 1e-5 rad of noise."""
    from smc_pin.control.measurement_check import MeasurementCheck

    T = 1e-3
    check = MeasurementCheck(1, lock_distance=4e-3, start=0.0)
    rng = np.random.default_rng(0)
    t = np.arange(0.0, 1.5, T)
    q = 0.5 * np.minimum(t, 0.31094) + 1.5e-5 * rng.standard_normal(len(t))
    y = 0.5 * t  # its reference moves on
    check.reset(q[:1], y[:1])
    locked_at, unlocked = None, []
    for k, tk in enumerate(t):
        check.step(tk, q[k : k + 1], y[k : k + 1])
        if check.still is not None and locked_at is None:
            check.lock(check.still, tk, q[k : k + 1])
            locked_at = tk
        if check.unlocked is not None:
            unlocked.append(tk)
    assert locked_at is not None and 0.45 <= locked_at < 0.47, locked_at
    assert unlocked == [] and check.locked[0], unlocked


@pytest.mark.slow  # full 10 s runs
@pytest.mark.parametrize(
    "config, fault, within, stops",
    [
        ("ur5", {"joint": "elbow_joint", "mode": "freeze", "duration": 0.2}, 0.01, False),
        ("panda", {"joint": "panda_joint4", "mode": "freeze", "duration": 0.5}, 0.03, True),
        ("ur5", {"joint": "wrist_3_joint", "mode": "freeze"}, 0.03, True),
        ("panda", {"joint": "panda_joint2", "mode": "offset", "value": -0.05}, 0.0, False),
        ("ur5", {"joint": "shoulder_lift_joint", "mode": "offset", "value": 0.02}, 0.0, False),
    ],
)
def test_a_frozen_or_jumping_encoder_is_a_sensor_fault_on_its_joint(config, fault, within, stops):
    """A frozen or jumping (offset) measurement is detected as a sensor fault of its joint,
    ridden through and reacted to (``hold``); blind for longer than ``detection.max_blind``
    (0.25 s) the controller stops and the run ends with its results. The arm does not flail
    (before: 5.1 rad of tracking error on the UR5's elbow frozen for 0.5 s, 272 rad on its
    wrist_3 frozen for good)."""
    injected = json.dumps([{"kind": "sensor", "t": 5.0, **fault}])
    setup = load_setup(
        REPO / "configs" / f"{config}.yaml",
        ["sensor.noise_std=1e-5", f"plant.faults={injected}", "viz.html=false"],
    )
    result, s = run(setup)
    (event,) = s["faults"]["events"]
    assert event["detected_kind"] == "sensor" and event["detected_joint"] == fault["joint"]
    assert 0 <= event["delay"] <= within + 1e-9
    assert not s["diverged"] and s["stopped"] == stops
    t, q = result.log["t"], result.log["q"]
    if stops:  # 0.25 s after the detection
        assert t[-1] == pytest.approx(5.0 + event["delay"] + 0.25, abs=0.005)
    # held where the arm was: within 0.3 rad while a joint is blind (measured: 0.27 rad on the
    # Panda's wrist frozen for 0.25 s, 0.045 on the UR5's), within 0.05 once it is back
    held = q[np.searchsorted(t, 5.0 + within + 0.011)]
    deviation = np.abs(q - held).max(axis=1)
    assert deviation[t >= 5.0 + within + 0.011].max() < 0.3
    if "duration" in fault and not stops:
        assert deviation[t >= 5.0 + fault["duration"] + 0.5].max() < 0.05
    (found,) = [d for d in s["faults"]["detections"] if d["t"] == event["detected_t"]]
    assert found["mode"] == {"freeze": "freeze", "offset": "offset"}[fault["mode"]]
    if fault["mode"] == "offset":
        # the offset identified; the model now at a posture off by it, the thresholds learnt
        # again (before: a collision opened on its floor, open to the end, a false alarm)
        assert event["magnitude_estimate"] == pytest.approx(fault["value"], rel=0.05)
        assert s["faults"]["false_alarms"] == 0, s["faults"]["false_alarm_detections"]
        assert [e["cause"] for e in s["faults"]["relearnt"]] == ["offset"]


def test_missed_samples_on_a_fast_joint_are_no_jump():
    """A joint at 3 rad/s, 5 samples missed (the most bridged by default): the next
    measurement is 15 mrad from the last, beyond ``detection.jump`` (10 mrad), and its
    travel is the joint's, not a sensor's: nothing is ridden through, nothing detected (before:
    ten samples ridden through as a jumping sensor)."""
    oc = _oc()
    T = oc.period
    t = np.arange(0.0, 3.0, T)  # past the warm-up: the check is armed
    q = np.column_stack([0.3 + 3.0 * t, 0.2 * np.sin(2 * t)])
    oc.reset(q[0])
    for k, tk in enumerate(t):
        if not 2800 <= k < 2805:
            oc.update(tk, q[k])
    assert oc.missed_samples == 5 and oc.bad_samples == 0
    assert [d.kind for d in oc.detections if d.kind == "sensor"] == []


def test_the_steps_a_freeze_replays_are_kept_while_a_value_repeats_and_not_across_a_reset():
    oc = _oc()
    T = oc.period
    t = np.arange(0, 2.7, T)  # past the warm-up (the check is armed at its end)
    q = np.column_stack([0.3 * np.sin(t), 0.2 * np.sin(2 * t)])
    oc.reset(q[0])
    for k in range(len(t) - 5):
        oc.update(t[k], q[k])
    # nothing repeats: the last sample alone is kept (outside the deque)
    assert len(oc._history) == 0 and oc._last_step is not None
    assert oc._last_step[2] is not None and np.array_equal(oc._last_step[2], q[len(t) - 6])
    for k in range(len(t) - 5, len(t)):
        oc.update(t[k], [q[-6, 0], q[k, 1]])  # the first joint frozen 5 samples (not found yet)
    assert len(oc._history) == 6  # the sample before the first repeat, and the 5 repeats
    assert np.array_equal(oc._history[0][2], q[len(t) - 6])  # (the sample before)
    oc.reset(q[0])
    assert len(oc._history) == 0 and oc._last_step is None


@pytest.mark.slow  # full 10 s runs
@pytest.mark.parametrize(
    "config, joint",
    [("ur5", "shoulder_lift_joint"), ("ur5", "wrist_2_joint"), ("panda", "panda_joint6")],
)
def test_a_locked_joint_is_an_actuator_fault_and_the_arm_goes_on(config, joint):
    """A joint locked at t = 5 s (its brake holds it; 1e-5 rad of encoder noise): an actuator
    fault of gain 0 on its joint within 0.2 s, no false alarm, its reference held where it
    stopped and its torque zero; the other joints track on (before: missed, a collision that
    never cleared, 0.2-1.8 rad of tracking error on the others and their torque saturated on
    20-60% of the samples)."""
    injected = json.dumps([{"kind": "actuator", "t": 5.0, "joint": joint, "locked": True}])
    setup = load_setup(
        REPO / "configs" / f"{config}.yaml",
        ["sensor.noise_std=1e-5", f"plant.faults={injected}", "viz.html=false"],
    )
    result, s = run(setup)
    (event,) = s["faults"]["events"]
    assert (event["detected_kind"], event["detected_joint"]) == ("actuator", joint), event
    assert 0 < event["delay"] <= 0.2 and event["magnitude_estimate"] == 0.0
    assert s["faults"]["false_alarms"] == 0, s["faults"]["false_alarm_detections"]
    assert not s["diverged"]
    j = setup.robot.joint_names.index(joint)
    others = [v for i, v in enumerate(s["tracking_max"]) if i != j]
    assert max(others) < 0.05 and max(s["saturation_fraction"]) < 0.02, s
    t, u = result.log["t"], result.log["u"]
    assert np.all(u[t >= 5.0 + event["delay"] + 0.002, j] == 0.0)
    rows = setup.controller.identifier.rows  # its balance, the lock's, left out
    assert rows is not None and not rows[j] and rows.sum() == len(rows) - 1


@pytest.mark.slow  # full 11 s runs
@pytest.mark.parametrize(
    "config, joint",
    [("ur5", "elbow_joint"), ("panda", "panda_joint4"), ("kinova", "j2s6s200_joint_5")],
)
def test_a_released_lock_is_noticed_and_the_joint_rejoins_its_reference(config, joint):
    """Locked at t = 5 s for 1 s (a brake let go, a jam cleared): before, the joint was left
    with zero torque and fell (the UR5's elbow 3.1 rad off, its other joints 1 rad). Now its
    lock's detection ends within 30 ms of the release, the joint is controlled again, blended
    back to its reference (on it by the run's end), the identifier has its balance back, the
    thresholds are learnt again never below those before the lock, and no false alarm."""
    injected = json.dumps(
        [{"kind": "actuator", "t": 5.0, "joint": joint, "locked": True, "duration": 1.0}]
    )
    setup = load_setup(
        REPO / "configs" / f"{config}.yaml",
        ["sensor.noise_std=1e-5", f"plant.faults={injected}", "viz.html=false",
         "sim.duration=11"],
    )  # fmt: skip
    result, s = run(setup)
    oc = setup.controller
    (lock,) = [d for d in oc.detections if d.details.get("locked")]
    assert lock.joint_name == joint and 6.0 < lock.details["released"] <= 6.03, lock
    assert lock.end_t == lock.details["released"]
    assert s["faults"]["false_alarms"] == 0, s["faults"]["false_alarm_detections"]
    assert not s["diverged"]
    assert oc._pinned is None and not oc._rejoin and oc.identifier.rows is None
    t, log = result.log["t"], result.log
    err = np.abs(log["q"] - log["q_ref"])
    assert err[t >= 10.5].max() < 0.005, err[t >= 10.5].max(axis=0)
    j = setup.robot.joint_names.index(joint)
    released = t >= lock.details["released"] + 0.002
    assert np.abs(log["u"][released, j]).max() > 0.0  # controlled again
    locked_, again = (e for e in s["faults"]["relearnt"])
    assert (locked_["cause"], again["cause"]) == ("locked", "released")
    assert again["never_below"] == locked_["threshold"]
    assert np.all(np.asarray(again["threshold_after"]) >= np.asarray(locked_["threshold"]))


@pytest.mark.slow  # an 8 s UR5 run
def test_a_joint_locked_again_while_the_thresholds_are_learnt_is_found():
    """The elbow locked at 5 s, released at 6 s, locked again at 6.3 s for good: the second
    lock comes while the thresholds are learnt again after the release, and is told by its
    torque against those before (before: never found, the plant's two locks also undid each
    other); the joint is held again, its blend back dropped."""
    injected = json.dumps([
        {"kind": "actuator", "t": 5.0, "joint": "elbow_joint", "locked": True, "duration": 1.0},
        {"kind": "actuator", "t": 6.3, "joint": "elbow_joint", "locked": True},
    ])  # fmt: skip
    setup = load_setup(
        REPO / "configs" / "ur5.yaml",
        ["sensor.noise_std=1e-5", f"plant.faults={injected}", "viz.html=false",
         "sim.duration=8"],
    )  # fmt: skip
    result, s = run(setup)
    oc = setup.controller
    first, second = [e for e in s["faults"]["events"]]
    assert first["detected_kind"] == second["detected_kind"] == "actuator"
    assert 0 < second["delay"] <= 0.2, second
    assert s["faults"]["false_alarms"] == 0 and not s["diverged"]
    j = setup.robot.joint_names.index("elbow_joint")
    assert oc._pinned is not None and np.isfinite(oc._pinned[j]) and not oc._rejoin
    t, u = result.log["t"], result.log["u"]
    assert np.all(u[t >= 6.3 + second["delay"] + 0.002, j] == 0.0)


def test_a_lock_withdraws_what_it_caused_and_spares_another_joints_actuator_fault():
    """A detection opened since a joint stopped is the lock's torque and is withdrawn with it;
    an actuator fault classified on another joint, from that joint's own torque, is not."""
    for kind, joint, withdrawn in (("actuator", 0, False), ("collision", 0, True),
                                   ("actuator", 1, True)):  # fmt: skip
        oc = _oc("detection.enabled=true")
        oc.reset([0.1, -0.2])
        d = Detection(t=1.0, kind=kind, joint=joint, joint_name=f"joint{joint + 1}", magnitude=0.5)
        oc.detector.active = d
        oc.detections.append(d)
        oc._withdraw_since(0.9, "a locked joint", True, 1)  # joint 2 found locked
        assert (d not in oc.detections) == withdrawn, (kind, joint)
        assert (d.details.get("withdrawn") == "a locked joint") == withdrawn


def test_a_loop_on_a_robots_clock_learns_its_thresholds_after_its_own_start():
    """A robot's loop whose clock reads 12345.678 s at its first sample: the reference, the
    warm-up and the measurement check's arming are timed from then (before, all three were
    taken as absolute times: the reference was met mid-motion, the thresholds were set from
    the first 30 samples at their minimum, and every later sample could cross them); the same
    samples on either clock give the same torques and thresholds."""
    T = 1e-3
    t = np.arange(0, 2.8, T)
    ref = _oc()
    ref.reset([0.0, 0.0])
    # the arm on its reference, a little off (unsaturated torques that depend on it)
    q = np.array([ref.reference_at(k)[0] for k in range(len(t))]) + 1e-3 * np.sin(5 * t)[:, None]
    runs = []
    for t0 in (0.0, 12345.678):
        oc = _oc()
        oc.reset(q[0], t0=t0)
        assert oc.detector is not None and oc._measurement is not None
        u, armed_at = [], None
        for k in range(len(t)):
            u.append(oc.update(t0 + k * T, q[k]))
            if armed_at is None and oc.detector.armed:
                armed_at = k
        assert oc._measurement.start == pytest.approx(t0 + oc.detector.warmup[1])
        runs.append((np.array(u), oc.detector.threshold, armed_at))
    (u0, th0, k0), (u1, th1, k1) = runs
    assert k0 == k1 == round(2.5 / T)  # two_link.yaml's warm-up ends at 2.5 s
    np.testing.assert_allclose(th1, th0, rtol=1e-6)
    # past the start-up transient, not saturated: the torque says what the loop read
    assert np.all(np.abs(u0[1000:]) < 0.9 * oc.torque_limit)
    np.testing.assert_allclose(u1, u0, rtol=1e-6, atol=1e-9)


def test_a_nan_applied_torque_is_replaced_by_the_torque_returned_and_counted():
    """A measured torque's glitch (NaN, inf on a joint): the observer and the identifier are
    told the torque returned on that joint instead (before: NaN torques for good)."""
    plain, glitch = _oc(), _oc()
    for k in range(200):
        q = [0.001 * k, -0.002 * k]
        bad = [math.nan, math.nan] if k in (50, 51) else [math.inf, 0.0] if k == 80 else None
        u, v = plain.update(k * 1e-3, q), glitch.update(k * 1e-3, q, applied_torque=bad)
        assert np.all(np.isfinite(v))
        if k < 80:  # wholly replaced: the torque returned, as if none was given
            np.testing.assert_array_equal(u, v)
    assert glitch.bad_torque_samples == 3 and plain.bad_torque_samples == 0
    assert np.all(np.isfinite(glitch.q_hat)) and np.all(np.isfinite(glitch.p_hat))
