"""The offboard control law flown in-process against the plant and the vehicle's inner loop."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from offboard_plant import PHYSICS_DT, STEPS_PER_SETPOINT, fly

from quadlink.frames import euler_nwu_to_ned, vector_nwu_to_ned
from quadlink.model import PAPER_PARAMS, PHI, PSI, THETA
from quadlink.offboard import scenarios
from quadlink.offboard.controller import Estimate, OffboardController, VehicleModel


def test_hover_takes_off_and_holds_altitude() -> None:
    trace = fly(scenarios.hover(2.5), 30.0, OffboardController())[0]
    heights = np.array([s[4] for s in trace])
    settled = heights[len(heights) // 3 :]
    assert np.all(np.abs(settled - 2.5) < 0.05)
    assert abs(trace[-1][0]) < 0.05 and abs(trace[-1][2]) < 0.05


def test_moves_to_a_waypoint_and_turns_to_its_heading(tmp_path: Path) -> None:
    path = tmp_path / "wp.json"
    path.write_text(json.dumps([{"north_m": 3.0, "east_m": -2.0, "altitude_m": 3.0,
                                 "yaw_deg": 90.0, "hold_s": 10.0}]))  # fmt: skip
    scenario = scenarios.waypoints(scenarios.load_waypoints(path))
    trace = fly(scenario, 18.0, OffboardController(), start=(0, 0, 0, 0, 3.0) + (0,) * 7)[0]
    end = trace[-1]
    north, east, down = vector_nwu_to_ned(end[0], end[2], end[4])
    assert (north, east, -down) == pytest.approx((3.0, -2.0, 3.0), abs=0.1)
    assert euler_nwu_to_ned(end[PHI], end[THETA], end[PSI])[2] == pytest.approx(
        math.pi / 2, abs=0.02
    )


def test_bumpless_start_first_thrust_is_hover() -> None:
    ctrl = OffboardController(z_start="bumpless")
    est = Estimate(0, 0, -6.0, 0, 0, -1.0, 0.174, 0.174, 0.174)  # eq. 3.17, NED
    sp = ctrl.update(est, scenarios.paper().target(0.0), 0.01)
    assert sp.thrust_n == pytest.approx(PAPER_PARAMS.hover_thrust_n)
    assert sp.sigma_z == pytest.approx(19.0)
    assert (sp.roll_rad, sp.pitch_rad, sp.yaw_rad) == (0.0, 0.0, 0.0)


def test_thrust_is_normalised_by_the_documented_maximum() -> None:
    vehicle = VehicleModel(max_thrust_n=20.0)
    sp = OffboardController(vehicle).update(Estimate(0, 0, -2.5, 0, 0, 0, 0, 0, 0),
                                            scenarios.hover(2.5).target(0.0), 0.01)  # fmt: skip
    assert sp.thrust_norm == pytest.approx(vehicle.hover_thrust_n / 20.0)
    w, x, y, z = sp.quaternion
    assert w == pytest.approx(1.0)


@pytest.mark.parametrize("content,needle", [
    ("not json", "not JSON"),
    ('{"north_m": 1}', "JSON list"),
    ('[{"north_m": 1, "east_m": 0}]', "waypoint 0"),
    ('[{"north_m": 1, "east_m": 0, "altitude_m": -4}]', "altitude"),
])  # fmt: skip
def test_bad_waypoint_files_say_what_is_wrong(tmp_path: Path, content: str, needle: str) -> None:
    path = tmp_path / "wp.json"
    path.write_text(content)
    with pytest.raises(ValueError, match=needle):
        scenarios.load_waypoints(path)
    with pytest.raises(ValueError, match="cannot read"):
        scenarios.load_waypoints(tmp_path / "missing.json")


def test_sampled_z_loop_holds_hover_thrust_without_chattering() -> None:
    """lambda = 38 sampled at 100 Hz chatters bang-bang without the boundary layer of
    ``practical_z_gains``; with it the settled thrust stays at hover."""
    thrusts: list[float] = []
    ctrl = OffboardController(sample_period_s=PHYSICS_DT * STEPS_PER_SETPOINT)
    update = ctrl.update

    def recording(est, target, dt):  # type: ignore[no-untyped-def]
        sp = update(est, target, dt)
        thrusts.append(sp.thrust_norm)
        return sp

    ctrl.update = recording  # type: ignore[method-assign]
    fly(scenarios.hover(2.5), 15.0, ctrl)
    settled = np.asarray(thrusts[-500:])
    hover = PAPER_PARAMS.hover_thrust_n / PAPER_PARAMS.max_thrust_n
    assert np.all(np.abs(settled - hover) < 0.01)


def test_estimate_knows_when_it_is_not_finite() -> None:
    """The program holds its last setpoint instead of flying on a NaN estimate."""
    good = Estimate(0, 0, -2.0, 0, 0, 0, 0, 0, 0)
    assert good.is_finite()
    assert not Estimate(0, 0, math.nan, 0, 0, 0, 0, 0, 0).is_finite()
    assert not Estimate(0, 0, 0, 0, 0, 0, 0, math.inf, 0).is_finite()
