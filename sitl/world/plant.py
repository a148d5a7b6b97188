"""The world's plant step: setpoint latency, rotor lag, motor fault, wind and the probe
around the paper's equations (``sitl.plant.dynamics.step_in_air``). One definition, called by
the SITL and by the in-process robust loop.

The per-step kernels are inlined into their compiled callers (``inline_kernel``): a call
between kernels passes every array with a reference-count increment and decrement, and
those atomics cost the loop more than the world's arithmetic. They stay callable from
Python as they are.
"""

from __future__ import annotations

import math

import numpy as np

from quadlink.jit import inline_kernel
from quadlink.model import VX, VY, VZ
from sitl.plant.dynamics import advance
from sitl.plant.mixer import rotor_controls, scaled_rotor_controls
from sitl.world.pack import (
    W_FAULT_ROTOR,
    W_FAULT_SCALE,
    W_FAULT_START,
    W_PROBE_D,
    W_PROBE_OMEGA,
    W_ROTOR_MODEL,
    W_ROTOR_SCALE,
    W_TAU_DOWN,
    W_TAU_UP,
    WS_DELAY_STEPS,
    WS_FIFO,
    WS_FIFO_HEAD,
    WS_K_PLANT,
    WS_LAG_DOWN,
    WS_LAG_DT,
    WS_LAG_UP,
    WS_ROTOR,
    WS_ROTORS_STARTED,
    WS_WIND,
)
from sitl.world.wind import wind_at


@inline_kernel
def _lag_coefficient(tau_s: float, dt_s: float) -> float:
    """Share of the gap a first-order lag closes in dt: exact, 1 - exp(-dt/tau)."""
    if tau_s <= 0.0:
        return 1.0
    return 1.0 - math.exp(-dt_s / tau_s)


@inline_kernel
def delayed_command(rotor_cmd: np.ndarray, ws: np.ndarray, i: int) -> float:
    """Rotor ``i``'s command as the motors receive it: through the setpoint FIFO."""
    n = int(ws[WS_DELAY_STEPS])
    if n == 0:
        return rotor_cmd[i]
    slot = WS_FIFO + 4 * int(ws[WS_FIFO_HEAD]) + i
    out = ws[slot]
    ws[slot] = rotor_cmd[i]
    return out


@inline_kernel
def actuate(rotor_cmd: np.ndarray, w: np.ndarray, ws: np.ndarray, dt_s: float) -> None:
    """Move the motors' speeds ``ws[WS_ROTOR:+4]`` one step toward the commands: the
    setpoint FIFO, then w' = (w_cmd - w)/tau with tau_up or tau_down (exact step).

    Before the first step the motors turn at the first command and the FIFO is full of
    it: a run starts from a vehicle already flying as commanded, not from stopped rotors.
    """
    if ws[WS_ROTORS_STARTED] == 0.0:
        n = int(ws[WS_DELAY_STEPS])
        for i in range(4):
            ws[WS_ROTOR + i] = rotor_cmd[i]
            for j in range(n):
                ws[WS_FIFO + 4 * j + i] = rotor_cmd[i]
        ws[WS_ROTORS_STARTED] = 1.0
    if ws[WS_LAG_DT] != dt_s:
        ws[WS_LAG_UP] = _lag_coefficient(w[W_TAU_UP], dt_s)
        ws[WS_LAG_DOWN] = _lag_coefficient(w[W_TAU_DOWN], dt_s)
        ws[WS_LAG_DT] = dt_s
    up, down = ws[WS_LAG_UP], ws[WS_LAG_DOWN]
    for i in range(4):
        cmd = delayed_command(rotor_cmd, ws, i)
        speed = ws[WS_ROTOR + i]
        gap = cmd - speed
        if up == 1.0 and down == 1.0:
            ws[WS_ROTOR + i] = cmd
        else:
            ws[WS_ROTOR + i] = speed + (up if gap > 0.0 else down) * gap
    n = int(ws[WS_DELAY_STEPS])
    if n > 0:
        ws[WS_FIFO_HEAD] = (ws[WS_FIFO_HEAD] + 1.0) % n


