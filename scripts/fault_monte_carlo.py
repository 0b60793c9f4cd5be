"""Measure fault detection: collisions drawn at random on the UR5 and the Panda, actuator faults
on every joint of every shipped config, NaN bursts, and the threshold's trade-off.

    python scripts/fault_monte_carlo.py [--draws 100] [--out docs/data/faults.json] [--workers 2]

Every run is a 10 s `configs/<robot>.yaml` with `detection.enabled`, 1e-5 rad encoder noise, the
config's d(t) and a payload step at t = 6.5 s on top of its m_p(t). A collision: a link drawn
among the moving ones, a point within 5 cm of its frame, a direction uniform on the sphere,
10-60 N, a half-sine of 50-200 ms starting in [3, 9] s. It prints the figures and writes them
(with every draw) as JSON; `--plot` draws the trade-off figure from that JSON.
"""

from __future__ import annotations

import argparse
import json
import sys
from multiprocessing import Pool
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from smc_pin.apps.run import run  # noqa: E402
from smc_pin.setup.build import load_setup  # noqa: E402
from smc_pin.setup.loading import load_config  # noqa: E402

ROBOTS = ("ur5", "panda")
SHIPPED = ("two_link", "ur5", "panda", "kinova", "ur5_mujoco")
FACTORS = (2.0, 3.0, 4.0, 6.0, 8.0)


def base_overrides(config: str, noise: bool = True) -> list[str]:
    cfg, _ = load_config(REPO / "configs" / f"{config}.yaml")
    out = ["detection.enabled=true"]
    if noise:
        out.append("sensor.noise_std=1e-5")
    if config in ROBOTS:
        out.append(f"plant.payload_mass={cfg.plant.payload_mass} + 0.8*step(t - 6.5)")
    return out


def collision_draw(robot: str, seed: int) -> dict[str, Any]:
    rng = np.random.default_rng(seed)
    setup = load_setup(REPO / "configs" / f"{robot}.yaml", ["sim.duration=0.01"])
    model = setup.robot.model
    links = [f.name for f in model.frames
             if f.parentJoint > 0 and f.type == __import__("pinocchio").FrameType.BODY]  # fmt: skip
    frame = links[int(rng.integers(len(links)))]
    direction = rng.standard_normal(3)
    direction /= np.linalg.norm(direction)
    force = (rng.uniform(10, 60) * direction).tolist()
    point = rng.uniform(-0.05, 0.05, 3).tolist()
    return {
        "kind": "collision", "t": round(float(rng.uniform(3, 9)), 4),
        "duration": round(float(rng.uniform(0.05, 0.2)), 4), "frame": frame,
        "force": force, "point": point,
    }  # fmt: skip


def one_run(job: dict[str, Any]) -> dict[str, Any]:
    overrides = [*base_overrides(job["config"], job.get("noise", True)), *job.get("extra", [])]
    overrides.append(f"sensor.seed={job['seed']}")
    if job.get("fault") is not None:
        overrides.append(f"plant.faults=[{json.dumps(job['fault'])}]")
    setup = load_setup(REPO / "configs" / f"{job['config']}.yaml", overrides)
    result, s = run(setup)
    t, log = result.log["t"], result.log
    err = np.abs(log["q"] - log["q_ref"])
    out = {**job, "diverged": s["diverged"], "faults": s.get("faults")}
    after = job.get("after", 2.0)
    window = t >= after
    out["tracking_max"] = float(err[window].max()) if window.any() else None
    return out


def _pool(jobs: list[dict[str, Any]], workers: int) -> list[dict[str, Any]]:
    with Pool(workers) as pool:
        return pool.map(one_run, jobs, chunksize=1)


