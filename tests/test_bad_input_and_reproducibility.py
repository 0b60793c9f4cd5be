"""Hostile input and bad luck: clear errors, nothing lost, nothing written, same numbers twice."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

from smc_pin import ConfigError, load_robot
from smc_pin.dynamics.catalog import find_shipped_robot, package_dir

from .conftest import REPO
from .test_config import build_with

CONFIG = REPO / "configs" / "two_link.yaml"


def _cli(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "smc_pin", *args], capture_output=True,
                          text=True, check=False, cwd=cwd)  # fmt: skip


def test_urdf_copied_elsewhere_needs_its_package_dir(tmp_path):
    urdf = tmp_path / "ur5.urdf"
    shutil.copy(find_shipped_robot("ur5").urdf, urdf)
    robot = load_robot(urdf, payload_frame="tool0")
    assert robot.missing_meshes()  # package://example-robot-data/... is not next to the copy
    with pytest.raises(ConfigError, match=r"robot\.urdf: .*mesh file\(s\) that do not exist"):
        build_with(f"robot.urdf={urdf}", "robot.payload_frame=tool0",
                   "reference={sinusoid: {offset: [0, -1.2, 1.3, -1.6, -1.57, 0], "
                   "amplitude: 0.1, frequency: 0.2, phase: -1.5708}}")  # fmt: skip
    found = load_robot(urdf, payload_frame="tool0", package_dirs=[package_dir()])
    assert found.missing_meshes() == []
    model, geom = found.visual_model()
    assert model.nq == 6 and len(geom.geometryObjects) > 0


def test_missing_relative_mesh_is_named(tmp_path):
    text = (
        (REPO / "urdf" / "two_link.urdf")
        .read_text()
        .replace('<sphere radius="0.03"/>', '<mesh filename="meshes/tip.stl"/>')
    )
    (tmp_path / "arm.urdf").write_text(text)
    robot = load_robot(tmp_path / "arm.urdf", payload_frame="tip")
    assert robot.missing_meshes() == ["meshes/tip.stl"]
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "tip.stl").write_bytes(b"solid x\nendsolid x\n")
    assert robot.missing_meshes() == []


@pytest.mark.parametrize(
    ("args", "pattern"),
    [
        (["run", "nope.yaml"], "config file not found"),
        (["run", str(CONFIG), "--set", "controller.foo=1"], "unknown key"),
        (["run", str(CONFIG), "--set", "reference.q=['__import__(1)', '0']"], "cannot parse"),
        (["run", str(CONFIG), "--set", "robot.urdf=/etc/hostname"], "well-formed"),
        (["view", "/nonexistent"], "not a results folder"),
    ],
)
def test_bad_input_gives_one_paragraph_and_writes_nothing(tmp_path, args, pattern):
    proc = _cli(*args, "--out", str(tmp_path / "out")) if args[0] == "run" else _cli(*args)
    assert proc.returncode == 2
    assert pattern in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "out").exists()


def test_debug_flag_shows_the_traceback(tmp_path):
    proc = _cli("--debug", "run", "nope.yaml")
    assert proc.returncode != 0 and "Traceback" in proc.stderr


def test_divergence_writes_results_and_exits_nonzero(tmp_path):
    out = tmp_path / "out"
    proc = _cli("run", str(CONFIG), "--out", str(out), "-q", "--no-html",
                "--set", "controller.psi=300", "--set", "robot.torque_limit=.inf",
                "--set", "identifier.enabled=false", "--set", "sim.duration=1")  # fmt: skip
    assert proc.returncode == 1
    summary = json.loads((out / "summary.json").read_text())
    assert summary["diverged"] is True and "t =" in summary["divergence_reason"]
    log = np.load(out / "log.npz")
    assert log["t"].shape[0] == summary["steps"] < 1000
    assert "DIVERGED" in proc.stdout


@pytest.mark.slow  # full-length runs
def test_same_config_twice_gives_identical_log_arrays(tmp_path):
    for name in ("a", "b"):
        proc = _cli("run", str(CONFIG), "--out", str(tmp_path / name), "-q", "--no-html",
                    "--set", "sim.duration=2", "--set", "model.seed=7")  # fmt: skip
        assert proc.returncode == 0, proc.stderr
    a, b = np.load(tmp_path / "a" / "log.npz"), np.load(tmp_path / "b" / "log.npz")
    assert sorted(a.files) == sorted(b.files)
    for key in a.files:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def test_seed_covers_the_perturbed_model():
    a = build_with("model.seed=1").controller_model
    b = build_with("model.seed=1").controller_model
    c = build_with("model.seed=2").controller_model
    q = np.array([0.3, -0.4])
    assert np.array_equal(a.mass_matrix(q), b.mass_matrix(q))
    assert not np.array_equal(a.mass_matrix(q), c.mass_matrix(q))


def test_atomic_write_leaves_no_partial_file(tmp_path):
    from smc_pin.files import write_atomic

    target = tmp_path / "f.bin"
    target.write_bytes(b"old")

    def boom(fh):
        fh.write(b"half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        write_atomic(target, boom)
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["f.bin"]


def test_replay_helper_reports_its_failure_instead_of_losing_the_replay(tmp_path):
    from smc_pin.output.background import BackgroundWriter

    writer = BackgroundWriter("replay", {"robot": None})  # a config the helper cannot build
    try:
        problem = writer.write(tmp_path, {"t": np.zeros(2)}, timeout=60)
    finally:
        writer.close()
    assert problem and "robot" in problem
    assert not writer.process.is_alive()


def test_run_writes_the_replay_through_the_helper(tmp_path):
    out = tmp_path / "out"
    proc = _cli("run", str(CONFIG), "--out", str(out), "-q", "--set", "sim.duration=1")
    assert proc.returncode == 0, proc.stderr
    assert "note:" not in proc.stdout  # the helper did it
    html = (out / "animation.html").read_text()
    assert "new MeshCat.Viewer" in html and len(html) > 500_000


def test_figure_helper_reports_bad_data_and_the_run_falls_back_to_drawing_here(
    tmp_path, monkeypatch
):
    from smc_pin.apps.run import run_config_file
    from smc_pin.output import background

    writer = background.BackgroundWriter("figures", {})
    try:
        bad = {
            "log": {},
            "joint_names": [],
            "torque_limit": [],
            "title": "",
            "which": ("tracking",),
        }
        problem = writer.write(tmp_path, bad, timeout=60)
    finally:
        writer.close()
    assert "KeyError" in problem and not writer.process.is_alive()
    assert not (tmp_path / "tracking.png").exists()

    monkeypatch.setattr(background.BackgroundWriter, "write", lambda self, *a, **k: "simulated")
    notes: list[str] = []
    out = tmp_path / "run"
    run_config_file(CONFIG, out=out, overrides=["sim.duration=0.2"], progress=False,
                    echo=notes.append, html=False)  # fmt: skip
    assert sum("note: writing the figures" in n and "simulated" in n for n in notes) == 1
    for name in ("tracking.png", "identification.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_run_draws_the_figures_in_its_helpers_not_in_this_process(tmp_path):
    out = tmp_path / "out"
    code = (
        "import sys; from smc_pin.apps.cli import main; "
        f"rc = main(['run', {str(CONFIG)!r}, '--out', {str(out)!r}, '-q', '--no-html', "
        "'--set', 'sim.duration=0.5']); "
        "print('matplotlib' in sys.modules); sys.exit(rc)"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().splitlines()[-1] == "False"
    assert "note:" not in proc.stdout
    assert (out / "tracking.png").stat().st_size > 10_000
    assert (out / "identification.png").stat().st_size > 10_000


def test_run_prints_the_loop_time_and_the_time_since_smc_pin_started(tmp_path):
    proc = _cli("run", str(CONFIG), "--out", str(tmp_path / "o"), "--no-html",
                "--set", "sim.duration=0.3")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert 0 < summary["loop_wall_time_s"] < summary["wall_time_s"] < summary["process_time_s"]
    assert f"{summary['process_time_s']:.2f} s since smc-pin started" in proc.stdout


def test_helpers_are_spawned_not_forked_from_a_process_with_threads(tmp_path):
    import threading

    from smc_pin.output.background import BackgroundWriter

    stop = threading.Event()
    other = threading.Thread(target=stop.wait, daemon=True)
    other.start()
    try:
        writer = BackgroundWriter("figures", {})
        assert writer.start_method == "spawn"
        t = np.linspace(0.0, 1.0, 50)
        log = {"t": t, "p_hat": np.zeros((50, 2)), "p_fb": np.zeros((50, 2)),
               "p_true": np.ones((50, 2))}  # fmt: skip
        data = {"log": log, "joint_names": ["a"], "torque_limit": np.ones(1), "title": "spawned",
                "which": ("identification",)}  # fmt: skip
        assert writer.write(tmp_path, data, timeout=120) == ""
        writer.close()
    finally:
        stop.set()
    assert (tmp_path / "identification.png").stat().st_size > 5_000


def _figure_job(which: tuple[str, ...], with_truth: bool = True) -> dict:
    t = np.linspace(0.0, 1.0, 50)
    log = {name: np.zeros((50, 1)) for name in ("q", "q_ref", "u", "dq", "dq_hat", "q_hat")}
    log.update(t=t, p_hat=np.zeros((50, 2)), p_fb=np.zeros((50, 2)))
    if with_truth:
        log["p_true"] = np.ones((50, 2))
    return {"log": log, "joint_names": ["a"], "torque_limit": np.ones(1), "title": "x",
            "which": which}  # fmt: skip


@pytest.mark.parametrize("with_truth", [True, False])
def test_figure_helper_draws_each_figure_in_its_own_forked_process(tmp_path, with_truth):
    from smc_pin.output.background import BackgroundWriter

    writer = BackgroundWriter("figures", {})
    try:
        job = _figure_job(("tracking", "identification"), with_truth)
        problem = writer.write(tmp_path, job, timeout=120)
    finally:
        writer.close()
    # the tracking figure is drawn by the helper, the identification figure by its child; a
    # child that fails (no p_true to draw) is reported once it has ended
    assert (tmp_path / "tracking.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    if with_truth:
        assert problem == ""
        assert (tmp_path / "identification.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    else:
        assert "drawing the identification figure failed" in problem
        assert not (tmp_path / "identification.png").exists()
