"""The Textual GCS switching ArduCopter's modes, driven by Textual's pilot, against the
scripted ArduCopter of tests/scripted_copter.py (in-process: no sockets, no SITL).

The copter's clock runs on the reader's calls (each empty receive is 20 ms of copter
time); every wait is on the app's or the copter's state. Expected: the names and numbers
of contract §1.3, DO_SET_MODE(1, number) as MAVProxy sends it (§3).
"""

from __future__ import annotations

import asyncio
import time
from typing import Any

from gcs_pilot import ARDUCOPTER_PICKABLE, pick_mode, press, text_of, until
from scripted_copter import ALT_HOLD, LOITER, ScriptedCopter

from gcs.app import GcsConfig, make_app
from gcs.widgets.dashboard import StatusPanel

#: Wall seconds the copter's link yields per empty receive: a peer paced so it does not
#: take a whole core from the UI thread (pacing, not synchronisation).
YIELD_S = 0.002


class PacedCopter(ScriptedCopter):
    def recv(self, timeout_s: float) -> Any:
        msg = super().recv(timeout_s)
        if msg is None:
            time.sleep(YIELD_S)
        return msg


def test_mode_picker_lists_arducopter_modes_and_switches_them() -> None:
    copter = PacedCopter(mass_kg=1.0, max_thrust_n=20.0)
    app = make_app(GcsConfig(url="scripted"), copter)

    async def body() -> None:
        async with app.run_test(size=(80, 24)) as pilot:
            await until(pilot, lambda: "STABILIZE" in text_of(app, StatusPanel), 10, "STABILIZE")
            names = await pick_mode(pilot, app, "ALT_HOLD")
            assert set(ARDUCOPTER_PICKABLE) <= set(names), names
            assert "OFFBOARD" not in names and "AUTO.LOITER" not in names  # PX4's, not its own
            await until(pilot, lambda: app.current_vehicle().mode == "ALT_HOLD", 5, "ALT_HOLD")
            assert copter.state.mode == ALT_HOLD
            await press(pilot, "h")  # Hold is LOITER on ArduCopter
            await until(pilot, lambda: app.current_vehicle().mode == "LOITER", 5, "LOITER")
            assert copter.state.mode == LOITER
            switches = [(m.param1, m.param2) for m in copter.sent("COMMAND_LONG")]
            assert switches == [(1.0, float(ALT_HOLD)), (1.0, float(LOITER))]
            await press(pilot, "q")
            await until(pilot, lambda: not app.is_running, 5, "quit")

    asyncio.run(body())
