"""Why a 10% model error biases m̂_p and d̂: predict the bias and compare it with a run.

With the controller's model scaled by 1 + e (every inertial parameter and the friction), an ideal
observer (x̂2 = q̇) gives ω̂ = u − (1 + e)(H1 a + C1 q̇ + G1 + F q̇), while the plant obeys
u = H1 a + C1 q̇ + G1 + F q̇ + m_p φ − B_d d. So Φ p̂ = Φ p − e (H1 a + C1 q̇ + G1 + F q̇) and, with
n = n_p (Φ square), p̂ − p = −e Φ⁻¹ (H1 a + C1 q̇ + G1 + F q̇): the model error has nowhere to go but
into the estimates, amplified where Φ is poorly conditioned.

Run: python scripts/explain_bias.py [CONFIG]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from smc_pin.config import load_config
from smc_pin.runner import build, run


def main(config: str = "configs/two_link.yaml") -> None:
    cfg, base = load_config(Path(config))
    setup = build(cfg, base)
    e = cfg.model.error
    result, summary = run(setup)
    log, plant, b_d = result.log, setup.robot, setup.plant.disturbance_input
    T = cfg.sim.control_dt
    idx = np.nonzero(log["t"] >= cfg.metrics.after)[0][:-1]
    predicted, torque_err, conds = [], [], []
    for k in idx:
        q, v = log["q"][k], log["dq"][k]
        a = (log["dq"][k + 1] - v) / T
        tau0 = plant.inverse_dynamics(q, v, a, 0.0)
        phi = np.column_stack([plant.inverse_dynamics(q, v, a, 1.0) - tau0, -b_d])
        err = -e * (tau0 + plant.friction * v)
        predicted.append(np.linalg.lstsq(phi, err, rcond=None)[0])
        torque_err.append(err)
        conds.append(np.linalg.cond(phi))
    predicted = np.array(predicted)
    measured = (log["p_hat"] - log["p_true"])[idx]
    names = ["m_p (kg)"] + [f"d{j + 1} (N·m)" for j in range(b_d.shape[1])]
    print(f"model error e = {e}; samples t >= {cfg.metrics.after} s: {len(idx)}")
    rms_tau = np.sqrt(np.mean(np.square(torque_err), axis=0))
    print("rms of the model's torque error e (H1 a + C1 q̇ + G1 + F q̇) per joint (N·m):",
          np.array2string(rms_tau, precision=2))  # fmt: skip
    print(f"cond(Φ): median {np.median(conds):.1f}, max {np.max(conds):.1f}")
    print(f"{'':10s} {'predicted mean':>15s} {'measured mean':>14s} {'predicted rms':>14s} "
          f"{'measured rms':>13s} {'correlation':>12s}")  # fmt: skip
    for j, name in enumerate(names):
        corr = np.corrcoef(predicted[:, j], measured[:, j])[0, 1]
        print(f"{name:10s} {predicted[:, j].mean():15.3f} {measured[:, j].mean():14.3f} "
              f"{np.sqrt(np.mean(predicted[:, j] ** 2)):14.3f} "
              f"{np.sqrt(np.mean(measured[:, j] ** 2)):13.3f} {corr:12.3f}")  # fmt: skip


if __name__ == "__main__":
    main(*sys.argv[1:])
