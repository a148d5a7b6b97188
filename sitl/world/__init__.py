"""The simulated world around the vehicle: wind, sensors, actuators, plant/model
mismatch, latency and a probe disturbance. Pure and seeded: no I/O, no clocks, and a
run is a function of (world, seed) alone.

Public API (stable; see docs/world.md):
- descriptions: ``World``, ``Wind``, ``Gust``, ``Sensors``, ``Actuators``, ``Mismatch``,
  ``Latency``, ``Probe``, ``WorldError``;
- the suite and its forms: ``WORLD_NAMES``, ``named_world``, ``full_world()`` (every
  part on at once, for the cost bench), ``load_world``,
  ``world_from_arg``, ``with_constant_wind``, ``parse_wind``;
- arrays: ``pack_world(world)`` (== the kernels' ``w``), ``new_world_state(world, seed,
  dt_s=0.001)`` (``ws``), ``true_params(world, nominal)`` (the plant's QuadParams);
- kernels: ``world_plant_step(x, rotor_cmd, p_true, w, ws, t_s, dt_s, integrator,
  literal, ground, work) -> bool``, ``world_measure(x, w, ws, t_s, dt_s, estimate_out)``;
  after a step the motors' speeds are ``ws[WS_ROTOR:WS_ROTOR+4]`` and the air velocity
  (NED) ``ws[WS_WIND:WS_WIND+3]``;
- ``DelayLine(delay_s)``: the telemetry delay (``world.latency.telemetry_s``) for the
  SITL's transport layer (push(now_s, item), pop_due(now_s));
The in-process robust loop over many seeded runs, which closes the loop through the
controllers and the autopilot's outer loops, is ``sitl.world_runs`` (beside this package,
not in it: the autopilot builds on the world).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from sitl.world.latency import DelayLine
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
from sitl.world.named import (
    WORLD_NAMES,
    full_world,
    load_world,
    named_world,
    parse_wind,
    with_constant_wind,
    world_from_arg,
)

if TYPE_CHECKING:
    from sitl.world.pack import (
        W_SIZE,
        WS_ROTOR,
        WS_WIND,
        new_world_state,
        pack_world,
        true_params,
    )
    from sitl.world.plant import world_plant_step
    from sitl.world.sensors import world_measure

#: The compiled half of the API and its module, imported on first use (PEP 562): a
#: command that only reads or refuses a world (``quadlink sitl --world BAD``, the
#: robustness study's argument checks) then never loads numba, 0.8 of the 1.0 CPU-s such
#: a refusal took (2026-12-17).
_COMPILED = {
    "W_SIZE": "pack", "WS_ROTOR": "pack", "WS_WIND": "pack", "new_world_state": "pack",
    "pack_world": "pack", "true_params": "pack", "world_plant_step": "plant",
    "world_measure": "sensors",
}  # fmt: skip


def __getattr__(name: str) -> object:
    module = _COMPILED.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"sitl.world.{module}"), name)
    globals()[name] = value  # later lookups skip this hook
    return value


__all__ = [
    "WORLD_NAMES", "WS_ROTOR", "WS_WIND", "W_SIZE", "Actuators", "DelayLine", "Gust", "Latency",
    "Mismatch", "Probe", "Sensors", "Wind", "World", "WorldError", "full_world", "load_world",
    "named_world", "new_world_state", "pack_world", "parse_wind", "true_params",
    "with_constant_wind", "world_from_arg", "world_measure", "world_plant_step",
]  # fmt: skip

