"""The standard robustness suite as named worlds (robustness.md section 7), a TOML format
for custom ones, and the command-line form (a name or a file).

TOML: top-level ``name`` and optional ``base`` (a named world to start from), then one
table per part with the fields of its dataclass (``sitl.world.model``)::

    name = "gusty"
    base = "const_wind"
    [wind]
    turbulence = "light"
    [wind.gust]
    amplitude_ned_m_s = [0.0, 0.0, 3.0]
    start_s = 10.0
    [actuators]
    tau_up_s = 0.0125
    tau_down_s = 0.025
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

from sitl.world.model import (
    Actuators,
    Gust,
    Latency,
    Mismatch,
    Probe,
    Sensors,
    Wind,
    World,
    WorldError,
)

#: The paper's Table I z-channel alpha (N/s) and the nominal K_m = 1/m (1/kg, m = 0.5 kg):
#: alpha K_m = 2 m/s^3 is the Lipschitz bound the STA z loop is built for (Paper eq. 3.4).
PAPER_Z_ALPHA_TIMES_KM_M_S3 = 1.0 / 0.5
#: lipschitz_probe: L = D omega at 0.9 of alpha K_m (inside the gain condition: the STA
#: should reject it exactly; a TOML world with 1.1 probes the outside), at 0.5 Hz.
PROBE_FRACTION = 0.9
PROBE_OMEGA_RAD_S = math.pi


def _suite() -> dict[str, World]:
    return {
        "calm": World("calm"),
        # GZ iris motor model: tau_up 1/80 s, tau_down 1/40 s (gazebo_motor_model.h).
        "actuator_lag": World("actuator_lag", actuators=Actuators(tau_up_s=0.0125,
                                                                  tau_down_s=0.025)),
        # GZ windy.world: 4 m/s mean; here air moving north (NED +N).
        "const_wind": World("const_wind", wind=Wind(mean_ned_m_s=(4.0, 0.0, 0.0))),
        "light_turb": World("light_turb", wind=Wind(mean_ned_m_s=(2.0, 0.0, 0.0),
                                                    turbulence="light")),
        # A 3 m/s downdraft (NED +D) 1-cosine pulse, T_g 1 s, at the GZ gust start 10 s.
        "mod_turb_gust": World("mod_turb_gust", wind=Wind(
            mean_ned_m_s=(4.0, 0.0, 0.0), turbulence="moderate",
            gust=Gust(amplitude_ned_m_s=(0.0, 0.0, 3.0), start_s=10.0, build_up_s=1.0))),
        "payload_30": World("payload_30", mismatch=Mismatch(mass_scale=1.3)),
        "noisy_sensors": World("noisy_sensors", sensors=Sensors(enabled=True)),
        # AP SIM_ENGINE_FAIL = motor 2, SIM_ENGINE_MUL 0.8, from t = 5 s.
        "motor2_80": World("motor2_80", actuators=Actuators(fault_rotor=2, fault_scale=0.8,
                                                            fault_start_s=5.0)),
        "latency_50ms": World("latency_50ms", latency=Latency(setpoint_s=0.05)),
        "lipschitz_probe": World("lipschitz_probe", probe=Probe(
            amplitude_m_s2=PROBE_FRACTION * PAPER_Z_ALPHA_TIMES_KM_M_S3 / PROBE_OMEGA_RAD_S,
            omega_rad_s=PROBE_OMEGA_RAD_S)),
    }  # fmt: skip


_SUITE = _suite()
WORLD_NAMES: tuple[str, ...] = tuple(_SUITE)


def full_world() -> World:
    """Every part of the world on at once (not in the suite): moderate Dryden + mean wind +
    gust, noisy sensors, rotor lag, a motor fault, payload, 50 ms latency and the probe.
    The worst case for cost, for ``quadlink bench`` against ``calm``."""
    s = _SUITE
    return replace(
        s["mod_turb_gust"],
        name="full",
        sensors=s["noisy_sensors"].sensors,
        actuators=replace(s["actuator_lag"].actuators, fault_rotor=2, fault_scale=0.8,
                          fault_start_s=5.0),
        mismatch=s["payload_30"].mismatch,
        latency=s["latency_50ms"].latency,
        probe=s["lipschitz_probe"].probe,
    )  # fmt: skip


def named_world(name: str) -> World:
    """One of ``WORLD_NAMES``."""
    try:
        return _SUITE[name]
    except KeyError:
        raise WorldError(f"unknown world {name!r}; known: {', '.join(WORLD_NAMES)}") from None


_PARTS: dict[str, type] = {"wind": Wind, "sensors": Sensors, "actuators": Actuators,
                           "mismatch": Mismatch, "latency": Latency, "probe": Probe}  # fmt: skip


def _convert(where: str, kind: type, base: Any, table: Any) -> Any:
    """``base`` (an instance of ``kind``) with the TOML ``table``'s values replaced."""
    if not isinstance(table, dict):
        raise WorldError(f"[{where}] must be a table")
    known = {f.name for f in fields(kind)}
    changes: dict[str, Any] = {}
    for key, value in table.items():
        if key not in known:
            raise WorldError(f"unknown key {key!r} in [{where}]; known: {', '.join(sorted(known))}")
        if kind is Wind and key == "gust":
            start = base.gust if base.gust is not None else Gust()
            changes[key] = None if value is False else _convert(f"{where}.gust", Gust, start, value)
        elif isinstance(value, list):
            changes[key] = tuple(value)
        else:
            changes[key] = value
    try:
        return replace(base, **changes)
    except WorldError as error:
        raise WorldError(f"[{where}] {error}") from None
    except TypeError as error:
        raise WorldError(f"[{where}] {error}") from None


