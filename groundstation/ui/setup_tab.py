"""The Setup tab: bring-up's steps in the live UI, for one client.

One folder per step with its Run button, a progress bar while it runs and
its verdict, line and fix beside it; Run all; the instruction of the page's
hand with Done and Cancel; Write to robot file. The steps themselves run on
the station's ``SetupRunner`` (one at a time for every page); this tab only
asks it and shows what it says, so a second page sees the step another page
runs and cannot start one. Closing the page stops the step it started.
"""

from __future__ import annotations

import logging
import threading
from typing import Any, Final

import viser

from groundstation.bringup.steps import FORWARD_TILT_DEG
from groundstation.ui.setup_hand import PageHand
from groundstation.ui.setup_runner import (
    EXPECTED_S,
    STEP_TITLES,
    STEPS,
    SetupRunner,
    SetupState,
    StepName,
)

__all__ = ["SetupTab"]

logger = logging.getLogger(__name__)

INTRO: Final = (
    "Checks the robot's wiring from its own telemetry before its first ARM. Every step "
    "refuses while the robot is ARMED."
)

STEP_ABOUT: Final[dict[StepName, str]] = {
    "imu": (
        f"Upright and still, then tilted about {FORWARD_TILT_DEG:.0f} deg forward and held: "
        "gravity and the gyro say which way the IMU chip sits."
    ),
    "gyro": "CALIBRATE with the robot still and upright: the gyro's rest offset.",
    "loop": "Two seconds of telemetry: the loop's time per iteration, overruns, lost frames.",
}

MOTORS_TEXT: Final = (
    "_Not in this tab yet: it could not yet stop a wheel at once when the page closes. Run "
    "`groundstation bringup --robot FILE --write` for the motors and encoders; until then "
    "the wiring written here is never marked confirmed._"
)

BAR_MAX: Final = 95.0
"""The progress bar stops short of full until the step has really ended."""


