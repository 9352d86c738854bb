"""Elements whose updates the page shows at once, not at its next 3D frame.

Viser's page (1.1.1) applies what the server sends frame by frame: a batch
that touches the 3D scene waits in the page's message queue for the next
animation frame, and every batch behind it waits with it (only a GUI-only
batch arriving at an empty queue is applied at once). In a browser that
draws its WebGL in software the next frame can be most of a second away, so
the status line said DISARMED long after the robot was. A few lines of
JavaScript, sent to each page the way viser's own plotly support runs a
script, watch the queue: when an update of one of the named elements
arrives, the queue is drained right after the batch that carried it (the
same drain viser runs for a page in a background tab, whose poses then
appear in the next frame), so the text is in the page within one task.

The script only reads the station's own messages; it sends nothing, so it is
given to every client, read-only viewers too. A viser whose page lacks the
queue or the drain (another version) keeps its own timing: the script then
does nothing.
"""

from __future__ import annotations

import json
from collections.abc import Iterable

import viser
from viser import _messages

_URGENT_JS = """
(() => {
  const urgent = new Set(%UUIDS%);
  const install = () => {
    const m = window.__viserMutable;
    if (!m || !Array.isArray(m.messageQueue)) return false;
    const queue = m.messageQueue;
    queue.__urgentIds = urgent;  // a page that reconnects is sent the script again
    if (queue.__urgentPush) return true;
    const push = queue.push;
    let pending = false;
    queue.__urgentPush = function (...items) {
      for (const msg of items) {
        if (!pending && msg && msg.type === "GuiUpdateMessage" && queue.__urgentIds.has(msg.uuid)) {
          pending = true;
          // After the rest of this batch is queued (the page pushes a batch in one task).
          queueMicrotask(() => {
            pending = false;
            // The batch's own frame is requested already: only the drain is moved up.
            if (m.drainMessageQueue && m.getRenderRequestState === "ready" && queue.length) {
              m.drainMessageQueue();
            }
          });
        }
      }
      return push.apply(this, items);
    };
    queue.push = queue.__urgentPush;
    return true;
  };
  if (!install()) {
    const retry = setInterval(() => { if (install()) clearInterval(retry); }, 200);
    setTimeout(() => clearInterval(retry), 30000);
  }
})();
"""


def urgent_script(uuids: Iterable[str]) -> str:
    """The page script for these element ids."""
    return _URGENT_JS.replace("%UUIDS%", json.dumps(sorted(uuids)))


def show_at_once(client: viser.ClientHandle, handles: Iterable[viser.GuiMarkdownHandle]) -> None:
    """Make ``client``'s page apply updates of ``handles`` as soon as they arrive."""
    source = urgent_script(h._impl.uuid for h in handles)
    # The documented way to run a script in one page has no public API in viser 1.1.1;
    # this is the message its own plotly support sends.
    client.gui._websock_interface.queue_message(_messages.RunJavascriptMessage(source=source))
