"""The emulated PX4-style flight controller: a pure state machine over the plant.

Messages go in with ``receive``; time goes in with ``advance_to`` (simulated seconds);
messages to send come out of ``drain``. There are no sockets, threads or clocks here,
so a test can fly the vehicle by hand, step by step, and a lockstep runner can make a
closed loop over UDP deterministic. What clients rely on (heartbeat encoding, command
acknowledgement, parameter echo, offboard proof of life) follows
``shared/reference/mavlink-vehicle-contract.md``; the section is cited where it matters.

Frames: the plant state is the paper's (NWU world, FLU body); every message is NED/FRD.
The paper's model identifies body rates with Euler-angle rates (eq. 2.37), and so does
the telemetry: rollspeed = phi', pitchspeed = -theta', yawspeed = -psi'.

The world (``sitl.vehicle_world``): a calm world steps the plant directly; any other
world steps it through the world's kernels (both fused in Hold, see ``_quiet_steps``); the
controllers, the navigator and the telemetry read ``estimate`` (what the sensors and the
estimator make of the state), never ``truth_state``. Ground contact and the land
detector's "on the ground" are the plant's (a contact switch, not an estimate).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np

from quadlink.control.hosmc import HosmcGains, actuator_limited_gains
from quadlink.control.pid import CONTROLLER_NAMES
from quadlink.control.supertwisting import SuperTwistingGains
from quadlink.frames import euler_ned_to_nwu, quaternion_to_euler, wrap_angle
from quadlink.mavlink import px4_modes as modes
from quadlink.mavlink.codec import MavlinkMessage, mavlink2
from quadlink.model import (
    PAPER_PARAMS,
    PHI,
    PSI,
    THETA,
    VX,
    VZ,
    QuadParams,
    X,
    Y,
    Z,
)  # fmt: skip
from sitl import world as worldlib
from sitl.autopilot import Autopilot, OuterLoopGains, ZReference
from sitl.messages import TelemetryBuilder
from sitl.parameters import INT32, ParameterTable, ParamSpec, gain_param_names
from sitl.plant import ModelOptions, Quadrotor
from sitl.telemetry import DEFAULT_RATES_HZ, DUE_TOLERANCE_S, StreamScheduler
from sitl.offboard_steps import track_steps
from sitl.vehicle_world import DelayLine, VehicleWorld, motor_failure_request

M = mavlink2
#: PX4's force-arm/disarm magic number in COMPONENT_ARM_DISARM param2 (MAVSDK kill/QGC force).
FORCE_MAGIC = (21196.0, 2989.0)
#: Read-only parameter that tells clients the vehicle runs lockstep and its period, µs
#: (0: free-running), so they need no flag; a real PX4 has no such parameter.
LOCKSTEP_PARAM = "QL_LOCKSTEP_US"
#: Vendor command that advances a lockstep vehicle: param1 = simulated seconds (NaN or 0:
#: one lockstep period). MAV_CMD_USER_1 is reserved for such vendor use in common.xml.
MAV_CMD_LOCKSTEP_STEP = M.MAV_CMD_USER_1
#: Repeats of a state-changing command inside this window are retries: re-ACKed, not re-run.
DUPLICATE_WINDOW_S = 1.0
#: Ground contact counts as landed below this vertical speed (land detector), m/s.
LANDED_MAX_VZ_M_S = 0.3
#: MANUAL_CONTROL input older than this counts as centred sticks (PX4 COM_RC_LOSS_T 0.5 s).
STICK_TIMEOUT_S = 0.5
#: A setpoint quaternion's norm may differ from 1 by this much (then it is renormalised).
QUATERNION_NORM_TOLERANCE = 0.01
#: Frames refused by signing are announced in a STATUSTEXT at most this often (simulated s),
#: so a flood of unsigned frames cannot flood the links with notices.
SIGNING_NOTICE_PERIOD_S = 5.0

SEV_CRITICAL = M.MAV_SEVERITY_CRITICAL
SEV_WARNING = M.MAV_SEVERITY_WARNING
SEV_NOTICE = M.MAV_SEVERITY_NOTICE
SEV_INFO = M.MAV_SEVERITY_INFO

#: Modes this vehicle can fly. PX4 multicopter MANUAL is attitude-stabilised as well.
SUPPORTED_MODES = (
    modes.MANUAL, modes.STABILIZED, modes.ALTCTL, modes.POSCTL, modes.OFFBOARD,
    modes.AUTO_TAKEOFF, modes.AUTO_LOITER, modes.AUTO_LAND, modes.AUTO_RTL,
)  # fmt: skip

#: COM_OBL_RC_ACT values (PX4 failsafe.cpp fromOffboardLossActParam).
OFFBOARD_LOSS_ACTIONS: dict[int, str] = {
    0: "Position", 1: "Altitude", 2: "Stabilized", 3: "Return", 4: "Land", 5: "Hold",
    6: "Terminate", 7: "Disarm",
}  # fmt: skip
#: NAV_DLL_ACT values (PX4 commander_params.c: 0 Disabled, 1 Hold, 2 Return, 3 Land,
#: 5 Terminate, 6 Disarm; 4 is unused there and flies Hold here).
GCS_LOSS_ACTIONS: dict[int, str] = {
    0: "None", 1: "Hold", 2: "Return", 3: "Land", 4: "Hold", 5: "Terminate", 6: "Disarm",
}  # fmt: skip

# SET_ATTITUDE_TARGET type_mask bits (common.xml ATTITUDE_TARGET_TYPEMASK).
_IGN_ROLL_RATE = 1
_IGN_PITCH_RATE = 2
_IGN_YAW_RATE = 4
_THRUST_BODY_SET = 32
_IGN_THROTTLE = 64
_IGN_ATTITUDE = 128
# SET_POSITION_TARGET_LOCAL_NED type_mask bits (POSITION_TARGET_TYPEMASK).
_IGN_POS = 0b111
_IGN_VEL = 0b111000
_IGN_YAW = 1024


@dataclass(frozen=True, slots=True)
class VehicleConfig:
    """Everything fixed for one vehicle's life."""

    system_id: int = 1
    component_id: int = M.MAV_COMP_ID_AUTOPILOT1
    physics_rate_hz: float = 1000.0
    """Plant and inner-loop rate; also the fastest any stream can go."""
    quad: QuadParams = PAPER_PARAMS
    model: ModelOptions = field(default_factory=ModelOptions)
    gains: HosmcGains = field(default_factory=lambda: actuator_limited_gains(PAPER_PARAMS))
    """Table I with U_M at the rotors' limits (anti-windup; see actuator_limited_gains)."""
    outer: OuterLoopGains = field(default_factory=OuterLoopGains)
    initial_state: tuple[float, ...] | None = None
    """Paper-frame 12-state to start from; None: at rest on the ground at home."""
    hold_until_armed: bool = False
    """Freeze the plant at ``initial_state`` until the first arming, so a run from the
    paper's initial conditions (eq. 3.17, in the air) starts when the controller does."""
    home_lat_deg: float = 47.397742
    home_lon_deg: float = 8.545594
    home_alt_m: float = 488.0
    """Home on the ground, AMSL; defaults are PX4 SITL's (Zurich)."""
    lockstep_period_s: float | None = None
    """None: time is the runner's clock. Else physics advances this much per received
    SET_ATTITUDE_TARGET / SET_POSITION_TARGET_LOCAL_NED (see docs/sitl.md)."""
    boot_unix_time_s: float = 0.0
    """Wall-clock time at simulated t = 0 (SYSTEM_TIME.time_unix_usec)."""
    world: worldlib.World | None = None
    """The world the vehicle flies in (``sitl.world``); None: calm."""
    world_seed: int = 0
    """Seed of the world's random streams (turbulence, sensor noise): same seed, same run."""
    controller: str = "hosmc"
    """Inner loop: 'hosmc' (the paper's) or 'pid' (the PX4-style baseline)."""

    def __post_init__(self) -> None:
        if not 1 <= self.system_id <= 254:
            raise ValueError("system id must be 1..254 (255 is the GCS convention)")
        if not self.physics_rate_hz >= 50.0:
            raise ValueError("physics rate must be at least 50 Hz")
        if self.controller not in CONTROLLER_NAMES:
            raise ValueError(f"controller must be one of {sorted(CONTROLLER_NAMES)}")


@dataclass(frozen=True, slots=True)
class SigningChange:
    """An accepted SETUP_SIGNING, for the runner to apply to every link's codec."""

    key: bytes | None
    """The new 32-byte key; None: signing off (the all-zero key)."""
    initial_timestamp: int
    """The sender's signing timestamp: ours becomes at least this."""


