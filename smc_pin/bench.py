"""Step-cost benchmark: the control step and the simulated step against the Pinocchio floor.

``smc-pin bench`` (or ``python benchmarks/bench_step.py``) prints, per robot, the median and p99
of the control step (observer + controller + identifier + feedback filters) and of the full
simulated step (with the plant's RK4), the real-time factor at the control rate, and the floor:
the Pinocchio calls the step makes, timed bare in the same process on the same states. It is a
measurement, not a test: it asserts nothing.
"""

from __future__ import annotations

import gc
import json
import platform
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from smc_pin.config import apply_overrides, load_config, parse_config, read_yaml
from smc_pin.dynamics.interface import Array
from smc_pin.runner import Setup, build
from smc_pin.sim.simulation import ClosedLoop

REPO_CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def _loop(setup: Setup) -> ClosedLoop:
    return ClosedLoop(
        setup.plant, setup.controller, setup.observer, setup.identifier, setup.feedback,
        setup.observer_feedback, setup.reference, setup.settings,
    )  # fmt: skip


class _Floor:
    """The bare Pinocchio work of one step, on a private copy of the model.

    Control step: RNEA (controller), ABA (observer), 2 RNEA (identifier, at the current payload
    and 1 kg more), and a payload-inertia update before each (4). Plant: per RK4 substep 4 ABA,
    each after an inertia update. The copy keeps the timed loop's own model untouched.
    """

    def __init__(self, setup: Setup, substeps: int) -> None:
        robot = setup.robot
        self.model = pin.Model(robot.model)
        self.data = self.model.createData()
        self.joint = robot._payload_joint
        self.base, self.unit = robot._base_params, robot._unit_params
        self.substeps = substeps

    def time_ns(self, q: Array, v: Array, a: Array, u: Array) -> tuple[int, int]:
        """(control, plant) ns of the bare calls at one state."""
        model, data, j = self.model, self.data, self.joint
        base, unit, inertia = self.base, self.unit, pin.Inertia.FromDynamicParameters
        t0 = time.perf_counter_ns()
        model.inertias[j] = inertia(base + 1.1 * unit)
        pin.rnea(model, data, q, v, a)
        model.inertias[j] = inertia(base + 1.2 * unit)
        pin.aba(model, data, q, v, u)
        model.inertias[j] = inertia(base + 1.2 * unit)
        pin.rnea(model, data, q, v, a)
        model.inertias[j] = inertia(base + 2.2 * unit)
        pin.rnea(model, data, q, v, a)
        t1 = time.perf_counter_ns()
        for _ in range(self.substeps):
            for m in (1.0, 1.1, 1.1, 1.2):  # the four RK4 stages
                model.inertias[j] = inertia(base + m * unit)
                pin.aba(model, data, q, v, u)
        t2 = time.perf_counter_ns()
        return t1 - t0, t2 - t1


def bench_setup(setup: Setup, steps: int = 3000, warmup: int = 500) -> dict[str, float]:
    """Time ``steps`` samples of a built setup after ``warmup`` samples; the floor is timed at
    each sample right after it, so that both see the same machine (these VMs are noisy)."""
    setup.settings.duration = (warmup + steps) * setup.settings.control_dt
    loop = _loop(setup)
    for k in range(warmup):
        loop.advance_plant(k, loop.control(k))
    floor = _Floor(setup, loop.substeps)
    log = loop.log
    control, step = np.empty(steps), np.empty(steps)
    floor_control, floor_plant = np.empty(steps), np.empty(steps)
    gc.disable()  # as in ClosedLoop.run
    for i, k in enumerate(range(warmup, warmup + steps)):
        t0 = time.perf_counter_ns()
        u = loop.control(k)
        t1 = time.perf_counter_ns()
        loop.advance_plant(k, u)
        t2 = time.perf_counter_ns()
        control[i], step[i] = t1 - t0, t2 - t0
        floor_control[i], floor_plant[i] = floor.time_ns(
            log["q"][k], log["dq_hat"][k], log["ddq_ref"][k], log["u"][k]
        )
    gc.enable()
    fc, fp = float(np.median(floor_control)), float(np.median(floor_plant))
    floor_ns = fc + fp
    step_med = float(np.median(step))
    return {
        "n": setup.robot.nv,
        "control_us": float(np.median(control)) / 1e3,
        "control_p99_us": float(np.percentile(control, 99)) / 1e3,
        "step_us": step_med / 1e3,
        "step_p99_us": float(np.percentile(step, 99)) / 1e3,
        "floor_control_us": fc / 1e3,
        "floor_us": floor_ns / 1e3,
        "ratio": step_med / floor_ns,
        "control_ratio": float(np.median(control)) / fc,
        "realtime_factor": setup.settings.control_dt * 1e9 / step_med,
        "log_bytes_per_step": float(loop.bytes_per_step),
    }


