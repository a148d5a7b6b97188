"""The vehicle's parameter table and the MAVLink parameter protocol over it.

The table is fixed at start-up (its names, order and count never change, as QGC and
MAVSDK require: mavlink-devguide services/parameter.md); only values change. Values
travel PX4-style, *bytewise*: an INT32 parameter's int32 bits are sent in the float field
of PARAM_VALUE with ``param_type`` INT32 (MAVSDK picks bytewise for PX4 autopilots;
AUTOPILOT_VERSION advertises MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass

from quadlink.mavlink.codec import mavlink2
from quadlink.mavlink.params import decode_param_value, encode_param_value

#: PARAM_VALUE/PARAM_SET ``param_id`` is 16 bytes, NUL-terminated only when shorter.
PARAM_ID_LEN = 16

REAL32 = mavlink2.MAV_PARAM_TYPE_REAL32
INT32 = mavlink2.MAV_PARAM_TYPE_INT32
_INT_TYPES = {
    mavlink2.MAV_PARAM_TYPE_UINT8, mavlink2.MAV_PARAM_TYPE_INT8,
    mavlink2.MAV_PARAM_TYPE_UINT16, mavlink2.MAV_PARAM_TYPE_INT16,
    mavlink2.MAV_PARAM_TYPE_UINT32, mavlink2.MAV_PARAM_TYPE_INT32,
}  # fmt: skip


@dataclass(frozen=True, slots=True)
class ParamSpec:
    """One parameter's definition: name, type, default, bounds, and why it exists."""

    name: str
    default: float
    description: str
    param_type: int = REAL32
    minimum: float = -math.inf
    maximum: float = math.inf
    read_only: bool = False
    unit: str = ""

    def __post_init__(self) -> None:
        if not (0 < len(self.name) <= PARAM_ID_LEN and self.name.isascii()):
            raise ValueError(f"parameter name must be 1..16 ASCII chars: {self.name!r}")
        if self.param_type not in (REAL32, INT32):
            raise ValueError(f"{self.name}: only REAL32 and INT32 parameters are supported")
        if not self.minimum <= self.default <= self.maximum:
            raise ValueError(f"{self.name}: default {self.default} outside its bounds")


def param_id_text(raw: bytes | str) -> str:
    """A received ``param_id`` as text, bounded to 16 bytes and cut at the first NUL."""
    if isinstance(raw, str):
        raw = raw.encode("latin-1", errors="replace")
    return raw[:PARAM_ID_LEN].split(b"\0", 1)[0].decode("ascii", errors="replace")


class SetOutcome:
    """Why a PARAM_SET did or did not change a value (MAV_PARAM_ERROR codes)."""

    OK = mavlink2.MAV_PARAM_ERROR_NO_ERROR
    DOES_NOT_EXIST = mavlink2.MAV_PARAM_ERROR_DOES_NOT_EXIST
    OUT_OF_RANGE = mavlink2.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE
    READ_ONLY = mavlink2.MAV_PARAM_ERROR_READ_ONLY