def collisions(
    draws: int, workers: int, factor: float = 4.0, clean: int = 20, first_seed: int = 1000
) -> dict[str, Any]:
    out = {}
    for robot in ROBOTS:
        jobs = [{"config": robot, "seed": first_seed + i,
                 "fault": collision_draw(robot, first_seed + i),
                 "extra": [f"detection.factor={factor}"]} for i in range(draws)]  # fmt: skip
        jobs += [{"config": robot, "seed": first_seed + 4000 + i, "fault": None,
                  "extra": [f"detection.factor={factor}"]} for i in range(clean)]  # fmt: skip
        runs = _pool(jobs, workers)
        faulty = [r for r in runs if r["fault"] is not None]
        events = [r["faults"]["events"][0] for r in faulty]
        delays = [e["delay"] for e in events if e["delay"] is not None]
        out[robot] = {
            "draws": len(faulty),
            "detected_30ms": sum(d <= 0.03 for d in delays) / len(faulty),
            "detected": len(delays) / len(faulty),
            "delay_median_ms": 1e3 * float(np.median(delays)) if delays else None,
            "delay_p95_ms": 1e3 * float(np.percentile(delays, 95)) if delays else None,
            "isolated": sum(
                e["detected_joint"] == e["loaded_joint"]
                for e in events
                if e["detected_t"] is not None
            )
            / len(faulty),  # fmt: skip
            "classified_collision": sum(e["detected_kind"] == "collision" for e in events)
            / len(faulty),
            "false_alarms_in_fault_runs": sum(r["faults"]["false_alarms"] for r in faulty),
            "fault_free_runs": clean,
            "fault_free_runs_with_false_alarm": sum(
                r["faults"]["false_alarms"] > 0 for r in runs if r["fault"] is None
            ),
            "diverged": sum(r["diverged"] for r in runs),
            "runs": runs,
        }
    return out


def actuators(workers: int) -> list[dict[str, Any]]:
    jobs = []
    for config in SHIPPED:
        setup = load_setup(REPO / "configs" / f"{config}.yaml", ["sim.duration=0.01"])
        for joint in setup.robot.joint_names:
            fault = {"kind": "actuator", "t": 5.0, "joint": joint, "gain": 0.5}
            jobs.append({"config": config, "seed": 1, "fault": fault, "noise": False,
                         "after": 6.0})  # fmt: skip
        jobs.append({"config": config, "seed": 1, "fault": None, "noise": False, "after": 6.0})
    runs = _pool(jobs, workers)
    clean = {r["config"]: r["tracking_max"] for r in runs if r["fault"] is None}
    rows = []
    for r in runs:
        if r["fault"] is None:
            continue
        e = r["faults"]["events"][0]
        rows.append(
            {
                "config": r["config"],
                "joint": r["fault"]["joint"],
                "diverged": r["diverged"],
                "detected_kind": e["detected_kind"],
                "delay": e["delay"],
                # from the fault to its classification (and accommodation)
                "classified_delay": (
                    None if e["classified_t"] is None else e["classified_t"] - e["t"]
                ),
                "gain": e["magnitude_estimate"] if e["detected_kind"] == "actuator" else None,
                "tracking_ratio": (
                    r["tracking_max"] / clean[r["config"]]
                    if r["tracking_max"] is not None
                    else None
                ),  # fmt: skip
                "false_alarms": r["faults"]["false_alarms"],
            }
        )
    return rows


def nan_bursts(workers: int) -> list[dict[str, Any]]:
    jobs = []
    for config in SHIPPED:
        setup = load_setup(REPO / "configs" / f"{config}.yaml", ["sim.duration=0.01"])
        joint = setup.robot.joint_names[0]
        fault = {"kind": "sensor", "t": 5.0, "joint": joint, "mode": "nan", "duration": 0.005}
        jobs.append({"config": config, "seed": 1, "fault": fault, "noise": False})
        jobs.append({"config": config, "seed": 1, "fault": None, "noise": False})
    runs = _pool(jobs, workers)
    clean = {r["config"]: r["tracking_max"] for r in runs if r["fault"] is None}
    return [{"config": r["config"], "ratio": r["tracking_max"] / clean[r["config"]],
             "diverged": r["diverged"], "detected": r["faults"]["events"][0]["detected_kind"]}
            for r in runs if r["fault"] is not None]  # fmt: skip


