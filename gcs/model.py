"""What the ground station knows, as plain Python: the headless core of ``quadlink gcs``.

One reader feeds every received message to ``Fleet.apply(msg, now_s)``; widgets only read
the result. Nothing here touches sockets, threads, clocks or Textual, so the whole model
is tested (and usable) without a terminal. Time always comes in as an argument.

Units follow the field names (``_m``, ``_deg``, ``_m_s``, ``_s``); MAVLink frames are
NED/FRD, but the display quantities here are the ones pilots read: altitude and vertical
speed positive up.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from operator import attrgetter
from typing import Any

from gcs.nav import VehicleNav
from quadlink.mavlink.client import NOT_VEHICLE_TYPES
from quadlink.mavlink.codec import mavlink2
from quadlink.mavlink.flavours import Flavour, flavour_of
from quadlink.mavlink.signing import frame_is_signed

#: How many samples each plotted series keeps (20 s at 100 Hz; plots draw the tail).
SERIES_LEN = 2000

#: STATUSTEXT lines kept (MAVProxy's console keeps a similar few hundred).
STATUS_LOG_LEN = 500

#: A vehicle heartbeat older than this is a lost link: QGroundControl's communication-lost
#: timeout is 3.5 s (MAVSDK's heartbeat timeout 3 s), i.e. three 1 Hz heartbeats missed.
LINK_LOST_S = 3.5
#: How long the screen says "link regained" once heartbeats come back.
LINK_REGAINED_SHOW_S = 5.0

#: MAV_SEVERITY names, for the log (common.xml).
SEVERITY_NAMES = ("EMERGENCY", "ALERT", "CRITICAL", "ERROR", "WARNING", "NOTICE", "INFO", "DEBUG")


def _enum_name(enum: str, value: int) -> str:
    entry = mavlink2.enums.get(enum, {}).get(value)
    return entry.name.removeprefix(enum + "_") if entry is not None else str(value)


def result_name(result: int) -> str:
    """``MAV_RESULT`` as a word: ACCEPTED, DENIED, ..."""
    return _enum_name("MAV_RESULT", result)


def command_name(command: int) -> str:
    return _enum_name("MAV_CMD", command)


def quaternion_to_euler_deg(q: Iterable[float]) -> tuple[float, float, float]:
    """(w, x, y, z) → Z-Y-X roll, pitch, yaw in degrees (as ``quadlink.frames``, without
    pulling numba into the GCS for three atan2s)."""
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return math.degrees(roll), math.degrees(pitch), math.degrees(yaw)


@dataclass(slots=True)
class TypeStats:
    """Per message type on one vehicle: a tally plus the last copy (the inspector)."""

    count: int = 0
    rate_hz: float = 0.0
    last_s: float = math.nan
    last: Any = None
    """The last message object, or None when the fast path kept only its frame."""
    last_frame: bytes | None = None
    """The last frame's bytes (gcs.fastpath keeps these instead of decoding)."""
    _count_at_tick: int = 0

    def message(self) -> Any:
        """The last message as pymavlink decodes it (from its frame, only when asked:
        the inspector shows one message ten times a second, the link brings thousands)."""
        if self.last is None and self.last_frame is not None:
            try:
                self.last = mavlink2.MAVLink(None).decode(bytearray(self.last_frame))
            except Exception:  # noqa: BLE001 - shown as nothing rather than a traceback
                return None
        return self.last


@dataclass(slots=True)
class LinkStats:
    """Link health of one vehicle: sequence-number loss over all of its components."""

    received: int = 0
    lost: int = 0
    rate_hz: float = 0.0
    _last_seq: dict[int, int] = field(default_factory=dict)
    _received_at_tick: int = 0

    def observe_seq(self, component: int, seq: int) -> None:
        """Count the frames missing between this one and the last from ``component``.

        MAVLink's seq is a per-sender 8-bit counter, so a gap of g means g frames lost.
        """
        last = self._last_seq.get(component)
        if last is not None:
            self.lost += (seq - last - 1) % 256
        self._last_seq[component] = seq
        self.received += 1

    @property
    def loss_pct(self) -> float:
        total = self.received + self.lost
        return 100.0 * self.lost / total if total else 0.0