def world_from_mapping(data: dict[str, Any], default_name: str = "custom") -> World:
    """A world from the parsed TOML structure (see the module docstring)."""
    unknown = set(data) - {"name", "base", *_PARTS}
    if unknown:
        raise WorldError(f"unknown key {sorted(unknown)[0]!r}; top level takes name, base and "
                         f"the tables {', '.join(_PARTS)}")  # fmt: skip
    base_name = data.get("base", "calm")
    if not isinstance(base_name, str):
        raise WorldError("base must be the name of a world")
    world = named_world(base_name)
    name = data.get("name", default_name)
    if not isinstance(name, str) or not name:
        raise WorldError("name must be a non-empty string")
    parts = {part: _convert(part, kind, getattr(world, part), data[part])
             for part, kind in _PARTS.items() if part in data}  # fmt: skip
    return replace(world, name=name, **parts)


def load_world(path: str | Path) -> World:
    """A world from a TOML file; ``WorldError`` with a one-line message on bad input."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as error:
        raise WorldError(f"cannot read world file {str(path)!r}: {error.strerror}") from None
    except UnicodeDecodeError:
        raise WorldError(f"world file {str(path)!r} is not UTF-8 text") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise WorldError(f"world file {str(path)!r}: {error}") from None
    try:
        return world_from_mapping(data, default_name=path.stem)
    except WorldError as error:
        raise WorldError(f"world file {str(path)!r}: {error}") from None


def world_from_arg(text: str) -> World:
    """``--world`` on a command line: a name from ``WORLD_NAMES`` or a TOML file path."""
    if text in _SUITE:
        return _SUITE[text]
    if text.endswith(".toml") or "/" in text or Path(text).is_file():
        return load_world(text)
    raise WorldError(f"unknown world {text!r}: give one of {', '.join(WORLD_NAMES)} "
                     f"or a .toml file")  # fmt: skip


def with_constant_wind(world: World, ned_m_s: tuple[float, float, float]) -> World:
    """``world`` with its mean air velocity replaced (``--wind N,E,D``, NED m/s)."""
    n, e, d = (float(v) for v in ned_m_s)
    return replace(world, wind=replace(world.wind, mean_ned_m_s=(n, e, d)))


def parse_wind(text: str) -> tuple[float, float, float]:
    """'N,E,D' (m/s) as a vector; ``WorldError`` if it is not three finite numbers."""
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise WorldError(f"--wind takes N,E,D in m/s (three numbers), got {text!r}")
    return values  # type: ignore[return-value]
