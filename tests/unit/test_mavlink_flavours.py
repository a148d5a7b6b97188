"""The flavour tables against independent sources: pymavlink's and MAVProxy's own maps,
the contract's numbers (§1.2, §1.3, §2.7, §3) and the IEEE-754 bits of the float."""

from __future__ import annotations

import math
import struct

import pytest

from quadlink.mavlink.dialect import mavlink2 as M
from quadlink.mavlink.dialect import mavutil
from quadlink.mavlink.flavours import Flavour, flavour_of

PX4, AP = Flavour.PX4, Flavour.ARDUPILOT


def test_the_flavour_comes_from_heartbeat_autopilot() -> None:
    assert flavour_of(12) is PX4  # MAV_AUTOPILOT_PX4
    assert flavour_of(3) is AP  # MAV_AUTOPILOT_ARDUPILOTMEGA
    assert flavour_of(0) is None and flavour_of(8) is None  # generic, invalid
    assert PX4.autopilot == 12 and AP.autopilot == 3


def test_arducopter_numbers_are_pymavlinks() -> None:
    """pymavlink's quadrotor map (what MAVProxy names and sends) for every mode we define;
    pymavlink has two more (POSITION 8, OF_LOITER 10) that ArduCopter no longer has."""
    acm = mavutil.mode_mapping_acm
    ours = {m.custom_mode: m.name for m in AP.modes}
    for number, name in ours.items():
        assert acm[number] == name
    assert set(acm) - set(ours) <= {8, 10, 29}
    # The contract's table (§1.3), a few by hand.
    for name, number in (("STABILIZE", 0), ("ALT_HOLD", 2), ("GUIDED", 4), ("LOITER", 5),
                         ("RTL", 6), ("LAND", 9), ("POSHOLD", 16), ("BRAKE", 17),
                         ("GUIDED_NOGPS", 20), ("SMART_RTL", 21)):  # fmt: skip
        mode = AP.mode(name.lower())
        assert mode is not None and mode.custom_mode == number


def test_arducopter_heartbeat_decoding_needs_the_custom_mode_flag() -> None:
    """pymavlink's mode_string_v10: the number counts only with CUSTOM_MODE_ENABLED."""
    assert AP.mode_name(M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | 128, 5) == "LOITER"
    assert AP.mode_name(0, 5) == "custom 0x5"
    assert AP.mode_name(1, 12) == "custom 0xc"  # a number ArduCopter does not use


def test_px4_custom_modes_are_the_contracts_values() -> None:
    for name, custom in (("OFFBOARD", 393216), ("POSCTL", 196608), ("AUTO.LOITER", 50593792),
                         ("AUTO.TAKEOFF", 33816576), ("AUTO.LAND", 100925440),
                         ("AUTO.RTL", 84148224)):  # fmt: skip
        mode = PX4.mode(name)
        assert mode is not None and mode.custom_mode == custom
        assert PX4.mode_name(0, custom) == name  # base_mode ignored on PX4
    assert PX4.mode("LOITER") == PX4.mode("AUTO.LOITER")  # pymavlink's short name


def test_do_set_mode_params_as_mavproxy_and_mavsdk_send_them() -> None:
    # MAVProxy `mode GUIDED` against ArduPilot: COMMAND_LONG(176, p1=1, p2=4) (contract §3).
    assert AP.mode("GUIDED").set_mode_params() == (1.0, 4.0, 0.0)  # type: ignore[union-attr]
    # PX4 Hold: main AUTO (4), sub LOITER (3) (contract §1.2).
    assert PX4.mode("AUTO.LOITER").set_mode_params() == (1.0, 4.0, 3.0)  # type: ignore[union-attr]


