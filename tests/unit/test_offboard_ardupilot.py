"""``quadlink offboard`` against ArduCopter: the hand-shake and hand-back of issue 14.

The peer is tests/scripted_copter.py, an ArduCopter face typed in from the contract
(§1.3 modes, §3 DO_SET_MODE, §2.7 C-cast parameters, §10 GUIDED_NOGPS thrust rules) on
simulated time: the flight is judged on its clock, deterministically. What is expected
comes from the spec: mode numbers 20 (GUIDED_NOGPS), 4 (GUIDED), 5 (LOITER); GUID_OPTIONS
bit 3 = 8, sent as 8.0 (C-cast) and put back to its old value at the end.
"""

from __future__ import annotations

import pytest
from scripted_copter import GUIDED, GUIDED_NOGPS, LOITER, ScriptedCopter

from quadlink.mavlink.dialect import mavlink2 as M
from quadlink.offboard import scenarios
from quadlink.offboard.controller import VehicleModel
from quadlink.offboard.program import FlightError, OffboardProgram, ProgramConfig

MASS_KG, MAX_THRUST_N = 1.0, 20.0


def fly(copter: ScriptedCopter, duration_s: float = 4.0) -> tuple[dict, list[str]]:
    said: list[str] = []
    config = ProgramConfig(scenario=scenarios.hover(2.5), rate_hz=100.0, lockstep=False,
                           duration_s=duration_s,
                           vehicle=VehicleModel(mass_kg=MASS_KG, max_thrust_n=MAX_THRUST_N))
    program = OffboardProgram(copter, config, log=said.append, clock=copter.now)  # type: ignore[arg-type]
    program.connect()
    return program.fly(), said


def test_guided_nogps_with_thrust_as_thrust_then_loiter_and_guid_options_restored() -> None:
    copter = ScriptedCopter(mass_kg=MASS_KG, max_thrust_n=MAX_THRUST_N)
    copter.state.params["GUID_OPTIONS"] = (64.0, M.MAV_PARAM_TYPE_INT32)  # a user's own bit
    summary, said = fly(copter)
    sets = copter.sent("PARAM_SET")
    assert [(m.param_id, m.param_value, m.param_type) for m in sets] == [
        ("GUID_OPTIONS", 72.0, M.MAV_PARAM_TYPE_INT32),  # 64 | 8, the value itself (C-cast)
        ("GUID_OPTIONS", 64.0, M.MAV_PARAM_TYPE_INT32),  # put back
    ]
    assert copter.state.params["GUID_OPTIONS"][0] == 64.0
    assert copter.modes_seen == [GUIDED_NOGPS, LOITER]
    modes = [m for m in copter.sent("COMMAND_LONG") if m.command == M.MAV_CMD_DO_SET_MODE]
    assert (modes[0].param1, modes[0].param2) == (1.0, 20.0)
    assert all(m.param3 == 0.0 for m in modes)  # ArduPilot: unused params 0, never NaN
    arm = [m for m in copter.sent("COMMAND_LONG") if m.command == M.MAV_CMD_COMPONENT_ARM_DISARM]
    assert arm and arm[0].param1 == 1.0
    # Setpoints were obeyed as thrust: the copter climbed towards 2.5 m and was handed
    # back in the air, in LOITER.
    assert copter.attitude_targets > 100
    assert copter.state.z_up_m > 1.0, copter.state.z_up_m
    assert summary["handback"] == "LOITER"
    assert copter.state.armed and copter.state.mode == LOITER
    assert any("GUID_OPTIONS 64 -> 72" in line for line in said), said


def test_the_order_is_guid_options_then_mode_then_arm() -> None:
    copter = ScriptedCopter(mass_kg=MASS_KG, max_thrust_n=MAX_THRUST_N)
    fly(copter, duration_s=1.0)
    kinds = []
    for _, m in copter.received:
        if m.get_type() == "PARAM_SET":
            kinds.append("set")
        elif m.get_type() == "COMMAND_LONG" and m.command == M.MAV_CMD_DO_SET_MODE:
            kinds.append(f"mode {int(m.param2)}")
        elif m.get_type() == "COMMAND_LONG" and m.command == M.MAV_CMD_COMPONENT_ARM_DISARM:
            kinds.append("arm")
    assert kinds == ["set", "mode 20", "arm", "mode 5", "set"]


def test_guided_when_guided_nogps_is_refused() -> None:
    copter = ScriptedCopter(mass_kg=MASS_KG, max_thrust_n=MAX_THRUST_N,
                            refuse_modes=frozenset({GUIDED_NOGPS}))  # fmt: skip
    summary, said = fly(copter, duration_s=2.0)
    assert copter.modes_seen == [GUIDED, LOITER]
    assert summary["handback"] == "LOITER"
    assert any("trying GUIDED" in line for line in said), said


def test_a_vehicle_without_guid_options_is_one_clear_error() -> None:
    copter = ScriptedCopter(mass_kg=MASS_KG, max_thrust_n=MAX_THRUST_N)
    del copter.state.params["GUID_OPTIONS"]
    with pytest.raises(FlightError, match="GUID_OPTIONS"):
        fly(copter)
    assert copter.modes_seen == [] and not copter.state.armed
