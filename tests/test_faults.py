"""Faults injected on the plant side, detected on the controller side, reported."""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest

from smc_pin import ConfigError, ObserverController, load_robot
from smc_pin.apps.run import run
from smc_pin.control.actuator_fit import ActuatorFit
from smc_pin.control.decoupled import DecoupledResidual
from smc_pin.control.decoupled_isolation import explaining_joint
from smc_pin.control.detection import Detection, FaultDetector
from smc_pin.setup.build import load_setup
from smc_pin.sim.faults import ActuatorFault, CollisionFault, FaultInjector, SensorFault

from .conftest import REPO

UR5_FAULTS = REPO / "configs" / "ur5_faults.yaml"
KINOVA = REPO / "configs" / "kinova.yaml"
PANDA = REPO / "configs" / "panda.yaml"
#: configs/ur5.yaml's m_p(t) with the Monte Carlo's 0.8 kg grasp at 6.5 s
UR5_GRASP = "2 + 0.5*exp(-0.5*t) + 0.8*step(t - 6.5)"


def test_a_collision_acts_as_the_transposed_jacobian_of_its_point(rng):
    robot = load_robot("ur5", payload_frame="tool0")
    point = (0.03, -0.02, 0.1)
    f = CollisionFault(t=0.0, duration=1.0, frame="wrist_1_link", force=(3.0, -4.0, 12.0),
                       point=point)  # fmt: skip
    injector = FaultInjector([f], robot)
    q = rng.uniform(-1, 1, robot.nv)
    tau = injector.external_torque(0.5, q)  # the half-sine's peak
    # virtual work: τ · δq = F · δp for the point's displacement δp
    model, data = pin.Model(robot.model), robot.model.createData()
    fid = model.getFrameId("wrist_1_link")

    def position(q):
        pin.framesForwardKinematics(model, data, q)
        return data.oMf[fid].act(np.array(point))

    eps = 1e-7
    for j in range(robot.nv):
        dq = np.zeros(robot.nv)
        dq[j] = eps
        dp = (position(q + dq) - position(q - dq)) / (2 * eps)
        assert tau[j] == pytest.approx(np.dot(f.force, dp), abs=1e-6)
    assert np.all(injector.external_torque(1.0, q) == 0.0)  # over after its duration


def test_a_collisions_magnitude_scales_its_force_to_that_norm():
    fault = "{kind: collision, t: 1, duration: 0.1, frame: wrist_1_link, force: [0, 3, -4]%s}"
    setup = load_setup(UR5_FAULTS, [f"plant.faults=[{fault % ', magnitude: 20'}]"])
    assert setup.faults is not None
    assert setup.faults.faults[0].force == pytest.approx((0.0, 12.0, -16.0))
    as_given = load_setup(UR5_FAULTS, [f"plant.faults=[{fault % ''}]"])
    assert as_given.faults is not None
    assert as_given.faults.faults[0].force == (0.0, 3.0, -4.0)
    zero = fault.replace("[0, 3, -4]", "[0, 0, 0]") % ", magnitude: 20"
    with pytest.raises(ConfigError, match=r"plant.faults.*force is \[0, 0, 0\]"):
        load_setup(UR5_FAULTS, [f"plant.faults=[{zero}]"])


def test_actuator_and_sensor_faults_change_what_they_say():
    robot = load_robot("ur5", payload_frame="tool0")
    injector = FaultInjector([
        ActuatorFault(t=1.0, joint=2, gain=0.5, bias=1.0),
        ActuatorFault(t=1.0, joint=4, locked=True),
        SensorFault(t=1.0, joint=0, mode="nan", duration=0.5),
        SensorFault(t=1.0, joint=1, mode="freeze"),
        SensorFault(t=1.0, joint=3, mode="offset", value=0.01),
    ], robot)  # fmt: skip
    u, q = np.full(6, 10.0), np.linspace(0.1, 0.6, 6)
    applied, tau_ext = injector.actuate(0.5, u, q)
    np.testing.assert_array_equal(applied, u)  # before the faults
    applied, tau_ext = injector.actuate(1.2, u, q)
    assert applied[2] == 6.0 and applied[4] == 0.0 and applied[0] == 10.0
    m = injector.measure(1.2, q)
    assert np.isnan(m[0]) and m[1] == q[1] and m[3] == pytest.approx(q[3] + 0.01)
    m = injector.measure(1.3, q + 0.05)
    assert m[1] == q[1]  # frozen at its value at the fault's start
    assert np.isfinite(injector.measure(1.6, q)[0])  # the NaN lasted 0.5 s
    assert injector.locked(1.2, q) == {4: q[4]}


def test_two_faults_on_one_joint_do_not_undo_each_other():
    """A joint locked (or frozen) twice, the second fault later: while the first lasts the
    second, not yet active, does not release it (it did: the lock's position re-taken at every
    sample, the joint crept along with its motion, and a frozen value followed the joint)."""
    robot = load_robot("ur5", payload_frame="tool0")
    injector = FaultInjector([
        ActuatorFault(t=1.0, joint=2, locked=True, duration=1.0),
        ActuatorFault(t=3.0, joint=2, locked=True, duration=1.0),
        SensorFault(t=1.0, joint=0, mode="freeze", duration=1.0),
        SensorFault(t=3.0, joint=0, mode="freeze", duration=1.0),
    ], robot)  # fmt: skip
    q = np.linspace(0.1, 0.6, 6)
    assert injector.locked(1.1, q) == {2: q[2]} and injector.measure(1.1, q)[0] == q[0]
    moved = q + 0.05
    assert injector.locked(1.2, moved) == {2: q[2]}  # held where it locked
    assert injector.measure(1.2, moved)[0] == q[0]  # frozen at its first value
    assert injector.locked(2.5, moved) == {} and injector.measure(2.5, moved)[0] == moved[0]
    later = moved + 0.05
    assert injector.locked(3.1, later) == {2: later[2]}  # the second: where it is then
    assert injector.measure(3.1, later)[0] == later[0]
    assert injector.locked(3.2, q) == {2: later[2]} and injector.measure(3.2, q)[0] == later[0]


def _lagged(u, beta):
    out, x = np.zeros_like(u), np.zeros(u.shape[1])
    for k in range(len(u)):
        x = x + beta * (u[k] - x)
        out[k] = x
    return out


def test_the_detector_isolates_classifies_and_identifies():
    T, n = 1e-3, 4
    names = [f"j{i}" for i in range(n)]
    t = np.arange(0, 3.0, T)
    rng = np.random.default_rng(1)
    floor = 0.02 * rng.standard_normal((len(t), n))
    u = 10.0 + 2.0 * np.sin(np.outer(t, [1.0, 1.3, 1.7, 2.1]))
    beta = 1 - np.exp(-150 * T)

    def detect(r, phi=None):
        d = FaultDetector(joint_names=names, period=T, residual_lag=beta)
        found = [d.step(tk, r[k], u[k], phi) for k, tk in enumerate(t)]
        return [x for x in found if x is not None]

    # a contact on the third link: joints 0..2 loaded, a half-sine over 0.1 s from t = 2
    bump = np.where((t >= 2) & (t < 2.1), np.sin(np.pi * (t - 2) / 0.1), 0.0)
    r = floor + np.outer(bump, [1.0, -0.8, 0.6, 0.0])
    (c,) = detect(r)
    assert (c.kind, c.joint_name) == ("collision", "j2") and 2.0 < c.t < 2.03
    # identified: the external torque's peak per joint, and its largest (as the truth's)
    peaks = c.details["torque_peak"]
    np.testing.assert_allclose(peaks, [1.0, 0.8, 0.6, 0.0], atol=0.08)  # the floor's 0.07
    assert c.magnitude == pytest.approx(1.0, abs=0.06)
    # an actuator of joint 1 at 60% from t = 2: r_1 = −0.4 u_1, lagged as the residual is
    r = floor.copy()
    r[:, 1] += _lagged(np.where(t[:, None] >= 2, -0.4 * u, 0.0), beta)[:, 1]
    (a,) = detect(r)
    assert (a.kind, a.joint_name) == ("actuator", "j1")
    assert a.magnitude == pytest.approx(0.6, abs=0.06)
    # the same pattern as the payload column: a payload change, never a collision
    phi = np.array([1.0, 0.7, 0.3, 0.1])
    r = floor + np.outer(np.where(t >= 2, 1.0, 0.0), phi)
    (p,) = detect(r, phi)
    assert p.kind == "payload" and p.joint is None
    # no fault: nothing
    assert detect(floor) == []


