"""The PX4-style PID baseline against the plant: expected values from physics and PX4's laws.

Every expected number here comes from the equations PX4 documents (PositionControl,
AttitudeControl, RateControl; shared/reference/robustness.md §4) and the paper's plant,
evaluated by hand in the test, never from the module's own outputs.
"""

from __future__ import annotations

import math
from dataclasses import fields, replace

import numpy as np
import pytest

from quadlink.control.hosmc import PAPER_GAINS, actuator_limited_gains, hosmc_step
from quadlink.control.pid import (
    G_RR_K,
    G_THR_HOVER,
    G_YAW_WEIGHT,
    PAPER_PID_GAINS,
    PID_GAINS_SIZE,
    PID_STATE_SIZE,
    S_RATE_INT,
    S_SAT,
    S_Z_INT,
    Pid,
    attitude_rate_setpoint,
    inner_step,
    new_pid_state,
    pid_gains_for,
    pid_step,
)
from quadlink.control.select import CONTROLLER_HOSMC, CONTROLLER_NAMES, CONTROLLER_PID
from quadlink.jit import kernel
from quadlink.model import PAPER_INITIAL_STATE, PAPER_PARAMS, PHI, PSI, THETA, Z, initial_state
from sitl.plant import dynamics
from sitl.plant.mixer import mix_kernel

DT = 0.001
P = PAPER_PARAMS
G = PAPER_PID_GAINS
T_MAX = P.lift_coeff_n_s2 * P.max_rotor_speed_rad_s**2  # one rotor at full speed, b w_max^2
ROLL_UNIT = 2.0 * P.arm_length_m * T_MAX  # §4.6: roll torque at normalised torque 1
HOVER = 6.0
HOVER_THRUST_N = P.hover_thrust_n


@kernel  # cached on disk: compiling these loops cost each worker ~4 s
def _fly(x, p, gains, pid_state, reference, n, disturbance, rotor_scale, states, errors):  # type: ignore[no-untyped-def]
    """pid_step -> (+ a torque disturbance) -> mixer -> (a weak rotor) -> plant, n steps."""
    work = np.empty((dynamics.WORK_ROWS, 12))
    speeds = np.zeros(4)
    u = np.zeros(4)
    aux = np.zeros(4)
    applied = np.zeros(4)
    states[0] = x
    for k in range(n):
        pid_step(x, reference, pid_state, gains, 0.0, 0.001, u, aux)
        for i in range(4):
            applied[i] = u[i] + disturbance[i]
        mix_kernel(applied, p, True, speeds)
        for i in range(4):
            speeds[i] *= math.sqrt(rotor_scale[i])  # thrust and drag torque both ~ w^2
        dynamics.step(x, speeds, p, 0.001, dynamics.EULER, False, True, work)
        states[k + 1] = x
        errors[k] = aux


def fly(seconds, gains=G, start=None, disturbance=(0, 0, 0, 0), rotor_scale=(1, 1, 1, 1),
        reference=None, pid_state=None):  # type: ignore[no-untyped-def]  # fmt: skip
    n = int(round(seconds / DT))
    x = initial_state(start if start is not None else (0, 0, 0, 0, HOVER) + (0,) * 7)
    ref = np.zeros(12)
    ref[Z] = HOVER
    if reference is not None:
        ref[:] = reference
    state = new_pid_state() if pid_state is None else pid_state
    states = np.empty((n + 1, 12))
    errors = np.empty((n, 4))
    _fly(x, P.as_array(), gains.as_array(), state, ref, n, np.array(disturbance, float),
         np.array(rotor_scale, float), states, errors)  # fmt: skip
    return states, state


def test_controller_codes_are_the_contract() -> None:
    assert (CONTROLLER_HOSMC, CONTROLLER_PID) == (0, 1)
    assert CONTROLLER_NAMES == {"hosmc": 0, "pid": 1}
    assert new_pid_state().shape == (PID_STATE_SIZE,) and not new_pid_state().any()


