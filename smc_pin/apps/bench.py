"""Step-cost benchmark: the control step and the simulated step against the Pinocchio floor.

``smc-pin bench`` (or ``python benchmarks/bench_step.py``) prints, per robot, the median and p99
of the control step (observer + controller + identifier + feedback filters) and of the full
simulated step (with the plant), the real-time factor at the control rate, and the floor: the
Pinocchio calls the step makes (counted on the running loop: RNEA, ABA and payload-inertia
updates), timed bare in the same process on the same states, with their inputs prepared outside
the timed region. With ``--plant mujoco`` the plant's part of the floor is its bare ``mj_step``
calls, on a copy of its MuJoCo data. It is a measurement, not a test: it asserts nothing.
"""

from __future__ import annotations

import gc
import json
import os
import platform
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from smc_pin.apps.bench_floor import CallCounts, Floor, count_calls, reference_workload
from smc_pin.dynamics.interface import Array
from smc_pin.errors import SmcPinError
from smc_pin.setup.build import Setup, build
from smc_pin.setup.loading import apply_overrides, load_config, parse_config, read_yaml
from smc_pin.sim.plants import PLANTS
from smc_pin.sim.simulation import ClosedLoop

REPO_CONFIGS = Path(__file__).resolve().parents[2] / "configs"
#: samples run untimed before the timed ones (the observer's and the identifier's start)
WARMUP = 500


def _loop(setup: Setup) -> ClosedLoop:
    return setup.closed_loop()


