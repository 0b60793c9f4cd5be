# "A robot that is not its model": the UR5 of configs/ur5.yaml (same controller, same nominal
# model, same scenario), but the plant is MuJoCo's compilation of the same URDF with what a real
# geared arm has and the URDF does not: rotor inertia reflected through the gearbox (armature) and
# dry friction in the joints, both invisible to the controller's model. 10 s at 1 kHz.
robot:
  urdf: ur5                    # shipped by example-robot-data (smc-pin robots ur5)
  payload_frame: tool0
  payload_com: [0.0, 0.0, 0.05]        # a 10 cm tool: COM 5 cm out of the flange
  payload_inertia: [[0.0021, 0, 0], [0, 0.0021, 0], [0, 0, 0.0013]]   # per kg: a 10 cm x 8 cm cylinder
  # torque limits from the URDF: 150 N·m (base, shoulder, elbow), 28 N·m (wrists)
  # the URDF has no damping: the plant has no friction unless robot.friction is set
  friction: [2.0, 2.0, 1.5, 0.5, 0.5, 0.5]   # viscous, N·m·s/rad (choice: typical for the arm)
model:
  error: 0.0
  # calibrated, as a real arm would be: the rigid bodies, viscous and dry friction and armature
  # identified on this config's own plant by `python scripts/calibrate_shipped.py` (smc-pin
  # calibrate with the calibration section below); uncalibrated, m_p is 0.386 kg off (19%)
  calibration: calibrations/ur5_mujoco
plant:
  engine: mujoco
  mujoco:
    integrator: rk4
    # kg·m², rotor inertia x gear ratio²: MuJoCo Menagerie's UR5e uses 0.1 on every joint; about
    # 1e-5 kg·m² rotors through UR's 101:1 harmonic drives give that for the three large joints,
    # the wrists' smaller motors about a third of it (choice, order of magnitude)
    armature: [0.1, 0.1, 0.1, 0.03, 0.03, 0.03]
    # N·m, dry (Coulomb) friction: a few N·m on the large joints, about 1 N·m on the wrists, the
    # order identification studies of UR arms report (choice, not a measured UR5)
    frictionloss: [3.0, 3.0, 2.0, 1.0, 1.0, 1.0]
    joint_limits: true
  payload_mass: "2 + 0.5*exp(-0.5*t)"       # 2.5 kg decaying to 2 kg (UR5: 5 kg rated)
  disturbance: ["-0.5 + 0.3*sin(3*t)"]      # N·m on every joint
reference:
  sinusoid:                    # starts at rest: phase -pi/2 gives zero velocity at t = 0
    offset: [0.0, -1.2, 1.3, -1.6, -1.57, 0.0]
    amplitude: [0.6, 0.4, 0.5, 0.5, 0.5, 0.6]
    frequency: [0.25, 0.3, 0.35, 0.4, 0.3, 0.5]
    phase: -1.5707963267948966
observer:
  gamma1: 400   # the paper: 10; (s + 200)²: the observer takes its own estimate fast and,
  gamma2: 40000 # told the residual, the loop with residual_gain 150 is damped 0.25 (docs)
  k: 10
  theta1_0: -10
  theta2_0: -100
  dq_hat0: 0.0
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
metrics:
  after: 2.0
calibration:
  armature: true   # the plant has rotor inertia: identify it
detection:
  enabled: true
  # MuJoCo's dry friction sticks at each velocity reversal, where the model's F_c tanh(v/v_s)
  # changes sign smoothly: the residual's part within the model's F_c is no fault while a joint
  # is slower than this (7 false alarms in 10 s without it, 0 with it; measured, docs: Faults)
  stiction_band: 0.1   # rad/s (the default)
