"""Number boxes that say no instead of rewriting what was typed.

Viser's number boxes (the one beside each slider and ``add_number``) are
Mantine ``NumberInput`` fields, which silently drop every character that is
not a digit, ``.`` or ``-``: ``1e30`` typed into Q11 arrives as 130, ``1e-9``
into R as -19, and ``nan``, ``inf`` or ``abc`` leave an empty box. The server
cannot tell 130 typed from 130 mangled, so the page itself must refuse the
character: a few lines of JavaScript catch such a key (or a paste) in a
number box before the field sees it, leave the box, and report it through a
hidden per-client text field; the panel then puts the box back at the value it
held when typing began and says why beside it.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import viser
from viser import _messages

REPORT_MAX_CHARS = 300

_GUARD_JS = """
(() => {
  const uuid = "%UUID%";
  const plain = /^[0-9.\\-]$/;
  const starts = new WeakMap();
  let seq = 0;
  const isBox = (el) => el instanceof HTMLInputElement &&
    el.classList.contains("mantine-NumberInput-input");
  const labelOf = (el) => {
    let n = el.parentElement;
    while (n && !n.querySelector("label")) n = n.parentElement;
    return n ? n.querySelector("label").textContent.trim().slice(0, 80) : "";
  };
  const refuse = (el, typed) => {
    const m = window.__viserMutable;
    if (m) m.sendMessage({type: "GuiUpdateMessage", uuid: uuid, updates: {value:
      JSON.stringify({seq: ++seq, label: labelOf(el), typed: String(typed).slice(0, 40),
                      start: String(starts.get(el) ?? "").slice(0, 40)})}});
    el.blur();
  };
  document.addEventListener("focusin", (e) => {
    if (isBox(e.target)) starts.set(e.target, e.target.value);
  }, true);
  document.addEventListener("keydown", (e) => {
    if (!isBox(e.target) || e.ctrlKey || e.metaKey || e.altKey || e.key.length !== 1) return;
    if (plain.test(e.key)) return;
    e.preventDefault(); e.stopImmediatePropagation();
    refuse(e.target, e.key);
  }, true);
  document.addEventListener("paste", (e) => {
    if (!isBox(e.target)) return;
    const text = (e.clipboardData ? e.clipboardData.getData("text") : "").trim();
    if (/^-?[0-9]*\\.?[0-9]*$/.test(text)) return;
    e.preventDefault(); e.stopImmediatePropagation();
    refuse(e.target, text);
  }, true);
})();
"""


@dataclass(frozen=True, slots=True)
class TypedRefusal:
    """A key (or paste) a number box refused: the box's label, what was typed, its start."""

    label: str
    typed: str
    start: float | None  # the box's value when typing began (None: not a number)

    def reason(self) -> str:
        """The one line for the page."""
        if self.typed.lower() in {"e", "+"}:
            what = "scientific notation cannot be typed here: type the plain decimal"
        else:
            what = "only digits, '.' and '-' can be typed here"
        return f"{self.label}: {self.typed!r} refused ({what})"


def parse_refusal(value: object) -> TypedRefusal | None:
    """A report from the page, or None for anything malformed (any client can send anything)."""
    if not isinstance(value, str) or not value or len(value) > REPORT_MAX_CHARS:
        return None
    try:
        data = json.loads(value)
    except ValueError:
        return None
    if not isinstance(data, dict):
        return None
    label, typed, start = data.get("label"), data.get("typed"), data.get("start")
    if not isinstance(label, str) or not isinstance(typed, str) or not isinstance(start, str):
        return None
    try:
        number: float | None = float(start) if start.strip() else None
    except ValueError:
        number = None
    if number is not None and not math.isfinite(number):
        number = None
    return TypedRefusal(label, typed, number)


def attach(client: viser.ClientHandle, on_refusal: Callable[[TypedRefusal], None]) -> Any:
    """Give ``client``'s page the guard and the hidden field it reports through."""
    field = client.gui.add_text("typing guard", initial_value="", visible=False)

    @field.on_update
    def _(event: viser.GuiEvent[Any]) -> None:
        if event.client is None:
            return
        refusal = parse_refusal(field.value)
        if refusal is not None:
            on_refusal(refusal)

    source = _GUARD_JS.replace("%UUID%", field._impl.uuid)
    # No public API runs a script in one page in viser 1.1.1: the message its plotly
    # support sends (as groundstation.ui.client_health does).
    client.gui._websock_interface.queue_message(_messages.RunJavascriptMessage(source=source))
    return field
