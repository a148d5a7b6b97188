"""Frames as a vehicle would send them to the GCS, packed and parsed back by pymavlink."""

from __future__ import annotations

from quadlink.mavlink.dialect import mavlink2


def _codec(sysid: int = 1, compid: int = 1) -> mavlink2.MAVLink:
    return mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)


def _wire(mav: mavlink2.MAVLink, msg: mavlink2.MAVLink_message) -> mavlink2.MAVLink_message:
    """Pack and parse back, so seq/src come from a real frame."""
    buf = msg.pack(mav)
    mav.seq = (mav.seq + 1) % 256
    return _codec(99, 99).parse_char(buf)


def _heartbeat(mav: mavlink2.MAVLink, custom_mode: int = 0x00030000, armed: bool = False):
    base = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (128 if armed else 0)
    return _wire(
        mav,
        mav.heartbeat_encode(
            mavlink2.MAV_TYPE_QUADROTOR,
            mavlink2.MAV_AUTOPILOT_PX4,
            base,
            custom_mode,
            mavlink2.MAV_STATE_STANDBY,
        ),
    )
