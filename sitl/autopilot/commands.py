"""COMMAND_LONG, COMMAND_INT and SET_MODE: dispatch, retries and the COMMAND_ACK.

Every command gets exactly one ACK on the link it came from (contract §4); a repeat of a
state-changing command inside ``DUPLICATE_WINDOW_S`` is a client's retry and is ACKed
again, not run again (MAVSDK and QGC retry after 1-1.5 s without an ACK). What a command
does is the commander's, the streams' or the telemetry's; this room only routes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from quadlink.mavlink import px4_modes as modes
from quadlink.mavlink.codec import MavlinkMessage
from sitl.autopilot.config import (
    DUPLICATE_WINDOW_S,
    FORCE_MAGIC,
    MAV_CMD_LOCKSTEP_STEP,
    SEV_CRITICAL,
    SEV_INFO,
    SEV_WARNING,
    M,
)  # fmt: skip
from sitl.autopilot.world_vehicle import motor_failure_request

if TYPE_CHECKING:
    from sitl.autopilot.vehicle import Vehicle

#: A lockstep step command advances at most this much simulated time, s.
MAX_LOCKSTEP_STEP_S = 60.0


@dataclass(frozen=True, slots=True)
class Command:
    """A command as both COMMAND_LONG and COMMAND_INT carry it (COMMAND_INT's x/y in
    degrees, as COMMAND_LONG's param5/6)."""

    command: int
    params: tuple[float, float, float, float, float, float, float]
    source: tuple[int, int]
    link: str


class CommandHandler:
    """Routes each command to the room that runs it and answers it."""

    _STATEFUL_COMMANDS = frozenset((
        M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_CMD_DO_SET_MODE, M.MAV_CMD_NAV_TAKEOFF,
        M.MAV_CMD_NAV_LAND, M.MAV_CMD_NAV_RETURN_TO_LAUNCH, M.MAV_CMD_MISSION_START,
    ))  # fmt: skip

    def __init__(self, vehicle: Vehicle) -> None:
        self.v = vehicle
        self._last_command: tuple[tuple[object, ...], float] | None = None
        """(key, time) of the last accepted state-changing command, for retry detection."""

    def forget_last(self) -> None:
        """Anything that changes the state on its own (a failsafe, a completed takeoff)
        makes a repeat of the last command a new request."""
        self._last_command = None

    # ==== intake ==================================================================

    def on_command_long(self, msg: MavlinkMessage, link: str) -> None:
        if not self.v.targets_us(msg.target_system, msg.target_component):
            return
        params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6,
                  msg.param7)  # fmt: skip
        self.handle(Command(msg.command, params, (msg.get_srcSystem(), msg.get_srcComponent()),
                            link))  # fmt: skip

    def on_command_int(self, msg: MavlinkMessage, link: str) -> None:
        if not self.v.targets_us(msg.target_system, msg.target_component):
            return
        params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.x / 1e7, msg.y / 1e7,
                  msg.z)  # fmt: skip
        self.handle(Command(msg.command, params, (msg.get_srcSystem(), msg.get_srcComponent()),
                            link))  # fmt: skip

    def on_set_mode(self, msg: MavlinkMessage, link: str) -> None:
        if not self.v.targets_us(msg.target_system):
            return
        if self.v.face.on_set_mode(msg, link):
            return
        # PX4 turns SET_MODE into a DO_SET_MODE command and ACKs it as one (contract §4).
        main, sub = modes.decode_custom_mode(msg.custom_mode)
        params = (float(msg.base_mode), float(main), float(sub), 0.0, 0.0, 0.0, 0.0)
        source = (msg.get_srcSystem(), msg.get_srcComponent())
        self.handle(Command(M.MAV_CMD_DO_SET_MODE, params, source, link))

    def ack(self, cmd: Command, result: int) -> None:
        self.v.emit(M.MAVLink_command_ack_message(cmd.command, result, 0, 0, *cmd.source),
                    cmd.link)  # fmt: skip

    def handle(self, cmd: Command) -> None:
        """Run (or recognise as a retry) and ACK one command."""
        v = self.v
        key = None
        if cmd.command in self._STATEFUL_COMMANDS:
            key = (cmd.source, cmd.command,
                   tuple("nan" if math.isnan(p) else p for p in cmd.params))  # fmt: skip
            last = self._last_command
            if last is not None and last[0] == key and v.now_s - last[1] <= DUPLICATE_WINDOW_S:
                self.ack(cmd, M.MAV_RESULT_ACCEPTED)  # a retry: same answer, not run again
                return
        if cmd.command == MAV_CMD_LOCKSTEP_STEP:
            self._lockstep_step(cmd)
            return
        result, after = self.execute(cmd)
        self.ack(cmd, result)
        for message in after:
            v.emit(message, cmd.link)
        if key is not None:
            # Only the last accepted state change can be retried; anything else since
            # (another command, a failsafe) makes a repeat a new request.
            self._last_command = (key, v.now_s) if result == M.MAV_RESULT_ACCEPTED else None

    # ==== execution ===============================================================

    def execute(self, cmd: Command) -> tuple[int, list[MavlinkMessage]]:
        """Run a command: (MAV_RESULT, messages to send after the ACK)."""
        v = self.v
        flavoured = v.face.execute(cmd)
        if flavoured is not None:
            return flavoured
        commander = v.commander
        p = cmd.params
        c = cmd.command
        if c == M.MAV_CMD_COMPONENT_ARM_DISARM:
            force = any(abs(p[1] - magic) < 0.5 for magic in FORCE_MAGIC)
            if p[0] >= 0.5:
                return commander.arm(force), []
            return commander.disarm_request(force), []
        if c == M.MAV_CMD_DO_SET_MODE:
            if not (int(finite_or(p[0], 0)) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
                v.statustext(SEV_CRITICAL, "Only custom (PX4) modes are supported")
                return M.MAV_RESULT_DENIED, []
            mode = modes.find_mode(int(finite_or(p[1], 0)), int(finite_or(p[2], 0)))
            return commander.request_mode(mode), []
        if c == M.MAV_CMD_NAV_TAKEOFF:
            home_alt = v.config.home_alt_m
            rel = p[6] - home_alt if math.isfinite(p[6]) and p[6] > home_alt else None
            return commander.takeoff(rel), []
        if c == M.MAV_CMD_NAV_LAND:
            return commander.request_mode(modes.AUTO_LAND), []
        if c == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return commander.request_mode(modes.AUTO_RTL), []
        if c == M.MAV_CMD_MISSION_START:
            # p1 first item (-1 or NaN: the current one); PX4 ignores p2 (§6).
            first = int(p[0]) if math.isfinite(p[0]) and p[0] >= 0 else None
            return commander.mission_start(first), []
        if c == M.MAV_CMD_DO_SET_MISSION_CURRENT:
            result, out = v.missions.set_current(p[0], p[1], v.now_s, v.position_ned())
            return result, [message for message, _ in out]
        if c == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            msg_id = int(finite_or(p[0], -1))
            ok = msg_id >= 0 and v.streams.set_interval_us(msg_id, finite_or(p[1], 0), v.now_s,
                                                           cmd.link)  # this link's stream
            return (M.MAV_RESULT_ACCEPTED if ok else M.MAV_RESULT_FAILED), []
        if c == M.MAV_CMD_GET_MESSAGE_INTERVAL:
            msg_id = int(finite_or(p[0], -1))
            if msg_id not in v.streams.streamable:
                return M.MAV_RESULT_FAILED, []
            return M.MAV_RESULT_ACCEPTED, [M.MAVLink_message_interval_message(
                msg_id, v.streams.interval_us(msg_id, cmd.link))]  # fmt: skip
        if c == M.MAV_CMD_REQUEST_MESSAGE:
            builder = v.telemetry.requestable().get(int(finite_or(p[0], -1)))
            if builder is None:
                return M.MAV_RESULT_UNSUPPORTED, []
            return M.MAV_RESULT_ACCEPTED, [builder()]
        if c == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            return M.MAV_RESULT_ACCEPTED, [v.telemetry.autopilot_version()]
        if c == M.MAV_CMD_GET_HOME_POSITION:
            return M.MAV_RESULT_ACCEPTED, [v.telemetry.home_position()]
        if c == M.MAV_CMD_INJECT_FAILURE:
            return self._inject_failure(p), []
        if c == M.MAV_CMD_RUN_PREARM_CHECKS:
            reason = commander.prearm_failure()
            v.statustext(SEV_INFO if reason is None else SEV_CRITICAL,
                         reason or "Preflight checks passed")  # fmt: skip
            return M.MAV_RESULT_ACCEPTED, []
        return M.MAV_RESULT_UNSUPPORTED, []

    def _inject_failure(self, p: tuple[float, ...]) -> int:
        """MAV_CMD_INJECT_FAILURE as PX4: only with SYS_FAILURE_EN = 1; motors OFF/OK act
        through the world's motor-fault mechanism (the controllers are not told)."""
        v = self.v
        if int(v.params["SYS_FAILURE_EN"]) != 1:
            v.statustext(SEV_CRITICAL, "Failure injection disabled (SYS_FAILURE_EN)")
            return M.MAV_RESULT_DENIED
        result, rotors, scale = motor_failure_request(p[0], p[1], p[2])
        if result != M.MAV_RESULT_ACCEPTED:
            return result
        v.world.set_motor_scale(rotors, scale)
        which = "all motors" if len(rotors) > 1 else f"motor {rotors[0] + 1}"
        v.statustext(SEV_WARNING, f"Failure injected: {which} {'off' if scale == 0 else 'ok'}")
        return M.MAV_RESULT_ACCEPTED

    def _lockstep_step(self, cmd: Command) -> None:
        v = self.v
        period = v.config.lockstep_period_s
        if period is None:
            v.statustext(SEV_WARNING, "Step command needs --lockstep")
            self.ack(cmd, M.MAV_RESULT_DENIED)
            return
        seconds = cmd.params[0]
        if not (math.isfinite(seconds) and seconds > 0.0):
            seconds = period
        # Advance now so the ACK follows the telemetry of the step it confirms.
        v.advance_to(v.now_s + min(seconds, MAX_LOCKSTEP_STEP_S))
        self.ack(cmd, M.MAV_RESULT_ACCEPTED)


def finite_or(value: float, default: float) -> float:
    return value if math.isfinite(value) else default
