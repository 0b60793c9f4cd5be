# Pick-and-place on the Franka Emika Panda: approach, grasp, carry, place, retreat as a Cartesian
# path of the TCP (differential IK with pink before the run); a 1 kg payload attaches at the grasp
# and leaves at the place (reference.cartesian.payload), and the identifier follows it: a payload
# event at each change. The rest as configs/panda.yaml.
robot:
  urdf: panda
  payload_frame: panda_hand_tcp
  locked_joints: [panda_finger_joint1, panda_finger_joint2]
  payload_com: [0.0, 0.0, 0.02]
  payload_inertia: [[0.0008, 0, 0], [0, 0.0008, 0], [0, 0, 0.0008]]   # per kg: a 7 cm sphere
  # torque limits from the URDF: 87 N·m (joints 1-4), 12 N·m (5-7); damping 0.003 from the URDF
model:
  error: 0.0
plant:
  disturbance: ["-0.3 + 0.2*sin(3*t)"]      # N·m on every joint
  # the payload mass comes from reference.cartesian.payload
reference:
  cartesian:
    frame: panda_hand_tcp
    start: [0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.785]   # TCP at (0.485, 0, 0.491) m, pointing down
    points:                        # m, world frame
      - [0.50, 0.20, 0.40]         # approach, above the object
      - [0.50, 0.20, 0.28]         # grasp
      - [0.50, 0.20, 0.42]         # lift
      - [0.50, -0.20, 0.42]        # carry
      - [0.50, -0.20, 0.28]        # place
      - [0.50, -0.20, 0.45]        # retreat
    dwell: [0.0, 1.0, 0.0, 0.0, 1.0, 0.0]     # s at rest: closing and opening the gripper
    payload: [0.0, 1.0, 1.0, 1.0, 0.0, 0.0]   # kg carried from each point on
    max_velocity: 0.25             # m/s
    max_acceleration: 0.8          # m/s²
observer:
  gamma1: 400   # the paper: 10; (s + 200)²: the observer takes its own estimate fast and,
  gamma2: 40000 # told the residual, the loop with residual_gain 150 is damped 0.25 (docs)
  k: 10
  theta1_0: -10
  theta2_0: -100
controller:
  residual_compensation: true
  psi: 20
  k: 1
  eta0: -5
identifier:
  # the momentum balance, not eq. (32): robust to encoder noise (README "Identification that
  # survives noise"), and its residual rejects per joint what the model misses
  method: momentum
  momentum: {tau: 0.1}
  residual_gain: 150      # 1/s, below observer.gamma1; damping warned below 0.2
  p0: [0.0, 0.0]
  p_min: [0.0, -10.0]
  p_max: [10.0, 10.0]
  feedback:   # short filters: a lagged d̂ is a large acceleration error on light wrist joints
    controller: {mode: lowpass, tau: 0.01}
    observer: {mode: lowpass, tau: 0.02}   # stable for tau > 1/gamma1 = 0.0025 s
sim:
  duration: 9.0   # the path takes 8.2 s
detection:
  enabled: true   # collisions, actuator faults and bad samples, from the momentum residual (docs: Faults)