def test_scaling_keeps_px4_sih_rate_crossover() -> None:
    # §4.6: omega_c = K P (2 l T_max) / I_xx; PX4's defaults on SIH (2.83 N m, 0.025 kg m^2)
    # give 0.15 * 2.83 / 0.025 = 17 rad/s. The paper's airframe must land on the same.
    omega = G.mc_rollrate_k * 0.15 * ROLL_UNIT / P.ixx_kg_m2
    assert omega == pytest.approx(0.15 * 2.83 / 0.025, rel=1e-9)
    assert G.mpc_thr_hover == pytest.approx(P.mass_kg * P.gravity_m_s2 / (4 * T_MAX), rel=1e-12)
    assert G.max_thrust_n == pytest.approx(P.max_thrust_n, rel=1e-12)
    # Unscaled PX4 gains on this airframe would cross over at 88 rad/s.
    assert 0.15 * ROLL_UNIT / P.ixx_kg_m2 == pytest.approx(88.4, abs=0.1)


def test_hover_thrust_normalisation_gives_hover_thrust_at_rest() -> None:
    pid = Pid()
    x = initial_state((0, 0, 0, 0, HOVER) + (0,) * 7)
    for _ in range(100):
        u = pid.update(x, x.copy(), DT)
        # PX4: T = T_h at zero acceleration demand, and T_h = m g / (4 T_max) -> U1 = m g.
        assert u[0] == pytest.approx(P.mass_kg * P.gravity_m_s2, rel=1e-12)
        assert u[1] == u[2] == u[3] == 0.0


def test_thrust_ff_is_the_hover_thrust_like_hosmc() -> None:
    # thrust_ff_n > 0 replaces MPC_THR_HOVER: at rest U1 equals it, whatever the gains say.
    x = initial_state((0, 0, 0, 0, HOVER) + (0,) * 7)
    u, aux = np.zeros(4), np.zeros(4)
    pid_step(x, x.copy(), new_pid_state(), replace(G, mpc_thr_hover=0.3).as_array(), 4.0, DT,
             u, aux)  # fmt: skip
    assert u[0] == pytest.approx(4.0, rel=1e-12)


def _linear_z_slowest_pole() -> float:
    """Slowest pole of PX4's vertical loop on the drag plant z'' = a - (k3/m) z':
    s^3 + (P_v + k3/m) s^2 + (P_v P_z + I_v) s + I_v P_z (PX4 defaults typed in)."""
    pz, pv, iv, drag = 1.0, 4.0, 2.0, P.trans_drag_n_s_m[2] / P.mass_kg
    roots = np.roots([1.0, pv + drag, pv * pz + iv, iv * pz])
    assert all(r.real < 0 for r in roots)
    return float(max(r.real for r in roots))


def test_converges_from_the_paper_initial_state_to_hover() -> None:
    # Eq. 3.17: z 6 m rising at 1 m/s, 10 deg on every angle. The slowest vertical pole is
    # -0.53 /s; from an error of order (1 m/s) x (1 s) it is under 2 cm after 8 s.
    settle_s = 8.0
    assert math.exp(_linear_z_slowest_pole() * settle_s) * 1.0 < 0.02
    states, _ = fly(12.0, start=PAPER_INITIAL_STATE)
    after = states[int(settle_s / DT) :]
    assert np.max(np.abs(after[:, Z] - HOVER)) < 0.02
    assert np.max(np.abs(after[:, [PHI, THETA, PSI]])) < math.radians(0.5)
    assert np.all(np.isfinite(states))


def test_altitude_step_has_no_derivative_kick() -> None:
    # D on the measured acceleration: a setpoint step moves only the P path, so the first
    # thrust after a 0.5 m step is T_h (g + P_v P_z 0.5) / g whatever MPC_Z_VEL_D_ACC is.
    x = initial_state((0, 0, 0, 0, HOVER) + (0,) * 7)
    ref = x.copy()
    first = []
    for d_gain in (0.0, 0.5):
        gains = replace(G, mpc_z_vel_d_acc=d_gain).as_array()
        state, u, aux = new_pid_state(), np.zeros(4), np.zeros(4)
        for _ in range(50):
            pid_step(x, ref, state, gains, 0.0, DT, u, aux)  # settled at hover
        ref[Z] = HOVER + 0.5
        pid_step(x, ref, state, gains, 0.0, DT, u, aux)
        ref[Z] = HOVER
        first.append(u[0])
    expected = P.mass_kg * (P.gravity_m_s2 + 4.0 * 1.0 * 0.5)
    assert first[0] == pytest.approx(expected, rel=1e-12)
    assert first[1] == first[0]


