"""What one offboard flight measured: the paper's figures from telemetry, plus timing."""

from __future__ import annotations

import math
from array import array
from collections.abc import Sequence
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
#: The hover's altitude band (docs/offboard.md: hover holds within +-5 cm).
HOVER_BAND_M = 0.05


def _percentiles_us(values: Sequence[float]) -> dict[str, float] | None:
    if not len(values):
        return None
    arr = np.asarray(values) * 1e6
    return {"p50": float(np.percentile(arr, 50)), "p99": float(np.percentile(arr, 99)),
            "max": float(arr.max())}  # fmt: skip


def _samples() -> array[float]:
    """A growable float64 column: 8 bytes a sample where a list of floats takes 32, so a
    long flight (a 10-minute soak is ~50 000 setpoints) costs a quarter of the memory."""
    return array("d")


#: The per-setpoint samples, in the order of a row of ``FlightLog.rows``.
COLUMNS = ("t_s", "z_m", "phi", "theta", "psi", "target_alt_m", "thrust_n", "thrust_norm",
           "send_wall_s", "controller_s")  # fmt: skip
_T, _Z, _PHI, _THETA, _PSI, _TARGET, _THRUST, _NORM, _SENT, _CONTROLLER = range(len(COLUMNS))


def _column(index: int, doc: str) -> property:
    def get(self: FlightLog) -> np.ndarray:
        """A copy: a view would pin ``rows`` (an array exporting its buffer cannot grow)."""
        rows = self.rows
        if not rows:
            return np.empty(0)
        return np.frombuffer(rows, dtype=np.float64)[index::len(COLUMNS)].copy()

    return property(get, doc=doc)


