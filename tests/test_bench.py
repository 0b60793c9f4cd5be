"""The benchmark's floor makes the Pinocchio calls the loop makes (timings are not tested)."""

from __future__ import annotations

import json
import subprocess
import sys

from smc_pin.apps.bench import _config_setup, _loop, bench_setup
from smc_pin.apps.bench_floor import CallCounts, count_calls
from smc_pin.apps.bench_floor import Floor as _Floor


def test_count_calls_finds_the_steps_pinocchio_work():
    setup = _config_setup(
        "two_link", ["model.error=0", "detection.enabled=false", "sim.duration=0.2"]
    )
    loop = _loop(setup)
    for k in range(20):
        loop.advance_plant(k, loop.control(k))
    control, plant = count_calls(loop, 20, samples=40)
    # controller RNEA, observer ABA, identifier RNEA on its 0 kg and 1 kg copies; the payload
    # changes only for the controller and the observer (their estimates differ)
    assert (control.rnea, control.aba, control.inertia) == (3, 1, 2)
    # RK4: four ABA; the payload changes at t + h/2 and t + h (t is the last substep's end)
    assert (plant.rnea, plant.aba, plant.inertia) == (0, 4, 2)
    # the counting wrappers are gone afterwards
    assert "inverse_dynamics" not in vars(setup.plant.model)
    assert "_set_payload" not in vars(setup.controller_model)


def test_count_calls_follows_the_configuration():
    setup = _config_setup(
        "two_link",
        [
            "model.error=0",
            "detection.enabled=false",
            "sim.duration=0.2",
            "sim.substeps=3",
            "identifier.enabled=false",
        ],
    )
    loop = _loop(setup)
    for k in range(5):
        loop.advance_plant(k, loop.control(k))
    control, plant = count_calls(loop, 5, samples=40)
    assert (control.rnea, control.aba) == (1, 1)
    assert (plant.aba, plant.inertia) == (12, 6)


def test_count_calls_finds_the_momentum_paths_and_the_semi_implicit_observers_work():
    # as shipped, the UR5 identifies from the momentum balance with the residual (one
    # regression shared by both): gravity, RNEA and the Coriolis matrix on each payload copy
    loop = _loop(
        _config_setup("ur5", ["model.error=0", "detection.enabled=false", "sim.duration=0.2"])
    )
    for k in range(5):
        loop.advance_plant(k, loop.control(k))
    control, _ = count_calls(loop, 5, samples=20)
    assert control.whole() == (3, 1, 0, 2, 2, 2)
    assert CallCounts.describe(control.whole()) == (
        "3 RNEA, 1 ABA, 2 Coriolis, 2 gravity, 2 inertia"
    )
    setup = _config_setup(
        "two_link",
        [
            "model.error=0",
            "detection.enabled=false",
            "sim.duration=0.2",
            "observer.integrator=semi_implicit",
        ],
    )
    loop = _loop(setup)
    for k in range(5):
        loop.advance_plant(k, loop.control(k))
    control, _ = count_calls(loop, 5, samples=20)
    assert control.whole() == (3, 1, 1, 0, 0, 2)  # H for the implicit friction step
    # and the floor makes those calls
    assert _Floor(setup, control, CallCounts()).control == (3, 1, 1, 0, 0, 2)


def test_bench_setup_reports_every_figure_with_a_floor_below_the_step():
    result = bench_setup(
        _config_setup("two_link", ["model.error=0", "detection.enabled=false"]),
        steps=300,
        warmup=50,
    )
    for key in ("control_us", "control_p99_us", "step_us", "floor_us", "ratio", "realtime_factor"):
        assert result[key] > 0, key
    assert result["floor_us"] < result["step_us"]
    assert result["calls_control"] == "3 RNEA, 1 ABA, 2 inertia"
    # each block's first samples run untimed (re-warming after the floor's block); the number of
    # timed samples is still the one asked for
    assert result["timed_steps"] == 300


def test_bench_json_has_one_object_per_robot(tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "smc_pin", "bench", "--json", "--steps", "200", "--robots",
         "two_link", "--chains", ""],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert set(data) == {"two_link"}
    assert {
        "control_us",
        "control_p99_us",
        "step_us",
        "floor_us",
        "ratio",
        "realtime_factor",
    } <= set(data["two_link"])


def test_bench_bad_options_name_the_option_and_allowed_values():
    cases = [(["--steps", "0"], "--steps"), (["--robots", "nope"], "allowed: kinova"),
             (["--chains", "x"], "--chains"), (["--chains", "0"], "at least 1 joint"),
             (["--cpu", "999"], "allowed CPUs")]  # fmt: skip
    for args, expected in cases:
        out = subprocess.run([sys.executable, "-m", "smc_pin", "bench", *args],
                             capture_output=True, text=True, timeout=120)  # fmt: skip
        assert out.returncode == 2, (args, out.stderr)
        assert expected in out.stderr and "Traceback" not in out.stderr, out.stderr


def test_a_diverging_loop_is_not_timed_and_the_other_rows_are_kept(tmp_path, capsys):
    """With the UR5's residual compensation (K_O = 150 1/s) the light 24-joint chain diverges
    (0.81 s): its row says so instead of timing a broken run, the rows before it are kept, and
    the command fails after printing them."""
    import pytest

    from smc_pin.apps.bench import BenchDiverged, format_table, main, run_benchmark

    unstable = ["identifier.method=momentum", "controller.residual_compensation=true",
                "identifier.residual_gain=150"]  # fmt: skip
    results = run_benchmark(steps=400, robots=(), chains=(6, 24), overrides=unstable)
    assert results["chain6"]["step_us"] > 0
    assert set(results["chain24"]) == {"n", "diverged"}
    assert "dq_hat of joint 'j23'" in results["chain24"]["diverged"]
    table = format_table(results)
    assert "chain24" in table and "not timed" in table
    with pytest.raises(BenchDiverged, match="chain24"):
        main(steps=400, robots=(), chains=(6, 24), overrides=unstable)
    assert "chain6" in capsys.readouterr().out  # printed before the error


def test_chains_run_the_papers_scheme_unless_told_otherwise(tmp_path):
    from pathlib import Path

    from smc_pin.apps.bench import _chain_setup

    for overrides, momentum in (((), False), (("identifier.method=momentum",), True)):
        loop = _loop(_chain_setup(6, Path(tmp_path), overrides))
        for k in range(5):
            loop.advance_plant(k, loop.control(k))
        control, _ = count_calls(loop, 5, samples=10)
        assert (control.coriolis == 2) == momentum, overrides