def test_attitude_step_has_no_derivative_kick() -> None:
    # A 0.1 rad roll step: e = 2 sin(0.05) about x, rate setpoint MC_ROLL_P e, torque
    # K P (rate setpoint) 2 l T_max; MC_ROLLRATE_D adds nothing on the step itself.
    x = initial_state((0, 0, 0, 0, HOVER) + (0,) * 7)
    torques = []
    for d_gain in (0.0, 0.003, 0.05):
        gains = replace(G, mc_rollrate_d=d_gain).as_array()
        state, u, aux = new_pid_state(), np.zeros(4), np.zeros(4)
        ref = x.copy()
        for _ in range(20):
            pid_step(x, ref, state, gains, 0.0, DT, u, aux)
        ref[PHI] = 0.1
        pid_step(x, ref, state, gains, 0.0, DT, u, aux)
        torques.append(u[1])
    expected = G.mc_rollrate_k * 0.15 * (4.0 * 2.0 * math.sin(0.05)) * ROLL_UNIT
    assert torques[0] == pytest.approx(expected, rel=1e-9)
    assert torques[1] == torques[0] and torques[2] == torques[0]


def test_p_alone_leaves_the_steady_error_physics_predicts_and_i_removes_it() -> None:
    # A constant roll torque d on the vehicle. Without the rate integrator the steady state
    # has zero rates, so the rate loop must give -d from its P path alone:
    # K P_rate (MC_ROLL_P e) 2 l T_max = -d with e = 2 sin((phi_sp - phi) / 2).
    d = 0.05
    p_only = replace(G, mc_rollrate_i=0.0, mc_pitchrate_i=0.0, mc_yawrate_i=0.0)
    states, _ = fly(15.0, gains=p_only, disturbance=(0, d, 0, 0))
    e = -d / (G.mc_rollrate_k * 0.15 * 4.0 * ROLL_UNIT)
    predicted = -2.0 * math.asin(e / 2.0)
    assert states[-1, PHI] == pytest.approx(predicted, rel=1e-3)
    assert abs(predicted) > math.radians(5)  # a real error, not a rounding one
    # With the integrator: zero steady error, and the integrator holds -d (normalised).
    states, state = fly(30.0, disturbance=(0, d, 0, 0))
    assert abs(states[-1, PHI]) < math.radians(0.05)
    assert state[S_RATE_INT] == pytest.approx(-d / ROLL_UNIT, rel=1e-3)


def test_integrators_remove_a_weak_rotor() -> None:
    # Rotor 2 (right) at 80 % thrust and drag torque from hover: constant roll, yaw and
    # thrust disturbances (§3: +0.123 N m roll, -4.9 % thrust). All channels return to 0.
    states, _ = fly(30.0, rotor_scale=(1.0, 0.8, 1.0, 1.0))
    final = states[-1]
    assert abs(final[Z] - HOVER) < 0.02
    for i in (PHI, THETA, PSI):
        assert abs(final[i]) < math.radians(0.5)
    assert np.max(np.abs(states[-1000:, [PHI, THETA, PSI]])) < math.radians(0.5)


def test_wrong_hover_thrust_is_absorbed_by_the_z_integrator() -> None:
    # MPC_THR_HOVER 20 % low: at rest T_h_est (g + I_z) / g = T_h_true, so PX4's I_z must
    # settle at g (T_true / T_est - 1) = g / 4, and the altitude error at 0.
    true_hover = P.mass_kg * P.gravity_m_s2 / (4 * T_MAX)
    wrong = replace(G, mpc_thr_hover=0.8 * true_hover)
    states, state = fly(20.0, gains=wrong)
    assert abs(states[-1, Z] - HOVER) < 0.02
    assert state[S_Z_INT] == pytest.approx(P.gravity_m_s2 * (1 / 0.8 - 1), rel=1e-3)
    assert np.min(states[:, Z]) < HOVER - 0.05  # it did sag first: the estimate was wrong