class SetupTab:
    """The Setup tab of one client's page.

    Parameters
    ----------
    tabs : viser tab group
        The client's tab group to add the tab to.
    client : viser.ClientHandle
        Whose page it is.
    runner : SetupRunner
        The station's bring-up runner (shared by every page).

    """

    def __init__(self, tabs: Any, client: viser.ClientHandle, runner: SetupRunner) -> None:
        self._client = client
        self.client_id = client.client_id
        self._runner = runner
        self._render_lock = threading.Lock()
        self._sent: dict[tuple[int, str], object] = {}
        self._hand: PageHand | None = None
        self._closed = False
        self._write_line = (
            f"Writes `[wiring]` into {runner.robot_path}."
            if runner.robot_path is not None
            else "No robot file: start the station with `--robot FILE` to write one."
        )
        gui = client.gui
        with tabs.add_tab("Setup", viser.Icon.CHECKLIST):
            gui.add_markdown(INTRO)
            self.status = gui.add_markdown("")
            self.instruction = gui.add_markdown("", visible=False)
            self.done = gui.add_button("Done", color="green", visible=False)
            self.cancel = gui.add_button("Cancel", color="red", visible=False)
            self.run_all = gui.add_button("Run all", icon=viser.Icon.PLAYER_PLAY)
            self.run: dict[StepName, Any] = {}
            self.progress: dict[StepName, Any] = {}
            self.result: dict[StepName, Any] = {}
            for name in STEPS:
                with gui.add_folder(STEP_TITLES[name]):
                    gui.add_markdown(STEP_ABOUT[name])
                    self.run[name] = gui.add_button(f"Run {STEP_TITLES[name]}")
                    self.progress[name] = gui.add_progress_bar(0.0, visible=False)
                    self.result[name] = gui.add_markdown("_not run yet_")
                    if name == "imu":
                        self.tilt = gui.add_markdown("")
            with gui.add_folder("Motors and encoders"):
                gui.add_markdown(MOTORS_TEXT)
            with gui.add_folder("Robot file"):
                self.write = gui.add_button("Write to robot file", icon=viser.Icon.FILE_PENCIL)
                self.write_text = gui.add_markdown("")
        self._wire()
        runner.subscribe(self.client_id, self._render)

    def close(self) -> None:
        """The page closed: stop the step it started, and stop showing anything."""
        with self._render_lock:
            self._closed = True
        self._runner.unsubscribe(self.client_id)

    # -- actions -----------------------------------------------------------------------

    def _wire(self) -> None:
        self.run_all.on_click(lambda _: self._start(STEPS))
        for name in STEPS:
            self.run[name].on_click(lambda _, name=name: self._start((name,)))
        self.done.on_click(lambda _: self._done())
        self.cancel.on_click(lambda _: self._runner.cancel(self.client_id))
        self.write.on_click(lambda _: self._write())

    def _start(self, steps: tuple[StepName, ...]) -> None:
        hand = PageHand(self._show_instruction)
        self._hand = hand
        refusal = self._runner.start(steps, self.client_id, hand)
        if refusal is not None:
            self._set(self.status, "content", f"**Not started:** {refusal}.")

    def _done(self) -> None:
        hand = self._hand
        if hand is not None:
            hand.done()

    def _write(self) -> None:
        self._write_line = self._runner.write()
        self._render(self._runner.state())

    def _show_instruction(self, text: str | None) -> None:
        with self._render_lock:
            self._put(self.instruction, "content", f"**{text}**" if text else "")
            self._put(self.instruction, "visible", text is not None)
            self._put(self.done, "visible", text is not None)

    # -- what the page shows -----------------------------------------------------------

    def _render(self, state: SetupState) -> None:
        with self._render_lock:
            mine = state.owner == self.client_id
            busy = state.running is not None
            if state.running is None:
                status = ""
            elif mine:
                status = f"**Running:** {STEP_TITLES[state.running]}"
            else:
                status = (
                    f"**{STEP_TITLES[state.running]} is running on another page**: "
                    "these buttons come back when it ends."
                )
            self._put(self.status, "content", status)
            self._put(self.cancel, "visible", mine)
            self._put(self.run_all, "disabled", busy)
            for name in STEPS:
                self._put(self.run[name], "disabled", busy)
                self._show_progress(name, state)
                self._put(self.result[name], "content", _result_text(name, state))
            self._put(self.tilt, "content", state.tilt_line)
            writable = self._runner.robot_path is not None and bool(state.wiring) and not busy
            self._put(self.write, "disabled", not writable)
            self._put(self.write_text, "content", self._write_line)

    def _show_progress(self, name: StepName, state: SetupState) -> None:
        bar = self.progress[name]
        running = state.running == name
        self._put(bar, "visible", running)
        if not running:
            return
        # a step that waits for its page's Done cannot say how far it is
        self._put(bar, "animated", state.waiting_for_page)
        fraction = 1.0 if state.waiting_for_page else state.elapsed_s / EXPECTED_S[name]
        self._put(bar, "value", round(min(BAR_MAX, 100.0 * fraction)))

    def _set(self, handle: Any, attr: str, value: object) -> None:
        with self._render_lock:
            self._put(handle, attr, value)

    def _put(self, handle: Any, attr: str, value: object) -> None:
        """Send a property only when it changed (the worker renders five times a second)."""
        key = (id(handle), attr)
        if self._closed or self._sent.get(key, _UNSENT) == value:
            return
        self._sent[key] = value
        try:
            setattr(handle, attr, value)
        except Exception:  # the page went away before close() said so: nothing to show it
            logger.debug("Setup tab of client %d: page gone", self.client_id, exc_info=True)
            self._closed = True


_UNSENT: Final = object()


def _result_text(name: StepName, state: SetupState) -> str:
    stopped = state.stopped.get(name)
    if stopped is not None:
        return f"**NOT RUN:** {stopped}"
    result = state.results.get(name)
    if result is None:
        return "_not run yet_"
    text = f"**{result.verdict.upper()}** {result.line}"
    if result.fix:
        text += f"  \n**Fix:** {result.fix}"
    return text
