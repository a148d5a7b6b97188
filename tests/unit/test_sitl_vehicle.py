"""The SITL vehicle as a pure state machine: messages in, explicit simulated time, messages out.

Every message goes through real pymavlink framing both ways (a client codec and the
vehicle's), so what is tested here is what a socket would carry.
"""

from __future__ import annotations

import math

import pytest
from vehicle_client import Client

from quadlink.mavlink import px4_modes as modes
from quadlink.mavlink.codec import MavlinkCodec
from quadlink.mavlink.codec import mavlink2 as M
from quadlink.mavlink.params import decode_param_value as decode_value
from quadlink.mavlink.params import encode_param_value as encode_value
from quadlink.model import PAPER_INITIAL_STATE, Z
from sitl.autopilot.config import MAV_CMD_LOCKSTEP_STEP, VehicleConfig
from sitl.autopilot.parameters import INT32
from sitl.autopilot.vehicle import Vehicle

NAN = math.nan


@pytest.fixture
def client() -> Client:
    return Client(Vehicle())


def attitude_target(thrust: float, q=(1.0, 0.0, 0.0, 0.0), mask: int = 0b111, rates=(0, 0, 0)):  # noqa: ANN001, ANN201
    return M.MAVLink_set_attitude_target_message(0, 1, 1, mask, list(q), *rates, thrust)


def test_heartbeat_is_px4_encoded_at_1hz(client: Client) -> None:
    client.advance(2.5)
    beats = client.take("HEARTBEAT")
    assert [b for b in beats] and len(beats) == 3  # t = 0, 1, 2 s
    hb = beats[-1]
    assert (hb.type, hb.autopilot) == (M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4)
    assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.custom_mode == 0x00030000  # POSCTL (contract §1.2)
    assert hb.system_status == M.MAV_STATE_STANDBY
    assert client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    client.advance(1.0)
    hb = client.take("HEARTBEAT")[-1]
    assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED and hb.system_status == M.MAV_STATE_ACTIVE


def test_default_streams_and_health_bits(client: Client) -> None:
    client.advance(0.5)
    client.take("ATTITUDE")
    client.take("LOCAL_POSITION_NED")
    client.advance(2.0)
    assert len(client.take("ATTITUDE")) == 200
    assert len(client.take("LOCAL_POSITION_NED")) == 60
    sys_status = client.take("SYS_STATUS")[-1]
    for bit in (1, 2, 4, 8, 32, M.MAV_SYS_STATUS_PREARM_CHECK):
        assert sys_status.onboard_control_sensors_present & bit
        assert sys_status.onboard_control_sensors_health & bit
    imu = client.take("HIGHRES_IMU")[-1]
    assert (imu.xacc, imu.yacc) == pytest.approx((0.0, 0.0), abs=1e-6)
    assert imu.zacc == pytest.approx(-9.81, abs=1e-3)  # specific force at rest, FRD
    ext = client.take("EXTENDED_SYS_STATE")[-1]
    assert ext.landed_state == M.MAV_LANDED_STATE_ON_GROUND
    assert client.take("HOME_POSITION")


def test_takeoff_hold_land_autodisarm(client: Client) -> None:
    assert client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert client.command(M.MAV_CMD_NAV_TAKEOFF) == M.MAV_RESULT_ACCEPTED
    v = client.vehicle
    assert v.mode is modes.AUTO_TAKEOFF
    client.advance(0.5)
    assert client.take("EXTENDED_SYS_STATE")[-1].landed_state == M.MAV_LANDED_STATE_TAKEOFF
    client.advance(4.5)
    assert v.mode is modes.AUTO_LOITER  # PX4 holds after the takeoff
    assert "Takeoff complete" in client.texts()
    pos = client.take("GLOBAL_POSITION_INT")[-1]
    assert pos.relative_alt / 1000 == pytest.approx(v.params["MIS_TAKEOFF_ALT"], abs=0.1)
    assert client.take("EXTENDED_SYS_STATE")[-1].landed_state == M.MAV_LANDED_STATE_IN_AIR
    assert client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0) == M.MAV_RESULT_DENIED  # in air
    assert client.command(M.MAV_CMD_NAV_LAND) == M.MAV_RESULT_ACCEPTED
    client.advance(2.0)
    assert client.take("EXTENDED_SYS_STATE")[-1].landed_state == M.MAV_LANDED_STATE_LANDING
    client.advance(6.0)
    assert not v.armed and v.landed
    texts = client.texts()
    assert "Landing detected" in texts and "Disarmed by landing" in texts
    assert v.plant.state[Z] == pytest.approx(0.0, abs=1e-9)


