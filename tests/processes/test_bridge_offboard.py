"""The offboard controller flies the paper scenario through the bridge, Zenoh only.

SITL (``--initial paper``: 6 m, 10 degree offsets) talks UDP to the bridge; ``quadlink
offboard --url zenoh:...`` reaches it only through the bridge's Zenoh endpoint.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from sitl_harness import REPO, start_sitl
from test_bridge_process import start_bridge

#: The setpoint rate is judged on the wall clock (a free-running vehicle at 1x, the
#: program's 100 Hz loop): one xdist worker runs such files in turn, at full priority
#: (scripts/test.sh). On a host running at half speed it kept 466 of 480 (2026-12-17).
pytestmark = pytest.mark.xdist_group("wall-clock")


@pytest.mark.timeout(90)
def test_offboard_flies_the_paper_scenario_through_the_bridge() -> None:
    bridge = start_bridge()
    try:
        vehicle = start_sitl(["--gcs", "none", "--api", f"127.0.0.1:{bridge.udp_port}",
                              "--api-local-port", "0", "--bind", "127.0.0.1",
                              "--initial", "paper"])  # fmt: skip
        try:
            run = subprocess.run(
                [sys.executable, "-m", "quadlink.cli", "offboard", "--scenario", "paper",
                 "--duration", "6", "--json", "--url", f"zenoh:mavlink?connect={bridge.endpoint}"],
                cwd=REPO, capture_output=True, text=True, timeout=60,
            )  # fmt: skip
        finally:
            vehicle.stop()
    finally:
        status, err = bridge.stop()
    assert run.returncode == 0, run.stderr
    summary = json.loads(run.stdout)
    assert summary["scenario"] == "paper"
    assert summary["setpoints"] >= 0.8 * 100 * 6  # the 100 Hz loop kept its rate over Zenoh
    final = summary["final"]
    assert abs(final["phi_rad"]) < 0.02 and abs(final["theta_rad"]) < 0.02  # from 10 degrees
    assert status == 0 and "0 bad JSON, 0 inbound dropped" in err, err
