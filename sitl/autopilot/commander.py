"""Arming, modes, failsafes and the detectors: PX4's commander, trimmed to this vehicle.

It decides the vehicle's status (armed, mode, failsafe, landed; the fields live on the
``Vehicle``, which the telemetry reports through a read-only view) and nothing else:
what a mode flies is the navigator's. The rules and their wording follow PX4
(commander.cpp, failsafe.cpp, HealthAndArmingChecks) as
``shared/reference/mavlink-vehicle-contract.md`` sums them up; ``now`` is the vehicle's
simulated time.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from quadlink.mavlink import px4_modes as modes
from quadlink.model import VZ, Z
from sitl.autopilot.config import (
    GCS_LOSS_ACTIONS,
    LANDED_MAX_VZ_M_S,
    OFFBOARD_LOSS_ACTIONS,
    SEV_CRITICAL,
    SEV_INFO,
    SUPPORTED_MODES,
    M,
)  # fmt: skip

if TYPE_CHECKING:
    from sitl.autopilot.vehicle import Vehicle

#: Takeoff is complete this close to its target altitude, m (PX4 checks the altitude
#: acceptance radius; 0.15 m suits the small vehicle).
TAKEOFF_DONE_TOLERANCE_M = 0.15
#: The land detector's thrust threshold, as a fraction of hover thrust (PX4's detector
#: looks for low thrust: LNDMC_LOW_T_THR).
LANDED_BELOW_HOVER_FRACTION = 0.95
#: COM_OBL_RC_ACT -> the mode it switches to (PX4 failsafe.cpp); 6 and 7 disarm.
OFFBOARD_LOSS_MODES = {0: modes.POSCTL, 1: modes.ALTCTL, 2: modes.STABILIZED,
                       3: modes.AUTO_RTL, 4: modes.AUTO_LAND, 5: modes.AUTO_LOITER}  # fmt: skip


class Commander:
    """Arms and disarms, switches modes, runs the land detector, timers and failsafes."""

    def __init__(self, vehicle: Vehicle) -> None:
        self.v = vehicle
        self.gcs_deadline_s = math.inf
        """When the GCS link counts as lost without another GCS heartbeat (inf: none seen)."""
        hover_n = vehicle.config.quad.hover_thrust_n
        self._landed_below_thrust_n = LANDED_BELOW_HOVER_FRACTION * hover_n

    # ==== arming ==================================================================

    def prearm_failure(self) -> str | None:
        """Why arming would be refused now, or None (PX4 HealthAndArmingChecks, trimmed)."""
        v = self.v
        if v.failsafe:
            return "Arming denied: failsafe active"
        if not v.landed and not v.held:
            return "Arming denied: vehicle not landed"
        if v.mode is modes.OFFBOARD and not self.offboard_signal_ok():
            return "Arming denied: no offboard signal"
        if v.mode is modes.AUTO_LAND:
            return "Arming denied: not in a valid mode"
        if not v.plant.state[Z] >= -1e-6:
            return "Arming denied: below ground"
        return None

    def arm(self, force: bool) -> int:
        """A client's arm request (``force``: PX4's magic number): MAV_RESULT."""
        v = self.v
        if v.armed:
            return M.MAV_RESULT_ACCEPTED
        reason = None if force else self.prearm_failure()
        if reason is not None:
            v.statustext(SEV_CRITICAL, reason)
            return M.MAV_RESULT_DENIED
        v.armed = True
        v.armed_since_s = v.now_s
        v.has_taken_off = not v.landed
        v.autopilot.reset()
        nav = v.navigator
        if v.held:
            v.held = False
        else:
            nav.set_home_here()
        nav.reset_hold(v.estimate)
        if v.mode is modes.AUTO_TAKEOFF:
            nav.start_takeoff(nav.takeoff_rel_m)
        v.statustext(SEV_INFO, "Armed by external command")
        if v.mode is modes.AUTO_MISSION:
            nav.start_mission(None)  # armed in the mission mode: it flies (QGC's order)
        return M.MAV_RESULT_ACCEPTED

    def disarm_request(self, force: bool) -> int:
        """A client's disarm: refused in the air unless forced (PX4 commander)."""
        v = self.v
        if v.armed and not force and not v.landed:
            v.statustext(SEV_CRITICAL, "Disarming denied: not landed")
            return M.MAV_RESULT_DENIED
        return self.disarm("Disarmed by external command")

    def disarm(self, reason: str, *, announce: bool = True) -> int:
        v = self.v
        if not v.armed:
            return M.MAV_RESULT_ACCEPTED
        v.commands.forget_last()
        v.armed = False
        v.has_taken_off = False
        v.autopilot.off()
        if announce:
            v.statustext(SEV_INFO, reason)
        return M.MAV_RESULT_ACCEPTED

    # ==== modes ===================================================================

    def request_mode(self, mode: modes.Px4Mode | None) -> int:
        """A client asks for ``mode``: MAV_RESULT for the ACK, STATUSTEXT on refusal."""
        v = self.v
        if mode is None or mode not in SUPPORTED_MODES:
            name = "unknown" if mode is None else mode.name
            v.statustext(SEV_CRITICAL, f"Mode {name} not available")
            return M.MAV_RESULT_DENIED if mode is not None else M.MAV_RESULT_UNSUPPORTED
        if mode is v.mode:
            v.failsafe = False
            return M.MAV_RESULT_ACCEPTED
        if mode is modes.OFFBOARD and not self.offboard_signal_ok():
            v.statustext(SEV_CRITICAL, "Switching to Offboard denied: no offboard signal")
            return M.MAV_RESULT_DENIED
        if mode is modes.AUTO_TAKEOFF:
            self.set_mode(mode, announce=True)
            v.navigator.start_takeoff(None)
            return M.MAV_RESULT_ACCEPTED
        if mode is modes.AUTO_MISSION:
            return self.enter_mission(None)
        self.set_mode(mode, announce=True)
        v.failsafe = False
        return M.MAV_RESULT_ACCEPTED

    def enter_mission(self, first_seq: int | None) -> int:
        """AUTO.MISSION, if the mission can be flown (PX4's feasibility checks); armed, it
        starts (or resumes) at once, disarmed at arming (§6 of missions.md)."""
        v = self.v
        reason = v.missions.refusal(v.landed, first_seq)
        if reason is not None:
            v.statustext(SEV_CRITICAL, reason)
            return M.MAV_RESULT_DENIED
        self.set_mode(modes.AUTO_MISSION, announce=True)
        v.failsafe = False
        if v.armed:
            v.navigator.start_mission(first_seq)
        return M.MAV_RESULT_ACCEPTED

    def mission_start(self, first_seq: int | None) -> int:
        """MAV_CMD_MISSION_START: a flyable mission, then arm and AUTO.MISSION (PX4
        Commander: it arms too), from ``first_seq`` if given."""
        v = self.v
        reason = v.missions.refusal(v.landed, first_seq)
        if reason is not None:
            v.statustext(SEV_CRITICAL, reason)
            return M.MAV_RESULT_DENIED
        if not v.armed and self.arm(force=False) != M.MAV_RESULT_ACCEPTED:
            return M.MAV_RESULT_DENIED
        if v.mode is modes.AUTO_MISSION:
            v.navigator.start_mission(first_seq)
            return M.MAV_RESULT_ACCEPTED
        return self.enter_mission(first_seq)

    def takeoff(self, altitude_rel_m: float | None) -> int:
        """MAV_CMD_NAV_TAKEOFF: AUTO.TAKEOFF to ``altitude_rel_m`` above home (None: the
        default); arming stays the client's (PX4)."""
        v = self.v
        if v.mode is not modes.AUTO_TAKEOFF:
            self.set_mode(modes.AUTO_TAKEOFF, announce=True)
        v.failsafe = False
        v.navigator.start_takeoff(altitude_rel_m)
        return M.MAV_RESULT_ACCEPTED

    def set_mode(self, mode: modes.Px4Mode, *, announce: bool) -> None:
        v = self.v
        if mode is v.mode:
            return
        previous = v.mode
        v.mode = mode
        if previous is modes.AUTO_MISSION:
            for message, link in v.missions.leave():  # PAUSED until resumed
                v.emit(message, link)
        v.navigator.enter_mode(previous, mode, v.estimate)
        text = v.face.mode_changed(previous, mode)
        if announce and text is not None:
            v.statustext(SEV_INFO, text)

    # ==== detectors, timers, failsafes ============================================

    def detect_landing(self) -> None:
        """Ground contact with a thrust below hover is 'landed' (PX4's land detector
        looks for low thrust and no vertical motion)."""
        v = self.v
        if v.held:
            v.landed = False
            return
        plant = v.plant
        # float(): a Python bool, as numpy's compare 40 times slower (a fleet's hot path).
        ground = plant.on_ground and abs(float(plant.state[VZ])) < LANDED_MAX_VZ_M_S
        low_thrust = v.autopilot.thrust_n < self._landed_below_thrust_n
        landed = ground and (not v.armed or low_thrust)
        if landed and not v.landed:
            v.landed_since_s = v.now_s
            if v.armed and v.has_taken_off:
                v.statustext(SEV_INFO, "Landing detected")
        elif not landed and v.landed and v.armed:
            v.has_taken_off = True
        v.landed = landed

    def check_timers(self) -> None:
        """Auto-disarm after landing or when never taking off, takeoff complete, the
        offboard and GCS link losses."""
        v = self.v
        now = v.now_s
        if now > self.gcs_deadline_s:
            self.gcs_link_lost()
        if not v.armed:
            return
        if v.landed:
            if v.has_taken_off:
                limit = v.params["COM_DISARM_LAND"]
                if limit > 0.0 and now - v.landed_since_s >= limit:
                    self.disarm("Disarmed by landing")
                    return
            else:
                limit = v.params["COM_DISARM_PRFLT"]
                if limit > 0.0 and now - max(v.armed_since_s, v.landed_since_s) >= limit:
                    self.disarm("Disarmed by auto preflight disarming")
                    return
        nav = v.navigator
        if v.mode is modes.AUTO_TAKEOFF and nav.z_ref.settled and nav.takeoff_target_m > 0:
            if abs(v.estimate[Z] - nav.takeoff_target_m) < TAKEOFF_DONE_TOLERANCE_M:
                v.statustext(SEV_INFO, "Takeoff complete")
                v.commands.forget_last()
                self.set_mode(modes.AUTO_LOITER, announce=True)
        if v.mode is modes.OFFBOARD and v.face.watches_offboard_loss:
            if not self.offboard_signal_ok():
                self.offboard_lost()
        v.face.check_timers()

    def offboard_signal_ok(self) -> bool:
        v = self.v
        return v.now_s - v.last_offboard_setpoint_s <= v.params["COM_OF_LOSS_T"]

    def offboard_lost(self) -> None:
        """COM_OF_LOSS_T without a setpoint in OFFBOARD: COM_OBL_RC_ACT."""
        v = self.v
        v.commands.forget_last()
        action = int(v.params["COM_OBL_RC_ACT"])
        name = OFFBOARD_LOSS_ACTIONS.get(action, "Hold")
        v.statustext(SEV_CRITICAL, f"Failsafe: offboard lost, action: {name}")
        if action in (6, 7):
            self.set_mode(modes.AUTO_LOITER, announce=False)
            self.disarm("Disarmed by failsafe", announce=True)
        else:
            self.set_mode(OFFBOARD_LOSS_MODES.get(action) or modes.AUTO_LOITER, announce=True)
        v.failsafe = True

    def gcs_heartbeat(self) -> None:
        """A GCS's heartbeat is its proof of life (PX4 tracks MAV_TYPE_GCS heartbeats)."""
        v = self.v
        if v.gcs_link_lost:
            v.gcs_link_lost = False
            v.statustext(SEV_INFO, "Data link regained")
        self.gcs_deadline_s = v.now_s + v.params["COM_DL_LOSS_T"]

    def gcs_link_lost(self) -> None:
        """PX4 commander: "Data link lost" once a GCS stays silent for COM_DL_LOSS_T; the
        NAV_DLL_ACT failsafe only in the air (armed), and never to interrupt a landing or
        a return already under way."""
        v = self.v
        self.gcs_deadline_s = math.inf
        v.gcs_link_lost = True
        v.statustext(SEV_CRITICAL, "Data link lost")
        action = int(v.params["NAV_DLL_ACT"])
        if not v.armed or action == 0:
            return
        if v.mode in (modes.AUTO_LAND, modes.AUTO_RTL) and action not in (5, 6):
            return
        v.commands.forget_last()
        name = GCS_LOSS_ACTIONS.get(action, "Hold")
        v.statustext(SEV_CRITICAL, f"Failsafe: GCS link lost, action: {name}")
        if action in (5, 6):
            self.set_mode(modes.AUTO_LOITER, announce=False)
            self.disarm("Disarmed by failsafe", announce=True)
        else:
            target = {2: modes.AUTO_RTL, 3: modes.AUTO_LAND}.get(action, modes.AUTO_LOITER)
            self.set_mode(target, announce=True)
        v.failsafe = True