def test_hover_position_hold_is_steady(client: Client) -> None:
    client.vehicle.params.set("MIS_TAKEOFF_ALT", 5.0)
    client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    client.command(M.MAV_CMD_NAV_TAKEOFF)
    client.advance(10.0)
    assert client.set_mode(modes.POSCTL) == M.MAV_RESULT_ACCEPTED
    client.advance(3.0)
    lpos = client.take("LOCAL_POSITION_NED")[-30:]
    assert all(abs(m.z + 5.0) < 0.05 and math.hypot(m.x, m.y) < 0.05 for m in lpos)


def test_duplicate_commands_are_acked_not_rerun(client: Client) -> None:
    assert client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert client.texts() == ["Armed by external command"]
    client.advance(0.2)
    assert client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert client.texts() == []  # the retry was answered from the cache


def test_commands_unsupported_and_foreign_targets(client: Client) -> None:
    assert client.command(M.MAV_CMD_DO_REPOSITION) == M.MAV_RESULT_UNSUPPORTED
    assert client.command(M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1) == M.MAV_RESULT_UNSUPPORTED
    client.send(M.MAVLink_command_long_message(7, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                               1, 0, 0, 0, 0, 0, 0))  # fmt: skip
    assert client.take("COMMAND_ACK") == [] and not client.vehicle.armed
    # COMMAND_INT works as COMMAND_LONG does.
    client.send(M.MAVLink_command_int_message(1, 1, 0, M.MAV_CMD_NAV_TAKEOFF, 0, 0,
                                              NAN, NAN, NAN, NAN, 0, 0, NAN))  # fmt: skip
    assert client.take("COMMAND_ACK")[0].result == M.MAV_RESULT_ACCEPTED
    assert client.vehicle.mode is modes.AUTO_TAKEOFF


def test_set_mode_message_and_unsupported_modes(client: Client) -> None:
    client.send(M.MAVLink_set_mode_message(1, 1, modes.AUTO_LOITER.custom_mode))
    ack = client.take("COMMAND_ACK")[0]
    assert (ack.command, ack.result) == (M.MAV_CMD_DO_SET_MODE, M.MAV_RESULT_ACCEPTED)
    client.advance(1.0)
    assert client.take("HEARTBEAT")[-1].custom_mode == 0x03040000
    assert any("AUTO.LOITER" in t for t in client.texts())
    assert client.set_mode(modes.AUTO_MISSION) == M.MAV_RESULT_DENIED
    assert client.texts()  # every denial says why


def test_message_interval_and_request_message(client: Client) -> None:
    assert client.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE,
                          4000) == M.MAV_RESULT_ACCEPTED  # fmt: skip
    client.advance(0.5)
    client.take("ATTITUDE")
    client.advance(1.0)
    stamps = [m.time_boot_ms for m in client.take("ATTITUDE")]
    assert len(stamps) == 250 and {b - a for a, b in zip(stamps, stamps[1:], strict=False)} == {4}
    assert client.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE,
                          -1) == M.MAV_RESULT_ACCEPTED  # fmt: skip
    client.advance(0.5)
    assert client.take("ATTITUDE") == []
    assert client.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, 9999, 1000) == M.MAV_RESULT_FAILED
    client.inbox.clear()
    assert client.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == 0
    version = client.take("AUTOPILOT_VERSION")[0]
    assert version.capabilities & M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    assert version.capabilities & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert client.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION) == 0
    assert client.take("HOME_POSITION")
    assert client.command(M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1) == 0
    assert client.take("AUTOPILOT_VERSION")
    assert client.command(M.MAV_CMD_REQUEST_MESSAGE, 397) == M.MAV_RESULT_UNSUPPORTED


