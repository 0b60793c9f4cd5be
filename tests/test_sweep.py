"""smc-pin sweep on a Dask LocalCluster: complete, equal to serial runs, failures, resume."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from smc_pin import ConfigError
from smc_pin.apps.run import build, run
from smc_pin.apps.sweep import (
    Distribution,
    overrides_of,
    parse_grid,
    parse_random,
    plan_runs,
    run_id,
    run_sweep,
    split_values,
    sweep,
    write_report,
)
from smc_pin.apps.sweep_report import _fault_lines
from smc_pin.setup.loading import load_config

from .conftest import REPO

pytestmark = pytest.mark.slow  # full runs, the browser or a cluster: CI runs them

CONFIG = REPO / "configs" / "two_link.yaml"
BASE = ["sim.duration=2.5", "model.error=0"]


def test_grid_values_split_outside_brackets():
    assert split_values("1, 2,[3, 4],'a,b'") == ["1", "2", "[3, 4]", "'a,b'"]
    grid = parse_grid(["controller.psi=10,20", "plant.q0=[0,0],[0.1,0]"])
    assert grid == {"controller.psi": [10, 20], "plant.q0": [[0, 0], [0.1, 0]]}
    with pytest.raises(ConfigError, match="KEY=V1"):
        parse_grid(["nokey"])


def test_random_draws_are_seeded_and_parsed_without_eval():
    dists = parse_random(["model.error=uniform(0, 0.2)", "observer.k=choice(5, 10)"])
    a = plan_runs({"controller.psi": [10, 20]}, dists, seeds=3)
    b = plan_runs({"controller.psi": [10, 20]}, dists, seeds=3)
    assert a == b and len(a) == 6
    assert all(0 <= r["model.error"] <= 0.2 and r["observer.k"] in (5, 10) for r in a)
    assert [r["sensor.seed"] for r in a] == [0, 1, 2, 0, 1, 2]
    for bad in ["uniform(1)", "__import__('os')", "gauss(0,1)", "loguniform(0, 1)"]:
        with pytest.raises(ConfigError):
            Distribution.parse(bad)


@pytest.fixture(scope="module")
def small_sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep")
    runs = plan_runs(parse_grid(["controller.psi=10,20", "observer.gamma2=5000,200000"]), {}, 0)
    rows, interrupted = sweep(CONFIG, runs, out, base_overrides=BASE, workers=2,
                              progress=False, echo=lambda s: None)  # fmt: skip
    return out, runs, rows, interrupted


def test_sweep_results_are_complete_and_equal_serial_runs(small_sweep):
    out, runs, rows, interrupted = small_sweep
    assert not interrupted and len(rows) == len(runs) == 4
    good = [r for r in rows if not r["error"]]
    assert len(good) == 2
    for row in good:
        values = {k[4:]: v for k, v in row.items() if k.startswith("set:")}
        cfg, base = load_config(CONFIG, [*BASE, *overrides_of(values)])
        _, serial = run(build(cfg, base))
        assert row["tracking_max_max"] == max(serial["tracking_max"])
        assert row["payload_error_rms"] == serial["payload_error_rms"]
        assert (out / "runs" / row["run"] / "summary.json").is_file()


def test_a_failing_run_is_a_row_with_its_error(small_sweep):
    _, _, rows, _ = small_sweep
    failed = [r for r in rows if r["error"]]
    assert len(failed) == 2 and all("observer.gamma2" in r["error"] for r in failed)
    assert all(r["set:observer.gamma2"] == 200000 for r in failed)


def test_report_files(small_sweep, tmp_path):
    out, _, rows, _ = small_sweep
    files = {p.name for p in write_report(tmp_path, rows, ["controller.psi", "observer.gamma2"],
                                          "tracking_max_max")}  # fmt: skip
    assert {"sweep.csv", "sweep.md", "sweep_controller.psi.png"} <= files
    md = (tmp_path / "sweep.md").read_text()
    # 4 runs: one table (best and worst would list the same rows), and the failures
    assert "## All runs, best first" in md and "## Worst" not in md and "## Failed" in md


def test_resume_skips_finished_runs(small_sweep):
    out, runs, rows, _ = small_sweep
    victim = out / "runs" / rows[0]["run"] / "summary.json"
    keep = out / "runs" / rows[1]["run"] / "summary.json"
    victim.unlink()
    before = keep.stat().st_mtime_ns
    messages = []
    again, _ = sweep(CONFIG, runs, out, base_overrides=BASE, workers=1, progress=False,
                     echo=messages.append)  # fmt: skip
    assert any("3 of 4 runs already done" in m for m in messages)
    assert keep.stat().st_mtime_ns == before and victim.is_file()
    assert [r["run"] for r in again] == [run_id(v) for v in runs]


def test_ctrl_c_keeps_the_finished_rows(tmp_path):
    out = tmp_path / "sw"
    cmd = [sys.executable, "-m", "smc_pin", "sweep", str(CONFIG), "--grid",
           "controller.psi=10,11,12,13,14,15,16,17,18,19,20,21", "--workers", "1",
           "--out", str(out), "--set", "sim.duration=4"]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(list(out.glob("runs/*/summary.json"))) < 2:
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    lines = (out / "sweep.csv").read_text().strip().splitlines()
    finished = [json.loads(p.read_text()) for p in out.glob("runs/*/summary.json")]
    # every run that finished on disk is a row, even one whose result was still in flight
    assert 2 <= len(lines) - 1 == len(finished) < 12
    assert all(np.isfinite(r["tracking_max_max"]) for r in finished)


def test_a_sweep_of_collision_draws_reports_what_the_detection_found(tmp_path):
    # the sweep's metric check runs a few samples of the config: injected faults come later,
    # which it refused (a config with faults could not be swept)
    out = tmp_path / "faults"
    fault = ("plant.faults=[{kind: collision, t: 3, duration: 0.1, frame: link2, "
             "force: [0, 0, 1], magnitude: 10, point: [0, 0, 0]}]")  # fmt: skip
    random = [
        "plant.faults[0].magnitude=uniform(5, 80)",
        "plant.faults[0].t=uniform(3, 3.5)",
        "plant.faults[0].force[0]=normal(0, 1)",
        "plant.faults[0].force[1]=normal(0, 1)",
    ]
    code = run_sweep(CONFIG, [], random, 4, 2, None, out, False, ["sim.duration=4", fault],
                     "faults_detected", echo=lambda s: None)  # fmt: skip
    assert code == 0
    rows = [json.loads(p.read_text()) for p in out.glob("runs/*/summary.json")]
    assert len(rows) == 4 and all(r["faults_injected"] == 1 for r in rows)
    md = (out / "sweep.md").read_text()
    detected = sum(r["faults_detected"] for r in rows)
    within = sum(r["faults_detected"] == 1 and r["fault_delay_max"] <= 0.03 for r in rows)
    loaded = sum(r["faults_loaded"] for r in rows)
    assert f"| every fault detected | {detected} of 4 |" in md
    assert f"| every fault detected within 30 ms | {within} of 4 |" in md
    assert f"| every fault seen on a joint's residual (loaded) | {loaded} of 4 |" in md
    assert 0 < detected and "fault-free runs" not in md  # none in this sweep: no row of none
    # a row resumed from an older run, without faults_loaded, is left out and said so
    older = {k: v for k, v in rows[0].items() if k != "faults_loaded"}
    lines = _fault_lines([*rows, older])
    assert "| runs with an injected fault | 4 of 4 | 100 |" in lines
    assert "1 runs without every column of this section are left out of it." in lines
