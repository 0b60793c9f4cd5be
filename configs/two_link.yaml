# Section 4 of the paper: the two-link arm, its scenario and gains, with a 10% model error.
# Choices the paper leaves open are marked "choice" with the reason.
robot:
  urdf: ../urdf/two_link.urdf   # the nearest rigid arm to eqs. 42-45 (smc-pin urdf two-link)
  payload_frame: tip            # payload = point mass at the end of link 2 (eqs. 42-44)
  payload_com: [0.0, 0.0, 0.0]
  # friction (10, 10) and torque limits (150, 75 N·m) come from the URDF
model:
  dynamics: plant   # the controller's model is the plant's (the URDF) ...
  error: 0.1        # ... with every inertial parameter and the friction 10% off, "small
                    # parameter uncertainties (10%)"; applied without a seed: all scaled by 1.1
plant:
  dynamics: urdf                             # or paper_closed_form: eqs. 42-45 as printed
  payload_mass: "3 + exp(-0.5*t)"            # m_p(t)
  disturbance: ["-1 + 0.7*sin(3*t)"]         # d(t), one channel ...
  disturbance_input: [[1.0], [1.0]]          # ... on both joints (B_d = [1, 1]^T)
  q0: [0.0, 0.0]                             # x1(0)
  dq0: [0.0, 0.0]                            # x2(0)
reference:
  q: ["-0.5 + 0.3*sin(t - 0.3)", "0.7*sin(2*t + 0.3)"]
observer:
  gamma1: [10, 10]
  gamma2: [5000, 5000]
  k: 10                      # k_o
  theta1_0: [-10, -10]
  theta2_0: [-100, -200]
  lambda1: 1
  lambda2: 1
  rho1: 1
  rho2: 1
  q_hat0: [0.0, 0.0]
  dq_hat0: [-1.0, 2.0]
  use_disturbance: true      # the B_d d̂ term (an extension: eq. 11 has none)
controller:
  type: adaptive_smc
  psi: [20, 20]
  k: 1                       # k_c
  eta0: [-5, -10]
  lambda: 1
  rho: 1
  disturbance_feedforward: true   # the - B_d d̂ term (an extension of eq. 18)
identifier:
  enabled: true
  p0: [0.0, 0.0]       # choice: p̂(0), no prior knowledge of payload or disturbance
  p_min: [0.0, -20.0]  # choice: Assumption 4's bounds, wide around m_p in [3, 4], d in [-1.7, -0.3]
  p_max: [10.0, 20.0]
  pairing: consistent  # a = (x̂2[k+1] - x̂2[k]) / T paired with sample k (see README)
  min_rcond: 1.0e-3    # below this (column-scaled) reciprocal condition of Φ, keep the last p̂
  feedback:                                  # what the models are fed of p̂ (README: "Feedback")
    controller: {mode: lowpass, tau: 0.05}   # low-passed; "raw" is the paper's literal loop
    observer: {mode: lowpass, tau: 0.2}      # eq. 11 uses m̂_p; raw or tau <= 0.05 chatters
sim:
  duration: 10.0       # choice: the paper's figures show about 10 s
  control_dt: 0.001    # choice: T = 1 ms (1 kHz) for controller, observer, gains, identifier
  substeps: 1          # choice: the plant integrates with RK4, one step per control period
  state_bound: 1000.0  # |q|, |dq| beyond this stop the run as diverged
metrics:
  after: 2.0           # metrics over t >= 2 s (the transient excluded)
detection:
  enabled: true   # collisions, actuator faults and bad samples, from the momentum residual (docs: Faults)
  warmup: [1.5, 2.5]   # the thresholds learnt after the start-up transient (the paper's slow
                       # observer: over [0.5, 1.5] s its decay set them 4x higher on joint 1)