def test_parameter_protocol(client: Client) -> None:
    v = client.vehicle
    client.send(M.MAVLink_param_request_list_message(1, 1))
    values = client.take("PARAM_VALUE")
    assert len(values) == len(v.params) == values[0].param_count
    assert [m.param_index for m in values] == list(range(len(values)))
    names = [m.param_id for m in values]
    for name in ("QL_Z_LAM", "QL_PHI_ALPHA", "QL_PSI_C", "COM_OF_LOSS_T", "COM_OBL_RC_ACT",
                 "MIS_TAKEOFF_ALT", "QL_SR_ATT", "QL_THR_MAX_N"):  # fmt: skip
        assert name in names
    # Read by name and by index.
    client.send(M.MAVLink_param_request_read_message(1, 1, b"COM_OF_LOSS_T", -1))
    assert client.take("PARAM_VALUE")[0].param_value == pytest.approx(1.0)
    client.send(M.MAVLink_param_request_read_message(1, 1, b"", 0))
    assert client.take("PARAM_VALUE")[0].param_id == names[0]
    # A gain change reaches the running controller.
    client.send(M.MAVLink_param_set_message(1, 1, b"QL_PHI_LAM", 0.75, M.MAV_PARAM_TYPE_REAL32))
    echo = client.take("PARAM_VALUE")[0]
    assert (echo.param_id, echo.param_value) == ("QL_PHI_LAM", 0.75)
    assert v.autopilot.hosmc.gains.phi.lam == 0.75
    # INT32 bytewise, as MAVSDK/QGC send PX4 ints.
    client.send(M.MAVLink_param_set_message(1, 1, b"COM_OBL_RC_ACT", encode_value(4, INT32),
                                            M.MAV_PARAM_TYPE_INT32))  # fmt: skip
    echo = client.take("PARAM_VALUE")[0]
    assert echo.param_type == M.MAV_PARAM_TYPE_INT32
    assert decode_value(echo.param_value, INT32) == 4 and v.params["COM_OBL_RC_ACT"] == 4
    # Read-only and out-of-range: the unchanged value plus PARAM_ERROR; unknown: PARAM_ERROR.
    client.send(M.MAVLink_param_set_message(1, 1, b"QL_THR_MAX_N", 99.0, M.MAV_PARAM_TYPE_REAL32))
    assert client.take("PARAM_VALUE")[0].param_value == pytest.approx(v.config.quad.max_thrust_n)
    assert client.take("PARAM_ERROR")[0].error == M.MAV_PARAM_ERROR_READ_ONLY
    client.send(M.MAVLink_param_set_message(1, 1, b"COM_OF_LOSS_T", -5, M.MAV_PARAM_TYPE_REAL32))
    assert client.take("PARAM_VALUE")[0].param_value == pytest.approx(1.0)
    assert client.take("PARAM_ERROR")[0].error == M.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE
    client.send(M.MAVLink_param_set_message(1, 1, b"NO_SUCH_PARAM", 1, M.MAV_PARAM_TYPE_REAL32))
    assert client.take("PARAM_VALUE") == []
    assert client.take("PARAM_ERROR")[0].error == M.MAV_PARAM_ERROR_DOES_NOT_EXIST
    # A stream-rate parameter changes the stream.
    client.send(M.MAVLink_param_set_message(1, 1, b"QL_SR_ATT", 10.0, M.MAV_PARAM_TYPE_REAL32))
    client.inbox.clear()
    client.advance(1.0)
    assert len(client.take("ATTITUDE")) == 10


def test_int32_bytewise_roundtrip() -> None:
    for value in (0, 1, 7, 10016, -1, 2**31 - 1, -(2**31)):
        assert decode_value(encode_value(value, INT32), INT32) == value