class Outgoing(NamedTuple):
    """A message to send, to every link (``link`` None) or back on the one it came from.

    A named tuple rather than a frozen dataclass: one is made per message sent, and a
    frozen dataclass's __init__ costs three times as much."""

    message: MavlinkMessage
    link: str | None = None


@dataclass(frozen=True, slots=True)
class AttitudeSetpoint:
    """A decoded SET_ATTITUDE_TARGET, paper frame, with what it leaves unset as None."""

    angles_rad: tuple[float, float, float] | None
    """(phi, theta, psi), or None when the attitude is ignored."""
    rates_rad_s: tuple[float | None, float | None, float | None]
    """(phi', theta', psi') each None when ignored."""
    thrust_fraction: float | None
    """0..1 of ``QuadParams.max_thrust_n``; None: keep the previous thrust."""


@dataclass(frozen=True, slots=True)
class PositionSetpoint:
    """A decoded SET_POSITION_TARGET_LOCAL_NED, paper frame."""

    position_m: tuple[float, float, float] | None
    velocity_m_s: tuple[float, float, float] | None
    yaw_rad: float | None


@dataclass(frozen=True, slots=True)
class _Command:
    command: int
    params: tuple[float, float, float, float, float, float, float]
    source: tuple[int, int]
    link: str


def vehicle_parameter_specs(config: VehicleConfig) -> list[ParamSpec]:
    """The parameter table: HOSMC gains, mode/failsafe settings, read-only vehicle facts."""
    quad = config.quad
    outer = config.outer
    specs: list[ParamSpec] = []
    channels = (("Z", "altitude z"), ("PHI", "roll phi"), ("THE", "pitch theta"),
                ("PSI", "yaw psi"))  # fmt: skip
    for (name, what), g in zip(channels, config.gains.channels(), strict=True):
        lam, alpha, c = gain_param_names(name)
        specs += [
            ParamSpec(lam, g.lam, f"HOSMC {what}: lambda of eq. 3.3 (Table I)", minimum=0.0,
                      maximum=1e4),
            ParamSpec(alpha, g.alpha, f"HOSMC {what}: alpha of eq. 3.3 (Table I)", minimum=0.0,
                      maximum=1e4),
            ParamSpec(c, g.surface_c_per_s, f"HOSMC {what}: sliding surface c", minimum=0.0,
                      maximum=1e3, unit="1/s"),
        ]  # fmt: skip
    specs += [
        ParamSpec(
            "COM_OF_LOSS_T",
            1.0,
            "Offboard setpoint loss timeout",
            minimum=0.0,
            maximum=60.0,
            unit="s",
        ),
        ParamSpec(
            "COM_OBL_RC_ACT",
            5,
            "Offboard loss action: 0 Pos 1 Alt 2 Stab 3 RTL 4 Land 5 Hold 6 Terminate 7 Disarm",
            INT32,
            0,
            7,
        ),
        ParamSpec(
            "NAV_DLL_ACT",
            0,
            "GCS link loss action: 0 off 1 Hold 2 Return 3 Land 5 Terminate 6 Disarm",
            INT32,
            0,
            6,
        ),
        ParamSpec(
            "COM_DL_LOSS_T",
            10.0,
            "GCS link loss timeout (GCS heartbeats)",
            minimum=5.0,
            maximum=300.0,
            unit="s",
        ),
        ParamSpec(
            "COM_DISARM_LAND",
            2.0,
            "Disarm after landing (0: never)",
            minimum=0.0,
            maximum=20.0,
            unit="s",
        ),
        ParamSpec(
            "COM_DISARM_PRFLT",
            10.0,
            "Disarm if not taking off (0: never)",
            minimum=0.0,
            maximum=60.0,
            unit="s",
        ),
        ParamSpec(
            "MIS_TAKEOFF_ALT",
            2.5,
            "Takeoff altitude above home",
            minimum=0.5,
            maximum=100.0,
            unit="m",
        ),
        ParamSpec(
            "RTL_RETURN_ALT",
            30.0,
            "Return altitude above home",
            minimum=0.0,
            maximum=150.0,
            unit="m",
        ),
        ParamSpec(
            "MPC_TKO_SPEED",
            outer.climb_speed_m_s,
            "Takeoff climb rate",
            minimum=0.1,
            maximum=5.0,
            unit="m/s",
        ),
        ParamSpec(
            "MPC_LAND_SPEED", 0.7, "Landing descent rate", minimum=0.1, maximum=3.0, unit="m/s"
        ),
        ParamSpec("MPC_XY_P", outer.pos_p_per_s, "Position loop P", minimum=0.0, maximum=5.0),
        ParamSpec(
            "MPC_XY_VEL_P_ACC", outer.vel_p_per_s, "Velocity loop P", minimum=0.0, maximum=10.0
        ),
        ParamSpec(
            "MPC_XY_VEL_MAX",
            outer.max_speed_xy_m_s,
            "Horizontal speed limit",
            minimum=0.1,
            maximum=20.0,
            unit="m/s",
        ),
        ParamSpec(
            "MPC_TILTMAX_AIR",
            math.degrees(outer.max_tilt_rad),
            "Tilt limit",
            minimum=5.0,
            maximum=80.0,
            unit="deg",
        ),
        ParamSpec(
            "MPC_THR_HOVER",
            quad.hover_thrust_n / quad.max_thrust_n,
            "Hover thrust, normalised (read-only: from the model)",
            read_only=True,
        ),
        ParamSpec(
            "QL_THR_MAX_N",
            quad.max_thrust_n,
            "Collective thrust that SET_ATTITUDE_TARGET thrust 1.0 stands for",
            read_only=True,
            unit="N",
        ),
        ParamSpec("QL_MASS_KG", quad.mass_kg, "Vehicle mass (Table II)", read_only=True),
        ParamSpec("QL_ARM_M", quad.arm_length_m, "Arm length (Table II)", read_only=True),
        ParamSpec("QL_PHYS_HZ", config.physics_rate_hz, "Physics rate", read_only=True),
        ParamSpec(
            LOCKSTEP_PARAM,
            round((config.lockstep_period_s or 0.0) * 1e6),
            "Lockstep period: simulated time one setpoint advances (0: free-running)",
            INT32,
            0,
            10**6,
            read_only=True,
            unit="us",
        ),  # fmt: skip
        ParamSpec(
            "MAV_SYS_ID", config.system_id, "MAVLink system id", INT32, 1, 254, read_only=True
        ),
        ParamSpec(
            "MAV_TYPE", M.MAV_TYPE_QUADROTOR, "MAVLink vehicle type", INT32, 0, 100, read_only=True
        ),
        ParamSpec(
            "SYS_AUTOSTART", 10016, "Airframe (PX4 none_iris)", INT32, 0, 10**7, read_only=True
        ),
        ParamSpec(
            "SYS_FAILURE_EN", 0, "Failure injection (MAV_CMD_INJECT_FAILURE): 0 off, 1 on (PX4)",
            INT32, 0, 1,
        ),
        ParamSpec(
            "MPC_XY_VEL_I_ACC", outer.vel_i_per_s2, "Velocity loop I", minimum=0.0, maximum=60.0
        ),
    ]
    for key, msg_id in (("ATT", M.MAVLINK_MSG_ID_ATTITUDE),
                        ("ATTQ", M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION),
                        ("LPOS", M.MAVLINK_MSG_ID_LOCAL_POSITION_NED),
                        ("GPOS", M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT),
                        ("IMU", M.MAVLINK_MSG_ID_HIGHRES_IMU),
                        ("ATTSP", M.MAVLINK_MSG_ID_ATTITUDE_TARGET)):  # fmt: skip
        specs.append(ParamSpec(f"QL_SR_{key}", DEFAULT_RATES_HZ[msg_id],
                               f"Stream rate of message {msg_id} (0: off)", minimum=0.0,
                               maximum=config.physics_rate_hz, unit="Hz"))  # fmt: skip
    return specs


_STREAM_PARAMS = {
    "QL_SR_ATT": M.MAVLINK_MSG_ID_ATTITUDE,
    "QL_SR_ATTQ": M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
    "QL_SR_LPOS": M.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    "QL_SR_GPOS": M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    "QL_SR_IMU": M.MAVLINK_MSG_ID_HIGHRES_IMU,
    "QL_SR_ATTSP": M.MAVLINK_MSG_ID_ATTITUDE_TARGET,
}


