"""What a simulated world is: frozen, validated descriptions of wind, sensors, actuators,
plant/model mismatch, latency and a probe disturbance (no numbers move here; the
kernels in ``sitl.world.kernels`` run them).

Units are SI and in the field names. Wind is the air's velocity (where the air goes),
world frame NED, as in shared/reference/robustness.md; the plant converts it to the
paper frame (NWU) itself. Every default is "ideal": ``World()`` is the calm world, the
plant of the paper exactly. Sources of the non-ideal values are cited where the named
worlds use them (``sitl.world.named``) and in docs/world.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

#: MIL-F-8785C low-altitude severities: name -> W20, the wind at 20 ft, m/s
#: (15 / 30 / 45 kt; robustness.md section 1.3).
TURBULENCE_W20_M_S = {"light": 15.0 * 0.514444, "moderate": 30.0 * 0.514444,
                      "severe": 45.0 * 0.514444}  # fmt: skip
TURBULENCE_NAMES = ("none", *TURBULENCE_W20_M_S)
GUST_SHAPES = ("pulse", "ramp")
FEET_PER_M = 1.0 / 0.3048


class WorldError(ValueError):
    """A world description that cannot be simulated; the message is one line for the user."""


def _check(condition: bool, message: str) -> None:
    if not condition:
        raise WorldError(message)


def _finite(value: float) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _check_nonneg(owner: str, **values: float) -> None:
    for name, value in values.items():
        _check(
            _finite(value) and value >= 0.0, f"{owner}.{name} must be a number >= 0, got {value!r}"
        )


def _check_vector(owner: str, name: str, value: tuple[float, ...]) -> None:
    _check(isinstance(value, tuple) and len(value) == 3 and all(_finite(v) for v in value),
           f"{owner}.{name} must be three numbers (N, E, D m/s), got {value!r}")  # fmt: skip


@dataclass(frozen=True, slots=True)
class Gust:
    """The 1-cosine discrete gust in its time form for a hovering vehicle (robustness.md 1.2):
    g(t) = (A/2)(1 - cos(pi (t - t0)/T_g)), largest slope pi |A| / (2 T_g)."""

    amplitude_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Peak air velocity of the gust A, NED m/s (its direction is the gust's)."""
    start_s: float = 10.0
    """t0: when it begins (GZ windGustStart default 10 s)."""
    build_up_s: float = 1.0
    """T_g: time from zero to the peak (MIL-F-8785C d_m, as time for a hovering vehicle)."""
    shape: str = "pulse"
    """'pulse': back to zero at t0 + 2 T_g (EASA CS-25.341 full gust); 'ramp': stays at A
    after t0 + T_g (the MIL-F-8785C discrete gust)."""

    def __post_init__(self) -> None:
        _check_vector("gust", "amplitude_ned_m_s", self.amplitude_ned_m_s)
        _check_nonneg("gust", start_s=self.start_s)
        _check(_finite(self.build_up_s) and self.build_up_s > 0.0,
               f"gust.build_up_s must be > 0, got {self.build_up_s!r}")  # fmt: skip
        _check(self.shape in GUST_SHAPES, f"gust.shape must be one of {', '.join(GUST_SHAPES)}, "
               f"got {self.shape!r}")  # fmt: skip


