"""A viser websocket client without a browser: what a modified page could send.

Wire format (viser 1.1.1, ``infra/_infra.py``): the client sends one
msgpack-encoded dict per websocket message, ``{"type": <Message class name>,
...fields}``; the server sends batches framed as ``<u64 raw size><u64 zstd
size><zstd(msgpack {"messages": [...]})>`` followed by raw buffers.
The subprotocol is ``viser-v<version>``.
"""

from __future__ import annotations

import struct
import threading
import time
from typing import Any

import msgspec
import viser
import zstandard
from websockets.sync.client import connect


class WsClient:
    def __init__(self, url: str) -> None:
        ws_url = url.replace("http://", "ws://")
        self._ws = connect(ws_url, subprotocols=[f"viser-v{viser.__version__}"], max_size=None)
        self.messages: list[dict[str, Any]] = []
        self._lock = threading.Lock()
        self._closed = False
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()
        # viser registers a client (on_client_connect) on its first camera message.
        self.send(
            {
                "type": "ViewerCameraMessage",
                "wxyz": (1.0, 0.0, 0.0, 0.0),
                "position": (0.5, 0.5, 0.3),
                "fov": 1.3,
                "near": 0.01,
                "far": 100.0,
                "image_height": 900,
                "image_width": 1400,
                "look_at": (0.0, 0.0, 0.05),
                "up_direction": (0.0, 0.0, 1.0),
            }
        )

    def _read(self) -> None:
        dctx = zstandard.ZstdDecompressor()
        while not self._closed:
            try:
                raw = self._ws.recv(timeout=0.5)
            except TimeoutError:
                continue
            except Exception:
                return
            if not isinstance(raw, bytes) or len(raw) < 16:
                continue
            size, csize = struct.unpack_from("<QQ", raw, 0)
            decoded = msgspec.msgpack.decode(
                dctx.decompress(raw[16 : 16 + csize], max_output_size=size)
            )
            batch = decoded.get("messages", []) if isinstance(decoded, dict) else []
            with self._lock:
                self.messages.extend(m for m in batch if isinstance(m, dict))

    def send(self, message: dict[str, Any]) -> None:
        self._ws.send(msgspec.msgpack.encode(message))

    def gui_elements(self) -> dict[str, dict[str, Any]]:
        """uuid -> props of every GUI element this client was told about."""
        out: dict[str, dict[str, Any]] = {}
        with self._lock:
            for m in self.messages:
                kind = str(m.get("type", ""))
                if not kind.startswith("Gui") or "uuid" not in m:
                    continue
                uuid = str(m["uuid"])
                if kind == "GuiRemoveMessage":
                    out.pop(uuid, None)  # a rebuilt panel removes and re-adds its elements
                elif isinstance(m.get("props"), dict):
                    out[uuid] = m["props"]
                else:
                    out.setdefault(uuid, {})
        return out

    def uuid_of(self, label: str) -> str | None:
        for uuid, props in self.gui_elements().items():
            if props.get("label") == label:
                return uuid
        return None

    def wait_elements(self, n: int, timeout_s: float = 30.0) -> dict[str, dict[str, Any]]:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            elements = self.gui_elements()
            if len(elements) >= n:
                return elements
            time.sleep(0.1)
        raise AssertionError(f"only {len(self.gui_elements())} GUI elements arrived")

    def close(self) -> None:
        self._closed = True
        self._ws.close()
        self._thread.join(2)
