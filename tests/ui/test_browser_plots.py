"""The live charts' axes in a real headless Chromium: every value label is drawn whole.

The charts are the station's own (:class:`groundstation.ui.plots.LivePlots` on
the station's server) fed a window of telemetry whose values need long labels:
u around -2.575 N with a small spread (labels such as ``-2.575``), J in the
hundreds of thousands, a gyro rate whose top tick lies on the plot's top edge.
The page's uPlot charts are then measured where they draw: each y value's
text, in the axis's own font, must fit between the canvas's left edge and the
tick, and the top value's text must lie below the canvas's top edge.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
import viser

from groundstation.ui.live_model import COLUMNS, Window
from groundstation.ui.plots import LivePlots
from groundstation.ui.server import start_server
from tests.ui.conftest import _OPEN_CONTEXTS, CONTROLS_TIMEOUT_MS, VIEWPORT, wait_for

pytestmark = [pytest.mark.browser, pytest.mark.timeout(300)]

#: Where each y value label of one chart is drawn, in the chart's CSS pixels.
LABELS_JS = """(id) => {
  const u = window.__viserTestpoints.uplots[id].chart;
  const axis = u.axes[1];
  const ctx = document.createElement("canvas").getContext("2d");
  ctx.font = axis.font[0];
  const fontPx = axis.font[1];
  const top = u.bbox.top / devicePixelRatio;
  return axis._values.map((text, i) => {
    const y = top + u.valToPos(axis._splits[i], "y");
    return {text: text, width: ctx.measureText(text).width,
            room: axis._size - axis.ticks.size - axis.gap, top: y - fontPx / 2};
  });
}"""


def telemetry_window(n: int = 2000) -> Window:
    """Ten seconds of telemetry whose y values need long labels."""
    t = np.linspace(0.0, 10.0, n)
    data = np.zeros((len(COLUMNS), n))
    col = {name: i for i, name in enumerate(COLUMNS)}
    data[col["t_s"]] = t
    data[col["kf_angle_deg"]] = -1.5 * np.sin(t)
    data[col["acc_angle_deg"]] = -1.6 * np.sin(t)
    data[col["gyro_rate_dps"]] = 50.0 + 50.0 * np.cos(t)  # 0 .. 100: a tick on the top edge
    data[col["u"]] = -2.575 + 0.004 * np.sin(3.0 * t)  # the reported "-2.575 drawn as 2.575"
    data[col["J"]] = 1.25e5 * t  # up to 1,250,000
    data[col["x_m"]] = -0.0004 * t
    data[col["x_dot_mps"]] = -0.0004
    empty = np.zeros(0)
    return Window(0, data, empty, empty, empty)


@pytest.fixture
def charts() -> Iterator[tuple[viser.ViserServer, LivePlots, str]]:
    server, address = start_server(port=0)
    try:
        plots = LivePlots(server)
        plots.update(telemetry_window(), j_opt=9.0e5)
        yield server, plots, address.url
    finally:
        server.stop()


def labels_of(page: Any, plots: LivePlots, key: str) -> list[dict[str, Any]]:
    uuid = plots.handles[key]._impl.uuid
    return wait_for(
        lambda: (
            page.evaluate(
                "(id) => window.__viserTestpoints && window.__viserTestpoints.uplots[id] ? "
                "window.__viserTestpoints.uplots[id].chart.axes[1]._values.length : 0",
                uuid,
            )
            and page.evaluate(LABELS_JS, uuid)
        ),
        60,
        f"the {key} chart's labels",
    )


def test_every_y_label_is_drawn_whole(browser: Any, charts: Any) -> None:
    _, plots, url = charts
    context = browser.new_context(viewport=VIEWPORT)
    _OPEN_CONTEXTS.append(context)
    page = context.new_page()
    page.set_default_timeout(CONTROLS_TIMEOUT_MS)
    page.goto(url)
    u_labels = labels_of(page, plots, "u")
    assert any(label["text"].startswith("-2.57") for label in u_labels), u_labels
    for key in plots.handles:
        for label in labels_of(page, plots, key):
            # The text ends at the tick and runs left: wider than the room, its
            # first characters (a minus sign) fall off the canvas.
            assert label["width"] <= label["room"], (key, label)
            assert label["top"] >= 0.0, (key, label)
    j_labels = [label["text"] for label in labels_of(page, plots, "J")]
    assert max(len(text) for text in j_labels) >= len("1,000,000"), j_labels
    page.close()