def tradeoff(draws: int, clean: int, workers: int) -> list[dict[str, Any]]:
    rows = []
    for factor in FACTORS:
        res = collisions(draws, workers, factor, clean)
        for robot, r in res.items():
            rows.append({"robot": robot, "factor": factor, "detected_30ms": r["detected_30ms"],
                         "delay_median_ms": r["delay_median_ms"],
                         "false_alarm_runs": r["fault_free_runs_with_false_alarm"],
                         "false_alarms_in_fault_runs": r["false_alarms_in_fault_runs"],
                         "runs": r["draws"] + r["fault_free_runs"]})  # fmt: skip
    return rows


def plot(data: dict[str, Any], path: Path) -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, 3.6))
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.16, top=0.88, wspace=0.3)
    ax1, ax2 = fig.subplots(1, 2)
    for robot in ROBOTS:
        rows = [r for r in data["tradeoff"] if r["robot"] == robot]
        f = [r["factor"] for r in rows]
        ax1.plot(f, [100 * r["detected_30ms"] for r in rows], "o-", label=robot)
        fa = [100 * (r["false_alarm_runs"] + r["false_alarms_in_fault_runs"] > 0 and
                     (r["false_alarm_runs"] + r["false_alarms_in_fault_runs"]) / r["runs"])
              for r in rows]  # fmt: skip
        ax2.plot(f, fa, "o-", label=robot)
    ax1.set_xlabel("detection.factor (threshold / warm-up floor)")
    ax1.set_ylabel("collisions detected within 30 ms (%)")
    ax2.set_xlabel("detection.factor (threshold / warm-up floor)")
    ax2.set_ylabel("false alarms per run (%)")
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
        ax.legend()
    fig.suptitle("The threshold's trade-off: 10-60 N collisions, 1e-5 rad encoder noise")
    fig.savefig(path, dpi=110)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--draws", type=int, default=100)
    parser.add_argument("--clean", type=int, default=20)
    parser.add_argument("--tradeoff-draws", type=int, default=30)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument(
        "--first-seed",
        type=int,
        default=1000,
        help="the collision draws' first seed (fault-free runs: + 4000)",
    )
    parser.add_argument(
        "--collisions-only",
        action="store_true",
        help="only the collision draws (printed and written)",
    )
    parser.add_argument("--out", default=str(REPO / "docs" / "data" / "faults.json"))
    parser.add_argument("--plot", action="store_true", help="only draw the figure from --out")
    args = parser.parse_args()
    out = Path(args.out)
    if args.plot:
        plot(json.loads(out.read_text()), REPO / "docs" / "figures" / "fault_tradeoff.png")
        return
    data: dict[str, Any] = {
        "collisions": collisions(args.draws, args.workers, 4.0, args.clean, args.first_seed)
    }
    for robot, r in data["collisions"].items():
        print(robot, {k: v for k, v in r.items() if k != "runs"}, flush=True)
    if args.collisions_only:
        out.write_text(json.dumps(data, indent=1, default=float) + "\n")
        return
    data["actuators"] = actuators(args.workers)
    for row in data["actuators"]:
        print("actuator", row, flush=True)
    data["nan_bursts"] = nan_bursts(args.workers)
    for row in data["nan_bursts"]:
        print("nan burst", row, flush=True)
    data["tradeoff"] = tradeoff(args.tradeoff_draws, 10, args.workers)
    for row in data["tradeoff"]:
        print("tradeoff", row, flush=True)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(data, indent=1, default=float) + "\n")
    plot(data, REPO / "docs" / "figures" / "fault_tradeoff.png")
    print(f"wrote {out}", file=sys.stderr)


if __name__ == "__main__":
    main()