def test_the_vehicle_reads_do_set_mode_back() -> None:
    """MAVProxy's `mode LOITER` to ArduPilot is (1, 5); to PX4 Hold (1, 4, 3); without
    CUSTOM_MODE_ENABLED there is no custom mode to read (both autopilots ignore it)."""
    assert AP.mode_from_set_mode(1, 5).name == "LOITER"  # type: ignore[union-attr]
    assert PX4.mode_from_set_mode(1, 4, 3).name == "AUTO.LOITER"  # type: ignore[union-attr]
    assert PX4.mode_from_set_mode(129, 6, math.nan).name == "OFFBOARD"  # type: ignore[union-attr]
    assert AP.mode_from_set_mode(0, 5) is None and AP.mode_from_set_mode(1, 12) is None


def test_roles_per_flavour() -> None:
    assert (PX4.offboard_mode.name, PX4.hold_mode.name, PX4.land_mode.name,
            PX4.return_mode.name) == ("OFFBOARD", "AUTO.LOITER", "AUTO.LAND", "AUTO.RTL")
    assert (AP.offboard_mode.custom_mode, AP.hold_mode.custom_mode, AP.land_mode.custom_mode,
            AP.return_mode.custom_mode, AP.takeoff_mode.custom_mode) == (20, 5, 9, 6, 4)
    picked = {m.name for m in AP.pickable_modes}
    assert {"STABILIZE", "ALT_HOLD", "LOITER", "GUIDED", "GUIDED_NOGPS", "RTL", "LAND",
            "BRAKE", "POSHOLD"} <= picked  # issue 14's list


def test_unused_command_params() -> None:
    px4 = PX4.command_params(1.0)
    assert px4[0] == 1.0 and len(px4) == 7 and all(math.isnan(p) for p in px4[1:])
    assert AP.command_params(1.0) == (1.0, 0, 0, 0, 0, 0, 0)
    # ArduCopter's NAV_TAKEOFF: altitude in param7 (issue 14, MAVProxy `takeoff 5`).
    assert AP.takeoff_params(5.0) == (0, 0, 0, 0, 0, 0, 5.0)
    with pytest.raises(ValueError):
        AP.takeoff_params(None)
    assert all(math.isnan(p) for p in PX4.takeoff_params(None))


def test_parameter_encodings() -> None:
    """PX4 bytewise (an INT32's bits in the float), ArduPilot C-cast (the value as float),
    contract §2.7; the capability bits are common.xml's 16 and 131072."""
    int32 = M.MAV_PARAM_TYPE_INT32
    (bits_of_8,) = struct.unpack("<f", struct.pack("<i", 8))
    assert PX4.encode_param(8, int32) == bits_of_8
    assert AP.encode_param(8, int32) == 8.0
    assert AP.decode_param(8.0, int32) == 8.0 and PX4.decode_param(bits_of_8, int32) == 8.0
    assert AP.encode_param(2.5, M.MAV_PARAM_TYPE_REAL32) == 2.5
    assert AP.encode_param(-3, M.MAV_PARAM_TYPE_INT8) == -3.0
    with pytest.raises(ValueError):
        AP.encode_param(300, M.MAV_PARAM_TYPE_INT8)
    assert PX4.param_encoding_capability == 16 and AP.param_encoding_capability == 131072


def test_arducopter_heartbeat_base_mode() -> None:
    """STABILIZE(16) | MANUAL_INPUT(64) | CUSTOM_MODE(1) always, GUIDED(8) where the
    position is held, ARMED(128) (ArduCopter GCS_MAVLINK_Copter::base_mode)."""
    from quadlink.mavlink.ardupilot_modes import CopterMode, heartbeat_base_mode

    assert heartbeat_base_mode(CopterMode.STABILIZE, armed=False) == 16 | 64 | 1
    assert heartbeat_base_mode(CopterMode.LOITER, armed=True) == 16 | 64 | 1 | 8 | 128
    assert heartbeat_base_mode(CopterMode.GUIDED_NOGPS, armed=True) == 16 | 64 | 1 | 128
    # and pymavlink reads the mode back from it as MAVProxy shows it
    assert mavutil.mode_string_v10(M.MAVLink_heartbeat_message(
        2, 3, heartbeat_base_mode(CopterMode.LOITER, armed=False), 5, 3, 3)) == "LOITER"
