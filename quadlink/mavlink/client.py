"""The client side of MAVLink, sans I/O: the one core the offboard program, the GCS and
the tests share.

``MavClient`` knows the vehicles on a link from their heartbeats (system, component,
flavour, mode, armed), runs commands with one retry policy until their COMMAND_ACK,
reads and sets parameters in the vehicle's encoding, and builds flavour-correct mode
switches, arming, take-off, landing and return. It never touches a socket or a clock:
the owner feeds every message received to ``on_message(msg, now)`` and sends what
``poll(now)`` returns, so a test drives it with messages built from the spec and a
number for the time.

    client = MavClient(own_system=245, own_component=191)
    cmd = client.set_mode("LOITER", now)        # flavour from the target's heartbeat
    while not cmd.done:
        for msg in client.poll(now): link.send(msg)
        msg = link.recv(0.02); now = clock()
        if msg: client.on_message(msg, now)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

from quadlink.mavlink.dialect import mavlink2
from quadlink.mavlink.flavours import Flavour, FlightMode, flavour_of

M = mavlink2

#: MAV_TYPEs that are not vehicles: a heartbeat from one of these is not "the vehicle"
#: (pymavlink ``probably_vehicle_heartbeat``, QGC; contract §1.1).
NOT_VEHICLE_TYPES = frozenset({
    M.MAV_TYPE_GCS, M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_TYPE_GIMBAL, M.MAV_TYPE_ADSB,
    M.MAV_TYPE_CAMERA,
})  # fmt: skip

#: MAVLink "magic" force value for arm/disarm (PX4 commander, MAVProxy's force disarm).
FORCE_MAGIC = 21196.0
#: MAVProxy's rule for a confirmed PARAM_SET: the echo within 1e-5 (float32), contract §3.
PARAM_SET_TOLERANCE = 1e-5


@dataclass(frozen=True, slots=True)
class RetryPolicy:
    """How long to wait for an answer and how often to ask again: MAVSDK's command
    defaults (``mavlink_command_sender.h``: 0.5 s per try, 3 retries), for commands and
    parameter requests alike. The vehicle answers a retried command without re-running it."""

    timeout_s: float = 0.5
    retries: int = 3
    """Resends after the first try (4 sends in all)."""

    @property
    def tries(self) -> int:
        return self.retries + 1


DEFAULT_POLICY = RetryPolicy()

#: The messages ``MavClient.on_message`` reads; a link may leave others undecoded
#: (``quadlink.io.link.LinkBase.read_only``).
CLIENT_READS = frozenset({
    M.MAVLINK_MSG_ID_HEARTBEAT, M.MAVLINK_MSG_ID_COMMAND_ACK, M.MAVLINK_MSG_ID_PARAM_VALUE,
    M.MAVLINK_MSG_ID_PARAM_ERROR,
})  # fmt: skip
#: Their type names (``msg.get_type()``): a reader may skip ``on_message`` for the rest.
CLIENT_READ_TYPES = frozenset(M.mavlink_map[i].msgname for i in CLIENT_READS)


def is_vehicle_heartbeat(msg: Any) -> bool:
    """A HEARTBEAT from an autopilot: compid 1 (MAVSDK and QGC count only it), a vehicle
    type, a real autopilot (pymavlink's ``probably_vehicle_heartbeat``)."""
    return bool(
        msg.get_type() == "HEARTBEAT"
        and msg.get_srcComponent() == M.MAV_COMP_ID_AUTOPILOT1
        and msg.type not in NOT_VEHICLE_TYPES
        and msg.autopilot != M.MAV_AUTOPILOT_INVALID
    )


@dataclass(slots=True)
class VehicleState:
    """What the last heartbeat of one autopilot said."""

    system_id: int
    component_id: int
    flavour: Flavour | None
    """None: an autopilot that is neither PX4 nor ArduPilot (PX4's conventions are used)."""
    heartbeat: Any
    heartbeat_s: float

    @property
    def conventions(self) -> Flavour:
        """The flavour whose conventions to speak: its own, PX4's for an unknown one."""
        return self.flavour or Flavour.PX4

    @property
    def armed(self) -> bool:
        return bool(self.heartbeat.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def mode(self) -> FlightMode | None:
        hb = self.heartbeat
        return self.conventions.decode_mode(hb.base_mode, hb.custom_mode)

    @property
    def mode_name(self) -> str:
        hb = self.heartbeat
        return self.conventions.mode_name(hb.base_mode, hb.custom_mode)

    @property
    def system_status(self) -> int:
        return int(self.heartbeat.system_status)


Outcome = Literal["pending", "answered", "no answer"]


@dataclass(slots=True)
class Command:
    """One command on its way: sent, resent by ``poll``, ended by its COMMAND_ACK."""

    target_system: int
    target_component: int
    command: int
    params: tuple[float, ...]
    label: str
    frame: int | None = None
    """Set: COMMAND_INT in this frame (params 5, 6 as int32 x, y); None: COMMAND_LONG."""
    tries: int = 0
    next_send_s: float = -math.inf
    outcome: Outcome = "pending"
    result: int | None = None
    """MAV_RESULT of the final ACK (None until then, and for ``no answer``)."""
    progress: int | None = None
    """Percent of the last IN_PROGRESS ACK: the vehicle is working, no more resends."""

    @property
    def done(self) -> bool:
        return self.outcome != "pending"

    @property
    def accepted(self) -> bool:
        return self.result is not None and self.result == int(M.MAV_RESULT_ACCEPTED)

    def message(self) -> Any:
        """The frame of the next try (``confirmation`` counts the tries, as the spec asks)."""
        confirmation = min(self.tries, 255)
        if self.frame is None:
            return M.MAVLink_command_long_message(self.target_system, self.target_component,
                                                  self.command, confirmation, *self.params)
        p = self.params
        return M.MAVLink_command_int_message(
            self.target_system, self.target_component, self.frame, self.command, 0, 0,
            p[0], p[1], p[2], p[3], int(p[4]), int(p[5]), p[6],
        )  # fmt: skip


@dataclass(frozen=True, slots=True)
class ParamValue:
    """A parameter as the vehicle reported it, decoded in its flavour's encoding."""

    name: str
    value: float
    param_type: int
    index: int
    count: int


@dataclass(slots=True)
class ParamRequest:
    """A PARAM_REQUEST_READ (``value is None``) or PARAM_SET on its way."""

    target_system: int
    target_component: int
    name: str
    set_value: float | None
    param_type: int
    flavour: Flavour
    tries: int = 0
    next_send_s: float = -math.inf
    outcome: Literal["pending", "done", "rejected", "missing", "no answer"] = "pending"
    """``rejected``: a set answered with another value; ``missing``: PARAM_ERROR."""
    value: ParamValue | None = None

    @property
    def done(self) -> bool:
        return self.outcome != "pending"

    def message(self) -> Any:
        name = self.name.encode()
        if self.set_value is None:
            return M.MAVLink_param_request_read_message(self.target_system,
                                                        self.target_component, name, -1)
        wire = self.flavour.encode_param(self.set_value, self.param_type)
        return M.MAVLink_param_set_message(self.target_system, self.target_component, name,
                                           wire, self.param_type)  # fmt: skip

    def answered_by(self, value: ParamValue) -> None:
        self.value = value
        if self.set_value is None:
            self.outcome = "done"
            return
        wanted = self.set_value
        close = abs(value.value - wanted) <= PARAM_SET_TOLERANCE * max(1.0, abs(wanted))
        self.outcome = "done" if close else "rejected"


class MavClient:
    """The vehicles on one link and the client's conversations with them, sans I/O."""

    def __init__(
        self,
        *,
        own_system: int | None = None,
        own_component: int | None = None,
        system_id: int | None = None,
        policy: RetryPolicy = DEFAULT_POLICY,
    ) -> None:
        self.own_system = own_system
        """Set: ACKs addressed to another system (another GCS's) are not ours."""
        self.own_component = own_component
        self.system_id = system_id
        """The vehicle to target; None: the first autopilot heartbeat seen."""
        self.policy = policy
        self.vehicles: dict[int, VehicleState] = {}
        self.params: dict[int, dict[str, ParamValue]] = {}
        """Every PARAM_VALUE seen, per system id, decoded in that vehicle's encoding."""
        self._commands: list[Command] = []
        self._param_requests: list[ParamRequest] = []
        self._outbox: list[Any] = []

    # -- the target -----------------------------------------------------------------------

    @property
    def target(self) -> VehicleState | None:
        """The vehicle commands go to unless told otherwise."""
        if self.system_id is not None:
            return self.vehicles.get(self.system_id)
        return next(iter(self.vehicles.values()), None)

    def _state(self, system_id: int | None) -> VehicleState:
        state = self.target if system_id is None else self.vehicles.get(system_id)
        if state is None:
            which = "the vehicle" if system_id is None else f"vehicle {system_id}"
            raise LookupError(f"no heartbeat from {which} yet")
        return state

    def flavour_of(self, system_id: int | None = None) -> Flavour:
        """The conventions of a vehicle (PX4's until its heartbeat says otherwise)."""
        state = self.target if system_id is None else self.vehicles.get(system_id)
        return state.conventions if state is not None else Flavour.PX4

    # -- receiving ------------------------------------------------------------------------

    def on_message(self, msg: Any, now: float) -> None:
        """Feed every message received; ``now`` is the owner's clock, in seconds."""
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            if is_vehicle_heartbeat(msg):
                sysid = msg.get_srcSystem()
                state = self.vehicles.get(sysid)
                if state is None:
                    self.vehicles[sysid] = VehicleState(sysid, msg.get_srcComponent(),
                                                        flavour_of(msg.autopilot), msg, now)
                else:
                    state.heartbeat, state.heartbeat_s = msg, now
                    state.flavour = flavour_of(msg.autopilot)
        elif kind == "COMMAND_ACK":
            self._on_ack(msg)
        elif kind == "PARAM_VALUE":
            self._on_param_value(msg)
        elif kind == "PARAM_ERROR":
            name = _param_name(msg.param_id)
            for req in self._param_requests:
                if not req.done and req.name == name and req.target_system == msg.get_srcSystem():
                    req.outcome = "missing"

    def _on_ack(self, msg: Any) -> None:
        to = getattr(msg, "target_system", 0)
        if self.own_system is not None and to not in (0, self.own_system):
            return  # another client's answer
        for cmd in self._commands:
            if cmd.done or cmd.command != msg.command or cmd.target_system != msg.get_srcSystem():
                continue
            if msg.result == M.MAV_RESULT_IN_PROGRESS:
                cmd.progress = int(msg.progress)
                cmd.next_send_s = math.inf  # working on it: do not resend
            else:
                cmd.result, cmd.outcome = int(msg.result), "answered"
            return

    def _on_param_value(self, msg: Any) -> None:
        sysid = msg.get_srcSystem()
        name = _param_name(msg.param_id)
        flavour = self.flavour_of(sysid)
        value = ParamValue(name, flavour.decode_param(msg.param_value, msg.param_type),
                           int(msg.param_type), int(msg.param_index), int(msg.param_count))
        self.params.setdefault(sysid, {})[name] = value
        for req in self._param_requests:
            if not req.done and req.name == name and req.target_system == sysid:
                req.answered_by(value)

    # -- sending --------------------------------------------------------------------------

    def poll(self, now: float) -> list[Any]:
        """The messages due now: first tries, retries of the unanswered, one-shot sends.
        A conversation past its last try ends as ``no answer``."""
        out, self._outbox = self._outbox, []
        items: list[Command | ParamRequest] = [*self._commands, *self._param_requests]
        for item in items:
            if item.done or now < item.next_send_s:
                continue
            if item.tries >= self.policy.tries:
                item.outcome = "no answer"
                continue
            out.append(item.message())
            item.tries += 1
            item.next_send_s = now + self.policy.timeout_s
        self._commands = [c for c in self._commands if not c.done]
        self._param_requests = [r for r in self._param_requests if not r.done]
        return out

    def send_once(self, msg: Any) -> None:
        """Queue a message with no answer to wait for (a heartbeat, a stream request)."""
        self._outbox.append(msg)

    # -- commands -------------------------------------------------------------------------

    def command(
        self,
        command: int,
        *params: float,
        system_id: int | None = None,
        label: str = "",
        frame: int | None = None,
    ) -> Command:
        """COMMAND_LONG (COMMAND_INT with ``frame``) to a vehicle (default: the target);
        unused params as the vehicle's flavour wants them (NaN on PX4, 0 on ArduPilot)."""
        state = self._state(system_id)
        cmd = Command(state.system_id, state.component_id, command,
                      state.conventions.command_params(*params),
                      label or _command_name(command), frame)  # fmt: skip
        self._commands.append(cmd)
        return cmd

    def set_mode(self, mode: str | FlightMode, *, system_id: int | None = None) -> Command:
        """DO_SET_MODE to a mode of the vehicle's flavour (by name or as a FlightMode);
        ValueError for a name the flavour has no mode for."""
        flavour = self._state(system_id).conventions
        found = flavour.mode(mode) if isinstance(mode, str) else mode
        if found is None or found.flavour is not flavour:
            raise ValueError(f"{flavour.value} has no mode {getattr(mode, 'name', mode)!r}")
        return self.command(M.MAV_CMD_DO_SET_MODE, *found.set_mode_params(),
                            system_id=system_id, label=f"MODE {found.name}")  # fmt: skip

    def arm(self, *, force: bool = False, system_id: int | None = None) -> Command:
        return self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, FORCE_MAGIC if force else 0.0,
                            system_id=system_id, label="ARM")  # fmt: skip

    def disarm(self, *, force: bool = False, system_id: int | None = None) -> Command:
        return self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0.0, FORCE_MAGIC if force else 0.0,
                            system_id=system_id, label="DISARM")  # fmt: skip

    def takeoff(self, altitude_m: float | None = None, *, system_id: int | None = None) -> Command:
        """NAV_TAKEOFF: PX4 to MIS_TAKEOFF_ALT (all NaN); ArduCopter, which takes off only
        armed in GUIDED, to ``altitude_m`` above home in param7."""
        params = self._state(system_id).conventions.takeoff_params(altitude_m)
        return self.command(M.MAV_CMD_NAV_TAKEOFF, *params, system_id=system_id, label="TAKEOFF")

    def land(self, *, system_id: int | None = None) -> Command:
        return self.command(M.MAV_CMD_NAV_LAND, system_id=system_id, label="LAND")

    def return_to_launch(self, *, system_id: int | None = None) -> Command:
        return self.command(M.MAV_CMD_NAV_RETURN_TO_LAUNCH, system_id=system_id, label="RTL")

    def hold(self, *, system_id: int | None = None) -> Command:
        """The flavour's hold: AUTO.LOITER on PX4, LOITER on ArduCopter."""
        return self.set_mode(self._state(system_id).conventions.hold_mode, system_id=system_id)

    def message_interval(self, message_id: int, rate_hz: float, *,
                         system_id: int | None = None) -> Command:  # fmt: skip
        """SET_MESSAGE_INTERVAL in µs; 0 Hz stops the stream (-1, the spec's value)."""
        interval_us = -1.0 if rate_hz == 0.0 else 1e6 / rate_hz
        return self.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, float(message_id), interval_us,
                            system_id=system_id)  # fmt: skip

    # -- parameters -----------------------------------------------------------------------

    def read_param(self, name: str, *, system_id: int | None = None) -> ParamRequest:
        """PARAM_REQUEST_READ by name, retried until its PARAM_VALUE or PARAM_ERROR."""
        return self._param(name, None, M.MAV_PARAM_TYPE_REAL32, system_id)

    def set_param(self, name: str, value: float, param_type: int | None = None, *,
                  system_id: int | None = None) -> ParamRequest:  # fmt: skip
        """PARAM_SET in the vehicle's encoding, retried until the vehicle echoes a value
        (``rejected`` if another). The type is the one last reported unless given."""
        state = self._state(system_id)
        if param_type is None:
            known = self.params.get(state.system_id, {}).get(name)
            param_type = known.param_type if known is not None else M.MAV_PARAM_TYPE_REAL32
        state.conventions.encode_param(value, param_type)  # ValueError now, not in poll
        return self._param(name, float(value), param_type, system_id)

    def _param(self, name: str, value: float | None, param_type: int,
               system_id: int | None) -> ParamRequest:  # fmt: skip
        if not 0 < len(name) <= 16:
            raise ValueError(f"parameter names are 1 to 16 characters, got {name!r}")
        state = self._state(system_id)
        req = ParamRequest(state.system_id, state.component_id, name, value, param_type,
                           state.conventions)  # fmt: skip
        self._param_requests.append(req)
        return req

    def request_param_list(self, *, system_id: int | None = None) -> None:
        """PARAM_REQUEST_LIST (answered by a stream of PARAM_VALUE, no retry here: a GCS
        re-asks for missing indices with ``request_param_index``, as MAVProxy does)."""
        state = self._state(system_id)
        self.send_once(M.MAVLink_param_request_list_message(state.system_id, state.component_id))

    def request_param_index(self, index: int, *, system_id: int | None = None) -> None:
        state = self._state(system_id)
        self.send_once(M.MAVLink_param_request_read_message(state.system_id,
                                                            state.component_id, b"", index))

    def pending(self) -> list[Command | ParamRequest]:
        """Conversations still waiting for an answer."""
        return [*self._commands, *self._param_requests]

    def track(self, cmd: Command) -> Command:
        """Run a command its owner built (explicit target and params, no heartbeat needed:
        the mission protocol's) under this client's retry policy."""
        self._commands.append(cmd)
        return cmd


def gcs_heartbeat() -> Any:
    """The 1 Hz heartbeat every client sends (MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, §1)."""
    return M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0,
                                       M.MAV_STATE_ACTIVE, 3)  # fmt: skip


def _param_name(raw: Any) -> str:
    text = raw.decode(errors="replace") if isinstance(raw, bytes | bytearray) else str(raw)
    return text.split("\x00", 1)[0]


def _command_name(command: int) -> str:
    entry = M.enums.get("MAV_CMD", {}).get(command)
    return entry.name.removeprefix("MAV_CMD_") if entry is not None else str(command)


__all__ = [
    "DEFAULT_POLICY", "FORCE_MAGIC", "NOT_VEHICLE_TYPES", "Command", "MavClient", "ParamRequest",
    "ParamValue", "RetryPolicy", "VehicleState", "gcs_heartbeat", "is_vehicle_heartbeat",
]  # fmt: skip