@dataclass(slots=True)
class Param:
    name: str
    value: float
    param_type: int
    index: int
    pending: float | None = None
    """Value asked for by PARAM_SET and not yet confirmed by a PARAM_VALUE."""
    note: str = ""
    """Outcome of the last edit: ``confirmed`` or ``rejected (kept X)``."""


@dataclass(slots=True)
class CommandRecord:
    """One command we sent and what the vehicle answered."""

    command: int
    label: str
    sent_s: float
    result: str = "pending"
    done_s: float = math.nan


@dataclass(slots=True)
class StatusLine:
    time_s: float
    severity: int
    text: str


@dataclass(slots=True)
class Series:
    """A scrolling time series: (receive time, value) pairs, oldest dropped first."""

    t_s: deque[float] = field(default_factory=lambda: deque(maxlen=SERIES_LEN))
    v: deque[float] = field(default_factory=lambda: deque(maxlen=SERIES_LEN))

    def add(self, t_s: float, value: float) -> None:
        self.t_s.append(t_s)
        self.v.append(value)


#: Plotted series, grouped as the plot screen switches between them.
PLOT_GROUPS: dict[str, tuple[str, ...]] = {
    "altitude": ("alt_m", "climb_m_s"),
    "attitude": ("roll_deg", "pitch_deg", "yaw_deg"),
    "controls": ("thrust", "rotor1_us", "rotor2_us", "rotor3_us", "rotor4_us"),
}


#: Series key prefix for NAMED_VALUE_FLOAT/INT and DEBUG_VECT values.
NAMED_PREFIX = "named:"