class Vehicle:
    """One simulated PX4 quadrotor: commander, navigator, controllers, plant, telemetry."""

    def __init__(self, config: VehicleConfig = VehicleConfig()) -> None:
        self.config = config
        self.dt_s = 1.0 / config.physics_rate_hz
        self.now_s = 0.0
        self._step_count = 0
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
        self._telemetry_delay: DelayLine[MavlinkMessage] = DelayLine(
            self.world.telemetry_latency_s)
        """Streamed telemetry on its way out (the world's latency)."""
        self.autopilot = Autopilot(config.quad, config.gains, config.outer,
                                   controller=CONTROLLER_NAMES[config.controller])  # fmt: skip
        self.params = ParameterTable(vehicle_parameter_specs(config))
        self.params.observe(self._on_param_changed)
        self.telemetry = TelemetryBuilder(self)
        self._builder_table = self.telemetry.builders()
        self.streams = StreamScheduler(self._builder_table.keys(),
                                       max_rate_hz=config.physics_rate_hz)  # fmt: skip
        self._outbox: list[Outgoing] = []

        self.armed = False
        self.mode: modes.Px4Mode = modes.POSCTL
        self.failsafe = False
        """True from an automatic (failsafe) mode change until the user picks a mode."""
        self.held = config.hold_until_armed
        self.landed = self.plant.on_ground
        self.has_taken_off = False
        self._landed_since_s = 0.0
        self.armed_since_s = 0.0
        self._prev_velocity: list[float] | None = None
        """Velocity before the last step (None before the first); accel is derived lazily."""
        self._last_velocity: tuple[float, ...] | list[float] = (0.0, 0.0, 0.0)
        self._feasible = True
        # Model constants the physics loop reads every step (QuadParams computes them).
        self._max_thrust_n = config.quad.max_thrust_n
        self._landed_below_thrust_n = 0.95 * config.quad.hover_thrust_n

        # Setpoints of the position-holding modes (paper frame) and the z ramp.
        self.z_ref = ZReference(float(self.estimate[Z]))
        self._hold_xy = (float(self.estimate[X]), float(self.estimate[Y]))
        self._hold_psi = float(self.estimate[PSI])
        self.rtl_phase = 0
        self._takeoff_target_m = 0.0
        self._takeoff_rel_m: float | None = None
        # Offboard.
        self.offboard_attitude: AttitudeSetpoint | None = None
        self.offboard_position: PositionSetpoint | None = None
        self.last_offboard_setpoint_s = -math.inf
        self._offboard_thrust_fraction = 0.0
        self._offboard_kind = "attitude"
        """Which setpoint message came last: it is the one flown."""
        self._offboard_ref_angles = (0.0, 0.0, 0.0)
        # Sticks (MANUAL_CONTROL), normalised: pitch fwd, roll right, throttle 0..1, yaw right.
        self._sticks = (0.0, 0.0, 0.5, 0.0)
        self._sticks_at_s = -math.inf
        # GCS link (heartbeats of MAV_TYPE_GCS peers), for the NAV_DLL_ACT failsafe.
        self.gcs_link_lost = False
        """A GCS was heard and then stayed silent for COM_DL_LOSS_T."""
        self._gcs_deadline_s = math.inf
        """When the GCS link counts as lost without another GCS heartbeat (inf: none seen)."""
        # Lockstep grant and command retry cache.
        self._lockstep_request_s = 0.0
        self._last_command: tuple[tuple, float] | None = None
        """(key, time) of the last accepted state-changing command, for retry detection."""
        self.home_ned_m = (0.0, 0.0, 0.0)
        self.set_home_here()
        self.counters: dict[str, int] = {"ignored_target": 0, "bad_setpoint": 0}
        # Signing: frames are verified by the runner's codecs; the vehicle decides on key
        # changes and tells the links what was refused.
        self._signing_change: SigningChange | None = None
        self._signing_rejected_announced = 0
        self._next_signing_notice_s = 0.0
        self._handlers: dict[str, Callable[[MavlinkMessage, str], None]] = {
            "HEARTBEAT": self._on_heartbeat,
            "COMMAND_LONG": self._on_command_long,
            "COMMAND_INT": self._on_command_int,
            "SET_MODE": self._on_set_mode,
            "PARAM_REQUEST_LIST": self._on_param_request_list,
            "PARAM_REQUEST_READ": self._on_param_request_read,
            "PARAM_SET": self._on_param_set,
            "MISSION_REQUEST_LIST": self._on_mission_request_list,
            "MISSION_COUNT": self._on_mission_count,
            "MISSION_CLEAR_ALL": self._on_mission_clear_all,
            "FILE_TRANSFER_PROTOCOL": self._on_ftp,
            "SET_ATTITUDE_TARGET": self._on_set_attitude_target,
            "SET_POSITION_TARGET_LOCAL_NED": self._on_set_position_target_local_ned,
            "TIMESYNC": self._on_timesync,
            "PING": self._on_ping,
            "MANUAL_CONTROL": self._on_manual_control,
            "SETUP_SIGNING": self._on_setup_signing,
        }

    # ==== time ====================================================================

    def advance_to(self, t_s: float) -> None:
        """Run physics steps until simulated time reaches ``t_s`` (never backwards)."""
        # Half a step of slack: float time must not skip or repeat a step.
        while self.now_s + 0.5 * self.dt_s <= t_s:
            n = self._quiet_steps(t_s)
            if n <= 1:
                self.step()
            elif self.mode is modes.OFFBOARD:
                self._offboard_in_the_air(n)
            elif self.armed:
                self._hold_in_the_air(n)
            else:
                self._rest(n)

    @property
    def truth_state(self) -> np.ndarray:
        """The plant's true 12-state (paper frame), for logs and tests; the controllers and
        the telemetry read ``estimate``."""
        return self.plant.state

    @property
    def world_active(self) -> bool:
        """The world is not calm: the plant steps through the world's kernels."""
        return not self.world.calm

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
            controls = self._control(state, dt)
            if controls is not None:
                self._feasible = plant.apply_controls(controls, dt)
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
                controls = self._control(self.estimate, dt)
                assert controls is not None  # _hold returns controls in a world
                self._feasible = world.mix(controls, plant)
            world.plant_step(plant, now, dt)
        self._finish_steps(1, self._last_velocity)

    def _finish_steps(self, steps: int, velocity_before: list[float] | tuple[float, ...]) -> None:
        """After ``steps`` physics steps: the clock, then the last step's detectors, timers
        and telemetry."""
        self._step_count += steps
        self.now_s = self._step_count * self.dt_s
        self._prev_velocity = velocity_before  # type: ignore[assignment]
        self._last_velocity = self.estimate[VX : VZ + 1 : 2].tolist()  # (vx, vy, vz)
        self._detect_landing()
        self._check_timers()
        delay = self._telemetry_delay
        if delay.active:
            for msg_id in self.streams.due(self.now_s):
                delay.push(self._builder_table[msg_id](), self.now_s)
            for message in delay.pop_due(self.now_s):
                self._emit(message)
            return
        for msg_id in self.streams.due(self.now_s):
            self._emit(self._builder_table[msg_id]())

    def _quiet_steps(self, t_s: float) -> int:
        """How many of the next steps up to ``t_s`` can run as one compiled call: the
        steps before the next telemetry deadline, in Hold in the air or disarmed. There
        every step is the same (``_hold``; motors off), and the landing detector and the
        timers have nothing to do until the ground contact changes (the kernels stop
        there); only the last step can emit telemetry (streamed or delayed). In a world
        that is not calm, Hold fuses the world too; disarmed there is no fused path.
        1 everywhere else."""
        plant = self.plant
        world_on = not self.world.calm
        if self.armed and self.mode is modes.OFFBOARD:
            if (world_on or self.held or self.landed or plant.on_ground
                    or self._offboard_angles() is None):  # fmt: skip
                return 1
        elif self.armed:
            if self.mode is not modes.AUTO_LOITER or self.landed or plant.on_ground:
                return 1
        elif world_on:
            return 1  # disarmed in a world: one ``_world_step`` at a time
        elif not self.held:
            resting = plant.on_ground and abs(plant.state[VZ]) < LANDED_MAX_VZ_M_S
            if self.landed != resting:
                return 1  # the land detector changes its mind this step
        dt = self.dt_s
        count = self._step_count
        earliest = min(self.streams.next_due_s, self._telemetry_delay.next_due_s)
        earliest -= DUE_TOLERANCE_S
        n = 1
        while (count + n) * dt < earliest and (count + n) * dt + 0.5 * dt <= t_s:
            n += 1
        if self.armed and self.mode is modes.OFFBOARD and n > 1:
            # The timers must have nothing to do before the last step: the GCS and
            # offboard-loss deadlines stay ahead of it (both only ever come closer).
            end = (count + n) * dt
            if end > self._gcs_deadline_s or (
                    end - self.last_offboard_setpoint_s > self.params["COM_OF_LOSS_T"]):  # fmt: skip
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

    def _hold_in_the_air(self, n: int) -> None:
        """``n`` steps of ``step()`` in Hold in the air (see ``_quiet_steps``)."""
        up, down = self.params["MPC_TKO_SPEED"], self.config.outer.descent_speed_m_s
        if not self.world.calm:
            done, self._feasible, velocity_before = self.world.hold_steps(
                self.autopilot, self.plant, self.estimate, self._hold_xy, self._hold_psi,
                self.z_ref, up, down, self.dt_s, self._step_count, n,
            )  # fmt: skip
        else:
            done, self._feasible, velocity_before = self.autopilot.hold_steps(
                self.plant, self._hold_xy, self._hold_psi, self.z_ref, up, down, self.dt_s, n
            )
        self._finish_steps(done, velocity_before)

    def _offboard_angles(self) -> tuple[float, float, float] | None:
        """The attitude OFFBOARD flies when it is a fixed one for every step (an attitude
        setpoint with angles, flown last); None otherwise (position, rates only)."""
        att = self.offboard_attitude
        if att is None or att.angles_rad is None or (
                self.offboard_position is not None and self._offboard_kind == "position"):  # fmt: skip
            return None
        return att.angles_rad

    def _offboard_in_the_air(self, n: int) -> None:
        """``n`` steps of ``step()`` in OFFBOARD on an attitude setpoint (see
        ``_quiet_steps``): ``_control_offboard`` and the plant in one compiled call."""
        att = self.offboard_attitude
        angles = self._offboard_angles()
        assert att is not None and angles is not None
        phi, theta, psi = angles
        self._offboard_ref_angles = angles
        rates = att.rates_rad_s
        rate_ff = (rates[0] or 0.0, rates[1] or 0.0, rates[2] or 0.0)
        thrust = self._offboard_thrust_fraction * self._max_thrust_n
        done, self._feasible, velocity_before = track_steps(
            self.autopilot, self.plant, (phi, theta, wrap_angle(psi)), rate_ff, thrust,
            self.dt_s, n)  # fmt: skip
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
        This vehicle is left as it was.
        """
        scratch = Vehicle(self.config)
        scratch._arm(force=True)
        for mode in (modes.AUTO_TAKEOFF, modes.MANUAL):  # fused hold step, plain track
            scratch.request_mode(mode)
            scratch.advance_to(scratch.now_s + 2 * scratch.dt_s)
        scratch._hold_in_the_air(2)  # Hold's fused steps (in a world: with the world)
        track_steps(scratch.autopilot, scratch.plant, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0,
                    scratch.dt_s, 2)  # OFFBOARD's fused attitude steps  # fmt: skip
        scratch.autopilot.tilt_for_acceleration(0.0, 0.0, 0.0)

    def take_lockstep_request_s(self) -> float:
        """Simulated time clients asked to advance by since the last call (lockstep)."""
        request, self._lockstep_request_s = self._lockstep_request_s, 0.0
        return request

    def next_deadline_s(self) -> float:
        """The next simulated time something is due to go out (for a runner's sleep)."""
        return min(self.streams.next_due_s, self._telemetry_delay.next_due_s)

    def drain(self) -> list[Outgoing]:
        out, self._outbox = self._outbox, []
        return out

    def _emit(self, message: MavlinkMessage, link: str | None = None) -> None:
        self._outbox.append(Outgoing(message, link))

    def emit_heartbeat(self) -> None:
        """An extra HEARTBEAT now (a lockstep runner's keep-alive while time stands still)."""
        self._emit(self.telemetry.heartbeat())

    def statustext(self, severity: int, text: str) -> None:
        """STATUSTEXT to every link (50 chars; longer texts are cut, not chunked)."""
        self._emit(M.MAVLink_statustext_message(severity, text.encode("ascii", "replace")[:50]))

    # ==== flight control ==========================================================

    def _sticks_now(self) -> tuple[float, float, float, float] | None:
        if self.now_s - self._sticks_at_s > STICK_TIMEOUT_S:
            return None
        return self._sticks

    def _control(self, state: np.ndarray, dt: float) -> np.ndarray | None:
        """U1..U4 for this step; None when the mode stepped the plant itself (``_hold``)."""
        mode = self.mode
        if mode is modes.OFFBOARD:
            return self._control_offboard(state, dt)
        ap = self.autopilot
        outer = self.config.outer
        up, down = self.params["MPC_TKO_SPEED"], outer.descent_speed_m_s
        sticks = self._sticks_now()
        # Modes are the canonical px4_modes instances: compared by identity (a dataclass
        # == per candidate, every physics step, cost more than the rest of this dispatch).
        if mode is modes.MANUAL or mode is modes.STABILIZED:
            tilt = ap.outer.max_tilt_rad
            if sticks is None:
                if self.landed:
                    return ap.idle()
                thrust = self.config.quad.hover_thrust_n
                phi, theta = 0.0, 0.0
            else:
                pitch_fwd, roll_right, throttle, yaw_right = sticks
                if self.landed and throttle < 0.1:
                    return ap.idle()
                phi, theta = roll_right * tilt, pitch_fwd * tilt
                hover = self.config.quad.hover_thrust_n
                top = self.config.quad.max_thrust_n
                thrust = (throttle * 2 * hover if throttle <= 0.5
                          else hover + (throttle - 0.5) * 2 * (top - hover))  # fmt: skip
                self._hold_psi = wrap_angle(self._hold_psi - yaw_right * 1.5 * dt)
            return ap.track(state, phi, theta, self._hold_psi, dt, thrust_n=thrust)
        if mode is modes.ALTCTL or mode is modes.POSCTL:
            if sticks is not None:
                pitch_fwd, roll_right, throttle, yaw_right = sticks
                climb = _deadband(2.0 * (throttle - 0.5), 0.1)
                self.z_ref.target_m = (self.z_ref.z_m + climb * (up if climb > 0 else down)
                                       * 0.5)  # fmt: skip
                self._hold_psi = wrap_angle(self._hold_psi - yaw_right * 1.5 * dt)
            else:
                pitch_fwd = roll_right = 0.0
            if self.landed and self.z_ref.target_m <= state[Z] + 0.05:
                self._reset_hold(state)
                return ap.idle()
            if mode is modes.POSCTL and abs(pitch_fwd) <= 0.05 and abs(roll_right) <= 0.05:
                return self._hold(up, down, dt)
            self.z_ref.advance(up, down, dt)
            psi = self._hold_psi
            if mode is modes.ALTCTL:
                tilt = ap.outer.max_tilt_rad
                return ap.track(
                    state, roll_right * tilt, pitch_fwd * tilt, psi, dt, z_ref=self.z_ref
                )
            if abs(pitch_fwd) > 0.05 or abs(roll_right) > 0.05:
                speed = ap.outer.max_speed_xy_m_s
                c, s = math.cos(psi), math.sin(psi)
                # forward/right sticks -> NWU velocity (right is -left).
                vx = speed * (pitch_fwd * c + roll_right * s)
                vy = speed * (pitch_fwd * s - roll_right * c)
                self._hold_xy = (float(state[X]), float(state[Y]))
                phi, theta = ap.velocity_to_tilt(state, vx, vy, psi, dt)
            else:
                phi, theta = self._hold_position_tilt(state, psi, dt)
            return ap.track(state, phi, theta, psi, dt, z_ref=self.z_ref)
        if mode is modes.AUTO_TAKEOFF:
            self.z_ref.target_m = self._takeoff_target_m
            return self._hold(up, down, dt)
        if mode is modes.AUTO_LAND:
            if self.landed:
                return ap.idle()
            self.z_ref.target_m = -1.0  # below the ground: keep descending until touchdown
            return self._hold(up, self.params["MPC_LAND_SPEED"], dt)
        if mode is modes.AUTO_RTL:
            return self._control_rtl(state, dt, up, down)
        # AUTO.LOITER (Hold) and anything else: hold where we are.
        if self.landed and self.z_ref.target_m <= state[Z] + 0.05:
            self._reset_hold(state)
            return ap.idle()
        return self._hold(up, down, dt)

    def _hold(self, up: float, down: float, dt: float) -> np.ndarray | None:
        """Hold position and heading, z on its ramp. In the calm world this steps the
        plant too (one compiled call: the modes that fly themselves spend most of their
        time here) and returns None; in any other world it returns the controls."""
        if not self.world.calm:
            return self.autopilot.hold_controls(self.estimate, self._hold_xy, self._hold_psi,
                                                self.z_ref, up, down, dt)  # fmt: skip
        _, self._feasible, _ = self.autopilot.hold_steps(self.plant, self._hold_xy,
                                                         self._hold_psi, self.z_ref, up, down,
                                                         dt)  # fmt: skip
        return None

    def _hold_position_tilt(self, state: np.ndarray, psi: float, dt: float
                            ) -> tuple[float, float]:  # fmt: skip
        vx, vy = self.autopilot.position_to_velocity(state, *self._hold_xy)
        return self.autopilot.velocity_to_tilt(state, vx, vy, psi, dt)

    def _control_rtl(self, state: np.ndarray, dt: float, up: float, down: float) -> np.ndarray:
        ap = self.autopilot
        home_x, home_y_ned, _ = self.home_ned_m
        home_xy = (home_x, -home_y_ned)
        if self.rtl_phase == 0:  # climb to the return altitude
            self.z_ref.target_m = max(self.z_ref.target_m, self.params["RTL_RETURN_ALT"])
            self.z_ref.advance(up, down, dt)
            if self.z_ref.settled and abs(state[Z] - self.z_ref.z_m) < 0.3:
                self.rtl_phase = 1
            phi, theta = self._hold_position_tilt(state, self._hold_psi, dt)
        elif self.rtl_phase == 1:  # fly home
            self._hold_xy = home_xy
            self.z_ref.advance(up, down, dt)
            phi, theta = self._hold_position_tilt(state, self._hold_psi, dt)
            if math.hypot(state[X] - home_xy[0], state[Y] - home_xy[1]) < 0.5:
                self.rtl_phase = 2
                self.statustext(SEV_INFO, "RTL: landing at home")
        else:  # land
            if self.landed:
                return ap.idle()
            self.z_ref.target_m = -1.0
            self.z_ref.advance(up, self.params["MPC_LAND_SPEED"], dt)
            phi, theta = self._hold_position_tilt(state, self._hold_psi, dt)
        return ap.track(state, phi, theta, self._hold_psi, dt, z_ref=self.z_ref)

    def _control_offboard(self, state: np.ndarray, dt: float) -> np.ndarray:
        ap = self.autopilot
        pos = self.offboard_position
        att = self.offboard_attitude
        if pos is not None and (att is None or self._offboard_kind == "position"):
            up, down = self.params["MPC_TKO_SPEED"], self.config.outer.descent_speed_m_s
            psi = self._hold_psi if pos.yaw_rad is None else pos.yaw_rad
            if pos.position_m is not None:
                self._hold_xy = pos.position_m[:2]
                self.z_ref.target_m = pos.position_m[2]
                phi, theta = self._hold_position_tilt(state, psi, dt)
            else:
                assert pos.velocity_m_s is not None
                vx, vy, vz = pos.velocity_m_s
                self._hold_xy = (float(state[X]), float(state[Y]))
                self.z_ref.target_m = self.z_ref.z_m + vz * dt  # ramps at vz
                phi, theta = ap.velocity_to_tilt(state, vx, vy, psi, dt)
            if self.landed and self.z_ref.target_m <= state[Z] + 0.05:
                return ap.idle()
            self.z_ref.advance(up, down, dt)
            return ap.track(state, phi, theta, psi, dt, z_ref=self.z_ref)
        if att is None:  # cannot happen: OFFBOARD needs a setpoint to be entered
            return ap.track(state, 0.0, 0.0, self._hold_psi, dt, z_ref=self.z_ref)
        rates = att.rates_rad_s
        if att.angles_rad is not None:
            phi, theta, psi = att.angles_rad
        else:
            # Rates only: integrate a reference attitude so the angle loop tracks rates.
            phi, theta, psi = self._offboard_ref_angles
            phi += (rates[0] or 0.0) * dt
            theta += (rates[1] or 0.0) * dt
            psi = wrap_angle(psi + (rates[2] or 0.0) * dt)
            limit = math.radians(80.0)
            phi, theta = max(-limit, min(limit, phi)), max(-limit, min(limit, theta))
        self._offboard_ref_angles = (phi, theta, psi)
        rate_ff = (rates[0] or 0.0, rates[1] or 0.0, rates[2] or 0.0)
        thrust = self._offboard_thrust_fraction * self._max_thrust_n
        return ap.track(state, phi, theta, psi, dt, thrust_n=thrust, rates_rad_s=rate_ff)

    def _reset_hold(self, state: np.ndarray) -> None:
        """Hold here: position, heading and altitude setpoints from the current state."""
        self._hold_xy = (float(state[X]), float(state[Y]))
        self._hold_psi = float(state[PSI])
        self.z_ref.reset(float(state[Z]))

    # ==== detectors and timers ====================================================

    def _detect_landing(self) -> None:
        """Ground contact with a thrust below hover is 'landed' (PX4's land detector
        looks for low thrust and no vertical motion)."""
        if self.held:
            self.landed = False
            return
        plant = self.plant
        ground = plant.on_ground and abs(plant.state[VZ]) < LANDED_MAX_VZ_M_S
        low_thrust = self.autopilot.thrust_n < self._landed_below_thrust_n
        landed = ground and (not self.armed or low_thrust)
        if landed and not self.landed:
            self._landed_since_s = self.now_s
            if self.armed and self.has_taken_off:
                self.statustext(SEV_INFO, "Landing detected")
        elif not landed and self.landed and self.armed:
            self.has_taken_off = True
        self.landed = landed

    def _check_timers(self) -> None:
        if self.now_s > self._gcs_deadline_s:
            self._gcs_link_lost()
        if not self.armed:
            return
        now = self.now_s
        if self.landed:
            if self.has_taken_off:
                limit = self.params["COM_DISARM_LAND"]
                if limit > 0.0 and now - self._landed_since_s >= limit:
                    self._disarm("Disarmed by landing")
                    return
            else:
                limit = self.params["COM_DISARM_PRFLT"]
                if limit > 0.0 and now - max(self.armed_since_s, self._landed_since_s) >= limit:
                    self._disarm("Disarmed by auto preflight disarming")
                    return
        if self.mode is modes.AUTO_TAKEOFF and self.z_ref.settled and self._takeoff_target_m > 0:
            if abs(self.estimate[Z] - self._takeoff_target_m) < 0.15:
                self.statustext(SEV_INFO, "Takeoff complete")
                self._last_command = None
                self._set_mode(modes.AUTO_LOITER, announce=True)
        if self.mode is modes.OFFBOARD and not self._offboard_signal_ok():
            self._offboard_lost()

    def _offboard_signal_ok(self) -> bool:
        return self.now_s - self.last_offboard_setpoint_s <= self.params["COM_OF_LOSS_T"]

    def _offboard_lost(self) -> None:
        self._last_command = None
        action = int(self.params["COM_OBL_RC_ACT"])
        name = OFFBOARD_LOSS_ACTIONS.get(action, "Hold")
        self.statustext(SEV_CRITICAL, f"Failsafe: offboard lost, action: {name}")
        target = {0: modes.POSCTL, 1: modes.ALTCTL, 2: modes.STABILIZED, 3: modes.AUTO_RTL,
                  4: modes.AUTO_LAND, 5: modes.AUTO_LOITER}.get(action)  # fmt: skip
        if action in (6, 7):
            self._set_mode(modes.AUTO_LOITER, announce=False)
            self._disarm("Disarmed by failsafe", announce=True)
        else:
            self._set_mode(target or modes.AUTO_LOITER, announce=True)
        self.failsafe = True

    def _gcs_link_lost(self) -> None:
        """PX4 commander: "Data link lost" once a GCS stays silent for COM_DL_LOSS_T; the
        NAV_DLL_ACT failsafe only in the air (armed), and never to interrupt a landing or
        a return already under way."""
        self._gcs_deadline_s = math.inf
        self.gcs_link_lost = True
        self.statustext(SEV_CRITICAL, "Data link lost")
        action = int(self.params["NAV_DLL_ACT"])
        if not self.armed or action == 0:
            return
        if self.mode in (modes.AUTO_LAND, modes.AUTO_RTL) and action not in (5, 6):
            return
        self._last_command = None
        name = GCS_LOSS_ACTIONS.get(action, "Hold")
        self.statustext(SEV_CRITICAL, f"Failsafe: GCS link lost, action: {name}")
        if action in (5, 6):
            self._set_mode(modes.AUTO_LOITER, announce=False)
            self._disarm("Disarmed by failsafe", announce=True)
        else:
            target = {2: modes.AUTO_RTL, 3: modes.AUTO_LAND}.get(action, modes.AUTO_LOITER)
            self._set_mode(target, announce=True)
        self.failsafe = True

    # ==== arming and modes ========================================================

    def prearm_failure(self) -> str | None:
        """Why arming would be refused now, or None (PX4 HealthAndArmingChecks, trimmed)."""
        if self.failsafe:
            return "Arming denied: failsafe active"
        if not self.landed and not self.held:
            return "Arming denied: vehicle not landed"
        if self.mode is modes.OFFBOARD and not self._offboard_signal_ok():
            return "Arming denied: no offboard signal"
        if self.mode is modes.AUTO_LAND:
            return "Arming denied: not in a valid mode"
        if not self.plant.state[Z] >= -1e-6:
            return "Arming denied: below ground"
        return None

    def _arm(self, force: bool) -> int:
        if self.armed:
            return M.MAV_RESULT_ACCEPTED
        reason = None if force else self.prearm_failure()
        if reason is not None:
            self.statustext(SEV_CRITICAL, reason)
            return M.MAV_RESULT_DENIED
        self.armed = True
        self.armed_since_s = self.now_s
        self.has_taken_off = not self.landed
        self.autopilot.reset()
        state = self.estimate
        if self.held:
            self.held = False
        else:
            self.set_home_here()
        self._reset_hold(state)
        if self.mode is modes.AUTO_TAKEOFF:
            self._start_takeoff(self._takeoff_rel_m)
        self.statustext(SEV_INFO, "Armed by external command")
        return M.MAV_RESULT_ACCEPTED

    def _disarm_request(self, force: bool) -> int:
        """A client's disarm: refused in the air unless forced (PX4 commander)."""
        if self.armed and not force and not self.landed:
            self.statustext(SEV_CRITICAL, "Disarming denied: not landed")
            return M.MAV_RESULT_DENIED
        return self._disarm("Disarmed by external command")

    def _disarm(self, reason: str, *, announce: bool = True) -> int:
        if not self.armed:
            return M.MAV_RESULT_ACCEPTED
        self._last_command = None
        self.armed = False
        self.has_taken_off = False
        self.autopilot.off()
        if announce:
            self.statustext(SEV_INFO, reason)
        return M.MAV_RESULT_ACCEPTED

    def request_mode(self, mode: modes.Px4Mode | None) -> int:
        """A client asks for ``mode``: MAV_RESULT for the ACK, STATUSTEXT on refusal."""
        if mode is None or mode not in SUPPORTED_MODES:
            name = "unknown" if mode is None else mode.name
            self.statustext(SEV_CRITICAL, f"Mode {name} not available")
            return M.MAV_RESULT_DENIED if mode is not None else M.MAV_RESULT_UNSUPPORTED
        if mode is self.mode:
            self.failsafe = False
            return M.MAV_RESULT_ACCEPTED
        if mode is modes.OFFBOARD and not self._offboard_signal_ok():
            self.statustext(SEV_CRITICAL, "Switching to Offboard denied: no offboard signal")
            return M.MAV_RESULT_DENIED
        if mode is modes.AUTO_TAKEOFF:
            self._set_mode(mode, announce=True)
            self._start_takeoff(None)
            return M.MAV_RESULT_ACCEPTED
        self._set_mode(mode, announce=True)
        self.failsafe = False
        return M.MAV_RESULT_ACCEPTED

    def _set_mode(self, mode: modes.Px4Mode, *, announce: bool) -> None:
        if mode is self.mode:
            return
        state = self.estimate
        previous = self.mode
        self.mode = mode
        # Every mode starts holding where the vehicle is; a takeoff in progress ends.
        self._hold_xy = (float(state[X]), float(state[Y]))
        self._hold_psi = float(state[PSI])
        self.z_ref.reset(float(state[Z]))
        if previous is modes.OFFBOARD or mode is modes.OFFBOARD:
            self.autopilot.reset()
        if mode is modes.OFFBOARD:
            self._offboard_ref_angles = (float(state[PHI]), float(state[THETA]),
                                         float(state[PSI]))  # fmt: skip
        if mode is modes.AUTO_RTL:
            self.rtl_phase = 0
        if announce:
            self.statustext(SEV_INFO, f"Mode: {mode.name}")

    def _start_takeoff(self, altitude_m: float | None) -> None:
        home_up = -self.home_ned_m[2]
        self._takeoff_rel_m = altitude_m
        rel = self.params["MIS_TAKEOFF_ALT"] if altitude_m is None else altitude_m
        self._takeoff_target_m = max(home_up + rel, float(self.estimate[Z]))
        self.z_ref.reset(float(self.estimate[Z]), self._takeoff_target_m)

    def set_home_here(self) -> None:
        """Home is where the vehicle is, on the ground plane (PX4 sets it at arming)."""
        s = self.estimate
        self.home_ned_m = (float(s[X]), float(-s[Y]), 0.0)

    def _on_param_changed(self, name: str, value: float) -> None:
        if name.startswith("QL_") and name[3:].split("_")[0] in ("Z", "PHI", "THE", "PSI"):
            channels = []
            for ch in ("Z", "PHI", "THE", "PSI"):
                lam, alpha, c = gain_param_names(ch)
                old: SuperTwistingGains = getattr(
                    self.autopilot.hosmc.gains, {"THE": "theta"}.get(ch, ch.lower())
                )
                channels.append(replace(old, lam=self.params[lam], alpha=self.params[alpha],
                                        surface_c_per_s=self.params[c]))  # fmt: skip
            self.autopilot.set_gains(HosmcGains(*channels))
        elif name in _STREAM_PARAMS:
            self.streams.set_rate_hz(_STREAM_PARAMS[name], value, self.now_s)
        elif name == "MPC_XY_P":
            self.autopilot.outer = replace(self.autopilot.outer, pos_p_per_s=value)
        elif name == "MPC_XY_VEL_P_ACC":
            self.autopilot.outer = replace(self.autopilot.outer, vel_p_per_s=value)
        elif name == "MPC_XY_VEL_I_ACC":
            self.autopilot.outer = replace(self.autopilot.outer, vel_i_per_s2=value)
        elif name == "MPC_XY_VEL_MAX":
            self.autopilot.outer = replace(self.autopilot.outer, max_speed_xy_m_s=value)
        elif name == "MPC_TILTMAX_AIR":
            self.autopilot.outer = replace(self.autopilot.outer,
                                           max_tilt_rad=math.radians(value))  # fmt: skip

    # ==== incoming messages =======================================================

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

    def _on_heartbeat(self, msg: MavlinkMessage, link: str) -> None:
        """A GCS's heartbeat is its proof of life (PX4 tracks MAV_TYPE_GCS heartbeats)."""
        if msg.type != M.MAV_TYPE_GCS:
            return
        if self.gcs_link_lost:
            self.gcs_link_lost = False
            self.statustext(SEV_INFO, "Data link regained")
        self._gcs_deadline_s = self.now_s + self.params["COM_DL_LOSS_T"]

    def _targets_us(self, target_system: int, target_component: int | None = None) -> bool:
        ok = target_system in (0, self.config.system_id) and (
            target_component is None or target_component in (0, self.config.component_id)
        )
        if not ok:
            self.counters["ignored_target"] += 1
        return ok

    # --- commands ---

    def _on_command_long(self, msg: MavlinkMessage, link: str) -> None:
        if not self._targets_us(msg.target_system, msg.target_component):
            return
        params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6,
                  msg.param7)  # fmt: skip
        self._command(_Command(msg.command, params, (msg.get_srcSystem(), msg.get_srcComponent()),
                               link))  # fmt: skip

    def _on_command_int(self, msg: MavlinkMessage, link: str) -> None:
        if not self._targets_us(msg.target_system, msg.target_component):
            return
        params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.x / 1e7, msg.y / 1e7,
                  msg.z)  # fmt: skip
        self._command(_Command(msg.command, params, (msg.get_srcSystem(), msg.get_srcComponent()),
                               link))  # fmt: skip

    def _ack(self, cmd: _Command, result: int) -> None:
        self._emit(M.MAVLink_command_ack_message(cmd.command, result, 0, 0, *cmd.source), cmd.link)

    _STATEFUL_COMMANDS = frozenset((
        M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_CMD_DO_SET_MODE, M.MAV_CMD_NAV_TAKEOFF,
        M.MAV_CMD_NAV_LAND, M.MAV_CMD_NAV_RETURN_TO_LAUNCH,
    ))  # fmt: skip

    def _command(self, cmd: _Command) -> None:
        key = None
        if cmd.command in self._STATEFUL_COMMANDS:
            key = (
                cmd.source,
                cmd.command,
                tuple("nan" if math.isnan(p) else p for p in cmd.params),
            )
            last = self._last_command
            if last is not None and last[0] == key and self.now_s - last[1] <= DUPLICATE_WINDOW_S:
                self._ack(cmd, M.MAV_RESULT_ACCEPTED)  # a retry: same answer, not run again
                return
        if cmd.command == MAV_CMD_LOCKSTEP_STEP:
            self._lockstep_step(cmd)
            return
        result, after = self._execute(cmd)
        self._ack(cmd, result)
        for message in after:
            self._emit(message, cmd.link)
        if key is not None:
            # Only the last accepted state change can be retried; anything else since
            # (another command, a failsafe) makes a repeat a new request.
            self._last_command = (key, self.now_s) if result == M.MAV_RESULT_ACCEPTED else None

    def _execute(self, cmd: _Command) -> tuple[int, list[MavlinkMessage]]:
        """Run a command: (MAV_RESULT, messages to send after the ACK)."""
        p = cmd.params
        c = cmd.command
        if c == M.MAV_CMD_COMPONENT_ARM_DISARM:
            force = any(abs(p[1] - magic) < 0.5 for magic in FORCE_MAGIC)
            if p[0] >= 0.5:
                return self._arm(force), []
            return self._disarm_request(force), []
        if c == M.MAV_CMD_DO_SET_MODE:
            if not (int(_finite_or(p[0], 0)) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
                self.statustext(SEV_CRITICAL, "Only custom (PX4) modes are supported")
                return M.MAV_RESULT_DENIED, []
            return self.request_mode(modes.find_mode(int(_finite_or(p[1], 0)),
                                                     int(_finite_or(p[2], 0)))), []  # fmt: skip
        if c == M.MAV_CMD_NAV_TAKEOFF:
            home_alt = self.config.home_alt_m
            rel = p[6] - home_alt if math.isfinite(p[6]) and p[6] > home_alt else None
            if self.mode is not modes.AUTO_TAKEOFF:
                self._set_mode(modes.AUTO_TAKEOFF, announce=True)
            self.failsafe = False
            self._start_takeoff(rel)
            return M.MAV_RESULT_ACCEPTED, []
        if c == M.MAV_CMD_NAV_LAND:
            return self.request_mode(modes.AUTO_LAND), []
        if c == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return self.request_mode(modes.AUTO_RTL), []
        if c == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            msg_id = int(_finite_or(p[0], -1))
            ok = msg_id >= 0 and self.streams.set_interval_us(msg_id, _finite_or(p[1], 0),
                                                              self.now_s)  # fmt: skip
            return (M.MAV_RESULT_ACCEPTED if ok else M.MAV_RESULT_FAILED), []
        if c == M.MAV_CMD_GET_MESSAGE_INTERVAL:
            msg_id = int(_finite_or(p[0], -1))
            if msg_id not in self.streams.streamable:
                return M.MAV_RESULT_FAILED, []
            return M.MAV_RESULT_ACCEPTED, [M.MAVLink_message_interval_message(
                msg_id, self.streams.interval_us(msg_id))]  # fmt: skip
        if c == M.MAV_CMD_REQUEST_MESSAGE:
            builder = self.telemetry.requestable().get(int(_finite_or(p[0], -1)))
            if builder is None:
                return M.MAV_RESULT_UNSUPPORTED, []
            return M.MAV_RESULT_ACCEPTED, [builder()]
        if c == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            return M.MAV_RESULT_ACCEPTED, [self.telemetry.autopilot_version()]
        if c == M.MAV_CMD_GET_HOME_POSITION:
            return M.MAV_RESULT_ACCEPTED, [self.telemetry.home_position()]
        if c == M.MAV_CMD_INJECT_FAILURE:
            return self._inject_failure(p), []
        if c == M.MAV_CMD_RUN_PREARM_CHECKS:
            reason = self.prearm_failure()
            self.statustext(SEV_INFO if reason is None else SEV_CRITICAL,
                            reason or "Preflight checks passed")  # fmt: skip
            return M.MAV_RESULT_ACCEPTED, []
        return M.MAV_RESULT_UNSUPPORTED, []

    def _inject_failure(self, p: tuple[float, ...]) -> int:
        """MAV_CMD_INJECT_FAILURE as PX4: only with SYS_FAILURE_EN = 1; motors OFF/OK act
        through the world's motor-fault mechanism (the controllers are not told)."""
        if int(self.params["SYS_FAILURE_EN"]) != 1:
            self.statustext(SEV_CRITICAL, "Failure injection disabled (SYS_FAILURE_EN)")
            return M.MAV_RESULT_DENIED
        result, rotors, scale = motor_failure_request(p[0], p[1], p[2])
        if result != M.MAV_RESULT_ACCEPTED:
            return result
        self.world.set_motor_scale(rotors, scale)
        which = "all motors" if len(rotors) > 1 else f"motor {rotors[0] + 1}"
        self.statustext(SEV_WARNING, f"Failure injected: {which} {'off' if scale == 0 else 'ok'}")
        return M.MAV_RESULT_ACCEPTED

    def _lockstep_step(self, cmd: _Command) -> None:
        period = self.config.lockstep_period_s
        if period is None:
            self.statustext(SEV_WARNING, "Step command needs --lockstep")
            self._ack(cmd, M.MAV_RESULT_DENIED)
            return
        seconds = cmd.params[0]
        if not (math.isfinite(seconds) and seconds > 0.0):
            seconds = period
        # Advance now so the ACK follows the telemetry of the step it confirms.
        self.advance_to(self.now_s + min(seconds, 60.0))
        self._ack(cmd, M.MAV_RESULT_ACCEPTED)

    def _on_set_mode(self, msg: MavlinkMessage, link: str) -> None:
        if not self._targets_us(msg.target_system):
            return
        # PX4 turns SET_MODE into a DO_SET_MODE command and ACKs it as one (contract §4).
        main, sub = modes.decode_custom_mode(msg.custom_mode)
        params = (float(msg.base_mode), float(main), float(sub), 0.0, 0.0, 0.0, 0.0)
        source = (msg.get_srcSystem(), msg.get_srcComponent())
        cmd = _Command(M.MAV_CMD_DO_SET_MODE, params, source, link)
        self._command(cmd)

    # --- parameters, mission, ftp ---

    def _on_param_request_list(self, msg: MavlinkMessage, link: str) -> None:
        if self._targets_us(msg.target_system, msg.target_component):
            for m in self.params.handle_request_list():
                self._emit(m, link)

    def _on_param_request_read(self, msg: MavlinkMessage, link: str) -> None:
        if self._targets_us(msg.target_system, msg.target_component):
            for m in self.params.handle_request_read(msg):
                self._emit(m, link)

    def _on_param_set(self, msg: MavlinkMessage, link: str) -> None:
        if self._targets_us(msg.target_system, msg.target_component):
            for m in self.params.handle_set(msg):
                # PARAM_VALUE goes to every link (devguide: the drone broadcasts it).
                self._emit(m, None if m.get_type() == "PARAM_VALUE" else link)

    def _on_mission_request_list(self, msg: MavlinkMessage, link: str) -> None:
        if self._targets_us(msg.target_system, msg.target_component):
            self._emit(M.MAVLink_mission_count_message(msg.get_srcSystem(), msg.get_srcComponent(),
                                                       0, msg.mission_type), link)  # fmt: skip

    def _on_mission_count(self, msg: MavlinkMessage, link: str) -> None:
        if self._targets_us(msg.target_system, msg.target_component):
            result = M.MAV_MISSION_ACCEPTED if msg.count == 0 else M.MAV_MISSION_UNSUPPORTED
            self._emit(M.MAVLink_mission_ack_message(msg.get_srcSystem(), msg.get_srcComponent(),
                                                     result, msg.mission_type), link)  # fmt: skip

    def _on_mission_clear_all(self, msg: MavlinkMessage, link: str) -> None:
        if self._targets_us(msg.target_system, msg.target_component):
            self._emit(M.MAVLink_mission_ack_message(msg.get_srcSystem(), msg.get_srcComponent(),
                                                     M.MAV_MISSION_ACCEPTED, msg.mission_type),
                       link)  # fmt: skip

    def _on_ftp(self, msg: MavlinkMessage, link: str) -> None:
        """MAVLink FTP: NAK everything, so MAVProxy falls back to PARAM_REQUEST_LIST at once
        (contract §3). Payload: seq u16, session, opcode, size, req_opcode, burst, pad, offset
        u32, data."""
        if not self._targets_us(msg.target_system, msg.target_component):
            return
        payload = bytes(msg.payload)
        if len(payload) < 12:
            return
        seq = int.from_bytes(payload[0:2], "little")
        session, opcode = payload[2], payload[3]
        open_ops = (4, 6, 7, 13)  # OpenFileRO, CreateFile, OpenFileWO, ListDirectory-ish
        error = 10 if opcode in open_ops else 7  # ERR_FileNotFound / ERR_UnknownCommand
        reply = bytearray(251)
        reply[0:2] = ((seq + 1) & 0xFFFF).to_bytes(2, "little")
        reply[2] = session
        reply[3] = 129  # OP_Nack
        reply[4] = 1  # size: one error byte
        reply[5] = opcode
        reply[12] = error
        self._emit(M.MAVLink_file_transfer_protocol_message(
            0, msg.get_srcSystem(), msg.get_srcComponent(), list(reply)), link)  # fmt: skip

    # --- offboard ---

    def _on_set_attitude_target(self, msg: MavlinkMessage, link: str) -> None:
        if not self._targets_us(msg.target_system, msg.target_component):
            return
        setpoint = decode_attitude_target(msg)
        if setpoint is None:
            self.counters["bad_setpoint"] += 1
            return
        if setpoint.angles_rad is None and all(r is None for r in setpoint.rates_rad_s):
            return  # thrust only: not a setpoint PX4 takes as proof of life
        self._receive_setpoint("attitude", setpoint)

    def _receive_setpoint(self, kind: str, setpoint: AttitudeSetpoint | PositionSetpoint) -> None:
        """A valid setpoint: flown from this step on (a world's setpoint latency is on the
        way from the controllers to the motors), proof of life, the lockstep grant."""
        if isinstance(setpoint, AttitudeSetpoint):
            self.offboard_attitude = setpoint
            if setpoint.thrust_fraction is not None:
                self._offboard_thrust_fraction = setpoint.thrust_fraction
        else:
            self.offboard_position = setpoint
        self._offboard_kind = kind
        self.last_offboard_setpoint_s = self.now_s
        if self.config.lockstep_period_s is not None:
            self._lockstep_request_s += self.config.lockstep_period_s

    def _on_set_position_target_local_ned(self, msg: MavlinkMessage, link: str) -> None:
        if not self._targets_us(msg.target_system, msg.target_component):
            return
        if msg.coordinate_frame != M.MAV_FRAME_LOCAL_NED:
            self.counters["bad_setpoint"] += 1
            return
        mask = msg.type_mask
        pos = None if mask & _IGN_POS else (msg.x, -msg.y, -msg.z)
        vel = None if mask & _IGN_VEL else (msg.vx, -msg.vy, -msg.vz)
        yaw = None if mask & _IGN_YAW else -msg.yaw
        values = [*(pos or ()), *(vel or ()), *([] if yaw is None else [yaw])]
        if (pos is None and vel is None) or not all(math.isfinite(v) for v in values):
            self.counters["bad_setpoint"] += 1
            return
        self._receive_setpoint("position", PositionSetpoint(pos, vel, yaw))

    def _on_manual_control(self, msg: MavlinkMessage, link: str) -> None:
        if not self._targets_us(msg.target):
            return
        clip = lambda v, lo, hi: max(lo, min(hi, v))  # noqa: E731
        self._sticks = (clip(msg.x / 1000.0, -1, 1), clip(msg.y / 1000.0, -1, 1),
                        clip(msg.z / 1000.0, 0, 1), clip(msg.r / 1000.0, -1, 1))  # fmt: skip
        self._sticks_at_s = self.now_s

    def _on_timesync(self, msg: MavlinkMessage, link: str) -> None:
        if msg.tc1 == 0:  # a request: answer with our (simulated) time, echo theirs
            self._emit(M.MAVLink_timesync_message(int(self.now_s * 1e9), msg.ts1), link)

    def _on_ping(self, msg: MavlinkMessage, link: str) -> None:
        if msg.target_system == 0:
            self._emit(M.MAVLink_ping_message(msg.time_usec, msg.seq, msg.get_srcSystem(),
                                              msg.get_srcComponent()), link)  # fmt: skip

    # --- signing ---

    def _on_setup_signing(self, msg: MavlinkMessage, link: str) -> None:
        """PX4's policy (contract §14.3): refused while armed; once a key is set, only a
        SETUP_SIGNING signed with it gets here (the codecs refuse an unsigned one)."""
        if not self._targets_us(msg.target_system, msg.target_component):
            return
        if self.armed:
            self.statustext(SEV_WARNING, "Signing: key change refused while armed")
            return
        key = bytes(msg.secret_key)
        if not any(key):  # the all-zero key is public: it can only mean "off"
            self._signing_change = SigningChange(None, 0)
            self.statustext(SEV_NOTICE, "Signing disabled")
        else:
            self._signing_change = SigningChange(key, int(msg.initial_timestamp))
            self.statustext(SEV_NOTICE, "Signing key set: only signed commands accepted")

    def take_signing_change(self) -> SigningChange | None:
        """The SETUP_SIGNING accepted since the last call, if any."""
        change, self._signing_change = self._signing_change, None
        return change

    def note_signing_rejections(self, total: int) -> None:
        """The links' running count of frames refused by signing; new refusals are
        announced at most once per ``SIGNING_NOTICE_PERIOD_S``."""
        new = total - self._signing_rejected_announced
        if new > 0 and self.now_s >= self._next_signing_notice_s:
            self.statustext(SEV_WARNING, f"Signing: rejected {new} unsigned/bad/replayed msgs")
            self._signing_rejected_announced = total
            self._next_signing_notice_s = self.now_s + SIGNING_NOTICE_PERIOD_S


# ==== helpers =========================================================================

_ZERO4 = np.zeros(4)


def _finite_or(value: float, default: float) -> float:
    return value if math.isfinite(value) else default


def _deadband(value: float, width: float) -> float:
    if abs(value) <= width:
        return 0.0
    return math.copysign((abs(value) - width) / (1.0 - width), value)


def decode_attitude_target(msg: MavlinkMessage) -> AttitudeSetpoint | None:
    """SET_ATTITUDE_TARGET -> paper-frame setpoint, honouring type_mask (contract §9.1).

    q is NED -> FRD; it is not looked at when ATTITUDE_IGNORE is set (MAVSDK then sends
    zeros). thrust 0..1 (clamped), or -thrust_body[2] with THRUST_BODY_SET. None if
    malformed: a NaN anywhere used, or a quaternion whose norm is off 1 by more than
    ``QUATERNION_NORM_TOLERANCE`` (a sender's bug, not rounding: float32 is good to 1e-7).
    """
    # Written out (no generators, no loop over the rates): it runs once per lockstep step.
    mask = msg.type_mask
    angles = None
    if not mask & _IGN_ATTITUDE:
        q0, q1, q2, q3 = msg.q
        w, x, y, z = float(q0), float(q1), float(q2), float(q3)
        norm = math.sqrt(w * w + x * x + y * y + z * z)
        if not (math.isfinite(norm) and abs(norm - 1.0) <= QUATERNION_NORM_TOLERANCE):
            return None
        angles = euler_ned_to_nwu(*quaternion_to_euler(w / norm, x / norm, y / norm, z / norm))
    roll_rate = pitch_rate = yaw_rate = None
    if not mask & _IGN_ROLL_RATE:
        roll_rate = float(msg.body_roll_rate)
        if not math.isfinite(roll_rate):
            return None
    if not mask & _IGN_PITCH_RATE:
        pitch_rate = -float(msg.body_pitch_rate)
        if not math.isfinite(pitch_rate):
            return None
    if not mask & _IGN_YAW_RATE:
        yaw_rate = -float(msg.body_yaw_rate)
        if not math.isfinite(yaw_rate):
            return None
    thrust: float | None
    if mask & _IGN_THROTTLE:
        thrust = None
    elif mask & _THRUST_BODY_SET:
        tb = getattr(msg, "thrust_body", None) or [0.0, 0.0, 0.0]
        thrust = -float(tb[2])
    else:
        thrust = float(msg.thrust)
    if thrust is not None:
        if not math.isfinite(thrust):
            return None
        thrust = max(0.0, min(1.0, thrust))
    return AttitudeSetpoint(angles, (roll_rate, pitch_rate, yaw_rate), thrust)
