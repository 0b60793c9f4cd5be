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

from smc_pin.apps.run import build, run
from smc_pin.setup.loading import load_config
from smc_pin.sim.metrics import predicted_identification_bias


def main(config: str = "configs/two_link.yaml") -> None:
    cfg, base = load_config(Path(config))
    setup = build(cfg, base)
    result, _ = run(setup)
    b_d = setup.scenario.disturbance_input
    bias = predicted_identification_bias(
        setup.plant.model, result.log, b_d, cfg.model.error, cfg.sim.control_dt, cfg.metrics.after
    )
    pred, meas = bias["predicted"], bias["measured"]
    names = ["m_p (kg)"] + [f"d{j + 1} (N·m)" for j in range(b_d.shape[1])]
    print(f"model error e = {cfg.model.error}; samples t >= {cfg.metrics.after} s: {len(pred)}")
    print("rms of the model's torque error e (H1 a + C1 q̇ + G1 + F q̇) per joint (N·m):",
          np.array2string(bias["torque_error_rms"], precision=2))  # fmt: skip
    print(f"cond(Φ): median {np.median(bias['cond']):.1f}, max {np.max(bias['cond']):.1f}")
    print(f"{'':10s} {'predicted mean':>15s} {'measured mean':>14s} {'predicted rms':>14s} "
          f"{'measured rms':>13s} {'correlation':>12s}")  # fmt: skip
    for j, name in enumerate(names):
        rms_p, rms_m = np.sqrt(np.mean(pred[:, j] ** 2)), np.sqrt(np.mean(meas[:, j] ** 2))
        print(f"{name:10s} {pred[:, j].mean():15.3f} {meas[:, j].mean():14.3f} {rms_p:14.3f} "
              f"{rms_m:13.3f} {bias['correlation'][j]:12.3f}")  # fmt: skip


if __name__ == "__main__":
    main(*sys.argv[1:])
