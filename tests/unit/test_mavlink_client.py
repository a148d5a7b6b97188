"""The sans-I/O client core, driven by messages built from the spec and a number for time.

Expected values are the contract's and common.xml's (mode numbers, DO_SET_MODE params,
MAVSDK's 0.5 s x 3 retries, MAVProxy's PARAM_SET echo rule), never the module's."""

from __future__ import annotations

import math
from typing import Any

import pytest

from quadlink.mavlink.client import MavClient, RetryPolicy
from quadlink.mavlink.codec import MavlinkCodec
from quadlink.mavlink.dialect import mavlink2 as M

CUSTOM = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


def from_peer(msg: Any, sysid: int = 1, compid: int = 1) -> Any:
    """``msg`` as it arrives from (sysid, compid): through two real codecs."""
    (decoded,) = MavlinkCodec(245, 191).decode(MavlinkCodec(sysid, compid).encode(msg))
    return decoded


def heartbeat(autopilot: int, custom_mode: int, *, armed: bool = False, sysid: int = 1,
              mav_type: int = M.MAV_TYPE_QUADROTOR, compid: int = 1) -> Any:  # fmt: skip
    base = CUSTOM | (M.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    return from_peer(M.MAVLink_heartbeat_message(mav_type, autopilot, base, custom_mode,
                                                 M.MAV_STATE_STANDBY, 3), sysid, compid)


def ack(command: int, result: int, *, sysid: int = 1, to: int = 245) -> Any:
    return from_peer(M.MAVLink_command_ack_message(command, result, 0, 0, to, 191), sysid)


def copter(client: MavClient, custom_mode: int = 0, now: float = 0.0) -> None:
    client.on_message(heartbeat(M.MAV_AUTOPILOT_ARDUPILOTMEGA, custom_mode), now)


def test_the_target_is_the_first_autopilot_heartbeat() -> None:
    client = MavClient()
    client.on_message(heartbeat(M.MAV_AUTOPILOT_INVALID, 0, mav_type=M.MAV_TYPE_GCS, sysid=255), 0)
    client.on_message(heartbeat(M.MAV_AUTOPILOT_PX4, 0, sysid=7, compid=154), 0)  # a gimbal
    assert client.target is None
    client.on_message(heartbeat(M.MAV_AUTOPILOT_ARDUPILOTMEGA, 5, sysid=3, armed=True), 1.0)
    target = client.target
    assert target is not None and target.system_id == 3 and target.armed
    assert target.flavour is not None and target.flavour.value == "ardupilot"
    assert target.mode_name == "LOITER"  # custom_mode 5 (contract §1.3)


def test_arducopter_mode_switch_is_mavproxys_command_long() -> None:
    client = MavClient(own_system=245)
    copter(client)
    cmd = client.set_mode("guided_nogps")
    (sent,) = client.poll(0.0)
    assert sent.get_type() == "COMMAND_LONG" and sent.command == M.MAV_CMD_DO_SET_MODE
    assert (sent.target_system, sent.target_component) == (1, 1)
    assert (sent.param1, sent.param2) == (1.0, 20.0)  # CUSTOM_MODE_ENABLED, GUIDED_NOGPS
    assert (sent.param3, sent.param4, sent.param7) == (0.0, 0.0, 0.0)  # ArduPilot: 0, not NaN
    client.on_message(ack(M.MAV_CMD_DO_SET_MODE, M.MAV_RESULT_ACCEPTED), 0.1)
    assert cmd.done and cmd.accepted and client.poll(0.2) == []


def test_px4_mode_switch_and_nan_padding() -> None:
    client = MavClient()
    client.on_message(heartbeat(M.MAV_AUTOPILOT_PX4, 0x00060000), 0.0)
    assert client.target is not None and client.target.mode_name == "OFFBOARD"
    client.set_mode("AUTO.LOITER")
    (sent,) = client.poll(0.0)
    assert (sent.param1, sent.param2, sent.param3) == (1.0, 4.0, 3.0)
    assert all(math.isnan(p) for p in (sent.param4, sent.param5, sent.param6, sent.param7))
    with pytest.raises(ValueError):
        client.set_mode("GUIDED_NOGPS")  # not a PX4 mode


def test_retries_follow_mavsdks_policy_then_no_answer() -> None:
    """0.5 s per try, 3 retries (MAVSDK mavlink_command_sender.h): sends at 0, 0.5, 1.0,
    1.5 s with confirmation 0..3 (the spec's counter), 'no answer' at 2.0 s."""
    client = MavClient()
    copter(client)
    cmd = client.arm()
    sends = []
    for tick in range(0, 25):
        now = tick * 0.1
        sends += [(round(now, 1), m.confirmation) for m in client.poll(now)]
    assert sends == [(0.0, 0), (0.5, 1), (1.0, 2), (1.5, 3)]
    assert cmd.done and cmd.outcome == "no answer" and cmd.result is None
    assert RetryPolicy().timeout_s == 0.5 and RetryPolicy().tries == 4


def test_an_ack_for_someone_else_or_in_progress() -> None:
    client = MavClient(own_system=245)
    copter(client)
    cmd = client.arm()
    client.poll(0.0)
    client.on_message(ack(M.MAV_CMD_COMPONENT_ARM_DISARM, 0, to=255), 0.1)  # MAVProxy's
    assert not cmd.done
    client.on_message(from_peer(M.MAVLink_command_ack_message(
        M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_RESULT_IN_PROGRESS, 40, 0, 245, 191)), 0.2)
    assert not cmd.done and cmd.progress == 40 and client.poll(5.0) == []  # no resends
    client.on_message(ack(M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_RESULT_DENIED), 6.0)
    assert cmd.done and cmd.result == M.MAV_RESULT_DENIED and not cmd.accepted


def test_arducopter_takeoff_has_the_altitude_in_param7() -> None:
    client = MavClient()
    copter(client, 4)
    client.takeoff(5.0)
    (sent,) = client.poll(0.0)
    assert sent.command == M.MAV_CMD_NAV_TAKEOFF and sent.param7 == 5.0
    assert (sent.param1, sent.param5, sent.param6) == (0.0, 0.0, 0.0)


def test_arducopter_parameters_are_c_cast() -> None:
    """GUID_OPTIONS is an INT32 on ArduCopter: the float carries the value (contract §2.7)."""
    client = MavClient()
    copter(client)
    read = client.read_param("GUID_OPTIONS")
    (sent,) = client.poll(0.0)
    assert sent.get_type() == "PARAM_REQUEST_READ" and sent.param_index == -1
    client.on_message(from_peer(M.MAVLink_param_value_message(
        b"GUID_OPTIONS", 0.0, M.MAV_PARAM_TYPE_INT32, 900, 12)), 0.1)
    assert read.done and read.value is not None and read.value.value == 0.0
    write = client.set_param("GUID_OPTIONS", 8)
    (sent,) = client.poll(0.2)
    assert sent.get_type() == "PARAM_SET" and sent.param_value == 8.0
    assert sent.param_type == M.MAV_PARAM_TYPE_INT32  # the type the vehicle reported
    client.on_message(from_peer(M.MAVLink_param_value_message(
        b"GUID_OPTIONS", 8.0, M.MAV_PARAM_TYPE_INT32, 900, 12)), 0.3)
    assert write.outcome == "done"


def test_a_rejected_set_and_a_missing_parameter() -> None:
    client = MavClient()
    client.on_message(heartbeat(M.MAV_AUTOPILOT_PX4, 0), 0.0)
    write = client.set_param("MPC_XY_VEL_I_ACC", 9.0, M.MAV_PARAM_TYPE_REAL32)
    client.poll(0.0)
    # MAVProxy's rule: an echo with another value is a rejection (the vehicle kept it).
    client.on_message(from_peer(M.MAVLink_param_value_message(
        b"MPC_XY_VEL_I_ACC", 0.4, M.MAV_PARAM_TYPE_REAL32, 10, 3)), 0.1)
    assert write.outcome == "rejected"
    read = client.read_param("NOPE")
    client.poll(0.2)
    client.on_message(from_peer(M.MAVLink_param_error_message(245, 191, b"NOPE", -1, 1)), 0.3)
    assert read.outcome == "missing"
