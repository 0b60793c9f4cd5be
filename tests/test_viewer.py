"""MeshCat: the HTML replay and the live server, checked in a real (headless) browser."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pinocchio as pin
import pytest

from smc_pin import ConfigError, load_robot
from smc_pin.apps.run import build, run
from smc_pin.output.replay import write_animation
from smc_pin.setup.loading import load_config
from smc_pin.viz import LiveViewer, record_html

from .browser import changed_pixels, chromium_page, screenshot
from .conftest import REPO

pytestmark = pytest.mark.slow  # full runs, the browser or a cluster: CI runs them

CONFIG = REPO / "configs" / "two_link.yaml"
HIDE_ROBOT_JS = """() => {
  viewer.scene_tree.find(["meshcat", "robot"]).set_property("visible", false);
  viewer.scene_tree.find(["meshcat", "ghost"]).set_property("visible", false);
  viewer.scene_tree.find(["meshcat", "payload"]).set_property("visible", false);
  viewer.set_dirty();
}"""


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    cfg, base = load_config(CONFIG, ["sim.duration=3", "model.error=0"])
    setup = build(cfg, base)
    result, _ = run(setup)
    out = tmp_path_factory.mktemp("run")
    path = write_animation(out, setup.robot, setup.config.viz, result.log)
    return setup, result, path


def _listening(port: int) -> list[str]:
    """Local addresses of LISTEN sockets on ``port``, read from /proc/net/tcp and tcp6."""
    found = []
    for name in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = open(name).read().splitlines()[1:]
        except OSError:  # pragma: no cover - no procfs
            continue
        for line in lines:
            fields = line.split()
            addr, state = fields[1], fields[3]
            host, hexport = addr.rsplit(":", 1)
            if state == "0A" and int(hexport, 16) == port:
                found.append(host)
    return found


LOOPBACK = {"0100007F", "00000000000000000000000001000000"}


def test_replay_is_self_contained(short_run):
    _, _, path = short_run
    html = path.read_text()
    assert "<script src=" not in html and "<link " not in html
    assert html.count("new MeshCat.Viewer") == 1 and len(html) > 100_000


def test_static_replay_draws_the_robot_and_moves(short_run):
    _, _, path = short_run
    with chromium_page() as page:
        page.goto(path.as_uri())
        page.wait_for_function(
            "() => window.smcPinLoaded && viewer.animator.time > 0.3", timeout=30_000
        )
        first = screenshot(page)
        page.wait_for_timeout(1200)
        second = screenshot(page)
        assert changed_pixels(first, second) > 300  # the arm moved
        hud = page.inner_text("#hud")
        assert "t =" in hud
        page.evaluate(HIDE_ROBOT_JS)
        page.wait_for_timeout(300)
        hidden = screenshot(page)
        assert changed_pixels(second, hidden) > 1000  # the robot was drawn


def test_live_viewer_draws_and_moves():
    robot = load_robot(REPO / "urdf" / "two_link.urdf", payload_frame="tip")
    with LiveViewer(robot, payload_mass_ref=4.0) as viewer, chromium_page() as page:
        viewer.show(np.array([0.3, 0.5]), np.array([0.3, 0.5]), 4.0, t=0.0)
        page.goto(viewer.url)
        page.wait_for_function(
            "() => window.viewer && viewer.scene_tree.find(['meshcat', 'robot']).object"
            " && viewer.scene_tree.find(['meshcat', 'payload']).object.children.length > 0",
            timeout=20_000,
        )
        page.wait_for_timeout(1500)
        before = screenshot(page)
        viewer.show(np.array([-0.8, 1.2]), np.array([-0.8, 1.2]), 4.0, t=1.0)
        page.wait_for_timeout(800)
        moved = screenshot(page)
        assert changed_pixels(before, moved) > 300
        viewer.visualizer["robot"].set_property("visible", False)
        viewer.visualizer["ghost"].set_property("visible", False)
        viewer.visualizer["payload"].set_property("visible", False)
        page.wait_for_timeout(800)
        hidden = screenshot(page)
        assert changed_pixels(moved, hidden) > 1000


def test_live_server_is_loopback_only_and_leaves_nothing():
    robot = load_robot("two_link", payload_frame="tip")
    viewer = LiveViewer(robot)
    web_port = viewer.server.port
    zmq_port = int(viewer.server.zmq_url.rsplit(":", 1)[1])
    process = viewer.server.process
    try:
        for port in (web_port, zmq_port):
            hosts = _listening(port)
            assert hosts, f"nothing listens on {port}"
            assert set(hosts) <= LOOPBACK, f"port {port} listens on {hosts}"
    finally:
        viewer.close()
    assert process.poll() is not None
    assert _listening(web_port) == [] and _listening(zmq_port) == []


def _run_cli(tmp_path, *extra: str) -> subprocess.Popen:
    cmd = [sys.executable, "-u", "-m", "smc_pin", "run", str(CONFIG), "--out",
           str(tmp_path / "out"), "-q", "--viz", "--set", "viz.start_delay=0", *extra]  # fmt: skip
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _port_from(line: str) -> int:
    return int(line.rsplit(":", 1)[1].split("/")[0])


def test_cli_viz_run_closes_its_server(tmp_path):
    proc = _run_cli(tmp_path, "--set", "sim.duration=1", "--set", "viz.speed=4")
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    url = next(line for line in out.splitlines() if "MeshCat viewer" in line)
    assert "127.0.0.1" in url
    assert _listening(_port_from(url)) == []
    assert (tmp_path / "out" / "animation.html").is_file()


def test_ctrl_c_during_a_live_run_keeps_results_and_closes_the_server(tmp_path):
    proc = _run_cli(tmp_path, "--set", "sim.duration=60")
    assert proc.stdout is not None
    line = ""
    deadline = time.monotonic() + 60
    while "MeshCat viewer" not in line and time.monotonic() < deadline:
        line = proc.stdout.readline()
    port = _port_from(line)
    time.sleep(1.5)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert _listening(port) == []
    summary = (tmp_path / "out" / "summary.json").read_text()
    assert '"interrupted": true' in summary
    assert os.path.getsize(tmp_path / "out" / "log.npz") > 0


def test_record_html_for_a_mesh_robot_includes_its_meshes():
    ur5 = load_robot("ur5", payload_frame="tool0")
    t = np.linspace(0, 1, 50)
    log = {"t": t, "q": np.outer(np.sin(t), np.ones(6)), "q_ref": np.zeros((50, 6)),
           "p_true": np.ones((50, 2))}  # fmt: skip
    with_ghost = record_html(ur5, log, fps=10)
    without = record_html(ur5, log, fps=10, ghost=False)
    assert len(with_ghost) > 1.5 * len(without) > 3_000_000  # meshes are embedded, twice


def test_view_replays_a_saved_run_and_closes(tmp_path):
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "smc_pin", "run", str(CONFIG), "--out", str(out), "-q",
         "--no-html", "--set", "sim.duration=1"], capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    proc = subprocess.run(
        [sys.executable, "-m", "smc_pin", "view", str(out), "--speed", "20", "--hold", "0"],
        capture_output=True,
        text=True,
        check=False,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    line = next(x for x in proc.stdout.splitlines() if "MeshCat viewer" in x)
    assert "127.0.0.1" in line and _listening(_port_from(line)) == []


def test_replay_does_not_import_trimesh_when_viser_is_absent():
    # pinocchio.visualize's viser backend imports trimesh (and scipy) before it finds viser
    # missing; the viewer refuses that wasted import, and trimesh still imports afterwards
    from importlib.util import find_spec

    if find_spec("viser") is not None:
        pytest.skip("viser is installed: its backend then needs trimesh")
    code = (
        "import sys\n"
        "from smc_pin import load_robot\n"
        "from smc_pin.viz import record_html\n"
        "import numpy as np\n"
        f"robot = load_robot({str(REPO / 'urdf' / 'two_link.urdf')!r}, payload_frame='tip')\n"
        "q = np.zeros((2, 2))\n"
        "html = record_html(robot, {'t': np.array([0.0, 0.1]), 'q': q, 'q_ref': q})\n"
        "assert '<html' in html.lower()\n"
        "print('trimesh' in sys.modules)\n"
        "import trimesh\n"
        "print('trimesh-after', trimesh.__name__)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True
    ).stdout.split()
    assert out == ["False", "trimesh-after", "trimesh"]


def _replay_commands(html: str) -> list[bytes]:
    import base64
    import gzip
    import re

    return [gzip.decompress(base64.b64decode(c))
            for c in re.findall(r'^"([A-Za-z0-9+/=]+)",?$', html, re.M)]  # fmt: skip


def test_the_replay_marks_each_detection():
    """A run's detections become a red sphere on the isolated joint (the payload frame for a
    payload change) while they last, in the HTML replay; none without detections."""
    import numpy as np

    from smc_pin import load_robot
    from smc_pin.apps.run import replay_log
    from smc_pin.viz import record_html

    robot = load_robot("ur5", payload_frame="tool0")
    t = np.arange(0.0, 1.0, 0.01)
    q = np.tile([0.0, -1.2, 1.3, -1.6, -1.57, 0.0], (t.size, 1))
    log = {"t": t, "q": q, "q_ref": q, "p_true": np.ones((t.size, 2))}
    summary = {"faults": {"detections": [{"t": 0.3, "end_t": 0.5, "joint": 4},
                                         {"t": 0.7, "end_t": None, "joint": None}]}}  # fmt: skip
    marked = replay_log(log, summary)
    np.testing.assert_array_equal(marked["detection_marks"][:, 2], [4, -1])
    assert np.isnan(marked["detection_marks"][1, 1])
    with_marks = _replay_commands(record_html(robot, marked, fps=10))
    without = _replay_commands(record_html(robot, log, fps=10))
    assert any(b"detection" in c for c in with_marks)
    assert not any(b"detection" in c for c in without)
    assert replay_log(log, {"faults": {"detections": []}}) is log


def test_the_live_view_marks_the_detection_open_at_each_frame(tmp_path):
    """A live run's detections are marked while they last (the latest open one), on the
    isolated joint's origin (the payload frame for a payload change), and named on the HUD;
    a saved run's, read from its summary.json, when it is replayed."""
    from smc_pin.apps.run import saved_detections
    from smc_pin.control.events import Detection
    from smc_pin.viz.live import Streamer
    from smc_pin.viz.viewer import open_at

    hit = Detection(t=0.30, kind="collision", joint=1, joint_name="joint2", magnitude=2.0,
                    end_t=0.50)  # fmt: skip
    grasp = Detection(t=0.40, kind="payload", joint=None, joint_name=None, magnitude=0.8)
    assert open_at([hit, grasp], 0.2) is None
    assert open_at([hit, grasp], 0.35) is hit
    assert open_at([hit, grasp], 0.45) is grasp  # the latest open one
    assert open_at([hit], 0.6) is None
    assert open_at([hit, grasp], 0.9) is grasp  # still on (end_t None)
    # a detection ended at its own sample (an encoder's step) is marked for MARK_HOLD, so that
    # a frame shows it (before: only a frame at that very sample would)
    from smc_pin.viz.viewer import MARK_HOLD

    step = Detection(t=0.30, kind="sensor", joint=0, joint_name="joint1", magnitude=0.005,
                     end_t=0.30)  # fmt: skip
    assert open_at([step], 0.30 + 0.9 * MARK_HOLD) is step
    assert open_at([step], 0.30 + 1.1 * MARK_HOLD) is None

    class Recorder:  # a viewer's show(), recorded
        def __init__(self):
            self.shown = []

        def show(self, q, q_ref, m_p, t, detection):
            self.shown.append((t, detection))

    found: list[Detection] = []  # what the controller has detected so far
    recorder = Recorder()
    streamer = Streamer(recorder, speed=1.0, fps=100.0, detections=lambda: found)  # 0.8 s
    t = np.arange(0.0, 0.8, 0.001)
    log = {"t": t, "q": np.zeros((t.size, 2)), "q_ref": np.zeros((t.size, 2)),
           "p_true": np.zeros((t.size, 2))}  # fmt: skip
    for k, tk in enumerate(t):
        if abs(tk - 0.30) < 1e-9:
            found.append(hit)
        streamer(k, log)
    by_time = dict(recorder.shown)
    assert len(by_time) >= 70
    assert all((d is hit) == (0.3 <= tk <= 0.5) for tk, d in by_time.items()), by_time

    robot = load_robot("two_link", payload_frame="tip")
    q = np.array([0.4, 0.9])
    with LiveViewer(robot) as viewer:
        viewer.show(q, q, 0.5, t=0.35, detection=hit)
        assert viewer.marked is hit
        data = robot.model.createData()
        pin.framesForwardKinematics(robot.model, data, q)
        np.testing.assert_allclose(viewer.scene.mark_position(q, 1), data.oMi[2].translation)
        tip = data.oMf[robot.model.getFrameId("tip")].translation
        np.testing.assert_allclose(viewer.scene.mark_position(q, None), tip)
        viewer.show(q, q, 0.5, t=0.6)
        assert viewer.marked is None

    assert saved_detections(tmp_path) == []  # no summary.json: none
    summary = {"faults": {"detections": [hit.as_dict(), grasp.as_dict()]}}
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    assert saved_detections(tmp_path) == [hit, grasp]
    (tmp_path / "summary.json").write_text("{not json")
    with pytest.raises(ConfigError, match="summary.json"):
        saved_detections(tmp_path)
