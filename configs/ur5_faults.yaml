# The UR5 of configs/ur5.yaml with faults injected on the plant side and detected on the
# controller side: a collision on the forearm, the elbow's actuator losing half its torque, and a
# burst of NaN encoder samples on a wrist. `smc-pin run configs/ur5_faults.yaml` reports each one
# (summary.json: faults) and draws faults.png.
robot:
  urdf: ur5
  payload_frame: tool0
  payload_com: [0.0, 0.0, 0.05]
  payload_inertia: [[0.0021, 0, 0], [0, 0.0021, 0], [0, 0, 0.0013]]
  friction: [2.0, 2.0, 1.5, 0.5, 0.5, 0.5]
plant:
  payload_mass: "2 + 0.5*exp(-0.5*t)"
  disturbance: ["-0.5 + 0.3*sin(3*t)"]
  faults:
    - {kind: collision, t: 3.0, duration: 0.1, frame: wrist_1_link, point: [0.1, 0, 0], force: [0, 0, -40]}   # N, world frame, 10 cm off the frame
    - {kind: actuator, t: 5.0, joint: elbow_joint, gain: 0.5}        # half the commanded torque from t = 5 s
    - {kind: sensor, t: 8.0, joint: wrist_1_joint, mode: nan, duration: 0.005}   # 5 samples without a value
sensor:
  noise_std: 1.0e-5            # rad, encoder noise
reference:
  sinusoid:
    offset: [0.0, -1.2, 1.3, -1.6, -1.57, 0.0]
    amplitude: [0.6, 0.4, 0.5, 0.5, 0.5, 0.6]
    frequency: [0.25, 0.3, 0.35, 0.4, 0.3, 0.5]
    phase: -1.5707963267948966
observer: {gamma1: 400, gamma2: 40000, k: 10, theta1_0: -10, theta2_0: -100, dq_hat0: 0.0}
controller: {residual_compensation: true, psi: 20, k: 1, eta0: -5}
identifier:
  method: momentum
  momentum: {tau: 0.1}
  residual_gain: 150
  p0: [0.0, 0.0]
  p_min: [0.0, -10.0]
  p_max: [10.0, 10.0]
  feedback:
    controller: {mode: lowpass, tau: 0.01}
    observer: {mode: lowpass, tau: 0.02}
detection:
  enabled: true          # thresholds learnt over t in [0.5, 1.5] s (detection.warmup)
  reaction:
    collision: none      # or hold, compliant, stop
    sensor: hold         # after detection.max_bad_samples NaN samples in a row
sim:
  duration: 10.0
metrics:
  after: 2.0
