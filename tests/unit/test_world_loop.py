"""The in-process robust loop: the calm world is the SITL's hold step bit for bit,
runs are functions of their seed alone, and a hovering vehicle leans into the wind.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadlink.control.hosmc import actuator_limited_gains
from quadlink.model import PAPER_INITIAL_STATE, PAPER_PARAMS, THETA, VX, VY, X, Y, Z
from sitl.autopilot.loops import Autopilot, OuterLoopGains, ZReference
from sitl.plant.quadrotor import Quadrotor
from sitl.world import WorldError, named_world, with_constant_wind
from sitl.world_runs import METRICS, simulate_world_runs


def test_calm_world_loop_is_the_sitl_hold_step_bit_for_bit() -> None:
    n = 3000
    run = simulate_world_runs(named_world("calm"), "hosmc", np.array([0]), duration_s=n * 0.001,
                              record_run=0)  # fmt: skip
    assert run.trajectory is not None
    autopilot = Autopilot(PAPER_PARAMS, actuator_limited_gains(PAPER_PARAMS), OuterLoopGains())
    quad = Quadrotor(state=PAPER_INITIAL_STATE)
    z_ref = ZReference(6.0)
    outer = OuterLoopGains()
    for k in range(n):
        autopilot.hold_steps(quad, (0.0, 0.0), 0.0, z_ref, outer.climb_speed_m_s,
                             outer.descent_speed_m_s, 0.001, 1)  # fmt: skip
        assert quad.state.tobytes() == run.trajectory.state[k].tobytes()


def _runs(world: str, seeds: list[int], controller: str = "hosmc", **kw: object):  # type: ignore[no-untyped-def]
    return simulate_world_runs(named_world(world), controller, np.array(seeds), duration_s=3.0,
                               **kw)  # type: ignore[arg-type]  # fmt: skip


def _row(result, i: int) -> bytes:  # type: ignore[no-untyped-def]
    return b"".join(np.asarray(getattr(result, m))[i].tobytes() for m in METRICS)


@pytest.mark.parametrize("mc_params", [False, True])
def test_each_row_depends_on_its_own_seed_only(mc_params: bool) -> None:
    world = "mod_turb_gust"
    alone = _runs(world, [7], mc_params=mc_params)
    batch = _runs(world, [5, 6, 7], mc_params=mc_params)
    shuffled = _runs(world, [7, 5, 6], mc_params=mc_params)
    assert _row(batch, 2) == _row(alone, 0) == _row(shuffled, 0)
    assert _row(batch, 0) == _row(shuffled, 1)
    assert _row(batch, 0) != _row(batch, 1)  # different seeds, different turbulence


def test_same_seed_same_recorded_run_with_noisy_sensors_and_pid() -> None:
    a = _runs("noisy_sensors", [3, 4], "pid", record_run=1)
    b = _runs("noisy_sensors", [4], "pid", record_run=0)
    assert a.trajectory is not None and b.trajectory is not None
    assert a.trajectory.state.tobytes() == b.trajectory.state.tobytes()
    assert a.trajectory.estimate.tobytes() == b.trajectory.estimate.tobytes()
    assert not np.array_equal(a.trajectory.estimate, a.trajectory.state)  # noisy: not the truth


@pytest.mark.parametrize("controller", ["hosmc", "pid"])
def test_hover_in_constant_wind_leans_into_it_and_holds_position(controller: str) -> None:
    """Air moving north at 4 m/s. At rest the drag k w (eq. 2.26 on xi' - w) is carried by
    the tilted thrust: tan(tilt) = k w / (m g), thrust leaning south (theta < 0 in the
    paper frame). The SITL's velocity loop has PX4's integrator (MPC_XY_VEL_I_ACC), which
    learns the drag acceleration, so the vehicle must stop (velocity < 1 cm/s) within 2 cm
    of the set-point, a tenth of the 0.12 m altitude band; without it (the P loop) it
    would settle (k w / m) / ((K_v + k/m) K_p) = 1.9 m downwind."""
    wind = 4.0
    world = with_constant_wind(named_world("calm"), (wind, 0.0, 0.0))
    run = simulate_world_runs(world, controller, np.array([1]), duration_s=30.0, record_run=0)
    assert run.trajectory is not None
    end = run.trajectory.state[-2000:].mean(axis=0)  # the last 2 s (the HOSMC chatters)
    k, m, g = PAPER_PARAMS.trans_drag_n_s_m[0], PAPER_PARAMS.mass_kg, PAPER_PARAMS.gravity_m_s2
    assert end[THETA] == pytest.approx(-math.atan(k * wind / (m * g)), abs=2e-3)
    outer = OuterLoopGains()
    p_only_offset = (k * wind / m) / ((outer.vel_p_per_s + k / m) * outer.pos_p_per_s)
    assert p_only_offset > 1.0
    assert end[X] == pytest.approx(0.0, abs=0.02)
    assert end[Y] == pytest.approx(0.0, abs=0.02)
    assert end[Z] == pytest.approx(6.0, abs=0.02)
    assert math.hypot(end[VX], end[VY]) < 0.01
    assert not run.ground_contact[0] and run.finite[0]


def test_bad_arguments_are_world_errors() -> None:
    calm = named_world("calm")
    with pytest.raises(WorldError, match="unknown controller"):
        simulate_world_runs(calm, "lqr", np.array([1]))
    with pytest.raises(WorldError, match="seeds"):
        simulate_world_runs(calm, "pid", np.array([1.5]))
    with pytest.raises(WorldError, match="record_run"):
        simulate_world_runs(calm, "pid", np.array([1]), record_run=3)


def test_mc_params_spread_is_the_reference_ranges() -> None:
    """robustness.md 5.1: mass +-20 %, I +-30 % per axis, drag x U(0.5, 1.5), k_eta +-10 %
    per rotor, tau x U(0.5, 2); uniform, so 400 draws come near both ends of each range."""
    from sitl.world.pack import W_ROTOR_SCALE, W_TAU_UP
    from sitl.world_runs import mc_sample

    world = named_world("actuator_lag")
    draws = [mc_sample(world, PAPER_PARAMS, seed) for seed in range(400)]
    mass = np.array([p.mass_kg for p, _ in draws]) / PAPER_PARAMS.mass_kg
    ixx = np.array([p.ixx_kg_m2 for p, _ in draws]) / PAPER_PARAMS.ixx_kg_m2
    drag = np.array([p.trans_drag_n_s_m[0] for p, _ in draws]) / PAPER_PARAMS.trans_drag_n_s_m[0]
    k_eta = np.array([w[W_ROTOR_SCALE : W_ROTOR_SCALE + 4] for _, w in draws])
    tau = np.array([w[W_TAU_UP] for _, w in draws]) / world.actuators.tau_up_s
    for values, low, high in ((mass, 0.8, 1.2), (ixx, 0.7, 1.3), (drag, 0.5, 1.5),
                              (k_eta, 0.9, 1.1), (tau, 0.5, 2.0)):  # fmt: skip
        span = high - low
        assert low <= values.min() < low + 0.02 * span
        assert high - 0.02 * span < values.max() <= high
        assert np.mean(values) == pytest.approx((low + high) / 2, abs=0.05 * span)
    assert np.corrcoef(mass, ixx)[0, 1] == pytest.approx(0.0, abs=0.15)  # independent draws
