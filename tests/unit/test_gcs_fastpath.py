"""gcs.fastpath folds telemetry frames into the same model pymavlink's objects give.

The reference is pymavlink itself: the same datagrams, decoded by ``MAVLink.parse_buffer``
and applied one message object at a time (the GCS's general path), must leave every
displayed value, series, tally and loss count as the fast path leaves them.
"""

from __future__ import annotations

import math
import random

from pymavlink.dialects.v20 import common as mavlink2

from gcs.fastpath import TelemetryFolder
from gcs.model import TELEMETRY_FIELDS, Fleet, VehicleModel


def _frames(sysid: int) -> list[bytes]:
    """One vehicle's heartbeat and a little of everything, packed by pymavlink."""
    mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=1)
    msgs = [
        mav.heartbeat_encode(mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_PX4,
                             mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0x00030000,
                             mavlink2.MAV_STATE_STANDBY),
        mav.attitude_encode(1234, 0.1, -0.2, 3.0, 0.0, 0.0, 0.0),  # trailing zeros: trimmed
        mav.attitude_encode(1244, 0.15, -0.25, 3.05, 0.5, 0.6, 0.7),
        mav.global_position_int_encode(2000, 473977420, 85455940, 500_000, 12_345, 1, 2, 3, 0),
        mav.local_position_ned_encode(2001, 1.0, 2.0, -3.0, 0.3, 0.4, -0.5),
        mav.sys_status_encode(0, 0, 0, 500, 15_800, 1_234, 77, 0, 0, 0, 0, 0, 0),
        mav.battery_status_encode(0, 0, 0, 2500, [0xFFFF] * 10, 990, 0, 0, 76),
        mav.extended_sys_state_encode(0, mavlink2.MAV_LANDED_STATE_IN_AIR),
        mav.servo_output_raw_encode(10, 0, 1100, 1200, 1300, 1400, 0, 0, 0, 0),
        mav.actuator_output_status_encode(11, 4, [100.0, 200.0, 300.0, 400.0] + [0.0] * 28),
        mav.attitude_target_encode(12, 0, [0.9, 0.1, 0.2, 0.3], 0.01, 0.02, 0.03, 0.6),
        mav.highres_imu_encode(13, 0.1, 0.2, 9.8, 0, 0, 0, 0, 0, 0, 1013.0, 0, 0, 20.0, 0xFFFF),
        mav.statustext_encode(mavlink2.MAV_SEVERITY_WARNING, b"low battery"),
    ]
    out = []
    for msg in msgs:
        out.append(bytes(msg.pack(mav)))
        mav.seq = (mav.seq + 1) % 256
    return out


def _datagrams() -> list[bytes]:
    """Two vehicles interleaved, several frames a datagram, one frame lost, one corrupted."""
    a, b = _frames(1), _frames(2)
    bad = bytearray(b[4])  # vehicle 2's LOCAL_POSITION_NED with a flipped payload bit
    bad[12] ^= 0x01
    b[4] = bytes(bad)
    frames = [f for pair in zip(a, b, strict=True) for f in pair]
    frames.remove(b[3])  # vehicle 2's GLOBAL_POSITION_INT never arrives: a sequence gap
    return [b"".join(frames[i : i + 5]) for i in range(0, len(frames), 5)]


def _object_path(datagrams: list[bytes]) -> Fleet:
    fleet = Fleet(255)
    parser = mavlink2.MAVLink(None)
    parser.robust_parsing = True  # a bad CRC is a BAD_DATA, as on a mavutil link
    for t, data in enumerate(datagrams):
        for msg in parser.parse_buffer(data) or []:
            if msg.get_type() != "BAD_DATA":
                fleet.apply(msg, float(t))
    return fleet


def _fast_path(datagrams: list[bytes]) -> tuple[Fleet, TelemetryFolder]:
    fleet = Fleet(255)
    folder = TelemetryFolder(fleet)
    parser = mavlink2.MAVLink(None)
    parser.robust_parsing = True  # a bad CRC is a BAD_DATA, as on a mavutil link

    def slow(data: bytes) -> None:
        for msg in parser.parse_buffer(data) or []:
            if msg.get_type() != "BAD_DATA":
                fleet.apply(msg, now_s)

    for t, data in enumerate(datagrams):
        now_s = float(t)
        folder.feed(data, now_s, slow)
    return fleet, folder


DISPLAYED = ("roll_deg", "pitch_deg", "yaw_deg", "attitude_stamp_ms", "alt_m", "alt_amsl_m",
             "climb_m_s", "lat_deg", "lon_deg", "north_m", "east_m", "down_m",
             "ground_speed_m_s", "battery_v", "battery_pct", "battery_a", "landed_state",
             "rotor_us", "rotor_rad_s", "target_deg", "target_rates_deg_s", "target_thrust",
             "mode", "armed", "last_rx_s")  # fmt: skip


