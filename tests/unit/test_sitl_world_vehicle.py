"""The SITL vehicle in a world (sitl/autopilot/world_vehicle.py): wind, sensors, latency, motor
failure injection and the PID inner loop, stepped by hand on simulated time.

Expected values come from physics (a force balance, the paper's eq. 2.21-2.33 written out
here), from the world's configuration (noise sigmas, latencies) or from the world's own
kernels called directly (the agreement test), never from the vehicle under test.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

try:  # main keeps the in-process GCS client in tests/vehicle_client.py
    from vehicle_client import Client
except ImportError:  # before that move: in the vehicle's own test module
    from test_sitl_vehicle import Client

from quadlink.mavlink import px4_modes as modes
from quadlink.mavlink.codec import mavlink2 as M
from quadlink.mavlink.params import encode_param_value as encode_value
from quadlink.model import PAPER_INITIAL_STATE, PAPER_PARAMS, PHI, PSI, THETA, VZ, P, Q, R, Z
from sitl import world as worldlib
from sitl.autopilot.config import VehicleConfig
from sitl.autopilot.parameters import INT32
from sitl.autopilot.vehicle import Vehicle
from sitl.plant.mixer import mix
from sitl.plant.quadrotor import Quadrotor

QUAD = PAPER_PARAMS
DT = 1e-3


def flying(config: VehicleConfig, hold_s: float) -> Client:
    """A vehicle that took off (MIS_TAKEOFF_ALT) and then held for ``hold_s``."""
    client = Client(Vehicle(config))
    assert client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert client.command(M.MAV_CMD_NAV_TAKEOFF) == M.MAV_RESULT_ACCEPTED
    for _ in range(100):
        client.advance(0.1)
        if client.vehicle.mode is modes.AUTO_LOITER:
            break
    assert client.vehicle.mode is modes.AUTO_LOITER, "takeoff never completed"
    client.advance(hold_s)
    client.inbox.clear()
    return client


@pytest.mark.parametrize(("world", "wind"), [("const_wind", None), ("calm", (0.0, 4.0, 0.0)),
                                             ("calm", (-3.0, 2.0, 0.0))])  # fmt: skip
def test_hovering_in_a_constant_wind_leans_into_it_and_holds_position(
    world: str, wind: tuple[float, float, float] | None
) -> None:
    base = worldlib.named_world(world)
    w = worldlib.with_constant_wind(base, wind) if wind is not None else base
    wn, we, _ = w.wind.mean_ned_m_s
    client = flying(VehicleConfig(world=w), hold_s=30.0)
    hold_xy = client.vehicle.navigator.hold_xy
    client.advance(10.0)
    # Force balance at rest in air moving at w (paper eq. 2.26 on the airspeed 0 - w):
    # the drag k w pushes downwind, the thrust's horizontal part T (-sin th cos ph, sin ph)
    # (NED, yaw 0) must cancel it while T cos th cos ph = m g.
    k = QUAD.trans_drag_n_s_m[0]
    mg = QUAD.mass_kg * QUAD.gravity_m_s2
    expected_pitch = math.atan2(k * wn, mg)
    expected_roll = math.atan2(-k * we * math.cos(expected_pitch), mg)
    attitudes = client.take("ATTITUDE")
    assert len(attitudes) >= 900
    roll = np.mean([m.roll for m in attitudes])
    pitch = np.mean([m.pitch for m in attitudes])
    assert roll == pytest.approx(expected_roll, abs=2e-3)
    assert pitch == pytest.approx(expected_pitch, abs=2e-3)
    assert math.hypot(roll, pitch) > math.radians(9.0)  # a real lean, not a level hover
    # ... and holds the position Hold took (NED north = x, east = -y), not drifting downwind.
    positions = client.take("LOCAL_POSITION_NED")
    north = np.array([m.x for m in positions])
    east = np.array([m.y for m in positions])
    assert np.max(np.abs(north - hold_xy[0])) < 0.02
    assert np.max(np.abs(east + hold_xy[1])) < 0.02
    assert np.max(np.abs([m.z + 2.5 for m in positions])) < 0.05  # MIS_TAKEOFF_ALT


def test_noisy_sensors_telemetry_differs_from_the_truth_with_the_configured_statistics() -> None:
    world = worldlib.named_world("noisy_sensors")
    sensors = world.sensors
    vehicle = flying(VehicleConfig(world=world, world_seed=11), hold_s=5.0).vehicle
    codec = Client(vehicle)
    # Truth before every step, by step index: the IMU samples the state before step k
    # when k is a multiple of its period (250 Hz at 1 kHz: every 4th step).
    imu_every = round(1.0 / (sensors.imu_rate_hz * DT))
    truth_at: dict[int, np.ndarray] = {}
    pairs = []
    for _ in range(20_000):
        k = vehicle.step_count
        truth_at[k] = vehicle.truth_state.copy()
        vehicle.step()
        for msg in codec.collect():
            if msg.get_type() == "HIGHRES_IMU":
                sample_k = (k // imu_every) * imu_every
                pairs.append((msg, truth_at[sample_k]))
            elif msg.get_type() == "ATTITUDE":
                pairs.append((msg, vehicle.truth_state.copy()))
        codec.inbox.clear()
    imu = [(m, t) for m, t in pairs if m.get_type() == "HIGHRES_IMU"]
    att = [(m, t) for m, t in pairs if m.get_type() == "ATTITUDE"]
    assert len(imu) >= 950 and len(att) >= 1900
    # Gyro (FRD: p, -q, -r) = truth + a per-run bias + white noise of the configured sigma.
    errors = np.array([[m.xgyro - t[P], m.ygyro + t[Q], m.zgyro + t[R]] for m, t in imu])
    assert np.std(errors, axis=0) == pytest.approx([sensors.gyro_noise_rad_s] * 3, rel=0.12)
    assert np.all(np.abs(np.mean(errors, axis=0)) < 5 * sensors.gyro_bias_sigma_rad_s)
    # The attitude the ground sees is the estimate: it differs from the truth, a little.
    roll_err = np.array([m.roll - t[PHI] for m, t in att])
    assert 1e-4 < np.sqrt(np.mean(roll_err**2)) < 0.05
    assert vehicle.estimate is not vehicle.truth_state
    # ... while the truth hovers where Hold holds it.
    truth = np.array(list(truth_at.values()))
    assert np.max(np.abs(truth[:, Z] - 2.5)) < 0.3
    assert np.max(np.abs(truth[:, PHI])) < 0.1 and np.max(np.abs(truth[:, THETA])) < 0.1


def test_the_pid_inner_loop_takes_off_and_holds() -> None:
    client = flying(VehicleConfig(controller="pid"), hold_s=10.0)
    vehicle = client.vehicle
    hold = (*vehicle.navigator.hold_xy, vehicle.navigator.z_ref.target_m)
    client.advance(5.0)
    positions = client.take("LOCAL_POSITION_NED")
    assert len(positions) >= 140
    for m in positions:
        assert (m.x, -m.y, -m.z) == pytest.approx(hold, abs=0.02)
    assert abs(hold[2] - 2.5) < 0.2  # took off to MIS_TAKEOFF_ALT
    assert np.any(vehicle.autopilot.pid_state != 0.0)  # the PID flew ...
    assert np.all(vehicle.autopilot.hosmc.integrals == 0.0)  # ... the HOSMC did not


def test_hosmc_and_pid_fly_the_same_modes_differently() -> None:
    """The controller choice reaches the inner loop of every mode (here POSCTL)."""
    states = []
    for controller in ("hosmc", "pid"):
        client = flying(VehicleConfig(controller=controller), hold_s=1.0)
        assert client.set_mode(modes.POSCTL) == M.MAV_RESULT_ACCEPTED
        client.vehicle.truth_state[PSI] += 0.2  # a yaw error for the loops to take out
        client.advance(3.0)
        assert abs(client.vehicle.truth_state[PSI]) < 0.05
        states.append(client.vehicle.truth_state.copy())
    assert states[0].tobytes() != states[1].tobytes()


def _euler_step_roll_and_climb(state: np.ndarray, speeds: np.ndarray, scale: np.ndarray
                               ) -> tuple[float, float]:  # fmt: skip
    """phi' and z' after one Euler step of the paper's eq. 2.30-2.31 with rotor i's
    thrust and reaction torque times scale[i] (plus frame: U2 = l (F4 - F2), eq. 2.22)."""
    b, d, arm = QUAD.lift_coeff_n_s2, QUAD.yaw_drag_coeff_n_m_s2, QUAD.arm_length_m
    f = scale * b * speeds**2
    u1, u2 = f.sum(), arm * (f[3] - f[1])
    omega_r = speeds[0] - speeds[1] + speeds[2] - speeds[3]
    s = state
    phi_acc = (u2 - QUAD.rotor_inertia_kg_m2 * omega_r * s[Q]
               - (QUAD.izz_kg_m2 - QUAD.iyy_kg_m2) * s[Q] * s[R]
               - QUAD.rot_friction_n_m_s2[0] * s[P] * abs(s[P])) / QUAD.ixx_kg_m2  # fmt: skip
    z_acc = (math.cos(s[PHI]) * math.cos(s[THETA]) * u1 / QUAD.mass_kg
             - QUAD.trans_drag_n_s_m[2] / QUAD.mass_kg * s[VZ] - QUAD.gravity_m_s2)  # fmt: skip
    del d
    return s[P] + DT * phi_acc, s[VZ] + DT * z_acc


def test_inject_failure_needs_sys_failure_en_and_cuts_the_motor_as_physics_says() -> None:
    client = flying(VehicleConfig(), hold_s=2.0)
    vehicle = client.vehicle
    inject = M.MAV_CMD_INJECT_FAILURE
    motor, off, ok = M.FAILURE_UNIT_SYSTEM_MOTOR, M.FAILURE_TYPE_OFF, M.FAILURE_TYPE_OK
    assert client.command(inject, motor, off, 2) == M.MAV_RESULT_DENIED  # PX4: disabled
    assert any("SYS_FAILURE_EN" in t for t in client.texts())
    client.send(M.MAVLink_param_set_message(1, 1, b"SYS_FAILURE_EN", encode_value(1, INT32),
                                            M.MAV_PARAM_TYPE_INT32))  # fmt: skip
    assert vehicle.params["SYS_FAILURE_EN"] == 1
    assert client.command(inject, motor, M.FAILURE_TYPE_WRONG, 2) == M.MAV_RESULT_UNSUPPORTED
    assert client.command(inject, M.FAILURE_UNIT_SENSOR_GYRO, off, 0) == M.MAV_RESULT_UNSUPPORTED
    assert client.command(inject, motor, off, 5) == M.MAV_RESULT_DENIED  # no motor 5
    assert vehicle.world.rotor_scales == (1.0, 1.0, 1.0, 1.0) and not vehicle.world_active

    def one_step(scale: tuple[float, ...]) -> None:
        before = vehicle.truth_state.copy()
        vehicle.step()
        speeds = vehicle.plant.rotor_speeds_rad_s.copy()
        roll_rate, climb = _euler_step_roll_and_climb(before, speeds, np.array(scale))
        healthy = _euler_step_roll_and_climb(before, speeds, np.ones(4))
        assert vehicle.truth_state[P] == pytest.approx(roll_rate, rel=1e-9, abs=1e-12)
        assert vehicle.truth_state[VZ] == pytest.approx(climb, rel=1e-9, abs=1e-12)
        if scale != (1.0, 1.0, 1.0, 1.0):  # the healthy model would not fit: a real change
            assert abs(vehicle.truth_state[P] - healthy[0]) > 1e-4

    one_step((1.0, 1.0, 1.0, 1.0))
    assert client.command(inject, motor, off, 2) == M.MAV_RESULT_ACCEPTED
    assert vehicle.world.rotor_scales == (1.0, 0.0, 1.0, 1.0) and vehicle.world_active
    for _ in range(3):
        one_step((1.0, 0.0, 1.0, 1.0))  # rotor 2 (right) gives nothing: rolls right
    assert vehicle.truth_state[P] > 0.0
    assert client.command(inject, motor, ok, 2) == M.MAV_RESULT_ACCEPTED
    one_step((1.0, 1.0, 1.0, 1.0))
    assert client.command(inject, motor, off, 0) == M.MAV_RESULT_ACCEPTED  # every motor
    assert vehicle.world.rotor_scales == (0.0, 0.0, 0.0, 0.0)
    one_step((0.0, 0.0, 0.0, 0.0))
    client.advance(0.3)
    assert vehicle.truth_state[VZ] < -2.0  # falling


def _rich_world() -> worldlib.World:
    """Wind, gust, turbulence, lag, a motor fault, a payload, latency and noisy sensors."""
    from dataclasses import replace

    w = worldlib.named_world("mod_turb_gust")
    return replace(
        w, name="everything",
        wind=replace(w.wind, gust=replace(w.wind.gust, start_s=1.0)),
        actuators=worldlib.Actuators(tau_up_s=0.0125, tau_down_s=0.025, fault_rotor=3,
                                     fault_scale=0.9, fault_start_s=0.5),
        mismatch=worldlib.Mismatch(payload_kg=0.1, inertia_scale=(1.1, 0.9, 1.0)),
        latency=worldlib.Latency(setpoint_s=0.02),
        sensors=worldlib.Sensors(enabled=True),
    )  # fmt: skip


def test_the_vehicle_steps_the_same_world_as_the_world_kernels_to_the_bit() -> None:
    """Fixed controls, so the truth does not depend on the controllers: the vehicle's
    plant and estimate equal ``world_plant_step`` / ``world_measure`` called directly
    with the same world, seed and times."""
    world, seed = _rich_world(), 1234
    config = VehicleConfig(world=world, world_seed=seed, initial_state=PAPER_INITIAL_STATE,
                           hold_until_armed=True)  # fmt: skip
    vehicle = Vehicle(config)
    controls = np.array([QUAD.hover_thrust_n, 1e-3, -2e-3, 1e-4])
    vehicle.navigator.control = lambda state, dt: controls  # type: ignore[method-assign]
    assert vehicle.commander.arm(force=True) == M.MAV_RESULT_ACCEPTED
    plant = Quadrotor(QUAD, config.model, PAPER_INITIAL_STATE)
    w = worldlib.pack_world(world)
    ws = worldlib.new_world_state(world, seed, DT)
    p_true = worldlib.true_params(world, QUAD).as_array()
    rotor_cmd, _ = mix(controls, QUAD)
    estimate = np.zeros(12)
    for k in range(3000):  # 3 s: the fault at 0.5 s, the gust from 1 s
        worldlib.world_measure(plant.state, w, ws, k * DT, DT, estimate)
        worldlib.world_plant_step(plant.state, rotor_cmd, p_true, w, ws, k * DT, DT,
                                  plant.integrator_code, False, True, plant.work)  # fmt: skip
        vehicle.step()
        assert vehicle.estimate.tobytes() == estimate.tobytes(), k
    assert vehicle.truth_state.tobytes() == plant.state.tobytes()
    assert vehicle.world.state.tobytes() == ws.tobytes()
    assert not np.allclose(vehicle.estimate, vehicle.truth_state, atol=1e-6)


def test_same_world_and_seed_same_flight_another_seed_another() -> None:
    def fly(seed: int) -> bytes:
        config = VehicleConfig(world=worldlib.named_world("light_turb"), world_seed=seed)
        return flying(config, hold_s=3.0).vehicle.truth_state.tobytes()

    assert fly(5) == fly(5)
    assert fly(5) != fly(6)


def test_telemetry_latency_delays_the_streams_on_simulated_time() -> None:
    from dataclasses import replace

    world = replace(worldlib.named_world("calm"), name="slow_link",
                    latency=worldlib.Latency(telemetry_s=0.05))  # fmt: skip
    vehicle = Vehicle(VehicleConfig(world=world))
    client = Client(vehicle)
    lags = []
    for _ in range(1000):
        vehicle.step()
        for msg in client.collect():
            if msg.get_type() == "ATTITUDE":
                lags.append(vehicle.now_s * 1000.0 - msg.time_boot_ms)
    assert len(lags) >= 90
    assert lags == pytest.approx([50.0] * len(lags), abs=0.5)


def test_setpoint_latency_holds_the_rotor_commands_back() -> None:
    world = worldlib.named_world("latency_50ms")
    vehicle = flying(VehicleConfig(world=world), hold_s=1.0).vehicle
    delay = round(world.latency.setpoint_s / DT)
    commands, applied = [], []
    for _ in range(200):
        vehicle.step()
        commands.append(vehicle.world.rotor_command.copy())
        applied.append(vehicle.plant.rotor_speeds_rad_s.copy())
    for k in range(delay, 200):
        assert applied[k].tobytes() == commands[k - delay].tobytes()
    assert any(applied[k].tobytes() != commands[k].tobytes() for k in range(200))


def test_calm_world_keeps_the_fast_paths() -> None:
    for config in (VehicleConfig(), VehicleConfig(world=worldlib.named_world("calm"),
                                                  controller="pid")):  # fmt: skip
        vehicle = Vehicle(config)
        assert not vehicle.world_active and vehicle.estimate is vehicle.truth_state
        single: list[int] = []
        step = vehicle.step
        vehicle.step = lambda s=single, f=step: (s.append(1), f())  # type: ignore[method-assign]
        vehicle.advance_to(2.0)
        assert len(single) < 0.5 * 2000  # disarmed: mostly fused steps


def _frames(vehicle: Vehicle) -> list[bytes]:
    from quadlink.mavlink.codec import MavlinkCodec

    codec = MavlinkCodec(1, 1)
    return [codec.encode(out.message) for out in vehicle.drain()]


@pytest.mark.parametrize("controller", ["hosmc", "pid"])
def test_hold_in_a_world_runs_fused_with_the_same_result_as_step_by_step(controller: str) -> None:
    """advance_to fuses the quiet steps of Hold in a world too (world_hold_steps_kernel);
    one step at a time the vehicle ends in the same state, world state and frames."""
    from dataclasses import replace

    world = replace(worldlib.named_world("light_turb"), name="busy",
                    actuators=worldlib.Actuators(tau_up_s=0.0125, tau_down_s=0.025),
                    mismatch=worldlib.Mismatch(payload_kg=0.05),
                    sensors=worldlib.Sensors(enabled=True),
                    latency=worldlib.Latency(setpoint_s=0.02, telemetry_s=0.03))  # fmt: skip
    config = VehicleConfig(world=world, world_seed=9, controller=controller)
    fused, single = Client(Vehicle(config)), Client(Vehicle(config))
    for c in (fused, single):
        assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
        assert c.command(M.MAV_CMD_NAV_TAKEOFF) == M.MAV_RESULT_ACCEPTED
        c.vehicle.drain()
    one_by_one: list[int] = []
    step = fused.vehicle.step
    fused.vehicle.step = lambda: (one_by_one.append(1), step())  # type: ignore[method-assign]
    fused.vehicle.advance_to(8.0)
    while single.vehicle.now_s + 0.5e-3 <= 8.0:
        single.vehicle.step()
    assert fused.vehicle.mode is modes.AUTO_LOITER and not fused.vehicle.landed
    assert len(one_by_one) < 0.7 * 8000  # Hold mostly ran fused
    a, b = fused.vehicle, single.vehicle
    assert a.now_s == b.now_s
    assert a.truth_state.tobytes() == b.truth_state.tobytes()
    assert a.estimate.tobytes() == b.estimate.tobytes()
    assert a.world.state.tobytes() == b.world.state.tobytes()
    assert a.plant.rotor_speeds_rad_s.tobytes() == b.plant.rotor_speeds_rad_s.tobytes()
    assert _frames(a) == _frames(b)


@pytest.mark.parametrize(("world", "controller"), [("mod_turb_gust", "hosmc"),
                                                   ("noisy_sensors", "pid"),
                                                   ("motor2_80", "hosmc")])  # fmt: skip
def test_the_sitl_hold_step_flies_the_batch_loop_run_to_the_bit(world: str, controller: str
                                                                ) -> None:  # fmt: skip
    """The in-process robust loop (``simulate_world_runs``: hold (0, 0, 6 m) from eq. 3.17)
    and the SITL's compiled Hold step in the same world with the same seed, closed loop:
    the same truth and the same estimate at every step."""
    from quadlink.control.hosmc import actuator_limited_gains
    from quadlink.control.pid import CONTROLLER_NAMES
    from sitl.autopilot.loops import Autopilot, OuterLoopGains, ZReference
    from sitl.autopilot.world_vehicle import VehicleWorld
    from sitl.world_runs import simulate_world_runs

    n, seed = 6000, 21
    w = worldlib.named_world(world)
    run = simulate_world_runs(w, controller, np.array([seed]), duration_s=n * DT, record_run=0)
    assert run.trajectory is not None
    outer = OuterLoopGains()
    autopilot = Autopilot(QUAD, actuator_limited_gains(QUAD), outer,
                          controller=CONTROLLER_NAMES[controller])  # fmt: skip
    plant = Quadrotor(QUAD, state=PAPER_INITIAL_STATE)
    vworld = VehicleWorld(w, seed, QUAD, DT)
    estimate = plant.state if vworld.ideal_sensors else vworld.estimate
    z_ref = ZReference(6.0)
    for k in range(n):
        vworld.hold_steps(autopilot, plant, estimate, (0.0, 0.0), 0.0, z_ref,
                          outer.climb_speed_m_s, outer.descent_speed_m_s, DT, k, 1)
        assert plant.state.tobytes() == run.trajectory.state[k].tobytes(), k
        if not vworld.ideal_sensors:
            assert estimate.tobytes() == run.trajectory.estimate[k].tobytes(), k