class VehicleModel:
    """Everything one system id told us, reduced to what a pilot reads."""

    def __init__(self, system_id: int) -> None:
        self.system_id = system_id
        self.is_vehicle = True
        """False once its heartbeat says it is a GCS/companion: then not listed."""
        self.heartbeat: Any = None
        self.heartbeat_s = math.nan
        self.signs = False
        """Its last heartbeat was signed: it obeys only signed commands."""
        self.link_lost = False
        """No vehicle heartbeat for LINK_LOST_S (set by ``check_link``, cleared by the next
        heartbeat)."""
        self.link_losses = 0
        self.link_regained_s = math.nan
        self.last_outage_s = math.nan
        """How long the last loss lasted, heartbeat to heartbeat."""
        self.mode = "—"
        self.flavour = Flavour.PX4
        """Whose conventions it speaks (modes, commands, parameter encoding): from its
        heartbeat's autopilot; PX4's until one says otherwise."""
        self.armed = False
        self.system_status = "—"
        self.landed_state = "—"
        self.battery_v = math.nan
        self.battery_pct = math.nan
        self.battery_a = math.nan
        self.roll_deg = self.pitch_deg = self.yaw_deg = math.nan
        self.attitude_stamp_ms = -1
        """time_boot_ms of the newest ATTITUDE: what "the newest sample" is for lag."""
        self.alt_m = math.nan
        """Relative altitude above home, positive up (GLOBAL_POSITION_INT.relative_alt)."""
        self.alt_amsl_m = math.nan
        self.climb_m_s = math.nan
        self.lat_deg = self.lon_deg = math.nan
        self.north_m = self.east_m = self.down_m = math.nan
        self.ground_speed_m_s = math.nan
        self.rotor_us: tuple[int, ...] = ()
        self.rotor_rad_s: tuple[float, ...] = ()
        self.target_deg: tuple[float, float, float] = (math.nan, math.nan, math.nan)
        self.target_rates_deg_s: tuple[float, float, float] = (math.nan, math.nan, math.nan)
        self.target_thrust = math.nan
        self.named_values: dict[str, float] = {}
        """NAMED_VALUE_FLOAT/INT and DEBUG_VECT values (e.g. the HOSMC sliding variables)."""
        self.types: dict[str, TypeStats] = {}
        self.types_by_id: dict[int, TypeStats] = {}
        """The same tallies by message id (the fast path's key)."""
        self.link = LinkStats()
        self.params: dict[str, Param] = {}
        self.param_count = 0
        self.params_version = 0
        """Bumped on every parameter change, so the table redraws only when it must."""
        self.commands: deque[CommandRecord] = deque(maxlen=50)
        self.status_log: deque[StatusLine] = deque(maxlen=STATUS_LOG_LEN)
        self.status_total = 0
        """STATUSTEXTs ever received (the log view appends the ones it has not shown)."""
        self.series: dict[str, Series] = {
            name: Series() for group in PLOT_GROUPS.values() for name in group
        }
        self.last_rx_s = math.nan
        """When anything last came from this system (the fleet table's link age)."""
        self.nav = VehicleNav(system_id)
        """Home, track, heading, mission and its progress (the map and Mission tab)."""

    # -- input -------------------------------------------------------------------------------

    def apply(self, msg: Any, now_s: float) -> None:
        kind = msg.get_type()
        stats = self.types.get(kind)
        if stats is None:
            stats = self.type_stats(msg.get_msgId(), kind)
        stats.count += 1
        stats.last_s = now_s
        stats.last = msg
        stats.last_frame = None
        self.last_rx_s = now_s
        self.link.observe_seq(msg.get_srcComponent(), msg.get_seq())
        handler = _HANDLERS.get(kind)
        if handler is not None:
            handler(self, msg, now_s)

    def type_stats(self, msg_id: int, kind: str) -> TypeStats:
        """The tally of one message type, made on its first message."""
        stats = self.types.get(kind)
        if stats is None:
            stats = self.types[kind] = TypeStats()
        if msg_id >= 0:
            self.types_by_id[msg_id] = stats
        return stats

    def tick(self, now_s: float, dt_s: float) -> None:
        """Per-type and total rates over the last ``dt_s`` (the reader calls it ~1 Hz)."""
        for stats in self.types.values():
            stats.rate_hz = (stats.count - stats._count_at_tick) / dt_s
            stats._count_at_tick = stats.count
        self.link.rate_hz = (self.link.received - self.link._received_at_tick) / dt_s
        self.link._received_at_tick = self.link.received

    def heartbeat_age_s(self, now_s: float) -> float:
        return now_s - self.heartbeat_s

    @property
    def lockstep_period_s(self) -> float | None:
        """The period a lockstep vehicle advertises (quadlink's SITL: QL_LOCKSTEP_US, read
        from the fetched parameter list); None when it runs free or has no such parameter."""
        param = self.params.get("QL_LOCKSTEP_US")
        return param.value * 1e-6 if param is not None and param.value > 0 else None

    def check_link(self, now_s: float) -> None:
        """Declare the link lost once the vehicle's heartbeat is LINK_LOST_S old; the log
        says so, as QGC's "communication lost" does."""
        if self.link_lost or self.heartbeat is None:
            return
        age = now_s - self.heartbeat_s
        if age > LINK_LOST_S:
            self.link_lost = True
            self.link_losses += 1
            self._local_status(now_s, mavlink2.MAV_SEVERITY_CRITICAL,
                               f"GCS: vehicle heartbeat lost ({age:.1f} s)")  # fmt: skip

    def link_state(self, now_s: float) -> str:
        """``lost``, ``regained`` (for LINK_REGAINED_SHOW_S after a loss) or ``ok``."""
        if self.link_lost or (self.heartbeat is not None
                              and now_s - self.heartbeat_s > LINK_LOST_S):  # fmt: skip
            return "lost"
        if now_s - self.link_regained_s <= LINK_REGAINED_SHOW_S:
            return "regained"
        return "ok"

    def _local_status(self, now_s: float, severity: int, text: str) -> None:
        """A line of the GCS's own in the STATUSTEXT log."""
        self.status_log.append(StatusLine(now_s, severity, text))
        self.status_total += 1

    # -- commands and params (the reader records what it sent) -------------------------------

    def command_sent(self, command: int, label: str, now_s: float) -> CommandRecord:
        record = CommandRecord(command, label, now_s)
        self.commands.append(record)
        return record

    def param_set_sent(self, name: str, value: float) -> None:
        param = self.params.get(name)
        if param is not None:
            param.pending = value
            param.note = "sent"
            self.params_version += 1

    def pending_commands(self) -> list[CommandRecord]:
        return [c for c in self.commands if c.result == "pending"]

    # -- handlers ----------------------------------------------------------------------------

    def _heartbeat(self, msg: Any, now_s: float) -> None:
        if msg.type in NOT_VEHICLE_TYPES or msg.autopilot == mavlink2.MAV_AUTOPILOT_INVALID:
            self.is_vehicle = False
            return
        if msg.get_srcComponent() != mavlink2.MAV_COMP_ID_AUTOPILOT1:
            return  # a camera or gimbal of this system: its heartbeat is not the vehicle's
        self.is_vehicle = True
        self.check_link(now_s)  # a gap no check saw is still a loss
        if self.link_lost:
            self.link_lost = False
            self.link_regained_s = now_s
            self.last_outage_s = now_s - self.heartbeat_s
            text = f"GCS: vehicle heartbeat regained after {self.last_outage_s:.1f} s"
            self._local_status(now_s, mavlink2.MAV_SEVERITY_NOTICE, text)
        self.heartbeat = msg
        self.heartbeat_s = now_s
        self.signs = frame_is_signed(msg.get_msgbuf())
        self.armed = bool(msg.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED)
        flavour = flavour_of(msg.autopilot)
        if flavour is None:
            self.mode = f"custom {msg.custom_mode:#x}"
        else:
            self.flavour = flavour
            self.mode = flavour.mode_name(msg.base_mode, msg.custom_mode)
        self.system_status = _enum_name("MAV_STATE", msg.system_status)

    # Telemetry handlers take the fields TELEMETRY_FIELDS names, in that order, so the
    # object path (a pymavlink message) and gcs.fastpath (a struct-unpacked frame) share
    # one definition of what each message does to the model.

    def on_sys_status(self, now_s: float, voltage_battery: int, current_battery: int,
                      battery_remaining: int) -> None:  # fmt: skip
        if voltage_battery != 0xFFFF:
            self.battery_v = voltage_battery / 1000.0
        if current_battery >= 0:
            self.battery_a = current_battery / 100.0
        if battery_remaining >= 0:
            self.battery_pct = float(battery_remaining)

    def on_battery_status(self, now_s: float, battery_remaining: int,
                          current_battery: int) -> None:  # fmt: skip
        if battery_remaining >= 0:
            self.battery_pct = float(battery_remaining)
        if current_battery >= 0:
            self.battery_a = current_battery / 100.0

    def on_extended_sys_state(self, now_s: float, landed_state: int) -> None:
        self.landed_state = _enum_name("MAV_LANDED_STATE", landed_state)

    def on_attitude(self, now_s: float, time_boot_ms: int, roll: float, pitch: float,
                    yaw: float) -> None:  # fmt: skip
        self.roll_deg = roll_deg = math.degrees(roll)
        self.pitch_deg = pitch_deg = math.degrees(pitch)
        self.yaw_deg = yaw_deg = math.degrees(yaw)
        self.attitude_stamp_ms = time_boot_ms
        s = self.series
        s["roll_deg"].add(now_s, roll_deg)
        s["pitch_deg"].add(now_s, pitch_deg)
        s["yaw_deg"].add(now_s, yaw_deg)

    def on_local_position(self, now_s: float, x: float, y: float, z: float, vx: float,
                          vy: float, vz: float) -> None:  # fmt: skip
        self.north_m, self.east_m, self.down_m = x, y, z
        self.climb_m_s = -vz
        self.ground_speed_m_s = math.hypot(vx, vy)
        self.series["climb_m_s"].add(now_s, self.climb_m_s)

    def on_global_position(self, now_s: float, lat: int, lon: int, alt: int,
                           relative_alt: int) -> None:  # fmt: skip
        self.lat_deg = lat * 1e-7
        self.lon_deg = lon * 1e-7
        self.alt_amsl_m = alt / 1000.0
        self.alt_m = relative_alt / 1000.0
        self.series["alt_m"].add(now_s, self.alt_m)
        self.nav.track_point(lat, lon)

    def on_servo_output(self, now_s: float, *servo_raw: int) -> None:
        self.rotor_us = servo_raw
        for i, us in enumerate(servo_raw, start=1):
            self.series[f"rotor{i}_us"].add(now_s, float(us))

    def on_actuator_output(self, now_s: float, active: int, actuator: list[float]) -> None:
        self.rotor_rad_s = tuple(actuator[: min(active, 4) or 4])

    def on_attitude_target(self, now_s: float, q: list[float], body_roll_rate: float,
                           body_pitch_rate: float, body_yaw_rate: float,
                           thrust: float) -> None:  # fmt: skip
        self.target_deg = quaternion_to_euler_deg(q)
        self.target_rates_deg_s = (
            math.degrees(body_roll_rate),
            math.degrees(body_pitch_rate),
            math.degrees(body_yaw_rate),
        )
        self.target_thrust = thrust
        self.series["thrust"].add(now_s, thrust)

    def _statustext(self, msg: Any, now_s: float) -> None:
        self.status_log.append(StatusLine(now_s, msg.severity, msg.text.rstrip("\x00")))
        self.status_total += 1

    def _command_ack(self, msg: Any, now_s: float) -> None:
        result = result_name(msg.result)
        if msg.result == mavlink2.MAV_RESULT_IN_PROGRESS:
            result = f"IN_PROGRESS {msg.progress}%"
        for record in reversed(self.commands):
            if record.command == msg.command and (
                record.result == "pending" or record.result.startswith("IN_PROGRESS")
            ):
                record.result = result
                record.done_s = now_s
                return
        unsolicited = self.command_sent(msg.command, command_name(msg.command), now_s)
        unsolicited.result = result
        unsolicited.done_s = now_s

    def _param_value(self, msg: Any, now_s: float) -> None:
        name = msg.param_id.rstrip("\x00") if isinstance(msg.param_id, str) else msg.param_id
        value = self.flavour.decode_param(msg.param_value, msg.param_type)
        self.param_count = msg.param_count
        self.params_version += 1
        param = self.params.get(name)
        if param is None:
            param = self.params[name] = Param(name, value, msg.param_type, msg.param_index)
        param.value = value
        param.param_type = msg.param_type
        if msg.param_index != 0xFFFF:
            param.index = msg.param_index
        if param.pending is not None:
            # MAVProxy's rule (contract §3): confirmed when the echo is within 1e-5 (float32).
            if abs(value - param.pending) <= 1e-5 * max(1.0, abs(param.pending)):
                param.note = "confirmed"
            else:
                param.note = f"rejected (kept {value:g})"
            param.pending = None

    def _named_value(self, msg: Any, now_s: float) -> None:
        self._set_named(msg.name.rstrip("\x00"), float(msg.value), now_s)

    def _debug_vect(self, msg: Any, now_s: float) -> None:
        name = msg.name.rstrip("\x00")
        for axis in "xyz":
            self._set_named(f"{name}.{axis}", float(getattr(msg, axis)), now_s)

    def _set_named(self, name: str, value: float, now_s: float) -> None:
        """Keep the value and its history (plotted as the "controller" group)."""
        self.named_values[name] = value
        series = self.series.get(NAMED_PREFIX + name)
        if series is None:
            series = self.series[NAMED_PREFIX + name] = Series()
        series.add(now_s, value)

    def plot_groups(self) -> dict[str, tuple[str, ...]]:
        """The fixed plot groups, plus "controller" once named values arrive."""
        named = tuple(sorted(k for k in self.series if k.startswith(NAMED_PREFIX)))
        return {**PLOT_GROUPS, "controller": named[:6]} if named else dict(PLOT_GROUPS)


