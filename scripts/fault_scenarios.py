"""Measure the fault scenarios the docs quote beside the Monte Carlo's collision sets.

    python scripts/fault_scenarios.py locks          # every joint of every shipped config locked
    python scripts/fault_scenarios.py loss-contact   # a 50% loss, then a contact 0.3-1.8 s later
    python scripts/fault_scenarios.py pairs          # two adjacent joints at 50% at once
    python scripts/fault_scenarios.py starters       # `smc-pin init` configs run fault-free
    python scripts/fault_scenarios.py double-contacts  # a second contact 0.05-0.3 s after one

Each prints one line per run (``--workers`` processes, default 2).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from multiprocessing import Pool
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "scripts"))

from fault_monte_carlo import collision_draw  # noqa: E402

from smc_pin.apps.init import starter_config  # noqa: E402
from smc_pin.apps.run import run  # noqa: E402
from smc_pin.dynamics.catalog import ARMS  # noqa: E402
from smc_pin.setup.build import load_setup  # noqa: E402

SHIPPED = ("two_link", "ur5", "panda", "kinova", "ur5_mujoco")


def _joints(config: str) -> list[str]:
    return list(
        load_setup(REPO / "configs" / f"{config}.yaml", ["sim.duration=0.01"]).robot.joint_names
    )


def _run(config: Path, overrides: list[str], faults: list[dict[str, Any]]) -> dict[str, Any]:
    setup = load_setup(config, ["viz.html=false", f"plant.faults={json.dumps(faults)}", *overrides])
    result, s = run(setup)
    err = np.abs(result.log["q"] - result.log["q_ref"])
    return {"summary": s, "err": err, "t": result.log["t"], "names": setup.robot.joint_names}


def lock(job: tuple[str, str, float | None]) -> str:
    config, joint, duration = job
    fault: dict[str, Any] = {"kind": "actuator", "t": 5.0, "joint": joint, "locked": True}
    if duration is not None:
        fault["duration"] = duration
    out = _run(REPO / "configs" / f"{config}.yaml", ["sensor.noise_std=1e-5", "sim.duration=8"],
               [fault])  # fmt: skip
    s, j = out["summary"], out["names"].index(joint)
    others = np.delete(out["err"][out["t"] >= 5.0], j, axis=1).max()
    e = s["faults"]["events"][0]
    return (
        f"{config} {joint} duration={duration} diverged={s['diverged']} "
        f"found={e['detected_kind']} after={e['delay']} others_max={others:.3f} "
        f"false_alarms={s['faults']['false_alarms']}"
    )


def loss_contact(job: tuple[str, int]) -> str:
    config, seed = job
    rng = np.random.default_rng(seed)
    names = _joints(config)
    loss = {
        "kind": "actuator",
        "t": 5.0,
        "joint": names[int(rng.integers(len(names)))],
        "gain": 0.5,
    }
    contact = collision_draw(config, seed)
    contact["t"] = round(float(rng.uniform(5.3, 6.8)), 4)
    overrides = ["sim.duration=8", "sensor.noise_std=1e-5", f"sensor.seed={seed}"]
    out = _run(REPO / "configs" / f"{config}.yaml", overrides, [loss, contact])
    s = out["summary"]
    ev = [(e["kind"], e["detected_kind"], e.get("loaded_joint")) for e in s["faults"]["events"]]
    return f"{config} {seed} events={ev} false_alarms={s['faults']['false_alarms']}"


def pair(job: tuple[str, str, str]) -> str:
    config, a, b = job
    faults = [{"kind": "actuator", "t": 5.0, "joint": j, "gain": 0.5} for j in (a, b)]
    out = _run(REPO / "configs" / f"{config}.yaml", ["sim.duration=8"], faults)
    s = out["summary"]
    ev = [(e["joint"], e["detected_kind"], e["magnitude_estimate"]) for e in s["faults"]["events"]]
    return (f"{config} {a}+{b} diverged={s['diverged']} tracking_max={max(s['tracking_max']):.3f}"
            f" events={ev} false_alarms={s['faults']['false_alarms']}")  # fmt: skip


def double_contact(job: tuple[str, int]) -> str:
    config, seed = job
    rng = np.random.default_rng(seed)
    first, second = collision_draw(config, seed), collision_draw(config, seed + 500)
    first["t"] = round(float(rng.uniform(3.0, 7.0)), 4)
    gap = float(rng.uniform(0.05, 0.3))
    second["t"] = round(first["t"] + first["duration"] + gap, 4)
    overrides = ["sensor.noise_std=1e-5", f"sensor.seed={seed}"]
    s = _run(REPO / "configs" / f"{config}.yaml", overrides, [first, second])["summary"]
    ev = [(e["joint"], e["loaded_joint"], e["detected_kind"], e["detected_joint"],
           None if e["delay"] is None else round(1e3 * e["delay"], 1))
          for e in s["faults"]["events"]]  # fmt: skip
    return (f"{config} {seed} gap={gap:.3f} diverged={s['diverged']} events={ev} "
            f"false_alarms={s['faults']['false_alarms']}")  # fmt: skip


def starter(job: tuple[str, float]) -> str:
    name, noise = job
    path = Path(tempfile.mkdtemp()) / f"{name}.yaml"
    path.write_text(starter_config(name))
    s = _run(path, [f"sensor.noise_std={noise}"], [])["summary"]
    return (
        f"{name} noise={noise} diverged={s['diverged']} false_alarms={s['faults']['false_alarms']}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "scenario", choices=["locks", "loss-contact", "pairs", "starters", "double-contacts"]
    )
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    if args.scenario == "locks":
        jobs: list[Any] = [(c, j, d) for c in SHIPPED for j in _joints(c) for d in (None, 1.0)]
        task: Any = lock
    elif args.scenario == "loss-contact":
        jobs, task = [(c, 6000 + i) for c in ("ur5", "panda") for i in range(20)], loss_contact
    elif args.scenario == "pairs":
        jobs = [(c, n[i], n[i + 1]) for c in ("ur5", "panda", "kinova", "ur5_mujoco")
                for n in [_joints(c)] for i in range(len(n) - 1)]  # fmt: skip
        task = pair
    elif args.scenario == "double-contacts":
        jobs = [(c, 9000 + i) for c in ("ur5", "panda", "kinova") for i in range(20)]
        task = double_contact
    else:
        jobs, task = [(a, z) for a in ARMS for z in (0.0, 1e-5)], starter
    with Pool(args.workers) as pool:
        for line in pool.imap(task, jobs, chunksize=1):
            print(line, flush=True)


if __name__ == "__main__":
    main()
