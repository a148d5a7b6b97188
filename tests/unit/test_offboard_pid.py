"""``quadlink offboard --controller pid``: PX4's vertical cascade as the offboard altitude
loop, stepped in-process against the plant and the vehicle's inner attitude loop."""

from __future__ import annotations

import numpy as np
import pytest
from offboard_plant import fly

from quadlink.control.pid import S_Z_INT
from quadlink.model import PAPER_PARAMS, Z
from quadlink.offboard import cli, scenarios
from quadlink.offboard.controller import Estimate, OffboardController, VehicleModel


def test_pid_takes_off_and_holds_altitude_at_hover_thrust() -> None:
    # PX4's vertical loop: slowest linear pole -0.53 /s (tests/unit/test_pid.py), so a
    # 2.5 m climb is within 2 cm well before 20 s; at rest the thrust is m g / T_max.
    states, thrusts = fly(scenarios.hover(2.5), 30.0, OffboardController(controller="pid"))
    settled = states[2000:]  # from 20 s
    assert np.max(np.abs(settled[:, Z] - 2.5)) < 0.02
    hover = PAPER_PARAMS.hover_thrust_n / PAPER_PARAMS.max_thrust_n
    assert np.max(np.abs(thrusts[2000:] - hover)) < 0.005  # no chattering, no offset
    assert abs(states[-1, 0]) < 0.05 and abs(states[-1, 2]) < 0.05


def test_pid_absorbs_a_wrong_mass_in_its_integrator() -> None:
    # The program believes 0.4 kg; the vehicle is 0.5 kg. MPC_THR_HOVER is then 0.8 of
    # the truth and, at rest, T_h_est (g + I_z) / g = T_h_true gives I_z = g / 4.
    ctrl = OffboardController(VehicleModel(mass_kg=0.4), controller="pid")
    states, _ = fly(scenarios.hover(2.5), 40.0, ctrl)
    assert abs(states[-1, Z] - 2.5) < 0.02
    assert ctrl.pid_state[S_Z_INT] == pytest.approx(PAPER_PARAMS.gravity_m_s2 * 0.25, rel=0.01)


def test_pid_follows_an_altitude_step_without_exceeding_px4_climb_limit() -> None:
    # The step scenario: 2.5 m, then 4 m at 10 s. Climb rate <= P_z x 1.5 m = 1.5 m/s
    # (below MPC_Z_VEL_MAX_UP) plus what the velocity loop's lag adds.
    states, _ = fly(scenarios.step(), 20.0, OffboardController(controller="pid"))
    assert abs(states[-1, Z] - 4.0) < 0.02
    assert np.max(states[1000:, Z + 1]) < 1.5 * 1.1


def test_pid_setpoint_reports_the_altitude_error() -> None:
    ctrl = OffboardController(controller="pid")
    sp = ctrl.update(Estimate(0, 0, -2.0, 0, 0, 0, 0, 0, 0), scenarios.hover(2.5).target(0.0),
                     0.01)  # fmt: skip
    assert sp.sigma_z == pytest.approx(-0.5)
    # 0.5 m low at rest: a = P_v P_z 0.5 = 2 m/s^2, T = T_h (g + 2) / g.
    hover = PAPER_PARAMS.hover_thrust_n / PAPER_PARAMS.max_thrust_n
    g = PAPER_PARAMS.gravity_m_s2
    assert sp.thrust_norm == pytest.approx(hover * (g + 2.0) / g, rel=1e-12)
    assert sp.thrust_n == pytest.approx(sp.thrust_norm * PAPER_PARAMS.max_thrust_n)


def test_unknown_controller_is_refused() -> None:
    with pytest.raises(ValueError, match="controller"):
        OffboardController(controller="lqr")  # type: ignore[arg-type]


def test_cli_bad_controller_is_one_line_and_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["--controller", "lqr"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--controller" in err and "pid" in err
