"""Which inner-loop controller flies: the codes the compiled loops dispatch on.

Contract (docs/pid.md, issue 13): ``CONTROLLER_HOSMC = 0`` (the paper's super-twisting
loops, ``quadlink.control.hosmc``), ``CONTROLLER_PID = 1`` (the PX4-style cascade,
``quadlink.control.pid``). ``quadlink.control.pid.inner_step`` takes the code; these
names are stable.
"""

from __future__ import annotations

CONTROLLER_HOSMC = 0
CONTROLLER_PID = 1
#: Command-line name of each controller (``--controller``, ``--attitude-controller``).
CONTROLLER_NAMES: dict[str, int] = {"hosmc": CONTROLLER_HOSMC, "pid": CONTROLLER_PID}


def controller_code(name: str) -> int:
    """The code of a controller named on a command line; ValueError (one line) otherwise."""
    try:
        return CONTROLLER_NAMES[name]
    except KeyError:
        choices = ", ".join(CONTROLLER_NAMES)
        raise ValueError(f"unknown controller {name!r} (choose from {choices})") from None