def test_a_collision_that_never_clears_is_a_floor_learnt_again():
    """A model error the warm-up did not see (a residual that rises on joint 2 at t = 2 s with
    the motion, and stays): one collision detection, closed after ``relearn_after`` and marked
    persistent; the thresholds learnt again over a warm-up's length, never below what they were;
    a contact after that is its own detection, at its onset. Without the relearning the first
    detection stays open and the contact is never seen."""
    T, n = 1e-3, 3
    t = np.arange(0, 9.0, T)
    rng = np.random.default_rng(2)
    r = 0.02 * rng.standard_normal((len(t), n))
    r[:, 2] += np.where(t >= 2, 0.3 + 0.1 * np.sin(3 * t), 0.0)  # 0.2-0.4 N·m from t = 2 s
    bump = np.where((t >= 7) & (t < 7.1), np.sin(np.pi * (t - 7) / 0.1), 0.0)
    r += np.outer(bump, [6.0, -5.0, 4.0])  # a contact on the last link at t = 7 s
    u = 10.0 + 2.0 * np.sin(np.outer(t, [1.0, 1.3, 1.7]))

    def detect(**kw):
        d = FaultDetector(joint_names=["a", "b", "c"], period=T, **kw)
        return d, [x for k, tk in enumerate(t) if (x := d.step(tk, r[k], u[k])) is not None]

    d, found = detect()
    assert [(x.kind, x.joint_name) for x in found] == [("collision", "c"), ("collision", "c")]
    first, contact = found
    assert 2.0 <= first.t < 2.01 and first.end_t == pytest.approx(first.t + 2.0, abs=2 * T)
    assert first.details.get("persistent") and not contact.details.get("persistent")
    assert 7.0 <= contact.t < 7.03
    (again,) = d.relearnt
    assert again["t"] == pytest.approx(first.end_t) and again["until"] == again["t"] + 1.0
    assert d.threshold is not None and np.all(d.threshold >= np.asarray(again["threshold"]))
    assert d.threshold[2] > 4 * 0.3  # the floor it had missed, learnt
    assert again["threshold_after"] == d.threshold.tolist() and again["raised_most"] == "c"
    assert again["raised_by"] == pytest.approx(d.threshold[2] / again["threshold"][2])
    # a long warm-up (every posture of a slow reference) need not blind the relearning as long
    d, found = detect(warmup=(0.5, 1.9), relearn_window=0.5)
    assert [x.t for x in found] == pytest.approx([first.t, contact.t], abs=2 * T)
    (again,) = d.relearnt
    assert again["until"] == pytest.approx(again["t"] + 0.5)
    with pytest.raises(ValueError, match="relearn_window"):
        FaultDetector(joint_names=["a"], period=T, relearn_window=0.0)
    d, found = detect(relearn_after=None)
    assert len(found) == 1 and found[0].end_t is None and d.relearnt == []
    # given thresholds are the user's: never learnt again
    d, found = detect(threshold=0.2)
    assert found[0].end_t is None and d.relearnt == []


def test_the_issues_own_mujoco_loop_on_a_third_partys_panda():
    """The issue's report, as its user wrote it: ``configs/panda.yaml`` driven from a MuJoCo loop
    of one's own on a Panda with 0.1 kg·m² of rotor inertia and 1 N·m·s/rad of damping on every
    joint (the model knows neither), joint 2 delivering 60% of its torque from t = 14 s (it
    diverged within 1.8 s). It tracks on; the loss is a new detection, at its onset, its gain
    within 10%, although the unmodelled rotors had opened a collision that never cleared
    (learnt again after ``relearn_after``: a false alarm, marked persistent)."""
    import mujoco

    from smc_pin.sim.plants.mujoco import compile_robot

    setup = load_setup(REPO / "configs" / "panda.yaml", ["sim.duration=16"])
    oc, T = setup.controller, setup.controller.period
    model, payload = compile_robot(setup.robot)
    model.opt.timestep = T
    model.dof_armature[:], model.dof_damping[:] = 0.1, 1.0
    data, unit = mujoco.MjData(model), model.body_inertia[payload].copy()
    steps = int(round(16.0 / T))
    t = np.arange(steps) * T
    y_r = oc.reference.sample(t)[0]
    data.qpos[:] = y_r[0]
    oc.reset(y_r[0])
    error = np.zeros(steps)
    for k in range(steps):
        q = data.qpos.copy()
        u = np.array(oc.update(t[k], q))
        mid = t[k] + T / 2
        mass = 1 + 0.3 * np.exp(-0.5 * mid)
        model.body_mass[payload], model.body_inertia[payload] = mass, mass * unit
        if t[k] >= 14.0:
            u[1] *= 0.6
        data.qfrc_applied[:] = u - 0.3 + 0.2 * np.sin(3 * mid)
        mujoco.mj_step(model, data)
        error[k] = np.abs(q - y_r[k]).max()
    assert np.isfinite(data.qpos).all() and data.time == pytest.approx(16.0)
    before, after = error[(t > 5) & (t < 14)].max(), error[t >= 14].max()
    assert after < 1.5 * before < 0.05, (before, after)
    loss = [d for d in oc.detections if d.kind == "actuator"]
    assert len(loss) == 1 and loss[0].joint_name == "panda_joint2", oc.detections
    assert 14.0 <= loss[0].t < 14.2 and loss[0].magnitude == pytest.approx(0.6, rel=0.1)
    assert all(d.details.get("persistent") for d in oc.detections if d.t < 14.0)


def test_the_decoupled_residual_is_diag_h_times_h_inverse_r_refreshed_every_few_samples(rng):
    robot = load_robot(REPO / "urdf" / "two_link.urdf", payload_frame="tip")
    dec = DecoupledResidual(robot, every=3)
    qs = rng.uniform(-1.5, 1.5, (4, robot.nv))
    rs = rng.standard_normal((4, robot.nv))
    m_p = 0.7

    def expected(q, r):
        H = robot.mass_matrix(q, m_p)
        return np.diag(H) * np.linalg.solve(H, r)

    w = [dec.step(q, r, m_p) for q, r in zip(qs, rs, strict=True)]
    np.testing.assert_allclose(w[0], expected(qs[0], rs[0]), rtol=1e-12)
    # samples 1 and 2 reuse sample 0's posture; sample 3 refreshes
    np.testing.assert_allclose(w[2], expected(qs[0], rs[2]), rtol=1e-12)
    np.testing.assert_allclose(w[3], expected(qs[3], rs[3]), rtol=1e-12)
    assert not np.allclose(w[2], expected(qs[2], rs[2]))
    # [r; w] in one product, w the same as step's, bit for bit
    fresh = DecoupledResidual(robot, every=3)
    for q, r, w_k in zip(qs, rs, w, strict=True):
        stacked = fresh.stacked(q, r, m_p)
        assert np.array_equal(stacked[: robot.nv], r) and np.array_equal(stacked[robot.nv :], w_k)
    # a diagonal H leaves the residual as it is
    dec.reset()
    diag = DecoupledResidual(_Diagonal(np.array([2.0, 0.5])))
    np.testing.assert_allclose(diag.step(qs[0], rs[0], m_p), rs[0], rtol=1e-12)


def test_a_reversals_allowance_on_w_is_what_its_torque_may_make_of_w():
    """On the UR5 at a posture: a torque within the elbow's allowance, alone, leaves nothing
    of w (nor of r); the coupled noise pattern H e_2 δ (what w maps to the shoulder alone) with
    the elbow's allowance on leaves w as it was (the elbow's own w is nil: no friction to take
    out), where w of the allowed r (the pattern's elbow share removed) put a torque on its
    neighbours; a contact on the shoulder beside the elbow's friction keeps most of its w."""
    robot = load_robot("ur5", payload_frame="tool0")
    q, m_p, n = np.array([0.0, -1.2, 1.3, -1.6, -1.57, 0.0]), 2.0, 6
    dec = DecoupledResidual(robot)
    H = robot.mass_matrix(q, m_p)
    allowance = np.zeros(n)
    allowance[2] = 2.0  # the elbow near a reversal: up to 2 N·m of its residual allowed

    def allowed_r(r):
        return np.sign(r) * np.maximum(np.abs(r) - allowance, 0.0)

    friction = np.zeros(n)
    friction[2] = -1.7
    out = dec.allowed(dec.stacked(q, friction, m_p), allowed_r(friction), allowance)
    np.testing.assert_allclose(out, 0.0, atol=1e-12)
    pattern = H[:, 1] * 0.3  # H δ with δ on the shoulder: w is on the shoulder alone
    raw = dec.stacked(q, pattern, m_p)
    assert np.abs(raw[n + np.array([0, 2, 3, 4, 5])]).max() < 1e-9
    out = dec.allowed(raw, allowed_r(pattern), allowance)
    np.testing.assert_array_equal(out[:n], allowed_r(pattern))
    np.testing.assert_allclose(out[n:], raw[n:], atol=1e-9)
    w_of_allowed = dec.stacked(q, allowed_r(pattern), m_p)[n:]
    leak = np.abs(w_of_allowed - raw[n:]).max()
    assert leak > 0.2, leak  # what the allowance did to w before
    contact = np.zeros(n)
    contact[1] = 5.0
    alone = dec.stacked(q, contact, m_p)[n:]
    both = contact + friction
    out = dec.allowed(dec.stacked(q, both, m_p), allowed_r(both), allowance)
    assert 0.85 * alone[1] < out[n + 1] <= alone[1] * 1.5, (out[n + 1], alone[1])


class _Diagonal:
    def __init__(self, d):
        self.d = d

    def mass_matrix(self, q, m_p=0.0):
        return np.diag(self.d)

    def mass_matrix_inverse(self, q, m_p=0.0):
        return np.diag(1.0 / self.d)


def test_the_detector_also_detects_on_the_decoupled_residual():
    T, n = 1e-3, 3
    names = ["a", "b", "c"]
    t = np.arange(0, 2.5, T)
    rng = np.random.default_rng(2)
    r = 0.05 * rng.standard_normal((len(t), n))  # r's floor: coupled noise, large
    w = 0.01 * rng.standard_normal((len(t), n))  # w's: small
    bump = np.where((t >= 2) & (t < 2.1), np.sin(np.pi * (t - 2) / 0.1), 0.0)
    w[:, 1] += 0.2 * bump  # seen by w only: under r's threshold, over w's
    u = np.ones(n)

    def detect(**kw):
        d = FaultDetector(joint_names=names, period=T, **kw)
        found = [d.step(tk, r[k], u, None, 0.0, w[k]) for k, tk in enumerate(t)]
        return d, [x for x in found if x is not None]

    d, found = detect()
    assert d.threshold_decoupled is not None and d.threshold is not None
    assert np.all(d.threshold_decoupled < d.threshold)
    assert len(found) == 1 and 2.0 < found[0].t < 2.05 and found[0].kind == "collision"
    assert detect(decoupled=False)[1] == []
    given, found = detect(threshold=1.0)  # given thresholds: r only
    assert given.threshold_decoupled is None and found == []


