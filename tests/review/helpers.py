"""Recorded synthetic sessions for the review tests, with the frames as they were written."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from groundstation.record import Recorder
from groundstation.record.synthetic import SyntheticSession, play
from protocol.messages import Telemetry


@dataclass(frozen=True)
class Written:
    """What went into the file: per telemetry frame, station time and values."""

    path: Path
    t0_ns: int
    t_s: np.ndarray
    kf_angle_deg: np.ndarray
    acc_angle_deg: np.ndarray
    gyro_rate_dps: np.ndarray
    kf_bias_dps: np.ndarray
    t_mcu_s: np.ndarray
    mode: list[int]


def record(path: Path, session: SyntheticSession) -> Written:
    items = list(session.items())
    with Recorder(path, {"firmware_version": "1.2.3"}) as recorder:
        play(recorder, iter(items))
    t0 = items[0].t_ns
    tel = [(i.t_ns, i.payload.message) for i in items if i.kind == "received"]
    tel = [(t, m) for t, m in tel if isinstance(m, Telemetry)]
    return Written(
        path,
        t0,
        np.array([(t - t0) / 1e9 for t, _ in tel]),
        np.array([m.kf_angle_deg for _, m in tel]),
        np.array([m.acc_angle_deg for _, m in tel]),
        np.array([m.gyro_rate_dps for _, m in tel]),
        np.array([m.kf_bias_dps for _, m in tel]),
        np.array([m.t_us * 1e-6 for _, m in tel]),
        [m.mode for _, m in tel],
    )