class ParameterTable:
    """Values of a fixed list of ``ParamSpec``; observers hear about every change.

    Observers are how a PARAM_SET reaches the running controller: the vehicle registers
    one that rebuilds the HOSMC gains when a ``QL_*`` gain changes.
    """

    def __init__(self, specs: Iterable[ParamSpec]) -> None:
        self._specs: tuple[ParamSpec, ...] = tuple(specs)
        self._index = {spec.name: i for i, spec in enumerate(self._specs)}
        if len(self._index) != len(self._specs):
            raise ValueError("duplicate parameter names")
        self._values = [spec.default for spec in self._specs]
        self._observers: list[Callable[[str, float], None]] = []

    def __len__(self) -> int:
        return len(self._specs)

    def __contains__(self, name: object) -> bool:
        return name in self._index

    def __iter__(self) -> Iterator[ParamSpec]:
        return iter(self._specs)

    def __getitem__(self, name: str) -> float:
        return self._values[self._index[name]]

    def spec(self, name: str) -> ParamSpec:
        return self._specs[self._index[name]]

    def index_of(self, name: str) -> int:
        return self._index[name]

    def name_at(self, index: int) -> str | None:
        return self._specs[index].name if 0 <= index < len(self._specs) else None

    def observe(self, callback: Callable[[str, float], None]) -> None:
        self._observers.append(callback)

    def set(self, name: str, value: float, *, force: bool = False) -> int:
        """Set a value; returns a ``SetOutcome`` code. ``force`` writes read-only ones
        (start-up configuration from the command line)."""
        i = self._index.get(name)
        if i is None:
            return SetOutcome.DOES_NOT_EXIST
        spec = self._specs[i]
        if spec.read_only and not force:
            return SetOutcome.READ_ONLY
        if not math.isfinite(value) or not spec.minimum <= value <= spec.maximum:
            return SetOutcome.OUT_OF_RANGE
        if spec.param_type == INT32:
            value = float(int(round(value)))
        else:
            # What a float32 on the wire can hold: the echo must equal the request.
            value = struct.unpack("<f", struct.pack("<f", value))[0]
        changed = value != self._values[i]
        self._values[i] = value
        if changed:
            for callback in self._observers:
                callback(name, value)
        return SetOutcome.OK

    # --- the PARAM protocol ------------------------------------------------------

    # The wire encoding of integer values: PX4's bytewise here; a flavour that C-casts
    # (ArduPilot) overrides these two.
    def encode_wire(self, value: float, param_type: int) -> float:
        return encode_param_value(value, param_type)

    def decode_wire(self, wire: float, param_type: int) -> float:
        return decode_param_value(wire, param_type)

    def value_message(self, index: int) -> mavlink2.MAVLink_param_value_message:
        spec = self._specs[index]
        return mavlink2.MAVLink_param_value_message(
            spec.name.encode("ascii"), self.encode_wire(self._values[index], spec.param_type),
            spec.param_type, len(self._specs), index,
        )  # fmt: skip

    def handle_request_list(self) -> list[mavlink2.MAVLink_message]:
        return [self.value_message(i) for i in range(len(self._specs))]

    def handle_request_read(
        self, msg: mavlink2.MAVLink_param_request_read_message
    ) -> list[mavlink2.MAVLink_message]:
        """PARAM_VALUE for a name (when ``param_index`` is -1) or an index; else PARAM_ERROR."""
        name = param_id_text(msg.param_id)
        index = msg.param_index if msg.param_index >= 0 else self._index.get(name, -1)
        if 0 <= index < len(self._specs):
            return [self.value_message(index)]
        return [mavlink2.MAVLink_param_error_message(
            msg.get_srcSystem(), msg.get_srcComponent(), name.encode("ascii", "replace"),
            msg.param_index, SetOutcome.DOES_NOT_EXIST,
        )]  # fmt: skip

    def handle_set(self, msg: mavlink2.MAVLink_param_set_message) -> list[mavlink2.MAVLink_message]:
        """Apply a PARAM_SET. A known name is always answered with its PARAM_VALUE (the new
        value, or the unchanged one on refusal, as MAVProxy and QGC wait for an echo);
        refusals and unknown names also get a PARAM_ERROR saying why."""
        name = param_id_text(msg.param_id)
        out: list[mavlink2.MAVLink_message] = []
        if name not in self._index:
            outcome = SetOutcome.DOES_NOT_EXIST
        else:
            spec = self.spec(name)
            if spec.param_type == INT32 and msg.param_type in _INT_TYPES:
                value = self.decode_wire(msg.param_value, msg.param_type)
            elif spec.param_type == INT32 and msg.param_type == REAL32:
                # A client that sent the number as a float (C-cast style): accept it.
                value = float(msg.param_value)
            else:
                value = float(msg.param_value)
            outcome = self.set(name, value)
            out.append(self.value_message(self._index[name]))
        if outcome != SetOutcome.OK:
            index = self._index.get(name, -1)
            out.append(mavlink2.MAVLink_param_error_message(
                msg.get_srcSystem(), msg.get_srcComponent(), name.encode("ascii", "replace"),
                index, outcome,
            ))  # fmt: skip
        return out


def gain_param_names(channel: str) -> tuple[str, str, str]:
    """(lambda, alpha, c) parameter names of one HOSMC channel: ``QL_Z_LAM`` etc."""
    prefix = f"QL_{channel.upper()}"
    return f"{prefix}_LAM", f"{prefix}_ALPHA", f"{prefix}_C"
