"""The suite's longest tests, to start them first (``conftest.py`` sorts by this).

xdist hands tests out in collection order; a long test collected last starts when the
other workers are nearly done and holds the run's end on one core. ``slow_tests.txt``
lists the tests that take more than a few seconds, one ``seconds<TAB>node id`` a line
(parameters stripped: every variant of a listed function counts), as measured on this
2-core machine in the README's command (docs/testing.md); only their order matters, so a
stale figure costs a little wall time, never a result.
"""

from __future__ import annotations

from pathlib import Path


def _load(path: Path) -> dict[str, float]:
    table: dict[str, float] = {}
    for line in path.read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            seconds, nodeid = line.split("\t")
            table[nodeid.strip()] = float(seconds)
    return table


#: test function's node id (parameters stripped) -> seconds.
SLOW_S = _load(Path(__file__).with_name("slow_tests.txt"))


def expected_s(nodeid: str) -> float:
    """The test's listed seconds (any parametrization of a listed function), else 0."""
    return SLOW_S.get(nodeid.split("[", 1)[0], 0.0)
