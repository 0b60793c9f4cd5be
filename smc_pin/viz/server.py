"""A MeshCat server on 127.0.0.1, started and stopped by us (never leaked)."""

from __future__ import annotations

import atexit
import os
import re
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from types import TracebackType
from typing import Any

import umsgpack
import zmq

from smc_pin.errors import SmcPinError


class ViewerError(SmcPinError):
    """The MeshCat server could not be started or stopped talking."""


class MeshcatServer:
    """A meshcat-server subprocess bound to 127.0.0.1, and a client connected to it.

    Use as a context manager; :meth:`close` (also run at exit) closes the socket and ends the
    process. ``timeout`` bounds every request, so a dead server raises instead of hanging.
    """

    def __init__(self, timeout: float = 10.0) -> None:
        import meshcat

        self.timeout = timeout
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.process = subprocess.Popen(
            [sys.executable, "-m", "smc_pin.viz._serve"],
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            stdin=subprocess.DEVNULL,
            text=True,
            env=env,
        )
        atexit.register(self.close)
        urls = self._read_urls()
        self.zmq_url, self.web_url = urls["zmq_url"], urls["web_url"]
        self.visualizer = meshcat.Visualizer(zmq_url=self.zmq_url, window=_window(self.zmq_url))
        self.visualizer.window.web_url = self.web_url
        sock = self.visualizer.window.zmq_socket
        sock.setsockopt(zmq.RCVTIMEO, int(timeout * 1000))
        sock.setsockopt(zmq.SNDTIMEO, int(timeout * 1000))
        sock.setsockopt(zmq.LINGER, 0)

    def _read_urls(self) -> dict[str, str]:
        found: dict[str, str] = {}
        lines: list[str] = []

        def reader() -> None:
            assert self.process.stdout is not None
            for line in self.process.stdout:
                lines.append(line)
                m = re.match(r"(zmq_url|web_url)=(\S+)", line.strip())
                if m:
                    found[m.group(1)] = m.group(2)
                if len(found) == 2:
                    return

        thread = threading.Thread(target=reader, daemon=True)
        thread.start()
        thread.join(self.timeout)
        if len(found) < 2:
            self.close()
            raise ViewerError(
                f"the MeshCat server did not start within {self.timeout:g} s "
                f"(it printed: {''.join(lines)[-300:]!r})"
            )
        return found

    @property
    def port(self) -> int:
        """The web (HTTP/websocket) port."""
        return int(self.web_url.rsplit(":", 1)[1].split("/")[0])

    def close(self) -> None:
        """Close the client socket and end the server; safe to call twice."""
        vis = getattr(self, "visualizer", None)
        if vis is not None:
            try:
                vis.window.zmq_socket.close(linger=0)
            except Exception:  # pragma: no cover - already closed
                pass
            self.visualizer = None
        proc = getattr(self, "process", None)
        if proc is not None and proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:  # pragma: no cover - stuck server
                proc.kill()
                proc.wait(timeout=5)
        if proc is not None and proc.stdout is not None:
            proc.stdout.close()
        atexit.unregister(self.close)

    def __enter__(self) -> MeshcatServer:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


class _Window:
    """meshcat's ViewerWindow without its start-up print and URL round trip."""

    context: Any = zmq.Context.instance()

    def __init__(self, zmq_url: str) -> None:
        self.zmq_url = zmq_url
        self.web_url = ""
        self.server_proc = None
        self.connect_zmq()

    def connect_zmq(self) -> None:
        self.zmq_socket = self.context.socket(zmq.REQ)
        self.zmq_socket.connect(self.zmq_url)

    def send(self, command: Any) -> None:

        data = command.lower()
        try:
            self.zmq_socket.send_multipart(
                [data["type"].encode("utf-8"), data["path"].encode("utf-8"), umsgpack.packb(data)]
            )
            self.zmq_socket.recv()
        except zmq.Again as exc:
            raise ViewerError("the MeshCat server did not answer (is it still running?)") from exc

    def get_scene(self) -> str:
        self.zmq_socket.send(b"get_scene")
        return self.zmq_socket.recv().decode("utf-8")


def _window(zmq_url: str) -> _Window:
    return _Window(zmq_url)


def wait_until(predicate: Callable[[], object], timeout: float, interval: float = 0.05) -> bool:
    """Poll ``predicate`` until it is true or ``timeout`` seconds pass."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(interval)
    return bool(predicate())
