"""A viser client without a browser: the websocket, decoded, for what a page cannot do cheaply.

It is what a modified client could be: it sends any GUI message it likes. It is
also a cheap second "tab" (two software-rendered pages do not fit on two cores).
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
from websockets.typing import Origin, Subprotocol


class RawClient:
    def __init__(
        self, url: str, *, origin: str | None = None, headers: dict[str, str] | None = None
    ) -> None:
        ws_url = url.replace("http://", "ws://")
        protocol = Subprotocol(f"viser-v{viser.__version__}")
        self._ws = connect(
            ws_url,
            subprotocols=[protocol],
            max_size=None,
            origin=Origin(origin) if origin is not None else None,
            additional_headers=headers,
        )
        self.messages: list[dict[str, Any]] = []
        self._lock = threading.Lock()
        self._closed = False
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()
        # viser registers a client (and builds its per-client GUI) on its first camera message.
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
            payload = dctx.decompress(raw[16 : 16 + csize], max_output_size=size)
            decoded = msgspec.msgpack.decode(payload)
            batch = decoded.get("messages", []) if isinstance(decoded, dict) else []
            with self._lock:
                self.messages.extend(m for m in batch if isinstance(m, dict))

    def send(self, message: dict[str, Any]) -> None:
        self._ws.send(msgspec.msgpack.encode(message))

    def send_update(self, uuid: str, value: Any) -> None:
        self.send({"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": value}})

    def click(self, uuid: str) -> None:
        self.send_update(uuid, True)

    def find(self, predicate: Any) -> list[dict[str, Any]]:
        with self._lock:
            return [m for m in self.messages if predicate(m)]

    def uuid_of(self, label: str) -> str | None:
        """The uuid of the GUI element (of this client) with that label."""
        for m in self.find(lambda m: m.get("type", "").startswith("Gui")):
            props = m.get("props") or {}
            if isinstance(props, dict) and props.get("label") == label:
                return str(m["uuid"])
        return None

    def texts(self) -> str:
        """Every markdown content this client was sent, joined (newest last)."""
        out = []
        for m in self.find(lambda m: True):
            props = m.get("props")
            if isinstance(props, dict) and isinstance(props.get("_markdown"), str):
                out.append(props["_markdown"])
            updates = m.get("updates")
            if isinstance(updates, dict):
                for key in ("content", "_markdown"):
                    if isinstance(updates.get(key), str):
                        out.append(updates[key])
        return "\n".join(out)

    def wait_text(self, text: str, timeout_s: float = 20.0) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if text in self.texts():
                return
            time.sleep(0.1)
        raise AssertionError(f"{text!r} never reached the raw client; got {self.texts()[-600:]!r}")

    def close(self) -> None:
        self._closed = True
        self._ws.close()
        self._thread.join(2)
