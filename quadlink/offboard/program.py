"""The offboard program: connect, hand-shake as the vehicle's flavour expects, fly a
scenario, hand back.

This is the I/O shell around ``OffboardController`` and the sans-I/O client core
(``quadlink.mavlink.client``: heartbeats, commands with retries, parameters, modes): it
owns the MAVLink connection and the clock, nothing else. PX4: setpoints first, OFFBOARD,
arm, hand back in AUTO.LOITER (AUTO.LAND on the ground). ArduCopter: GUID_OPTIONS bit 3
set (thrust as thrust, restored at the end), GUIDED_NOGPS (GUIDED if refused), arm, hand
back in LOITER (LAND on the ground); the flavour comes from the heartbeat. The loop is
telemetry-driven: each fresh pair of ATTITUDE and LOCAL_POSITION_NED (requested at the
loop rate) yields one SET_ATTITUDE_TARGET, so the same code runs in real time and against
a lockstep vehicle, where every setpoint advances the simulation by one period and the
run is deterministic.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any, Literal

from quadlink.io.connection import LinkError
from quadlink.io.link import LinkBase, recv_all
from quadlink.links import Link
from quadlink.mavlink.ardupilot_modes import GUID_OPTIONS_THRUST_AS_THRUST
from quadlink.mavlink.client import (
    CLIENT_READ_TYPES,
    CLIENT_READS,
    DEFAULT_POLICY,
    Command,
    MavClient,
    ParamRequest,
    ParamValue,
    RetryPolicy,
)  # fmt: skip
from quadlink.mavlink.dialect import mavlink2
from quadlink.mavlink.flavours import Flavour
from quadlink.offboard.controller import Estimate, OffboardController, Setpoint, VehicleModel
from quadlink.offboard.errors import FlightError, ModeRefused
from quadlink.offboard.metrics import FlightLog
from quadlink.offboard.scenarios import Scenario

M = mavlink2
#: SET_ATTITUDE_TARGET type_mask: ignore the three body rates, use attitude and thrust.
IGNORE_BODY_RATES = (
    M.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
    | M.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
    | M.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE
)
#: The client core's one retry policy (MAVSDK's: 0.5 s per try, 3 retries).
COMMAND_TIMEOUT_S = DEFAULT_POLICY.timeout_s
COMMAND_RETRIES = DEFAULT_POLICY.retries
#: PX4 wants setpoints streaming before OFFBOARD is accepted (> 2 Hz; docs "Offboard
#: mode"); we stream this long first.
PRE_STREAM_S = 0.5
#: Vehicle seconds (three 1 Hz heartbeats) for a heartbeat to confirm an accepted ARM.
#: Vehicle time, not wall time: a lockstep vehicle may take any wall time to get there.
ARM_CONFIRM_S = 3.0
#: "On the ground" for ending a landing scenario without a landed state from the vehicle:
#: within the paper's fixed settling band (0.01 m) and still.
GROUND_ALTITUDE_M = 0.01
GROUND_SPEED_M_S = 0.1
#: Against a lockstep vehicle, poll the socket this long for the step's telemetry before
#: sleeping: the answer comes within a fraction of a millisecond, and waking a sleeping
#: CPU (a virtual machine's above all) costs more than that. Bounded, so a stalled
#: vehicle costs one core for at most this long per wait.
LOCKSTEP_BUSY_WAIT_S = 0.002
#: While the link is lost, wait this long for telemetry between setpoints resent: 20 Hz,
#: well above the 2 Hz PX4 needs to count the stream as alive (docs "Offboard mode").
LOST_POLL_S = 0.05
#: Tries to enter OFFBOARD when the vehicle refuses it (a stale setpoint at its end).
OFFBOARD_ENTRY_TRIES = 3
#: Least wall time between two attempts to switch back to OFFBOARD after a failsafe.
REENTRY_INTERVAL_S = 1.0
#: A failsafe first seen within this long (wall) of a telemetry gap of ours is taken as
#: caused by it: three 1 Hz heartbeats and a margin for the one that shows it.
FAILSAFE_AFTER_GAP_S = 5.0
#: A telemetry gap this long (wall) counts for that even below ``link_timeout_s``: against
#: a sped-up vehicle a short gap here is a long one in simulated time (COM_OF_LOSS_T).
GAP_S = 0.2
#: quadlink's SITL advertises lockstep and its period (µs, 0: free-running) in this
#: read-only vendor parameter (docs/sitl.md); a vehicle without it (a real PX4) is
#: flown free-running, as before.
LOCKSTEP_PARAM = "QL_LOCKSTEP_US"
#: Setpoint rate against a free-running vehicle when none is given.
DEFAULT_RATE_HZ = 100.0
#: The messages ``_apply`` reads (the client core reads its own, ``CLIENT_READS``): a
#: link may leave the rest of a step's telemetry undecoded.
PROGRAM_READS = frozenset({
    M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, M.MAVLINK_MSG_ID_HEARTBEAT,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, M.MAVLINK_MSG_ID_TIMESYNC, M.MAVLINK_MSG_ID_STATUSTEXT,
})  # fmt: skip
#: Of those, the ones read for their numbers alone (``Telemetry.attitude``/``position``:
#: fields and sender, every step): a link may hand them over as light tuples.
TELEMETRY_READS = frozenset({M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED})


@dataclass(frozen=True, slots=True)
class ProgramConfig:
    scenario: Scenario
    rate_hz: float = 0.0
    """Setpoint (and requested telemetry) rate, Hz; 0: the vehicle's lockstep rate
    (1 / QL_LOCKSTEP_US) if it advertises one, else DEFAULT_RATE_HZ (set by ``connect()``)."""
    duration_s: float | None = None
    """Scenario seconds to fly (None: the scenario's own duration)."""
    lockstep: bool | None = None
    """The vehicle runs in lockstep: no wall-clock pacing, and no end-to-end latency.
    None: ask the vehicle (QL_LOCKSTEP_US); concrete after ``connect()``."""
    heartbeat_timeout_s: float = 10.0
    vehicle: VehicleModel | None = None
    """None: ask the vehicle (QL_THR_MAX_N, QL_MASS_KG) and fall back to quadlink's SITL."""
    z_start: Literal["feedforward", "bumpless"] = "feedforward"
    controller: Literal["hosmc", "pid"] = "hosmc"
    """The altitude loop: the paper's super-twisting 'hosmc' or PX4's vertical 'pid'."""
    target_system: int | None = None
    command_policy: RetryPolicy = DEFAULT_POLICY
    """Tries and timeout of each command and parameter request (MAVSDK's by default)."""
    link_timeout_s: float = 0.5
    """Wall seconds without telemetry after which the link counts as lost and is reported:
    half PX4's default COM_OF_LOSS_T (1 s), so we know before the vehicle acts."""
    recover_s: float = 30.0
    """How long a lost link (or the failsafe it caused) may last before we give up; while
    it lasts, setpoints keep streaming and, once the vehicle answers again from its
    failsafe, we switch it back to OFFBOARD. 0: stop at the first loss."""


@dataclass(slots=True)
class Telemetry:
    """The latest of each message the loop needs, with when it arrived (program clock, s)."""

    attitude: Any = None
    position: Any = None
    heartbeat: Any = None
    landed_state: int = M.MAV_LANDED_STATE_UNDEFINED
    arrived_s: float = 0.0
    timesync_offset_ns: float | None = None
    """vehicle clock - our clock at the shortest TIMESYNC round trip yet."""
    timesync_rtt_ns: float = math.inf
    flavour: Flavour = Flavour.PX4
    """Whose mode numbers the heartbeat carries (set from it by ``connect``)."""
    _mode_of: tuple[Any, Flavour | None, str] = (None, None, "?")
    """(heartbeat, flavour, its mode's name): the loop asks every step, a heartbeat
    comes once a second."""

    @property
    def armed(self) -> bool:
        hb = self.heartbeat
        return bool(hb is not None and hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def mode(self) -> str:
        hb, flavour = self.heartbeat, self.flavour
        seen_hb, seen_flavour, name = self._mode_of
        if hb is seen_hb and flavour is seen_flavour:
            return name
        mode = None if hb is None else flavour.decode_mode(hb.base_mode, hb.custom_mode)
        name = "?" if mode is None else mode.name
        self._mode_of = (hb, flavour, name)
        return name

    def estimate(self) -> Estimate:
        p, a = self.position, self.attitude
        return Estimate(p.x, p.y, p.z, p.vx, p.vy, p.vz, a.roll, a.pitch, a.yaw)

    @property
    def stamp_ms(self) -> int:
        """Vehicle time of the estimate: the newer of its two messages."""
        return max(self.attitude.time_boot_ms, self.position.time_boot_ms)


class OffboardProgram:
    """Flies one scenario on one vehicle over one connection."""

    def __init__(
        self,
        conn: Link,
        config: ProgramConfig,
        *,
        log: Callable[[str], None] = lambda line: print(line, file=sys.stderr),
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.conn = conn
        self.clock = clock
        """Seconds on the program's clock: every timeout, loss rule and retry reads it.
        The wall clock by default; an in-process test rig passes simulated time, so the
        same rules are judged deterministically whatever the host is doing."""
        self.config = config
        self.say = log
        self.tm = Telemetry()
        self.controller: OffboardController | None = None
        self.flight = FlightLog()
        self._last_setpoint: Setpoint | None = None
        self._in_offboard = False
        self._keepalive_wall_s = 0.0
        self._keepalive_stamp_ms = -1
        self._extra_setpoints = False
        """A lockstep setpoint was sent without a step's reply to answer (a resend after
        a silence): two replies may be in flight, so the loop reads everything waiting
        again (``pump`` draining), and takes the newest, as before lockstep read one
        datagram a step."""
        self._start_ms = 0
        self._lost_since: float | None = None
        """Program-clock time the current link loss began, None while the link is up."""
        self._loss_seen_s = -math.inf
        """When our last telemetry gap ended (or now, while one lasts): a failsafe soon
        after it is ours."""
        self._failsafe_since: float | None = None
        self._next_reentry_s = 0.0
        self.client = MavClient(own_system=conn.mav.srcSystem, system_id=config.target_system,
                                policy=config.command_policy)  # fmt: skip
        """Commands, retries, parameters and modes; fed every message ``pump`` reads."""
        self.flavour = Flavour.PX4
        self._offboard_mode = self.flavour.offboard_mode.name
        """The mode the scenario is flown in (ArduCopter: GUIDED_NOGPS, or GUIDED)."""
        self._restore_guid_options: ParamValue | None = None
        """ArduCopter's GUID_OPTIONS before we set thrust-as-thrust: put back at the end."""
        self.link_losses: list[dict[str, float]] = []
        """Each loss: scenario time it began and wall seconds it lasted."""
        self.offboard_reentries = 0
        if config.lockstep:
            conn.busy_wait_s = LOCKSTEP_BUSY_WAIT_S
        self._send_fields: Callable[..., None] = (
            conn.send_fields if isinstance(conn, LinkBase)
            else lambda cls, *values: conn.send(cls(*values)))  # fmt: skip
        """``send(cls(*values))``; a real link frames the values without the object."""
        if isinstance(conn, LinkBase):
            conn.read_only(PROGRAM_READS | CLIENT_READS)  # the rest is left undecoded
            conn.read_light(TELEMETRY_READS)  # numbers only: no message objects
        self._recv_batch: Callable[[float], list[Any]] = (
            conn.recv_batch if isinstance(conn, LinkBase) else self._recv_batch_of(conn))
        """``conn.recv_batch``; a bare ``Link`` (a test double) drained with ``recv``."""

    @staticmethod
    def _recv_batch_of(conn: Link) -> Callable[[float], list[Any]]:
        return lambda timeout_s: recv_all(conn, timeout_s)

    # --- receiving ---------------------------------------------------------------

    def pump(self, timeout_s: float, *, drain: bool = True) -> bool:
        """Read everything waiting (up to ``timeout_s`` for the first); True if any.
        ``drain=False``: only the first batch (a datagram link: one datagram), for a
        lockstep step, whose telemetry comes in one datagram: the rest, if any, is read
        by the next call, and the step's read is one system call."""
        recv_batch = self._recv_batch
        batch = recv_batch(timeout_s)
        if not batch:
            return False
        apply = self._apply
        while batch:
            now = self.clock()
            for msg in batch:
                apply(msg, now)
            if not drain:
                break
            batch = recv_batch(0.0)
        return True

    def _apply(self, msg: Any, now: float) -> None:
        kind = msg.get_type()
        if kind in CLIENT_READ_TYPES:  # the core ignores the rest
            self.client.on_message(msg, now)
        if msg.get_srcSystem() != self.conn.target_system:
            return
        tm = self.tm
        if kind == "ATTITUDE":
            tm.attitude, tm.arrived_s = msg, now
        elif kind == "LOCAL_POSITION_NED":
            tm.position, tm.arrived_s = msg, now
        elif kind == "HEARTBEAT" and msg.get_srcComponent() == M.MAV_COMP_ID_AUTOPILOT1:
            tm.heartbeat = msg
        elif kind == "EXTENDED_SYS_STATE":
            tm.landed_state = msg.landed_state
        elif kind == "TIMESYNC" and msg.tc1 != 0:
            ours = int(self.clock() * 1e9)
            rtt = ours - msg.ts1
            if 0 < rtt <= tm.timesync_rtt_ns:  # NTP's rule: the shortest trip is truest
                tm.timesync_rtt_ns = rtt
                tm.timesync_offset_ns = msg.tc1 - (msg.ts1 + rtt / 2)
        elif kind == "STATUSTEXT":
            self.say(f"vehicle: {msg.text}")

    # --- commands ----------------------------------------------------------------

    def _run(self, item: Command | ParamRequest, keep_streaming: bool) -> None:
        """Drive one conversation of the client core to its end: send what it asks
        (first try and retries), keep the setpoints flowing, read the answers."""
        while True:
            for msg in self.client.poll(self.clock()):
                self.conn.send(msg)
            if item.done:
                return
            if keep_streaming:
                self._keep_alive()
            self.pump(0.02)

    def command(self, command: int, *params: float, keep_streaming: bool = False) -> int:
        """COMMAND_LONG with the core's retries; the ACK result (FlightError if none)."""
        return self._result(self.client.command(command, *params), keep_streaming)

    def _result(self, cmd: Command, keep_streaming: bool) -> int:
        self._run(cmd, keep_streaming)
        if cmd.result is None:
            raise FlightError(f"no COMMAND_ACK for {cmd.label} after {cmd.tries} tries")
        return cmd.result

    def set_mode(self, mode: str, *, keep_streaming: bool = False) -> None:
        """DO_SET_MODE to a mode of the vehicle's flavour, confirmed by the ACK and then
        the heartbeat."""
        result = self._result(self.client.set_mode(mode), keep_streaming)
        if result != M.MAV_RESULT_ACCEPTED:
            raise ModeRefused(f"vehicle refused mode {mode} (result {result})")
        self._await(lambda: self.tm.mode == mode, f"mode {mode}", keep_streaming)

    def arm(self) -> None:
        """Arm, confirmed by the ACK (as MAVSDK's action.arm); the heartbeat that shows
        it is checked by the flight loop, which must not wait for it."""
        result = self._result(self.client.arm(), keep_streaming=True)
        if result != M.MAV_RESULT_ACCEPTED:
            raise FlightError(f"vehicle refused to arm (result {result})")

    def _await(self, condition: Callable[[], bool], what: str, keep_streaming: bool,
               timeout_s: float = 3.0) -> None:  # fmt: skip
        """Pump (and stream) until ``condition()``; FlightError after ``timeout_s`` (three
        heartbeats by default), or nothing when ``what`` is empty (a plain wait)."""
        deadline = self.clock() + timeout_s
        while self.clock() < deadline:
            if condition():
                return
            if keep_streaming:
                self._keep_alive()
            self.pump(0.02)
        if what:
            raise FlightError(f"vehicle acknowledged but never reported {what}")

    def request_interval(self, message_id: int, rate_hz: float) -> None:
        result = self._result(self.client.message_interval(message_id, rate_hz), False)
        if result != M.MAV_RESULT_ACCEPTED:
            self.say(f"warning: vehicle refused {rate_hz:g} Hz for message {message_id}")

    def read_param(self, name: str) -> float | None:
        """The parameter's value, or None if the vehicle has no such parameter (a
        PARAM_ERROR) or never answered the core's retried requests."""
        found = self._read_param(name)
        return None if found is None else found.value

    def _read_param(self, name: str) -> ParamValue | None:
        req = self.client.read_param(name)
        self._run(req, keep_streaming=False)
        return req.value if req.outcome == "done" else None

    def _set_param(self, name: str, value: float, param_type: int) -> None:
        req = self.client.set_param(name, value, param_type)
        self._run(req, keep_streaming=False)
        if req.outcome != "done":
            kept = f" (kept {req.value.value:g})" if req.value is not None else ""
            raise FlightError(f"vehicle did not take {name} = {value:g}: {req.outcome}{kept}")

    # --- setpoints ----------------------------------------------------------------

    def _send(self, sp: Setpoint, stamp_ms: int) -> None:
        conn = self.conn
        self._send_fields(M.MAVLink_set_attitude_target_message, stamp_ms, conn.target_system,
                          conn.target_component, IGNORE_BODY_RATES, sp.quaternion, 0.0, 0.0,
                          0.0, sp.thrust_norm)  # fmt: skip
        self._last_setpoint = sp

    def _keep_alive(self) -> None:
        """Resend the last setpoint at the loop rate, never faster. Against a lockstep
        vehicle every setpoint is a step, so resend only once the last step's telemetry
        is in (or after 0.2 s, for a lost datagram): a flood would queue seconds of stale
        setpoints in front of the real ones."""
        now = self.clock()
        stamp = self.tm.stamp_ms if self.tm.attitude and self.tm.position else -1
        if self.config.lockstep:
            if stamp <= self._keepalive_stamp_ms:
                if now - self._keepalive_wall_s < 0.2:
                    return
                if self._last_setpoint is not None:  # it may yet be answered
                    self._extra_setpoints = True  # one more in flight than awaited
        elif now - self._keepalive_wall_s < 1.0 / self.config.rate_hz:
            return
        self._keepalive_wall_s, self._keepalive_stamp_ms = now, stamp
        self._resend_setpoint()

    def _resend_setpoint(self) -> None:
        """Keep PX4's offboard watchdog fed while waiting (a held, level, hover setpoint)."""
        sp = self._last_setpoint
        if sp is None:
            model = self.controller.vehicle if self.controller else VehicleModel()
            thrust = model.hover_thrust_n if self.tm.position is not None and (
                -self.tm.position.z > GROUND_ALTITUDE_M) else 0.0  # fmt: skip
            sp = Setpoint(0.0, 0.0, self._yaw_now(), thrust, thrust / model.max_thrust_n, 0.0)
        self._send(sp, self.tm.attitude.time_boot_ms if self.tm.attitude else 0)

    def _yaw_now(self) -> float:
        return self.tm.attitude.yaw if self.tm.attitude is not None else 0.0

    # --- the flight ---------------------------------------------------------------

    def connect(self) -> None:
        hb = self.conn.wait_vehicle(self.config.heartbeat_timeout_s,
                                    system_id=self.config.target_system,
                                    clock=self.clock)  # fmt: skip
        self.client.system_id = self.conn.target_system
        self.client.on_message(hb, self.clock())
        self.flavour = self.tm.flavour = self.client.flavour_of()
        self._offboard_mode = self.flavour.offboard_mode.name
        self.tm.heartbeat = hb
        self.say(f"vehicle {self.conn.target_system} found ({self.flavour.value}): {self.tm.mode}")
        if self.conn.vehicle_signs and self.conn.signing is None:
            self.say("warning: the vehicle signs its messages and will refuse ours: "
                     "pass --signing-key")  # fmt: skip
        self._choose_timing()
        for message_id in (M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED):
            self.request_interval(message_id, self.config.rate_hz)
        self.request_interval(M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 10.0)
        model = self._vehicle_model()
        self.flight.max_thrust_n = model.max_thrust_n
        self.controller = OffboardController(
            model,
            z_start=self.config.z_start,
            sample_period_s=1.0 / self.config.rate_hz,
            controller=self.config.controller,
        )

    def _choose_timing(self) -> None:
        """Lockstep and rate from the vehicle's QL_LOCKSTEP_US unless the config fixes
        them: a lockstep vehicle is flown one setpoint per period, with no flags."""
        cfg = self.config
        period_us = 0.0  # not asked, not there (a real PX4), or free-running
        if cfg.lockstep is None or not cfg.rate_hz:
            # Retried as a command is: a lost answer must not turn lockstep into a stall.
            period_us = self.read_param(LOCKSTEP_PARAM) or 0.0
        step_rate = 1e6 / period_us if period_us > 0 else 0.0
        lockstep = cfg.lockstep if cfg.lockstep is not None else step_rate > 0
        rate = cfg.rate_hz or step_rate or DEFAULT_RATE_HZ
        if rate < step_rate * (1 - 1e-9):
            # Each setpoint waits for telemetry newer than the last; at a lower rate a
            # step brings none, and the loop would stall waiting for it.
            raise FlightError(f"rate {rate:g} Hz is below the vehicle's lockstep rate "
                              f"{step_rate:g} Hz ({LOCKSTEP_PARAM}={period_us:g}): "
                              "leave --rate out to follow it")  # fmt: skip
        if lockstep and cfg.lockstep is None:
            self.say(f"vehicle runs lockstep ({LOCKSTEP_PARAM}={period_us:g}): "
                     f"one setpoint per step at {rate:g} Hz")  # fmt: skip
        self.config = replace(cfg, lockstep=lockstep, rate_hz=rate)
        if lockstep:
            self.conn.busy_wait_s = LOCKSTEP_BUSY_WAIT_S

    def _vehicle_model(self) -> VehicleModel:
        if self.config.vehicle is not None:
            return self.config.vehicle
        max_thrust = self.read_param("QL_THR_MAX_N")
        mass = self.read_param("QL_MASS_KG")
        if max_thrust is None or mass is None:
            self.say("warning: vehicle has no QL_THR_MAX_N/QL_MASS_KG; assuming quadlink's SITL")
            return VehicleModel()
        return VehicleModel(mass_kg=mass, max_thrust_n=max_thrust)

    def fly(self) -> dict[str, Any]:
        """Arm, OFFBOARD (GUIDED_NOGPS), fly, hand back; returns the flight's figures."""
        assert self.controller is not None, "connect() first"
        self._wait_estimate(5.0)
        try:
            if self.flavour is Flavour.ARDUPILOT:
                self._thrust_as_thrust()
            self._pre_stream()
            # The mode first, then arm: the loop is in charge from the instant the motors
            # start (and a vehicle held at its initial state is released right under it).
            self._enter_offboard()
            if not self.tm.armed:
                self.arm()
            self.say(f"{self._offboard_mode}: flying {self.config.scenario.name}")
            self._loop()
        finally:
            self.hand_back()
        return {
            **self.flight.summary(lockstep=bool(self.config.lockstep)),
            "link": self.link_summary(),
        }

    def _wait_estimate(self, timeout_s: float) -> None:
        deadline = self.clock() + timeout_s
        while self.tm.attitude is None or self.tm.position is None:
            if self.clock() > deadline:
                if self.config.lockstep:
                    raise FlightError(f"lockstep vehicle answered {timeout_s:g} s of setpoints "
                                      "with no ATTITUDE/LOCAL_POSITION_NED")  # fmt: skip
                raise FlightError("vehicle sends no ATTITUDE/LOCAL_POSITION_NED (no position?)")
            if self.config.lockstep:
                self._keep_alive()
            self.pump(0.05)

    def _pre_stream(self) -> None:
        """Stream setpoints for PRE_STREAM_S of *vehicle* time, one per telemetry update,
        so a lockstep vehicle does not race ahead (and auto-disarm) while we warm up."""
        start_ms = self.tm.stamp_ms
        wall_deadline = self.clock() + 5.0
        while self.tm.stamp_ms - start_ms < PRE_STREAM_S * 1000.0:
            if self.clock() > wall_deadline:
                if self.config.lockstep:
                    raise FlightError("lockstep vehicle did not step while setpoints streamed "
                                      f"for 5 s (rate {self.config.rate_hz:g} Hz)")  # fmt: skip
                raise FlightError("vehicle time does not advance while setpoints stream")
            self._keep_alive()
            self.pump(1.0 / self.config.rate_hz)

    def _loop(self) -> None:
        cfg, ctrl, tm = self.config, self.controller, self.tm
        assert ctrl is not None
        duration = cfg.duration_s if cfg.duration_s is not None else cfg.scenario.duration_s
        start_ms = self._start_ms = tm.stamp_ms
        used_ms = -1
        used_att_ms = used_pos_ms = -1
        period_ms = 1000.0 / cfg.rate_hz
        wall_start, cpu_start = self.clock(), time.process_time()
        self._timesync()
        on_ground_since: float | None = None
        armed_seen = False
        nan_reported = False
        while True:
            att_ms, pos_ms = tm.attitude.time_boot_ms, tm.position.time_boot_ms
            # One setpoint per update: both messages newer than the ones last used.
            if att_ms <= used_att_ms or pos_ms <= used_pos_ms:
                got = self.pump(LOST_POLL_S if self._lost_since is not None else 0.2,
                                # A lockstep step's telemetry is one datagram.
                                drain=not cfg.lockstep or self._extra_setpoints)  # fmt: skip
                self._watch_link(start_ms)
                if self._lost_since is not None:
                    self._keep_alive()  # the vehicle has setpoints the instant it is back
                elif not got and cfg.lockstep:
                    self._extra_setpoints = True
                    self._resend_setpoint()  # a lost datagram must not stall lockstep
                continue
            stamp_ms = max(att_ms, pos_ms)  # tm.stamp_ms
            t_s = (stamp_ms - start_ms) / 1000.0
            if self._lost_since is not None:
                self._link_back(t_s)
            if t_s > duration:
                break
            armed = tm.armed
            armed_seen = armed_seen or armed
            if not armed_seen and t_s > ARM_CONFIRM_S:
                raise FlightError("vehicle acknowledged arming but never reported armed")
            if armed_seen and not armed:
                raise FlightError(f"vehicle disarmed at t = {t_s:.1f} s (in {tm.mode})")
            if tm.mode != self._offboard_mode:
                if armed and self._failsafe_of_ours(t_s):
                    self._reenter_offboard(t_s)
                    used_att_ms, used_pos_ms = tm.attitude.time_boot_ms, tm.position.time_boot_ms
                    continue
                raise FlightError(f"vehicle left OFFBOARD at t = {t_s:.1f} s (now {tm.mode}, "
                                  f"{'armed' if armed else 'disarmed'})")  # fmt: skip
            self._failsafe_since = None
            dt = (stamp_ms - used_ms) / 1000.0 if used_ms >= 0 else period_ms / 1000.0
            used_ms = stamp_ms
            used_att_ms, used_pos_ms = att_ms, pos_ms
            est = tm.estimate()
            if not est.is_finite():
                # A real autopilot sends NaN before its estimator converges: never turn
                # that into a setpoint; keep the last good one flowing and say so once.
                if not nan_reported:
                    self.say(f"warning: non-finite estimate at t = {t_s:.2f} s; holding")
                    nan_reported = True
                self._resend_setpoint()
                continue
            target = cfg.scenario.target(t_s)
            sp = ctrl.update(est, target, min(max(dt, 1e-4), 0.1))
            self._send(sp, used_ms)
            sent = self.clock()
            self.flight.record(t_s, est, target, sp, sent, tm.arrived_s, used_ms,
                               tm.timesync_offset_ns, tm.timesync_rtt_ns,
                               int(sent * 1e9))  # fmt: skip
            if target.land:
                near = tm.landed_state == M.MAV_LANDED_STATE_ON_GROUND or (
                    -est.down_m < GROUND_ALTITUDE_M and abs(est.v_down_m_s) < GROUND_SPEED_M_S
                )
                on_ground_since = (on_ground_since or t_s) if near else None
                if on_ground_since is not None and t_s - on_ground_since > 1.0 and \
                        t_s > 0.5 * duration:  # fmt: skip
                    self.say(f"on the ground at t = {t_s:.1f} s")
                    break
            if int(t_s) != int(t_s - dt):
                self._timesync()
        self.flight.wall_s = self.clock() - wall_start
        self.flight.cpu_s = time.process_time() - cpu_start

    # --- link loss and recovery ----------------------------------------------------------

    def _watch_link(self, start_ms: int) -> None:
        """Report a link that went silent for ``link_timeout_s``; give up after ``recover_s``.
        ``start_ms``: the vehicle time the scenario started (for the report)."""
        cfg, now = self.config, self.clock()
        silent_s = now - self.tm.arrived_s
        if silent_s > GAP_S:
            self._loss_seen_s = now
        if self._lost_since is None:
            if silent_s <= cfg.link_timeout_s:
                return
            t_s = (self.tm.stamp_ms - start_ms) / 1000.0
            if cfg.recover_s <= 0.0:
                raise FlightError(f"telemetry stopped for {cfg.link_timeout_s:g} s: link lost")
            self._lost_since = self.tm.arrived_s
            self.link_losses.append({"t_s": round(t_s, 3), "lost_s": math.nan})
            self.say(f"link lost at t = {t_s:.1f} s: no telemetry for {silent_s:.1f} s; "
                     f"streaming setpoints, recovering for up to {cfg.recover_s:g} s")  # fmt: skip
        if now - self._lost_since > cfg.recover_s:
            raise FlightError(f"link lost for {now - self._lost_since:.0f} s: giving up "
                              "(the vehicle's failsafe has it)")  # fmt: skip

    def _link_back(self, t_s: float) -> None:
        assert self._lost_since is not None
        now = self.clock()
        lost_s = now - self._lost_since
        self.link_losses[-1]["lost_s"] = round(lost_s, 3)
        self._lost_since = None
        self._loss_seen_s = now
        self.say(f"link back at t = {t_s:.1f} s after {lost_s:.1f} s without telemetry")

    def _failsafe_of_ours(self, t_s: float) -> bool:
        """The vehicle left OFFBOARD for a failsafe (heartbeat CRITICAL) after our link was
        lost, and the recovery window is still open: then we may take it back. A mode a
        pilot picked (not CRITICAL), or a failsafe with our link fine, stops us instead."""
        hb, now = self.tm.heartbeat, self.clock()
        if hb is None or hb.system_status != M.MAV_STATE_CRITICAL or self.config.recover_s <= 0:
            return False
        if self._failsafe_since is None:
            if self._lost_since is None and now - self._loss_seen_s > FAILSAFE_AFTER_GAP_S:
                return False  # our link was fine: someone else's failsafe (a GCS loss)
            self._failsafe_since = now
            self.say(f"vehicle in failsafe ({self.tm.mode}) at t = {t_s:.1f} s; "
                     "switching back to OFFBOARD")  # fmt: skip
        elif now - self._failsafe_since > self.config.recover_s:
            raise FlightError(f"vehicle still in {self.tm.mode} after {self.config.recover_s:g} s "
                              "of trying to switch back to OFFBOARD")  # fmt: skip
        return True

    def _reenter_offboard(self, t_s: float) -> None:
        """One attempt (at most every REENTRY_INTERVAL_S) to switch back to OFFBOARD, with
        setpoints streaming; a refusal or no answer is reported and tried again later."""
        now = self.clock()
        if now < self._next_reentry_s:
            self._keep_alive()
            return
        self._next_reentry_s = now + REENTRY_INTERVAL_S
        try:
            self.set_mode(self._offboard_mode, keep_streaming=True)
        except FlightError as exc:
            self.say(f"switching back to OFFBOARD failed: {exc}; trying again")
            return
        self.offboard_reentries += 1
        self._failsafe_since = None
        self.say(f"OFFBOARD again at t = {(self.tm.stamp_ms - self._start_ms) / 1000.0:.1f} s: "
                 f"resuming {self.config.scenario.name}")  # fmt: skip

    def link_summary(self) -> dict[str, Any]:
        return {"losses": self.link_losses, "offboard_reentries": self.offboard_reentries}

    def _timesync(self) -> None:
        self.conn.mav.timesync_send(0, int(self.clock() * 1e9))

    def _enter_offboard(self) -> None:
        """The flavour's offboard mode; ArduCopter's GUIDED if GUIDED_NOGPS is refused
        (both obey SET_ATTITUDE_TARGET, contract §10). PX4 refuses OFFBOARD when its last
        setpoint is older than COM_OF_LOSS_T (1 s of its time: 0.125 s of ours at 8x), which
        a lossy link or a busy host can cause once: a refusal is tried again, setpoints
        streaming, up to ``OFFBOARD_ENTRY_TRIES`` times."""
        attempt = 1
        while True:
            try:
                self.set_mode(self._offboard_mode, keep_streaming=True)
                break
            except FlightError as exc:
                if self.flavour is Flavour.ARDUPILOT and self._offboard_mode != "GUIDED":
                    self.say(f"{exc}; trying GUIDED")
                    self._offboard_mode = "GUIDED"
                    continue
                refused = isinstance(exc, ModeRefused) and self.flavour is not Flavour.ARDUPILOT
                if not refused or attempt >= OFFBOARD_ENTRY_TRIES:
                    raise
                self.say(f"{exc} (try {attempt}); streaming setpoints and trying again")
                self._await(lambda: False, "", keep_streaming=True, timeout_s=0.5)
                attempt += 1
        self._in_offboard = True

    def _thrust_as_thrust(self) -> None:
        """ArduCopter reads SET_ATTITUDE_TARGET's thrust as a climb-rate demand unless
        GUID_OPTIONS bit 3 is set (contract §10): set it, and remember the old value."""
        found = self._read_param("GUID_OPTIONS")
        if found is None:
            raise FlightError("vehicle has no GUID_OPTIONS: cannot make it read thrust as "
                              "thrust (ArduCopter 4.1 or newer needed)")  # fmt: skip
        old = int(found.value)
        if old & GUID_OPTIONS_THRUST_AS_THRUST:
            return
        self._set_param("GUID_OPTIONS", old | GUID_OPTIONS_THRUST_AS_THRUST, found.param_type)
        self._restore_guid_options = found
        self.say(f"GUID_OPTIONS {old} -> {old | GUID_OPTIONS_THRUST_AS_THRUST} "
                 "(thrust as thrust; restored at the end)")  # fmt: skip

    def hand_back(self) -> None:
        """Never leave the vehicle armed in the offboard mode with setpoints stopped: Land
        if it is on the ground (it then disarms), Hold (LOITER) otherwise; both confirmed,
        streams kept up. Then put back what the hand-shake changed (GUID_OPTIONS)."""
        if self._in_offboard:
            on_ground = self.tm.landed_state == M.MAV_LANDED_STATE_ON_GROUND or (
                self.tm.position is not None and -self.tm.position.z < GROUND_ALTITUDE_M)
            mode = (self.flavour.land_mode if on_ground else self.flavour.hold_mode).name
            try:
                self.set_mode(mode, keep_streaming=True)
                self._in_offboard = False
                self.flight.handback = mode
                self.say(f"handed back in {mode}")
            except (FlightError, LinkError, OSError) as exc:
                self.say(f"hand-back to {mode} failed: {exc}; the vehicle's failsafe takes over")
        old = self._restore_guid_options
        if old is not None:
            self._restore_guid_options = None
            try:
                self._set_param("GUID_OPTIONS", old.value, old.param_type)
                self.say(f"GUID_OPTIONS restored to {old.value:g}")
            except (FlightError, LinkError, OSError) as exc:
                self.say(f"warning: GUID_OPTIONS not restored to {old.value:g}: {exc}")
