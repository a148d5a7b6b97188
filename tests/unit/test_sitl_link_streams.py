"""Per-link stream schedules, as PX4 runs one mavlink instance per link and ArduPilot keeps
SRn_ rates per serial port.

Expected rates are PX4's own tables, typed here from PX4-Autopilot
src/modules/mavlink/mavlink_main.cpp (``streams_mode_normal`` / ``streams_mode_onboard``,
commit 002d0ab4fd6a): the GCS link (udp 14550, ``-m normal`` in ROMFS px4-rc.mavlink)
gets NORMAL's, the API link (udp 14540, ``-m onboard``) ONBOARD's. Counted on the
vehicle's simulated clock, in-process.
"""

from __future__ import annotations

from collections import Counter

import pytest

from quadlink.mavlink.codec import mavlink2 as M
from sitl.autopilot.config import VehicleConfig
from sitl.autopilot.vehicle import Vehicle

#: PX4 streams_mode_normal, the messages this vehicle streams (Hz).
PX4_NORMAL = {"ATTITUDE": 15.0, "ATTITUDE_QUATERNION": 10.0, "GLOBAL_POSITION_INT": 5.0,
              "LOCAL_POSITION_NED": 1.0, "SYS_STATUS": 1.0, "EXTENDED_SYS_STATE": 1.0,
              "GPS_RAW_INT": 5.0, "VFR_HUD": 4.0, "ATTITUDE_TARGET": 2.0,
              "SERVO_OUTPUT_RAW": 1.0, "HEARTBEAT": 1.0, "HIGHRES_IMU": 0.0,
              "SYSTEM_TIME": 0.0}  # fmt: skip
#: PX4 streams_mode_onboard, the same messages (VFR_HUD aside: docs/sitl.md).
PX4_ONBOARD = {"ATTITUDE": 100.0, "ATTITUDE_QUATERNION": 50.0, "GLOBAL_POSITION_INT": 50.0,
               "LOCAL_POSITION_NED": 30.0, "SYS_STATUS": 5.0, "EXTENDED_SYS_STATE": 5.0,
               "ATTITUDE_TARGET": 10.0, "SERVO_OUTPUT_RAW": 10.0, "HEARTBEAT": 1.0,
               "HIGHRES_IMU": 50.0, "SYSTEM_TIME": 1.0}  # fmt: skip


def _counts(vehicle: Vehicle, seconds: float, links: tuple[str, ...]) -> dict[str, Counter[str]]:
    """Messages per link over ``seconds`` of simulated time (an entry for every link counts
    on each)."""
    vehicle.drain()
    out = {link: Counter[str]() for link in links}
    end = vehicle.now_s + seconds
    while vehicle.now_s < end - 1e-9:
        vehicle.advance_to(min(end, vehicle.now_s + 0.05))
        for message, link in vehicle.drain():
            kind = message.get_type()
            for name in (links if link is None else (link,)):
                out[name][kind] += 1
    return out


def test_px4_gcs_link_gets_normal_rates_and_api_link_onboard_rates() -> None:
    vehicle = Vehicle()
    vehicle.name_links(["gcs", "api"])
    counts = _counts(vehicle, 10.0, ("gcs", "api"))
    for kind, rate in PX4_NORMAL.items():
        assert counts["gcs"][kind] == pytest.approx(10 * rate, abs=1), kind
    for kind, rate in PX4_ONBOARD.items():
        assert counts["api"][kind] == pytest.approx(10 * rate, abs=1), kind


