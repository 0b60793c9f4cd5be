"""Plants behind one interface: the RK4 Pinocchio plant and MuJoCo compiled from the same URDF."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from smc_pin.apps.run import run
from smc_pin.dynamics import load_robot
from smc_pin.errors import ConfigError
from smc_pin.setup.build import load_setup
from smc_pin.sim.plants import Plant, Scenario
from smc_pin.sim.plants.mujoco import MuJoCoPlant, compile_robot
from smc_pin.sim.plants.pinocchio import PinocchioPlant
from smc_pin.sim.signals import Signal

from .conftest import REPO

CONFIGS = REPO / "configs"
IDEAL_MUJOCO = [
    "plant.engine=mujoco", "plant.mujoco.integrator=rk4", "plant.mujoco.armature=0",
    "plant.mujoco.frictionloss=0", "plant.mujoco.joint_limits=false",
]  # fmt: skip


@pytest.mark.slow  # full-length runs
@pytest.mark.parametrize("config", ["two_link", "ur5"])
def test_mujoco_and_pinocchio_plants_give_the_same_closed_loop(config):
    """Exact model, identification on, 10 s: two engines, one trajectory (to 1e-5 rad)."""
    logs = {}
    for engine, extra in (("pinocchio", []), ("mujoco", IDEAL_MUJOCO)):
        setup = load_setup(CONFIGS / f"{config}.yaml", ["model.error=0", *extra])
        assert setup.config.identifier.enabled and setup.config.sim.duration == 10.0
        result = setup.closed_loop().run()
        assert result.steps == 10_000 and not result.diverged
        logs[engine] = result.log
    gap = np.abs(logs["pinocchio"]["q"] - logs["mujoco"]["q"]).max()
    assert gap < 1e-5, gap
    assert np.abs(logs["pinocchio"]["p_hat"] - logs["mujoco"]["p_hat"]).max() < 1e-2


ROTATED = """<robot name="rotated">
  <link name="base"/>
  <link name="a"><inertial><origin xyz="0.1 0.02 -0.3" rpy="0.4 -0.7 1.1"/><mass value="2.0"/>
    <inertia ixx="0.05" iyy="0.03" izz="0.04" ixy="0.002" ixz="-0.001" iyz="0.003"/>
  </inertial></link>
  <link name="b"><inertial><origin xyz="0 0.05 -0.2" rpy="-0.3 0.2 0.9"/><mass value="1.0"/>
    <inertia ixx="0.02" iyy="0.015" izz="0.01" ixy="0" ixz="0.001" iyz="0"/></inertial></link>
  <link name="tool"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="100" velocity="5"/></joint>
  <joint name="j2" type="continuous"><parent link="a"/><child link="b"/>
    <origin xyz="0 0 -0.6" rpy="0.2 0 0.5"/><axis xyz="1 0 0"/></joint>
  <joint name="t" type="fixed"><parent link="b"/><child link="tool"/>
    <origin xyz="0 0 -0.4" rpy="0 0.3 0"/></joint>
