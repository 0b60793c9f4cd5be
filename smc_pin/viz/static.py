"""A self-contained HTML replay, built without any server.

:class:`RecordingWindow` stands in for meshcat's ZMQ window: it keeps the scene the commands
build (objects, properties, transforms, the animation) the way meshcat's server does, and
:meth:`RecordingWindow.html` packs it with meshcat's viewer script into one file that opens in any
browser, offline.
"""

from __future__ import annotations

import base64
import gzip
import html as _html
import importlib.resources
import json
from collections.abc import Iterator
from typing import Any

import umsgpack


class _Node:
    __slots__ = ("object", "properties", "transform", "animation", "children")

    def __init__(self) -> None:
        self.object: bytes | None = None
        self.properties: list[bytes] = []
        self.transform: bytes | None = None
        self.animation: bytes | None = None
        self.children: dict[str, _Node] = {}

    def find(self, path: list[str]) -> _Node:
        node = self
        for part in path:
            node = node.children.setdefault(part, _Node())
        return node

    def walk(self) -> Iterator[_Node]:
        yield self
        for child in self.children.values():
            yield from child.walk()


class RecordingWindow:
    """A meshcat window that records the scene instead of sending it."""

    web_url = ""
    zmq_url = ""

    def __init__(self) -> None:
        self.tree = _Node()

    def send(self, command: Any) -> None:
        data = command.lower()
        kind = data["type"]
        path = [p for p in data["path"].split("/") if p]
        packed = umsgpack.packb(data)
        if kind == "set_object":
            node = self.tree.find(path)
            node.object, node.properties = packed, []
        elif kind == "set_transform":
            self.tree.find(path).transform = packed
        elif kind == "set_property":
            self.tree.find(path).properties.append(packed)
        elif kind == "set_animation":
            self.tree.find(path).animation = packed
        elif kind == "delete":
            if path:
                self.tree.find(path[:-1]).children.pop(path[-1], None)
            else:
                self.tree = _Node()

    def commands(self) -> list[bytes]:
        out: list[bytes] = []
        for node in self.tree.walk():
            if node.object is not None:
                out.append(node.object)
            out.extend(node.properties)
            if node.transform is not None:
                out.append(node.transform)
            if node.animation is not None:
                out.append(node.animation)
        return out

    # longer than ~60 lines: the page's template is one string
    def html(self, title: str = "", hud: bool = True, compress: bool = True) -> str:
        """The recorded scene as one self-contained HTML page (autoplays its animation).

        With ``compress`` each command is gzipped (meshes shrink about 4x) and inflated by the
        browser's built-in ``DecompressionStream`` (Chromium 80+, Firefox 113+, Safari 16.4+).
        """
        script = (
            importlib.resources.files("meshcat") / "viewer" / "dist" / "main.min.js"
        ).read_text(encoding="utf-8")

        def encode(c: bytes) -> str:
            raw = gzip.compress(c, compresslevel=6, mtime=0) if compress else c
            return base64.b64encode(raw).decode("ascii")

        feed = ",\n".join(f'"{encode(c)}"' for c in self.commands())
        hud_js = (
            """
  const hud = document.getElementById("hud");
  setInterval(() => {
    const t = viewer.animator ? viewer.animator.time : 0;
    hud.textContent = TITLE + "  t = " + t.toFixed(2) + " s";
  }, 50);"""
            if hud
            else ""
        )
        return f"""<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>{_html.escape(title or "smc-pin replay")}</title>
<style>
  body {{ margin: 0; }}
  #meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
  #hud {{ position: absolute; left: 12px; bottom: 10px; color: #fff; font: 14px monospace;
          background: rgba(0, 0, 0, 0.45); padding: 4px 8px; border-radius: 4px; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="hud">{_html.escape(title)}</div>
<script>
{script}
</script>
<script>
  const TITLE = {_js_string(title)};
  var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
  const COMPRESSED = {"true" if compress else "false"};
  const commands = [
{feed}
  ];
  async function bytesOf(c) {{
    const raw = Uint8Array.from(atob(c), ch => ch.charCodeAt(0));
    if (!COMPRESSED) return raw;
    const stream = new Blob([raw]).stream().pipeThrough(new DecompressionStream("gzip"));
    return new Uint8Array(await new Response(stream).arrayBuffer());
  }}
  (async () => {{
    // inflate everything first (in parallel), then build the scene in one synchronous pass
    const decoded = await Promise.all(commands.map(bytesOf));
    for (const bytes of decoded) {{
      try {{
        viewer.handle_command_bytearray(bytes);
      }} catch (err) {{
        console.error("smc-pin replay: a scene command failed:", err);
      }}
    }}
    window.smcPinLoaded = true;
  }})();{hud_js}
</script>
</body>
</html>
"""


def _js_string(text: str) -> str:

    return json.dumps(text).replace("</", "<\\/")
