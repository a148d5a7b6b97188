"""The app against an in-memory link: views that the SITL cannot exercise yet."""

from __future__ import annotations

import asyncio
import queue
import time

from pymavlink.dialects.v20 import common as mavlink2

from gcs.app import GcsConfig, make_app
from gcs.widgets.chart import Chart


class MemoryLink:
    """``MavConnection``'s interface over two queues: what the vehicle says, what we sent."""

    def __init__(self) -> None:
        self.incoming: queue.Queue[mavlink2.MAVLink_message] = queue.Queue()
        self.sent: list[mavlink2.MAVLink_message] = []
        self.mav = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
        self.vehicle = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
        self.parser = mavlink2.MAVLink(None)

    def say(self, msg: mavlink2.MAVLink_message) -> None:
        """Frame a message as the vehicle would and queue it for the reader."""
        buf = msg.pack(self.vehicle)
        self.vehicle.seq = (self.vehicle.seq + 1) % 256
        self.incoming.put(self.parser.parse_char(buf))

    def recv(self, timeout_s: float) -> mavlink2.MAVLink_message | None:
        try:
            return self.incoming.get(timeout=timeout_s)
        except queue.Empty:
            return None

    def send(self, msg: mavlink2.MAVLink_message) -> None:
        msg.pack(self.mav)
        self.sent.append(msg)

    def close(self) -> None:
        pass


def test_sliding_variables_show_on_the_dashboard_and_as_a_plot_group() -> None:
    link = MemoryLink()
    v = link.vehicle

    async def body() -> None:
        app = make_app(GcsConfig(url="memory"), connection=link)
        async with app.run_test(size=(80, 24)) as pilot:
            link.say(v.heartbeat_encode(mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_PX4,
                                        1, 0x00030000, mavlink2.MAV_STATE_STANDBY))  # fmt: skip
            for i in range(20):
                link.say(v.named_value_float_encode(i, b"S_Z", 0.01 * i))
            deadline = time.monotonic() + 5
            while "S_Z +0.19" not in str(app.main.query_one("#p-controller").render()):
                assert time.monotonic() < deadline, "S_Z not on the dashboard"
                await pilot.pause(0.05)
            app.action_tab("plots")
            while "controller" not in str(app.main.query_one("#plot-title").render()):
                assert time.monotonic() < deadline, "controller group not offered"
                await pilot.pause(0.05)
            for _ in range(3):  # altitude → attitude → controls → controller
                app.main.query_one("#plots-view").action_next_group()
            while not app.main.query("#chart-named_S_Z"):
                assert time.monotonic() < deadline, "no controller plot group"
                await pilot.pause(0.05)
            assert isinstance(app.main.query_one("#chart-named_S_Z"), Chart)
            while "S_Z" not in str(app.main.query_one("#lbl-named_S_Z").render()):
                assert time.monotonic() < deadline, "no label"
                await pilot.pause(0.05)
        # the GCS introduced itself and asked for the parameters of the new vehicle
        kinds = [m.get_type() for m in link.sent]
        assert "HEARTBEAT" in kinds and "PARAM_REQUEST_LIST" in kinds

    asyncio.run(body())
