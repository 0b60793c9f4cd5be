"""The dynamics layer against independent references: closed form, rebuilt models, calculus."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import smc_pin
from smc_pin import FrameError, RobotLoadError, TwoLinkClosedForm, UnknownRobotError, load_robot
from smc_pin.dynamics.closed_form import PAPER_COEFFICIENTS
from smc_pin.dynamics.two_link import (
    fit_paper_parameters,
    fit_table,
    rigid_coefficients,
    two_link_urdf,
)

from .conftest import REPO

TWO_LINK = REPO / "urdf" / "two_link.urdf"
PANDA_FINGERS = ["panda_finger_joint1", "panda_finger_joint2"]


def _random_state(rng, robot, scale=1.0):
    n = robot.nv
    return rng.uniform(-np.pi, np.pi, n), scale * rng.normal(size=n), rng.normal(size=n)


@pytest.fixture(scope="module")
def two_link():
    return load_robot(TWO_LINK, payload_frame="tip")


@pytest.fixture(scope="module")
def ur5():
    return load_robot(
        "ur5",
        payload_frame="tool0",
        payload_com=(0.02, -0.01, 0.05),
        payload_inertia=np.diag([2e-3, 3e-3, 1e-3]),
    )


@pytest.fixture(scope="module")
def panda():
    return load_robot(
        "panda",
        payload_frame="panda_hand_tcp",
        payload_com=(0.0, 0.01, 0.03),
        payload_inertia=[[1e-3, 1e-4, 0], [1e-4, 2e-3, 0], [0, 0, 1.5e-3]],
        locked_joints=PANDA_FINGERS,
    )


# -- the paper's robot ---------------------------------------------------------------------------
def test_committed_two_link_urdf_is_regenerated_byte_for_byte():
    assert TWO_LINK.read_text(encoding="utf-8") == two_link_urdf()


def test_two_link_urdf_equals_closed_form_with_fitted_coefficients(two_link, rng):
    oracle = TwoLinkClosedForm(rigid_coefficients(fit_paper_parameters()))
    for _ in range(50):
        q, v, a = _random_state(rng, two_link, 3.0)
        m = rng.uniform(0.0, 6.0)
        np.testing.assert_allclose(two_link.mass_matrix(q, m), oracle.mass_matrix(q, m), atol=1e-10)
        np.testing.assert_allclose(two_link.coriolis(q, v, m), oracle.coriolis(q, v, m), atol=1e-10)
        np.testing.assert_allclose(two_link.gravity(q, m), oracle.gravity(q, m), atol=1e-10)
        np.testing.assert_allclose(
            two_link.inverse_dynamics(q, v, a, m), oracle.inverse_dynamics(q, v, a, m), atol=1e-10
        )
        s, o = two_link.payload_split(q, v), oracle.payload_split(q, v)
        for name in ("H1", "H2", "C1", "C2", "G1", "G2"):
            np.testing.assert_allclose(getattr(s, name), getattr(o, name), atol=1e-10, err_msg=name)
    np.testing.assert_array_equal(two_link.friction, [10.0, 10.0])
    np.testing.assert_array_equal(two_link.torque_limit, [150.0, 75.0])


def test_two_link_payload_terms_equal_the_papers(two_link, rng):
    paper = TwoLinkClosedForm(PAPER_COEFFICIENTS)
    for _ in range(20):
        q, v, _ = _random_state(rng, two_link, 3.0)
        s, p = two_link.payload_split(q, v), paper.payload_split(q, v)
        np.testing.assert_allclose(s.H2, p.H2, atol=1e-12)
        np.testing.assert_allclose(s.C2, p.C2, atol=1e-12)
        np.testing.assert_allclose(s.G2, p.G2, atol=1e-12)


def test_two_link_hangs_down_with_the_papers_gravity_sign(two_link):
    np.testing.assert_allclose(two_link.gravity(np.zeros(2), 3.0), 0.0, atol=1e-12)
    g = two_link.gravity(np.array([0.3, 0.0]), 0.0)
    assert g[0] > 0  # G = g (8.1 s1 + ...) > 0 for q1 > 0: the arm swings back down


def test_fit_keeps_consistent_coefficients_exact_and_reports_the_rest():
    rows = {r.name: r for r in fit_table()}
    for exact in ("h11_const", "h11_cos", "h12_cos", "c", "g1_s1"):
        assert abs(rows[exact].deviation) < 1e-10, exact
    for name, row in rows.items():
        if name.startswith("payload") or name == "friction F":
            assert row.deviation == 0.0, name
    # the paper's inconsistent terms cannot all be met; their deviations are reported
    assert rows["g1_s12"].deviation == pytest.approx(1.01 / 1.13 - 1.0, rel=1e-9)
    assert rows["h12_const"].deviation < 0 < rows["h22"].deviation
    p = fit_paper_parameters()
    assert min(p.m1, p.m2, p.i1, p.i2) > 0


def test_paper_printed_terms_are_not_those_of_a_rigid_arm():
    k = PAPER_COEFFICIENTS
    assert k.h12_const != k.h22 and k.c != k.g2_s12  # why the URDF is a fit, not a copy


# -- any URDF: H SPD, skew property, split exactness ----------------------------------------------
@pytest.mark.parametrize("name", ["two_link", "ur5", "panda"])
def test_mass_matrix_spd_and_skew_property(name, two_link, ur5, panda, rng):
    robot = {"two_link": two_link, "ur5": ur5, "panda": panda}[name]
    eps = 1e-6
    for _ in range(10):
        q, v, _ = _random_state(rng, robot)
        m = rng.uniform(0.0, 3.0)
        H = robot.mass_matrix(q, m)
        np.testing.assert_array_equal(H, H.T)
        assert np.linalg.eigvalsh(H).min() > 0
        dH = (robot.mass_matrix(q + eps * v, m) - robot.mass_matrix(q - eps * v, m)) / (2 * eps)
        N = dH - 2 * robot.coriolis(q, v, m)
        np.testing.assert_allclose(N + N.T, 0.0, atol=1e-6 * max(1.0, np.abs(dH).max()))
        np.testing.assert_allclose(
            robot.coriolis(q, v, m) @ v + robot.gravity(q, m), robot.bias(q, v, m), atol=1e-10
        )


def _rebuilt_with_payload(robot, m):
    """The same robot with the payload appended as a real body (an independent construction)."""
    model = pin.Model(robot.perturbed(0.0).model)  # a copy at m_p = 0
    fid = model.getFrameId(robot.payload_frame)
    frame = model.frames[fid]
    body = pin.Inertia(m, robot.payload_com, m * robot.payload_inertia)
    model.appendBodyToJoint(frame.parentJoint, body, frame.placement)
    return model, model.createData()


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_payload_split_is_exact(name, ur5, panda, rng):
    robot = {"ur5": ur5, "panda": panda}[name]
    for _ in range(10):
        q, v, a = _random_state(rng, robot)
        m = rng.uniform(0.1, 5.0)
        model, data = _rebuilt_with_payload(robot, m)
        s = robot.payload_split(q, v)
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        C = pin.computeCoriolisMatrix(model, data, q, v)
        G = pin.computeGeneralizedGravity(model, data, q)
        tau = pin.rnea(model, data, q, v, a)
        rel = 1e-10
        np.testing.assert_allclose(s.mass_matrix(m), M, rtol=rel, atol=rel * np.abs(M).max())
        np.testing.assert_allclose(s.coriolis(m), C, rtol=rel, atol=rel * np.abs(C).max())
        np.testing.assert_allclose(s.gravity(m), G, rtol=rel, atol=rel * np.abs(G).max())
        np.testing.assert_allclose(
            robot.inverse_dynamics(q, v, a, m), tau, rtol=rel, atol=rel * np.abs(tau).max()
        )
        np.testing.assert_allclose(robot.mass_matrix(q, m), M, rtol=rel, atol=rel * np.abs(M).max())
        # the payload matters: H2 is not zero
        assert np.abs(s.H2).max() > 1e-3


def test_forward_dynamics_inverts_inverse_dynamics(panda, rng):
    q, v, a = _random_state(rng, panda)
    tau = panda.inverse_dynamics(q, v, a, 1.5)
    np.testing.assert_allclose(panda.forward_dynamics(q, v, tau, 1.5), a, atol=1e-9)
    H = panda.mass_matrix(q, 1.5)
    np.testing.assert_allclose(H @ a + panda.bias(q, v, 1.5), tau, atol=1e-9)


def test_dynamics_results_survive_the_next_call(panda, rng):
    """RNEA/ABA results are returned without a copy; they must not be views of pin.Data, which
    the next call overwrites (the plant's RK4 keeps four ABA results at once)."""
    q, v, a = _random_state(rng, panda)
    tau1, acc1 = panda.inverse_dynamics(q, v, a, 0.5), panda.forward_dynamics(q, v, a, 0.5)
    kept_tau, kept_acc = tau1.copy(), acc1.copy()
    panda.inverse_dynamics(q, 2 * v, 3 * a, 1.0)
    panda.forward_dynamics(q, 2 * v, 3 * a, 1.0)
    np.testing.assert_array_equal(tau1, kept_tau)
    np.testing.assert_array_equal(acc1, kept_acc)
    assert tau1.dtype == acc1.dtype == np.float64
    # the momentum terms use gravity and the Coriolis matrix without a copy too
    terms = panda.momentum_affine(q, v)
    kept = [t.copy() for t in terms]
    panda.momentum_affine(2 * q, 3 * v)
    for t, k in zip(terms, kept, strict=True):
        np.testing.assert_array_equal(t, k)
    # and they are what the model's own H, C, G say: H v, Cᵀv − G, split by the payload
    split = panda.payload_split(q, v)
    np.testing.assert_allclose(terms[0], split.H1 @ v, atol=1e-10)
    np.testing.assert_allclose(terms[1], split.H2 @ v, atol=1e-10)
    np.testing.assert_allclose(terms[2], split.C1.T @ v - split.G1, atol=1e-10)
    np.testing.assert_allclose(terms[3], split.C2.T @ v - split.G2, atol=1e-10)


def test_payload_on_a_joint_frame_equals_payload_on_its_link_frame(rng):
    a = load_robot("ur5", payload_frame="wrist_3_joint", payload_com=(0, 0, 0.1))
    b = load_robot("ur5", payload_frame="wrist_3_link", payload_com=(0, 0, 0.1))
    q, v, _ = rng.normal(size=(3, 6))
    np.testing.assert_allclose(a.mass_matrix(q, 2.0), b.mass_matrix(q, 2.0), atol=1e-12)


def test_prepared_payload_masses_give_the_same_dynamics_bit_for_bit(rng):
    """A plant prepares its stage masses ahead (one vectorised expression); the dynamics at a
    prepared mass are those of the general path, exactly, and a copy of the robot (another
    body, its own parameters) never takes the prepared values of the one it was made from."""
    robot = load_robot("ur5", payload_frame="tool0", payload_com=(0.02, -0.01, 0.05))
    plain = load_robot("ur5", payload_frame="tool0", payload_com=(0.02, -0.01, 0.05))
    masses = rng.uniform(0.1, 3.0, 50)
    robot.prepare_payloads([0.0, *masses.tolist()])
    assert 0.0 not in robot._prepared  # a massless payload keeps its own conversion
    q, v, tau = _random_state(rng, robot)
    for m in [*masses[:5], 0.0, masses[5], 7.5]:  # prepared, 0 kg, prepared, not prepared
        np.testing.assert_array_equal(
            robot.forward_dynamics(q, v, tau, float(m)), plain.forward_dynamics(q, v, tau, m)
        )
        np.testing.assert_array_equal(
            robot.inverse_dynamics(q, v, tau, m), plain.inverse_dynamics(q, v, tau, m)
        )
    heavier = robot.perturbed(0.1)
    assert heavier._prepared == {}
    np.testing.assert_array_equal(
        heavier.mass_matrix(q, masses[0]), plain.perturbed(0.1).mass_matrix(q, masses[0])
    )
    robot.prepare_payloads([1.0])  # replaces the masses prepared before
    assert list(robot._prepared) == [1.0]
    with pytest.raises(ValueError, match="payload_frame"):
        load_robot("ur5").prepare_payloads([0.0, 1.0])


# -- model error ---------------------------------------------------------------------------------
def test_perturbed_without_seed_scales_every_parameter(ur5, rng):
    pert = ur5.perturbed(0.1)
    q, v, a = _random_state(rng, ur5)
    s, sp = ur5.payload_split(q, v), pert.payload_split(q, v)
    np.testing.assert_allclose(sp.H1, 1.1 * s.H1, atol=1e-12)
    np.testing.assert_allclose(sp.G1, 1.1 * s.G1, atol=1e-12)
    np.testing.assert_allclose(sp.H2, s.H2, atol=1e-12)  # payload is not perturbed
    np.testing.assert_allclose(pert.friction, 1.1 * ur5.friction)
    # the original is untouched
    np.testing.assert_allclose(ur5.payload_split(q, v).H1, s.H1, atol=0)


def test_perturbed_with_seed_is_reproducible_and_random(panda, rng):
    q, v, _ = _random_state(rng, panda)
    h = [panda.perturbed(0.1, seed=s).mass_matrix(q, 1.0) for s in (1, 1, 2)]
    np.testing.assert_array_equal(h[0], h[1])
    assert np.abs(h[0] - h[2]).max() > 1e-6
    assert (
        np.abs(h[0] - 1.1 * panda.mass_matrix(q, 0.0) - panda.payload_split(q, v).H2).max() > 1e-6
    )


def test_closed_form_perturbed(rng):
    cf = TwoLinkClosedForm()
    p = cf.perturbed(0.1)
    q, v, _ = rng.normal(size=(3, 2))
    np.testing.assert_allclose(p.payload_split(q, v).H1, 1.1 * cf.payload_split(q, v).H1)
    np.testing.assert_allclose(p.payload_split(q, v).H2, cf.payload_split(q, v).H2)
    np.testing.assert_allclose(p.friction, [11.0, 11.0])


# -- joints and catalog --------------------------------------------------------------------------
def test_continuous_joints_are_unbounded_revolute_with_the_same_dynamics(rng):
    cont = load_robot("double_pendulum_continuous")
    rev = load_robot("double_pendulum")
    assert cont.nq == cont.nv == 2 and cont.continuous_joints == ["joint1", "joint2"]
    assert np.all(np.isinf(cont.position_upper))
    q, v, a = rng.normal(size=(3, 2))
    np.testing.assert_allclose(
        cont.inverse_dynamics(q, v, a), rev.inverse_dynamics(q, v, a), atol=1e-12
    )


def test_kinova_with_continuous_joints_loads():
    kinova = load_robot("kinova")
    assert kinova.nq == kinova.nv == 6 and len(kinova.continuous_joints) == 3


def test_a_dozen_shipped_arms_and_legs_load_by_short_name():
    names = ["ur3", "ur5", "ur10", "panda", "kinova", "xarm7", "z1", "so100", "talos_arm",
             "a1", "go1", "solo12", "anymal", "hyq"]  # fmt: skip
    for name in names:
        robot = load_robot(name)
        assert robot.nv >= 2, name
    assert set(names) <= set(smc_pin.shipped_robot_names())


def test_locked_fingers_leave_seven_panda_joints(panda):
    assert panda.nv == 7 and all("finger" not in j for j in panda.joint_names)
    assert panda.torque_limit.tolist() == [87.0] * 4 + [12.0] * 3


def test_locking_in_the_urdf_is_pinocchios_reduction(rng):
    """A joint locked at its neutral value is fixed in the URDF: the same dynamics as
    pin.buildReducedModel, and it also works where the reduction refuses (SO-100's joint
    ``gripper`` and its link ``gripper``)."""
    fingers = ["panda_finger_joint1", "panda_finger_joint2"]
    robot = load_robot("panda", payload_frame="panda_hand_tcp", locked_joints=fingers)
    full = load_robot("panda").model
    reduced = pin.buildReducedModel(full, [full.getJointId(j) for j in fingers], pin.neutral(full))
    data = reduced.createData()
    for _ in range(5):
        q, v = rng.uniform(-1, 1, 7), rng.uniform(-1, 1, 7)
        np.testing.assert_allclose(robot.mass_matrix(q), pin.crba(reduced, data, q), atol=1e-12)
        np.testing.assert_allclose(
            robot.bias(q, v), pin.nonLinearEffects(reduced, data, q, v), atol=1e-10
        )
    with pytest.raises(ValueError, match="Several frames"):
        so100 = load_robot("so100").model
        pin.buildReducedModel(so100, [so100.getJointId("gripper")], pin.neutral(so100))
    so100 = load_robot("so100", payload_frame="gripper", locked_joints=["gripper"])
    assert so100.nv == 5 and "gripper" not in so100.joint_names
    model, geom = so100.visual_model()  # the viewer's model has the same joints
    assert model.nv == 5 and geom.ngeoms > 0


# -- errors --------------------------------------------------------------------------------------
def test_missing_urdf_file(tmp_path):
    with pytest.raises(RobotLoadError, match="not found"):
        load_robot(tmp_path / "nope.urdf")


def test_malformed_urdf(tmp_path):
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'></robot>")
    with pytest.raises(RobotLoadError, match="well-formed"):
        load_robot(bad)


def test_urdf_without_movable_joint(tmp_path):
    f = tmp_path / "static.urdf"
    f.write_text("<robot name='s'><link name='a'/></robot>")
    with pytest.raises(RobotLoadError, match="no movable joint"):
        load_robot(f)


def test_floating_joint_is_refused_by_name(tmp_path):
    f = tmp_path / "float.urdf"
    f.write_text(
        "<robot name='f'><link name='a'/><link name='b'><inertial><mass value='1'/>"
        "<inertia ixx='1' iyy='1' izz='1' ixy='0' ixz='0' iyz='0'/></inertial></link>"
        "<joint name='free' type='floating'><parent link='a'/><child link='b'/></joint></robot>"
    )
    with pytest.raises(RobotLoadError, match="'free'.*floating"):
        load_robot(f)


def test_unknown_robot_name_lists_close_matches():
    with pytest.raises(UnknownRobotError, match="Did you mean: ur5"):
        load_robot("ur55")


def test_a_folder_named_as_a_shipped_robot_does_not_hide_it(tmp_path, monkeypatch):
    # a results folder called ``ur5`` in the working folder: ``ur5`` is still the shipped arm
    monkeypatch.chdir(tmp_path)
    (tmp_path / "ur5").mkdir()
    (tmp_path / "two_link").mkdir()
    assert load_robot("ur5").nv == 6
    assert load_robot("two_link").nv == 2
    with pytest.raises(RobotLoadError, match="is a folder, not a URDF file"):
        load_robot("./ur5")


def test_unknown_payload_frame_lists_frames():
    with pytest.raises(FrameError, match=r"no frame 'tool1'.*tool0"):
        load_robot("ur5", payload_frame="tool1")


def test_payload_frame_on_the_base_is_refused():
    with pytest.raises(FrameError, match="fixed to the base"):
        load_robot("ur5", payload_frame="base_link")


def test_unknown_locked_joint_lists_joints():
    with pytest.raises(FrameError, match=r"no joint 'finger'.*panda_finger_joint1"):
        load_robot("panda", locked_joints=["finger"])


def test_payload_mass_without_payload_frame_is_an_error(rng):
    robot = load_robot("ur5")
    with pytest.raises(ValueError, match="payload_frame"):
        robot.mass_matrix(np.zeros(6), 1.0)