def test_set_message_interval_acts_on_the_link_it_came_on() -> None:
    vehicle = Vehicle()
    vehicle.name_links(["gcs", "api"])
    msg = M.MAVLink_command_long_message(
        1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, M.MAVLINK_MSG_ID_ATTITUDE, 4000.0, 0, 0, 0, 0, 0)
    msg._header.srcSystem, msg._header.srcComponent = 255, 190
    vehicle.receive(msg, "api")
    acks = [(m, link) for m, link in vehicle.drain() if m.get_type() == "COMMAND_ACK"]
    assert [(m.result, link) for m, link in acks] == [(M.MAV_RESULT_ACCEPTED, "api")]
    counts = _counts(vehicle, 4.0, ("gcs", "api"))
    assert counts["api"]["ATTITUDE"] == pytest.approx(4 * 250, abs=1)
    assert counts["gcs"]["ATTITUDE"] == pytest.approx(4 * 15, abs=1)  # untouched
    for link, expected_us in (("api", 4000), ("gcs", round(1e6 / 15))):
        get = M.MAVLink_command_long_message(
            1, 1, M.MAV_CMD_GET_MESSAGE_INTERVAL, 0, M.MAVLINK_MSG_ID_ATTITUDE, 0, 0, 0, 0, 0, 0)
        get._header.srcSystem, get._header.srcComponent = 255, 190
        vehicle.receive(get, link)
        answers = [(m, to) for m, to in vehicle.drain() if m.get_type() == "MESSAGE_INTERVAL"]
        assert [(m.interval_us, to) for m, to in answers] == [(expected_us, link)]


def test_a_message_due_on_several_links_is_built_once() -> None:
    """HEARTBEAT at 1 Hz on both links: one entry for every link, not one per link."""
    vehicle = Vehicle()
    vehicle.name_links(["gcs", "api"])
    vehicle.drain()
    vehicle.advance_to(vehicle.now_s + 0.9)  # the first heartbeat of each link, at once
    beats = [link for m, link in vehicle.drain() if m.get_type() == "HEARTBEAT"]
    assert beats == [None]


def test_ardupilot_srn_rates_are_per_serial_port() -> None:
    """ArduPilot SITL: SERIAL0 (5760, and the UDP GCS link) streams its SR0_ rates,
    SERIAL1/2 start silent (SRn_ 0); REQUEST_DATA_STREAM on SERIAL2 sets SR2_ only."""
    vehicle = Vehicle(VehicleConfig(autopilot="ardupilot"))
    vehicle.name_links(["serial0", "serial1", "serial2", "gcs"])
    counts = _counts(vehicle, 4.0, ("serial0", "serial1", "serial2", "gcs"))
    assert counts["serial0"]["ATTITUDE"] > 0 and counts["gcs"]["ATTITUDE"] > 0
    assert counts["serial1"]["ATTITUDE"] == 0 and counts["serial2"]["ATTITUDE"] == 0
    request = M.MAVLink_request_data_stream_message(1, 1, M.MAV_DATA_STREAM_ALL, 4, 1)
    request._header.srcSystem, request._header.srcComponent = 255, 190
    vehicle.receive(request, "serial2")
    assert vehicle.params["SR2_EXTRA1"] == 4 and vehicle.params["SR1_EXTRA1"] == 0
    counts = _counts(vehicle, 4.0, ("serial0", "serial1", "serial2", "gcs"))
    assert counts["serial2"]["ATTITUDE"] == pytest.approx(4 * 4, abs=1)  # EXTRA1 at 4 Hz
    assert counts["serial1"]["ATTITUDE"] == 0


def test_an_out_link_in_onboard_mode_streams_what_the_api_link_streams() -> None:
    # PX4's `mavlink start -m onboard` on any link gives streams_mode_onboard: ATTITUDE
    # 100 Hz there against NORMAL's 15 Hz (mavlink_main.cpp).
    vehicle = Vehicle(VehicleConfig(onboard_links=("api", "out0")))
    vehicle.name_links(["gcs", "api", "out0"])
    counts = _counts(vehicle, 4.0, ("gcs", "api", "out0"))
    assert counts["gcs"]["ATTITUDE"] == pytest.approx(4 * 15, abs=1)
    assert counts["api"]["ATTITUDE"] == pytest.approx(4 * 100, abs=1)
    assert counts["out0"]["ATTITUDE"] == pytest.approx(4 * 100, abs=1)
