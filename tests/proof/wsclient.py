"""A viser websocket client without a browser: what a modified page could send.

The transport is the UI tests' ``RawClient`` (viser 1.1.1 wire format: msgpack
dicts up, zstd-framed msgpack batches down, subprotocol ``viser-v<version>``);
this adds the view the security tests need: the live set of GUI elements.
"""

from __future__ import annotations

import time
from typing import Any

from tests.ui.rawclient import RawClient


class WsClient(RawClient):
    def gui_elements(self) -> dict[str, dict[str, Any]]:
        """uuid -> props of every GUI element this client was told about (and not removed)."""
        out: dict[str, dict[str, Any]] = {}
        for m in self.find(lambda m: True):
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
        """The uuid of a live (not removed) element with that label."""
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
