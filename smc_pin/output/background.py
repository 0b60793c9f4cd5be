"""The HTML replay written by a helper process that warms up while the simulation runs.

Importing the viewer stack (pinocchio.visualize, meshcat, trimesh) takes about 1.5 s, longer than
a 10 s two-link run's loop. :class:`ReplayWriter` starts a process before the loop; it imports
that stack and rebuilds the robot from the resolved config, then waits for the log. If anything
goes wrong in it, the parent writes the replay itself (the same scene; meshcat gives its objects
fresh UUIDs each time, so the bytes differ).
"""

from __future__ import annotations

import multiprocessing as mp
import signal
import sys
from pathlib import Path
from typing import Any

from smc_pin.dynamics.interface import Array


def _worker(conn: Any, resolved: dict[str, Any]) -> None:  # pragma: no cover - child process
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and ends us
    try:
        import smc_pin.viz  # noqa: F401  (the slow imports, done while the parent simulates)
        from smc_pin.config import parse_config
        from smc_pin.runner import build, write_animation

        setup = build(parse_config(resolved, "resolved config"), Path("."))
        conn.send(("ready", ""))
        message = conn.recv()
        if message is None:
            return
        out_dir, log = message
        write_animation(Path(out_dir), setup, log)
        conn.send(("done", ""))
    except BaseException as exc:  # report, and let the parent write the file itself
        try:
            conn.send(("error", f"{type(exc).__name__}: {exc}"))
        except (BrokenPipeError, OSError):
            pass


class ReplayWriter:
    """Start with the resolved config; :meth:`write` hands over the log; :meth:`close` ends it."""

    def __init__(self, resolved: dict[str, Any]) -> None:
        # fork (Linux) starts in milliseconds with the parent's modules already imported; the
        # parent has started no thread or socket yet when this runs. Elsewhere: spawn.
        method = (
            "fork" if "fork" in mp.get_all_start_methods() and sys.platform == "linux" else "spawn"
        )
        ctx = mp.get_context(method)
        self.conn, child = ctx.Pipe()
        self.process = ctx.Process(target=_worker, args=(child, resolved), daemon=True)
        self.process.start()
        child.close()

    def write(self, out_dir: Path, log: dict[str, Array], timeout: float = 120.0) -> str:
        """Write ``animation.html`` through the helper; returns "" or why it could not."""
        try:
            if not self.conn.poll(timeout):
                return "the replay helper did not start in time"
            status, detail = self.conn.recv()
            if status != "ready":
                return detail
            self.conn.send((str(out_dir), log))
            if not self.conn.poll(timeout):
                return "the replay helper did not finish in time"
            status, detail = self.conn.recv()
            return "" if status == "done" else detail
        except (EOFError, BrokenPipeError, OSError) as exc:
            return f"the replay helper stopped ({exc})"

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
