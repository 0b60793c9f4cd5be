# The Staubli TX40 of FIGAROH's examples, calibrated from its recording (docs: "Calibrating a real
# robot"). Only the robot and the calibration: no reference, no payload, no meshes needed.
# python examples/tx40/convert.py PATH/TO/figaroh-examples/examples/staubli_TX40 writes data/.
robot:
  urdf: data/tx40.urdf          # the published URDF as it is (link_6 has no inertia)
calibration:
  armature: true                # rotor inertia of each motor, reflected to its joint
  offset: true                  # a constant torque offset per joint
  transmission:                 # the log is the motors': q_motor = R q, tau = R^T tau_motor
    ratios: [32, 32, 45, -48, 45, 32]
    couplings:                  # the coupled wrist: motor 6 turns q5 + q6
      - {motor: joint_6, joint: joint_5, ratio: 32}
  joint_offsets: [0.0, -1.5707963267948966, 1.5707963267948966, 0.0, 0.0, 0.0]  # encoder zeros
  filter_hz: 15.0
