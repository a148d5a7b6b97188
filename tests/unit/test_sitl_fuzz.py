"""Well-framed nonsense: every message of the common dialect with hostile field values.

Like PX4's MAVLink fuzz test (contract §15.1), the messages are valid frames (pymavlink
packs them with the right CRC), so they reach the handlers rather than dying in the
parser. The vehicle must neither raise nor produce a message pymavlink cannot pack, and
must still fly afterwards. Seeded, so a failure reproduces.
"""

from __future__ import annotations

import math
import random
import struct

import pytest

from quadlink.mavlink.codec import MavlinkCodec
from quadlink.mavlink.codec import mavlink2 as M
from sitl.autopilot.config import MAV_CMD_LOCKSTEP_STEP, VehicleConfig
from sitl.autopilot.vehicle import Vehicle

HANDLED = [
    "COMMAND_LONG", "COMMAND_INT", "SET_MODE", "PARAM_REQUEST_LIST", "PARAM_REQUEST_READ",
    "PARAM_SET", "MISSION_REQUEST_LIST", "MISSION_COUNT", "MISSION_CLEAR_ALL",
    "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK",
    "MISSION_SET_CURRENT",
    "FILE_TRANSFER_PROTOCOL", "SET_ATTITUDE_TARGET", "SET_POSITION_TARGET_LOCAL_NED",
    "TIMESYNC", "PING", "MANUAL_CONTROL", "HEARTBEAT", "SETUP_SIGNING",
]  # fmt: skip
COMMANDS = [
    M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_CMD_DO_SET_MODE, M.MAV_CMD_NAV_TAKEOFF,
    M.MAV_CMD_NAV_LAND, M.MAV_CMD_NAV_RETURN_TO_LAUNCH, M.MAV_CMD_SET_MESSAGE_INTERVAL,
    M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAV_CMD_REQUEST_MESSAGE,
    M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, M.MAV_CMD_GET_HOME_POSITION,
    M.MAV_CMD_RUN_PREARM_CHECKS, MAV_CMD_LOCKSTEP_STEP, M.MAV_CMD_MISSION_START,
    M.MAV_CMD_DO_SET_MISSION_CURRENT, M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_DO_JUMP, 0, 65535,
]  # fmt: skip
_INT_RANGES = {
    "uint8_t": (0, 255), "int8_t": (-128, 127), "uint16_t": (0, 65535),
    "int16_t": (-32768, 32767), "uint32_t": (0, 2**32 - 1), "int32_t": (-(2**31), 2**31 - 1),
    "uint64_t": (0, 2**64 - 1), "int64_t": (-(2**63), 2**63 - 1),
}  # fmt: skip
_FLOATS = [0.0, 1.0, -1.0, 0.5, math.nan, math.inf, -math.inf, 1e30, -1e30, 1e-40, 3.4e38]


def _value(rng: random.Random, ftype: str, name: str):  # noqa: ANN202
    if ftype in ("float", "double"):
        return rng.choice(_FLOATS) if rng.random() < 0.5 else rng.uniform(-1e3, 1e3)
    if ftype == "char":
        return bytes(rng.randrange(256) for _ in range(rng.randrange(0, 17)))
    lo, hi = _INT_RANGES[ftype]
    if name.startswith("target_system") or name == "target":
        return rng.choice((0, 1, 1, 1, 2, 255))
    if name == "target_component":
        return rng.choice((0, 1, 1, 190))
    if name == "command":
        return rng.choice(COMMANDS)
    if name == "param1" or name.startswith("param_index"):
        return rng.randint(lo, hi)
    return rng.choice((lo, hi, 0, 1, rng.randint(lo, hi)))


def random_message(rng: random.Random, cls: type) -> M.MAVLink_message:  # noqa: ANN001
    args = []
    for name, ftype, length in zip(cls.fieldnames, cls.fieldtypes, cls.array_lengths,
                                   strict=True):  # fmt: skip
        if length and ftype != "char":
            args.append([_value(rng, ftype, name) for _ in range(length)])
        elif ftype == "char":
            args.append(bytes(rng.randrange(32, 127) for _ in range(rng.randrange(0, length + 1))))
        else:
            args.append(_value(rng, ftype, name))
    if cls is M.MAVLink_command_long_message and rng.random() < 0.7:
        # Mostly plausible: first parameter a message id / arm flag, others odd.
        args[4] = float(rng.choice((0, 1, 30, 148, 242, 9999, -1, math.nan)))
    return cls(*args)


