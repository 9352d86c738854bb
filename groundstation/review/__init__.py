"""Review of recorded sessions: the logic behind ``groundstation replay`` and ``sweep``.

No UI here (``groundstation.ui.review`` draws it) and no ``mcap`` import
(``groundstation.record`` reads the files):

- ``ReviewFile`` (``open_review``): a recording with a time index: the
  summary and overview at once, ``frame_at`` (seek) and ``window`` (plots)
  read on demand through a cache of one-second buckets.
- ``timeline_events``: parameter changes, faults, pushes, arm/disarm to jump to.
- ``CompareAlignment`` / ``aligned_window``: a second file on the first one's time base.
- ``what_if``: another Kalman tuning over a recorded range (filterpy, through
  ``groundstation.design.kalman_preview``).
- ``range_csv``: CSV of a time range (through ``groundstation.record.export_csv``).
- ``plot_png``: a plot as PNG with numpy and zlib only.
- ``sweep``: the paper's tuning table on the simulated robot.
"""

from groundstation.review.compare import CompareAlignment as CompareAlignment
from groundstation.review.compare import aligned_window as aligned_window
from groundstation.review.events import TimelineEvent as TimelineEvent
from groundstation.review.events import timeline_events as timeline_events
from groundstation.review.export import range_csv as range_csv
from groundstation.review.timeline import Frame as Frame
from groundstation.review.timeline import ReviewFile as ReviewFile
from groundstation.review.timeline import Window as Window
from groundstation.review.timeline import open_review as open_review
from groundstation.review.whatif import WhatIf as WhatIf
from groundstation.review.whatif import what_if as what_if

__all__ = [
    "CompareAlignment",
    "Frame",
    "ReviewFile",
    "TimelineEvent",
    "Window",
    "aligned_window",
    "open_review",
    "range_csv",
    "timeline_events",
    "what_if",
]
