"""The offboard program picks lockstep and its rate from the vehicle (QL_LOCKSTEP_US).

In-process on simulated time (tests/sim_rig.py): only the program's choice after
``connect()`` is judged here, against vehicles that advertise a lockstep period, advertise
free-running (0), or carry no such parameter at all (a real PX4). The flight itself over
real sockets is tests/processes/test_lockstep_noflags.py.
"""

from __future__ import annotations

from typing import Any

import pytest
from sim_rig import SimLink, make_vehicle

from quadlink.offboard import scenarios
from quadlink.offboard.program import FlightError, OffboardProgram, ProgramConfig
from sitl.autopilot.config import VehicleConfig
from sitl.autopilot.parameters import ParameterTable
from sitl.autopilot.vehicle import Vehicle


def _connected(vehicle: Vehicle, **config: Any) -> tuple[OffboardProgram, SimLink, list[str]]:
    link = SimLink(vehicle)
    said: list[str] = []
    program = OffboardProgram(link, ProgramConfig(scenario=scenarios.hover(2.5), **config),  # type: ignore[arg-type]
                              log=said.append, clock=link.now)  # fmt: skip
    program.connect()
    return program, link, said


def test_a_vehicle_advertising_a_5_ms_period_is_flown_lockstep_at_200_hz() -> None:
    vehicle = make_vehicle(config=VehicleConfig(lockstep_period_s=0.005))
    program, link, said = _connected(vehicle)
    assert program.config.lockstep is True
    assert program.config.rate_hz == pytest.approx(1.0 / 0.005)
    assert link.busy_wait_s > 0.0  # polls for the step's answer instead of sleeping
    assert any("lockstep" in line for line in said), said
    # The telemetry the loop waits for was asked at one message per step.
    assert vehicle.streams.rate_hz(30) == pytest.approx(200.0)  # ATTITUDE (id 30)


def test_a_free_running_vehicle_keeps_the_old_defaults() -> None:
    program, _, said = _connected(make_vehicle())
    assert program.config.lockstep is False
    assert program.config.rate_hz == 100.0
    assert not any("lockstep" in line for line in said), said


def test_a_vehicle_without_the_parameter_is_flown_free_running() -> None:
    vehicle = make_vehicle()
    vehicle.params = ParameterTable(s for s in vehicle.params if s.name != "QL_LOCKSTEP_US")
    program, _, said = _connected(vehicle)
    assert program.config.lockstep is False and program.config.rate_hz == 100.0
    assert not any("lockstep" in line for line in said), said


def test_explicit_flags_win() -> None:
    vehicle = make_vehicle(config=VehicleConfig(lockstep_period_s=0.004))
    program, _, _ = _connected(vehicle, rate_hz=500.0)  # faster than a step: still works
    assert program.config.lockstep is True and program.config.rate_hz == 500.0
    program, _, _ = _connected(make_vehicle(), lockstep=True)
    assert program.config.lockstep is True and program.config.rate_hz == 100.0


def test_a_rate_below_the_lockstep_rate_is_one_clear_error() -> None:
    vehicle = make_vehicle(config=VehicleConfig(lockstep_period_s=0.004))
    with pytest.raises(FlightError, match=r"100 Hz is below the vehicle's lockstep rate 250 Hz"):
        _connected(vehicle, rate_hz=100.0)