def _config_setup(name: str, overrides: list[str]) -> Setup:
    cfg, base = load_config(REPO_CONFIGS / f"{name}.yaml", overrides)
    return build(cfg, base)


def chain_urdf(n: int) -> str:
    """A serial arm of n revolute joints (axes alternating y, x), 0.1 m links of 0.3 kg."""
    links, joints = ['<link name="base"/>'], []
    for i in range(n):
        links.append(
            f'<link name="l{i}"><inertial><origin xyz="0 0 0.05"/><mass value="0.3"/>'
            '<inertia ixx="3e-4" iyy="3e-4" izz="5e-5" ixy="0" ixz="0" iyz="0"/>'
            "</inertial></link>"
        )
        parent = "base" if i == 0 else f"l{i - 1}"
        axis = "0 1 0" if i % 2 == 0 else "1 0 0"
        z = 0.0 if i == 0 else 0.1
        joints.append(
            f'<joint name="j{i}" type="revolute"><parent link="{parent}"/><child link="l{i}"/>'
            f'<origin xyz="0 0 {z}"/><axis xyz="{axis}"/><dynamics damping="0.05"/>'
            f'<limit effort="1000" velocity="10" lower="-3.14" upper="3.14"/></joint>'
        )
    links.append('<link name="tool"/>')
    joints.append(
        f'<joint name="tool_joint" type="fixed"><parent link="l{n - 1}"/><child link="tool"/>'
        '<origin xyz="0 0 0.1"/></joint>'
    )
    return f'<robot name="chain{n}">{"".join(links)}{"".join(joints)}</robot>'


def _chain_setup(n: int, folder: Path) -> Setup:
    path = folder / f"chain{n}.urdf"
    path.write_text(chain_urdf(n))
    data = apply_overrides(read_yaml(REPO_CONFIGS / "ur5.yaml"), [])
    data["robot"] = {"urdf": str(path), "payload_frame": "tool"}
    data["plant"] = {"payload_mass": "0.2 + 0.05*exp(-t)", "disturbance": ["0.01*sin(3*t)"]}
    data["reference"] = {"sinusoid": {"offset": 0.1, "amplitude": 0.1, "frequency": 0.3,
                                      "phase": -1.5707963267948966}}  # fmt: skip
    return build(parse_config(data, f"chain{n}"), folder)


def run_benchmark(
    steps: int = 3000, chains: tuple[int, ...] = (2, 6, 12, 24, 40)
) -> dict[str, Any]:
    results: dict[str, Any] = {}
    for name in ("two_link", "ur5", "panda"):
        results[name] = bench_setup(_config_setup(name, ["model.error=0"]), steps=steps)
    with tempfile.TemporaryDirectory() as tmp:
        for n in chains:
            results[f"chain{n}"] = bench_setup(_chain_setup(n, Path(tmp)), steps=steps)
    return results


def format_table(results: dict[str, Any]) -> str:
    cols = [("n", "{:.0f}"), ("control_us", "{:.1f}"), ("control_p99_us", "{:.1f}"),
            ("step_us", "{:.1f}"), ("floor_us", "{:.1f}"), ("ratio", "{:.2f}"),
            ("realtime_factor", "{:.1f}"), ("log_bytes_per_step", "{:.0f}")]  # fmt: skip
    head = f"{'robot':10s}" + "".join(f"{c:>20s}" for c, _ in cols)
    lines = [head]
    for name, r in results.items():
        lines.append(f"{name:10s}" + "".join(f"{fmt.format(r[c]):>20s}" for c, fmt in cols))
    lines.append(
        f"(medians over the timed steps; µs; realtime_factor = 1 ms / step_us; machine: "
        f"{platform.processor() or platform.machine()}, Python {platform.python_version()}, "
        f"pin {pin.__version__})"
    )
    return "\n".join(lines)


def main(as_json: bool = False, steps: int = 3000) -> None:
    results = run_benchmark(steps=steps)
    if as_json:
        print(json.dumps(results, indent=2))
    else:
        print(format_table(results))