@dataclass(slots=True)
class FlightLog:
    """Samples of one flight, one row per setpoint sent (kept whole: the settling figures
    need every sample, so memory grows with the flight: ten float64 a setpoint, 80 bytes).
    One ``extend`` a setpoint instead of ten ``append``s: a lockstep step is short."""

    rows: array[float] = field(default_factory=_samples)
    """``COLUMNS`` of each setpoint, row after row; read them as the column properties."""
    end_to_end_s: array[float] = field(default_factory=_samples)
    """Vehicle state stamp -> setpoint at the vehicle (sent + half the shortest TIMESYNC
    round trip), on the vehicle's clock via TIMESYNC; stamps are whole milliseconds."""
    wall_s: float = 0.0
    cpu_s: float = 0.0
    """This process's CPU time over the flight loop (all threads), s: with ``setpoints``
    the CPU a step costs, the figure a shared machine does not distort as it does wall."""
    handback: str | None = None
    max_thrust_n: float = math.nan
    """The vehicle's thrust at a normalised 1.0 (QL_THR_MAX_N), set by the program."""

    t_s = _column(_T, "Scenario time (vehicle clock) of each setpoint's estimate.")
    z_m = _column(_Z, "Altitude (up), m.")
    phi = _column(_PHI, "Roll, paper frame (NWU/FLU), rad.")
    theta = _column(_THETA, "Pitch, paper frame, rad.")
    psi = _column(_PSI, "Yaw error from the target heading, paper frame, rad.")
    target_alt_m = _column(_TARGET, "Target altitude, m.")
    thrust_n = _column(_THRUST, "The collective thrust the controller commanded (U1, before "
                                "any limit), N.")  # fmt: skip
    thrust_norm = _column(_NORM, "What the setpoint carried: U1 / max thrust, clamped to the "
                                 "0..1 a vehicle accepts.")  # fmt: skip
    send_wall_s = _column(_SENT, "Program clock when each setpoint was sent, s.")
    controller_s = _column(_CONTROLLER, "Telemetry arrival -> setpoint sent, inside this "
                                        "program, s.")  # fmt: skip

    @property
    def setpoints(self) -> int:
        return len(self.rows) // len(COLUMNS)

    def record(self, t_s: float, est: Estimate, target: Target, sp: Setpoint, sent_s: float,
               arrived_s: float, stamp_ms: int, offset_ns: float | None,
               rtt_ns: float, now_ns: int) -> None:  # fmt: skip
        phi, theta, psi = euler_ned_to_nwu(est.roll_rad, est.pitch_rad, est.yaw_rad)
        self.rows.extend((t_s, -est.down_m, phi, theta,
                          wrap_angle(psi + target.yaw_rad),  # error from the target heading
                          target.altitude_m, sp.thrust_n, sp.thrust_norm, sent_s,
                          sent_s - arrived_s))  # fmt: skip
        if offset_ns is not None:
            at_vehicle_ns = now_ns + offset_ns + rtt_ns / 2
            self.end_to_end_s.append((at_vehicle_ns - stamp_ms * 1e6) * 1e-9)

    def summary(self, *, lockstep: bool) -> dict[str, Any]:
        t = self.t_s
        out: dict[str, Any] = {"setpoints": self.setpoints, "wall_s": self.wall_s,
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
        out["peak_abs"] = {"U1": float(np.abs(thrust).max())}  # commanded, as thrust_n says
        # Commanded and sent are not delivered: the vehicle clamps the setpoint to its
        # rotors (a normalised 0..1) and its mixer may give up thrust for roll and pitch;
        # only the vehicle knows what its rotors delivered (``quadlink demo`` reads it
        # from the rotor speeds in its log).
        out["thrust_n"] = {
            "commanded_peak": float(np.abs(thrust).max()),
            "sent_peak": float(np.max(np.asarray(self.thrust_norm)) * self.max_thrust_n),
            "vehicle_max": self.max_thrust_n,
        }
        out["chatter_tv_per_s"] = {"U1": total_variation_rate(t, thrust, out["settle_2pct_s"]["z"])}
        window = t >= t[-1] - HOLD_WINDOW_S
        err = np.abs(np.asarray(self.z_m) - np.asarray(self.target_alt_m))[window]
        out["altitude_error_last_30s_m"] = {"max": float(err.max()), "mean": float(err.mean())}
        # Worst altitude error of each whole minute after the first: a long flight's drift.
        abs_err = np.abs(np.asarray(self.z_m) - np.asarray(self.target_alt_m))
        minute = ((t - t[0]) // 60.0).astype(int)
        out["altitude_error_per_minute_m"] = [
            round(float(abs_err[minute == m].max()), 4)
            for m in range(1, int(round(sim_s / 60.0)))
            if np.any(minute == m)
        ]
        # Share of setpoints after the first minute with the altitude within the hover
        # band: robust to a short excursion (a host stall), unlike the worst per minute.
        settled = minute >= 1
        out["altitude_in_band_fraction"] = (
            round(float(np.mean(abs_err[settled] <= HOVER_BAND_M)), 5) if settled.any() else None
        )
        out["final"] = {
            "z_m": float(self.z_m[-1]),
            "phi_rad": float(self.phi[-1]),
            "theta_rad": float(self.theta[-1]),
            "psi_err_rad": float(self.psi[-1]),
        }
        intervals = np.diff(np.asarray(self.send_wall_s))
        out["sim_s"] = sim_s
        out["steps_per_s"] = self.setpoints / self.wall_s if self.wall_s > 0 else math.inf
        out["cpu_us_per_step"] = self.cpu_s / self.setpoints * 1e6
        out["real_time_factor"] = sim_s / self.wall_s if self.wall_s > 0 else math.inf
        out["loop_interval_us"] = {**(_percentiles_us(list(intervals)) or {}),
                                   "std": float(intervals.std() * 1e6)}  # fmt: skip
        out["latency_us"] = {
            "controller": _percentiles_us(self.controller_s),
            "end_to_end": None if lockstep else _percentiles_us(self.end_to_end_s),
        }
        return out