def test_a_quiet_sample_is_one_step_would_pass_over():
    """``quiet`` says True exactly when ``step`` would return None without opening, learning or
    confirming anything: learning, any joint of r or w over its threshold, an open detection,
    a NaN first; and it keeps the detector's clock (the refractory after a collision)."""
    T, names = 1e-3, ["a", "b"]
    rng = np.random.default_rng(5)
    t = np.arange(0, 3.0, T)
    r = 0.01 * rng.standard_normal((len(t), 2))
    w = 0.02 * rng.standard_normal((len(t), 2))
    bump = np.where((t >= 2) & (t < 2.05), np.sin(np.pi * (t - 2) / 0.05), 0.0)
    r[:, 1] += 1.0 * bump
    w[:, 0] += 0.6 * np.where((t >= 2.5) & (t < 2.55), 1.0, 0.0)  # w alone crosses
    u = np.ones(2)
    stepped, quick = (FaultDetector(joint_names=names, period=T) for _ in range(2))
    found_step, found_quick, quiet_samples = [], [], 0
    for k, tk in enumerate(t):
        new = stepped.step(tk, r[k], u, None, 0.0, w[k])
        found_step += [new] if new is not None else []
        armed = quick.threshold is not None
        limits_w = quick.threshold_decoupled is not None
        z = np.concatenate((r[k], w[k])) if (not armed or limits_w) else r[k]
        if quick.quiet(tk, z, 0.0):
            assert new is None and stepped.active is None
            quiet_samples += 1
            continue
        new = quick.step(tk, r[k], u, None, 0.0, w[k])
        found_quick += [new] if new is not None else []
    assert quiet_samples > 0.9 * len(t) - 1500  # all but the warm-up and the detections
    assert [(d.t, d.kind, d.joint, d.end_t) for d in found_quick] == [
        (d.t, d.kind, d.joint, d.end_t) for d in found_step
    ]
    assert [d.joint for d in found_step] == [1, 0]  # r's bump on b, w's on a
    d = FaultDetector(joint_names=names, period=T, threshold=[1.0, 1.0])
    assert d.quiet(0.0, np.array([0.5, -0.9]))
    assert not d.quiet(0.0, np.array([0.5, -1.1]))
    assert not d.quiet(0.0, np.array([np.nan, 0.0]))
    assert not d.quiet(0.0, np.array([0.0, np.nan]))  # wherever it is
    assert not d.quiet(0.0, np.array([0.5, np.inf]))
    assert not d.quiet(0.0, np.array([0.5, 0.5, 0.5]))  # not the thresholds' length


def test_a_contact_after_a_payload_change_is_its_own_detection():
    """A payload change's residual clears; a contact 0.15 s later crosses along the payload
    column (a vertical force near the tool), then off it: the payload detection keeps its end
    and the contact is a collision from its own crossing (it was once the payload's, re-dated
    to its onset, and the contact went unmatched)."""
    T, n = 1e-3, 4
    names = [f"j{i}" for i in range(n)]
    t = np.arange(0, 3.0, T)
    rng = np.random.default_rng(2)
    r = 0.02 * rng.standard_normal((len(t), n))
    u = 10.0 + 5.0 * np.sin(np.outer(t, [100.0, 130.0, 170.0, 210.0]))  # no gain fits r
    phi = np.array([1.0, 0.7, 0.3, 0.1])
    after = t >= 2.0
    r += np.outer(np.where(after, np.exp(-(t - 2.0) / 0.05), 0.0), phi)  # the identifier converging
    bump = np.where((t >= 2.25) & (t < 2.35), np.sin(np.pi * (t - 2.25) / 0.1), 0.0)
    r += np.outer(bump, phi)
    r[:, 3] += np.where(t >= 2.27, 3.0, 0.0) * bump  # the contact's own pattern, later
    m_hat = np.where(after, 0.8 * (1 - np.exp(-(t - 2.0) / 0.05)), 0.0)
    d = FaultDetector(joint_names=names, period=T)
    found = [d.step(tk, r[k], u[k], phi, float(m_hat[k])) for k, tk in enumerate(t)]
    found = [x for x in found if x is not None]
    assert [x.kind for x in found] == ["payload", "collision"]
    payload, contact = found
    assert 2.0 <= payload.t < 2.01 and payload.end_t is not None and payload.end_t < 2.25
    assert payload.magnitude == pytest.approx(0.8, abs=0.01)
    assert 2.25 < contact.t < 2.27 and contact.joint_name == "j3"


def test_a_contact_beyond_the_last_ones_joint_just_after_it_is_its_own_detection():
    """A contact on joints 1-2, and 0.1 s after its end (within the refractory that re-opens
    a detection for its tail) a second on joint 4, rising from the floor to 10 thresholds:
    two collisions, the second isolated to joint 4 (it had gone into the first's detection,
    unseen). A tail of the first spread over the arm (2 thresholds on joint 4) stays the
    first's, and so does a rise on a joint the first contact loads."""
    T, n = 1e-3, 4
    names = [f"j{i}" for i in range(n)]
    t = np.arange(0, 3.0, T)
    u = 10.0 + 5.0 * np.sin(np.outer(t, [100.0, 130.0, 170.0, 210.0]))  # no gain fits r
    phi = np.array([0.3, -1.0, 0.2, 0.5])  # the payload column, away from both contacts

    def bump(t0: float, length: float) -> np.ndarray:
        return np.where((t >= t0) & (t < t0 + length), np.sin(np.pi * (t - t0) / length), 0.0)

    def run(r: np.ndarray) -> list:
        r = r + 0.02 * np.random.default_rng(3).standard_normal(r.shape)
        d = FaultDetector(joint_names=names, period=T, threshold=1.0, decoupled=False,
                          disturbance_input=np.ones((n, 1)))  # fmt: skip
        found = [d.step(tk, r[k], u[k], phi) for k, tk in enumerate(t)]
        return [x for x in found if x is not None]

    first = np.outer(bump(1.0, 0.1), [6.0, 4.0, 0.0, 0.0])
    second = np.outer(bump(1.2, 0.1), [3.0, 2.0, 1.0, 10.0])
    found = run(first + second)
    assert [(x.kind, x.joint_name) for x in found] == [("collision", "j1"), ("collision", "j3")]
    assert 1.2 < found[1].t < 1.24 and found[0].end_t is not None and found[0].end_t <= found[1].t
    tail = np.outer(bump(1.2, 0.1), [0.5, 0.8, 0.6, 2.0])  # the first's tail, over the arm
    assert [x.joint_name for x in run(first + tail)] == ["j1"]
    proximal = np.outer(bump(1.2, 0.1), [10.0, 3.0, 0.0, 0.0])  # a joint the first loads
    assert [x.joint_name for x in run(first + proximal)] == ["j1"]


def test_a_push_that_looked_like_a_payload_is_isolated_from_its_onset():
    """A push along the payload column (joints 1-3; a downward force on the forearm loads
    them as a mass at the tool would), then, 80 ms on, a residual on joint 4 the push does not
    load (what the identifier took of it for a payload, left over the arm): the detection
    leaves the column while young, a collision, isolated to joint 3 from its first 50 ms (it
    was isolated to joint 4, where the residual crossed at the departure); so is one found a
    collision when its mass fails to follow (it was isolated from its whole detection's
    peaks)."""
    T, n = 1e-3, 4
    names = [f"j{i}" for i in range(n)]
    t = np.arange(0, 2.0, T)
    u = 10.0 + 5.0 * np.sin(np.outer(t, [100.0, 130.0, 170.0, 210.0]))  # no gain fits r
    phi = np.array([1.0, 0.7, 0.4, 0.0])
    push = np.where((t >= 1.0) & (t < 1.2), np.sin(np.pi * (t - 1.0) / 0.2), 0.0)

    def found(left: float, blip: bool = False) -> list:
        r = np.outer(8.0 * push, phi)
        r[:, 3] += np.where((t >= 1.08) & (t < 1.25), left, 0.0)
        r[:, 3] += np.where((t >= 1.1) & (t < 1.102), 2.0 if blip else 0.0, 0.0)
        r += 0.02 * np.random.default_rng(3).standard_normal(r.shape)
        d = FaultDetector(joint_names=names, period=T, threshold=1.0, decoupled=False)
        steps = [d.step(tk, r[k], u[k], phi) for k, tk in enumerate(t)]
        return [x for x in steps if x is not None]

    (only,) = found(3.0)
    assert (only.kind, only.joint_name) == ("collision", "j2")
    assert 1.0 < only.t < 1.02 and 1.08 < only.details["classified"] < 1.2
    (pushed,) = found(0.0)  # no leftover: classified as the column's mass fails to follow
    assert (pushed.kind, pushed.joint_name) == ("collision", "j2")
    # a blip on joint 4 too short to leave the column: the push is a payload detection until
    # the identified mass fails to follow it (0.5 s on), and isolated from its onset too
    (blipped,) = found(0.0, blip=True)
    assert (blipped.kind, blipped.joint_name) == ("collision", "j2")
    assert blipped.details["classified"] > 1.5 and blipped.details["torque_peak"][3] > 1.5


