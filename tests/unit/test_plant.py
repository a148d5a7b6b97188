"""Physics of the plant: equilibria, free fall, signs and energy of drag and gyroscopic terms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadlink.model import PAPER_PARAMS, PHI, PSI, THETA, VX, VZ, P, Q, R, Z, initial_state
from sitl.plant import dynamics
from sitl.plant.mixer import controls_from_rotor_speeds, mix
from sitl.plant.quadrotor import ModelOptions, Quadrotor

DT = 0.001
NO_GROUND = ModelOptions(ground_plane=False)


@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_hover_rotor_speed_holds_altitude(integrator: str) -> None:
    quad = Quadrotor(
        options=ModelOptions(integrator=integrator),  # type: ignore[arg-type]
        state=initial_state((0, 0, 0, 0, 3.0, 0, 0, 0, 0, 0, 0, 0)),
    )
    hover = np.full(4, PAPER_PARAMS.hover_rotor_speed_rad_s)
    for _ in range(10_000):
        quad.step(hover, DT)
    assert abs(quad.state[Z] - 3.0) < 1e-9
    assert abs(quad.state[VZ]) < 1e-9
    assert np.allclose(quad.state[[PHI, THETA, PSI]], 0.0)


def test_free_fall_at_g_with_rotors_off() -> None:
    params = PAPER_PARAMS.with_(trans_drag_n_s_m=(0.0, 0.0, 0.0))
    quad = Quadrotor(
        params,
        ModelOptions(integrator="rk4", ground_plane=False),
        state=initial_state((0, 0, 0, 0, 100.0, 0, 0, 0, 0, 0, 0, 0)),
    )
    for _ in range(2000):
        quad.step(np.zeros(4), DT)
    t = 2.0
    assert quad.state[Z] == pytest.approx(100.0 - 0.5 * params.gravity_m_s2 * t**2, abs=1e-9)
    assert quad.state[VZ] == pytest.approx(-params.gravity_m_s2 * t, abs=1e-9)


def test_drag_gives_terminal_velocity_m_g_over_k3() -> None:
    quad = Quadrotor(
        options=ModelOptions(integrator="rk4", ground_plane=False),
        state=initial_state((0, 0, 0, 0, 1000.0, 0, 0, 0, 0, 0, 0, 0)),
    )
    for _ in range(30_000):
        quad.step(np.zeros(4), DT)
    terminal = PAPER_PARAMS.hover_thrust_n / PAPER_PARAMS.trans_drag_n_s_m[2]
    assert quad.state[VZ] == pytest.approx(-terminal, rel=1e-6)


def test_translational_drag_decays_velocity_at_k_over_m() -> None:
    quad = Quadrotor(
        options=ModelOptions(integrator="rk4", ground_plane=False),
        state=initial_state((0, 2.0, 0, 0, 50.0, 0, 0, 0, 0, 0, 0, 0)),
    )
    for _ in range(1000):
        quad.step(np.zeros(4), DT)
    rate = PAPER_PARAMS.trans_drag_n_s_m[0] / PAPER_PARAMS.mass_kg
    assert quad.state[VX] == pytest.approx(2.0 * math.exp(-rate * 1.0), rel=1e-8)


def _rates_derivative(
    rates: tuple[float, float, float], literal: bool, omega_r: float = 0.0, params=PAPER_PARAMS
) -> np.ndarray:  # type: ignore[no-untyped-def]
    x = initial_state((0, 0, 0, 0, 10, 0, 0, rates[0], 0, rates[1], 0, rates[2]))
    out = np.empty(12)
    dynamics.derivatives_from_controls(x, np.zeros(4), omega_r, params.as_array(), literal, out)
    return out[[P, Q, R]]


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_rotational_friction_opposes_motion(sign: float) -> None:
    # One axis at a time, so the body gyroscopic terms vanish and friction acts alone.
    for axis in range(3):
        rates = [0.0, 0.0, 0.0]
        rates[axis] = sign * 2.0
        alone = _rates_derivative(tuple(rates), literal=False)  # type: ignore[arg-type]
        assert alone[axis] * rates[axis] < 0.0, "friction must slow the rotation"


def test_printed_friction_speeds_up_negative_rates() -> None:
    """Eq. 2.20 as printed, -k4 phi'^2, pushes a negative rate further negative."""
    accel = _rates_derivative((-2.0, 0.0, 0.0), literal=True)
    assert accel[0] < 0.0


