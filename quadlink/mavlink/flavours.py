"""Autopilot flavours: what differs between talking to PX4 and to ArduCopter.

A client learns the flavour from the vehicle's HEARTBEAT ``autopilot`` (contract §1.4)
and from then on names modes, switches them, fills unused command parameters and
encodes parameter values the vehicle's way. The vehicle's flavours use the same tables:
one definition of each mode number and of each encoding.

| | PX4 (``MAV_AUTOPILOT_PX4``) | ArduPilot (``MAV_AUTOPILOT_ARDUPILOTMEGA``) |
|---|---|---|
| ``custom_mode`` | ``main << 16 \\| sub << 24`` (§1.2) | the plain mode number (§1.3) |
| DO_SET_MODE | (1, main, sub) | (1, number) (MAVProxy ``mode X``, §3) |
| unused command params | NaN (MAVSDK) | 0 (issue 14; ArduPilot rejects NaN in many) |
| parameter values | bytewise: an int's bits in the float (§2.7) | C-cast: ``(float)value`` (§2.7) |
| offboard attitude mode | OFFBOARD | GUIDED_NOGPS (§10) |
| hold / land / return | AUTO.LOITER / AUTO.LAND / AUTO.RTL | LOITER / LAND / RTL (MAVSDK, §1.3) |
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

from quadlink.mavlink import ardupilot_modes, px4_modes
from quadlink.mavlink.ardupilot_modes import CopterMode
from quadlink.mavlink.dialect import mavlink2
from quadlink.mavlink.params import decode_param_value as _decode_bytewise
from quadlink.mavlink.params import encode_param_value as _encode_bytewise

M = mavlink2
_REALS = (M.MAV_PARAM_TYPE_REAL32, M.MAV_PARAM_TYPE_REAL64)
#: Integer ranges of MAV_PARAM_TYPE (common.xml), for the C-cast encoding's checks.
_INT_RANGES: dict[int, tuple[int, int]] = {
    M.MAV_PARAM_TYPE_UINT8: (0, 0xFF), M.MAV_PARAM_TYPE_INT8: (-0x80, 0x7F),
    M.MAV_PARAM_TYPE_UINT16: (0, 0xFFFF), M.MAV_PARAM_TYPE_INT16: (-0x8000, 0x7FFF),
    M.MAV_PARAM_TYPE_UINT32: (0, 0xFFFFFFFF), M.MAV_PARAM_TYPE_INT32: (-(1 << 31), (1 << 31) - 1),
}  # fmt: skip


class Flavour(Enum):
    """Which autopilot's dialect of conventions a vehicle speaks."""

    PX4 = "px4"
    ARDUPILOT = "ardupilot"

    @property
    def autopilot(self) -> int:
        """HEARTBEAT ``autopilot`` of a vehicle of this flavour."""
        return int(M.MAV_AUTOPILOT_PX4 if self is Flavour.PX4 else M.MAV_AUTOPILOT_ARDUPILOTMEGA)

    @property
    def modes(self) -> tuple[FlightMode, ...]:
        """Every flight mode the flavour defines for a multicopter."""
        return _PX4_MODES if self is Flavour.PX4 else _COPTER_MODES

    @property
    def pickable_modes(self) -> tuple[FlightMode, ...]:
        """What a mode picker offers: the modes the flavour's vehicles fly every day."""
        return _PX4_PICKABLE if self is Flavour.PX4 else _COPTER_PICKABLE

    def mode(self, name: str) -> FlightMode | None:
        """A mode by name, any case; PX4 also takes pymavlink's short names (``LOITER``)."""
        if self is Flavour.PX4:
            px4 = px4_modes.mode_by_name(name)
            return None if px4 is None else _from_px4(px4)
        copter = ardupilot_modes.mode_by_name(name)
        return None if copter is None else _from_copter(copter)

    def decode_mode(self, base_mode: int, custom_mode: int) -> FlightMode | None:
        """The mode a heartbeat shows. ArduPilot's number counts only with
        CUSTOM_MODE_ENABLED (pymavlink ``mode_string_v10``); PX4's base_mode is ignored,
        as pymavlink ignores it since PX4 v1.12 (contract §1.2)."""
        if self is Flavour.PX4:
            px4 = px4_modes.mode_from_custom_mode(custom_mode)
            return None if px4 is None else _from_px4(px4)
        if not base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return None
        copter = ardupilot_modes.mode_from_number(custom_mode)
        return None if copter is None else _from_copter(copter)

    def mode_from_set_mode(self, param1: float, param2: float,
                           param3: float = 0.0) -> FlightMode | None:  # fmt: skip
        """The mode a DO_SET_MODE asks for (the vehicle's reading of ``set_mode_params``):
        only with CUSTOM_MODE_ENABLED in param1; PX4 (main, sub) in param2, 3, ArduPilot
        the number in param2. None for anything the flavour does not define."""
        if not all(math.isfinite(p) for p in (param1, param2)):
            return None
        if not int(param1) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return None
        if self is Flavour.PX4:
            sub = int(param3) if math.isfinite(param3) else 0
            px4 = px4_modes.find_mode(int(param2), sub)
            return None if px4 is None else _from_px4(px4)
        copter = ardupilot_modes.mode_from_number(int(param2))
        return None if copter is None else _from_copter(copter)

    def mode_name(self, base_mode: int, custom_mode: int) -> str:
        """The mode's name, or ``custom 0x…`` for one the flavour does not define."""
        mode = self.decode_mode(base_mode, custom_mode)
        return mode.name if mode is not None else f"custom {custom_mode:#x}"

    def _required(self, name: str) -> FlightMode:
        mode = self.mode(name)
        assert mode is not None, name
        return mode

    @property
    def offboard_mode(self) -> FlightMode:
        """Where a companion computer streams attitude and thrust (PX4 OFFBOARD;
        ArduCopter GUIDED_NOGPS, which needs no position estimate, contract §10)."""
        return self._required("OFFBOARD" if self is Flavour.PX4 else "GUIDED_NOGPS")

    @property
    def hold_mode(self) -> FlightMode:
        return self._required("AUTO.LOITER" if self is Flavour.PX4 else "LOITER")

    @property
    def land_mode(self) -> FlightMode:
        return self._required("AUTO.LAND" if self is Flavour.PX4 else "LAND")

    @property
    def return_mode(self) -> FlightMode:
        return self._required("AUTO.RTL" if self is Flavour.PX4 else "RTL")

    @property
    def takeoff_mode(self) -> FlightMode:
        """The mode NAV_TAKEOFF is obeyed in: PX4 switches to AUTO.TAKEOFF itself;
        ArduCopter takes off only in GUIDED (armed), to param7 metres."""
        return self._required("AUTO.TAKEOFF" if self is Flavour.PX4 else "GUIDED")

    @property
    def unused_param(self) -> float:
        """What a command's unused parameters carry: NaN (PX4/MAVSDK), 0 (ArduPilot)."""
        return math.nan if self is Flavour.PX4 else 0.0

    def command_params(self, *params: float) -> tuple[float, ...]:
        """``params`` padded to COMMAND_LONG's seven with ``unused_param``."""
        if len(params) > 7:
            raise ValueError(f"COMMAND_LONG has 7 params, got {len(params)}")
        return (*map(float, params), *((self.unused_param,) * (7 - len(params))))

    def takeoff_params(self, altitude_m: float | None) -> tuple[float, ...]:
        """MAV_CMD_NAV_TAKEOFF's params: PX4 NaN altitude = MIS_TAKEOFF_ALT (AMSL when
        given, so None is the usual); ArduCopter the altitude above home in param7."""
        if self is Flavour.PX4:
            return self.command_params()
        if altitude_m is None or not altitude_m > 0.0:
            raise ValueError("ArduCopter's NAV_TAKEOFF needs a positive altitude (param7, m)")
        return self.command_params(0, 0, 0, 0, 0, 0, altitude_m)

    @property
    def param_encoding_capability(self) -> int:
        """The AUTOPILOT_VERSION capability bit that announces the encoding (§2.7)."""
        if self is Flavour.PX4:
            return int(M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE)
        return int(M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST)

    def encode_param(self, value: float, param_type: int) -> float:
        """The float that goes on the wire (PARAM_SET, PARAM_VALUE) for ``value``."""
        if self is Flavour.PX4:
            return _encode_bytewise(value, param_type)
        if param_type in _REALS:
            return float(value)
        low, high = _INT_RANGES.get(param_type, _INT_RANGES[M.MAV_PARAM_TYPE_INT32])
        integer = int(value)
        if not low <= integer <= high:
            raise ValueError(f"{value:g} does not fit parameter type {param_type} "
                             f"({low}..{high})")  # fmt: skip
        return float(integer)

    def decode_param(self, wire: float, param_type: int) -> float:
        """Inverse of ``encode_param``: integers come back exact, in a float."""
        if self is Flavour.PX4:
            return _decode_bytewise(wire, param_type)
        if param_type in _REALS or not math.isfinite(wire):
            return float(wire)
        return float(round(wire))