def test_a_push_read_as_a_payload_is_isolated_against_the_estimate_it_opened_on():
    """A push along the payload column (joints 1-3) while the identifier, not held during a
    payload detection, moves d̂ on a disturbance column that reaches joint 4 only: r on joint 4
    is that response (1.5 thresholds, lagged as r is), which the push does not load. Given
    the estimate r was measured against, the detection is isolated to joint 3 and joint 4's
    torque peak is what is left of r against the estimate it opened on; without it, to
    joint 4."""
    T, n, lag = 1e-3, 4, 0.2
    names = [f"j{i}" for i in range(n)]
    t = np.arange(0, 2.0, T)
    u = 10.0 + 5.0 * np.sin(np.outer(t, [100.0, 130.0, 170.0, 210.0]))  # no gain fits r
    phi, b_d = np.array([1.0, 0.7, 0.4, 0.0]), np.array([[0.0], [0.0], [0.0], [1.0]])
    push = np.where((t >= 1.0) & (t < 1.2), np.sin(np.pi * (t - 1.0) / 0.2), 0.0)
    d_hat = -1.5 * np.clip((t - 1.01) / 0.02, 0, 1) * np.clip((1.25 - t) / 0.05, 0, 1)
    estimate = np.column_stack([np.zeros_like(t), d_hat])
    r = np.outer(8.0 * push, phi)
    lagged = 0.0
    for k, x in enumerate(-d_hat):  # r = lag(y − B_d d̂): joint 4's r is −d̂, lagged
        lagged += lag * (x - lagged)
        r[k, 3] += lagged
    r += 0.02 * np.random.default_rng(3).standard_normal(r.shape)

    def found(given: bool) -> Detection:
        d = FaultDetector(joint_names=names, period=T, threshold=1.0, decoupled=False,
                          residual_lag=lag, disturbance_input=b_d)  # fmt: skip
        steps = [
            d.step(tk, r[k], u[k], phi, 0.0, estimate=estimate[k] if given else None)
            for k, tk in enumerate(t)
        ]
        (only,) = [x for x in steps if x is not None]
        return only

    anchored, plain = found(True), found(False)
    for x in (anchored, plain):
        assert x.kind == "collision" and 1.0 < x.t < 1.02 and x.details["classified"] > 1.1
    assert anchored.joint_name == "j2" and plain.joint_name == "j3"
    assert anchored.details["torque_peak"][3] < 0.2 < 1.4 < plain.details["torque_peak"][3]
    assert anchored.details["torque_peak"][0] == pytest.approx(8.0, abs=0.1)


def test_a_crossing_after_a_refuted_payload_detection_is_its_pushs_tail():
    """A push along the payload column (joints 1-3) that clears, then 10 ms on a residual on
    joint 4 off the column: a payload detection's refractory does not take it as its tail (the
    identifier's columns do not explain it), a collision opens. When the identified mass has
    not followed the push (0.5 s on), the payload detection is refuted, a collision, and the
    later one is marked its tail; the fault report counts it as no false alarm (it keeps it,
    with ``tail_of``). A mass that follows leaves both as they were."""
    from smc_pin.sim.faults import fault_report

    T, n = 1e-3, 4
    names = [f"j{i}" for i in range(n)]
    t = np.arange(0, 2.0, T)
    u = 10.0 + 5.0 * np.sin(np.outer(t, [100.0, 130.0, 170.0, 210.0]))
    phi = np.array([1.0, 0.7, 0.4, 0.0])
    push = np.where((t >= 1.0) & (t < 1.1), np.sin(np.pi * (t - 1.0) / 0.1), 0.0)
    r = np.outer(6.0 * push, phi)
    r[:, 3] += np.where((t >= 1.115) & (t < 1.13), 2.0, 0.0)
    r += 0.02 * np.random.default_rng(3).standard_normal(r.shape)

    def found(mass) -> list[Detection]:
        d = FaultDetector(joint_names=names, period=T, threshold=1.0, decoupled=False)
        steps = [d.step(tk, r[k], u[k], phi, mass[k]) for k, tk in enumerate(t)]
        return [x for x in steps if x is not None]

    pushed, later = found(np.zeros_like(t))
    assert pushed.kind == "collision" and 1.0 < pushed.t < 1.02 and pushed.end_t < 1.115
    assert later.kind == "collision" and later.details["tail_of"] == pushed.t
    log = {"t": t, "tau_ext": np.zeros((len(t), n))}
    assert fault_report(None, [pushed, later], log, names)["false_alarms"] == 1
    grasp, after = found(np.where(t > 1.05, 6.0, 0.0))  # the mass followed: a payload
    assert grasp.kind == "payload" and "tail_of" not in after.details


def test_the_actuator_test_needs_the_torque_to_tell_a_gain_from_a_force():
    """r_j = (g − 1) u_j over 30 ms is a loss of gain when u_j varies over the window; when it
    hardly does, a constant force explains r_j as well and the test declines."""

    def classify(u):
        fit = ActuatorFit(1, 1.0)
        r = -0.1 * u + 0.01 * np.random.default_rng(4).standard_normal(len(u))
        fit.start(r[:1], u[:1])
        for k in range(1, len(u)):
            fit.add(r[k : k + 1], u[k : k + 1])
            if k == len(u) // 2 - 1:
                fit.snapshot_half()
        return fit.classify(np.array([1.0]), np.abs(r[-1:]))

    t = np.arange(30) * 1e-3
    found = classify(60.0 + 20.0 * np.sin(100.0 * t))
    assert found is not None and found[0] == 0 and found[1] == pytest.approx(0.9, abs=0.01)
    assert classify(60.0 + 0.5 * np.sin(100.0 * t)) is None


def test_a_loss_on_a_torque_that_hardly_varies_is_classified_over_the_whole_detection():
    """A wrist's torque that drifts from −2.6 to −1 N·m over a second: over each 30 ms window a
    loss of gain and a constant force explain r alike (the window test declines), over the
    whole detection the torque's change tells them apart: an actuator fault, classified while
    the detection lasts (``details["whole"]``), its gain within 10%. A constant force on the
    same torque is never taken for one."""
    T, names = 1e-3, ["j0", "j1"]
    beta = 1 - np.exp(-150 * T)
    t = np.arange(0, 3.5, T)
    # (no joint 1 loaded: a wrist alone; its floor is the noise)
    u0 = np.where(t < 2.0, -2.6, -2.6 + 1.6 * (t - 2.0))

    def run(extra):
        rng = np.random.default_rng(8)
        d = FaultDetector(joint_names=names, period=T, residual_lag=beta, relearn_after=None)
        x = np.zeros(2)
        for k, tk in enumerate(t):
            u = np.array([u0[k], 1.0])
            x = x + beta * (np.array([extra(tk, u0[k]), 0.0]) - x)
            d.step(tk, x + 0.05 * rng.standard_normal(2), u)
        return d

    lossy = run(lambda tk, u: -0.5 * u if tk >= 2.0 else 0.0)
    fault = lossy._last
    assert fault is not None and fault.kind == "actuator" and fault.joint == 0
    assert fault.details.get("whole") and 2.3 < fault.classified_t < 3.0, fault.classified_t
    assert fault.magnitude == pytest.approx(0.5, abs=0.05)
    pushed = run(lambda tk, u: 1.3 if tk >= 2.0 else 0.0)  # the same size, constant
    assert pushed._last is not None and pushed._last.kind == "collision"


def _accommodated(c_after):
    """A detector that classified joint 0's residual r_0 = −0.1 u_0 (g = 0.9) as an actuator
    fault, then saw r_0 = c_after u_0 for 0.25 s (as after the accommodation): what
    :meth:`FaultDetector.actuator_refit` returned, and the detection."""
    T, names = 1e-3, ["j0", "j1"]
    beta = 1 - np.exp(-150 * T)
    rng = np.random.default_rng(3)
    d = FaultDetector(joint_names=names, period=T, residual_lag=beta)
    x, share, refits, fault = np.zeros(2), 0.0, [], None
    for tk in np.arange(0, 2.5, T):
        u = np.array([60.0 + 5.0 * np.sin(3.0 * tk), 5.0])
        active = d.active
        if tk >= 2.0:
            share = c_after if active is not None and active.kind == "actuator" else -0.1
        x = x + beta * (np.array([share, 0.0]) * u - x)
        d.step(tk, x + 0.02 * rng.standard_normal(2), u)
        if active is not None and active.kind == "actuator":
            fault = active
            refits.append(d.actuator_refit())
    assert fault is not None and fault.magnitude == pytest.approx(0.9, abs=0.02)
    return [g for g in refits if g is not None], fault


def test_an_actuator_fault_whose_loss_comes_back_is_refuted():
    """On a joint whose torque hardly varies (gravity on a shoulder), a contact's residual is
    (g − 1) u over a short window, as a loss of gain's is: classified an actuator fault. Its
    accommodation then leaves the opposite residual (what was missing came back): refuted, a
    collision; a loss that stays (a residual smaller, of the same sign) is refined."""
    refits, d = _accommodated(+0.1)  # the contact over: u/g acts in full, r = (1/g − 1) u
    assert refits == [] and d.details.get("refuted")
    refits, d = _accommodated(-0.02)  # the loss a little larger than identified
    assert not d.details.get("refuted") and refits
    assert refits[0] == pytest.approx(0.98, abs=0.01)


@pytest.mark.slow  # two 3.5 s UR5 runs
def test_a_collision_is_not_taken_for_a_payload_while_it_lasts():
    """A 40 N push down near the tool looks like a payload (it opens as one and becomes a
    collision 0.1 s later); held through it, the fed m̂_p stays what it was before."""
    push = "[{kind: collision, t: 3.0, duration: 0.1, frame: wrist_1_link, point: [0.1, 0, 0], force: [0, 0, -40]}]"  # noqa: E501

    def fed_mass(hold):
        setup = load_setup(UR5_FAULTS, ["sim.duration=3.5", f"plant.faults={push}",
                                        f"detection.hold_on_collision={hold}"])  # fmt: skip
        result, s = run(setup)
        t, m = result.log["t"], result.log["p_fb"][:, 0]
        (d,) = [x for x in s["faults"]["detections"] if x["kind"] == "collision"]
        before = m[np.searchsorted(t, 2.97)]
        return before, m[(t > d["t"] + 0.12) & (t < 3.3)], d

    before, during, d = fed_mass("true")
    assert 3.0 < d["t"] < 3.03 and d["joint_name"] == "wrist_1_joint"
    assert np.abs(during - before).max() < 0.05  # kg
    before, during, _ = fed_mass("false")
    assert np.abs(during - before).max() > 0.5  # the push taken for a heavier payload


