"""The world around the SITL vehicle: its plant step, its sensors, its latencies.

``VehicleWorld`` puts ``sitl.world`` (wind, rotor lag, motor faults, plant/model
mismatch, sensors with an estimator, latency) between the vehicle's controllers and its
plant, with the world's own kernels (``world_plant_step``, ``world_measure``): one
definition of each equation for the SITL and the batch loop. The plant steps with the
world's true parameters; the controllers keep the nominal ``VehicleConfig.quad`` and see
``estimate``, never the truth, when the sensors are noisy. A calm world (the default) is
not stepped at all: the vehicle then flies its fused calm kernels, bit for bit as before
the world existed. Hold in any other world runs fused here (``world_hold_steps_kernel``,
kept out of ``sitl.autopilot.loops`` so that the world's batch loop, which imports the
autopilot's kernels, and the autopilot do not import each other).

``DelayLine`` is the pure FIFO of the telemetry latency: messages go in with the
simulated time they were built, come out once the latency has passed. No clocks. (The
setpoint latency is the world's own rotor-command FIFO, inside ``world_plant_step``.)

``motor_failure_request`` decodes PX4's MAV_CMD_INJECT_FAILURE for motors
(shared/reference/robustness.md §3 "Motor failure injection").
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator
from dataclasses import replace
from typing import Generic, TypeVar

import numpy as np

from quadlink.jit import kernel
from quadlink.mavlink.codec import mavlink2 as M
from quadlink.model import VX, VY, VZ, QuadParams
from sitl import world as worldlib
from sitl.autopilot.loops import Autopilot, ZReference, hold_control_kernel
from sitl.plant.mixer import mix_kernel
from sitl.plant.quadrotor import Quadrotor
from sitl.world.pack import (
    W_ROTOR_SCALE,
    WS_ACCEL_SAMPLE,
    WS_GYRO_SAMPLE,
    WS_ROTOR,
    refresh_rotor_model,
)  # fmt: skip
from sitl.world.plant import world_plant_step
from sitl.world.sensors import world_measure

T = TypeVar("T")

#: An item is due once ``now + DUE_TOLERANCE_S`` reaches its time: 1 ms float steps
#: must not hold a 50 ms delay back by a step now and then (as ``sitl.autopilot.telemetry``).
DUE_TOLERANCE_S = 1e-9

#: MAV_CMD_INJECT_FAILURE's motor unit and the two types that act here (common.xml
#: FAILURE_UNIT, FAILURE_TYPE; PX4 FailureInjector.cpp).
FAILURE_UNIT_SYSTEM_MOTOR = M.FAILURE_UNIT_SYSTEM_MOTOR
FAILURE_TYPE_OK = M.FAILURE_TYPE_OK
FAILURE_TYPE_OFF = M.FAILURE_TYPE_OFF
ROTOR_COUNT = 4


class DelayLine(Generic[T]):
    """A first-in first-out delay of ``latency_s`` simulated seconds (0: pass through)."""

    __slots__ = ("latency_s", "_queue")

    def __init__(self, latency_s: float) -> None:
        self.latency_s = float(latency_s)
        self._queue: deque[tuple[float, T]] = deque()

    @property
    def active(self) -> bool:
        return self.latency_s > 0.0

    def push(self, item: T, now_s: float) -> None:
        self._queue.append((now_s + self.latency_s, item))

    def pop_due(self, now_s: float) -> Iterator[T]:
        """The items whose delay has passed at ``now_s``, in the order they went in."""
        queue = self._queue
        while queue and queue[0][0] <= now_s + DUE_TOLERANCE_S:
            yield queue.popleft()[1]

    @property
    def next_due_s(self) -> float:
        return self._queue[0][0] if self._queue else float("inf")

    def __len__(self) -> int:
        return len(self._queue)


def motor_failure_request(
    unit: float, failure_type: float, instance: float
) -> tuple[int, tuple[int, ...], float]:
    """MAV_CMD_INJECT_FAILURE params 1-3 -> (MAV_RESULT, rotor indices 0-based, thrust
    scale). SYSTEM_MOTOR with OFF (thrust 0) or OK (restored) acts; other unit/type pairs
    are UNSUPPORTED (PX4 since v1.18 NACKs them); an instance past the motors is DENIED.
    Instance 0 is every motor (PX4 FailureInjector). The SYS_FAILURE_EN gate is the
    vehicle's."""
    if not (unit == FAILURE_UNIT_SYSTEM_MOTOR and failure_type in (FAILURE_TYPE_OK,
                                                                  FAILURE_TYPE_OFF)):  # fmt: skip
        return M.MAV_RESULT_UNSUPPORTED, (), 1.0
    if not (instance == instance and 0 <= instance <= ROTOR_COUNT and instance == int(instance)):
        return M.MAV_RESULT_DENIED, (), 1.0
    rotors = tuple(range(ROTOR_COUNT)) if instance == 0 else (int(instance) - 1,)
    return M.MAV_RESULT_ACCEPTED, rotors, (0.0 if failure_type == FAILURE_TYPE_OFF else 1.0)


