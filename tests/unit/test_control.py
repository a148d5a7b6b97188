"""The super-twisting law, the HOSMC loops, and the gain condition of eq. 3.4."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadlink.control.hosmc import PAPER_GAINS, Hosmc
from quadlink.control.supertwisting import (
    SaturationOn,
    SuperTwisting,
    SuperTwistingGains,
    check_gains,
    lambda_bound,
)
from quadlink.model import PAPER_INITIAL_STATE, PAPER_PARAMS, PHI, PSI, THETA, Z, initial_state
from sitl.plant.quadrotor import ModelOptions, Quadrotor

DT = 0.001


def test_super_twisting_step_is_eq_3_3() -> None:
    loop = SuperTwisting(SuperTwistingGains(lam=2.0, alpha=3.0), integral=0.5)
    u = loop.update(4.0, DT)
    assert u == pytest.approx(-2.0 * 2.0 + 0.5)
    assert loop.integral == pytest.approx(0.5 - 3.0 * DT)
    loop.update(-1.0, DT)
    assert loop.integral == pytest.approx(0.5 - 3.0 * DT + 3.0 * DT)


def test_u_max_bleeds_the_integral_term() -> None:
    for saturation_on in (SaturationOn.INTEGRAL, SaturationOn.TOTAL):
        gains = SuperTwistingGains(lam=1.0, alpha=1.0, u_max=1.0, saturation_on=saturation_on)
        loop = SuperTwisting(gains, integral=5.0)
        loop.update(0.01, DT)
        assert loop.integral == pytest.approx(5.0 - 5.0 * DT), "u' = -u outside U_M"


def test_saturation_on_total_control_reads_the_whole_u() -> None:
    gains = SuperTwistingGains(lam=10.0, alpha=1.0, u_max=5.0, saturation_on=SaturationOn.TOTAL)
    loop = SuperTwisting(gains, integral=1.0)
    loop.update(1.0, DT)  # U = -10 + 1: |U| > U_M although |u| < U_M
    assert loop.integral == pytest.approx(1.0 - DT)


def test_boundary_layer_softens_the_switch() -> None:
    gains = SuperTwistingGains(lam=0.0, alpha=2.0, boundary_layer=0.1)
    loop = SuperTwisting(gains)
    loop.update(0.05, DT)
    assert loop.integral == pytest.approx(-2.0 * 0.5 * DT)


def test_gains_validate() -> None:
    with pytest.raises(ValueError, match="lam"):
        SuperTwistingGains(lam=math.nan, alpha=1.0)
    with pytest.raises(ValueError, match="u_max"):
        SuperTwistingGains(lam=1.0, alpha=1.0, u_max=0.0)


def test_gain_condition_of_eq_3_4() -> None:
    bound = lambda_bound(c_bound=1.0, k_min=1.0, k_max=1.0, q=0.5, alpha=2.0)
    assert bound == pytest.approx(math.sqrt(2.0) * 3.0 * 1.5 / 0.5)
    kw = dict(c_bound=1.0, k_min=1.0, k_max=1.0, q=0.5, u_max=10.0)
    assert check_gains(bound * 1.01, 2.0, **kw).satisfied
    assert not check_gains(bound * 0.99, 2.0, **kw).satisfied
    low_alpha = check_gains(100.0, 0.9, **kw)
    assert not low_alpha.alpha_ok and not low_alpha.satisfied and low_alpha.lam_min == math.inf
    assert not check_gains(100.0, 2.0, **{**kw, "q": 1.0}).q_ok


def test_table_i_phi_gains_meet_eq_3_4_only_for_small_c() -> None:
    """For phi, g = 1/Ixx = 200 (eq. 3.10): lambda = 0.5, alpha = 1 of Table I satisfy
    the theorem when |h'| stays below about 60 rad/s^3, not for C = 100."""
    g = 1.0 / PAPER_PARAMS.ixx_kg_m2
    kw = dict(k_min=g, k_max=g, q=0.5, u_max=5.0)
    assert check_gains(PAPER_GAINS.phi.lam, PAPER_GAINS.phi.alpha, c_bound=50.0, **kw).satisfied
    at_100 = check_gains(PAPER_GAINS.phi.lam, PAPER_GAINS.phi.alpha, c_bound=100.0, **kw)
    assert at_100.alpha_ok and not at_100.lam_ok


@pytest.mark.parametrize("channel,index", [("z", Z), ("phi", PHI), ("theta", THETA), ("psi", PSI)])
def test_each_loop_converges_from_the_paper_initial_conditions(channel: str, index: int) -> None:
    quad = Quadrotor(options=ModelOptions(literal_equations=False, rotor_saturation=False,
                                          ground_plane=False),
                     state=initial_state(PAPER_INITIAL_STATE))  # fmt: skip
    ctrl = Hosmc(PAPER_GAINS)
    reference = np.zeros(12)
    sigmas = []
    for _ in range(5000):
        quad.apply_controls(ctrl.update(quad.state, reference, DT), DT)
        sigmas.append(ctrl.sigmas[("z", "phi", "theta", "psi").index(channel)])
    assert abs(quad.state[index]) < 0.01
    assert abs(quad.state[index + 1]) < 0.05
    assert abs(sigmas[-1]) < 0.02 < abs(sigmas[0])


def test_tracks_a_setpoint_not_only_zero() -> None:
    quad = Quadrotor(state=initial_state((0, 0, 0, 0, 1.0, 0, 0, 0, 0, 0, 0, 0)))
    ctrl = Hosmc(PAPER_GAINS, thrust_ff_n=PAPER_PARAMS.hover_thrust_n)
    reference = np.zeros(12)
    reference[[Z, PHI, THETA, PSI]] = (3.0, 0.05, -0.05, 3.0)
    realisable = []
    for _ in range(8000):
        realisable.append(quad.apply_controls(ctrl.update(quad.state, reference, DT), DT))
    # A 3 rad yaw step asks far more torque than d allows, so the rotors saturate on the
    # way; once there, the hold is within what they give.
    assert not all(realisable) and all(realisable[-1000:])
    assert quad.state[Z] == pytest.approx(3.0, abs=0.01)
    assert quad.state[[PHI, THETA]] == pytest.approx([0.05, -0.05], abs=0.005)
    assert quad.state[PSI] == pytest.approx(3.0, abs=0.01)


def test_yaw_error_takes_the_short_way_round() -> None:
    ctrl = Hosmc(PAPER_GAINS)
    state = initial_state((0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 3.1, 0))
    reference = np.zeros(12)
    reference[PSI] = -3.1  # 0.083 rad away across +-pi, not 6.2 rad
    ctrl.update(state, reference, DT)
    assert ctrl.sigmas[3] == pytest.approx(3.0 * (6.2 - 2 * math.pi), abs=1e-9)


def test_update_rejects_wrong_shapes() -> None:
    with pytest.raises(ValueError, match="12-vectors"):
        Hosmc().update(np.zeros(6), np.zeros(12), DT)