def test_mission_ftp_timesync_ping(client: Client) -> None:
    client.send(M.MAVLink_mission_request_list_message(1, 1, 0))
    assert client.take("MISSION_COUNT")[0].count == 0
    client.send(M.MAVLink_file_transfer_protocol_message(0, 1, 1, [0, 0, 0, 4] + [0] * 247))
    ftp = client.take("FILE_TRANSFER_PROTOCOL")[0]
    assert ftp.payload[3] == 129 and ftp.payload[5] == 4  # NAK of OpenFileRO
    client.advance(0.25)
    client.send(M.MAVLink_timesync_message(0, 123456))
    ts = client.take("TIMESYNC")[0]
    assert ts.ts1 == 123456 and ts.tc1 == pytest.approx(client.vehicle.now_s * 1e9, abs=1e6)
    client.send(M.MAVLink_ping_message(42, 7, 0, 0))
    ping = client.take("PING")[0]
    assert (ping.time_usec, ping.seq, ping.target_system) == (42, 7, 255)


def test_offboard_entry_needs_a_setpoint_and_loss_triggers_failsafe(client: Client) -> None:
    v = client.vehicle
    assert client.set_mode(modes.OFFBOARD) == M.MAV_RESULT_DENIED
    assert any("offboard" in t.lower() for t in client.texts())
    # Climb under hover thrust fraction + 20 %, then hover at exactly the hover fraction.
    hover = v.params["MPC_THR_HOVER"]
    client.send(attitude_target(hover))
    assert client.set_mode(modes.OFFBOARD) == M.MAV_RESULT_ACCEPTED
    assert client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    for _ in range(40):  # 2 s at 20 Hz, as MAVSDK streams
        client.send(attitude_target(hover * 1.2))
        client.advance(0.05)
    assert v.plant.state[Z] > 0.5 and v.mode is modes.OFFBOARD
    target = client.take("ATTITUDE_TARGET")[-1]
    assert target.thrust == pytest.approx(hover * 1.2, rel=1e-6)
    # Setpoints stop: after COM_OF_LOSS_T (1 s) the failsafe holds position.
    client.advance(0.9)
    assert v.mode is modes.OFFBOARD
    client.advance(0.2)
    assert v.mode is modes.AUTO_LOITER and v.failsafe
    assert any("Failsafe" in t for t in client.texts())
    client.advance(1.0)
    assert client.take("HEARTBEAT")[-1].system_status == M.MAV_STATE_CRITICAL
    # The user taking over clears the failsafe.
    assert client.set_mode(modes.POSCTL) == M.MAV_RESULT_ACCEPTED and not v.failsafe


def test_offboard_attitude_is_tracked_in_the_paper_frame(client: Client) -> None:
    v = client.vehicle
    v.params.set("MIS_TAKEOFF_ALT", 5.0)
    client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    client.command(M.MAV_CMD_NAV_TAKEOFF)
    client.advance(8.0)
    # 10 deg roll right, NED/FRD quaternion from MAVSDK-style Euler angles.
    from quadlink.frames import euler_to_quaternion

    q = euler_to_quaternion(math.radians(10), 0.0, 0.0)
    for _ in range(20):
        client.send(attitude_target(v.params["MPC_THR_HOVER"], q))
        if v.mode is not modes.OFFBOARD:
            assert client.set_mode(modes.OFFBOARD) == M.MAV_RESULT_ACCEPTED
        client.advance(0.05)
    att = client.take("ATTITUDE")[-1]
    assert att.roll == pytest.approx(math.radians(10), abs=math.radians(1.5))
    assert abs(att.pitch) < math.radians(1.5)
    # Rates only (MAVSDK sends q = 0 with ATTITUDE_IGNORE): a yaw rate turns the vehicle.
    yaw0 = att.yaw
    for _ in range(20):
        client.send(attitude_target(v.params["MPC_THR_HOVER"], (0, 0, 0, 0), mask=0b10000000,
                                    rates=(0.0, 0.0, 0.5)))  # fmt: skip
        client.advance(0.05)
    assert client.take("ATTITUDE")[-1].yaw - yaw0 == pytest.approx(0.5, abs=0.15)


