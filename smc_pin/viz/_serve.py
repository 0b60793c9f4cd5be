"""Entry point of the MeshCat server subprocess, with its web port bound to 127.0.0.1.

meshcat 0.3.2 calls ``tornado.web.Application.listen(port)`` without an address, which listens on
every interface. A control viewer must not be on the network by default, so this launcher wraps
``listen`` to force the loopback address, then runs meshcat's own server ``main``. It prints
meshcat's ``zmq_url=`` and ``web_url=`` lines, which the parent reads.
"""

from __future__ import annotations

import ctypes
import signal
import sys
from typing import Any


def _die_with_parent() -> None:
    """On Linux, ask for SIGTERM when the parent dies, so a killed parent leaks no server."""
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL("libc.so.6", use_errno=True)
            libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
        except OSError:  # pragma: no cover - exotic libc
            pass


def main() -> None:
    import tornado.web

    original = tornado.web.Application.listen

    def listen_on_loopback(self: Any, port: int, address: str = "", **kwargs: Any) -> Any:
        return original(self, port, address="127.0.0.1", **kwargs)

    tornado.web.Application.listen = listen_on_loopback  # type: ignore[method-assign, assignment]
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    _die_with_parent()
    from meshcat.servers.zmqserver import main as meshcat_main

    sys.argv = [sys.argv[0]]
    meshcat_main()


if __name__ == "__main__":
    main()
