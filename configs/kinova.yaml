# Kinova Jaco2 j2s6s200 (example-robot-data): 6 joints, three of them continuous (read as
# unbounded revolute), non-spherical offset wrist; payload at the end-effector frame between the
# fingers, one disturbance channel on every joint, the paper's gains. 10 s at 1 kHz.
robot:
  urdf: kinova
  payload_frame: j2s6s200_end_effector
  payload_com: [0.0, 0.0, 0.03]
  payload_inertia: [[0.0006, 0, 0], [0, 0.0006, 0], [0, 0, 0.0006]]   # per kg: a 6 cm sphere
  # torque limits from the URDF: 40, 80, 40, 20, 20, 20 N·m; the URDF has no damping
  friction: [1.0, 1.0, 1.0, 0.3, 0.3, 0.3]   # viscous, N·m·s/rad (choice)
model:
  error: 0.0
plant:
  payload_mass: "0.8 + 0.3*exp(-0.5*t)"     # 1.1 kg decaying to 0.8 kg (Jaco2: 2.6 kg rated)
  disturbance: ["-0.3 + 0.2*sin(3*t)"]      # N·m on every joint
reference:
  sinusoid:                    # velocity limits are 0.63-0.84 rad/s: slow, wide motions
    offset: [0.0, 2.9, 1.3, 4.2, 1.4, 0.0]
    amplitude: [0.4, 0.3, 0.35, 0.4, 0.4, 0.5]
    frequency: [0.2, 0.25, 0.22, 0.25, 0.2, 0.25]
    phase: -1.5707963267948966
observer:
  gamma1: 100   # the paper: 10; 100 lets the observer take its own estimate fast (README)
  gamma2: 5000
  k: 10
  theta1_0: -10
  theta2_0: -100
controller:
  psi: 20
  k: 1
  eta0: -5
identifier:
  p0: [0.0, 0.0]
  p_min: [0.0, -10.0]
  p_max: [10.0, 10.0]
  feedback:
    controller: {mode: lowpass, tau: 0.01}
    observer: {mode: lowpass, tau: 0.02}   # stable for tau > 1/gamma1 = 0.01 s
sim:
  duration: 10.0
detection:
  enabled: true   # collisions, actuator faults and bad samples, from the momentum residual (docs: Faults)
