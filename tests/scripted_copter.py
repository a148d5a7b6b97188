"""A scripted ArduCopter face on simulated time: the client side's test peer until the
SITL's ArduPilot flavour exists.

Built from the spec, not from quadlink's client: HEARTBEAT autopilot
MAV_AUTOPILOT_ARDUPILOTMEGA with the plain mode number and CUSTOM_MODE_ENABLED
(contract §1.3), DO_SET_MODE(1, number) and COMMAND_ACK (§3), parameters C-cast
(PARAM_VALUE carries the value, §2.7), PARAM_SET always answered with PARAM_VALUE (§6),
SET_ATTITUDE_TARGET obeyed only in GUIDED/GUIDED_NOGPS and armed, its thrust a
climb-rate demand around 0.5 unless GUID_OPTIONS bit 3 (value 8) is set (§10), mode
numbers and names typed in here from §1.3. The plant is vertical only (level attitude):
m z'' = thrust - m g with thrust = thrust_norm * max thrust, the ground at z = 0.

It implements the ``Link`` protocol the offboard program flies on (``mav``, ``send``,
``recv``, ``wait_vehicle``, ``close``); ``now`` is its clock.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from quadlink.mavlink.codec import MavlinkCodec
from quadlink.mavlink.dialect import mavlink2 as M

#: ArduCopter mode numbers (contract §1.3), typed here independently of quadlink's table.
STABILIZE, ALT_HOLD, GUIDED, LOITER, RTL, LAND, GUIDED_NOGPS = 0, 2, 4, 5, 6, 9, 20
KNOWN_MODES = {0, 1, 2, 3, 4, 5, 6, 7, 9, 11, 13, 14, 15, 16, 17, 18, 19, 20, 21}
GUIDED_MODES = {GUIDED, GUIDED_NOGPS}
#: GUID_OPTIONS bit 3, SetAttitudeTarget_ThrustAsThrust (contract §10).
THRUST_AS_THRUST = 8
#: WPNAV_SPEED_UP / WPNAV_SPEED_DN defaults (ArduCopter, m/s): the climb-rate reading.
SPEED_UP_M_S, SPEED_DN_M_S = 2.5, 1.5
G = 9.81
DT_S = 0.001


@dataclass
class CopterState:
    mode: int = STABILIZE
    armed: bool = False
    z_up_m: float = 0.0
    vz_up_m_s: float = 0.0
    params: dict[str, tuple[float, int]] = field(default_factory=lambda: {
        "GUID_OPTIONS": (0.0, M.MAV_PARAM_TYPE_INT32),
        "GUID_TIMEOUT": (3.0, M.MAV_PARAM_TYPE_REAL32),
    })  # fmt: skip
    thrust_norm: float = 0.0
    climb_demand_m_s: float = 0.0


class ScriptedCopter:
    """A client's link to a scripted ArduCopter, on the copter's simulated clock."""

    signing = None
    vehicle_signs = False
    busy_wait_s = 0.0

    def __init__(self, *, mass_kg: float, max_thrust_n: float,
                 refuse_modes: frozenset[int] = frozenset()) -> None:  # fmt: skip
        self.mass_kg = mass_kg
        self.max_thrust_n = max_thrust_n
        self.refuse_modes = refuse_modes
        self.state = CopterState()
        self.t_s = 0.0
        self.vehicle = MavlinkCodec(1, 1)
        self.mav = M.MAVLink(_Sink(self), srcSystem=245, srcComponent=191)
        self._client_parser = MavlinkCodec(245, 191)
        self.target_system = 0
        self.target_component = 0
        self._inbox: deque[Any] = deque()
        self._intervals_s: dict[int, float] = {}
        self._next_due: dict[int, float] = {}
        self._next_heartbeat_s = 0.0
        self.received: list[tuple[float, Any]] = []
        """Everything the client sent, with the copter time it arrived."""
        self.modes_seen: list[int] = []
        self.attitude_targets = 0
        self.takeoff_altitude_m: float | None = None
        self._sender = (0, 0)

    def now(self) -> float:
        return self.t_s

    # --- the client's side ---

    def send(self, message: Any) -> None:
        self.mav.send(message)

    def deliver(self, data: bytes) -> None:
        for msg in self.vehicle.decode(data):
            self.received.append((self.t_s, msg))
            self._handle(msg)

    def recv(self, timeout_s: float) -> Any:
        deadline = self.t_s + max(timeout_s, 0.0)
        while not self._inbox and self.t_s < deadline:
            self._step()
        return self._inbox.popleft() if self._inbox else None

    def wait_vehicle(self, timeout_s: float, *, system_id: int | None = None,
                     clock: Callable[[], float] | None = None) -> Any:  # fmt: skip
        deadline = self.t_s + timeout_s
        while self.t_s < deadline:
            msg = self.recv(deadline - self.t_s)
            if msg is not None and msg.get_type() == "HEARTBEAT":
                self.target_system, self.target_component = 1, 1
                return msg
        raise AssertionError("no heartbeat")

    def close(self) -> None:
        pass

    # --- the copter ---

    def _out(self, msg: Any) -> None:
        self._inbox.extend(self._client_parser.decode(self.vehicle.encode(msg)))

    def _heartbeat(self) -> None:
        s = self.state
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
        if s.mode in GUIDED_MODES:
            base |= M.MAV_MODE_FLAG_GUIDED_ENABLED
        if s.armed:
            base |= M.MAV_MODE_FLAG_SAFETY_ARMED
        status = M.MAV_STATE_ACTIVE if s.armed else M.MAV_STATE_STANDBY
        self._out(M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                              base, s.mode, status, 3))  # fmt: skip

    def _step(self) -> None:
        s = self.state
        if self.t_s >= self._next_heartbeat_s:
            self._next_heartbeat_s = self.t_s + 1.0
            self._heartbeat()
        if s.armed:
            if s.mode in GUIDED_MODES and self._param("GUID_OPTIONS") & THRUST_AS_THRUST:
                accel = s.thrust_norm * self.max_thrust_n / self.mass_kg - G
            elif s.mode in GUIDED_MODES:
                accel = 5.0 * (s.climb_demand_m_s - s.vz_up_m_s)  # ArduCopter's climb loop
            elif s.mode == LAND:
                accel = 5.0 * (-0.5 - s.vz_up_m_s)
            else:  # LOITER and the rest: hold altitude
                accel = -5.0 * s.vz_up_m_s
            s.vz_up_m_s += accel * DT_S
            s.z_up_m += s.vz_up_m_s * DT_S
            if s.z_up_m <= 0.0:
                s.z_up_m, s.vz_up_m_s = 0.0, max(0.0, s.vz_up_m_s)
        self.t_s = round(self.t_s + DT_S, 9)
        for msg_id, interval in self._intervals_s.items():
            if self.t_s >= self._next_due.get(msg_id, 0.0):
                self._next_due[msg_id] = self.t_s + interval
                self._stream(msg_id)

    def _stream(self, msg_id: int) -> None:
        s, ms = self.state, int(self.t_s * 1000)
        if msg_id == M.MAVLINK_MSG_ID_ATTITUDE:
            self._out(M.MAVLink_attitude_message(ms, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
        elif msg_id == M.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            self._out(M.MAVLink_local_position_ned_message(ms, 0.0, 0.0, -s.z_up_m,
                                                           0.0, 0.0, -s.vz_up_m_s))  # fmt: skip
        elif msg_id == M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            landed = M.MAV_LANDED_STATE_IN_AIR if s.z_up_m > 0.0 else M.MAV_LANDED_STATE_ON_GROUND
            self._out(M.MAVLink_extended_sys_state_message(0, landed))

    def _param(self, name: str) -> int:
        return int(self.state.params[name][0])

    def _ack(self, command: int, result: int) -> None:
        """COMMAND_ACK addressed to the command's sender (common.xml's target fields)."""
        to_system, to_component = self._sender
        self._out(M.MAVLink_command_ack_message(command, result, 0, 0, to_system, to_component))

    def _param_value(self, name: str) -> None:
        value, kind = self.state.params[name]
        index = sorted(self.state.params).index(name)
        self._out(M.MAVLink_param_value_message(name.encode(), value, kind,
                                                len(self.state.params), index))  # fmt: skip

    def _handle(self, msg: Any) -> None:
        s, kind = self.state, msg.get_type()
        self._sender = (msg.get_srcSystem(), msg.get_srcComponent())
        if kind == "COMMAND_LONG":
            if msg.command == M.MAV_CMD_DO_SET_MODE:
                number = int(msg.param2)
                ok = msg.param1 == 1 and number in KNOWN_MODES and number not in self.refuse_modes
                if ok:
                    s.mode = number
                    self.modes_seen.append(number)
                    self._heartbeat()  # ArduCopter's heartbeat follows a mode change soon
                self._ack(msg.command, M.MAV_RESULT_ACCEPTED if ok else M.MAV_RESULT_FAILED)
            elif msg.command == M.MAV_CMD_COMPONENT_ARM_DISARM:
                s.armed = msg.param1 == 1.0
                self._ack(msg.command, M.MAV_RESULT_ACCEPTED)
                self._heartbeat()
            elif msg.command == M.MAV_CMD_NAV_TAKEOFF:
                # ArduCopter: only armed in GUIDED, to param7 metres above home.
                ok = s.armed and s.mode == GUIDED and msg.param7 > 0
                if ok:
                    self.takeoff_altitude_m = float(msg.param7)
                self._ack(msg.command, M.MAV_RESULT_ACCEPTED if ok else M.MAV_RESULT_FAILED)
            elif msg.command == M.MAV_CMD_SET_MESSAGE_INTERVAL:
                self._intervals_s[int(msg.param1)] = msg.param2 / 1e6
                self._ack(msg.command, M.MAV_RESULT_ACCEPTED)
            else:
                self._ack(msg.command, M.MAV_RESULT_UNSUPPORTED)
        elif kind == "PARAM_REQUEST_LIST":
            for name in sorted(s.params):
                self._param_value(name)
        elif kind == "PARAM_REQUEST_READ":
            name = msg.param_id
            if name in s.params:  # ArduCopter says nothing about a name it lacks
                self._param_value(name)
        elif kind == "PARAM_SET":
            name = msg.param_id
            if name in s.params:
                _, ptype = s.params[name]
                value = float(int(msg.param_value)) if ptype != M.MAV_PARAM_TYPE_REAL32 \
                    else float(msg.param_value)  # fmt: skip
                s.params[name] = (value, ptype)
                self._param_value(name)
        elif kind == "SET_ATTITUDE_TARGET":
            if s.mode not in GUIDED_MODES or not s.armed:
                return
            self.attitude_targets += 1
            t = float(msg.thrust)
            s.thrust_norm = max(-1.0, min(1.0, t))
            s.climb_demand_m_s = (t - 0.5) * 2 * (SPEED_UP_M_S if t > 0.5 else SPEED_DN_M_S)

    def sent(self, kind: str) -> list[Any]:
        return [m for _, m in self.received if m.get_type() == kind]


class _Sink:
    def __init__(self, copter: ScriptedCopter) -> None:
        self._copter = copter

    def write(self, data: bytes | bytearray) -> None:
        self._copter.deliver(bytes(data))


__all__ = ["ScriptedCopter"]
