"""Fault detection in a loop you write: the shipped UR5 controller driven by a hand-written MuJoCo
simulation that a real arm's faults happen to. The loop pushes the forearm, spoils five encoder
samples, runs late and misses a sample, and halves the elbow's torque; the controller detects,
rides through and accommodates, and a callback of the loop's own hears of each detection.

    python examples/own_loop_faults.py [--duration 9]

On a real arm the MuJoCo lines become your driver's (read the encoders, send the torque, wait
for the next period) and the faults are the world's. The controller is built from
configs/ur5.yaml exactly as ``smc-pin run`` builds it (detection on, thresholds learnt over its
warm-up, 0.5-1.5 s: the loop injects nothing before 2 s).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import mujoco
import numpy as np

from smc_pin import ObserverController, load_robot
from smc_pin.control.detection import Detection
from smc_pin.sim.plants.mujoco import compile_robot

REPO = Path(__file__).resolve().parents[1]
PUSH = (3.0, 0.15, "forearm_link", np.array([0.0, 0.0, -40.0]))  # t, s, body, N (world)
NAN_BURST = (4.0, 5)  # t, samples
LATE = (5.0, 0.2)  # t, periods late (scheduling jitter), and the sample after it is missed
ELBOW_LOSS = (6.0, 2, 0.5)  # t, joint, gain


def simulate(duration: float = 9.0) -> dict:
    """The closed loop; returns the detections (as the callback heard them), the tracking error
    and the controller's loop counters."""
    heard: list[tuple[float, str, str | None]] = []

    def on_detection(d: Detection) -> None:  # the loop's own reaction: here, a log line
        heard.append((d.t, d.kind, d.joint_name))

    controller = ObserverController.from_config(
        REPO / "configs" / "ur5.yaml", [f"sim.duration={duration}", "detection.enabled=true"]
    )
    controller.on_detection = on_detection
    T = controller.period
    # the world: the UR5 compiled by MuJoCo, its joints' viscous friction, 2 kg on the flange
    robot = load_robot("ur5", payload_frame="tool0", payload_com=[0.0, 0.0, 0.05])
    model, payload = compile_robot(robot)
    model.opt.timestep = T
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    model.dof_damping[:] = [2.0, 2.0, 1.5, 0.5, 0.5, 0.5]  # configs/ur5.yaml's robot.friction
    model.body_mass[payload] = 2.0
    model.body_inertia[payload] *= 2.0
    data = mujoco.MjData(model)
    pushed = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, PUSH[2])

    steps = int(round(duration / T))
    t_grid = np.arange(steps) * T
    y_r = controller.reference.sample(t_grid)[0]
    data.qpos[:] = y_r[0]
    controller.reset(y_r[0])
    error = np.zeros(steps)
    u = np.zeros(robot.nv)
    for k in range(steps):
        t = t_grid[k]
        q = data.qpos.copy()  # the encoders
        if NAN_BURST[0] <= t < NAN_BURST[0] + NAN_BURST[1] * T:
            q[1] = math.nan  # a bus glitch: no value for the shoulder
        late = LATE[0] <= t < LATE[0] + T
        skipped = LATE[0] + T <= t < LATE[0] + 2 * T
        if not skipped:  # (the sample after the late one never reaches the controller)
            u = np.array(controller.update(t + (LATE[1] * T if late else 0.0), q))
        applied = u.copy()
        if t >= ELBOW_LOSS[0]:
            applied[ELBOW_LOSS[1]] *= ELBOW_LOSS[2]  # the elbow's drive delivers half
        data.qfrc_applied[:] = applied
        data.xfrc_applied[:] = 0.0
        if PUSH[0] <= t < PUSH[0] + PUSH[1]:  # a half-sine push on the forearm
            data.xfrc_applied[pushed, :3] = PUSH[3] * math.sin(math.pi * (t - PUSH[0]) / PUSH[1])
        mujoco.mj_step(model, data)
        error[k] = np.abs(q - y_r[k])[np.isfinite(q)].max()
    return {
        "heard": heard,
        "detections": controller.detections,
        "t": t_grid,
        "error": error,
        "missed_samples": controller.missed_samples,
        "bad_samples": controller.bad_samples,
        "gains": controller.actuator_gains,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=9.0, help="seconds to simulate")
    args = parser.parse_args()
    out = simulate(args.duration)
    for t, kind, joint in out["heard"]:
        print(f"on_detection: t = {t:.3f} s  {kind:<9} {joint or ''}")
    for d in out["detections"]:
        print(f"detection   : t = {d.t:.3f} s  {d.kind:<9} {d.joint_name or ''}  "
              f"magnitude {d.magnitude:.3g}")  # fmt: skip
    t, err = out["t"], out["error"]
    for a, b in ((2.0, 3.0), (3.0, 6.0), (6.5, t[-1] + 1.0)):
        window = (t >= a) & (t < b)
        if window.any():
            print(f"tracking max over [{a:g}, {min(b, t[-1]):g}) s: {err[window].max():.2e} rad")
    print(f"missed samples {out['missed_samples']}, bad samples {out['bad_samples']}, "
          f"accommodated gains {out['gains']}")  # fmt: skip


if __name__ == "__main__":
    main()
