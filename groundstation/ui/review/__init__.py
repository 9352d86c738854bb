"""The review-mode page (``groundstation replay``): a recording on the live UI's look.

``ReviewApp`` (``app.py``) puts a ``groundstation.review.ReviewFile`` on a
viser server from ``groundstation.ui.server.start_server``, reusing the live
UI's 3D robot (``ui.robot3d``) and min/max plot decimation (``ui.decimate``);
``ReviewPlots`` (``plots.py``) are the 10 s window charts and the
whole-session overview charts; ``run.py`` is the command.
"""