@pytest.mark.parametrize("seed", [1, 2, 3])
@pytest.mark.parametrize("lockstep", [False, True])
@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_hostile_messages_never_break_the_vehicle(seed: int, lockstep: bool,
                                                  autopilot: str) -> None:  # fmt: skip
    rng = random.Random(seed)
    vehicle = Vehicle(VehicleConfig(lockstep_period_s=0.004 if lockstep else None,
                                    autopilot=autopilot))  # fmt: skip
    table_size = len(vehicle.params)
    client = MavlinkCodec(255, 190)
    vehicle_codec = MavlinkCodec(1, 1)
    by_name = {cls.msgname: cls for cls in M.mavlink_map.values()}
    handled = [by_name[name] for name in HANDLED]
    if autopilot == "ardupilot":
        handled.append(by_name["REQUEST_DATA_STREAM"])
    everything = list(by_name.values())
    sent = 0
    for i in range(1500):
        cls = rng.choice(handled if rng.random() < 0.8 else everything)
        try:
            data = client.encode(random_message(rng, cls))
        except (struct.error, OverflowError, TypeError, ValueError):
            continue  # pymavlink itself refuses some field combinations
        for msg in vehicle_codec.decode(data):
            vehicle.receive(msg, "gcs")
            sent += 1
        if lockstep:
            vehicle.advance_to(vehicle.now_s + min(vehicle.take_lockstep_request_s(), 0.05))
        if i % 10 == 0:
            vehicle.advance_to(vehicle.now_s + 0.01)
        for out in vehicle.drain():
            vehicle_codec.encode(out.message)  # raises if a field is out of range
    assert sent > 1000
    assert all(math.isfinite(v) for v in vehicle.plant.state)
    assert len(vehicle.params) == table_size  # the table never changes shape
    # And it still answers and streams: restore the heartbeat stream, ask for a message.
    replies = []
    for cmd in (
        M.MAVLink_command_long_message(
            1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 0, 0, 0, 0, 0, 0, 0
        ),
        M.MAVLink_command_long_message(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0),
    ):
        for m in vehicle_codec.decode(client.encode(cmd)):
            vehicle.receive(m, "gcs")
    vehicle.advance_to(vehicle.now_s + 1.5)
    for out in vehicle.drain():
        replies += client.decode(vehicle_codec.encode(out.message))
    kinds = [m.get_type() for m in replies]
    acks = [m.result for m in replies if m.get_type() == "COMMAND_ACK"]
    assert acks == [M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_ACCEPTED]
    assert "AUTOPILOT_VERSION" in kinds and "HEARTBEAT" in kinds


def test_a_signing_vehicle_lets_no_hostile_unsigned_message_change_anything() -> None:
    """The same hostile stream, unsigned, at a vehicle with a key: only HEARTBEATs (PX4's
    allowlist) reach it, and nothing about it changes."""
    import time

    from quadlink.mavlink.signing import SigningKey, SigningSession

    rng = random.Random(7)
    vehicle = Vehicle(VehicleConfig())
    vehicle.advance_to(0.5)
    before = (vehicle.mode, vehicle.armed, {spec.name: vehicle.params[spec.name]
                                            for spec in vehicle.params})  # fmt: skip
    client = MavlinkCodec(255, 190)
    vehicle_codec = MavlinkCodec(1, 1)
    session = SigningSession(SigningKey.from_passphrase("fuzz"), now_unix_s=time.time())
    vehicle_codec.set_signing(session)
    by_name = {cls.msgname: cls for cls in M.mavlink_map.values()}
    handled = [by_name[name] for name in HANDLED]
    tried, reached = 0, []
    for _ in range(1500):
        try:
            data = client.encode(random_message(rng, rng.choice(handled)))
        except (struct.error, OverflowError, TypeError, ValueError):
            continue
        tried += 1
        for msg in vehicle_codec.decode(data):
            reached.append(msg.get_type())
            vehicle.receive(msg, "gcs")
        vehicle.advance_to(vehicle.now_s + 0.002)
    assert tried > 1000 and set(reached) == {"HEARTBEAT"}
    assert session.counters.unsigned_rejected == tried - len(reached)
    assert vehicle.take_signing_change() is None
    after = (vehicle.mode, vehicle.armed, {spec.name: vehicle.params[spec.name]
                                           for spec in vehicle.params})  # fmt: skip
    assert after == before