TelemetryHandler = Callable[..., None]

#: The high-rate telemetry the model folds in: message type -> (the fields its handler
#: takes, in order; the handler). gcs.fastpath decodes exactly these fields from the
#: frame; every other type goes through a pymavlink object (``_HANDLERS``).
TELEMETRY_FIELDS: dict[str, tuple[tuple[str, ...], TelemetryHandler]] = {
    "SYS_STATUS": (("voltage_battery", "current_battery", "battery_remaining"),
                   VehicleModel.on_sys_status),
    "BATTERY_STATUS": (("battery_remaining", "current_battery"),
                       VehicleModel.on_battery_status),
    "EXTENDED_SYS_STATE": (("landed_state",), VehicleModel.on_extended_sys_state),
    "ATTITUDE": (("time_boot_ms", "roll", "pitch", "yaw"), VehicleModel.on_attitude),
    "LOCAL_POSITION_NED": (("x", "y", "z", "vx", "vy", "vz"), VehicleModel.on_local_position),
    "GLOBAL_POSITION_INT": (("lat", "lon", "alt", "relative_alt"),
                            VehicleModel.on_global_position),
    "SERVO_OUTPUT_RAW": (("servo1_raw", "servo2_raw", "servo3_raw", "servo4_raw"),
                         VehicleModel.on_servo_output),
    "ACTUATOR_OUTPUT_STATUS": (("active", "actuator"), VehicleModel.on_actuator_output),
    "ATTITUDE_TARGET": (("q", "body_roll_rate", "body_pitch_rate", "body_yaw_rate", "thrust"),
                        VehicleModel.on_attitude_target),
}  # fmt: skip


