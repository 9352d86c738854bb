"""fm_atan2_deg as the AVR compiles it, in simavr: within fastmath.h's error bound.

The host test (``firmware/tests/test_fastmath.c``) proves the bound on the host's
build, whose ``int`` is 32 bits; the AVR's is 16, so an integer product that fits on
the host can overflow on the robot (one did: 0.25 deg low). ``make bench`` runs the
AVR build against avr-libc's ``atan2f`` over 3,000 raw pairs and prints the worst error.
"""

from __future__ import annotations

import re
import subprocess

from .conftest import FIRMWARE

# fastmath.h: 0.0011 deg; avr-libc's atan2f and the float subtraction add a few ulps of
# 180 deg (1.5e-5 deg each).
BOUND_UDEG = 1_100 + 50


def test_avr_atan2_within_the_bound() -> None:
    out = subprocess.run(
        ["make", "-s", "-C", str(FIRMWARE), "bench"],
        capture_output=True,
        text=True,
        check=True,
        timeout=300,
    ).stdout
    found = re.search(r"fm_atan2_deg max error \(udeg\) (\d+)", out)
    assert found, out
    assert int(found.group(1)) <= BOUND_UDEG
