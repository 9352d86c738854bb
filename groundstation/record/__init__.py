"""Session recording to MCAP and its review: the only ``mcap`` importer.

- ``Recorder``: a ``SessionListener`` writing ``NAME.mcap.part`` crash-safely,
  renamed to ``NAME.mcap`` when closed (topics: ``_schemas.TOPICS``).
- ``open_recording`` -> ``Recording``: summary, metadata and the overview
  attachment fast, messages on demand; unfinished, foreign and empty files
  open with notes.
- ``salvage`` / ``salvage_leftovers`` / ``start_salvage_leftovers``: make
  unfinished files valid (the station calls the last one at start-up).
- ``summarize`` -> ``SessionSummary``: what ``groundstation inspect`` prints.
- ``export_csv``: one CSV per topic.
- ``synthetic``: a scripted session of real wire messages (tests, benchmarks).

Measured (1 h at 500 Hz, 5.76 M messages, 285 MB, on the team's 2 loaded
cores): open + summary 23 ms (the mcap library's ``get_summary`` alone:
240 ms), a 1 s window 28 ms, salvage of 54 min 72 s; kill -9 loses
0.3-0.7 s; the Recorder costs 1.25x a bare ``Writer`` (bench/record_overhead.py).
"""

from groundstation.record.export import ExportReport as ExportReport
from groundstation.record.export import export_csv as export_csv
from groundstation.record.overview import Overview as Overview
from groundstation.record.reader import RecordedMessage as RecordedMessage
from groundstation.record.reader import Recording as Recording
from groundstation.record.reader import TopicInfo as TopicInfo
from groundstation.record.reader import open_recording as open_recording
from groundstation.record.recorder import Recorder as Recorder
from groundstation.record.recorder import default_recording_path as default_recording_path
from groundstation.record.recorder import install_sigterm_handler as install_sigterm_handler
from groundstation.record.salvage import SalvageReport as SalvageReport
from groundstation.record.salvage import needs_salvage as needs_salvage
from groundstation.record.salvage import salvage as salvage
from groundstation.record.salvage import salvage_leftovers as salvage_leftovers
from groundstation.record.salvage import start_salvage_leftovers as start_salvage_leftovers
from groundstation.record.summary import SessionSummary as SessionSummary
from groundstation.record.summary import summarize as summarize

__all__ = [
    "ExportReport",
    "Overview",
    "RecordedMessage",
    "Recorder",
    "Recording",
    "SalvageReport",
    "SessionSummary",
    "TopicInfo",
    "default_recording_path",
    "export_csv",
    "install_sigterm_handler",
    "needs_salvage",
    "open_recording",
    "salvage",
    "salvage_leftovers",
    "start_salvage_leftovers",
    "summarize",
]
