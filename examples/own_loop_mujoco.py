"""Drive smc-pin's ObserverController from a loop you write: here a hand-written MuJoCo simulation
of the paper's two-link arm. On a real arm, the three MuJoCo lines of the loop become your
driver's: read the encoders, send the torque, wait for the next period.

    python examples/own_loop_mujoco.py [--duration 10]

The controller side is built from configs/two_link.yaml exactly as ``smc-pin run`` builds it; the
plant is the same URDF compiled by MuJoCo, with the scenario's payload and disturbance applied
by this loop. It reproduces ``smc-pin run configs/two_link.yaml --set plant.engine=mujoco``.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import mujoco
import numpy as np

from smc_pin import ObserverController, load_robot
from smc_pin.sim.plants.mujoco import compile_robot

REPO = Path(__file__).resolve().parents[1]


def simulate(duration: float = 10.0) -> dict[str, np.ndarray]:
    """The closed loop over ``duration`` seconds; returns the measured q and applied torque."""
    controller = ObserverController.from_config(
        REPO / "configs" / "two_link.yaml", [f"sim.duration={duration}"]
    )
    T = controller.period
    # the plant: the URDF compiled by MuJoCo, with a 1 kg payload body at the tip that we scale
    robot = load_robot(REPO / "urdf" / "two_link.urdf", payload_frame="tip")
    model, payload = compile_robot(robot)
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    model.opt.timestep = T
    data = mujoco.MjData(model)
    unit_inertia = model.body_inertia[payload].copy()

    q0 = np.zeros(2)
    data.qpos[:] = q0
    controller.reset(q0)  # x̂(0), Θ(0), η(0), p̂(0) as the config says
    steps = int(round(duration / T))
    log = {"t": np.arange(steps) * T, "q": np.zeros((steps, 2)), "u": np.zeros((steps, 2))}
    for k in range(steps):
        t = k * T
        q = data.qpos.copy()  # the measurement
        u = controller.update(t, q)  # the torque to hold until t + T
        # the world: payload m_p(t) = 3 + exp(-t/2) kg at the tip, d(t) on both joints (B_d = 1),
        # held over the step at its midpoint
        t_mid = t + T / 2
        m_p = 3.0 + math.exp(-0.5 * t_mid)
        d = -1.0 + 0.7 * math.sin(3.0 * t_mid)
        model.body_mass[payload] = m_p
        model.body_inertia[payload] = m_p * unit_inertia
        data.qfrc_applied[:] = u + d
        mujoco.mj_step(model, data)
        log["q"][k], log["u"][k] = q, u
    return log


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="seconds to simulate")
    args = parser.parse_args()
    log = simulate(args.duration)
    y_r = 0.0 * log["q"]
    y_r[:, 0] = -0.5 + 0.3 * np.sin(log["t"] - 0.3)  # configs/two_link.yaml's reference
    y_r[:, 1] = 0.7 * np.sin(2 * log["t"] + 0.3)
    late = log["t"] >= min(2.0, log["t"][-1] / 2)
    rms = np.sqrt(np.mean((log["q"][late] - y_r[late]) ** 2, axis=0))
    print(f"{len(log['t'])} samples; tracking rms after {log['t'][late][0]:.1f} s: "
          f"{rms[0]:.3e}, {rms[1]:.3e} rad")  # fmt: skip


if __name__ == "__main__":
    main()