def test_paper_initial_state_is_held_until_armed() -> None:
    v = Vehicle(VehicleConfig(initial_state=PAPER_INITIAL_STATE, hold_until_armed=True))
    client = Client(v)
    client.advance(2.0)
    assert tuple(v.plant.state) == PAPER_INITIAL_STATE
    lpos = client.take("LOCAL_POSITION_NED")[-1]
    assert lpos.z == pytest.approx(-6.0) and lpos.vz == pytest.approx(-1.0)
    att = client.take("ATTITUDE")[-1]
    assert (att.roll, att.pitch, att.yaw) == pytest.approx((0.174, -0.174, -0.174))
    assert client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    client.advance(5.0)  # POSCTL from the paper's initial conditions: level, holding z
    att = client.take("ATTITUDE")[-1]
    assert abs(att.roll) < 0.02 and abs(att.pitch) < 0.02
    assert v.plant.state[Z] > 5.0


def test_lockstep_advances_only_on_request() -> None:
    v = Vehicle(VehicleConfig(lockstep_period_s=0.004))
    client = Client(v)
    client.send(attitude_target(0.0))
    assert v.take_lockstep_request_s() == pytest.approx(0.004)
    assert v.take_lockstep_request_s() == 0.0
    assert client.command(MAV_CMD_LOCKSTEP_STEP, 0.1) == M.MAV_RESULT_ACCEPTED
    assert v.now_s == pytest.approx(0.1)
    free = Client(Vehicle())
    assert free.command(MAV_CMD_LOCKSTEP_STEP, 0.1) == M.MAV_RESULT_DENIED


def test_codec_counts_and_drops_bad_datagrams() -> None:
    tx, rx = MavlinkCodec(255, 190), MavlinkCodec(1, 1, accept_mavlink1=False)
    good = tx.encode(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
    assert len(rx.decode(good)) == 1
    corrupt = bytearray(good)
    corrupt[-1] ^= 0xFF
    assert rx.decode(bytes(corrupt)) == [] and rx.counters.bad_crc == 1
    assert rx.decode(b"\x00garbage\x01") == [] and rx.counters.bad_prefix == 1
    unknown = bytes([0xFD, 1, 0, 0, 0, 255, 190, 0x2A, 0x10, 0x00, 0, 0x12, 0x34])
    assert rx.decode(unknown) == [] and rx.counters.unknown_id == 1
    assert rx.decode(good[:7]) == [] and rx.counters.truncated == 1
    v1 = M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(tx._mav, force_mavlink1=True)
    assert rx.decode(v1) == [] and rx.counters.mavlink1_rejected == 1
    assert len(rx.decode(good + good)) == 2  # and still decodes after all that


def test_px4_mode_table() -> None:
    assert modes.OFFBOARD.custom_mode == 393216
    assert modes.AUTO_LOITER.custom_mode == 50593792
    assert modes.AUTO_TAKEOFF.custom_mode == 33816576
    assert modes.AUTO_LAND.custom_mode == 100925440
    assert modes.mode_from_custom_mode(0x00030000) is modes.POSCTL
    assert modes.mode_by_name("loiter") is modes.AUTO_LOITER
    assert modes.mode_by_name("AUTO.LAND") is modes.AUTO_LAND


def test_the_core_stays_sans_io() -> None:
    """The state machine, its parts and the codec never touch sockets, threads or clocks:
    only sitl/runner.py, sitl/cli.py and quadlink/io/ do."""
    import ast
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    forbidden = {"socket", "asyncio", "threading", "time", "select", "selectors", "signal"}
    autopilot = sorted(str(p.relative_to(root)) for p in (root / "sitl/autopilot").glob("*.py"))
    for rel in (*autopilot, "quadlink/mavlink/codec.py",
                "quadlink/mavlink/px4_modes.py"):  # fmt: skip
        tree = ast.parse((root / rel).read_text())
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name.split(".")[0] for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module.split(".")[0]]
            assert not forbidden & set(names), f"{rel} imports {forbidden & set(names)}"


