"""The ``quadlink`` command: one entry point, one subcommand per program.

Subcommands are imported lazily so ``quadlink --help`` is instant and a subcommand's
heavy imports (numba, textual, zenoh) cost only the user who runs it. Every subcommand
module exposes ``main(argv) -> int``.
"""

from __future__ import annotations

import importlib
import os
import sys
from collections.abc import Sequence

#: name -> (module path, one-line help). The module must define ``main(argv) -> int``.
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "paper": ("studies.paper.paper", "reproduce the paper's Section IV regulation results"),
    "sweep": ("studies.paper.sweep", "Monte Carlo of the paper's task over start states, gains"),
    "robustness": ("studies.robustness.cli", "Monte Carlo over worlds x controllers (or on Dask)"),
    "sitl": ("sitl.cli", "run the simulated PX4-style vehicle over MAVLink/UDP"),
    "bridge": ("quadlink.bridge.cli", "join a MAVLink link to a Zenoh session"),
    "offboard": ("quadlink.offboard.cli", "fly a vehicle with the HOSMC over MAVLink (OFFBOARD)"),
    "gcs": ("gcs.cli", "terminal ground station (Textual)"),
    "demo": ("quadlink.apps.demo", "SITL + offboard flights (+ GCS), recorded, plotted, checked"),
    "plot": ("quadlink.logs.plot", "plot a .tlog (altitude, attitude, controls); CSV export"),
    "replay": ("quadlink.apps.replay", "replay a .tlog onto a UDP port or into the GCS"),
    "bench": ("quadlink.apps.bench", "measure every speed figure against its baseline"),
    "mission": ("quadlink.mission.cli", "upload, download, clear or start a vehicle's mission"),
    "lossy": ("quadlink.lossy", "lossy UDP proxy between components (drop, delay, outages)"),
    "soak": ("quadlink.apps.soak", "long headless flight through a lossy link: memory, queues"),
    "precompile": ("quadlink.apps.precompile", "compile the numeric kernels into the cache now"),
}


def _usage() -> str:
    width = max(len(name) for name in SUBCOMMANDS)
    lines = [
        "usage: quadlink <command> [options]",
        "",
        "commands:",
        *(f"  {name:<{width}}  {help_}" for name, (_, help_) in SUBCOMMANDS.items()),
        "",
        "Run 'quadlink <command> --help' for a command's options.",
    ]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in {"-h", "--help", "help"}:
        print(_usage())
        return 0
    if args[0] == "--version":
        from quadlink import __version__

        print(f"quadlink {__version__}")
        return 0
    name, rest = args[0], args[1:]
    if name not in SUBCOMMANDS:
        print(f"quadlink: unknown command {name!r}; try 'quadlink --help'", file=sys.stderr)
        return 2
    module = importlib.import_module(SUBCOMMANDS[name][0])
    try:
        return int(module.main(rest))
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        # The reader went away (`quadlink paper | head`): not an error of ours. Point
        # stdout at /dev/null so the interpreter's final flush does not complain either.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141


if __name__ == "__main__":
    raise SystemExit(main())
