"""Driving the Textual GCS from a test: wait on the app's state, type keys.

Shared by the GCS tests against a real SITL (tests/processes/test_gcs_app.py) and
against the scripted ArduCopter (tests/unit/test_gcs_app_ardupilot.py).
"""

from __future__ import annotations

import time
from collections.abc import Callable

from textual import events
from textual.keys import _character_to_key

from gcs.app import GcsApp


async def until(pilot: object, cond: Callable[[], object], timeout_s: float, what: str) -> None:
    """Let the app run until ``cond()`` holds; fail with ``what`` after ``timeout_s``.

    The timeout is what the step takes on an idle machine; with a core busy elsewhere the
    app, its reader thread and the SITL share what is left, so each wait is given three
    times that (at least 10 s). A passing run never waits that long: only a stuck one."""
    timeout_s = max(3.0 * timeout_s, 10.0)
    deadline = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > deadline:
            app = pilot.app  # type: ignore[attr-defined]
            vehicle = app.current_vehicle()
            state = (
                f"mode {vehicle.mode}, armed {vehicle.armed}, commands "
                f"{[(c.label, c.result, round(c.sent_s, 2)) for c in vehicle.commands]}, "
                f"log {[(line.text, round(line.time_s, 2)) for line in vehicle.status_log]}"
                if vehicle
                else "no vehicle"
            )
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}; {state}")
        await pilot.pause(0.05)  # type: ignore[attr-defined]


async def press(pilot: object, *keys: str) -> None:
    """Type keys as the terminal would, without ``Pilot.press``'s wait for CPU idle.

    Pilot waits (up to 1 s, twice per key) for the process to go idle, which it never does
    while the reader thread takes in a fast SITL's telemetry; here each key is posted
    and given a few frames.
    """
    app = pilot.app  # type: ignore[attr-defined]
    for key in keys:
        char = key if len(key) == 1 else None
        name = _character_to_key(key) if char is not None and not key.isalnum() else key
        app.post_message(events.Key(name, char))
        await pilot.pause(0.05)  # type: ignore[attr-defined]


def text_of(app: GcsApp, widget_type: type) -> str:
    return str(app.query_one(widget_type).render())


#: ArduCopter's everyday modes (contract §1.3): the GCS's picker must list them all for an
#: ArduPilot vehicle.
ARDUCOPTER_PICKABLE = ("STABILIZE", "ALT_HOLD", "LOITER", "POSHOLD", "GUIDED", "GUIDED_NOGPS",
                       "BRAKE", "RTL", "LAND")  # fmt: skip


async def pick_mode(pilot: object, app: GcsApp, name: str) -> list[str]:
    """Open the mode picker (m), choose ``name`` and confirm; the modes it listed."""
    from textual.widgets import OptionList

    from gcs.widgets.dialogs import PickScreen

    await press(pilot, "m")
    # The screen is pushed before its widgets are mounted: wait for the list itself.
    await until(pilot, lambda: isinstance(app.screen, PickScreen)
                and bool(app.screen.query(OptionList)), 5, "mode picker")  # fmt: skip
    options = app.screen.query_one(OptionList)
    names = [str(options.get_option_at_index(i).prompt) for i in range(options.option_count)]
    assert name in names, names
    options.highlighted = names.index(name)
    await press(pilot, "enter")
    return names