def test_offboard_position_and_velocity_setpoints(client: Client) -> None:
    v = client.vehicle

    def position(x: float, y: float, z: float):  # noqa: ANN202 - NED, yaw 0
        return M.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0b0000_1001_1111_1000, x, y, z, 0, 0, 0, 0, 0, 0,
            0.0, 0.0)  # fmt: skip

    client.send(position(1.0, 2.0, -3.0))
    assert client.set_mode(modes.OFFBOARD) == M.MAV_RESULT_ACCEPTED
    assert client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    for _ in range(300):  # 15 s at 20 Hz
        client.send(position(1.0, 2.0, -3.0))
        client.advance(0.05)
    lpos = client.take("LOCAL_POSITION_NED")[-1]
    assert (lpos.x, lpos.y, lpos.z) == pytest.approx((1.0, 2.0, -3.0), abs=0.1)
    # Velocity only: 0.5 m/s north, 0.2 m/s up (NED vz = -0.2) for 4 s.
    velocity = M.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0b0000_1101_1100_0111, 0, 0, 0, 0.5, 0.0, -0.2, 0, 0, 0,
        0.0, 0.0)  # fmt: skip
    for _ in range(80):
        client.send(velocity)
        client.advance(0.05)
    lpos = client.take("LOCAL_POSITION_NED")[-1]
    assert lpos.vx == pytest.approx(0.5, abs=0.1) and lpos.vz == pytest.approx(-0.2, abs=0.05)
    assert v.mode is modes.OFFBOARD


def test_manual_control_sticks_fly_posctl(client: Client) -> None:
    v = client.vehicle
    assert client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    for _ in range(60):  # 3 s of full throttle: climb
        client.send(M.MAVLink_manual_control_message(1, 0, 0, 1000, 0, 0))
        client.advance(0.05)
    z_after_climb = v.plant.state[Z]
    assert z_after_climb > 2.0 and not v.landed
    for _ in range(60):  # 3 s forward stick at mid throttle: fly north, hold altitude
        client.send(M.MAVLink_manual_control_message(1, 1000, 0, 500, 0, 0))
        client.advance(0.05)
    lpos = client.take("LOCAL_POSITION_NED")[-1]
    assert lpos.vx > 2.0 and abs(lpos.vy) < 0.2
    assert -lpos.z == pytest.approx(v.navigator.z_ref.z_m, abs=0.3)


def test_malformed_attitude_setpoints_are_dropped_and_thrust_is_clamped() -> None:
    from sitl.autopilot.setpoints import decode_attitude_target

    nan = math.nan
    for q in ((nan, 0, 0, 0), (0, 0, 0, 0), (2.0, 0, 0, 0), (0.9, 0, 0, 0),
              (math.inf, 0, 0, 0)):  # fmt: skip
        assert decode_attitude_target(attitude_target(0.5, q)) is None, q
    assert decode_attitude_target(attitude_target(nan)) is None
    assert decode_attitude_target(attitude_target(0.5, mask=0, rates=(0, nan, 0))) is None
    nearly_unit = decode_attitude_target(attitude_target(0.5, (1.005, 0, 0, 0)))
    assert nearly_unit is not None and nearly_unit.angles_rad == pytest.approx((0, 0, 0))
    assert decode_attitude_target(attitude_target(7.0)).thrust_fraction == 1.0
    assert decode_attitude_target(attitude_target(-3.0)).thrust_fraction == 0.0
    # NaN where the mask says "ignore" is fine (MAVSDK sends zeros or NaN there).
    assert decode_attitude_target(attitude_target(0.5, (nan,) * 4, mask=0b10000111)) is not None
    vehicle = Vehicle()
    codec = MavlinkCodec(255, 190)
    for msg in MavlinkCodec(1, 1).decode(codec.encode(attitude_target(0.5, (3.0, 0, 0, 0)))):
        vehicle.receive(msg, "api")
    assert vehicle.counters["bad_setpoint"] == 1 and vehicle.navigator.offboard_attitude is None


