"""The ArduCopter face: ArduCopter's heartbeat, modes, commands, GUIDED and parameters
over the one vehicle core.

Each ArduCopter mode is flown by one of the navigator's behaviours (``BEHAVIOURS``): the
core keeps its own mode (``vehicle.mode``, a behaviour), the face keeps ArduCopter's
(``copter_mode``, what the heartbeat shows). GUIDED and GUIDED_NOGPS are the face's own
policy over the core's setpoint behaviours: hold, NAV_TAKEOFF (param7, metres above
home), SET_POSITION_TARGET_LOCAL_NED, SET_ATTITUDE_TARGET with ArduCopter's thrust
(a climb-rate demand unless GUID_OPTIONS bit 3), and GUID_TIMEOUT (level, hold altitude).

Sources: contract §1.3 (mode numbers, via ``quadlink.mavlink.ardupilot_modes``), §3
(MAVProxy), §10 (GUIDED attitude targets); ArduCopter/GCS_Mavlink.cpp (base_mode,
capabilities), ArduCopter/AP_Arming.cpp ("Arm: Mode not armable"), ArduCopter/mode.h
(allows_arming, has_user_takeoff), libraries/GCS_MAVLink/GCS_Common.cpp (SET_MODE's
COMMAND_ACK, REQUEST_DATA_STREAM).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING

from quadlink.mavlink import px4_modes as modes
from quadlink.mavlink.ardupilot_modes import (
    GUID_OPTIONS_THRUST_AS_THRUST,
    GUIDED_MODES,
    CopterMode,
    heartbeat_base_mode,
    mode_from_number,
)  # fmt: skip
from quadlink.mavlink.codec import MavlinkMessage
from quadlink.mavlink.flavours import Flavour
from quadlink.model import PSI
from sitl.autopilot.config import FORCE_MAGIC, SEV_CRITICAL, SEV_WARNING, SUPPORTED_MODES, M
from sitl.autopilot.flavours.ardupilot_params import (
    DATA_STREAM_GROUPS,
    MAX_STREAM_HZ,
    STREAM_GROUPS,
    STREAM_PORTS,
    ArduPilotParameters,
    ardupilot_parameter_specs,
    stream_param,
)  # fmt: skip
from sitl.autopilot.flavours.face import AutopilotFace
from sitl.autopilot.mission_executor import ARDUCOPTER_EXECUTION, ExecutionRules
from sitl.autopilot.missions import ARDUCOPTER_RULES, MissionRules
from sitl.autopilot.setpoints import AttitudeSetpoint, PositionSetpoint
from sitl.autopilot.telemetry import DEFAULT_RATES_HZ

if TYPE_CHECKING:
    from sitl.autopilot.commands import Command
    from sitl.autopilot.vehicle import Vehicle

C = CopterMode

#: The navigator behaviour each flown ArduCopter mode starts in. LOITER and POSHOLD are
#: both the core's stick-driven position hold; BRAKE and GUIDED (until a target) hold
#: where they are; GUIDED_NOGPS is an attitude target (level, climb 0 until one comes).
#: AUTO is the core's mission behaviour: available once the core flies missions.
BEHAVIOURS: Mapping[CopterMode, modes.Px4Mode] = {
    C.STABILIZE: modes.STABILIZED, C.ALT_HOLD: modes.ALTCTL, C.LOITER: modes.POSCTL,
    C.POSHOLD: modes.POSCTL, C.BRAKE: modes.AUTO_LOITER, C.GUIDED: modes.AUTO_LOITER,
    C.GUIDED_NOGPS: modes.OFFBOARD, C.RTL: modes.AUTO_RTL, C.LAND: modes.AUTO_LAND,
    C.AUTO: modes.AUTO_MISSION,
}  # fmt: skip
#: Behaviours a mode may pass through without ArduCopter's mode changing (GUIDED's
#: takeoff, its targets, its hold once a velocity target timed out).
COVERS: Mapping[CopterMode, frozenset[modes.Px4Mode]] = {
    C.GUIDED: frozenset({modes.AUTO_LOITER, modes.AUTO_TAKEOFF, modes.OFFBOARD}),
    C.GUIDED_NOGPS: frozenset({modes.OFFBOARD}),
    # A finished mission hovers (or has landed) and ArduCopter still shows AUTO.
    C.AUTO: frozenset({modes.AUTO_LOITER, modes.AUTO_LAND}),
}
#: The ArduCopter mode a behaviour the core entered by itself (a failsafe, a command
#: of the core's) shows as.
SHOWN_AS: Mapping[modes.Px4Mode, CopterMode] = {
    modes.AUTO_RTL: C.RTL, modes.AUTO_LAND: C.LAND, modes.AUTO_LOITER: C.BRAKE,
    modes.POSCTL: C.LOITER, modes.ALTCTL: C.ALT_HOLD, modes.STABILIZED: C.STABILIZE,
    modes.MANUAL: C.STABILIZE, modes.OFFBOARD: C.GUIDED, modes.AUTO_TAKEOFF: C.GUIDED,
    modes.AUTO_MISSION: C.AUTO,
}  # fmt: skip
#: Modes whose ``allows_arming`` is false (ArduCopter mode.h: RTL, LAND, BRAKE; AUTO
#: unless AUTO_OPTIONS allows it, which it does not by default).
NOT_ARMABLE = frozenset({C.RTL, C.LAND, C.BRAKE, C.AUTO})
#: ArduCopter boots in STABILIZE (FLTMODE/INITIAL_MODE default).
BOOT_MODE = C.STABILIZE

#: AUTOPILOT_VERSION capabilities as ArduCopter sets them (GCS_MAVLINK_Copter::
#: capabilities over GCS_MAVLINK::capabilities), without what this vehicle lacks
#: (MAVLink FTP, fence and rally, terrain, compass calibration).
CAPABILITIES = (
    M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    | M.MAV_PROTOCOL_CAPABILITY_FLIGHT_TERMINATION
)  # fmt: skip
#: flight_sw_version: major<<24 | minor<<16 | patch<<8 | FIRMWARE_VERSION_TYPE_OFFICIAL;
#: says ArduCopter 4.5.7 to clients that switch behaviour on the version.
FLIGHT_SW_VERSION = (4 << 24) | (5 << 16) | (7 << 8) | M.FIRMWARE_VERSION_TYPE_OFFICIAL

#: The core's STATUSTEXT in ArduCopter's words; None: ArduCopter says nothing there
#: (the heartbeat shows arming, modes and landing to MAVProxy and QGC).
REWORDS: Mapping[str, str | None] = {
    "Armed by external command": None,
    "Disarmed by external command": None,
    "Disarmed by landing": None,
    "Disarmed by auto preflight disarming": None,
    "Takeoff complete": None,
    "Landing detected": None,
    "RTL: landing at home": None,
    "Arming denied: not in a valid mode": "Arm: Mode not armable",
    "Arming denied: vehicle not landed": "Arm: Vehicle not landed",
    # The one failsafe of this flavour is the GCS's (AP_Arming_Copter::gcs_failsafe_check).
    "Arming denied: failsafe active": "PreArm: GCS failsafe on",
    "Arming denied: below ground": "PreArm: Below ground",
    "Disarming denied: not landed": "Disarm: Vehicle not landed",
    # ArduCopter/events.cpp failsafe_gcs_on_event / failsafe_gcs_off_event.
    "Data link lost": "GCS Failsafe",
    "Data link regained": "GCS Failsafe Cleared",
}
#: Core texts that begin so are PX4's failsafe announcements: ArduCopter's mode change
#: (shown by the heartbeat) is its announcement.
SILENT_PREFIXES = ("Mode ", "Failsafe: ")


def climb_rate_demand_m_s(thrust: float, speed_up_m_s: float, speed_down_m_s: float) -> float:
    """ArduCopter's SET_ATTITUDE_TARGET thrust as a climb rate (contract §10,
    ModeGuided): 0.5 holds altitude, 1 climbs at WPNAV_SPEED_UP, 0 descends at
    WPNAV_SPEED_DN, linear either side; m/s, up positive."""
    if thrust >= 0.5:
        return (thrust - 0.5) * 2.0 * speed_up_m_s
    return (thrust - 0.5) * 2.0 * speed_down_m_s


def port_of(link: str) -> int:
    """The ArduPilot serial port a link stands for: ``serialN`` is SERIALn (tcp 5760,
    5762, 5763); the UDP GCS link is SERIAL0's, as MAVProxy forwards SITL's SERIAL0."""
    if link.startswith("serial") and link[6:].isdigit():
        return int(link[6:])
    return 0


class ArduCopterFace(AutopilotFace):
    """ArduCopter's MAVLink face: mode table and policies over the vehicle core."""

    name = "ardupilot"
    watches_offboard_loss = False

    def __init__(self, vehicle: Vehicle) -> None:
        super().__init__(vehicle)
        self.copter_mode: CopterMode = BOOT_MODE
        self._choosing = False
        """The face itself is changing the core's behaviour (the mode shown stays)."""
        self._attitude_at_s = -math.inf
        self._velocity_at_s = -math.inf
        self._leveled = True
        """The last attitude target timed out and was replaced by level, climb 0."""
        self._interval_hz: dict[tuple[str | None, int], float] = {}
        """SET_MESSAGE_INTERVAL rates clients asked for, per (link, message): an SRn_
        group change never slows such a message below them on that link."""

    # ==== set-up ==================================================================

    def mission_rules(self) -> tuple[MissionRules, ExecutionRules]:
        """ArduCopter's mission rules (home at 0, no inserted takeoff, disarm at the end
        on the ground; docs/missions.md), switched on with the flavour."""
        return ARDUCOPTER_RULES, ARDUCOPTER_EXECUTION

    def parameter_table(self) -> ArduPilotParameters:
        table = ArduPilotParameters(ardupilot_parameter_specs(self.v.config))
        table.observe(self._on_param_changed)
        return table

    def start(self) -> None:
        """After the core is built: boot mode and stream rates as the table says."""
        v = self.v
        v.mode = BEHAVIOURS[BOOT_MODE]
        for group in STREAM_GROUPS:
            self._apply_stream_group(group)

    def handlers(self) -> dict[str, Callable[[MavlinkMessage, str], None]]:
        return {"REQUEST_DATA_STREAM": self.on_request_data_stream}

    # ==== what clients see ========================================================

    def heartbeat(self) -> MavlinkMessage:
        """HEARTBEAT as GCS_MAVLINK_Copter::base_mode encodes it: stabilise and manual
        input always, guided while the position controller runs, armed, custom mode."""
        v = self.v
        base = heartbeat_base_mode(self.copter_mode, armed=v.armed)
        if not v.armed:
            status = M.MAV_STATE_STANDBY
        elif v.failsafe:
            status = M.MAV_STATE_CRITICAL
        else:
            status = M.MAV_STATE_ACTIVE
        return M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                           base, int(self.copter_mode), status, 3)  # fmt: skip

    def version(self) -> tuple[int, int]:
        return CAPABILITIES, FLIGHT_SW_VERSION

    def rtl_loiter_s(self) -> float:
        """RTL_LOIT_TIME (ms): ArduCopter's RTL hovers above home before FinalDescent."""
        return self.v.params["RTL_LOIT_TIME"] / 1000.0

    def reword(self, text: str) -> str | None:
        if text.startswith(SILENT_PREFIXES):
            return None  # "Mode X not available" (the face words refusals), PX4 failsafes
        return REWORDS.get(text, text)

    # ==== modes ===================================================================

    def request_mode(self, number: int) -> int:
        """A client asks for ArduCopter mode ``number``: MAV_RESULT (Copter::set_mode)."""
        v = self.v
        mode = mode_from_number(number)
        if mode is None or mode not in BEHAVIOURS:
            v.statustext(SEV_WARNING, "No such mode" if mode is None
                         else f"Mode change to {mode.name} failed: not emulated")  # fmt: skip
            return M.MAV_RESULT_FAILED
        if mode is C.AUTO:
            return self._enter_auto()
        self.enter(mode)
        return M.MAV_RESULT_ACCEPTED

    def _enter_auto(self) -> int:
        """AUTO: the core's mission behaviour, with its checks (a mission, a flyable
        first item); starts flying at once when armed (ModeAuto::init)."""
        v = self.v
        if BEHAVIOURS[C.AUTO] not in SUPPORTED_MODES:
            v.statustext(SEV_WARNING, "Mode change to AUTO failed: init failed")
            return M.MAV_RESULT_FAILED
        previous = self.copter_mode
        self.copter_mode = C.AUTO
        self._choosing = True
        try:
            result = v.commander.request_mode(modes.AUTO_MISSION)
        finally:
            self._choosing = False
        if result != M.MAV_RESULT_ACCEPTED:
            self.copter_mode = previous
            return M.MAV_RESULT_FAILED
        return M.MAV_RESULT_ACCEPTED

    def enter(self, mode: CopterMode) -> None:
        """Switch to ``mode``: its behaviour from where the vehicle is."""
        v = self.v
        self.copter_mode = mode
        if mode is C.GUIDED_NOGPS:
            self._level()
        self._choose(BEHAVIOURS[mode])
        v.failsafe = False

    def _choose(self, behaviour: modes.Px4Mode) -> None:
        self._choosing = True
        try:
            self.v.commander.set_mode(behaviour, announce=True)
        finally:
            self._choosing = False

    def mode_changed(self, previous: modes.Px4Mode, mode: modes.Px4Mode) -> str | None:
        """The core changed behaviour: ArduCopter's mode follows unless the face chose it
        or the mode shown covers it (GUIDED's takeoff and targets); nothing announced."""
        if not self._choosing and mode not in COVERS.get(self.copter_mode, ()):
            if BEHAVIOURS.get(self.copter_mode) is not mode:
                self.copter_mode = SHOWN_AS.get(mode, C.BRAKE)
        return None

    # ==== commands ================================================================

    def on_set_mode(self, msg: MavlinkMessage, link: str) -> bool:
        """SET_MODE: ArduPilot ACKs it with a COMMAND_ACK whose ``command`` is the
        message id, 11 (GCS_MAVLINK::handle_set_mode)."""
        v = self.v
        if msg.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            result = self.request_mode(int(msg.custom_mode))
        else:
            result = M.MAV_RESULT_FAILED
        v.emit(M.MAVLink_command_ack_message(M.MAVLINK_MSG_ID_SET_MODE, result, 0, 0,
                                             msg.get_srcSystem(), msg.get_srcComponent()),
               link)  # fmt: skip
        return True

    def execute(self, cmd: Command) -> tuple[int, list[MavlinkMessage]] | None:
        c, p = cmd.command, cmd.params
        if c == M.MAV_CMD_MISSION_START:
            # ArduCopter: AUTO and the mission from its current item; a first/last item
            # (p1, p2) it does not take, and it does not arm (GCS_Mavlink.cpp).
            if _finite(p[0]) != 0.0 or _finite(p[1]) != 0.0:
                return M.MAV_RESULT_DENIED, []
            return self.request_mode(C.AUTO), []
        if c == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            self._note_interval(cmd.link, int(_finite(p[0])), _finite(p[1]))
            return None  # the core sets the rate
        if c == M.MAV_CMD_DO_SET_MODE:
            wanted = Flavour.ARDUPILOT.mode_from_set_mode(p[0], p[1])
            if wanted is None:  # no custom-mode flag, NaN, or a number ArduCopter lacks
                v = self.v
                v.statustext(SEV_WARNING, "No such mode")
                return M.MAV_RESULT_FAILED, []
            return self.request_mode(wanted.custom_mode), []
        if c == M.MAV_CMD_COMPONENT_ARM_DISARM and _finite(p[0]) >= 0.5:
            return self._arm(force=abs(_finite(p[1]) - FORCE_MAGIC[1]) < 0.5), []
        if c == M.MAV_CMD_NAV_TAKEOFF:
            return self._takeoff(_finite(p[6])), []
        if c == M.MAV_CMD_NAV_LAND:
            return self.request_mode(C.LAND), []
        if c == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return self.request_mode(C.RTL), []
        return None

    def _arm(self, force: bool) -> int:
        """ArduCopter's arming: the mode must allow it (even with ARMING_CHECK 0), then
        the pre-arm checks unless ARMING_CHECK is 0; 2989 in param2 forces (MAVProxy
        ``arm throttle force``). Refusals are MAV_RESULT_FAILED."""
        v = self.v
        if v.armed:
            return M.MAV_RESULT_ACCEPTED
        if not force:
            reason = None
            if self.copter_mode in NOT_ARMABLE:
                reason = "Arm: Mode not armable"
            elif int(v.params["ARMING_CHECK"]) != 0:
                core = v.commander.prearm_failure()
                reason = None if core is None else REWORDS.get(core, core)
            if reason is not None:
                v.statustext(SEV_CRITICAL, reason)
                return M.MAV_RESULT_FAILED
        v.commander.arm(force=True)
        return M.MAV_RESULT_ACCEPTED

    def _takeoff(self, altitude_m: float) -> int:
        """NAV_TAKEOFF: GUIDED only (here), armed and on the ground, to param7 metres
        above home (Mode::do_user_takeoff); MAV_RESULT_FAILED otherwise."""
        v = self.v
        if self.copter_mode is not C.GUIDED or not v.armed or not v.landed:
            return M.MAV_RESULT_FAILED
        if not altitude_m > 0.0:
            return M.MAV_RESULT_FAILED
        self._choosing = True
        try:
            v.commander.takeoff(altitude_m)
        finally:
            self._choosing = False
        return M.MAV_RESULT_ACCEPTED

    # ==== GUIDED targets ==========================================================

    def take_setpoint(self, kind: str, setpoint: AttitudeSetpoint | PositionSetpoint) -> bool:
        """Targets count only in GUIDED (positions, velocities, attitudes) and
        GUIDED_NOGPS (attitudes), as ``Mode::in_guided_mode`` (contract §10)."""
        v = self.v
        mode = self.copter_mode
        if mode not in GUIDED_MODES or not v.armed:
            return True  # ignored, as ArduCopter ignores them
        if isinstance(setpoint, PositionSetpoint):
            if mode is not C.GUIDED:
                return True
            if setpoint.position_m is None:
                self._velocity_at_s = v.now_s
            v.navigator.offboard_climb_rate_m_s = None
            v.navigator.take_setpoint(kind, setpoint)
            self._choose(modes.OFFBOARD)
            return True
        rates = setpoint.rates_rad_s
        if any(r is None for r in rates) and not all(r is None for r in rates):
            v.counters["bad_setpoint"] += 1  # some rates but not all: ArduCopter rejects
            return True
        if setpoint.thrust_fraction is None:
            # THROTTLE_IGNORE: ArduCopter re-initialises the mode (hold / level).
            self.enter(mode)
            return True
        nav = v.navigator
        if int(v.params["GUID_OPTIONS"]) & GUID_OPTIONS_THRUST_AS_THRUST:
            nav.offboard_climb_rate_m_s = None
        else:
            nav.offboard_climb_rate_m_s = climb_rate_demand_m_s(
                setpoint.thrust_fraction, v.params["WPNAV_SPEED_UP"] / 100.0,
                v.params["WPNAV_SPEED_DN"] / 100.0)  # fmt: skip
        nav.take_setpoint(kind, setpoint)
        self._attitude_at_s = v.now_s
        self._leveled = False
        if v.mode is not modes.OFFBOARD:
            self._choose(modes.OFFBOARD)
        return True

    def _level(self) -> None:
        """Level, heading held, altitude held: GUIDED_NOGPS's start and what a timed-out
        attitude target becomes (ModeGuided::angle_control_run)."""
        nav = self.v.navigator
        psi = float(self.v.estimate[PSI])
        nav.take_setpoint("attitude", AttitudeSetpoint((0.0, 0.0, psi), (None, None, None),
                                                       None))  # fmt: skip
        nav.offboard_climb_rate_m_s = 0.0
        self._leveled = True

    def check_timers(self) -> None:
        """GUID_TIMEOUT: an attitude target levels and holds altitude, a velocity target
        stops and holds position (contract §10)."""
        v = self.v
        if self.copter_mode not in GUIDED_MODES or v.mode is not modes.OFFBOARD:
            return
        timeout = v.params["GUID_TIMEOUT"]
        nav = v.navigator
        if nav.offboard_kind == "attitude":
            if not self._leveled and v.now_s - self._attitude_at_s > timeout:
                self._level()
        elif (nav.offboard_position is not None and nav.offboard_position.position_m is None
              and v.now_s - self._velocity_at_s > timeout):  # fmt: skip
            self._choose(modes.AUTO_LOITER)

    # ==== streams =================================================================

    def on_request_data_stream(self, msg: MavlinkMessage, link: str) -> None:
        """REQUEST_DATA_STREAM, as MAVProxy sends it (MAV_DATA_STREAM_ALL at its
        streamrate): sets this link's SRn_ rates; start_stop 0 stops the stream."""
        v = self.v
        if not v.targets_us(msg.target_system, msg.target_component):
            return
        rate = min(MAX_STREAM_HZ, int(msg.req_message_rate)) if msg.start_stop else 0
        if msg.req_stream_id == M.MAV_DATA_STREAM_ALL:
            groups = list(STREAM_GROUPS)
        else:
            group = DATA_STREAM_GROUPS.get(msg.req_stream_id)
            groups = [] if group is None else [group]
        port = port_of(link)
        for group in groups:
            v.params.set(stream_param(port, group), rate)

    def _note_interval(self, link: str, msg_id: int, interval_us: float) -> None:
        """A SET_MESSAGE_INTERVAL on ``link``: > 0 a rate, -1 off, 0 back to the SRn_ rate."""
        key = (link if link in self.v.streams.links else None, msg_id)
        if interval_us > 0.0:
            self._interval_hz[key] = 1e6 / interval_us
        else:
            self._interval_hz.pop(key, None)

    def link_rates(self, link: str) -> Mapping[int, float]:
        """Every link starts from the core's table; ``links_named`` then sets the SRn_
        groups of the link's serial port (the messages outside them keep the table's)."""
        return DEFAULT_RATES_HZ

    def links_named(self) -> None:
        """Each link's schedule from its serial port's SRn_ rates."""
        for group in STREAM_GROUPS:
            self._apply_stream_group(group)

    def _on_param_changed(self, name: str, value: float) -> None:
        if name.startswith("SR") and "_" in name:
            group = name.split("_", 1)[1]
            if group in STREAM_GROUPS:
                self._apply_stream_group(group)

    def _apply_stream_group(self, group: str) -> None:
        """A group streams on each link at its serial port's SRn_ rate (``port_of``), as
        ArduPilot's GCS_MAVLINK instances do; a vehicle whose links are not named yet
        (one schedule for every link) at the fastest of them."""
        v = self.v
        for link, schedule in v.streams.schedules():
            if link is None:
                rate = max(v.params[stream_param(port, group)] for port in STREAM_PORTS)
            else:
                rate = v.params[stream_param(port_of(link), group)]
            for msg_id in STREAM_GROUPS[group]:
                schedule.set_rate_hz(msg_id, max(rate, self._interval_hz.get((link, msg_id), 0.0)),
                                     v.now_s)  # fmt: skip
        v.streams.changed()


def _finite(value: float) -> float:
    """An ArduPilot client's unused parameter is 0; a NaN from a PX4-minded one too."""
    return value if math.isfinite(value) else 0.0