@pytest.mark.slow  # a 7 s two-link run
def test_an_accommodation_undone_stays_undone():
    """On the two-link (its model 10% wrong) a loss of joint 1 looks like an actuator fault,
    is accommodated, and the residual grows: undone, never redone (the gain once compounded
    its undoing every sample and reached 89)."""
    fault = '[{"kind": "actuator", "t": 5.0, "joint": "joint1", "gain": 0.5}]'
    setup = load_setup(REPO / "configs" / "two_link.yaml",
                       ["sim.duration=7", f"plant.faults={fault}"])  # fmt: skip
    _, s = run(setup)
    gains = setup.controller.actuator_gains
    assert gains is None or np.all((gains >= 0.1) & (gains <= 1.0))
    assert not s["diverged"]


def _noisy_contact_run(config, seed, duration, contact, payload_mass=None):
    """A Monte Carlo draw of scripts/fault_monte_carlo.py replayed: ``configs/<config>.yaml``
    with detection, 1e-5 rad encoder noise (``seed``), the contact and, when given, m_p(t)."""
    overrides = [f"sim.duration={duration}", "detection.enabled=true", "sensor.noise_std=1e-5",
                 f"sensor.seed={seed}", f"plant.faults=[{json.dumps(contact)}]"]  # fmt: skip
    if payload_mass is not None:
        overrides.append(f"plant.payload_mass={payload_mass}")
    setup = load_setup(REPO / "configs" / f"{config}.yaml", overrides)
    result, s = run(setup)
    return setup, result, s


@pytest.mark.slow  # a 4.5 s UR5 run
def test_a_contact_on_the_shoulder_is_not_left_an_actuator_fault():
    """A 15 N, 80 ms contact on the forearm loads the shoulder, whose torque gravity holds
    nearly constant: over 30 ms its residual fits (g − 1) u as well as a constant. It was
    classified an actuator fault, accommodated, refined back to a gain of 1.0 and left so (the
    contact unmatched, a false alarm); the detection is the collision, every gain 1."""
    contact = {"kind": "collision", "t": 3.9192, "duration": 0.0793, "frame": "forearm_link",
               "force": [-12.466, 8.334, 3.452], "point": [-0.0337, -0.0264, 0.0289]}  # fmt: skip
    setup, _, s = _noisy_contact_run("ur5", 3062, 4.5, contact)
    (event,) = s["faults"]["events"]
    assert event["detected_kind"] == "collision", s["faults"]["detections"]
    assert event["detected_joint"] == "shoulder_lift_joint" and event["delay"] < 0.03
    assert s["faults"]["false_alarms"] == 0
    gains = setup.controller.actuator_gains
    assert gains is None or np.all(gains == 1.0)


@pytest.mark.slow  # a 7.3 s UR5 run
def test_a_contact_just_after_a_grasp_leaves_the_grasp_a_payload():
    """A payload step of 0.8 kg at 6.5 s, then 0.2 s later a 32 N contact on the wrist whose
    detection clears and re-opens as its force falls. The estimate is held across those
    re-openings (it was released in between, took the contact in, and the grasp read 0.03 kg:
    a false collision at 6.51 s); the grasp is a payload change of about 0.7 kg."""
    contact = {"kind": "collision", "t": 6.7159, "duration": 0.1158, "frame": "wrist_2_link",
               "force": [-19.315, 0.825, 25.021], "point": [0.0223, -0.0477, 0.008]}  # fmt: skip
    _, _, s = _noisy_contact_run("ur5", 3040, 7.3, contact, UR5_GRASP)
    found = s["faults"]["detections"]
    assert [d["kind"] for d in found] == ["payload", "collision"], found
    assert 6.5 < found[0]["t"] < 6.52 and found[0]["magnitude"] == pytest.approx(0.7, abs=0.15)
    assert s["faults"]["events"][0]["delay"] < 0.03 and s["faults"]["false_alarms"] == 0


@pytest.mark.slow  # a 7 s UR5 run
def test_a_contact_while_the_grasps_detection_is_young_is_its_own_collision():
    """A payload step of 0.8 kg at 6.5 s, a 26 N contact on the tool 59 ms later, while the
    grasp's detection is open: the residual along the payload column had risen as a step's
    and fallen back (the identifier taking the grasp) when it left the column. That departure
    was taken for a push that had looked like a payload: the grasp a false collision, the
    contact missed. Now the grasp stays a payload change and the contact is detected."""
    contact = {"kind": "collision", "t": 6.5591, "duration": 0.0735, "frame": "tool0",
               "force": [-7.519, 19.238, 15.548], "point": [0.0015, -0.0009, 0.0486]}  # fmt: skip
    _, _, s = _noisy_contact_run("ur5", 9003, 7.0, contact, UR5_GRASP)
    found = s["faults"]["detections"]
    assert [d["kind"] for d in found] == ["payload", "collision"], found
    assert 6.5 < found[0]["t"] < 6.52 and found[0]["magnitude"] > 0.3
    (event,) = s["faults"]["events"]
    assert event["delay"] is not None and event["delay"] < 0.03, event
    assert event["detected_joint"] == "wrist_2_joint" and s["faults"]["false_alarms"] == 0


@pytest.mark.slow  # an 8 s Panda run
def test_an_accommodation_that_makes_its_joint_ring_is_undone():
    """A 34 N, 68 ms contact on the flange is taken for joint 6 delivering 31% of its torque.
    Accommodated, the healthy joint is driven 3.3 times too hard and rings (the residual
    compensation's loop through it has gain 2.3): its residual grows and no gain explains it.
    Undone at the first refinement, 0.2 s later (it once rang for 2 s, 0.18 rad off, until the
    residual's share happened to refute it); the arm tracks again."""
    contact = {"kind": "collision", "t": 6.1984, "duration": 0.0676, "frame": "panda_link8",
               "force": [-32.951, -9.325, 4.618], "point": [0.0014, 0.0093, 0.0442]}  # fmt: skip
    grasp = "1 + 0.3*exp(-0.5*t) + 0.8*step(t - 6.5)"
    setup, result, s = _noisy_contact_run("panda", 3094, 8, contact, grasp)
    (d,) = [x for x in s["faults"]["detections"] if x["kind"] != "payload"]
    assert d["kind"] == "collision" and 6.2 < d["t"] < 6.23 and d["end_t"] < 7.0
    t, log = result.log["t"], result.log
    assert np.abs(log["q"] - log["q_ref"])[t > 7.0].max() < 0.01  # rad
    assert np.all(np.asarray(setup.controller.actuator_gains) == 1.0)


@pytest.mark.slow  # a full 10 s UR5 run
def test_the_shipped_fault_config_detects_each_fault():
    setup = load_setup(UR5_FAULTS)
    result, s = run(setup)
    faults = s["faults"]
    assert not s["diverged"] and faults["false_alarms"] == 0
    kinds = [(e["kind"], e["detected_kind"]) for e in faults["events"]]
    assert kinds == [("collision", "collision"), ("actuator", "actuator"), ("sensor", "sensor")]
    names = setup.robot.joint_names
    collision = faults["events"][0]
    assert collision["loaded_joint"] == "wrist_1_joint"  # 10 cm off the wrist's axis
    # isolated to the loaded joint or the next one out: the residual's ghost on the wrist
    # beyond (measured: docs/howto/faults.md) is the known limit of the most-distal rule
    offset = names.index(collision["detected_joint"]) - names.index(collision["loaded_joint"])
    assert offset in (0, 1), collision
    assert [e["detected_joint"] for e in faults["events"][1:]] == ["elbow_joint", "wrist_1_joint"]
    collision, actuator, sensor = faults["events"]
    assert collision["delay"] <= 0.03
    assert actuator["delay"] <= 0.2 and actuator["magnitude_estimate"] == pytest.approx(
        0.5, rel=0.1
    )
    assert sensor["magnitude_estimate"] == 5 and sensor["detected_mode"] == "non-finite"
    assert "detected_mode" not in collision and "detected_mode" not in actuator
    # the summary's line says what the sensor's magnitude counts
    from smc_pin.apps.results import format_summary

    assert "-> sensor (non-finite) at 8.000 s on wrist_1_joint (5)" in format_summary(s)
    # the true external torque is logged; after the accommodation the elbow tracks again
    assert np.abs(result.log["tau_ext"]).max() > 1.0
    t, e = result.log["t"], np.abs(result.log["q"] - result.log["q_ref"])
    before, after = e[(t >= 2) & (t < 3)].max(), e[(t >= 6) & (t < 8)].max()
    assert after <= 5 * before


@pytest.mark.slow  # a full 10 s UR5 run
def test_the_stop_reaction_ends_the_run_with_its_results(tmp_path):
    from smc_pin.apps.run import run_config_file

    overrides = ["detection.reaction.collision=stop", "plant.faults[0].force=[0, 40, 0]"]
    done = run_config_file(UR5_FAULTS, tmp_path / "out", overrides,
                           progress=False, echo=lambda s: None)  # fmt: skip
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert s["stopped"] and 3.0 < s["sim_time_s"] < 3.1 and done.summary["stopped"]
    assert (tmp_path / "out" / "log.npz").is_file()
    # the faults due after the stop were never injected: not reported missed (they were)
    events = s["faults"]["events"]
    assert [e.get("after_end", False) for e in events] == [False, True, True]
    assert not any("was not detected" in w for w in s["warnings"]), s["warnings"]
    from smc_pin.apps.results import format_summary

    assert "1 injected (2 more due after the run's end), 1 detected" in format_summary(s)


