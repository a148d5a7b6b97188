"""Thrust reported apart: what the controller commanded, what the setpoint carried, and
what the rotors delivered (after the vehicle's clamp and the mixer's saturation).

The expectation is the paper's, written out here: four rotors at most at 3000 rpm
(Section IV-C-5) with the lift coefficient b = 2.984e-5 N s^2 of Table II give at most
4 b w_max^2 = 11.78 N, whatever the controller asks for."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from sim_rig import SimLink, make_vehicle

from quadlink.apps.demo import _thrust_rows, delivered_thrust_peaks
from quadlink.mavlink.codec import mavlink2 as M
from quadlink.offboard import scenarios
from quadlink.offboard.program import OffboardProgram, ProgramConfig

#: Table II's b and Section IV-C-5's 3000 rpm, not the model's constants.
B_N_S2 = 2.984e-5
W_MAX_RAD_S = 3000.0 * 2.0 * math.pi / 60.0
ROTORS_MAX_N = 4.0 * B_N_S2 * W_MAX_RAD_S**2


@dataclass
class _Record:
    msg: Any


def _heartbeat(custom_mode: int) -> M.MAVLink_message:
    msg = M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, 129,
                                      custom_mode, M.MAV_STATE_ACTIVE, 3)  # fmt: skip
    msg._header.srcComponent = 1
    return msg


def _rotors(*speeds: float) -> M.MAVLink_message:
    msg = M.MAVLink_actuator_output_status_message(0, 0b1111, [*speeds] + [0.0] * 28)
    msg._header.srcComponent = 1
    return msg


OFFBOARD = 6 << 16  # PX4 main mode 6
POSCTL = 3 << 16


def test_delivered_thrust_is_the_rotors_eq_2_21_per_offboard_stretch() -> None:
    records = [_Record(m) for m in (
        _heartbeat(POSCTL), _rotors(W_MAX_RAD_S, W_MAX_RAD_S, W_MAX_RAD_S, W_MAX_RAD_S),
        _heartbeat(OFFBOARD), _rotors(*[0.5 * W_MAX_RAD_S] * 4), _rotors(*[0.25 * W_MAX_RAD_S] * 4),
        _heartbeat(POSCTL), _heartbeat(OFFBOARD), _rotors(W_MAX_RAD_S, W_MAX_RAD_S, 0.0, 0.0),
    )]  # fmt: skip
    first, second = delivered_thrust_peaks(records)
    assert math.isclose(first, ROTORS_MAX_N / 4.0, rel_tol=1e-9)  # half speed: a quarter
    assert math.isclose(second, ROTORS_MAX_N / 2.0, rel_tol=1e-9)  # two rotors at full speed
    assert math.isclose(ROTORS_MAX_N, 11.78, abs_tol=0.01)


def test_a_flight_reports_commanded_sent_and_delivered_apart() -> None:
    """A take-off from the ground to 2.5 m: the super-twisting z loop commands far more
    than the rotors give; the setpoint carries at most their maximum and the rotors
    deliver at most that."""
    link = SimLink(make_vehicle())
    observer = link.observe("gcs")
    program = OffboardProgram(
        link,  # type: ignore[arg-type]
        ProgramConfig(scenario=scenarios.hover(2.5), duration_s=6.0),
        log=lambda line: None, clock=link.now,
    )  # fmt: skip
    program.connect()
    flight = program.fly()
    thrust = flight["thrust_n"]
    assert math.isclose(thrust["vehicle_max"], ROTORS_MAX_N, rel_tol=1e-6)  # a float32 parameter
    assert thrust["commanded_peak"] == flight["peak_abs"]["U1"]
    assert thrust["sent_peak"] <= ROTORS_MAX_N * (1 + 1e-6)
    (delivered,) = delivered_thrust_peaks([_Record(m) for _, m in observer.messages])
    assert 0.0 < delivered <= ROTORS_MAX_N * (1 + 1e-6)
    assert delivered <= thrust["sent_peak"] * (1 + 1e-6) <= thrust["commanded_peak"] * (1 + 1e-6)
    assert thrust["commanded_peak"] > 2.0 * ROTORS_MAX_N  # what the old summary showed
    rows = _thrust_rows("hover", {**flight, "thrust_n": {**thrust, "delivered_peak": delivered}})
    assert [r[0] for r in rows] == ["hover: peak thrust U1 commanded",
                                    "hover: peak thrust U1 delivered"]  # fmt: skip
    assert rows[1][3]  # the physics check in the demo's table holds


def test_an_offboard_stretch_without_rotor_speeds_is_no_data_not_zero_newtons() -> None:
    # A log whose link carried no ACTUATOR_OUTPUT_STATUS (PX4 NORMAL streams none) must
    # not read as "0 N delivered, within the rotors' maximum".
    from quadlink.mavlink.codec import mavlink2 as M
    from quadlink.mavlink.px4_modes import OFFBOARD

    hb = M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4,
                                     M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, OFFBOARD.custom_mode,
                                     M.MAV_STATE_ACTIVE, 3)  # fmt: skip
    hb._header = M.MAVLink_header(0, srcSystem=1, srcComponent=1)
    (peak,) = delivered_thrust_peaks([_Record(hb)])
    assert math.isnan(peak)
    rows = _thrust_rows("paper", {"peak_abs": {"U1": 5.0}, "thrust_n": {"vehicle_max": 11.78}})
    assert rows[1][1] == "no ACTUATOR_OUTPUT_STATUS" and rows[1][3] is False
