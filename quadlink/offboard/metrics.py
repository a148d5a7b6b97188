"""What one offboard flight measured: the paper's figures from telemetry, plus timing."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from quadlink.analysis import settling_time, settling_time_relative, total_variation_rate
from quadlink.frames import euler_ned_to_nwu, wrap_angle
from quadlink.offboard.controller import Estimate, Setpoint
from quadlink.offboard.scenarios import Target

#: The issue's fixed settling bands: 0.01 m for z, 0.01 rad for the angles.
FIXED_BAND = 0.01
#: The hold figure looks at the last this many seconds of a flight.
HOLD_WINDOW_S = 30.0


def _percentiles_us(values: list[float]) -> dict[str, float] | None:
    if not values:
        return None
    arr = np.asarray(values) * 1e6
    return {"p50": float(np.percentile(arr, 50)), "p99": float(np.percentile(arr, 99)),
            "max": float(arr.max())}  # fmt: skip


@dataclass(slots=True)
class FlightLog:
    """Samples of one flight, one per setpoint sent."""

    t_s: list[float] = field(default_factory=list)
    """Scenario time (vehicle clock) of each setpoint's estimate."""
    z_m: list[float] = field(default_factory=list)
    phi: list[float] = field(default_factory=list)
    theta: list[float] = field(default_factory=list)
    psi: list[float] = field(default_factory=list)
    target_alt_m: list[float] = field(default_factory=list)
    thrust_n: list[float] = field(default_factory=list)
    send_wall_s: list[float] = field(default_factory=list)
    controller_s: list[float] = field(default_factory=list)
    """Telemetry arrival -> setpoint sent, inside this program."""
    end_to_end_s: list[float] = field(default_factory=list)
    """Vehicle state stamp -> setpoint at the vehicle (sent + half the shortest TIMESYNC
    round trip), on the vehicle's clock via TIMESYNC; stamps are whole milliseconds."""
    wall_s: float = 0.0
    handback: str | None = None

    def record(self, t_s: float, est: Estimate, target: Target, sp: Setpoint, sent_s: float,
               arrived_s: float, stamp_ms: int, offset_ns: float | None,
               rtt_ns: float) -> None:  # fmt: skip
        phi, theta, psi = euler_ned_to_nwu(est.roll_rad, est.pitch_rad, est.yaw_rad)
        self.t_s.append(t_s)
        self.z_m.append(-est.down_m)
        self.phi.append(phi)
        self.theta.append(theta)
        self.psi.append(wrap_angle(psi + target.yaw_rad))  # error from the target heading
        self.target_alt_m.append(target.altitude_m)
        self.thrust_n.append(sp.thrust_n)
        self.send_wall_s.append(sent_s)
        self.controller_s.append(sent_s - arrived_s)
        if offset_ns is not None:
            at_vehicle_ns = time.monotonic_ns() + offset_ns + rtt_ns / 2
            self.end_to_end_s.append((at_vehicle_ns - stamp_ms * 1e6) * 1e-9)

    def summary(self, *, lockstep: bool) -> dict[str, Any]:
        t = np.asarray(self.t_s)
        out: dict[str, Any] = {"setpoints": len(self.t_s), "wall_s": self.wall_s,
                               "handback": self.handback}  # fmt: skip
        if t.size < 2:
            return out
        sim_s = float(t[-1] - t[0])
        target = float(self.target_alt_m[-1])
        series = {
            "z": (np.asarray(self.z_m), target),
            "phi": (np.asarray(self.phi), 0.0),
            "theta": (np.asarray(self.theta), 0.0),
            "psi": (np.asarray(self.psi), 0.0),
        }
        out["settle_2pct_s"] = {k: settling_time_relative(t, y, ref) for k, (y, ref) in
                                series.items()}  # fmt: skip
        out["settle_band_s"] = {k: settling_time(t, y, ref, FIXED_BAND) for k, (y, ref) in
                                series.items()}  # fmt: skip
        thrust = np.asarray(self.thrust_n)
        out["peak_abs"] = {"U1": float(np.abs(thrust).max())}
        out["chatter_tv_per_s"] = {"U1": total_variation_rate(t, thrust, out["settle_2pct_s"]["z"])}
        window = t >= t[-1] - HOLD_WINDOW_S
        err = np.abs(np.asarray(self.z_m) - np.asarray(self.target_alt_m))[window]
        out["altitude_error_last_30s_m"] = {"max": float(err.max()), "mean": float(err.mean())}
        out["final"] = {
            "z_m": float(self.z_m[-1]),
            "phi_rad": float(self.phi[-1]),
            "theta_rad": float(self.theta[-1]),
            "psi_err_rad": float(self.psi[-1]),
        }
        intervals = np.diff(np.asarray(self.send_wall_s))
        out["sim_s"] = sim_s
        out["steps_per_s"] = len(self.t_s) / self.wall_s if self.wall_s > 0 else math.inf
        out["real_time_factor"] = sim_s / self.wall_s if self.wall_s > 0 else math.inf
        out["loop_interval_us"] = {**(_percentiles_us(list(intervals)) or {}),
                                   "std": float(intervals.std() * 1e6)}  # fmt: skip
        out["latency_us"] = {
            "controller": _percentiles_us(self.controller_s),
            "end_to_end": None if lockstep else _percentiles_us(self.end_to_end_s),
        }
        return out
