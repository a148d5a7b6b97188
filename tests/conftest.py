"""Shared test set-up.

- Every test process speaks MAVLink 2 (pymavlink reads MAVLINK20 at import).
- Every process a test starts dies with the test process, however that ends (a killed
  run included): each ``subprocess.Popen`` without a ``preexec_fn`` of its own gets
  ``quadlink.io.process.die_with_parent`` (the kernel's parent-death signal), so no
  SITL, proxy or bridge is left holding ports after a CI job is cut short; and SIGINT
  and SIGHUP at their defaults, however the suite was started.
- The longest tests start first (``tests/slow_tests.py``), so no long test starts last
  and holds the run's end on one core.
- Under xdist, a worker runs the tests outside the ``wall-clock`` group (the ones judged
  on simulated time or counts, which a busy host only slows) at a lower CPU priority,
  children included: the suite's own load then does not starve the tests judged on the
  wall clock, which the group alone keeps only from starving each other.
- ``QL_TEST_CPU_LOG=PREFIX`` logs each test's CPU seconds (the worker's own and its
  reaped children's) to ``PREFIX.<worker>`` (docs/testing.md).
"""

from __future__ import annotations

import os
import resource
import signal
import subprocess
import time
from typing import Any

import pytest

os.environ.setdefault("MAVLINK20", "1")

from slow_tests import expected_s  # noqa: E402

from quadlink.io.process import die_with_parent  # noqa: E402

_popen_init = subprocess.Popen.__init__


def _child_set_up() -> None:
    """In each child before exec: die with the test process, and take Ctrl-C (SIGINT) and
    a closed terminal (SIGHUP) as a program started from a terminal does. A suite started
    in the background (``cmd &`` in a script, ``nohup``) has them ignored, and an ignored
    signal stays ignored across fork and exec: the tests that send them then waited for
    children that never stopped (three of them, 2026-12-17)."""
    die_with_parent()
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGHUP, signal.SIG_DFL)


def _popen_dying_with_the_tests(self: subprocess.Popen[Any], *args: Any, **kwargs: Any) -> None:
    kwargs.setdefault("preexec_fn", _child_set_up)
    _popen_init(self, *args, **kwargs)


subprocess.Popen.__init__ = _popen_dying_with_the_tests  # type: ignore[method-assign]


#: The xdist group of the tests judged on the wall clock (scripts/test.sh).
WALL_CLOCK_GROUP = "wall-clock"
#: The niceness of a worker once it runs a test outside that group: CFS weight 526
#: against 1024 at nice 0 (kernel/sched/core.c, sched_prio_to_weight), so a wall-clock
#: test's process gets about twice the CPU share of each other test's process when the
#: cores are contended (the GCS fleet test needs a third of a core beside the others),
#: while the others keep half a share: their waits allow three times an idle run
#: (tests/gcs_pilot.py) and are for a stuck run, not a pace.
BACKGROUND_NICENESS = 3


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Longest first (a stable sort: the rest keep their order), so the run's tail is
    short tests spread over the workers, not one long one started last."""
    items.sort(key=lambda item: -expected_s(item.nodeid))


def _in_wall_clock_group(item: pytest.Item) -> bool:
    return any(m.args[:1] == (WALL_CLOCK_GROUP,) for m in item.iter_markers("xdist_group"))


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item: pytest.Item) -> None:
    if not os.environ.get("PYTEST_XDIST_WORKER"):
        return  # serial: nothing of the suite's own competes
    target = 0 if _in_wall_clock_group(item) else BACKGROUND_NICENESS
    if os.getpriority(os.PRIO_PROCESS, 0) != target:
        try:
            os.setpriority(os.PRIO_PROCESS, 0, target)
        except PermissionError:
            pass  # back to 0 needs CAP_SYS_NICE; the group runs first on its worker anyway


_CPU_LOG = os.environ.get("QL_TEST_CPU_LOG")

if _CPU_LOG:

    @pytest.hookimpl(hookwrapper=True)
    def pytest_runtest_protocol(item: pytest.Item, nextitem: pytest.Item | None) -> Any:
        """Log each test's CPU: this worker's own and its reaped children's."""
        ch0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        p0, w0 = time.process_time(), time.monotonic()
        yield
        ch1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        own = time.process_time() - p0
        kids = (ch1.ru_utime - ch0.ru_utime) + (ch1.ru_stime - ch0.ru_stime)
        worker = os.environ.get("PYTEST_XDIST_WORKER", "main")
        with open(f"{_CPU_LOG}.{worker}", "a") as log:
            log.write(f"{own + kids:.2f}\t{own:.2f}\t{kids:.2f}\t{time.monotonic() - w0:.2f}"
                      f"\t{time.time():.1f}\t{item.nodeid}\n")
