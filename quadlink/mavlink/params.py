"""PX4's bytewise parameter encoding, shared by the vehicle and every client.

PARAM_VALUE/PARAM_SET carry a float; PX4 (and MAVSDK talking to it) put an integer
parameter's bits, not its value, into that float (contract §2.7). REAL32 travels as is.
"""

from __future__ import annotations

import struct

from quadlink.mavlink.dialect import mavlink2

_REALS = (mavlink2.MAV_PARAM_TYPE_REAL32, mavlink2.MAV_PARAM_TYPE_REAL64)
_INT_FORMATS = {
    mavlink2.MAV_PARAM_TYPE_UINT8: "<B",
    mavlink2.MAV_PARAM_TYPE_INT8: "<b",
    mavlink2.MAV_PARAM_TYPE_UINT16: "<H",
    mavlink2.MAV_PARAM_TYPE_INT16: "<h",
    mavlink2.MAV_PARAM_TYPE_UINT32: "<I",
}


def encode_param_value(value: float, param_type: int) -> float:
    """The float that goes on the wire for ``value`` of ``param_type``."""
    if param_type in _REALS:
        return float(value)
    fmt = "<I" if param_type == mavlink2.MAV_PARAM_TYPE_UINT32 else "<i"
    (wire,) = struct.unpack("<f", struct.pack(fmt, int(value)))
    return float(wire)


def decode_param_value(wire: float, param_type: int) -> float:
    """Inverse of ``encode_param_value``; integers come back exact, in a float."""
    if param_type in _REALS:
        return float(wire)
    raw = struct.pack("<f", wire)
    fmt = _INT_FORMATS.get(param_type, "<i")
    return float(struct.unpack(fmt, raw[: struct.calcsize(fmt)])[0])
