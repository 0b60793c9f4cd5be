"""Result files written by helper processes that warm up while the simulation runs.

Two jobs of ``smc-pin run`` import more than they compute: the HTML replay needs the viewer stack
(meshcat and pinocchio.visualize: about 0.9 s) and the figures need matplotlib and its
font caches (about 0.6 s). A :class:`BackgroundWriter` starts a process before the
loop that does that warm-up on the other core, then waits for the log and writes its files while
the parent writes the rest. If anything goes wrong in it, the parent does the job itself.

- ``"replay"``: loads the robot from the resolved config and writes ``animation.html``
  (meshcat gives its objects fresh UUIDs each time, so the bytes differ from run to run);
- ``"figures"``: writes ``tracking.png`` and ``identification.png`` from the log, each figure
  in a process forked from the warmed-up helper (one matplotlib import, both figures at once).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import sys
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

KINDS = ("replay", "figures")
# the replay's imports are the longest job; the figures' warm-up fits in any loop's time
NICENESS = {"replay": 5, "figures": 10}


def _replay_job(resolved: dict[str, Any]) -> Callable[[Path, Any], None]:  # pragma: no cover
    import smc_pin.viz  # noqa: F401  (the slow imports, done while the parent simulates)
    from smc_pin.output.replay import write_animation
    from smc_pin.setup.build import build_robot
    from smc_pin.setup.loading import parse_config

    cfg = parse_config(resolved, "resolved config")
    robot = build_robot(cfg, Path("."))  # the robot alone: the replay needs nothing else

    def job(out_dir: Path, log: Any) -> None:
        write_animation(out_dir, robot, cfg.viz, log)

    return job


def _figures_job(resolved: dict[str, Any]) -> Callable[[Path, Any], None]:  # pragma: no cover
    from smc_pin.output.plots import warm_up, write_figures

    warm_up()

    def job(out_dir: Path, kwargs: dict[str, Any]) -> None:
        """Each figure in its own process where fork is available: the figures are drawn in
        parallel (the parent is idle by then) while matplotlib is imported and warmed once."""
        which = tuple(kwargs.pop("which"))
        if len(which) < 2 or sys.platform != "linux":
            write_figures(out_dir, which=which, **kwargs)
            return
        children = []
        for name in which[1:]:
            pid = os.fork()  # this process is single-threaded: it never started a thread
            if pid == 0:
                code = 1
                try:
                    write_figures(out_dir, which=(name,), **kwargs)
                    code = 0
                finally:
                    os._exit(code)  # no cleanup of the parent's objects in the child
            children.append((name, pid))
        try:
            write_figures(out_dir, which=which[:1], **kwargs)
        finally:  # never report back while a child may still be writing
            failed = [name for name, pid in children if os.waitpid(pid, 0)[1] != 0]
        if failed:
            raise RuntimeError(f"drawing the {', '.join(failed)} figure failed")

    return job


def _worker(conn: Any, kind: str, resolved: dict[str, Any]) -> None:  # pragma: no cover - child
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and ends us
    try:
        os.nice(NICENESS[kind])  # the simulation loop goes first when the cores are contended
    except (AttributeError, OSError):
        pass
    try:
        job = (_replay_job if kind == "replay" else _figures_job)(resolved)
        conn.send(("ready", ""))
        message = conn.recv()
        if message is None:
            return
        out_dir, data = message
        job(Path(out_dir), data)
        conn.send(("done", ""))
    except BaseException as exc:  # report, and let the parent do the job itself
        try:
            conn.send(("error", f"{type(exc).__name__}: {exc}"))
        except (BrokenPipeError, OSError):
            pass


class BackgroundWriter:
    """Start with a job kind and the resolved config; :meth:`write` hands over the data;
    :meth:`close` ends the process."""

    def __init__(self, kind: str, resolved: dict[str, Any]) -> None:
        if kind not in KINDS:
            raise ValueError(f"background job {kind!r}: allowed {', '.join(KINDS)}")
        self.kind = kind
        # fork (Linux) starts in milliseconds with the parent's modules already imported; it is
        # safe only while this process has a single thread (smc-pin run starts its threads
        # later; a notebook kernel has several). Otherwise, and off Linux: spawn.
        method = (
            "fork"
            if sys.platform == "linux"
            and "fork" in mp.get_all_start_methods()
            and threading.active_count() == 1
            else "spawn"
        )
        self.start_method = method
        ctx: Any = mp.get_context(method)
        self.conn, child = ctx.Pipe()
        self.process = ctx.Process(target=_worker, args=(child, kind, resolved), daemon=True)
        self.process.start()
        child.close()

    def write(self, out_dir: Path, data: Any, timeout: float = 120.0) -> str:
        """Do the job for ``out_dir`` with ``data``; returns "" or why it could not."""
        try:
            if not self.conn.poll(timeout):
                return f"the {self.kind} helper did not start in time"
            status, detail = self.conn.recv()
            if status != "ready":
                return detail
            self.conn.send((str(out_dir), data))
            if not self.conn.poll(timeout):
                return f"the {self.kind} helper did not finish in time"
            status, detail = self.conn.recv()
            return "" if status == "done" else detail
        except (EOFError, BrokenPipeError, OSError) as exc:
            return f"the {self.kind} helper stopped ({exc})"

    def close(self) -> None:
        try:
            self.conn.send(None)
        except (BrokenPipeError, OSError):
            pass
        self.conn.close()
        self.process.join(timeout=5)
        if self.process.is_alive():
            self.process.terminate()
            self.process.join(timeout=5)