def _object_handler(fields: tuple[str, ...], handler: TelemetryHandler) -> Any:
    get = attrgetter(*fields)
    if len(fields) == 1:
        return lambda v, msg, now_s: handler(v, now_s, get(msg))
    return lambda v, msg, now_s: handler(v, now_s, *get(msg))


_HANDLERS = {
    **{kind: _object_handler(*spec) for kind, spec in TELEMETRY_FIELDS.items()},
    "HEARTBEAT": VehicleModel._heartbeat,
    "STATUSTEXT": VehicleModel._statustext,
    "COMMAND_ACK": VehicleModel._command_ack,
    "PARAM_VALUE": VehicleModel._param_value,
    "NAMED_VALUE_FLOAT": VehicleModel._named_value,
    "NAMED_VALUE_INT": VehicleModel._named_value,
    "DEBUG_VECT": VehicleModel._debug_vect,
    # the map and the Mission tab (gcs/nav.py)
    "HOME_POSITION": lambda v, msg, now_s: v.nav.home_position(msg),
    "MISSION_CURRENT": lambda v, msg, now_s: v.nav.mission_message(msg),
    "MISSION_ITEM_REACHED": lambda v, msg, now_s: v.nav.mission_message(msg),
}


class Fleet:
    """Every system on the link, by system id, minus ourselves."""

    def __init__(self, own_system_id: int = 255) -> None:
        self.own_system_id = own_system_id
        self.by_sysid: dict[int, VehicleModel] = {}
        self.received = 0
        self._last_tick_s = math.nan

    def apply(self, msg: Any, now_s: float) -> VehicleModel | None:
        sysid = msg.get_srcSystem()
        if sysid == self.own_system_id or sysid == 0:
            return None
        vehicle = self.by_sysid.get(sysid)
        if vehicle is None:
            vehicle = self.by_sysid[sysid] = VehicleModel(sysid)
        vehicle.apply(msg, now_s)
        self.received += 1
        return vehicle

    def tick(self, now_s: float) -> None:
        """Refresh rates once a second of ``now_s`` has passed since the last refresh."""
        if math.isnan(self._last_tick_s):
            self._last_tick_s = now_s
            return
        for vehicle in self.by_sysid.values():
            vehicle.check_link(now_s)
        dt_s = now_s - self._last_tick_s
        if dt_s >= 1.0:
            for vehicle in self.by_sysid.values():
                vehicle.tick(now_s, dt_s)
            self._last_tick_s = now_s

    def vehicles(self) -> list[VehicleModel]:
        """Listed vehicles (systems that sent a vehicle heartbeat), by system id."""
        return [
            v for _, v in sorted(self.by_sysid.items()) if v.is_vehicle and v.heartbeat is not None
        ]