def test_integrator_limits_hold() -> None:
    u, aux = np.zeros(4), np.zeros(4)
    x = initial_state((0, 0, 0, 0, HOVER) + (0,) * 7)
    ref = x.copy()
    # Rate integrator: a held 1 rad/s roll-rate shortfall keeps it at MC_RR_INT_LIM.
    x[PHI + 1] = -1.0
    state = new_pid_state()
    gains = G.as_array()
    history = []
    for _ in range(60_000):
        pid_step(x, ref, state, gains, 0.0, DT, u, aux)
        history.append(state[S_RATE_INT])
    assert max(history) == pytest.approx(0.30, abs=1e-15) and max(history) <= 0.30
    # z integrator: 10 m below with the thrust unsaturated (T_h 0.2 leaves room) stops at g.
    x = initial_state((0, 0, 0, 0, HOVER - 10.0) + (0,) * 7)
    state = new_pid_state()
    roomy = replace(G, mpc_thr_hover=0.2).as_array()
    for _ in range(20_000):
        pid_step(x, ref, state, roomy, 0.0, DT, u, aux)
        assert state[S_Z_INT] <= P.gravity_m_s2
    assert state[S_Z_INT] == P.gravity_m_s2
    # Default T_h: the thrust saturates at MPC_THR_MAX first and the integral freezes.
    state = new_pid_state()
    for _ in range(20_000):
        pid_step(x, ref, state, gains, 0.0, DT, u, aux)
    frozen = state[S_Z_INT]
    assert frozen < P.gravity_m_s2
    assert u[0] == pytest.approx(G.mpc_thr_max * G.max_thrust_n, rel=1e-12)
    pid_step(x, ref, state, gains, 0.0, DT, u, aux)
    assert state[S_Z_INT] == frozen


def test_told_saturation_stops_integration_into_the_limit() -> None:
    # PX4: with the allocator reporting positive saturation, e is limited to <= 0.
    u, aux = np.zeros(4), np.zeros(4)
    x = initial_state((0, 0, 0, 0, HOVER) + (0,) * 7)
    ref = x.copy()
    x[PHI + 1] = -0.5  # wants positive roll torque
    state = new_pid_state()
    for _ in range(100):
        state[S_SAT + 1] = 1.0  # the caller says roll is saturated upward
        pid_step(x, ref, state, G.as_array(), 0.0, DT, u, aux)
    assert state[S_RATE_INT] == 0.0
    unaware = replace(G, saturation_aware=False).as_array()
    for _ in range(100):
        state[S_SAT + 1] = 1.0
        pid_step(x, ref, state, unaware, 0.0, DT, u, aux)
    assert state[S_RATE_INT] > 0.0


@kernel  # cached on disk: compiling these loops cost each worker ~4 s
def _inner_loop(controller, x, p, hg, integrals, pg, pid_state, reference, n, out):  # type: ignore[no-untyped-def]
    work = np.empty((dynamics.WORK_ROWS, 12))
    speeds, u, aux = np.zeros(4), np.zeros(4), np.zeros(4)
    for k in range(n):
        inner_step(controller, x, reference, integrals, hg, pid_state, pg, HOVER_THRUST_N,
                   0.001, u, aux)  # fmt: skip
        out[k, :4] = u
        out[k, 4:] = aux
        mix_kernel(u, p, True, speeds)
        dynamics.step(x, speeds, p, 0.001, dynamics.EULER, False, True, work)


@kernel  # cached on disk: compiling these loops cost each worker ~4 s
def _hosmc_loop(x, p, hg, integrals, reference, n, out):  # type: ignore[no-untyped-def]
    work = np.empty((dynamics.WORK_ROWS, 12))
    speeds, u, aux = np.zeros(4), np.zeros(4), np.zeros(4)
    for k in range(n):
        hosmc_step(x, reference, integrals, hg, HOVER_THRUST_N, 0.001, u, aux)
        out[k, :4] = u
        out[k, 4:] = aux
        mix_kernel(u, p, True, speeds)
        dynamics.step(x, speeds, p, 0.001, dynamics.EULER, False, True, work)