@dataclass(frozen=True, slots=True)
class Wind:
    """Air velocity: mean + optional gust + optional Dryden turbulence (MIL-F-8785C)."""

    mean_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Constant mean air velocity w-bar, NED m/s (where the air goes, not where it comes from)."""
    gust: Gust | None = None
    """A 1-cosine gust added to the mean, or None."""
    turbulence: str = "none"
    """Dryden severity: 'none', 'light', 'moderate' or 'severe' (W20 15 / 30 / 45 kt)."""
    altitude_m: float = 6.0
    """Height h of the MIL low-altitude length and intensity formulas (the paper hovers at 6 m)."""
    turbulence_rate_hz: float = 200.0
    """Rate at which the Dryden filters are stepped (held between updates); robustness.md
    1.3 checked the discrete filters at 500 Hz, turbulence has no power this high."""
    min_airspeed_m_s: float = 1.0
    """Floor of V = |w-bar - v| in the frozen-field time constants L/V (RP, goromal: 1 m/s)."""

    def __post_init__(self) -> None:
        _check_vector("wind", "mean_ned_m_s", self.mean_ned_m_s)
        _check(self.gust is None or isinstance(self.gust, Gust), "wind.gust must be a gust table")
        _check(self.turbulence in TURBULENCE_NAMES,
               f"wind.turbulence must be one of {', '.join(TURBULENCE_NAMES)}, "
               f"got {self.turbulence!r}")  # fmt: skip
        _check(
            _finite(self.altitude_m) and 0.0 < self.altitude_m < 304.8,
            f"wind.altitude_m must be in (0, 304.8) (MIL low altitude), got {self.altitude_m!r}",
        )
        for name in ("turbulence_rate_hz", "min_airspeed_m_s"):
            value = getattr(self, name)
            _check(_finite(value) and value > 0.0, f"wind.{name} must be > 0, got {value!r}")

    def dryden_sigmas_lengths(
        self,
    ) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """((sigma_u, sigma_v, sigma_w) m/s, (L_u, L_v, L_w) m) at ``altitude_m``:
        MIL-F-8785C low altitude, L_w = h, L_u = L_v = h/(0.177 + 0.000823 h)^1.2,
        sigma_w = 0.1 W20, sigma_u = sigma_v = sigma_w/(0.177 + 0.000823 h)^0.4 (h in ft)."""
        if self.turbulence == "none":
            return (0.0, 0.0, 0.0), (1.0, 1.0, 1.0)
        h_ft = self.altitude_m * FEET_PER_M
        base = 0.177 + 0.000823 * h_ft
        sigma_w = 0.1 * TURBULENCE_W20_M_S[self.turbulence]
        sigma_uv = sigma_w / base**0.4
        length_uv = self.altitude_m / base**1.2  # h/base^1.2 in ft, then back to m: same ratio
        return (sigma_uv, sigma_uv, sigma_w), (length_uv, length_uv, self.altitude_m)


@dataclass(frozen=True, slots=True)
class Sensors:
    """Sensor noise and bias and the estimator that turns them into the controllers' state.

    Off (``enabled`` False) the controllers see the true state, bit for bit. Defaults are
    the noisy_sensors world of robustness.md section 7 (PX4 SIH per-sample noise, the
    older GZ ADIS16448 turn-on biases, 1 Pa baro at 20 Hz, SIH's GPS noise at 8 Hz).
    """

    enabled: bool = False
    """False: ideal sensors, the estimate is the truth."""
    imu_rate_hz: float = 250.0
    """Gyro/accelerometer sample rate; the estimator runs at this rate and holds between
    samples (PX4 IMU_INTEG_RATE 200 Hz, IMU_GYRO_RATEMAX 400 Hz)."""
    gyro_noise_rad_s: float = 0.01
    """Gyro white noise per sample, 1 sigma (PX4 SIH sih.cpp)."""
    gyro_bias_sigma_rad_s: float = 8.7e-3
    """Per-run constant gyro bias, 1 sigma per axis (GZ ADIS16448 turn-on 0.5 deg/s)."""
    accel_noise_m_s2: float = 0.1
    """Accelerometer white noise per sample, 1 sigma (PX4 SIH)."""
    accel_bias_sigma_m_s2: float = 0.196
    """Per-run constant accelerometer bias, 1 sigma per axis (GZ ADIS16448 turn-on)."""
    attitude_noise_rad: float = 0.001
    """Noise of the attitude reference the attitude filter leans on, per IMU sample (L2F)."""
    gyro_cutoff_hz: float = 40.0
    """Low-pass on the gyro before the rate estimate (PX4 IMU_GYRO_CUTOFF; first order here)."""
    attitude_time_constant_s: float = 0.5
    """Complementary filter: gyro below 1/tau, attitude reference above."""
    baro_rate_hz: float = 20.0
    """Barometer sample rate (PX4 SensorBaroSim 20 Hz)."""
    baro_noise_m: float = 0.083
    """Altitude noise per baro sample: 1 Pa RMS / (rho g) (PX4 SIH, GZ)."""
    gps_rate_hz: float = 8.0
    """GPS sample rate (PX4 SensorGpsSim 8 Hz)."""
    gps_noise_m: float = 0.025
    """Stationary sigma of the GPS horizontal position error (SIH: n <- 0.76 n + 0.016 eta)."""
    gps_correlation: float = 0.76
    """Per-sample correlation of that error (SIH)."""
    position_time_constant_s: float = 1.0
    """Third-order complementary filters (accel + baro / GPS): poles at -1/tau."""

    def __post_init__(self) -> None:
        _check(isinstance(self.enabled, bool), "sensors.enabled must be true or false")
        for name in ("imu_rate_hz", "gyro_cutoff_hz", "attitude_time_constant_s", "baro_rate_hz",
                     "gps_rate_hz", "position_time_constant_s"):  # fmt: skip
            value = getattr(self, name)
            _check(_finite(value) and value > 0.0, f"sensors.{name} must be > 0, got {value!r}")
        _check_nonneg("sensors", gyro_noise_rad_s=self.gyro_noise_rad_s,
                      gyro_bias_sigma_rad_s=self.gyro_bias_sigma_rad_s,
                      accel_noise_m_s2=self.accel_noise_m_s2,
                      accel_bias_sigma_m_s2=self.accel_bias_sigma_m_s2,
                      attitude_noise_rad=self.attitude_noise_rad, baro_noise_m=self.baro_noise_m,
                      gps_noise_m=self.gps_noise_m)  # fmt: skip
        _check(
            _finite(self.gps_correlation) and 0.0 <= self.gps_correlation < 1.0,
            f"sensors.gps_correlation must be in [0, 1), got {self.gps_correlation!r}",
        )


@dataclass(frozen=True, slots=True)
class Actuators:
    """Rotor dynamics and a motor fault (the rotor speed limits are the plant's w_max)."""

    tau_up_s: float = 0.0
    """First-order time constant of a rotor speeding up; 0: no lag."""
    tau_down_s: float = 0.0
    """... slowing down (GZ motor model: separate up/down constants)."""
    fault_rotor: int = 0
    """Rotor whose thrust coefficient and reaction torque are scaled, 1..4 (paper numbering:
    1 front, 2 right, 3 back, 4 left); 0: no fault."""
    fault_scale: float = 1.0
    """Scale eta of that rotor's k_eta and reaction torque (AP SIM_ENGINE_MUL)."""
    fault_start_s: float = 0.0
    """From when (AP SIM_ENGINE_FAIL)."""

    def __post_init__(self) -> None:
        _check_nonneg("actuators", tau_up_s=self.tau_up_s, tau_down_s=self.tau_down_s,
                      fault_start_s=self.fault_start_s)  # fmt: skip
        _check(
            isinstance(self.fault_rotor, int) and 0 <= self.fault_rotor <= 4,
            f"actuators.fault_rotor must be 0 (none) or 1..4, got {self.fault_rotor!r}",
        )
        _check(
            _finite(self.fault_scale) and 0.0 <= self.fault_scale <= 1.0,
            f"actuators.fault_scale must be in [0, 1], got {self.fault_scale!r}",
        )


@dataclass(frozen=True, slots=True)
class Mismatch:
    """How the true plant differs from the nominal parameters the controllers assume."""

    mass_scale: float = 1.0
    """True mass / nominal mass (before the payload)."""
    inertia_scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    """True I_xx, I_yy, I_zz / nominal."""
    thrust_coeff_scale: float = 1.0
    """True b (k_eta) / nominal, all rotors."""
    payload_kg: float = 0.0
    """Extra point mass at the centre of gravity (inertia unchanged)."""

    def __post_init__(self) -> None:
        _check(
            _finite(self.mass_scale) and self.mass_scale > 0.0,
            f"mismatch.mass_scale must be > 0, got {self.mass_scale!r}",
        )
        _check(
            isinstance(self.inertia_scale, tuple)
            and len(self.inertia_scale) == 3
            and all(_finite(v) and v > 0.0 for v in self.inertia_scale),
            f"mismatch.inertia_scale must be three numbers > 0, got {self.inertia_scale!r}",
        )
        _check(
            _finite(self.thrust_coeff_scale) and self.thrust_coeff_scale > 0.0,
            f"mismatch.thrust_coeff_scale must be > 0, got {self.thrust_coeff_scale!r}",
        )
        _check_nonneg("mismatch", payload_kg=self.payload_kg)


@dataclass(frozen=True, slots=True)
class Latency:
    """Transport delays."""

    setpoint_s: float = 0.0
    """Controller -> actuator: the rotor commands reach the motors this late (a FIFO)."""
    telemetry_s: float = 0.0
    """Vehicle -> ground: for the SITL's telemetry stream; the in-process loop, whose
    controllers run on board, does not use it."""

    def __post_init__(self) -> None:
        _check_nonneg("latency", setpoint_s=self.setpoint_s, telemetry_s=self.telemetry_s)
        _check(
            self.setpoint_s <= 2.0 and self.telemetry_s <= 2.0, "latency above 2 s is not a world"
        )


@dataclass(frozen=True, slots=True)
class Probe:
    """A matched disturbance d(t) = D sin(omega t) added to z'' (m/s^2): its Lipschitz
    constant L = D omega is what the super-twisting gain condition K_m alpha > L is about
    (robustness.md 6.2, 6.7)."""

    amplitude_m_s2: float = 0.0
    """D; 0: no probe."""
    omega_rad_s: float = 1.0
    """omega."""

    def __post_init__(self) -> None:
        _check_nonneg("probe", amplitude_m_s2=self.amplitude_m_s2)
        _check(
            _finite(self.omega_rad_s) and self.omega_rad_s > 0.0,
            f"probe.omega_rad_s must be > 0, got {self.omega_rad_s!r}",
        )

    @property
    def lipschitz_m_s3(self) -> float:
        """L = D omega, the bound on |d'|."""
        return self.amplitude_m_s2 * self.omega_rad_s


@dataclass(frozen=True, slots=True)
class World:
    """Everything about the simulated world that is not the vehicle's own design."""

    name: str = "calm"
    wind: Wind = field(default_factory=Wind)
    sensors: Sensors = field(default_factory=Sensors)
    actuators: Actuators = field(default_factory=Actuators)
    mismatch: Mismatch = field(default_factory=Mismatch)
    latency: Latency = field(default_factory=Latency)
    probe: Probe = field(default_factory=Probe)

    def __post_init__(self) -> None:
        _check(
            isinstance(self.name, str) and bool(self.name), "world.name must be a non-empty string"
        )
        for part, kind in (
            ("wind", Wind),
            ("sensors", Sensors),
            ("actuators", Actuators),
            ("mismatch", Mismatch),
            ("latency", Latency),
            ("probe", Probe),
        ):
            _check(isinstance(getattr(self, part), kind), f"world.{part} must be a {part} table")

    def as_array(self) -> np.ndarray:
        """The kernels' parameter vector ``w`` (``sitl.world.pack.pack_world``)."""
        from sitl.world.pack import pack_world  # pack imports this module

        return pack_world(self)
