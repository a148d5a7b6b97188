"""The GCS against ArduCopter: mode names and switching, the take-off sequence and
parameter encoding, through the real reader and model, on the scripted ArduCopter of
tests/scripted_copter.py (simulated time, no thread, no sockets).

Expected values are the spec's: ArduCopter's mode numbers (contract §1.3), DO_SET_MODE
(1, number) as MAVProxy sends it (§3), NAV_TAKEOFF in GUIDED with the altitude in param7
and unused params 0 (issue 14), C-cast parameter values (§2.7).
"""

from __future__ import annotations

import threading
from typing import Any

from scripted_copter import GUIDED, LOITER, RTL, STABILIZE, ScriptedCopter

from gcs import commands
from gcs.model import Fleet, VehicleModel
from gcs.reader import ParamSetRequest, Reader
from quadlink.mavlink.dialect import mavlink2 as M
from quadlink.mavlink.flavours import Flavour


class Rig:
    def __init__(self) -> None:
        self.copter = ScriptedCopter(mass_kg=1.0, max_thrust_n=20.0)
        self.fleet = Fleet()
        self.reader = Reader(self.copter, self.fleet, threading.RLock(), clock=self.copter.now)

    def run(self, seconds: float) -> None:
        """The reader thread's loop, stepped by hand on the copter's clock."""
        end = self.copter.now() + seconds
        while self.copter.now() < end:
            self.reader._housekeeping(self.copter.now())
            msg = self.copter.recv(0.02)
            if msg is not None:
                self.reader._receive(msg)

    def vehicle(self) -> VehicleModel:
        return self.fleet.by_sysid[1]

    def submit(self, request: Any) -> None:
        self.reader.submit(request)
        self.run(2.0)


def test_the_gcs_names_arducopter_modes_and_switches_them() -> None:
    rig = Rig()
    rig.run(1.5)
    vehicle = rig.vehicle()
    assert vehicle.flavour is Flavour.ARDUPILOT and vehicle.mode == "STABILIZE"
    names = [m.name for m in commands.pickable_modes(vehicle.flavour)]
    for name in ("STABILIZE", "ALT_HOLD", "LOITER", "GUIDED", "GUIDED_NOGPS", "RTL", "LAND",
                 "BRAKE", "POSHOLD"):  # fmt: skip
        assert name in names
    loiter = vehicle.flavour.mode("LOITER")
    assert loiter is not None
    rig.submit(commands.set_mode(1, loiter))
    assert rig.copter.state.mode == LOITER and vehicle.mode == "LOITER"
    (sent,) = [m for m in rig.copter.sent("COMMAND_LONG") if m.command == M.MAV_CMD_DO_SET_MODE]
    assert (sent.param1, sent.param2) == (1.0, 5.0)
    assert (sent.param3, sent.param4, sent.param5, sent.param6, sent.param7) == (0, 0, 0, 0, 0)
    assert vehicle.commands[-1].result == "ACCEPTED"
    rig.submit(commands.hold(1, vehicle.flavour))
    assert rig.copter.state.mode == LOITER
    rig.submit(commands.return_to_launch(1, vehicle.flavour))
    rtl = rig.copter.sent("COMMAND_LONG")[-1]
    assert rtl.command == M.MAV_CMD_NAV_RETURN_TO_LAUNCH and rtl.param1 == 0.0


def test_takeoff_is_guided_then_arm_then_nav_takeoff_with_param7() -> None:
    rig = Rig()
    rig.run(1.5)
    assert rig.copter.state.mode == STABILIZE
    rig.submit(commands.takeoff(1, rig.vehicle().flavour))
    sent = [(m.command, m.param1, m.param2, m.param7) for m in rig.copter.sent("COMMAND_LONG")]
    assert sent == [
        (M.MAV_CMD_DO_SET_MODE, 1.0, float(GUIDED), 0.0),
        (M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0, 0.0),
        (M.MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, commands.TAKEOFF_ALTITUDE_M),
    ]
    assert rig.copter.takeoff_altitude_m == 2.5 and rig.copter.state.armed
    assert [c.result for c in rig.vehicle().commands] == ["ACCEPTED"] * 3


def test_parameters_are_read_and_set_c_cast() -> None:
    rig = Rig()
    rig.copter.state.params["GUID_OPTIONS"] = (8.0, M.MAV_PARAM_TYPE_INT32)
    rig.run(1.5)  # the reader fetches the list on the first heartbeat
    vehicle = rig.vehicle()
    assert vehicle.params["GUID_OPTIONS"].value == 8.0  # the float is the value (C-cast)
    rig.submit(ParamSetRequest(1, "GUID_OPTIONS", 12))
    (sent,) = rig.copter.sent("PARAM_SET")
    assert (sent.param_value, sent.param_type) == (12.0, M.MAV_PARAM_TYPE_INT32)
    assert rig.copter.state.params["GUID_OPTIONS"][0] == 12.0
    assert vehicle.params["GUID_OPTIONS"].note == "confirmed"


def test_an_unanswered_command_ends_as_no_answer_after_the_cores_retries() -> None:
    rig = Rig()
    rig.run(1.5)
    rig.copter._handle = lambda msg: None  # type: ignore[method-assign]  # the copter goes deaf
    rig.reader.submit(commands.set_mode(1, Flavour.ARDUPILOT.return_mode))
    rig.run(1.9)  # MAVSDK's policy: tries at 0, 0.5, 1.0, 1.5 s; given up at 2.0 s
    record = rig.vehicle().commands[-1]
    assert record.result == "pending"
    rig.run(0.2)
    assert record.result == "no answer"
    tries = [m for m in rig.copter.sent("COMMAND_LONG") if m.command == M.MAV_CMD_DO_SET_MODE]
    assert [m.confirmation for m in tries] == [0, 1, 2, 3]
    assert rig.copter.state.mode != RTL