</robot>"""


@pytest.mark.parametrize(
    "payload_inertia", [None, [[0.01, 0.001, 0], [0.001, 0.012, 0], [0, 0, 0.008]]]
)
def test_mujoco_dynamics_match_pinocchio_with_rotated_inertial_frames(tmp_path, payload_inertia):
    path = tmp_path / "rotated.urdf"
    path.write_text(ROTATED)
    robot = load_robot(
        path, payload_frame="tool", payload_com=[0.02, 0, 0.05], payload_inertia=payload_inertia
    )
    model, body = compile_robot(robot)
    data = mujoco.MjData(model)
    unit = model.body_inertia[body].copy()
    rng = np.random.default_rng(1)
    for m_p in (0.0, 1.0, 3.5):
        model.body_mass[body], model.body_inertia[body] = m_p, m_p * unit
        q, v = rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2)
        data.qpos[:], data.qvel[:] = q, v
        mujoco.mj_forward(model, data)
        M = np.zeros((2, 2))
        mujoco.mj_fullM(model, data, M)
        np.testing.assert_allclose(M, robot.mass_matrix(q, m_p), rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(data.qfrc_bias, robot.bias(q, v, m_p), rtol=1e-12, atol=1e-12)


def test_both_plants_satisfy_the_protocol_and_start_where_told():
    robot = load_robot(REPO / "urdf" / "two_link.urdf", payload_frame="tip")
    scenario = Scenario(Signal("3"), [Signal("0")], np.ones((2, 1)))
    plants = [
        PinocchioPlant(robot, scenario, period=1e-3),
        MuJoCoPlant(robot, scenario, period=1e-3, joint_limits=False),
    ]
    for plant in plants:
        assert isinstance(plant, Plant)
        plant.reset(np.array([0.1, -0.2]), np.array([0.5, 0.0]), t0=2.0)
        np.testing.assert_array_equal(plant.q, [0.1, -0.2])
        np.testing.assert_array_equal(plant.v, [0.5, 0.0])
        plant.advance(np.zeros(2))
        assert plant.t == pytest.approx(2.001)
    np.testing.assert_allclose(plants[0].q, plants[1].q, atol=1e-12)


def test_pinocchio_plant_prepares_its_stage_masses_without_changing_a_digit(monkeypatch):
    """The plant hands each block of stage masses to the model ahead (cheaper payload
    updates); its trajectory is that of a plant whose model prepares nothing, bit for bit,
    across a block boundary and with several substeps."""
    from smc_pin.dynamics.robot import RobotModel
    from smc_pin.sim.plants import StageSignals

    monkeypatch.setattr(StageSignals, "BLOCK", 64)  # a few blocks in 100 periods

    def trajectory(robot):
        scenario = Scenario(Signal("1 + 0.5*sin(7*t)"), [Signal("0.2*cos(3*t)")], np.ones((2, 1)))
        plant = PinocchioPlant(robot, scenario, period=1e-3, substeps=3)
        plant.reset(np.array([0.3, -0.4]), np.zeros(2))
        out = []
        for k in range(100):
            plant.advance(np.array([2.0 * np.sin(0.1 * k), -1.0]))
            out.append(np.concatenate([plant.q, plant.v]))
        return np.array(out), robot

    urdf = REPO / "urdf" / "two_link.urdf"
    prepared, robot = trajectory(load_robot(urdf, payload_frame="tip"))
    assert len(robot._prepared) == 64  # the last block's masses
    monkeypatch.setattr(RobotModel, "prepare_payloads", lambda self, masses: None)
    plain, _ = trajectory(load_robot(urdf, payload_frame="tip"))
    np.testing.assert_array_equal(prepared, plain)


def _one_joint(tmp_path, friction):
    """A horizontal wheel (no gravity torque) of inertia 0.5 kg·m² with dry friction."""
    path = tmp_path / "wheel.urdf"
    path.write_text(f"""<robot name="wheel"><link name="base"/>
      <link name="w"><inertial><mass value="1"/>
        <inertia ixx="0.5" iyy="0.5" izz="0.5" ixy="0" ixz="0" iyz="0"/></inertial></link>
      <link name="rim"/>
      <joint name="spin" type="continuous"><parent link="base"/><child link="w"/>
        <axis xyz="0 0 1"/><dynamics damping="0" friction="{friction}"/></joint>
      <joint name="rimj" type="fixed"><parent link="w"/><child link="rim"/>
        <origin xyz="0.1 0 0"/></joint></robot>""")
    return path


def test_pinocchio_plant_applies_the_urdf_dry_friction(tmp_path):
    robot = load_robot(_one_joint(tmp_path, 0.25), payload_frame="rim")
    np.testing.assert_array_equal(robot.coulomb_friction, [0.25])
    scenario = Scenario(Signal("0"), [Signal("0")], np.ones((1, 1)))
    plants = {
        "smooth": PinocchioPlant(robot, scenario, period=1e-3, coulomb=robot.coulomb_friction),
        "off": PinocchioPlant(robot, scenario, period=1e-3),
        "mujoco": MuJoCoPlant(robot, scenario, period=1e-3, integrator="implicitfast"),
    }
    for plant in plants.values():
        plant.reset(np.zeros(1), np.ones(1))
        for _ in range(1000):  # 1 s, no torque
            plant.advance(np.zeros(1))
    # dry friction 0.25 N·m on 0.5 kg·m²: −0.5 rad/s²; nothing else slows the wheel
    assert plants["off"].v[0] == pytest.approx(1.0)
    assert plants["smooth"].v[0] == pytest.approx(0.5, abs=1e-3)
    assert plants["mujoco"].v[0] == pytest.approx(0.5, abs=2e-2)


def test_coulomb_friction_off_is_said(tmp_path):
    path = tmp_path / "rotated.urdf"
    path.write_text(
        ROTATED.replace('<axis xyz="0 1 0"/>', '<axis xyz="0 1 0"/><dynamics friction="0.3"/>')
    )
    data = {
        "robot": {"urdf": str(path), "payload_frame": "tool"},
        "plant": {"coulomb_friction": "off"},
        "reference": {"q": ["0.1*sin(t)", "0"]},
    }
    setup = load_setup(data)
    assert any("coulomb_friction" in w and "'j1'" in w for w in setup.warnings), setup.warnings
    assert not load_setup({**data, "plant": {}}).warnings


@pytest.mark.parametrize(
    "override, words",
    [
        ("plant.mujoco.armature=[0.1, 0.2, 0.3]", "plant.mujoco.armature"),
        ("plant.mujoco.damping=[1, 2, 3]", "plant.mujoco.damping"),
        ("plant.mujoco.timestep=0.0003", "does not divide the control period"),
        ("plant.mujoco.integrator=verlet", "plant.mujoco.integrator"),
        ("plant.dynamics=paper_closed_form", "plant.dynamics"),
        ("plant.engine=bullet", "plant.engine"),
    ],
)
def test_bad_mujoco_settings_are_named(override, words):
    with pytest.raises(ConfigError, match=words.replace(".", r"\.")):
        load_setup(CONFIGS / "two_link.yaml", ["plant.engine=mujoco", override])


def test_mujoco_joint_limits_stop_the_arm():
    over = ["plant.engine=mujoco", "reference.check_limits=false", "sim.duration=2",
            "reference.q=['2.0*t', '0']", "identifier.enabled=false"]  # fmt: skip
    limited = load_setup(CONFIGS / "two_link.yaml", over)
    upper = limited.robot.position_upper[0]
    free = load_setup(CONFIGS / "two_link.yaml", [*over, "plant.mujoco.joint_limits=false"])
    q_limited = limited.closed_loop().run().log["q"][:, 0]
    q_free = free.closed_loop().run().log["q"][:, 0]
    assert q_free.max() > upper + 0.1
    assert q_limited.max() < upper + 0.05


def test_shipped_mujoco_config_has_its_unmodelled_effects():
    """The plant has armature and dry friction the URDF lacks; the shipped config's model is
    calibrated and has them (within 0.1%), the nominal knows none of them."""
    setup = load_setup(CONFIGS / "ur5_mujoco.yaml")
    plant = setup.plant
    assert np.all(plant.armature > 0) and np.all(plant.frictionloss > 0) and plant.joint_limits
    np.testing.assert_allclose(setup.controller_model.coulomb_friction, plant.frictionloss,
                               rtol=1e-3)  # fmt: skip
    nominal = load_setup(CONFIGS / "ur5_mujoco.yaml", ["model.calibration=null"])
    assert not np.any(nominal.controller_model.coulomb_friction)  # the URDF knows none of it


def test_the_models_dry_friction_is_compensated(tmp_path):
    """A URDF with dry friction: the plant applies it and the controller's model (the same
    URDF) compensates it; a nominal URDF without it tracks worse."""
    with_friction = ROTATED.replace('<axis xyz="0 1 0"/>',
                                    '<axis xyz="0 1 0"/><dynamics friction="2.0"/>')  # fmt: skip
    (tmp_path / "arm.urdf").write_text(with_friction)
    (tmp_path / "nominal.urdf").write_text(ROTATED)
    data = {
        "robot": {"urdf": str(tmp_path / "arm.urdf"), "payload_frame": "tool"},
        "reference": {"q": ["0.3*sin(2*t)", "0.2*sin(3*t)"]},
        "identifier": {"enabled": False},
        "sim": {"duration": 3.0},
        "metrics": {"after": 1.0},
    }
    compensated = run(load_setup(data))[1]
    blind = run(load_setup({**data, "model": {"urdf": str(tmp_path / "nominal.urdf")}}))[1]
    assert max(compensated["tracking_max"]) < 0.5 * max(blind["tracking_max"])


def test_a_saturated_loop_is_said():
    """The shipped Panda on a plant whose every joint has 0.1 kg·m² of rotor inertia the model
    lacks (and no damping): joint 7 (H_77 0.0067 kg·m² with 1 kg, 15 times less) saturates, and
    the run says so by name; the shipped run does not."""
    over = ["plant.engine=mujoco", "sim.duration=2", "metrics.after=1"]
    _, summary = run(load_setup(CONFIGS / "panda.yaml", [*over, "plant.mujoco.armature=0.1"]))
    (said,) = [w for w in summary["warnings"] if w.startswith("torque saturated")]
    share = summary["saturation_fraction"][6]
    assert share > 0.01 and f"panda_joint7 on {100 * share:.0f}%" in said, said
    assert "panda_joint6" not in said
    _, summary = run(load_setup(CONFIGS / "panda.yaml", over))
    assert not any(w.startswith("torque saturated") for w in summary["warnings"])


def test_the_plants_own_damping_is_what_mujoco_simulates():
    """``plant.mujoco.damping``: viscous friction the model lacks (the model keeps its own)."""
    over = ["plant.engine=mujoco", "plant.mujoco.damping=[1, 2]"]
    setup = load_setup(CONFIGS / "two_link.yaml", over)
    np.testing.assert_array_equal(setup.plant.damping, [1.0, 2.0])
    np.testing.assert_array_equal(setup.plant.mj_model.dof_damping, [1.0, 2.0])
    default = load_setup(CONFIGS / "two_link.yaml", ["plant.engine=mujoco"])
    np.testing.assert_array_equal(default.plant.damping, default.robot.friction)


def test_a_brake_holds_its_own_joint_and_the_arm_moves_as_with_it_rigid():
    """A locked actuator's brake in both plants: caught moving, the joint is stopped by an
    impulse on its own joint alone (H Δq̇ zero on every other joint), and the arm then moves
    as the arm with that joint rigid does (the oracle: RK4 on the reduced dynamics of the
    other joints); released, the joint moves again. Before, both plants put the joint back
    at its position with zero velocity after each period and let the arm integrate it as
    free in between: the other joints felt −H_ij q̈_j of its would-be acceleration (the
    SO-101's elbow locked under its controller's push: the shoulder and wrist spun off
    within 60 ms)."""
    robot = load_robot("ur5", payload_frame="tool0")
    n, j, T, steps = robot.nv, 2, 1e-3, 200
    scenario = Scenario(Signal("1"), [Signal("0")], np.zeros((n, 1)))
    q0 = np.array([0.3, -1.2, 1.3, -1.6, -1.57, 0.2])
    v0 = np.array([0.5, -0.4, 0.8, 0.3, -0.6, 0.2])
    free = [i for i in range(n) if i != j]

    def rigid(q, v):  # the arm's acceleration with joint j rigid, no torque
        b = robot.bias(q, v, 1.0) + robot.friction * v
        a = np.zeros(n)
        a[free] = np.linalg.solve(robot.mass_matrix(q, 1.0)[np.ix_(free, free)], -b[free])
        return a

    column = np.linalg.solve(robot.mass_matrix(q0, 1.0), np.eye(n)[:, j])
    q, v = q0.copy(), v0 - column * v0[j] / column[j]  # the brake's impulse: q̇_j = 0
    for _ in range(steps):
        a1 = rigid(q, v)
        a2 = rigid(q + T / 2 * v, v + T / 2 * a1)
        a3 = rigid(q + T / 2 * (v + T / 2 * a1), v + T / 2 * a2)
        a4 = rigid(q + T * (v + T / 2 * a2), v + T * a3)
        q, v = q + T * v + T * T / 6 * (a1 + a2 + a3), v + T / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
    plants = [
        (PinocchioPlant(robot, scenario, period=T), 1e-9, 1e-9),
        (MuJoCoPlant(robot, scenario, period=T, joint_limits=False, frictionloss=0.0), 2e-5,
         1e-3),  # (MuJoCo's brake: a constraint of its solver, soft over BRAKE_TIME)
    ]  # fmt: skip
    for plant, q_tol, v_tol in plants:
        plant.reset(q0, v0)
        for _ in range(steps):
            plant.hold_joints({j: q0[j]})  # (the loop tells the plant every period)
            plant.advance(np.zeros(n))
        np.testing.assert_allclose(plant.q, q, atol=q_tol, err_msg=type(plant).__name__)
        np.testing.assert_allclose(plant.v, v, atol=v_tol, err_msg=type(plant).__name__)
        plant.hold_joints({})  # released: gravity moves the elbow again
        for _ in range(50):
            plant.advance(np.zeros(n))
        assert abs(plant.q[j] - q0[j]) > 1e-3, type(plant).__name__
