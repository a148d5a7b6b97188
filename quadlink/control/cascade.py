"""The bottom of PX4's horizontal cascade: a horizontal acceleration as a tilt.

Shared by the SITL's position-holding modes (sitl/autopilot/loops.py, inside its compiled
step) and the offboard controller's x/y loop (quadlink/offboard/controller.py), so the
one equation that turns "accelerate this way" into roll and pitch has one source.
"""

from __future__ import annotations

import math

from quadlink.jit import kernel


@kernel
def tilt_for_acceleration_kernel(
    ax_m_s2: float, ay_m_s2: float, psi_rad: float, g: float, max_tilt_rad: float
) -> tuple[float, float]:
    """(phi, theta), paper frame (NWU world, FLU body), whose thrust line gives the world
    acceleration (ax, ay) at hover, the tilt limited to ``max_tilt_rad``.

    From eq. 2.26, thrust direction (c(phi)s(theta)c(psi) + s(psi)s(phi),
    c(phi)s(theta)s(psi) - s(phi)c(psi), c(theta)c(phi)): rotate the demand into the
    heading frame, then theta = atan(a_fwd / g), phi = atan(-a_left c(theta) / g).
    """
    cp, sp = math.cos(psi_rad), math.sin(psi_rad)
    a_fwd = ax_m_s2 * cp + ay_m_s2 * sp
    a_left = -ax_m_s2 * sp + ay_m_s2 * cp
    theta = math.atan2(a_fwd, g)
    phi = math.atan2(-a_left * math.cos(theta), g)
    tilt = math.hypot(phi, theta)
    if tilt > max_tilt_rad:
        phi *= max_tilt_rad / tilt
        theta *= max_tilt_rad / tilt
    return phi, theta