def _same(a: object, b: object) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if isinstance(a, tuple) and isinstance(b, tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return a == b


def _compare(ref: VehicleModel, fast: VehicleModel) -> None:
    for name in DISPLAYED:
        assert _same(getattr(ref, name), getattr(fast, name)), name
    for key, series in ref.series.items():
        assert list(series.t_s) == list(fast.series[key].t_s), key
        assert list(series.v) == list(fast.series[key].v), key
    assert {k: s.count for k, s in ref.types.items()} == {k: s.count for k, s in fast.types.items()}
    assert (ref.link.received, ref.link.lost) == (fast.link.received, fast.link.lost)
    assert [line.text for line in ref.status_log] == [line.text for line in fast.status_log]
    assert ref.nav.track == fast.nav.track


def test_fast_path_gives_the_object_paths_model() -> None:
    datagrams = _datagrams()
    ref = _object_path(datagrams)
    fast, folder = _fast_path(datagrams)
    assert sorted(ref.by_sysid) == sorted(fast.by_sysid) == [1, 2]
    for sysid in (1, 2):
        _compare(ref.by_sysid[sysid], fast.by_sysid[sysid])
    assert ref.received == fast.received
    assert folder.folded >= 18, "telemetry went the slow way"


def test_fast_path_values_are_the_senders() -> None:
    """Independent of both paths: the values the frames were packed with."""
    fast, _ = _fast_path(_datagrams())
    one, two = fast.by_sysid[1], fast.by_sysid[2]
    assert one.roll_deg == math.degrees(mavlink2.struct.unpack("<f", mavlink2.struct.pack(
        "<f", 0.15))[0])  # fmt: skip
    assert one.attitude_stamp_ms == 1244
    assert one.lat_deg == 473977420 * 1e-7 and one.alt_m == 12.345
    assert one.battery_v == 15.8 and one.battery_pct == 76.0  # BATTERY_STATUS came last
    assert one.rotor_us == (1100, 1200, 1300, 1400)
    assert one.rotor_rad_s == (100.0, 200.0, 300.0, 400.0)
    assert one.landed_state == "IN_AIR"
    assert one.types["HIGHRES_IMU"].count == 1
    imu = one.types["HIGHRES_IMU"].message()  # kept as a frame, decoded when asked
    assert imu.get_type() == "HIGHRES_IMU" and abs(imu.zacc - 9.8) < 1e-6
    assert two.link.lost == 2, "the missing frame and the corrupted one (dropped) are lost"
    assert math.isnan(two.north_m), "the corrupted frame was applied"
    assert [line.text for line in one.status_log] == ["low battery"]


def test_every_telemetry_handler_has_a_fast_plan() -> None:
    names = {cls.msgname for cls in mavlink2.mavlink_map.values()}
    assert set(TELEMETRY_FIELDS) <= names
    folder = TelemetryFolder(Fleet(255))
    planned = {plan[0] for plan in folder._plans.values()}
    assert set(TELEMETRY_FIELDS) <= planned
    assert not planned & {"HEARTBEAT", "COMMAND_ACK", "PARAM_VALUE", "STATUSTEXT",
                          "MISSION_ITEM_INT", "HOME_POSITION"}  # fmt: skip


def test_hostile_datagrams_neither_raise_nor_count_as_telemetry() -> None:
    """Cut, flipped and random bytes: the fast path hands what it cannot vouch for (by
    the frame's CRC) to the general parser, which drops it; the reader thread lives on."""
    rng = random.Random(18)
    good = _datagrams()
    fleet, folder = _fast_path(good)  # two known vehicles, so their frames are fast
    folded0 = folder.folded
    parser = mavlink2.MAVLink(None)
    parser.robust_parsing = True
    slow_bytes = 0

    def slow(data: bytes) -> None:
        nonlocal slow_bytes
        slow_bytes += len(data)
        for msg in parser.parse_buffer(data) or []:
            if msg.get_type() != "BAD_DATA":
                fleet.apply(msg, 99.0)

    for _ in range(2000):
        data = bytearray(rng.choice(good))
        kind = rng.randrange(3)
        if kind == 0:
            data = data[: rng.randrange(1, len(data))]
        elif kind == 1:
            for _ in range(rng.randrange(1, 4)):
                data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
        else:
            data = bytearray(rng.randbytes(rng.randrange(1, 300)))
        folder.feed(bytes(data), 99.0, slow)
    assert slow_bytes > 0
    # a frame the fast path took had a good CRC: a corrupted copy is taken only when the
    # flips happened to leave a valid frame (a cut datagram's whole frames are still good)
    assert folder.folded > folded0
    sent_rolls = {math.degrees(mavlink2.struct.unpack("<f", mavlink2.struct.pack("<f", r))[0])
                  for r in (0.1, 0.15)}  # fmt: skip
    for vehicle in fleet.by_sysid.values():
        if vehicle.system_id in (1, 2):
            assert vehicle.roll_deg in sent_rolls, "a corrupted ATTITUDE was shown"