# longer than ~60 lines: the timed region and its figures side by side, so that what is timed is
# what is printed
def bench_setup(
    setup: Setup, steps: int = 3000, warmup: int | None = None, block: int = 250,
    rewarm: int = 3,
) -> dict[str, float | str]:  # fmt: skip
    """Time ``steps`` samples of a built setup after ``warmup`` samples (None: ``WARMUP``, and
    past the end of the fault detection's warm-up: its samples take another path than the
    loop's steady state, learning the thresholds).

    The floor is timed in a tight loop over the same states, in blocks of ``block`` samples that
    alternate with the loop's, so that both see the same machine (these VMs are noisy). The
    first ``rewarm`` samples of each block run untimed: a control loop runs without such
    switches, and its first sample after one pays for the caches the other block evicted
    (measured: 77 µs against a 47 µs median on the Panda).
    """
    counting = 50
    warmup = _untimed(setup) if warmup is None else warmup
    blocks = -(-steps // max(block - rewarm, 1))
    total = steps + blocks * rewarm
    setup.settings.duration = (warmup + counting + total) * setup.settings.control_dt
    loop = _loop(setup)
    check, oc = loop.check, loop.controller
    for k in range(warmup):
        loop.advance_plant(k, loop.control(k))
        _refuse_diverged(check(k, oc.u_cmd))
    calls_control, calls_plant = count_calls(loop, warmup, counting)
    _refuse_diverged(check(warmup + counting - 1, oc.u_cmd))
    floor = Floor(setup, calls_control, calls_plant)
    first = warmup + counting
    control, step = np.full(total, np.nan), np.full(total, np.nan)
    floor_control, floor_plant = np.full(total, np.nan), np.full(total, np.nan)
    reference = np.full(total, np.nan)
    timed = np.zeros(total, dtype=bool)
    for b0 in range(0, total, block):
        timed[b0 + rewarm : b0 + block] = True
    timed[np.flatnonzero(timed)[steps:]] = False  # exactly ``steps`` timed samples
    gc.disable()  # as in ClosedLoop.run
    try:
        _timed_blocks(loop, floor, first, block, total, (control, step, reference),
                      (floor_control, floor_plant))  # fmt: skip
    finally:
        gc.enable()
    control, step, reference = control[timed], step[timed], reference[timed]
    fc, fp = float(np.median(floor_control[timed])), float(np.median(floor_plant[timed]))
    floor_ns = fc + fp
    step_med = float(np.median(step))
    return {
        "n": setup.robot.nv,
        "timed_steps": int(timed.sum()),
        "control_us": float(np.median(control)) / 1e3,
        "control_p99_us": float(np.percentile(control, 99)) / 1e3,
        "control_p99_over_p50": float(np.percentile(control, 99) / np.median(control)),
        "reference_p99_over_p50": float(np.percentile(reference, 99) / np.median(reference)),
        "step_us": step_med / 1e3,
        "step_p99_us": float(np.percentile(step, 99)) / 1e3,
        "floor_control_us": fc / 1e3,
        "floor_us": floor_ns / 1e3,
        "ratio": step_med / floor_ns,
        "control_ratio": float(np.median(control)) / fc,
        "realtime_factor": setup.settings.control_dt * 1e9 / step_med,
        "log_bytes_per_step": float(loop.bytes_per_step),
        "calls_control": CallCounts.describe(floor.control),
        "calls_plant": (
            f"{floor.mj_steps} mj_step"
            if floor.mujoco is not None
            else CallCounts.describe(floor.plant)
        ),
    }


class BenchDiverged(SmcPinError):
    """The benchmarked loop diverged: its timings would be those of a broken run."""


def _refuse_diverged(reason: str) -> None:
    if reason:
        raise BenchDiverged(f"the loop diverged ({reason}): not timed")


def _timed_blocks(
    loop: ClosedLoop,
    floor: Floor,
    first: int,
    block: int,
    total: int,
    loop_times: tuple[Array, Array, Array],
    floor_times: tuple[Array, Array],
) -> None:
    """Blocks of ``block`` samples from ``first``: the loop's (control, step), the reference
    workload's and the floor's times, in ns, into the arrays given. Each sample's state is
    checked as :meth:`ClosedLoop.run` checks it, outside the timed region."""
    control, step, reference = loop_times
    floor_control, floor_plant = floor_times
    control_sample, advance = loop.control, loop.plant.advance  # as ClosedLoop.run calls them
    check, oc, log, x = loop.check, loop.controller, loop.log, np.ones(loop.plant.nv)
    for b0 in range(0, total, block):
        ks = range(first + b0, first + min(b0 + block, total))
        for i, k in enumerate(ks, start=b0):
            t0 = time.perf_counter_ns()
            u = control_sample(k)
            t1 = time.perf_counter_ns()
            advance(u)
            t2 = time.perf_counter_ns()
            control[i], step[i] = t1 - t0, t2 - t0
            _refuse_diverged(check(k, oc.u_cmd))
        for i in range(b0, b0 + len(ks)):
            t0 = time.perf_counter_ns()
            reference_workload(x, x)
            reference[i] = time.perf_counter_ns() - t0
        for i, k in enumerate(ks, start=b0):
            floor_control[i], floor_plant[i] = floor.time_ns(
                log["q"][k], log["dq_hat"][k], log["ddq_ref"][k], log["u"][k]
            )


def _untimed(setup: Setup) -> int:
    """The samples before the timed ones: ``WARMUP``, or past the detection's warm-up (its
    thresholds learnt) and ``WARMUP`` more."""
    detector = setup.controller.detector
    if detector is None or detector.given is not None:
        return WARMUP
    return int(round(detector.warmup[1] / setup.settings.control_dt)) + WARMUP


def _config_setup(name: str, overrides: list[str]) -> Setup:
    """A shipped config with ``overrides``."""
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


#: the generated chains run the paper's scheme (eq. 32, no residual): the same algorithm at every
#: n. With the UR5's residual compensation the light 24- and 40-joint chains diverge.
CHAIN_SCHEME = (
    "identifier.method=paper", "controller.residual_compensation=false", "detection.enabled=false"
)  # fmt: skip


def _chain_setup(n: int, folder: Path, overrides: Sequence[str] = ()) -> Setup:
    """A generated chain of n joints on the UR5's config (gains, timing), with its own
    reference, payload and disturbance, on :data:`CHAIN_SCHEME` unless ``overrides`` say
    otherwise."""
    path = folder / f"chain{n}.urdf"
    path.write_text(chain_urdf(n))
    data = apply_overrides(read_yaml(REPO_CONFIGS / "ur5.yaml"), [*CHAIN_SCHEME, *overrides])
    data["robot"] = {"urdf": str(path), "payload_frame": "tool"}
    data["plant"].update(payload_mass="0.2 + 0.05*exp(-t)", disturbance=["0.01*sin(3*t)"])
    data["reference"] = {"sinusoid": {"offset": 0.1, "amplitude": 0.1, "frequency": 0.3,
                                      "phase": -1.5707963267948966}}  # fmt: skip
    return build(parse_config(data, f"chain{n}"), folder)


ROBOTS = ("two_link", "ur5", "panda")
CHAINS = (2, 6, 12, 24, 40)


PLANT_ENGINES = PLANTS.names()


def run_benchmark(
    steps: int = 3000,
    robots: tuple[str, ...] = ROBOTS,
    chains: tuple[int, ...] = CHAINS,
    plant: str = "pinocchio",
    overrides: Sequence[str] = (),
) -> dict[str, Any]:
    """Benchmark the shipped configs named in ``robots`` (exact model) and generated chains, on
    the ``plant`` engine, each with ``overrides`` (``--set`` strings)."""
    results: dict[str, Any] = {}
    engine = [f"plant.engine={plant}", *overrides]

    def timed(setup: Setup) -> dict[str, Any]:
        try:
            return bench_setup(setup, steps=steps)
        except BenchDiverged as exc:  # said in its row; the other robots are still timed
            return {"n": setup.robot.nv, "diverged": str(exc)}

    for name in robots:
        results[name] = timed(_config_setup(name, ["model.error=0", *engine]))
    with tempfile.TemporaryDirectory() as tmp:
        for n in chains:
            results[f"chain{n}"] = timed(_chain_setup(n, Path(tmp), engine))
    return results


def format_table(results: dict[str, Any]) -> str:
    cols = [("n", "{:.0f}"), ("control_us", "{:.1f}"), ("control_p99_us", "{:.1f}"),
            ("step_us", "{:.1f}"), ("floor_us", "{:.1f}"), ("ratio", "{:.2f}"),
            ("realtime_factor", "{:.1f}"), ("log_bytes_per_step", "{:.0f}"),
            ("reference_p99_over_p50", "{:.2f}")]  # fmt: skip
    head = f"{'robot':10s}" + "".join(f"{c:>{len(c) + 2}s}" for c, _ in cols)
    lines = [head]
    for name, r in results.items():
        if "diverged" in r:
            lines.append(f"{name:10s}{r['n']:>3d}  {r['diverged']}")
            continue
        lines.append(
            f"{name:10s}" + "".join(f"{fmt.format(r[c]):>{len(c) + 2}s}" for c, fmt in cols)
        )
    calls = {
        (r["calls_control"], r["calls_plant"]) for r in results.values() if "diverged" not in r
    }
    for control, plant in sorted(calls):
        lines.append(f"floor calls per sample: control {control}; plant {plant}")
    lines.append(
        "(reference_p99_over_p50: p99/p50 of ~40 µs of plain numpy work timed in the same blocks, "
        "the jitter the machine adds to any p99)"
    )
    lines.append(
        f"(medians over the timed steps; µs; realtime_factor = 1 ms / step_us; machine: "
        f"{platform.processor() or platform.machine()}, Python {platform.python_version()}, "
        f"pin {pin.__version__})"
    )
    return "\n".join(lines)


def pin_to_cpu(cpu: int) -> None:
    """Run this process on one CPU only (Linux), as a real-time control loop would be."""
    if not hasattr(os, "sched_setaffinity"):
        raise SmcPinError("--cpu: this platform cannot pin a process to a CPU")
    allowed = sorted(os.sched_getaffinity(0))
    if cpu not in allowed:
        raise SmcPinError(f"--cpu {cpu}: allowed CPUs are {allowed}")
    os.sched_setaffinity(0, {cpu})


def main(
    as_json: bool = False,
    steps: int = 3000,
    robots: tuple[str, ...] = ROBOTS,
    chains: tuple[int, ...] = CHAINS,
    cpu: int | None = None,
    plant: str = "pinocchio",
    overrides: Sequence[str] = (),
) -> None:
    if plant not in PLANT_ENGINES:
        raise SmcPinError(f"--plant {plant!r}: allowed {', '.join(PLANT_ENGINES)}")
    if steps < 1:
        raise SmcPinError(f"--steps: at least 1 timed step per robot, got {steps}")
    unknown = [r for r in robots if not (REPO_CONFIGS / f"{r}.yaml").is_file()]
    if unknown:
        shipped = sorted(p.stem for p in REPO_CONFIGS.glob("*.yaml"))
        raise SmcPinError(f"--robots: no shipped config {unknown}; allowed: {', '.join(shipped)}")
    if cpu is not None:
        pin_to_cpu(cpu)
    results = run_benchmark(
        steps=steps, robots=robots, chains=chains, plant=plant, overrides=overrides
    )
    if as_json:
        print(json.dumps(results, indent=2))
    else:
        print(format_table(results))
        print(f"(plant: {plant}" + (f"; --set {' '.join(overrides)})" if overrides else ")"))
        if cpu is not None:
            print(f"(pinned to CPU {cpu})")
    diverged = [name for name, r in results.items() if "diverged" in r]
    if diverged:  # after every row is printed: what was timed is kept
        raise BenchDiverged(f"{', '.join(diverged)}: the loop diverged, not timed (see above)")


def parse_list(text: str) -> tuple[str, ...]:
    """``"a,b"`` -> ("a", "b"); ``""`` -> ()."""
    return tuple(x.strip() for x in text.split(",") if x.strip())


def parse_chains(text: str) -> tuple[int, ...]:
    try:
        counts = tuple(int(x) for x in parse_list(text))
    except ValueError:
        raise SmcPinError(
            f"--chains: expected comma-separated joint counts, got {text!r}"
        ) from None
    if any(n < 1 for n in counts):
        raise SmcPinError(f"--chains: a chain has at least 1 joint, got {text!r} ('' for no chain)")
    return counts