def test_inner_step_hosmc_equals_hosmc_step_bit_for_bit() -> None:
    n = 3000
    reference = np.zeros(12)
    reference[Z] = HOVER
    hg = actuator_limited_gains(P, PAPER_GAINS).as_array()
    a, b = np.empty((n, 8)), np.empty((n, 8))
    pid_state = new_pid_state()
    xa = initial_state(PAPER_INITIAL_STATE)
    xb = xa.copy()
    ia, ib = np.zeros(4), np.zeros(4)
    _inner_loop(CONTROLLER_HOSMC, xa, P.as_array(), hg, ia, G.as_array(), pid_state, reference,
                n, a)  # fmt: skip
    _hosmc_loop(xb, P.as_array(), hg, ib, reference, n, b)
    assert np.array_equal(a, b) and np.array_equal(xa, xb) and np.array_equal(ia, ib)
    assert not pid_state.any()  # the other controller's state is left alone


def test_inner_step_pid_is_pid_step() -> None:
    reference = np.zeros(12)
    reference[Z] = HOVER
    x = initial_state(PAPER_INITIAL_STATE)
    s1, s2 = new_pid_state(), new_pid_state()
    u1, u2, a1, a2 = np.zeros(4), np.zeros(4), np.zeros(4), np.zeros(4)
    integrals = np.zeros(4)
    for _ in range(10):
        inner_step(CONTROLLER_PID, x, reference, integrals, PAPER_GAINS.as_array(), s1,
                   G.as_array(), 0.0, DT, u1, a1)  # fmt: skip
        pid_step(x, reference, s2, G.as_array(), 0.0, DT, u2, a2)
        assert np.array_equal(u1, u2) and np.array_equal(a1, a2) and np.array_equal(s1, s2)
    assert not integrals.any()
    assert a1[0] == x[Z] - HOVER and a1[1] == x[PHI]


def test_gains_validate_and_override() -> None:
    with pytest.raises(ValueError):
        replace(G, mc_yaw_weight=1.5)
    with pytest.raises(ValueError):
        replace(G, mpc_z_p=-1.0)
    assert pid_gains_for(P, mc_roll_p=6.5).mc_roll_p == 6.5


def test_packed_gains_follow_the_field_order() -> None:
    packed = G.as_array()
    assert packed.shape == (PID_GAINS_SIZE,) == (len(fields(G)),)
    assert packed[G_RR_K] == G.mc_rollrate_k
    assert packed[G_THR_HOVER] == G.mpc_thr_hover
    assert packed[G_YAW_WEIGHT] == G.mc_yaw_weight


def test_yaw_weight_and_yaw_rate_feed_forward_follow_px4() -> None:
    gains = G.as_array()
    # Level, 0.5 rad of yaw to go: q_mix is that yaw, only w of it is kept, and the yaw
    # gain is MC_YAW_P / w: r_sp = (2.8 / 0.4) 2 sin(0.4 x 0.25).
    p_sp, q_sp, r_sp = attitude_rate_setpoint(0.0, 0.0, 0.0, 0.0, 0.0, 0.5, 0.0, gains)
    assert (p_sp, q_sp) == (0.0, 0.0)
    assert r_sp == pytest.approx(2.8 / 0.4 * 2.0 * math.sin(0.4 * 0.25), rel=1e-12)
    # At the setpoint with a yaw rate demand: world z in the body frame is the third row of
    # R, (-s theta, c theta s phi, c theta c phi), times psi'_sp.
    phi = 0.3
    p_sp, q_sp, r_sp = attitude_rate_setpoint(phi, 0.0, 0.0, phi, 0.0, 0.0, 0.4, gains)
    assert p_sp == pytest.approx(0.0, abs=1e-12)
    assert q_sp == pytest.approx(0.4 * math.sin(phi), rel=1e-12)
    assert r_sp == pytest.approx(0.4 * math.cos(phi), rel=1e-12)
    # Rate limits: a 3 rad roll error asks for more than MC_ROLLRATE_MAX (220 deg/s).
    p_sp, _, _ = attitude_rate_setpoint(0.0, 0.0, 0.0, 1.5, 0.0, 0.0, 0.0, gains)
    assert p_sp == pytest.approx(math.radians(220.0), rel=1e-12)
