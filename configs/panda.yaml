# Franka Emika Panda (example-robot-data), fingers locked, payload at the TCP between the fingers,
# one disturbance channel on every joint, the paper's gains. 10 s at 1 kHz.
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
  payload_mass: "1 + 0.3*exp(-0.5*t)"       # 1.3 kg decaying to 1 kg (Panda: 3 kg rated)
  disturbance: ["-0.3 + 0.2*sin(3*t)"]      # N·m on every joint
reference:
  sinusoid:
    offset: [0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.785]
    amplitude: [0.5, 0.4, 0.4, 0.4, 0.5, 0.4, 0.6]
    frequency: [0.25, 0.3, 0.35, 0.3, 0.4, 0.35, 0.5]
    phase: -1.5707963267948966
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
  duration: 10.0
detection:
  enabled: true   # collisions, actuator faults and bad samples, from the momentum residual (docs: Faults)