@kernel
def world_hold_steps_kernel(
    state: np.ndarray, estimate: np.ndarray, sensors_on: bool, reference: np.ndarray,
    integrals: np.ndarray, gains: np.ndarray, controls: np.ndarray, sigmas: np.ndarray,
    out: np.ndarray, outer: np.ndarray, vel_integral: np.ndarray, controller: int,
    pid_state: np.ndarray, pid_gains: np.ndarray, p_nominal: np.ndarray, p_true: np.ndarray,
    w: np.ndarray, ws: np.ndarray, rotor_cmd: np.ndarray, speeds: np.ndarray,
    work: np.ndarray, hold_x: float, hold_y: float, psi: float, z_m: float,
    z_target_m: float, up_m_s: float, down_m_s: float, thrust_ff_n: float, dt_s: float,
    step_count: int, integrator: int, literal: bool, saturate: bool, ground: bool,
    n_steps: int,
) -> tuple[int, float, float, float, bool, bool, float, float, float]:  # fmt: skip
    """``hold_steps_kernel`` in a world, the vehicle's ``_world_step`` in Hold fused:
    per step (time ``(step_count + i) dt``) ``world_measure`` into ``estimate`` when the
    sensors are on (else ``estimate`` is ``state`` itself), ``hold_control_kernel`` on the
    estimate, the nominal mixer, ``world_plant_step``; the motors' actual speeds into
    ``speeds``. Stops after a step that ends on the ground. Returns what
    ``hold_steps_kernel`` does, the velocity being the estimate's before the last step's
    sample."""
    vz = thrust = 0.0
    feasible = True
    on_ground = False
    prev_vx, prev_vy, prev_vz = estimate[VX], estimate[VY], estimate[VZ]
    done = 0
    while done < n_steps:
        t_s = (step_count + done) * dt_s
        prev_vx, prev_vy, prev_vz = estimate[VX], estimate[VY], estimate[VZ]
        if sensors_on:
            world_measure(state, w, ws, t_s, dt_s, estimate)
        z_m, vz, thrust = hold_control_kernel(
            estimate, reference, integrals, gains, controls, sigmas, out, outer, vel_integral,
            controller, pid_state, pid_gains, hold_x, hold_y, psi, z_m, z_target_m, up_m_s,
            down_m_s, thrust_ff_n, dt_s,
        )  # fmt: skip
        feasible = mix_kernel(out, p_nominal, saturate, rotor_cmd)
        on_ground = world_plant_step(state, rotor_cmd, p_true, w, ws, t_s, dt_s, integrator,
                                     literal, ground, work)  # fmt: skip
        for i in range(4):
            speeds[i] = ws[WS_ROTOR + i]
        done += 1
        if on_ground:
            break
    return done, z_m, vz, thrust, feasible, on_ground, prev_vx, prev_vy, prev_vz