def test_gyroscopic_moments_conserve_rotational_energy() -> None:
    """Eq. 2.15-2.16 are cross products: they turn the rate vector, never add energy."""
    params = PAPER_PARAMS.with_(
        rot_friction_n_m_s2=(0.0, 0.0, 0.0), iyy_kg_m2=0.007
    )  # unequal inertia so eq. 2.15 is non-zero
    inertia = np.array([params.ixx_kg_m2, params.iyy_kg_m2, params.izz_kg_m2])
    rates = np.array([1.3, -0.7, 2.1])
    for omega_r in (0.0, 350.0, -800.0):
        accel = _rates_derivative(tuple(rates), literal=False, omega_r=omega_r, params=params)  # type: ignore[arg-type]
        assert np.any(np.abs(accel) > 1.0), "the gyroscopic terms must act"
        power = float(np.sum(inertia * rates * accel))
        assert abs(power) < 1e-12


def test_propeller_gyroscope_sign_follows_eq_2_16() -> None:
    params = PAPER_PARAMS.with_(rot_friction_n_m_s2=(0.0, 0.0, 0.0))
    accel = _rates_derivative((0.0, 1.0, 0.0), literal=False, omega_r=100.0, params=params)
    expected = -params.rotor_inertia_kg_m2 * 100.0 * 1.0 / params.ixx_kg_m2
    assert accel[0] == pytest.approx(expected)


def test_ground_plane_holds_the_vehicle() -> None:
    quad = Quadrotor(state=initial_state((0, 1.0, 0, 0, 1.0, 0, 0, 0, 0, 0, 0, 0)))
    lowest = math.inf
    for _ in range(3000):
        quad.step(np.zeros(4), DT)
        lowest = min(lowest, quad.state[Z])
    assert lowest >= 0.0
    assert quad.on_ground
    assert quad.state[Z] == 0.0 and quad.state[VZ] == 0.0 and quad.state[VX] == 0.0


def test_vehicle_lifts_off_the_ground_with_enough_thrust() -> None:
    quad = Quadrotor()
    assert quad.on_ground
    speeds = np.full(4, 1.2 * PAPER_PARAMS.hover_rotor_speed_rad_s)
    for _ in range(1000):
        quad.step(speeds, DT)
    assert quad.state[Z] > 0.1 and not quad.on_ground


def test_mixer_round_trips_realisable_commands() -> None:
    rng = np.random.default_rng(7)
    for _ in range(200):
        controls = np.array(
            [
                rng.uniform(2.0, 9.0),
                rng.uniform(-0.2, 0.2),
                rng.uniform(-0.2, 0.2),
                rng.uniform(-0.01, 0.01),
            ]
        )
        speeds, feasible = mix(controls, PAPER_PARAMS)
        assert feasible
        assert np.allclose(controls_from_rotor_speeds(speeds, PAPER_PARAMS), controls, rtol=1e-9)


def test_mixer_saturates_and_reports_unrealisable_commands() -> None:
    w_max = PAPER_PARAMS.max_rotor_speed_rad_s
    for controls in ([-50.0, 0.1, 0.0, 0.0], [40.0, 0.0, 0.0, 0.0], [5.0, 3.0, -3.0, 0.5]):
        speeds, feasible = mix(np.array(controls), PAPER_PARAMS)
        assert not feasible
        assert np.all(speeds >= 0.0) and np.all(speeds <= w_max + 1e-9)


def test_mixer_keeps_roll_pitch_over_yaw_when_saturating() -> None:
    hover = PAPER_PARAMS.hover_thrust_n
    wanted = np.array([hover, 0.2, -0.1, 0.5])  # yaw far beyond what d allows
    speeds, feasible = mix(wanted, PAPER_PARAMS)
    got = controls_from_rotor_speeds(speeds, PAPER_PARAMS)
    assert not feasible
    assert got[1:3] == pytest.approx(wanted[1:3], rel=1e-6)
    assert 0.0 < got[3] < wanted[3]


def test_mixer_without_saturation_reverses_rotors() -> None:
    speeds, feasible = mix(np.array([-10.0, 0.0, 0.0, 0.0]), PAPER_PARAMS, saturate=False)
    assert not feasible and np.all(speeds < 0.0)
    assert controls_from_rotor_speeds(speeds, PAPER_PARAMS)[0] == pytest.approx(-10.0)


def test_params_reject_nonsense() -> None:
    with pytest.raises(ValueError, match="mass_kg"):
        PAPER_PARAMS.with_(mass_kg=-1.0)
    with pytest.raises(ValueError, match="max_rotor_speed"):
        PAPER_PARAMS.with_(max_rotor_speed_rad_s=float("nan"))
    with pytest.raises(ValueError, match="integrator"):
        ModelOptions(integrator="ode45")  # type: ignore[arg-type]


def test_max_thrust_is_documented_normalisation() -> None:
    p = PAPER_PARAMS
    assert p.max_thrust_n == pytest.approx(4 * p.lift_coeff_n_s2 * p.max_rotor_speed_rad_s**2)
    assert 2.0 < p.max_thrust_n / p.hover_thrust_n < 3.0