@pytest.mark.slow  # a 4 s UR5 run
def test_the_compliant_reaction_compensates_gravity_and_payload_only():
    """After a collision with ``reaction.collision: compliant``, every torque is G(q, m̂_p) at the
    measured q and the fed payload mass (no tracking, no d̂): the arm yields. This contact (down,
    near the tool) opens as a payload change and is found a collision later (measured: 83 ms):
    the reaction applies then (before, a detection classified a collision after its opening got
    no reaction at all)."""
    contact = ("[{kind: collision, t: 3.0, duration: 0.1, frame: wrist_1_link, "
               "point: [0.1, 0, 0], force: [0, 0, -40]}]")  # fmt: skip
    setup = load_setup(UR5_FAULTS, ["detection.reaction.collision=compliant", "sim.duration=4",
                                    f"plant.faults={contact}"])  # fmt: skip
    result, s = run(setup)
    oc, log = setup.controller, result.log
    (d,) = [d for d in oc.detections if d.kind == "collision"]
    assert oc.mode == "compliant" and 3.0 < d.t < 3.03
    t = log["t"]
    model = oc.controller.model

    def gravity_only(k: int) -> bool:
        # the mass fed at k: the log holds each sample's starting state, and the momentum
        # identifier steps before the control, so sample k used what k + 1 starts from
        expected = model.gravity(log["q_meas"][k], float(log["p_fb"][k + 1][0]))
        return bool(np.allclose(log["u"][k], expected, rtol=0.0, atol=1e-9))

    after = np.flatnonzero(t >= d.t)
    first = next(k for k in after if gravity_only(k))
    assert t[first] - d.t <= 0.1, (t[first], d.t)
    assert all(gravity_only(k) for k in range(first, len(t) - 1))
    before = np.flatnonzero(t < d.t - 0.01)[-1]  # tracking before it: not gravity alone
    gravity = model.gravity(log["q_meas"][before], float(log["p_fb"][before + 1][0]))
    assert np.abs(log["u"][before] - gravity).max() > 0.1


BAD_FAULTS = [
    ("{kind: actuator, t: 1, joint: elbow}",
     r"plant\.faults\[0\]\.joint: .*no joint 'elbow'.*Did you mean: elbow_joint"),
    ("{kind: collision, t: 1, duration: 0.1, frame: nowhere, force: [1, 0, 0]}",
     r"plant\.faults\[0\]\.frame: .*no frame 'nowhere'"),
    ("{kind: sensor, t: 20, joint: elbow_joint}",
     r"plant\.faults\[0\]\.t: 20 s is not before sim\.duration"),
    ("{kind: sensor, t: 1, joint: elbow_joint, mode: stuck}",
     r"plant\.faults\[0\]\.mode: Input should be 'nan', 'freeze' or 'offset'"),
]  # fmt: skip


@pytest.mark.parametrize(("fault", "words"), BAD_FAULTS)
def test_bad_faults_name_their_key(fault, words):
    with pytest.raises(ConfigError, match=words):
        load_setup(UR5_FAULTS, [f"plant.faults=[{fault}]"])


def test_a_reversals_dry_friction_is_no_fault_but_a_contact_beyond_it_is():
    from smc_pin.control.stiction import StictionAllowance

    beta = 1.0 - np.exp(-150 * 1e-3)
    s = StictionAllowance(np.array([3.0, 1.0]), band=0.1, residual_lag=beta)
    r = np.array([2.0, -0.5])
    assert s.step(np.array([0.5, -0.4]), r) is r  # both joints fast: r as it is
    np.testing.assert_array_equal(s.step(np.array([0.05, -0.4]), r), [0.0, -0.5])
    np.testing.assert_array_equal(s.step(np.array([0.05, 0.0]), np.array([4.0, -1.5])), [1.0, -0.5])
    # out of the band, the allowance decays as the residual's lag does
    out = s.step(np.array([0.5, 0.5]), np.array([3.0, 1.0]))
    np.testing.assert_allclose(s.allowance, (1.0 - beta) * np.array([3.0, 1.0]))
    np.testing.assert_allclose(out, np.array([3.0, 1.0]) * beta)
    for _ in range(200):
        s.step(np.array([0.5, 0.5]), r)
    assert s.step(np.array([0.5, 0.5]), r) is r  # decayed: gone
    with pytest.raises(ValueError, match="band"):
        StictionAllowance(np.ones(2), band=0.0, residual_lag=beta)


def test_the_mujoco_arms_reversals_are_no_collisions():
    """The calibrated ur5_mujoco: MuJoCo's dry friction sticks at each reversal, which the
    model's smooth F_c tanh(v / v_s) does not; with the stiction band the fault-free run has no
    false alarm, without it one at several reversals; nor with encoder noise."""

    def false_alarms(*overrides):
        _, summary = run(
            load_setup(REPO / "configs" / "ur5_mujoco.yaml", ["viz.html=false", *overrides])
        )
        return summary["faults"]["false_alarms"]

    assert false_alarms() == 0
    assert false_alarms("detection.stiction_band=null") >= 3
    # with encoder noise: the elbow's reversal at 2.86 s, where w of the allowed r (the
    # elbow's share of r's coupled noise removed, the shoulder's kept) crossed on shoulder_lift
    noisy = ["sensor.noise_std=1e-5", "sensor.seed=13003", "sim.duration=3.2"]
    assert false_alarms(*noisy) == 0


def test_the_joints_that_explain_the_decoupled_residual_isolate_a_contact(rng):
    robot = load_setup(PANDA, ["sim.duration=0.01"]).robot
    # thresholds on w as the Panda's sweep learnt them (N·m)
    threshold = np.array([4.12, 3.54, 3.87, 2.12, 0.13, 0.6, 0.25])

    def decoupling(q1: float) -> np.ndarray:
        q = pin.neutral(robot.model)
        q[1] = q1
        H = robot.mass_matrix(q, 0.0)
        return np.diag(H)[:, None] * np.linalg.inv(H)

    # contacts on the first four links that r, its thresholds 2.4-3.5 N·m there, does not see
    # and that w sees (it crosses on some joint: a detection opened); a pitch joint's torque is
    # at times explained by the one before it (joints 2 and 4 are parallel): 95-99% on joint 4
    for q1 in (-0.6, -0.3, 0.05):
        m = decoupling(q1)
        for k in range(4):
            found = []
            for _ in range(100):
                tau = np.zeros(robot.nv)
                tau[: k + 1] = rng.uniform(-0.3, 0.3, k + 1)
                tau[k] = rng.choice([-1.0, 1.0]) * rng.uniform(1.5, 3.0)  # N·m on its own joint
                w = m @ tau + rng.uniform(-0.05, 0.05, robot.nv) * threshold  # a fifth of the floor
                if np.max(np.abs(w) / threshold) > 1.0:
                    found.append(explaining_joint(w, m, threshold, 0.25) == k)
            assert len(found) >= 50 and np.mean(found) >= (0.9 if k == 3 else 1.0)
    # near the shoulder's singular posture (joints 1 and 3 aligned) H⁻¹ spreads a torque on the
    # first joint alone over the arm: w on joints 5 and 7 is a larger share of their thresholds
    # than on joint 1, so the most distal crossing is no isolation
    m = decoupling(0.05)
    w = m @ np.eye(robot.nv)[0]
    share = np.abs(w) / threshold
    assert np.flatnonzero(share >= share[0])[-1] >= 4
    assert explaining_joint(w, m, threshold, 0.25) == 0


def test_a_contact_only_w_sees_is_isolated_to_its_joint():
    # seed 81 of the Panda's sweep set: 40 N on panda_link1, near the axis of joint 1 (0.066 N·m
    # on it, against its 3.2 N·m threshold on r), near the shoulder's singular posture, where
    # w = diag(H) H⁻¹ r amplifies a torque on joint 1 alone 35 times. r crosses nowhere; w
    # crosses, and was isolated to r's largest share (panda_joint7), not to joint 1
    fault = {"kind": "collision", "t": 4.2698, "duration": 0.1868, "frame": "panda_link1",
             "force": [1.2305, 0.0448, 1.3404], "magnitude": 40.52,
             "point": [-0.0403, -0.0222, -0.0455]}  # fmt: skip
    overrides = ["detection.enabled=true", "sensor.noise_std=1e-5", "sensor.seed=81",
                 "sim.duration=4.6", f"plant.faults=[{json.dumps(fault)}]"]  # fmt: skip
    setup = load_setup(PANDA, overrides)
    _, summary = run(setup)
    (event,) = summary["faults"]["events"]
    assert event["loaded_joint"] is None  # no joint's true torque reaches its threshold on r
    assert event["detected_kind"] == "collision" and event["detected_joint"] == "panda_joint1"
    assert summary["faults"]["false_alarms"] == 0


def test_a_collision_is_judged_against_the_thresholds_in_force_at_its_onset():
    """Thresholds learnt again mid-run (raised on the wrist): a contact before the relearning is
    judged against the first thresholds, one after against the raised ones, not both against
    the run's last."""
    from smc_pin.apps.run_checks import threshold_schedule
    from smc_pin.sim.faults import fault_report

    robot = load_robot(REPO / "urdf" / "two_link.urdf", payload_frame="tip")
    contacts = [
        CollisionFault(t=t0, duration=0.1, frame="link2", force=(0.0, 0.0, 1.0)) for t0 in (1, 5)
    ]
    faults = FaultInjector(contacts, robot)
    t = np.arange(0.0, 6.0, 1e-3)
    tau = np.zeros((len(t), 2))
    for f in contacts:  # the same true torque in both contacts: 2 N·m and 0.5 N·m at its peak
        tau[(t >= f.t) & (t < f.t + f.duration)] = [2.0, 0.5]
    log = {"t": t, "tau_ext": tau}
    relearnt = [{"t": 3.0, "until": 4.0, "threshold": [1.0, 0.3],
                 "threshold_after": [1.0, 0.8]}]  # fmt: skip
    schedule = threshold_schedule(relearnt)
    names = robot.joint_names
    report = fault_report(faults, [], log, names, [1.0, 0.8], schedule)
    assert [e["loaded_joint"] for e in report["events"]] == [names[1], names[0]]
    # a relearning the run ended in: the thresholds before it judge throughout
    unfinished = threshold_schedule([{k: v for k, v in relearnt[0].items()
                                      if k != "threshold_after"}])  # fmt: skip
    report = fault_report(faults, [], log, names, None, unfinished)
    assert [e["loaded_joint"] for e in report["events"]] == [names[1], names[1]]
    assert threshold_schedule([]) == []