class VehicleWorld:
    """One vehicle's world: packed parameters, evolving state, the estimate it measures.

    The world's setpoint latency is its rotor-command FIFO (``world_plant_step``: the
    controllers' output reaches the motors that late, offboard setpoints included, as in
    the in-process loop); its telemetry latency is the vehicle's to apply (``DelayLine``).
    """

    def __init__(self, world: worldlib.World, seed: int, quad: QuadParams, dt_s: float) -> None:
        self.world = world
        self.seed = int(seed)
        self.nominal = quad
        self.params = worldlib.pack_world(world)
        """The world's packed parameters ``w`` (``sitl.world.pack`` columns)."""
        self._base_rotor_scale = self.params[W_ROTOR_SCALE:W_ROTOR_SCALE + ROTOR_COUNT].copy()
        self.true_params = worldlib.true_params(world, quad).as_array()
        """The plant's (mismatched) parameter array; the controllers keep ``quad``."""
        self.state = worldlib.new_world_state(world, self.seed, dt_s)
        """Everything of the world that evolves (RNG counters, filters, rotor speeds)."""
        self.estimate = np.zeros(12)
        """What the sensors and estimator make of the state (``world_measure``)."""
        self.rotor_command = np.zeros(ROTOR_COUNT)
        """The rotor speeds the mixer asked for last (rad/s), before latency, lag, faults."""
        self._rotor_scale = np.ones(ROTOR_COUNT)
        """Injected per-rotor thrust scales (MAV_CMD_INJECT_FAILURE), 1: healthy."""
        self.calm = is_calm(world)
        """No wind, lag, fault, mismatch, noise, latency or probe: the plain plant is the
        world, and the vehicle flies its calm kernels without it."""
        self.ideal_sensors = not world.sensors.enabled
        self.telemetry_latency_s = float(world.latency.telemetry_s)

    def measure(self, x: np.ndarray, t_s: float, dt_s: float) -> None:
        """Sample the sensors at ``t_s`` (once per physics step, before the controllers)
        and update ``estimate``."""
        worldlib.world_measure(x, self.params, self.state, t_s, dt_s, self.estimate)

    def mix(self, controls: np.ndarray, plant: Quadrotor) -> bool:
        """The controllers' mixer (nominal parameters): U1..U4 -> ``rotor_command``;
        returns whether U was realisable."""
        return bool(mix_kernel(np.asarray(controls, dtype=np.float64), plant.param_array,
                               plant.options.rotor_saturation, self.rotor_command))  # fmt: skip

    def plant_step(self, plant: Quadrotor, t_s: float, dt_s: float) -> None:
        """Step the plant's true state by ``dt_s`` from ``rotor_command`` through the world
        (latency, rotor lag and faults, wind on the airspeed, the true parameters); the
        plant's rotor speeds become the motors' actual ones."""
        options = plant.options
        plant.on_ground = bool(worldlib.world_plant_step(
            plant.state, self.rotor_command, self.true_params, self.params, self.state, t_s,
            dt_s, plant.integrator_code, options.literal_equations, options.ground_plane,
            plant.work,
        ))  # fmt: skip
        plant.rotor_speeds_rad_s[:] = self.state[WS_ROTOR:WS_ROTOR + ROTOR_COUNT]

    def hold_steps(
        self, autopilot: Autopilot, plant: Quadrotor, estimate: np.ndarray,
        hold_xy: tuple[float, float], psi_rad: float, z_ref: ZReference, up_m_s: float,
        down_m_s: float, dt_s: float, step_count: int, n_steps: int,
    ) -> tuple[int, bool, list[float]]:  # fmt: skip
        """``Autopilot.hold_steps`` in this world (``world_hold_steps_kernel``): the
        controllers on ``estimate``, the plant stepped through the world from step
        ``step_count`` on. Returns (steps run, last U realisable, velocity before)."""
        hosmc = autopilot.hosmc
        options = plant.options
        (done, z_ref.z_m, z_ref.vz_m_s, autopilot.thrust_n, feasible, plant.on_ground, pvx,
         pvy, pvz) = world_hold_steps_kernel(
            plant.state, estimate, not self.ideal_sensors, autopilot.reference,
            hosmc.integrals, hosmc.gain_matrix, hosmc.controls, hosmc.sigmas,
            autopilot.controls_out, autopilot.outer_array, autopilot.vel_integral,
            autopilot.controller, autopilot.pid_state, autopilot.pid_gain_array,
            plant.param_array, self.true_params, self.params, self.state, self.rotor_command,
            plant.rotor_speeds_rad_s, plant.work, hold_xy[0], hold_xy[1], psi_rad, z_ref.z_m,
            z_ref.target_m, up_m_s, down_m_s, hosmc.thrust_ff_n, dt_s, step_count,
            plant.integrator_code, options.literal_equations, options.rotor_saturation,
            options.ground_plane, n_steps,
        )  # fmt: skip
        return done, bool(feasible), [pvx, pvy, pvz]

    def set_motor_scale(self, rotors: tuple[int, ...], scale: float) -> None:
        """Injected failure from now on: the thrust and reaction torque of ``rotors``
        times ``scale``, on top of the world's own (``W_ROTOR_SCALE``, its motor fault)."""
        for i in rotors:
            self._rotor_scale[i] = scale
        w = self.params
        w[W_ROTOR_SCALE:W_ROTOR_SCALE + ROTOR_COUNT] = self._base_rotor_scale * self._rotor_scale
        refresh_rotor_model(w)
        if np.any(self._rotor_scale != 1.0):
            self.calm = False

    @property
    def rotor_scales(self) -> tuple[float, ...]:
        """The injected per-rotor scales (1: healthy)."""
        return tuple(float(s) for s in self._rotor_scale)

    @property
    def imu_samples(self) -> tuple[np.ndarray, np.ndarray]:
        """The last raw (gyro rad/s, Euler-rate axes; accelerometer m/s^2, NWU world
        axes, gravity removed) samples of the noisy sensors."""
        s = self.state
        return s[WS_GYRO_SAMPLE:WS_GYRO_SAMPLE + 3], s[WS_ACCEL_SAMPLE:WS_ACCEL_SAMPLE + 3]


def is_calm(world: worldlib.World) -> bool:
    """The calm world whatever its name: the plant of the paper exactly."""
    return replace(world, name="calm") == worldlib.World()


__all__ = ["DelayLine", "VehicleWorld", "is_calm", "motor_failure_request"]