def _frames(vehicle: Vehicle) -> list[bytes]:
    codec = MavlinkCodec(1, 1)
    return [codec.encode(out.message) for out in vehicle.drain()]


def test_hold_runs_several_steps_per_call_with_the_same_result() -> None:
    """advance_to runs the quiet steps of Hold in the air as one compiled call; flown a
    step at a time the vehicle ends in the same state to the bit, with the same frames."""
    fused, single = Client(Vehicle()), Client(Vehicle())
    for c in (fused, single):
        assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
        assert c.command(M.MAV_CMD_NAV_TAKEOFF) == M.MAV_RESULT_ACCEPTED
        c.vehicle.drain()
    one_by_one = []
    step = fused.vehicle.step
    fused.vehicle.step = lambda: (one_by_one.append(1), step())  # type: ignore[method-assign]
    fused.vehicle.advance_to(8.0)
    while single.vehicle.now_s + 0.5e-3 <= 8.0:
        single.vehicle.step()
    assert len(one_by_one) < 0.7 * 8000  # Hold (from about 4 s) mostly ran fused
    assert fused.vehicle.mode is modes.AUTO_LOITER and not fused.vehicle.landed
    assert fused.vehicle.now_s == single.vehicle.now_s
    assert fused.vehicle.plant.state.tobytes() == single.vehicle.plant.state.tobytes()
    assert _frames(fused.vehicle) == _frames(single.vehicle)
    # A PARAM_SET between calls takes effect at the next step, as one step at a time.
    for c in (fused, single):
        c.send(M.MAVLink_param_set_message(1, 1, b"MPC_XY_P", 2.0, M.MAV_PARAM_TYPE_REAL32))
        c.vehicle.plant.state[0] += 1.0  # pushed 1 m north: Hold flies back
        c.vehicle.drain()
    fused.vehicle.advance_to(9.0)
    while single.vehicle.now_s + 0.5e-3 <= 9.0:
        single.vehicle.step()
    assert fused.vehicle.plant.state.tobytes() == single.vehicle.plant.state.tobytes()
    assert _frames(fused.vehicle) == _frames(single.vehicle)


def test_hold_steps_stop_when_the_plant_touches_the_ground() -> None:
    v = Vehicle()
    plant = v.plant
    plant.state[Z] = 0.0015
    plant.state[Z + 1] = -2.0  # falling: on the ground within the first step
    z_ref = v.navigator.z_ref
    done, _, _ = v.autopilot.hold_steps(plant, (0.0, 0.0), 0.0, z_ref, 1.0, 1.0, v.dt_s, 50)
    assert done == 1 and plant.on_ground and plant.state[Z] == 0.0


@pytest.mark.parametrize("initial", ["ground", "falling", "held"])
def test_disarmed_steps_run_several_per_call_with_the_same_result(initial: str) -> None:
    """Disarmed (on the ground, falling onto it, or held at eq. 3.17) advance_to runs the
    steps before each telemetry deadline as one call; the result is the same to the bit."""
    config = VehicleConfig(initial_state=None if initial == "ground" else PAPER_INITIAL_STATE,
                           hold_until_armed=initial == "held")  # fmt: skip
    fused, single = Vehicle(config), Vehicle(config)
    fused.advance_to(3.0)
    while single.now_s + 0.5e-3 <= 3.0:
        single.step()
    assert fused.plant.state.tobytes() == single.plant.state.tobytes()
    assert (fused.landed, fused.now_s) == (single.landed, single.now_s)
    assert _frames(fused) == _frames(single)  # HIGHRES_IMU carries the acceleration
    if initial == "falling":
        assert fused.landed and fused.plant.state[Z] == 0.0