def test_a_fault_detected_as_another_kind_is_detected_and_misclassified_not_a_false_alarm():
    """An actuator's loss on joint 1 detected at once but classified a collision: the event is
    detected (``detected_kind`` says as what), not missed with a false alarm beside it; a
    detection of its own kind is preferred; one on another joint is the fault's only within
    0.2 s of its onset, else a false alarm."""
    from smc_pin.control.events import Detection
    from smc_pin.sim.faults import fault_report

    robot = load_robot(REPO / "urdf" / "two_link.urdf", payload_frame="tip")
    names = robot.joint_names
    faults = FaultInjector([ActuatorFault(t=5.0, joint=0, gain=0.5)], robot)
    t = np.arange(0.0, 6.0, 1e-3)
    log = {"t": t, "tau_ext": np.zeros((len(t), 2))}

    def hit(when, kind, joint):
        return Detection(t=when, kind=kind, joint=joint, joint_name=names[joint], magnitude=1.0)

    report = fault_report(faults, [hit(5.017, "collision", 0)], log, names)
    (event,) = report["events"]
    assert (event["detected_kind"], event["detected_joint"]) == ("collision", names[0])
    assert event["delay"] == pytest.approx(0.017) and report["false_alarms"] == 0
    report = fault_report(faults, [hit(5.01, "collision", 0), hit(5.2, "actuator", 0)], log, names)
    assert report["events"][0]["detected_kind"] == "actuator" and report["false_alarms"] == 1
    # on another joint: the fault's within 0.2 s of its onset (its response crossed there
    # first), misisolated as well; later, a false alarm
    report = fault_report(faults, [hit(5.017, "collision", 1)], log, names)
    (event,) = report["events"]
    assert (event["detected_kind"], event["detected_joint"]) == ("collision", names[1])
    assert report["false_alarms"] == 0
    report = fault_report(faults, [hit(5.3, "collision", 1)], log, names)
    assert report["events"][0]["detected_t"] is None and report["false_alarms"] == 1


def test_two_actuators_failing_at_once_each_take_their_own_detection():
    """Two losses at the same sample, the second joint's detection first in the list: each
    fault is matched to the detection on its own joint, not to the first of its kind; a lone
    fault isolated to the wrong joint is still matched (detected, ``detected_joint`` says
    where)."""
    from smc_pin.control.events import Detection
    from smc_pin.sim.faults import fault_report

    robot = load_robot(REPO / "urdf" / "two_link.urdf", payload_frame="tip")
    names = robot.joint_names
    both = FaultInjector([ActuatorFault(t=5.0, joint=j, gain=0.5) for j in (0, 1)], robot)
    t = np.arange(0.0, 6.0, 1e-3)
    log = {"t": t, "tau_ext": np.zeros((len(t), 2))}

    def hit(when, joint):
        return Detection(t=when, kind="actuator", joint=joint, joint_name=names[joint],
                         magnitude=0.5)  # fmt: skip

    report = fault_report(both, [hit(5.01, 1), hit(5.02, 0)], log, names)
    assert [e["detected_joint"] for e in report["events"]] == [names[0], names[1]]
    assert [e["delay"] for e in report["events"]] == pytest.approx([0.02, 0.01])
    alone = FaultInjector([ActuatorFault(t=5.0, joint=0, gain=0.5)], robot)
    report = fault_report(alone, [hit(5.01, 1)], log, names)
    assert report["events"][0]["detected_joint"] == names[1] and report["false_alarms"] == 0


def test_a_detection_after_the_next_contacts_onset_is_that_contacts():
    """Two contacts 0.3 s apart, the first missed (it loads nothing above the floor): the
    detection 15 ms after the second's onset is the second's, not the first's with a 315 ms
    delay (it was within 0.5 s of the first's end); while the first lasts, a detection is
    still its own."""
    from smc_pin.control.events import Detection
    from smc_pin.sim.faults import fault_report

    robot = load_robot(REPO / "urdf" / "two_link.urdf", payload_frame="tip")
    names = robot.joint_names
    t = np.arange(0.0, 6.0, 1e-3)
    log = {"t": t, "tau_ext": np.zeros((len(t), 2))}

    def report(second_t: float, when: float = 5.315) -> list:
        hit = Detection(t=when, kind="collision", joint=1, joint_name=names[1], magnitude=3.0)
        contacts = [CollisionFault(t=t0, duration=0.1, frame="link2", force=(0.0, 0.0, 5.0))
                    for t0 in (5.0, second_t)]  # fmt: skip
        return fault_report(FaultInjector(contacts, robot), [hit], log, names)["events"]

    assert [e["detected_t"] for e in report(5.3)] == [None, 5.315]
    assert [e["detected_t"] for e in report(5.05, 5.07)] == [5.07, None]  # overlapping


@pytest.mark.slow  # a full 10 s UR5 run
def test_on_detection_is_called_again_when_a_detection_changes_kind():
    """A user's callback sees each detection when it opens and again when its kind changes:
    the contact of ur5_faults.yaml opens as a payload change and is found a collision, the
    elbow's loss opens as a collision and is found an actuator fault (before: one call each,
    with the kind at opening, so a loop reacting to collisions in its callback missed both)."""
    setup = load_setup(UR5_FAULTS, ["viz.html=false"])
    calls: list[tuple[int, str]] = []
    setup.controller.on_detection = lambda d: calls.append((id(d), d.kind))
    run(setup)
    kinds: dict[int, list[str]] = {}
    for key, kind in calls:
        kinds.setdefault(key, []).append(kind)
    seen = [kinds[id(d)] for d in setup.controller.detections]
    assert seen == [["payload", "collision"], ["collision", "actuator"], ["sensor"]], seen


@pytest.mark.slow  # two 7 s Kinova runs
def test_an_accommodated_joint_is_left_out_of_the_identifier_while_its_gain_is_refined():
    """The Kinova's joint 2 delivering half its torque from 5 s. The first gain identified (from
    30 ms of a lagging residual) is 0.72; eq. (32) solved each sample took the rest of the loss
    for a payload and a disturbance (m̂_p 0.97 kg for 0.82, d̂ off by 0.26 N·m), spread it over
    every joint and hid it from the residual the refinements read: the wrist 0.12 rad off, the
    gain 0.51 only after 3 s (30x the fault-free error after 6 s). Now the joint's balance is left
    out while the gain is refined, and back once it is settled."""
    fault = {"kind": "actuator", "t": 5.0, "joint": "j2s6s200_joint_2", "gain": 0.5}
    runs = {}
    for name, faults in (("clean", []), ("fault", [fault])):
        setup = load_setup(KINOVA, ["sim.duration=7", f"plant.faults={json.dumps(faults)}"])
        result, s = run(setup)
        runs[name] = (setup, result, s)
    setup, result, s = runs["fault"]
    (d,) = [x for x in setup.controller.detections if x.kind != "payload"]
    assert d.kind == "actuator" and d.joint == 1 and d.t - 5.0 < 0.2
    assert d.magnitude == pytest.approx(0.5, rel=0.05)
    assert 5.0 < d.details["distrusted"] < 5.1
    assert setup.controller.identifier.rows is None  # trusted again, the gain settled
    t, log = result.log["t"], result.log
    clean = runs["clean"][1].log
    window = (t >= 5.3) & (t < 6.0)  # the identifier does not take the loss in
    assert np.abs(log["p_hat"][window] - clean["p_hat"][window]).max() < 0.1
    e = np.abs(log["q"] - log["q_ref"])[t >= 6.0].max()
    e_clean = np.abs(clean["q"] - clean["q_ref"])[t >= 6.0].max()
    assert e <= 5 * e_clean, (e, e_clean)


@pytest.mark.slow  # two 5 s UR5 runs
def test_the_compliant_reactions_damping_brings_the_arm_to_rest():
    """``detection.compliant_damping``: compliant is G(q, m̂_p) − D q̇ (q̇ the observer's x̂2 the
    controller uses). Without it the UR5 coasts after this contact and its plant's d(t) pushes it
    on (measured over a 6 s run: 3.1 rad of travel, still at 1.6 rad/s at the end); with 5
    N·m·s/rad 0.31 rad, at 0.15 rad/s (d/D)."""
    contact = ("[{kind: collision, t: 3.0, duration: 0.1, frame: wrist_1_link, "
               "point: [0.1, 0, 0], force: [0, 0, -40]}]")  # fmt: skip
    travel = {}
    for damping in (0.0, 5.0):
        setup = load_setup(UR5_FAULTS, [
            "detection.reaction.collision=compliant", "sim.duration=5",
            f"plant.faults={contact}", f"detection.compliant_damping={damping}",
        ])  # fmt: skip
        result, _ = run(setup)
        oc, log = setup.controller, result.log
        (d,) = [d for d in oc.detections if d.kind == "collision"]
        t, model = log["t"], oc.controller.model
        after = np.flatnonzero(t >= d.t + 0.2)
        for k in after[:-1]:  # the fed mass of sample k is the one k + 1 starts from
            gravity = model.gravity(log["q_meas"][k], float(log["p_fb"][k + 1][0]))
            expected = gravity - damping * log["dq_hat"][k]
            assert np.allclose(log["u"][k], expected, rtol=0.0, atol=1e-9), t[k]
        travel[damping] = np.abs(log["q"][-1] - log["q"][after[0]]).max()
    assert travel[5.0] < 0.25 * travel[0.0], travel


