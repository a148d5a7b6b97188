"""``quadlink precompile``: compile the numeric kernels into the on-disk cache now.

Each kernel compiles on its first call on a machine (``quadlink.jit`` then keeps it on
disk), and that first call is costly: a fresh install's first test run compiled about
65 CPU-s of kernels (docs/testing.md), the first SITL waits for its share before READY,
the first robustness study for the world loop (22 CPU-s alone). This makes the calls
that compile the costly ones, with the argument types the programs use: a vehicle
flying Hold and OFFBOARD in calm air and in a world with sensors, the paper's closed loop
and the batch kernel, the offboard controller (both inner loops), the robustness world
loop.

It needs numpy, numba and pymavlink only, and quadlink's sources importable, so
scripts/venv.sh (for demo.sh, test.sh and .ci/run) runs it
(``python -m quadlink.apps.precompile``) when it makes the venv, on the core that pip
leaves idle while it installs the rest. Processes that need a kernel it is
compiling wait for it and load it (``quadlink.jit``'s lock); nothing waits for this
command itself, and it dies with the script that started it.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the imports are deferred: each step loads only what it compiles
    from quadlink.mavlink.dialect import MavlinkMessage
    from sitl.world import World

#: Hover thrust as a fraction of full thrust (PX4's MPC_THR_HOVER default, the vehicle's
#: parameter table): the OFFBOARD setpoint that keeps the vehicle aloft.
_HOVER_THRUST = 0.5


def _world_loop() -> None:
    import numpy as np

    from sitl.world import full_world
    from sitl.world_runs import simulate_world_runs

    simulate_world_runs(full_world(), "hosmc", np.arange(1), duration_s=0.002)


def _vehicles() -> None:
    """A calm vehicle and one in a world with sensors (the world's kernels take its
    parts as arrays, so any world compiles them all)."""
    from sitl.world import named_world

    for world in (None, named_world("noisy_sensors")):
        _fly(world)


def _fly(world: World | None) -> None:
    """Arm, take off, Hold, OFFBOARD on attitude setpoints, land: messages through real
    codecs, as the SITL's links deliver them."""
    from quadlink.mavlink import px4_modes as modes
    from quadlink.mavlink.client import Command
    from quadlink.mavlink.codec import MavlinkCodec
    from quadlink.mavlink.codec import mavlink2 as M
    from quadlink.mavlink.flavours import Flavour
    from sitl.autopilot.config import VehicleConfig
    from sitl.autopilot.vehicle import Vehicle

    vehicle = Vehicle(VehicleConfig(world=world))
    gcs = MavlinkCodec(255, 190)
    vehicle_side = MavlinkCodec(vehicle.config.system_id, vehicle.config.component_id)

    def send(message: MavlinkMessage) -> None:
        for decoded in vehicle_side.decode(gcs.encode(message)):
            vehicle.receive(decoded, "gcs")

    def command(cmd: int, *params: float) -> None:
        send(Command(1, 1, cmd, Flavour.PX4.command_params(*params), "").message())

    def fly(seconds: float) -> None:
        vehicle.advance_to(vehicle.now_s + seconds)
        vehicle.drain()

    send(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))
    fly(0.5)
    command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    command(M.MAV_CMD_NAV_TAKEOFF)
    fly(6.0)  # MIS_TAKEOFF_ALT 2.5 m at 1.5 m/s, then Hold (AUTO.LOITER)
    for _ in range(50):
        send(M.MAVLink_set_attitude_target_message(0, 1, 1, 0b111, [1.0, 0.0, 0.0, 0.0],
                                                   0.0, 0.0, 0.0, _HOVER_THRUST))  # fmt: skip
        if vehicle.mode is not modes.OFFBOARD:
            command(M.MAV_CMD_DO_SET_MODE, 129, modes.OFFBOARD.main, modes.OFFBOARD.sub)
        fly(0.01)
    command(M.MAV_CMD_NAV_LAND)
    fly(1.0)


def _offboard_controllers() -> None:
    from quadlink.offboard.controller import OffboardController

    for controller in ("hosmc", "pid"):
        OffboardController(controller=controller)  # loads (compiles) its kernel at once


def _paper_and_batch() -> None:
    import numpy as np

    from quadlink.model import PAPER_INITIAL_STATE, PAPER_PARAMS
    from sitl.plant.batch import simulate_batch
    from studies.paper.paper import VARIANTS, run_variant

    variant = VARIANTS["paper-realizable"]
    run_variant(variant, duration_s=0.01)
    simulate_batch(np.asarray([PAPER_INITIAL_STATE]), PAPER_PARAMS.as_array(),
                   variant.gains.as_array(), integrals0=np.zeros((1, 4)),
                   bands=np.full((1, 4), 0.01), dt_s=0.001, n_steps=2)  # fmt: skip


#: The steps, what every first program needs first (a SITL's READY, the demo's flights,
#: the offboard program) and the robustness study's world loop last (CPU-s on a cold
#: cache, 2026-12-17, the machine at two thirds of its best speed: vehicles 33, paper
#: and batch 6.5, controllers 0.4, world loop 32).
STEPS: tuple[tuple[str, Callable[[], None]], ...] = (
    ("vehicles", _vehicles),
    ("paper and batch", _paper_and_batch),
    ("offboard controllers", _offboard_controllers),
    ("world loop", _world_loop),
)


def precompile(say: Callable[[str], None] = lambda line: None) -> float:
    """Run every step; ``say`` gets a line per step. Returns the CPU seconds taken."""
    start = time.process_time()
    for name, step in STEPS:
        before = time.process_time()
        step()
        say(f"precompile: {name} {time.process_time() - before:.1f} CPU-s")
    return time.process_time() - start


def main(argv: Sequence[str] | None = None) -> int:
    from quadlink.cliutil import ArgumentParser, run_main

    def run() -> int:
        ArgumentParser(prog="quadlink precompile", description=(
            "Compile the numeric kernels into the on-disk cache now, so that the first "
            "SITL, demo or robustness study does not wait for them."),
        ).parse_args(sys.argv[1:] if argv is None else list(argv))  # only --help  # fmt: skip
        from quadlink.io.process import die_with_parent

        die_with_parent()
        total = precompile(lambda line: print(line, flush=True))
        print(f"precompile: done in {total:.1f} CPU-s", flush=True)
        return 0

    return run_main("quadlink precompile", run)


if __name__ == "__main__":
    raise SystemExit(main())