@dataclass(frozen=True, slots=True)
class FlightMode:
    """One flight mode of a flavour, as a heartbeat shows it and DO_SET_MODE asks for it."""

    flavour: Flavour
    name: str
    custom_mode: int
    base_mode: int = int(M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
    """What DO_SET_MODE's param1 carries (the custom-mode flag, as MAVProxy and MAVSDK send)."""

    def set_mode_params(self) -> tuple[float, float, float]:
        """DO_SET_MODE's param1..3: (base, main, sub) on PX4, (base, number, 0) on ArduPilot."""
        if self.flavour is Flavour.PX4:
            main, sub = px4_modes.decode_custom_mode(self.custom_mode)
            return float(self.base_mode), float(main), float(sub)
        return float(self.base_mode), float(self.custom_mode), 0.0


def flavour_of(autopilot: int) -> Flavour | None:
    """The flavour a HEARTBEAT ``autopilot`` names, or None (generic, invalid, others)."""
    if autopilot == M.MAV_AUTOPILOT_PX4:
        return Flavour.PX4
    if autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA:
        return Flavour.ARDUPILOT
    return None


def _from_px4(mode: px4_modes.Px4Mode) -> FlightMode:
    return FlightMode(Flavour.PX4, mode.name, mode.custom_mode)


def _from_copter(mode: CopterMode) -> FlightMode:
    return FlightMode(Flavour.ARDUPILOT, mode.name, int(mode))


_PX4_MODES = tuple(_from_px4(m) for m in px4_modes.ALL_MODES)
#: What quadlink's PX4-style SITL flies (docs/sitl.md "Modes").
_PX4_PICKABLE = tuple(_from_px4(m) for m in (
    px4_modes.POSCTL, px4_modes.ALTCTL, px4_modes.STABILIZED, px4_modes.MANUAL,
    px4_modes.OFFBOARD, px4_modes.AUTO_LOITER, px4_modes.AUTO_TAKEOFF, px4_modes.AUTO_LAND,
    px4_modes.AUTO_RTL,
))  # fmt: skip
_COPTER_MODES = tuple(_from_copter(m) for m in CopterMode)
_COPTER_PICKABLE = tuple(_from_copter(m) for m in ardupilot_modes.EVERYDAY_MODES)