def test_compliant_damping_names_its_key():
    with pytest.raises(ConfigError, match=r"detection\.compliant_damping: expected a scalar or 6"):
        load_setup(UR5_FAULTS, ["detection.compliant_damping=[1, 2]"])
    with pytest.raises(ConfigError, match=r"compliant_damping"):
        load_setup(UR5_FAULTS, ["detection.compliant_damping=-1"])


@pytest.mark.slow  # a 7 s Kinova run
def test_a_joint_lagging_beside_an_accommodated_loss_is_not_taken_for_locked():
    """The Kinova's joint 4 at 30% from 5 s, with encoder noise: joint 5 beside it lagged, still
    while its reference moved, its residual over its threshold, and was taken for locked at
    5.129 s (released 13 ms later); the lock withdrew joint 4's detection and the thresholds
    learnt again with the loss in them: it was never accommodated (17x became 413x the
    fault-free tracking). While a loss of gain is accommodated, no other joint is taken for
    locked."""
    fault = {"kind": "actuator", "t": 5.0, "joint": "j2s6s200_joint_4", "gain": 0.3}
    setup = load_setup(KINOVA, ["sim.duration=7", "sensor.noise_std=1e-5", "sensor.seed=1",
                                f"plant.faults={json.dumps([fault])}"])  # fmt: skip
    result, s = run(setup)
    found = [d for d in setup.controller.detections if d.kind != "payload"]
    assert [(d.kind, d.joint) for d in found] == [("actuator", 3)], found
    assert found[0].magnitude == pytest.approx(0.3, rel=0.05)
    assert not s["diverged"] and s["faults"]["false_alarms"] == 0


def test_the_residual_on_eq32_sees_a_contact_on_a_light_joint_with_friction():
    """On eq. (32)'s regression the residual takes the friction at the observer's x̂1', not at
    x̂2: under a contact x̂2 lags q̇, and the Kinova's last joint (light, 0.3 N·m·s/rad of
    friction) had a residual peak of 0.1 of the true torque's there (the contact isolated to
    joint 5); the observer's rate x̂1' is the one its Euler step takes."""
    fault = {
        "kind": "collision", "t": 3.0, "duration": 0.0621, "frame": "j2s6s200_link_6",
        "force": [5.46, 18.99, -14.91], "point": [0.0205, 0.0047, -0.0112],
    }  # fmt: skip
    setup = load_setup(
        REPO / "configs" / "kinova.yaml",
        ["sim.duration=3.3", f"plant.faults=[{json.dumps(fault)}]"],
    )
    result, summary = run(setup)
    t, log = result.log["t"], result.log
    window = (t >= 3.0) & (t <= 3.0 + fault["duration"])
    peak_r = np.abs(log["residual"][window, 5]).max()
    peak_tau = np.abs(log["tau_ext"][window, 5]).max()
    assert peak_tau > 0.2  # N·m: the contact loads the last joint (0.30)
    # a 62 ms half-sine through the residual's lag: 0.61–0.68 of it on every joint (the last
    # joint's was 0.10 with the friction at x̂2)
    assert peak_r > 0.5 * peak_tau
    event = summary["faults"]["events"][0]
    assert event["detected_kind"] == "collision"
    assert event["detected_joint"] == event["loaded_joint"] == "j2s6s200_joint_6"
    observer = setup.closed_loop().controller.observer
    x_before = observer.x_hat.copy()
    observer.step(observer.q_hat + 1e-3, np.zeros(6), 1e-3)
    np.testing.assert_allclose(observer.rate[0], (observer.x_hat[0] - x_before[0]) / 1e-3)


def test_a_push_along_the_payload_column_is_a_collision_when_the_mass_moved_less_than_it():
    """A residual along the payload column is a payload change only if the identified mass
    has moved the way, and by at least half, of what the residual's peak along the column
    implied: a grasp's residual is the mass not yet identified; a push's is its force, which a
    wobbling identified mass (the two-link's, ±0.5 kg) does not follow. A 2 kg push with m̂
    moving 0.3 kg was a payload change of 0.3 kg."""
    T, names = 1e-3, ["a", "b", "c"]
    t = np.arange(0.0, 3.5, T)
    phi = np.array([1.0, 0.7, 0.3])
    u = np.ones(3)

    def detect(along, m_hat):
        d = FaultDetector(joint_names=names, period=T, threshold=0.1)
        for k, tk in enumerate(t):
            d.step(tk, along[k] * phi, u, phi, float(m_hat[k]))
        return d.reclassified, [x for x in [d._last] if x is not None]

    after = t >= 2.0
    bump = np.where(after & (t < 2.1), np.sin(np.pi * (t - 2.0) / 0.1), 0.0)
    # the identified mass moves after the opening, not by the push's 2 kg
    wobble = np.clip((t - 2.05) / 0.25, 0.0, 1.0) * 0.3
    found, last = detect(2.0 * bump, wobble)
    assert [d.kind for d in last] == ["collision"] and found == last
    assert last[0].details["residual_mass"] == pytest.approx(2.0, rel=0.01)
    # a grasp of 0.8 kg: the residual is what the identifier has not taken yet
    taken = np.where(after, 0.8 * (1.0 - np.exp(-(t - 2.0) / 0.1)), 0.0)
    found, last = detect(np.where(after, 0.8, 0.0) - taken, taken)
    assert found == [] and [d.kind for d in last] == ["payload"]
    assert last[0].magnitude == pytest.approx(0.8, abs=0.01)


def test_the_estimate_is_not_held_where_the_joints_do_not_outnumber_the_unknowns():
    """The two-link's identifier explains any torque with [m_p, d]: a payload drop taken for a
    contact was held unidentified there (see also test_momentum's events on the two-link)."""
    two = ObserverController.from_config(REPO / "configs" / "two_link.yaml")
    ur5 = ObserverController.from_config(REPO / "configs" / "ur5.yaml")
    assert two.detector is not None and ur5.detector is not None
    assert two.n == two.n_p and two._fed_before is None
    assert ur5.n > ur5.n_p and ur5._fed_before is not None


def test_a_loss_first_read_as_a_payload_change_is_tested_for_an_actuator_fault(tmp_path):
    """The UR10's `shoulder_lift` at 50% (an `smc-pin init` config, a robot no shipped config
    uses): its residual first lies along the payload column (a payload detection), and leaves it
    young (a collision). That departure skipped the first actuator test, and with it the test
    over the whole detection: the loss was never classified, the identifier took it for a 10 kg
    payload once the estimate's hold ended, and the arm diverged 0.68 s after the fault. Now
    tested from the departure: an actuator fault on its joint, its gain, no divergence."""
    from smc_pin.apps.init import starter_config

    config = tmp_path / "ur10.yaml"
    config.write_text(starter_config("ur10"))
    fault = [{"kind": "actuator", "t": 5.0, "joint": "shoulder_lift_joint", "gain": 0.5}]
    setup = load_setup(  # (the warm-up the starter configs had when this was found)
        config, ["sim.duration=6.0", f"plant.faults={json.dumps(fault)}", "viz.html=false",
                 "detection.warmup=[0.5, 1.5]"],
    )  # fmt: skip
    result, summary = run(setup)
    assert not result.diverged
    (event,) = summary["faults"]["events"]
    assert event["detected_kind"] == "actuator"
    assert event["detected_joint"] == "shoulder_lift_joint"
    assert event["classified_t"] - 5.0 <= 0.2
    assert abs(event["magnitude_estimate"] - 0.5) <= 0.05
    assert summary["faults"]["false_alarms"] == 0


def test_a_contact_while_an_actuator_fault_is_refined_is_a_new_detection():
    """The UR5's elbow at half its torque from t = 5 s, accommodated; a 30 N push on the
    wrist at t = 6 s, while the gain's refinements still hold the actuator's detection open:
    before, the push (14 thresholds on `shoulder_pan`) went into that detection, unseen. Now a
    new collision detection within 20 ms, the actuator's detection ended there, its gain kept."""
    faults = [{"kind": "actuator", "t": 5.0, "joint": "elbow_joint", "gain": 0.5},
              {"kind": "collision", "t": 6.0, "duration": 0.1, "frame": "wrist_2_link",
               "force": [0, 30, 0]}]  # fmt: skip
    overrides = ["sim.duration=6.5", "viz.html=false", f"plant.faults={json.dumps(faults)}"]
    setup = load_setup(REPO / "configs" / "ur5.yaml", overrides)
    _, s = run(setup)
    loss, push = s["faults"]["events"]
    assert (loss["detected_kind"], loss["detected_joint"]) == ("actuator", "elbow_joint")
    assert loss["magnitude_estimate"] == pytest.approx(0.5, abs=0.02)
    assert push["detected_kind"] == "collision" and 0 < push["delay"] <= 0.02, push
    actuator = next(d for d in setup.controller.detections if d.kind == "actuator")
    assert actuator.end_t == pytest.approx(push["detected_t"])
    assert actuator.details["ended_by_new"] == pytest.approx(push["detected_t"])
    assert s["faults"]["false_alarms"] == 0, s["faults"]["false_alarm_detections"]
    assert setup.controller._gain[2] == pytest.approx(0.5, abs=0.02)  # still accommodated


def test_a_standout_over_a_window_whose_rest_is_zero_is_said_so():
    """A relearning window whose other parts had no residual on a joint (ratio inf): the
    warning says so, not "inf times" (found by a random fault draw on ur5_mujoco)."""
    from smc_pin.apps.run_checks import fault_warnings

    standout = {"window": [2.718, 3.718], "t": [2.718, 2.818], "joint": "wrist_3_joint",
                "peak": 0.0539, "rest": 0.0, "ratio": float("inf"), "threshold": 0.216,
                "threshold_rest": 0.05}  # fmt: skip
    faults = {"events": [], "standouts": [standout], "false_alarms": 0}
    (text,) = [w for w in fault_warnings(faults) if "learning window" in w]
    assert "where the rest of the window has none" in text and "inf" not in text
