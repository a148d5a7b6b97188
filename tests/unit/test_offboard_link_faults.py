"""The offboard program against a lossy link, on simulated time (tests/sim_rig.py).

The program, the vehicle and the fault model are the real ones; only the clock is the
vehicle's, so a loss of 10 %, an outage, a failsafe and the recovery from it are the same
flight on every machine, busy or idle. tests/processes/test_offboard_faults.py keeps what
only processes show (the real proxy, sockets and exit codes).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from sim_rig import SimLink, heartbeat_gcs, lines_starting, make_vehicle

from quadlink.io.faults import LinkFaults
from quadlink.mavlink import px4_modes
from quadlink.mavlink.client import RetryPolicy
from quadlink.offboard import scenarios
from quadlink.offboard.program import FlightError, OffboardProgram, ProgramConfig

HOVER_M = 2.5


def _program(link: SimLink, duration_s: float, **config: Any) -> tuple[OffboardProgram, list[str]]:
    said: list[str] = []
    program = OffboardProgram(
        link,  # type: ignore[arg-type]
        ProgramConfig(scenario=scenarios.hover(HOVER_M), duration_s=duration_s, **config),
        log=said.append,
        clock=link.now,
    )
    return program, said


def _mode_name(custom_mode: int) -> str:
    mode = px4_modes.mode_from_custom_mode(custom_mode)
    return "?" if mode is None else mode.name


def test_hover_holds_its_band_at_10_percent_loss_each_way() -> None:
    loss = LinkFaults(drop=0.1)
    link = SimLink(make_vehicle(), up=loss, down=loss, seed=3)
    program, said = _program(link, 45.0)
    program.connect()
    flight = program.fly()
    for channel in (link.up, link.down):  # the loss was real
        c = channel.counters
        assert 0.08 < c.dropped / c.received < 0.12, c
    err = flight["altitude_error_last_30s_m"]
    assert err["max"] < 0.05, err  # the lossless band: +-5 cm
    assert abs(flight["final"]["phi_rad"]) < 0.02 and abs(flight["final"]["theta_rad"]) < 0.02
    assert flight["link"]["losses"] == [] and flight["handback"] == "AUTO.LOITER", said


def test_the_same_seed_flies_the_same_flight() -> None:
    def fly() -> dict[str, Any]:
        loss = LinkFaults(drop=0.1, jitter_s=0.002)
        link = SimLink(make_vehicle(), up=loss, down=loss, seed=11)
        program, _ = _program(link, 8.0)
        program.connect()
        return program.fly()

    first, second = fly(), fly()
    assert first["setpoints"] == second["setpoints"]
    assert first["final"] == second["final"]


def test_total_outage_trips_the_failsafe_and_the_program_recovers() -> None:
    # 12 s after boot the program is hovering near 2.5 m; the link is gone for 4 s.
    outage = ((12.0, 16.0),)
    link = SimLink(make_vehicle(), up=LinkFaults(outages=outage), down=LinkFaults(outages=outage))
    gcs = link.observe("gcs")
    program, said = _program(link, 40.0)
    program.connect()
    flight = program.fly()
    modes = [(t, _mode_name(m)) for t, m in gcs.modes()]
    failsafe_at = next(t for t, m in modes if t > 12.0 and m != "OFFBOARD")
    # COM_OF_LOSS_T (1 s) after the last setpoint, shown by the next 1 Hz heartbeat
    assert failsafe_at - 12.0 < 1.0 + 1.0 + 0.01, modes
    assert dict(modes)[failsafe_at] == "AUTO.LOITER"
    back_at = next(t for t, m in modes if t > failsafe_at and m == "OFFBOARD")
    assert 16.0 < back_at < 16.0 + 3.0, modes  # a re-entry attempt, then the heartbeat
    lost = lines_starting(said, "link lost at")
    assert len(lost) == 1 and "recovering for up to 30 s" in lost[0], said
    assert lines_starting(said, "link back at"), said
    assert lines_starting(said, "vehicle in failsafe (AUTO.LOITER)"), said
    assert lines_starting(said, "OFFBOARD again at"), said
    assert flight["link"]["offboard_reentries"] == 1 and len(flight["link"]["losses"]) == 1
    assert flight["link"]["losses"][0]["lost_s"] == pytest.approx(4.0, abs=0.6)
    assert flight["final"]["z_m"] == pytest.approx(HOVER_M, abs=0.05), "the scenario went on"
    assert flight["handback"] == "AUTO.LOITER"


def test_a_link_that_never_returns_is_given_up_after_the_recovery_window() -> None:
    faults = LinkFaults(outages=((12.0, 1e9),))  # gone for good
    link = SimLink(make_vehicle(), up=faults, down=faults)
    gcs = link.observe("gcs")
    program, said = _program(link, 60.0, recover_s=2.0)
    program.connect()
    with pytest.raises(FlightError, match=r"link lost for 2 s: giving up"):
        program.fly()
    # 2 s after the last telemetry, then the hand-back's four tries of 0.5 s (unanswered)
    assert 12.0 + 2.0 + 2.0 <= link.now() < 12.0 + 2.0 + 2.0 + 0.1, link.now()
    assert lines_starting(said, "hand-back to AUTO.LOITER failed"), said
    link.recv(3.0)  # the vehicle flies on: its own failsafe has it
    last_mode = _mode_name(gcs.modes()[-1][1])
    assert last_mode == "AUTO.LOITER", gcs.modes()[-3:]
    assert lines_starting(said, "link lost at"), said


def test_a_pilots_mode_change_still_stops_the_program() -> None:
    """Recovery is for failsafes after our link was lost, not for a pilot taking over."""
    from pymavlink.dialects.v20 import common as M

    link = SimLink(make_vehicle())
    program, said = _program(link, 60.0)
    program.connect()
    posctl = px4_modes.mode_by_name("POSCTL")
    assert posctl is not None
    link.schedule(10.0, lambda: link.inject(M.MAVLink_command_long_message(
        1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, posctl.main, posctl.sub, 0, 0, 0, 0)))
    with pytest.raises(FlightError) as failure:
        program.fly()
    assert "vehicle left OFFBOARD" in str(failure.value) and "(now POSCTL" in str(failure.value)
    assert not lines_starting(said, "switching back"), said
    assert lines_starting(said, "handed back in AUTO.LOITER"), said


def test_someone_elses_failsafe_is_not_overridden() -> None:
    """A GCS-loss failsafe while our own link is fine is the GCS's: the program stops."""
    link = SimLink(make_vehicle({"NAV_DLL_ACT": 1.0, "COM_DL_LOSS_T": 5.0}))
    program, said = _program(link, 60.0)
    program.connect()
    link.schedule(8.0, lambda: link.inject(heartbeat_gcs()))  # a GCS, heard once
    with pytest.raises(FlightError, match=r"\(now AUTO.LOITER, armed\)"):
        program.fly()
    assert 8.0 + 5.0 <= link.now() < 8.0 + 5.0 + 1.1
    assert any("GCS link lost" in line for line in said), said
    assert not lines_starting(said, "vehicle in failsafe"), said


