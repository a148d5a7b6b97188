"""The emulated PX4-style flight controller, its core: a pure state machine over the plant.

Messages go in with ``receive``; time goes in with ``advance_to`` (simulated seconds);
messages to send come out of ``drain``. There are no sockets, threads or clocks here,
so a test can fly the vehicle by hand, step by step, and a lockstep runner can make a
closed loop over UDP deterministic. What clients rely on (heartbeat encoding, command
acknowledgement, parameter echo, offboard proof of life) follows
``shared/reference/mavlink-vehicle-contract.md``; the section is cited where it matters.

Frames: the plant state is the paper's (NWU world, FLU body); every message is NED/FRD.
The paper's model identifies body rates with Euler-angle rates (eq. 2.37), and so does
the telemetry: rollspeed = phi', pitchspeed = -theta', yawspeed = -psi'.

The core keeps the clock, the status the telemetry reports (armed, mode, landed, ...),
the outbox and the message intake; its rooms do the rest: ``commander`` (arming, modes,
failsafes, detectors), ``navigator`` (what each mode flies), ``commands`` (COMMAND_* and
ACKs), ``services`` (parameters, FTP, time), ``signing``, ``missions`` (the mission
protocol and its executor, ``mission_control``); ``setpoints`` decodes SET_*.

The world (``sitl.autopilot.world_vehicle``): a calm world steps the plant directly; any other
world steps it through the world's kernels (both fused in Hold, see ``_quiet_steps``); the
controllers, the navigator and the telemetry read ``estimate`` (what the sensors and the
estimator make of the state), never ``truth_state``. Ground contact and the land
detector's "on the ground" are the plant's (a contact switch, not an estimate).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from quadlink.control.hosmc import HosmcGains
from quadlink.control.pid import CONTROLLER_NAMES
from quadlink.control.supertwisting import SuperTwistingGains
from quadlink.jit import is_loaded
from quadlink.mavlink import px4_modes as modes
from quadlink.mavlink.codec import MavlinkMessage
from quadlink.mavlink.fastpack import PayloadPacker
from quadlink.model import VX, VZ, X, Y, Z
from sitl import world as worldlib
from sitl.autopilot.commander import Commander
from sitl.autopilot.commands import CommandHandler
from sitl.autopilot.config import (
    LANDED_MAX_VZ_M_S,
    STICK_TIMEOUT_S,
    M,
    Outgoing,
    SigningChange,
    VehicleConfig,
)  # fmt: skip
from sitl.autopilot.flavours import make_face
from sitl.autopilot.loops import Autopilot
from sitl.autopilot.messages import TelemetryBuilder
from sitl.autopilot.mission_control import VehicleMissions
from sitl.autopilot.navigator import Navigator
from sitl.autopilot.param_specs import STREAM_PARAMS, vehicle_parameter_specs
from sitl.autopilot.parameters import ParameterTable, gain_param_names
from sitl.autopilot.services import Services
from sitl.autopilot.setpoints import (
    AttitudeSetpoint,
    PositionSetpoint,
    attitude_target_setpoint,
    decode_position_target,
)  # fmt: skip
from sitl.autopilot.signing import SigningPolicy
from sitl.autopilot.telemetry import DUE_TOLERANCE_S, LinkStreams
from sitl.autopilot.world_vehicle import DelayLine, VehicleWorld, world_hold_steps_kernel
from sitl.plant.quadrotor import Quadrotor
from sitl.world.plant import world_plant_step

_ZERO4 = np.zeros(4)


class Vehicle:
    """One simulated PX4 quadrotor: commander, navigator, controllers, plant, telemetry."""

    def __init__(self, config: VehicleConfig = VehicleConfig()) -> None:
        self.config = config
        self.dt_s = 1.0 / config.physics_rate_hz
        self.now_s = 0.0
        self.step_count = 0
        """Physics steps since boot: ``now_s`` is ``step_count * dt_s`` (no float drift)."""
        self.plant = Quadrotor(config.quad, config.model, config.initial_state)
        """The true plant; the controllers keep ``config.quad`` (nominal) whatever the world."""
        self.world = VehicleWorld(config.world or worldlib.named_world("calm"),
                                  config.world_seed, config.quad, self.dt_s)  # fmt: skip
        self.estimate: np.ndarray = self.plant.state
        """The state the controllers and the telemetry see: the plant's own array while
        the sensors are ideal, the world's estimate otherwise."""
        if not self.world.ideal_sensors:
            self.world.estimate[:] = self.plant.state  # until the first step's sample
            self.estimate = self.world.estimate
        self._telemetry_delay: DelayLine[tuple[MavlinkMessage, list[str | None]]] = DelayLine(
            self.world.telemetry_latency_s)
        """Streamed telemetry on its way out (the world's latency)."""
        self.autopilot = Autopilot(config.quad, config.gains, config.outer,
                                   controller=CONTROLLER_NAMES[config.controller])  # fmt: skip
        self.face = make_face(self)
        """What the vehicle shows itself as (PX4 or ArduCopter): data and small policies
        over this one core (``sitl.autopilot.flavours``)."""
        self.params = self.face.parameter_table() or ParameterTable(
            vehicle_parameter_specs(config))
        self.params.observe(self._on_param_changed)
        self._outbox: list[Outgoing] = []

        # The status: decided by the commander, reported by the telemetry.
        self.armed = False
        self.mode: modes.Px4Mode = modes.POSCTL
        self.failsafe = False
        """True from an automatic (failsafe) mode change until the user picks a mode."""
        self.held = config.hold_until_armed
        self.landed = self.plant.on_ground
        self.has_taken_off = False
        self.landed_since_s = 0.0
        self.armed_since_s = 0.0
        self.gcs_link_lost = False
        """A GCS was heard and then stayed silent for COM_DL_LOSS_T."""
        self.last_offboard_setpoint_s = -math.inf
        self._prev_velocity: list[float] | tuple[float, ...] | None = None
        """Velocity before the last step (None before the first); accel is derived lazily."""
        self._last_velocity: tuple[float, ...] | list[float] = (0.0, 0.0, 0.0)
        # Sticks (MANUAL_CONTROL), normalised: pitch fwd, roll right, throttle 0..1, yaw right.
        self._sticks = (0.0, 0.0, 0.5, 0.0)
        self._sticks_at_s = -math.inf
        self._lockstep_request_s = 0.0
        self.counters: dict[str, int] = {"ignored_target": 0, "bad_setpoint": 0}

        # The rooms.
        rules, execution = self.face.mission_rules()
        self.missions = VehicleMissions(rules, execution, system_id=config.system_id,
                                        component_id=config.component_id,
                                        origin=(config.home_lat_deg, config.home_lon_deg,
                                                config.home_alt_m))  # fmt: skip
        """The mission: its protocol server and its executor (the face's rules)."""
        self.navigator = Navigator(self)
        self.commander = Commander(self)
        self.commands = CommandHandler(self)
        self.services = Services(self)
        self.signing = SigningPolicy(self)
        self.telemetry = TelemetryBuilder(self)
        self._builder_table = self.telemetry.builders()
        self.streams = LinkStreams(self._builder_table.keys(),
                                   max_rate_hz=config.physics_rate_hz)  # fmt: skip
        """The stream schedule of each link (one for every link until ``name_links``)."""
        self._link_count = 1
        self.navigator.set_home_here()
        self._handlers: dict[str, Callable[[MavlinkMessage, str], None]] = {
            "HEARTBEAT": self._on_heartbeat,
            "COMMAND_LONG": self.commands.on_command_long,
            "COMMAND_INT": self.commands.on_command_int,
            "SET_MODE": self.commands.on_set_mode,
            **self.services.handlers(),
            "SET_ATTITUDE_TARGET": self._on_set_attitude_target,
            "SET_POSITION_TARGET_LOCAL_NED": self._on_set_position_target_local_ned,
            "MANUAL_CONTROL": self._on_manual_control,
            "SETUP_SIGNING": self.signing.on_setup_signing,
            **self.face.handlers(),
        }
        self.face.start()

    # ==== what the telemetry and the clients read =================================

    @property
    def truth_state(self) -> np.ndarray:
        """The plant's true 12-state (paper frame), for logs and tests; the controllers and
        the telemetry read ``estimate``."""
        return self.plant.state

    @property
    def world_active(self) -> bool:
        """The world is not calm: the plant steps through the world's kernels."""
        return not self.world.calm

    @property
    def rtl_phase(self) -> int:
        return self.navigator.rtl_phase

    @property
    def mission_landing(self) -> bool:
        """A mission's NAV_LAND (or its return's landing) is descending."""
        nav = self.navigator
        return nav.mission_kind == "land" or (nav.mission_kind == "return"
                                              and nav.rtl_phase == 2)  # fmt: skip

    @property
    def home_ned_m(self) -> tuple[float, float, float]:
        return self.navigator.home_ned_m

    def position_ned(self) -> tuple[float, float, float]:
        """Where the controllers see the vehicle, NED metres from the local origin."""
        s = self.estimate
        return float(s[X]), float(-s[Y]), float(-s[Z])

    def prearm_failure(self) -> str | None:
        """Why arming would be refused now, or None."""
        return self.commander.prearm_failure()

    def request_mode(self, mode: modes.Px4Mode | None) -> int:
        """A client asks for ``mode``: MAV_RESULT for the ACK, STATUSTEXT on refusal."""
        return self.commander.request_mode(mode)

    def take_signing_change(self) -> SigningChange | None:
        """The SETUP_SIGNING accepted since the last call, if any (for the runner)."""
        return self.signing.take_change()

    def note_signing_rejections(self, total: int) -> None:
        """The links' running count of frames refused by signing (from the runner)."""
        self.signing.note_rejections(total)

    # ==== time ====================================================================

    def advance_to(self, t_s: float) -> None:
        """Run physics steps until simulated time reaches ``t_s`` (never backwards)."""
        # Half a step of slack: float time must not skip or repeat a step.
        half = 0.5 * self.dt_s
        while self.now_s + half <= t_s:
            n = self._quiet_steps(t_s)
            if n >= 1 and self.armed and self.mode is modes.OFFBOARD:
                # ``_offboard_in_the_air``, inlined: a lockstep step's usual path (one
                # fused step too: the same bits as ``step()``, for less Python)
                self._finish_steps(*self.navigator.offboard_steps(n))
            elif n <= 1:
                self.step()
            elif self.armed:
                self._hold_in_the_air(n)
            else:
                self._rest(n)

    def step(self) -> None:
        """One physics period: control, plant, detectors, timers, telemetry."""
        if not self.world.calm:
            self._world_step()
            return
        dt = self.dt_s
        plant = self.plant
        state = plant.state
        if self.held:
            pass
        elif not self.armed:
            self.autopilot.off()
            plant.step(_ZERO4, dt)
        else:
            controls = self.navigator.control(state, dt)
            if controls is not None:
                self.navigator.feasible = plant.apply_controls(controls, dt)
        self._finish_steps(1, self._last_velocity)

    def _world_step(self) -> None:
        """``step`` in a world that is not calm: the sensors, the controllers on the
        estimate, the nominal mixer, the world's plant (latency, rotors, wind, truth)."""
        dt = self.dt_s
        now = self.now_s
        world = self.world
        plant = self.plant
        if not world.ideal_sensors:
            world.measure(plant.state, now, dt)
        if not self.held:
            if not self.armed:
                self.autopilot.off()
                world.rotor_command[:] = 0.0
            else:
                controls = self.navigator.control(self.estimate, dt)
                assert controls is not None  # hold returns controls in a world
                self.navigator.feasible = world.mix(controls, plant)
            world.plant_step(plant, now, dt)
        self._finish_steps(1, self._last_velocity)

    def _finish_steps(self, steps: int, velocity_before: list[float] | tuple[float, ...]) -> None:
        """After ``steps`` physics steps: the clock, then the last step's detectors, timers
        and telemetry."""
        self.step_count += steps
        self.now_s = self.step_count * self.dt_s
        self._prev_velocity = velocity_before
        self._last_velocity = self.estimate[VX : VZ + 1 : 2].tolist()  # (vx, vy, vz)
        commander = self.commander
        commander.detect_landing()
        commander.check_timers()
        for message, link in self.missions.tick(self.now_s):
            self.emit(message, link)
        delay = self._telemetry_delay
        due = self.streams.due(self.now_s)
        if delay.active:
            for msg_id, links in due:
                delay.push((self._builder_table[msg_id](), links), self.now_s)
            for message, links in delay.pop_due(self.now_s):
                self._emit_on(message, links)
            return
        table, outbox, every = self._builder_table, self._outbox, self._link_count
        for msg_id, links in due:  # ``_emit_on``, inlined: the hottest loop of a step
            message = table[msg_id]()
            if len(links) == every:
                outbox.append(Outgoing(message, None))
            else:
                for link in links:
                    outbox.append(Outgoing(message, link))

    def _emit_on(self, message: MavlinkMessage, links: list[str | None]) -> None:
        """One built message to the links it is due on (one entry for all of them)."""
        if len(links) == self._link_count:
            self._outbox.append(Outgoing(message, None))
            return
        for link in links:
            self._outbox.append(Outgoing(message, link))

    def _quiet_steps(self, t_s: float) -> int:
        """How many of the next steps up to ``t_s`` can run as one compiled call: the
        steps before the next telemetry deadline, in Hold or OFFBOARD (on an attitude setpoint)
        in the air, or disarmed. There
        every step is the same (``_hold``; motors off), and the landing detector and the
        timers have nothing to do until the ground contact changes (the kernels stop
        there); only the last step can emit telemetry (streamed or delayed). In a world
        that is not calm, Hold fuses the world too; disarmed there is no fused path.
        1 everywhere else, 0 in OFFBOARD (there 1 is one fused step)."""
        plant = self.plant
        world_on = not self.world.calm
        offboard = self.armed and self.mode is modes.OFFBOARD
        if offboard:
            if (world_on or self.held or self.landed or plant.on_ground
                    or self.navigator.offboard_angles() is None):  # fmt: skip
                return 0
        elif self.armed:
            if self.mode is not modes.AUTO_LOITER or self.landed or plant.on_ground:
                return 1
        elif world_on:
            return 1  # disarmed in a world: one ``_world_step`` at a time
        elif not self.held:
            resting = plant.on_ground and abs(float(plant.state[VZ])) < LANDED_MAX_VZ_M_S
            if self.landed != resting:
                return 1  # the land detector changes its mind this step
        dt = self.dt_s
        count = self.step_count
        earliest = self.streams.next_due_s
        delay = self._telemetry_delay
        if delay.active:
            earliest = min(earliest, delay.next_due_s)
        earliest -= DUE_TOLERANCE_S
        # The first n >= 1 where the step would pass a deadline or ``t_s``: guessed by
        # division, then settled on the very comparisons a step-by-step count makes
        # (they are monotone in n), so the count is the same, without a loop per step.
        half = 0.5 * dt
        bound = min(earliest, t_s - half)
        n = max(1, int(bound / dt) - count) if bound < math.inf else 1
        while n > 1 and not ((count + n - 1) * dt < earliest
                             and (count + n - 1) * dt + half <= t_s):  # fmt: skip
            n -= 1
        while (count + n) * dt < earliest and (count + n) * dt + half <= t_s:
            n += 1
        if offboard and n > 1:
            # The timers must have nothing to do before the last step: the GCS and
            # offboard-loss deadlines stay beyond it (time only brings them closer).
            end = (count + n) * dt
            offboard_due = end - self.last_offboard_setpoint_s > self.params["COM_OF_LOSS_T"]
            if end > self.commander.gcs_deadline_s or offboard_due:
                return 1
        return n

    def _rest(self, n: int) -> None:
        """``n`` steps of ``step()`` disarmed (see ``_quiet_steps``)."""
        if self.held:  # the plant is frozen: before the last step it was as it is
            self._finish_steps(n, self.plant.state[VX : VZ + 1 : 2].tolist())
            return
        self.autopilot.off()
        done, velocity_before = self.plant.steps(_ZERO4, self.dt_s, n)
        self._finish_steps(done, velocity_before)

    def _offboard_in_the_air(self, n: int) -> None:
        """``n`` steps of ``step()`` in OFFBOARD on an attitude setpoint (``_quiet_steps``)."""
        done, velocity_before = self.navigator.offboard_steps(n)
        self._finish_steps(done, velocity_before)

    def _hold_in_the_air(self, n: int) -> None:
        """``n`` steps of ``step()`` in Hold in the air (see ``_quiet_steps``)."""
        done, velocity_before = self.navigator.hold_steps(n)
        self._finish_steps(done, velocity_before)

    @property
    def accel_nwu_m_s2(self) -> tuple[float, float, float]:
        """World acceleration over the last step, by differencing velocity (zero before the
        first step); with noisy sensors, the accelerometer's last sample. Computed when
        asked (HIGHRES_IMU, 50 Hz), not every step."""
        if not self.world.ideal_sensors:
            accel = self.world.imu_samples[1]
            return float(accel[0]), float(accel[1]), float(accel[2])
        pv = self._prev_velocity
        if pv is None:
            return 0.0, 0.0, 0.0
        v, dt = self._last_velocity, self.dt_s
        return (v[0] - pv[0]) / dt, (v[1] - pv[1]) / dt, (v[2] - pv[2]) / dt

    def warm_up(self) -> None:
        """Run every compiled kernel of the flying paths once, on a scratch vehicle.

        A kernel is compiled, or loaded from numba's cache, the first time it is called
        (tens of milliseconds from the cache, seconds on a fresh one); a runner calls
        this before it serves, so the first armed step does not pay that inside the
        simulation (at 100x real time, 50 ms of wall time is 5 simulated seconds).
        The motor-fault paths of a calm world are left to ``warm_up_faults`` (run when
        SYS_FAILURE_EN turns 1): they were over half of a fresh machine's compile, and a
        vehicle that cannot be failed never flies them. This vehicle is left as it was.
        """
        scratch = Vehicle(self.config)
        scratch.commander.arm(force=True)
        for mode in (modes.AUTO_TAKEOFF, modes.MANUAL):  # fused hold step, plain track
            scratch.request_mode(mode)
            scratch.advance_to(scratch.now_s + 2 * scratch.dt_s)
        scratch._hold_in_the_air(2)  # Hold's fused steps (in a world: with the world)
        scratch.autopilot.track_steps(scratch.plant, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0,
                                      scratch.dt_s, 2)  # OFFBOARD's fused attitude steps
        scratch.autopilot.tilt_for_acceleration(0.0, 0.0, 0.0)
        # The position and velocity loops of RTL and AUTO.MISSION.
        ap = scratch.autopilot
        ap.velocity_to_tilt(scratch.estimate, *ap.position_to_velocity(scratch.estimate, 1.0, 1.0),
                            0.0, scratch.dt_s)
        if int(self.params["SYS_FAILURE_EN"]) == 1:
            self.warm_up_faults()

    def warm_up_faults(self) -> None:
        """Load (or compile) the kernels a motor fault flies in a calm world, on a scratch
        vehicle: MAV_CMD_INJECT_FAILURE turns a calm world into a faulty one, whose step
        and fused Hold then run. Called when failure injection is enabled
        (SYS_FAILURE_EN = 1, which PX4 requires before it), so the first injection does
        not compile in flight; a no-op outside a calm world (``warm_up`` loaded them) and
        once this process has them (a fleet's vehicles share them)."""
        if is_loaded(world_hold_steps_kernel) and is_loaded(world_plant_step):
            return
        scratch = Vehicle(self.config)
        if not scratch.world.calm:
            return
        scratch.commander.arm(force=True)
        scratch.world.set_motor_scale((0,), 0.5)
        for mode in (modes.AUTO_TAKEOFF, modes.MANUAL):  # the world's step, both loops
            scratch.request_mode(mode)
            scratch.advance_to(scratch.now_s + 2 * scratch.dt_s)
        scratch._hold_in_the_air(2)  # the world's fused Hold

    def name_links(self, links: list[str], packed: bool = False) -> None:
        """The links the runner serves, by name: each gets its own stream schedule with
        the face's defaults for it (PX4: ONBOARD on the API link, NORMAL elsewhere), as
        an autopilot runs one MAVLink instance per link. Messages arriving on a link act
        on its schedule (SET_MESSAGE_INTERVAL); streamed messages go out per link.
        ``packed``: streamed messages come out as payloads packed straight from the state
        (``quadlink.mavlink.fastpack.Packed``) for a runner to frame per link, not as
        pymavlink objects."""
        self.streams.set_links({name: self.face.link_rates(name) for name in links}, self.now_s)
        if packed:
            self._builder_table = self.telemetry.packed_builders(PayloadPacker())
        self._link_count = len(self.streams.links)
        self.face.links_named()

    def take_lockstep_request_s(self) -> float:
        """Simulated time clients asked to advance by since the last call (lockstep)."""
        request, self._lockstep_request_s = self._lockstep_request_s, 0.0
        return request

    def next_deadline_s(self) -> float:
        """The next simulated time something is due to go out (for a runner's sleep)."""
        return min(self.streams.next_due_s, self._telemetry_delay.next_due_s,
                   self.missions.server.next_deadline_s())

    def drain(self) -> list[Outgoing]:
        out, self._outbox = self._outbox, []
        return out

    def emit(self, message: MavlinkMessage, link: str | None = None) -> None:
        """Queue ``message`` for every link (``link`` None) or the one named."""
        self._outbox.append(Outgoing(message, link))

    def emit_heartbeat(self) -> None:
        """An extra HEARTBEAT now (a lockstep runner's keep-alive while time stands still)."""
        self.emit(self.telemetry.heartbeat())

    def statustext(self, severity: int, text: str) -> None:
        """STATUSTEXT to every link (50 chars; longer texts are cut, not chunked), in the
        face's words (it may have none: then nothing is sent)."""
        worded = self.face.reword(text)
        if worded is None:
            return
        text = worded
        self.emit(M.MAVLink_statustext_message(severity, text.encode("ascii", "replace")[:50]))

    # ==== incoming messages =======================================================

    def sticks_now(self) -> tuple[float, float, float, float] | None:
        """The last MANUAL_CONTROL sticks, or None once they are older than the timeout."""
        if self.now_s - self._sticks_at_s > STICK_TIMEOUT_S:
            return None
        return self._sticks

    def receive(self, message: MavlinkMessage, link: str) -> None:
        """Handle one decoded message that arrived on ``link`` at the current time."""
        if (message.get_srcSystem(), message.get_srcComponent()) == (
            self.config.system_id,
            self.config.component_id,
        ):
            return  # our own messages echoed back (PX4 ignores same SYS/COMP)
        handler = self._handlers.get(message.get_type())
        if handler is not None:
            handler(message, link)

    def targets_us(self, target_system: int, target_component: int | None = None) -> bool:
        """Addressed to this vehicle (0 is broadcast); a miss is counted."""
        ok = target_system in (0, self.config.system_id) and (
            target_component is None or target_component in (0, self.config.component_id)
        )
        if not ok:
            self.counters["ignored_target"] += 1
        return ok

    def _on_heartbeat(self, msg: MavlinkMessage, link: str) -> None:
        if msg.type == M.MAV_TYPE_GCS:
            self.commander.gcs_heartbeat()

    def _on_param_changed(self, name: str, value: float) -> None:
        """A parameter the vehicle flies with changed: gains, stream rates, outer loops."""
        ap = self.autopilot
        if name == "SYS_FAILURE_EN" and int(value) == 1:
            self.warm_up_faults()
        elif name.startswith("QL_") and name[3:].split("_")[0] in ("Z", "PHI", "THE", "PSI"):
            channels = []
            for ch in ("Z", "PHI", "THE", "PSI"):
                lam, alpha, c = gain_param_names(ch)
                old: SuperTwistingGains = getattr(
                    ap.hosmc.gains, {"THE": "theta"}.get(ch, ch.lower())
                )
                channels.append(replace(old, lam=self.params[lam], alpha=self.params[alpha],
                                        surface_c_per_s=self.params[c]))  # fmt: skip
            ap.set_gains(HosmcGains(*channels))
        elif name in STREAM_PARAMS:
            # quadlink's own parameters: the rate on every link.
            self.streams.set_rate_everywhere(STREAM_PARAMS[name], value, self.now_s)
        elif name == "MPC_XY_P":
            ap.outer = replace(ap.outer, pos_p_per_s=value)
        elif name == "MPC_XY_VEL_P_ACC":
            ap.outer = replace(ap.outer, vel_p_per_s=value)
        elif name == "MPC_XY_VEL_I_ACC":
            ap.outer = replace(ap.outer, vel_i_per_s2=value)
        elif name == "MPC_XY_VEL_MAX":
            ap.outer = replace(ap.outer, max_speed_xy_m_s=value)
        elif name == "MPC_TILTMAX_AIR":
            ap.outer = replace(ap.outer, max_tilt_rad=math.radians(value))

    # --- offboard and sticks ---

    def _on_set_attitude_target(self, msg: MavlinkMessage, link: str) -> None:
        self._take_attitude_target(msg.target_system, msg.target_component, msg.type_mask,
                                   msg.q, msg.body_roll_rate, msg.body_pitch_rate,
                                   msg.body_yaw_rate, msg.thrust,
                                   getattr(msg, "thrust_body", None))  # fmt: skip

    @property
    def takes_attitude_target_values(self) -> bool:
        """SET_ATTITUDE_TARGET is the core's to handle (no face takes it over), so a runner
        may hand it in as values (``receive_attitude_target_values``)."""
        return bool(self._handlers.get("SET_ATTITUDE_TARGET") == self._on_set_attitude_target)

    def receive_attitude_target_values(self, src_system: int, src_component: int,
                                       wire: tuple[Any, ...], link: str) -> None:  # fmt: skip
        """``receive`` of a SET_ATTITUDE_TARGET given as its payload's values in wire order
        (``ATTITUDE_TARGET_WIRE_ORDER``; ``codec.SingleFrameFields``), without a message
        object: what a lockstep runner does once per step, when
        ``takes_attitude_target_values``."""
        if src_system == self.config.system_id and src_component == self.config.component_id:
            return  # our own messages echoed back (PX4 ignores same SYS/COMP)
        _, q0, q1, q2, q3, roll_rate, pitch_rate, yaw_rate, thrust, system, component, mask = wire
        self._take_attitude_target(system, component, mask, (q0, q1, q2, q3), roll_rate,
                                   pitch_rate, yaw_rate, thrust, None)  # fmt: skip

    def _take_attitude_target(
        self, target_system: int, target_component: int, type_mask: int, q: Sequence[float],
        roll_rate: float, pitch_rate: float, yaw_rate: float, thrust: float,
        thrust_body: Sequence[float] | None,
    ) -> None:  # fmt: skip
        if not self.targets_us(target_system, target_component):
            return
        setpoint = attitude_target_setpoint(type_mask, q, roll_rate, pitch_rate, yaw_rate,
                                            thrust, thrust_body)  # fmt: skip
        if setpoint is None:
            self.counters["bad_setpoint"] += 1
            return
        if setpoint.angles_rad is None and all(r is None for r in setpoint.rates_rad_s):
            return  # thrust only: not a setpoint PX4 takes as proof of life
        self._receive_setpoint("attitude", setpoint)

    def _on_set_position_target_local_ned(self, msg: MavlinkMessage, link: str) -> None:
        if not self.targets_us(msg.target_system, msg.target_component):
            return
        setpoint = decode_position_target(msg)
        if setpoint is None:
            self.counters["bad_setpoint"] += 1
            return
        self._receive_setpoint("position", setpoint)

    def _receive_setpoint(self, kind: str, setpoint: AttitudeSetpoint | PositionSetpoint) -> None:
        """A valid setpoint: flown from this step on (a world's setpoint latency is on the
        way from the controllers to the motors), proof of life, the lockstep grant. The
        face may take it its own way (ArduCopter's GUIDED)."""
        if not self.face.take_setpoint(kind, setpoint):
            self.navigator.take_setpoint(kind, setpoint)
            self.last_offboard_setpoint_s = self.now_s
        if self.config.lockstep_period_s is not None:
            self._lockstep_request_s += self.config.lockstep_period_s

    def _on_manual_control(self, msg: MavlinkMessage, link: str) -> None:
        if not self.targets_us(msg.target):
            return
        clip = lambda v, lo, hi: max(lo, min(hi, v))  # noqa: E731
        self._sticks = (clip(msg.x / 1000.0, -1, 1), clip(msg.y / 1000.0, -1, 1),
                        clip(msg.z / 1000.0, 0, 1), clip(msg.r / 1000.0, -1, 1))  # fmt: skip
        self._sticks_at_s = self.now_s