@inline_kernel
def rotor_scale(w: np.ndarray, i: int, t_s: float) -> float:
    """k_eta (and reaction torque) scale of rotor ``i`` (0-based) at ``t_s``."""
    scale = w[W_ROTOR_SCALE + i]
    if int(w[W_FAULT_ROTOR]) == i + 1 and t_s >= w[W_FAULT_START]:
        scale *= w[W_FAULT_SCALE]
    return scale


@inline_kernel
def world_rotor_controls(speeds: np.ndarray, p: np.ndarray, w: np.ndarray, t_s: float
                         ) -> tuple[float, float, float, float, float]:  # fmt: skip
    """U1..U4 and Omega_r that the motors give (eq. 2.21-2.24, 2.17) with each rotor's
    thrust and reaction torque scaled (``rotor_scale``); the plant's own mixer sums
    (``sitl.plant.mixer.rotor_controls``) when no rotor is scaled."""
    if w[W_ROTOR_MODEL] == 0.0:
        return rotor_controls(speeds, p)
    return scaled_rotor_controls(speeds, p, rotor_scale(w, 0, t_s), rotor_scale(w, 1, t_s),
                                 rotor_scale(w, 2, t_s), rotor_scale(w, 3, t_s))  # fmt: skip


@inline_kernel
def world_plant_step(
    x: np.ndarray, rotor_cmd: np.ndarray, p_true: np.ndarray, w: np.ndarray, ws: np.ndarray,
    t_s: float, dt_s: float, integrator: int, literal: bool, ground: bool, work: np.ndarray,
) -> bool:  # fmt: skip
    """Advance the true state ``x`` (paper frame) by ``dt_s`` from time ``t_s`` with the
    controller's rotor speed commands ``rotor_cmd`` (rad/s, the mixer's output); returns
    'on the ground'.

    The commands pass the setpoint FIFO and the rotor lag (``actuate``), the rotors give
    U with any fault (``world_rotor_controls``), the air moves at mean + gust + Dryden
    (``wind_at``, NED, turned to NWU for the paper's drag on xi' - w) and the probe adds
    D sin(omega t) to z''. ``p_true`` is the true plant's (mismatched) parameter array;
    the motors' speeds are left in ``ws[WS_ROTOR:+4]`` and the air velocity in
    ``ws[WS_WIND:+3]``. In the calm world this is ``sitl.plant.dynamics.step`` bit for bit.
    """
    actuate(rotor_cmd, w, ws, dt_s)
    speeds = ws[WS_ROTOR : WS_ROTOR + 4]
    u1, u2, u3, u4, omega_r = world_rotor_controls(speeds, p_true, w, t_s)
    k = int(ws[WS_K_PLANT])
    vel_ned = (x[VX], -x[VY], -x[VZ])  # quadlink.frames.vector_nwu_to_ned
    wn, we, wd = wind_at(w, ws, t_s, vel_ned, k, dt_s)
    ws[WS_WIND] = wn
    ws[WS_WIND + 1] = we
    ws[WS_WIND + 2] = wd
    probe = 0.0
    if w[W_PROBE_D] != 0.0:
        probe = w[W_PROBE_D] * math.sin(w[W_PROBE_OMEGA] * t_s)
    ws[WS_K_PLANT] = k + 1
    # NED -> NWU (quadlink.frames.vector_nwu_to_ned is its own inverse): (n, -e, -d),
    # written 0.0 - e so still air is +0.0, as in the calm plant, not -0.0.
    return advance(
        x,
        u1,
        u2,
        u3,
        u4,
        omega_r,
        p_true,
        dt_s,
        integrator,
        literal,
        ground,
        work,
        wn,
        0.0 - we,
        0.0 - wd,
        probe,
    )  # fmt: skip (dynamics.step_in_air, inlined)