def test_commands_complete_through_heavy_loss() -> None:
    """Arm, mode changes and parameter reads get through 30 % loss each way when they are
    retried: a round trip survives with p = 0.7 * 0.7 = 0.49, so 4 tries (MAVSDK's 0.5 s x
    3 retries) fail a command with p = 0.51^4 = 6.8 %, the hand-shake's half-dozen requests
    a third of the time; 12 tries fail one with p = 0.51^12 < 0.04 %."""
    loss = LinkFaults(drop=0.3)
    link = SimLink(make_vehicle(), up=loss, down=loss, seed=5)
    program, said = _program(link, 5.0, command_policy=RetryPolicy(timeout_s=0.5, retries=11))
    program.connect()
    flight = program.fly()
    assert flight["handback"] == "AUTO.LOITER", said
    z = np.asarray(program.flight.z_m)
    assert z.max() > 1.0, "it flew"


def test_step_scenario_follows_altitude_and_yaw_steps() -> None:
    """``quadlink offboard --scenario step``: 2.5 -> 4 m at 10 s, yaw 0 -> 45 deg at 20 s,
    both back at 30 s; each step is reached within its 10 s leg."""
    link = SimLink(make_vehicle())
    said: list[str] = []
    program = OffboardProgram(link, ProgramConfig(scenario=scenarios.step()),  # type: ignore[arg-type]
                              log=said.append, clock=link.now)  # fmt: skip
    program.connect()
    flight = program.fly()
    log = program.flight
    t, z = np.asarray(log.t_s), np.asarray(log.z_m)
    yaw_err = np.degrees(np.asarray(log.psi))

    def at(series: np.ndarray, time_s: float) -> float:
        return float(series[np.searchsorted(t, time_s)])

    assert at(z, 9.9) == pytest.approx(2.5, abs=0.05)
    assert at(z, 19.9) == pytest.approx(4.0, abs=0.05)
    assert abs(at(yaw_err, 20.05)) > 40.0  # the target turned by 45 deg
    assert abs(at(yaw_err, 29.9)) < 2.0
    assert abs(at(yaw_err, 30.05)) > 40.0  # and back
    assert abs(at(yaw_err, 39.9)) < 2.0 and at(z, 39.9) == pytest.approx(2.5, abs=0.05)
    assert flight["handback"] == "AUTO.LOITER", said


def test_a_refused_offboard_switch_is_tried_again_while_setpoints_stream() -> None:
    """PX4 refuses OFFBOARD when its last setpoint is older than COM_OF_LOSS_T, which one
    stalled or lost setpoint can cause at a high speed-up; the program streams on and asks
    again instead of giving up the flight."""
    vehicle = make_vehicle()
    refusals: list[float] = []
    request_mode = vehicle.commander.request_mode

    def refuse_offboard_once(mode: Any) -> int:
        if mode is px4_modes.OFFBOARD and not refusals:
            refusals.append(vehicle.now_s)
            return 1  # MAV_RESULT_DENIED, as commander.request_mode answers a stale stream
        return request_mode(mode)

    vehicle.commander.request_mode = refuse_offboard_once  # type: ignore[method-assign]
    link = SimLink(vehicle)
    program, said = _program(link, 3.0)
    program.connect()
    flight = program.fly()
    assert refusals and flight["handback"] == "AUTO.LOITER", said
    assert any("trying again" in line for line in said), said
    assert max(program.flight.z_m) > 1.0  # it flew after the second request
