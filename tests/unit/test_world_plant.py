"""The world's plant step: calm is the old plant bit for bit; rotor lag, latency, a motor
fault and the mismatch act as physics says.

Expected values: the exact first-order step response 1 - e^-1 at t = tau; the paper's
plus frame (eq. 2.21-2.24) for motor 2 at 80 % in hover (robustness.md section 3:
+0.123 N m roll, 2.7e-3 N m yaw, -5 % thrust, i.e. -(1 - 0.8)/4).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadlink.model import PAPER_PARAMS, PHI, PSI, VZ, P, R, initial_state
from sitl.plant import dynamics
from sitl.world import (
    WS_ROTOR,
    Actuators,
    Latency,
    World,
    named_world,
    new_world_state,
    pack_world,
    true_params,
    world_plant_step,
)

DT = 0.001
HOVER_SPEED = PAPER_PARAMS.hover_rotor_speed_rad_s


@pytest.mark.parametrize("integrator", [dynamics.EULER, dynamics.RK4])
@pytest.mark.parametrize("literal", [False, True])
def test_calm_world_is_the_old_plant_bit_for_bit(integrator: int, literal: bool) -> None:
    rng = np.random.default_rng(4)
    world = named_world("calm")
    w, ws = pack_world(world), new_world_state(world, 9)
    p = PAPER_PARAMS.as_array()
    x_old = rng.normal(size=12)
    x_old[4] = 3.0
    x_new = x_old.copy()
    work = dynamics.new_work()
    for k in range(3000):
        speeds = rng.uniform(0.0, 320.0, 4)
        dynamics.step(x_old, speeds, p, DT, integrator, literal, True, work)
        world_plant_step(x_new, speeds, p, w, ws, k * DT, DT, integrator, literal, True, work)
    assert x_old.tobytes() == x_new.tobytes()


def _rotor_response(world: World, commands: list[np.ndarray], steps: list[int]) -> np.ndarray:
    w, ws = pack_world(world), new_world_state(world, 0, DT)
    x = initial_state((0, 0, 0, 0, 50.0, 0, 0, 0, 0, 0, 0, 0))
    work = dynamics.new_work()
    speeds, k = [], 0
    for command, n in zip(commands, steps, strict=True):
        for _ in range(n):
            world_plant_step(x, command, PAPER_PARAMS.as_array(), w, ws, k * DT, DT, 0, False,
                             False, work)  # fmt: skip
            speeds.append(ws[WS_ROTOR : WS_ROTOR + 4].copy())
            k += 1
    return np.array(speeds)


def test_rotor_lag_reaches_63_percent_at_tau_up_and_down() -> None:
    tau_up, tau_down = 0.012, 0.025  # whole numbers of 1 ms steps
    world = World(actuators=Actuators(tau_up_s=tau_up, tau_down_s=tau_down))
    low, high = np.full(4, 200.0), np.full(4, 300.0)
    n_up, n_down = int(round(tau_up / DT)), int(round(tau_down / DT))
    up = _rotor_response(world, [low, high], [1, n_up])
    assert (up[-1] - 200.0) / 100.0 == pytest.approx(1.0 - math.exp(-1.0), abs=1e-12)
    down = _rotor_response(world, [high, low], [1, n_down])
    assert (300.0 - down[-1]) / 100.0 == pytest.approx(1.0 - math.exp(-1.0), abs=1e-12)


def test_setpoint_latency_delays_commands_by_whole_steps() -> None:
    world = World(latency=Latency(setpoint_s=0.05))
    first, second = np.full(4, 200.0), np.full(4, 250.0)
    speeds = _rotor_response(world, [first, second], [10, 80])
    change = int(np.argmax(speeds[:, 0] != 200.0))
    assert change == 10 + 50  # the command given at step 10 acts at step 60
    assert np.all(speeds[change:, 0] == 250.0)


def test_motor2_at_80_percent_gives_the_reference_torques_and_thrust_loss() -> None:
    """In hover, one Euler step from rest: torque = I * (rate change)/dt and
    thrust = m (vz change/dt + g), exactly (no friction or gyroscopic term at rest)."""
    world = named_world("motor2_80")  # rotor 2, eta 0.8, from t = 5 s
    p = PAPER_PARAMS
    w = pack_world(world)
    hover = np.full(4, HOVER_SPEED)

    def one_step(t_s: float) -> np.ndarray:
        x = initial_state((0, 0, 0, 0, 6.0, 0, 0, 0, 0, 0, 0, 0))
        world_plant_step(x, hover, p.as_array(), w, new_world_state(world, 1), t_s, DT, 0,
                         False, True, dynamics.new_work())  # fmt: skip
        return x

    before = one_step(4.999)
    assert before[P] == 0.0 and before[R] == 0.0 and abs(before[VZ]) < 1e-12
    after = one_step(5.0)
    roll_torque = p.ixx_kg_m2 * after[P] / DT
    yaw_torque = p.izz_kg_m2 * after[R] / DT
    thrust = p.mass_kg * (after[VZ] / DT + p.gravity_m_s2)
    assert roll_torque == pytest.approx(0.123, rel=0.01)  # l (1 - eta) m g / 4 = 0.1226 N m
    assert yaw_torque == pytest.approx(2.7e-3, rel=0.02)  # d (1 - eta) m g / (4 b)
    assert thrust / p.hover_thrust_n - 1.0 == pytest.approx(-(1.0 - 0.8) / 4.0, rel=1e-9)
    assert after[PHI] == 0.0 and after[PSI] == 0.0  # Euler: angles move one step later


def test_payload_world_is_heavier_by_30_percent_and_keeps_its_inertia() -> None:
    world = named_world("payload_30")
    plant = true_params(world, PAPER_PARAMS)
    assert plant.mass_kg == pytest.approx(1.3 * 0.5)
    assert plant.ixx_kg_m2 == PAPER_PARAMS.ixx_kg_m2
    # Hover speeds of the nominal vehicle no longer hold it: it sinks at g (1 - 1/1.3).
    x = initial_state((0, 0, 0, 0, 6.0, 0, 0, 0, 0, 0, 0, 0))
    world_plant_step(
        x,
        np.full(4, HOVER_SPEED),
        plant.as_array(),
        pack_world(world),
        new_world_state(world, 0),
        0.0,
        DT,
        0,
        False,
        True,
        dynamics.new_work(),
    )
    assert x[VZ] / DT == pytest.approx(-9.81 * (1.0 - 1.0 / 1.3), rel=1e-9)


def test_probe_adds_d_sin_omega_t_to_z_acceleration() -> None:
    world = named_world("lipschitz_probe")
    d, omega = world.probe.amplitude_m_s2, world.probe.omega_rad_s
    assert d * omega == pytest.approx(0.9 * 1.0 * (1.0 / 0.5))  # 0.9 alpha_z K_m (Table I, m)
    t = 0.5 * math.pi / omega  # sin = 1
    x = initial_state((0, 0, 0, 0, 6.0, 0, 0, 0, 0, 0, 0, 0))
    world_plant_step(
        x,
        np.full(4, HOVER_SPEED),
        PAPER_PARAMS.as_array(),
        pack_world(world),
        new_world_state(world, 0),
        t,
        DT,
        0,
        False,
        True,
        dynamics.new_work(),
    )
    assert x[VZ] / DT == pytest.approx(d, rel=1e-9)


@pytest.mark.parametrize("wind_ned", [(4.0, 0.0, 0.0), (0.0, 4.0, 0.0), (0.0, 0.0, 3.0)])
def test_wind_pushes_the_vehicle_the_way_the_air_goes(wind_ned: tuple[float, float, float]) -> None:
    """At rest in hover, the first step's acceleration is the drag k w / m along the air's
    velocity, in NED once the NWU state is turned by quadlink.frames."""
    from quadlink.frames import vector_nwu_to_ned
    from sitl.world import with_constant_wind

    world = with_constant_wind(named_world("calm"), wind_ned)
    x = initial_state((0, 0, 0, 0, 6.0, 0, 0, 0, 0, 0, 0, 0))
    world_plant_step(
        x,
        np.full(4, HOVER_SPEED),
        PAPER_PARAMS.as_array(),
        pack_world(world),
        new_world_state(world, 0),
        0.0,
        DT,
        0,
        False,
        True,
        dynamics.new_work(),
    )
    accel_ned = np.array(vector_nwu_to_ned(x[1], x[3], x[5])) / DT
    k, m = PAPER_PARAMS.trans_drag_n_s_m[0], PAPER_PARAMS.mass_kg
    assert accel_ned == pytest.approx(k / m * np.array(wind_ned), abs=1e-9)
