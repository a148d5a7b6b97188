"""What each flight mode flies: the setpoints of the modes and U1..U4 for this step.

PX4 splits this between the navigator (where to go) and the flight tasks (how the sticks
or the offboard setpoints become references); here it is one room, because every mode
ends in the same outer loops (``sitl.autopilot.loops``) over the same inner loop. It owns
the setpoints (hold position and heading, the z ramp, takeoff target, RTL phase, home,
the last offboard setpoints) and reads the vehicle's status (mode, landed, sticks, the
parameters) without changing it. No clocks: ``dt`` is passed in.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from quadlink.frames import wrap_angle
from quadlink.mavlink import px4_modes as modes
from quadlink.model import PHI, PSI, THETA, X, Y, Z
from sitl.autopilot import mission_executor as mission
from sitl.autopilot.config import SEV_INFO
from sitl.autopilot.loops import ZReference
from sitl.autopilot.setpoints import AttitudeSetpoint, PositionSetpoint

if TYPE_CHECKING:
    from sitl.autopilot.vehicle import Vehicle

#: Rates-only offboard setpoints integrate a reference attitude, clamped to this tilt, rad.
RATE_REFERENCE_TILT_LIMIT_RAD = math.radians(80.0)
#: Yaw stick full deflection turns the heading setpoint this fast, rad/s (PX4 MPC_MAN_Y_MAX
#: is 150 deg/s; 1.5 rad/s is 86 deg/s, gentler for the paper's small vehicle).
YAW_STICK_RATE_RAD_S = 1.5
#: Sticks inside this fraction of full deflection count as centred (PX4 MPC_HOLD_DZ 0.1).
STICK_DEADBAND = 0.1
#: Roll/pitch sticks below this deflection let POSCTL hold position (PX4 MPC_HOLD_DZ).
POSITION_HOLD_STICK = 0.05
#: A setpoint this close above the ground, on the ground, keeps the motors idle, m.
GROUND_MARGIN_M = 0.05
#: RTL's climb counts as done this close to the return altitude, and home is reached this
#: close to it horizontally, m (PX4 NAV_ACC_RAD is 2 m; tighter for the small vehicle).
RTL_ALTITUDE_TOLERANCE_M = 0.3
RTL_HOME_RADIUS_M = 0.5


class Navigator:
    """Setpoints of the modes the vehicle flies itself, and the controls for each step."""

    def __init__(self, vehicle: Vehicle) -> None:
        self.v = vehicle
        state = vehicle.estimate
        self.z_ref = ZReference(float(state[Z]))
        self.hold_xy = (float(state[X]), float(state[Y]))
        self.hold_psi = float(state[PSI])
        self.rtl_phase = 0
        """0 climb to the return altitude, 1 fly home, 2 land (the telemetry shows it)."""
        self._rtl_home_since_s: float | None = None
        """When the return reached home (phase 1), for the face's loiter time."""
        self.takeoff_target_m = 0.0
        self.takeoff_rel_m: float | None = None
        self.home_ned_m = (0.0, 0.0, 0.0)
        self.feasible = True
        """The last step's controls were within the rotors' limits."""
        # Offboard: the last setpoint of each kind; the one that came last is flown.
        self.offboard_attitude: AttitudeSetpoint | None = None
        self.offboard_position: PositionSetpoint | None = None
        self.offboard_thrust_fraction = 0.0
        self.offboard_kind = "attitude"
        self.offboard_ref_angles = (0.0, 0.0, 0.0)
        self.offboard_climb_rate_m_s: float | None = None
        """Attitude setpoints with a climb-rate demand instead of a thrust (ArduCopter's
        GUIDED, ``flavours/ardupilot.py``), m/s up; None: the thrust is flown."""
        self._max_thrust_n = vehicle.config.quad.max_thrust_n  # a property: computed once
        self.mission_kind = ""
        """The kind of the mission target flown last step (``mission_executor`` kinds)."""

    # ==== setpoints ===============================================================

    def reset_hold(self, state: np.ndarray) -> None:
        """Hold here: position, heading and altitude setpoints from the current state."""
        self.hold_xy = (float(state[X]), float(state[Y]))
        self.hold_psi = float(state[PSI])
        self.z_ref.reset(float(state[Z]))

    def enter_mode(self, previous: modes.Px4Mode, mode: modes.Px4Mode, state: np.ndarray
                   ) -> None:  # fmt: skip
        """Every mode starts holding where the vehicle is; a takeoff in progress ends."""
        self.reset_hold(state)
        if previous is modes.OFFBOARD or mode is modes.OFFBOARD:
            self.v.autopilot.reset()
        if mode is modes.OFFBOARD:
            self.offboard_ref_angles = (float(state[PHI]), float(state[THETA]),
                                        float(state[PSI]))  # fmt: skip
        if mode is modes.AUTO_RTL:
            self.rtl_phase = 0
            self._rtl_home_since_s = None

    def start_takeoff(self, altitude_m: float | None) -> None:
        """Climb to ``altitude_m`` above home (None: MIS_TAKEOFF_ALT)."""
        v = self.v
        home_up = -self.home_ned_m[2]
        self.takeoff_rel_m = altitude_m
        rel = v.params["MIS_TAKEOFF_ALT"] if altitude_m is None else altitude_m
        self.takeoff_target_m = max(home_up + rel, float(v.estimate[Z]))
        self.z_ref.reset(float(v.estimate[Z]), self.takeoff_target_m)

    def set_home_here(self) -> None:
        """Home is where the vehicle is, on the ground plane (PX4 sets it at arming)."""
        s = self.v.estimate
        self.home_ned_m = (float(s[X]), float(-s[Y]), 0.0)

    def start_mission(self, first_seq: int | None) -> None:
        """Fly the stored mission from here (armed, in AUTO.MISSION): the executor gets the
        vehicle's home and the mission parameters (NAV_ACC_RAD, MPC_XY_CRUISE,
        MIS_TAKEOFF_ALT)."""
        v = self.v
        out = v.missions.enter(v.now_s, v.position_ned(), v.landed, self.home_ned_m,
                               first_seq=first_seq, acceptance_m=v.params["NAV_ACC_RAD"],
                               cruise_m_s=v.params["MPC_XY_CRUISE"],
                               takeoff_alt_m=v.params["MIS_TAKEOFF_ALT"])  # fmt: skip
        self.mission_kind = ""
        for message, link in out:
            v.emit(message, link)

    def take_setpoint(self, kind: str, setpoint: AttitudeSetpoint | PositionSetpoint) -> None:
        """A valid offboard setpoint: flown from the next step on."""
        if isinstance(setpoint, AttitudeSetpoint):
            self.offboard_attitude = setpoint
            if setpoint.thrust_fraction is not None:
                self.offboard_thrust_fraction = setpoint.thrust_fraction
        else:
            self.offboard_position = setpoint
        self.offboard_kind = kind

    # ==== controls ================================================================

    def control(self, state: np.ndarray, dt: float) -> np.ndarray | None:
        """U1..U4 for this step; None when the mode stepped the plant itself (``hold``)."""
        v = self.v
        mode = v.mode
        if mode is modes.OFFBOARD:
            return self._control_offboard(state, dt)
        ap = v.autopilot
        up, down = v.params["MPC_TKO_SPEED"], v.config.outer.descent_speed_m_s
        sticks = v.sticks_now()
        # Modes are the canonical px4_modes instances: compared by identity (a dataclass
        # == per candidate, every physics step, cost more than the rest of this dispatch).
        if mode is modes.MANUAL or mode is modes.STABILIZED:
            return self._control_stabilized(state, dt, sticks)
        if mode is modes.ALTCTL or mode is modes.POSCTL:
            return self._control_manual_position(state, dt, sticks, up, down)
        if mode is modes.AUTO_TAKEOFF:
            self.z_ref.target_m = self.takeoff_target_m
            return self.hold(up, down, dt)
        if mode is modes.AUTO_LAND:
            if v.landed:
                return ap.idle()
            self.z_ref.target_m = -1.0  # below the ground: keep descending until touchdown
            return self.hold(up, v.params["MPC_LAND_SPEED"], dt)
        if mode is modes.AUTO_RTL:
            return self._control_rtl(state, dt, up, down)
        if mode is modes.AUTO_MISSION:
            return self._control_mission(state, dt, up, down)
        # AUTO.LOITER (Hold) and anything else: hold where we are.
        if v.landed and self.z_ref.target_m <= state[Z] + GROUND_MARGIN_M:
            self.reset_hold(state)
            return ap.idle()
        return self.hold(up, down, dt)

    def _control_stabilized(self, state: np.ndarray, dt: float,
                            sticks: tuple[float, float, float, float] | None
                            ) -> np.ndarray:  # fmt: skip
        """MANUAL/STABILIZED: sticks are tilt and collective thrust (PX4 multicopter MANUAL
        is attitude-stabilised too); centred sticks in the air hover level."""
        v = self.v
        ap = v.autopilot
        quad = v.config.quad
        tilt = ap.outer.max_tilt_rad
        if sticks is None:
            if v.landed:
                return ap.idle()
            thrust = quad.hover_thrust_n
            phi, theta = 0.0, 0.0
        else:
            pitch_fwd, roll_right, throttle, yaw_right = sticks
            if v.landed and throttle < 0.1:
                return ap.idle()
            phi, theta = roll_right * tilt, pitch_fwd * tilt
            hover, top = quad.hover_thrust_n, quad.max_thrust_n
            # Throttle 0.5 is hover (PX4 MPC_THR_HOVER at mid-stick), linear either side.
            thrust = (throttle * 2 * hover if throttle <= 0.5
                      else hover + (throttle - 0.5) * 2 * (top - hover))  # fmt: skip
            self.hold_psi = wrap_angle(self.hold_psi - yaw_right * YAW_STICK_RATE_RAD_S * dt)
        return ap.track(state, phi, theta, self.hold_psi, dt, thrust_n=thrust)

    def _control_manual_position(self, state: np.ndarray, dt: float,
                                 sticks: tuple[float, float, float, float] | None,
                                 up: float, down: float) -> np.ndarray | None:  # fmt: skip
        """ALTCTL/POSCTL: throttle is a climb rate; ALTCTL's roll/pitch sticks are tilt,
        POSCTL's a horizontal velocity, centred sticks hold position."""
        v = self.v
        ap = v.autopilot
        mode = v.mode
        if sticks is not None:
            pitch_fwd, roll_right, throttle, yaw_right = sticks
            climb = _deadband(2.0 * (throttle - 0.5), STICK_DEADBAND)
            self.z_ref.target_m = self.z_ref.z_m + climb * (up if climb > 0 else down) * 0.5
            self.hold_psi = wrap_angle(self.hold_psi - yaw_right * YAW_STICK_RATE_RAD_S * dt)
        else:
            pitch_fwd = roll_right = 0.0
        if v.landed and self.z_ref.target_m <= state[Z] + GROUND_MARGIN_M:
            self.reset_hold(state)
            return ap.idle()
        centred = abs(pitch_fwd) <= POSITION_HOLD_STICK and abs(roll_right) <= POSITION_HOLD_STICK
        if mode is modes.POSCTL and centred:
            return self.hold(up, down, dt)
        self.z_ref.advance(up, down, dt)
        psi = self.hold_psi
        if mode is modes.ALTCTL:
            tilt = ap.outer.max_tilt_rad
            return ap.track(state, roll_right * tilt, pitch_fwd * tilt, psi, dt, z_ref=self.z_ref)
        if not centred:
            speed = ap.outer.max_speed_xy_m_s
            c, s = math.cos(psi), math.sin(psi)
            # forward/right sticks -> NWU velocity (right is -left).
            vx = speed * (pitch_fwd * c + roll_right * s)
            vy = speed * (pitch_fwd * s - roll_right * c)
            self.hold_xy = (float(state[X]), float(state[Y]))
            phi, theta = ap.velocity_to_tilt(state, vx, vy, psi, dt)
        else:
            phi, theta = self.hold_position_tilt(state, psi, dt)
        return ap.track(state, phi, theta, psi, dt, z_ref=self.z_ref)

    def hold(self, up: float, down: float, dt: float) -> np.ndarray | None:
        """Hold position and heading, z on its ramp. In the calm world this steps the
        plant too (one compiled call: the modes that fly themselves spend most of their
        time here) and returns None; in any other world it returns the controls."""
        v = self.v
        if not v.world.calm:
            return v.autopilot.hold_controls(v.estimate, self.hold_xy, self.hold_psi,
                                             self.z_ref, up, down, dt)  # fmt: skip
        _, self.feasible, _ = v.autopilot.hold_steps(v.plant, self.hold_xy, self.hold_psi,
                                                     self.z_ref, up, down, dt)  # fmt: skip
        return None

    def hold_steps(self, n: int) -> tuple[int, list[float] | tuple[float, ...]]:
        """``n`` steps of Hold in the air as one compiled call (the vehicle's quiet steps):
        (steps done, velocity before the last)."""
        v = self.v
        up, down = v.params["MPC_TKO_SPEED"], v.config.outer.descent_speed_m_s
        if not v.world.calm:
            done, self.feasible, velocity_before = v.world.hold_steps(
                v.autopilot, v.plant, v.estimate, self.hold_xy, self.hold_psi,
                self.z_ref, up, down, v.dt_s, v.step_count, n,
            )  # fmt: skip
        else:
            done, self.feasible, velocity_before = v.autopilot.hold_steps(
                v.plant, self.hold_xy, self.hold_psi, self.z_ref, up, down, v.dt_s, n
            )
        return done, velocity_before

    def offboard_angles(self) -> tuple[float, float, float] | None:
        """The attitude OFFBOARD flies when it is one fixed attitude and thrust for every
        step (an attitude setpoint with angles, flown last, its thrust a thrust); None
        otherwise (position, rates only, ArduCopter's thrust-as-climb-rate)."""
        att = self.offboard_attitude
        position_last = self.offboard_position is not None and self.offboard_kind == "position"
        if (att is None or att.angles_rad is None or position_last
                or self.offboard_climb_rate_m_s is not None):  # fmt: skip
            return None
        return att.angles_rad

    def offboard_steps(self, n: int) -> tuple[int, list[float]]:
        """``n`` steps of OFFBOARD on an attitude setpoint (``offboard_angles``) as one
        compiled call (the vehicle's quiet steps): (steps done, velocity before the last)."""
        v = self.v
        att = self.offboard_attitude
        angles = self.offboard_angles()
        assert att is not None and angles is not None
        phi, theta, psi = angles
        self.offboard_ref_angles = angles
        rates = att.rates_rad_s
        rate_ff = (rates[0] or 0.0, rates[1] or 0.0, rates[2] or 0.0)
        thrust = self.offboard_thrust_fraction * self._max_thrust_n
        done, self.feasible, velocity_before = v.autopilot.track_steps(
            v.plant, (phi, theta, wrap_angle(psi)), rate_ff, thrust, v.dt_s, n)  # fmt: skip
        return done, velocity_before

    def hold_position_tilt(self, state: np.ndarray, psi: float, dt: float
                           ) -> tuple[float, float]:  # fmt: skip
        ap = self.v.autopilot
        vx, vy = ap.position_to_velocity(state, *self.hold_xy)
        return ap.velocity_to_tilt(state, vx, vy, psi, dt)

    def _control_rtl(self, state: np.ndarray, dt: float, up: float, down: float) -> np.ndarray:
        """AUTO.RTL: climb to RTL_RETURN_ALT, fly home, land there (PX4's return phases)."""
        v = self.v
        ap = v.autopilot
        home_x, home_y_ned, _ = self.home_ned_m
        home_xy = (home_x, -home_y_ned)
        if self.rtl_phase == 0:  # climb to the return altitude
            self.z_ref.target_m = max(self.z_ref.target_m, v.params["RTL_RETURN_ALT"])
            self.z_ref.advance(up, down, dt)
            if self.z_ref.settled and abs(state[Z] - self.z_ref.z_m) < RTL_ALTITUDE_TOLERANCE_M:
                self.rtl_phase = 1
            phi, theta = self.hold_position_tilt(state, self.hold_psi, dt)
        elif self.rtl_phase == 1:  # fly home
            self.hold_xy = home_xy
            self.z_ref.advance(up, down, dt)
            phi, theta = self.hold_position_tilt(state, self.hold_psi, dt)
            if math.hypot(state[X] - home_xy[0], state[Y] - home_xy[1]) < RTL_HOME_RADIUS_M:
                # Hover above home for the face's loiter time first (PX4: none;
                # ArduCopter: RTL_LOIT_TIME).
                if self._rtl_home_since_s is None:
                    self._rtl_home_since_s = v.now_s
                if v.now_s - self._rtl_home_since_s >= v.face.rtl_loiter_s():
                    self.rtl_phase = 2
                    v.statustext(SEV_INFO, "RTL: landing at home")
        else:  # land
            if v.landed:
                return ap.idle()
            self.z_ref.target_m = -1.0
            self.z_ref.advance(up, v.params["MPC_LAND_SPEED"], dt)
            phi, theta = self.hold_position_tilt(state, self.hold_psi, dt)
        return ap.track(state, phi, theta, self.hold_psi, dt, z_ref=self.z_ref)

    def _control_mission(self, state: np.ndarray, dt: float, up: float, down: float
                         ) -> np.ndarray:  # fmt: skip
        """AUTO.MISSION: the executor's target for this step, flown with the position loop
        (its speed limit the mission's cruise speed), the z ramp, or RTL's phases."""
        v = self.v
        ap = v.autopilot
        target, out = v.missions.step(v.now_s, v.position_ned(), v.landed)
        for message, link in out:
            v.emit(message, link)
        kind = target.kind
        if kind == mission.RETURN:
            if self.mission_kind != mission.RETURN:
                self.rtl_phase = 0
            self.mission_kind = kind
            return self._control_rtl(state, dt, up, down)
        self.mission_kind = kind
        if kind == mission.IDLE or (v.landed and kind == mission.LAND):
            self.reset_hold(state)
            return ap.idle()
        self.hold_xy = (target.north_m, -target.east_m)
        if target.yaw_rad is not None:
            self.hold_psi = -target.yaw_rad
        limit = None
        if kind == mission.LAND:
            self.z_ref.target_m = -1.0  # below the ground: descend until touchdown
            down = v.params["MPC_LAND_SPEED"]
        else:
            self.z_ref.target_m = -target.down_m
            limit = min(target.speed_m_s, ap.outer.max_speed_xy_m_s)
            if v.landed and self.z_ref.target_m <= state[Z] + GROUND_MARGIN_M:
                self.reset_hold(state)
                return ap.idle()
        self.z_ref.advance(up, down, dt)
        vx, vy = ap.position_to_velocity(state, *self.hold_xy, limit)
        phi, theta = ap.velocity_to_tilt(state, vx, vy, self.hold_psi, dt)
        return ap.track(state, phi, theta, self.hold_psi, dt, z_ref=self.z_ref)

    def _control_offboard(self, state: np.ndarray, dt: float) -> np.ndarray:
        """OFFBOARD: the last setpoint that came (position/velocity, or attitude/rates with
        a collective thrust fraction of QL_THR_MAX_N)."""
        v = self.v
        ap = v.autopilot
        pos = self.offboard_position
        att = self.offboard_attitude
        if pos is not None and (att is None or self.offboard_kind == "position"):
            up, down = v.params["MPC_TKO_SPEED"], v.config.outer.descent_speed_m_s
            psi = self.hold_psi if pos.yaw_rad is None else pos.yaw_rad
            if pos.position_m is not None:
                self.hold_xy = pos.position_m[:2]
                self.z_ref.target_m = pos.position_m[2]
                phi, theta = self.hold_position_tilt(state, psi, dt)
            else:
                assert pos.velocity_m_s is not None
                vx, vy, vz = pos.velocity_m_s
                self.hold_xy = (float(state[X]), float(state[Y]))
                self.z_ref.target_m = self.z_ref.z_m + vz * dt  # ramps at vz
                phi, theta = ap.velocity_to_tilt(state, vx, vy, psi, dt)
            if v.landed and self.z_ref.target_m <= state[Z] + GROUND_MARGIN_M:
                return ap.idle()
            self.z_ref.advance(up, down, dt)
            return ap.track(state, phi, theta, psi, dt, z_ref=self.z_ref)
        if att is None:  # cannot happen: OFFBOARD needs a setpoint to be entered
            return ap.track(state, 0.0, 0.0, self.hold_psi, dt, z_ref=self.z_ref)
        rates = att.rates_rad_s
        if att.angles_rad is not None:
            phi, theta, psi = att.angles_rad
        else:
            # Rates only: integrate a reference attitude so the angle loop tracks rates.
            phi, theta, psi = self.offboard_ref_angles
            phi += (rates[0] or 0.0) * dt
            theta += (rates[1] or 0.0) * dt
            psi = wrap_angle(psi + (rates[2] or 0.0) * dt)
            limit = RATE_REFERENCE_TILT_LIMIT_RAD
            phi, theta = max(-limit, min(limit, phi)), max(-limit, min(limit, theta))
        self.offboard_ref_angles = (phi, theta, psi)
        rate_ff = (rates[0] or 0.0, rates[1] or 0.0, rates[2] or 0.0)
        climb = self.offboard_climb_rate_m_s
        if climb is not None:  # the z loop flies the climb rate
            if v.landed and climb <= 0.0:
                self.reset_hold(state)
                return ap.idle()
            self.z_ref.target_m = self.z_ref.z_m + climb * dt
            self.z_ref.advance(abs(climb), abs(climb), dt)
            return ap.track(state, phi, theta, psi, dt, z_ref=self.z_ref, rates_rad_s=rate_ff)
        thrust = self.offboard_thrust_fraction * self._max_thrust_n
        return ap.track(state, phi, theta, psi, dt, thrust_n=thrust, rates_rad_s=rate_ff)


def _deadband(value: float, width: float) -> float:
    if abs(value) <= width:
        return 0.0
    return math.copysign((abs(value) - width) / (1.0 - width), value)
