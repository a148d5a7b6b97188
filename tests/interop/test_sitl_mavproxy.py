"""Interoperability: MAVProxy, a third-party ground station from PyPI, flies the SITL.

MAVProxy runs headless with its default modules, its console on a pipe. It must see the
vehicle, fetch the parameters (its FTP attempt is NAKed, so it falls back to the
PARAM protocol at once), arm, change mode, take off, set a parameter and land.

PX4 mode *names* do not work in MAVProxy (`mode LOITER` passes pymavlink's px4_map tuple
as a float; contract §1.4), so modes are set as MAVProxy users do for PX4:
``long DO_SET_MODE 1 <main> <sub>``.
"""

from __future__ import annotations

import queue
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from interop_peers import require
from sitl_harness import SitlProcess, free_udp_port, start_sitl

from sitl.autopilot.vehicle import Vehicle

require("MAVProxy", "pip install --no-deps MAVProxy==1.8.75")
require("serial", "pip install pyserial (MAVProxy's one runtime need besides pymavlink)")

pytestmark = pytest.mark.timeout(300)


class Console:
    """MAVProxy's text console over pipes: write commands, wait for output."""

    def __init__(self, proc: subprocess.Popen) -> None:
        self.proc = proc
        self.text = ""
        self._lines: queue.Queue[str] = queue.Queue()
        threading.Thread(target=self._pump, daemon=True).start()

    def _pump(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self._lines.put(line)

    def send(self, line: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()

    def expect(self, needle: str, timeout_s: float = 60.0) -> None:
        """Wait until ``needle`` shows up in output not yet consumed by an earlier expect.

        Timeouts are for a stuck run, not a pace: MAVProxy's start-up alone takes 10-20 s
        of wall time with another job on the machine."""
        self.expect_all([needle], timeout_s)

    def expect_all(self, needles: list[str], timeout_s: float = 60.0) -> None:
        """Wait until every one of ``needles`` shows up, in any order (a STATUSTEXT and
        the heartbeat showing the same change come from different streams)."""
        deadline = time.monotonic() + timeout_s
        while not all(needle in self.text for needle in needles):
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                missing = [needle for needle in needles if needle not in self.text]
                raise AssertionError(f"MAVProxy never printed {missing!r}; got:\n{self.text}")
            try:
                self.text += self._lines.get(timeout=min(remaining, 0.5))
            except queue.Empty:
                pass
        end = max(self.text.index(needle) + len(needle) for needle in needles)
        self.text = self.text[end:]

    def poll(self, command: str, needle: str, tries: int = 20) -> None:
        """Repeat ``command`` once a second until its output contains ``needle``."""
        for _ in range(tries - 1):
            self.send(command)
            try:
                self.expect(needle, 1.0)
                return
            except AssertionError:
                continue
        self.send(command)
        self.expect(needle, 1.0)


@contextmanager
def mavproxy(master: str, workdir: Path) -> Iterator[Console]:
    """Headless MAVProxy on ``master`` (its state in ``workdir``) until the block ends."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "MAVProxy.mavproxy", f"--master={master}",
         f"--state-basedir={workdir}", "--nowait"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        cwd=workdir,
    )  # fmt: skip
    try:
        yield Console(proc)
    finally:
        proc.kill()
        proc.communicate()


@pytest.fixture
def vehicle_and_mavproxy(tmp_path: Path) -> Iterator[tuple[SitlProcess, Console]]:
    port = free_udp_port()
    sitl = start_sitl(["--gcs", f"127.0.0.1:{port}", "--gcs-local-port", "0", "--api", "none",
                       "--speedup", "2"])  # fmt: skip
    try:
        with mavproxy(f"udpin:127.0.0.1:{port}", tmp_path) as console:
            yield sitl, console
    finally:
        sitl.kill()


def test_mavproxy_connects_arms_takes_off_sets_params_and_lands(vehicle_and_mavproxy) -> None:  # noqa: ANN001
    _, mp = vehicle_and_mavproxy
    mp.expect("Detected vehicle 1:1")
    mp.expect("Mode POSCTL")  # decoded from PX4 custom_mode by pymavlink
    mp.expect(f"Received {len(Vehicle().params)} parameters", 90)
    # ``param show`` prints MAVProxy's copy, updated by the vehicle's PARAM_VALUE echo: the
    # set is given again with each look (idempotent), as MAVProxy gives up after a few
    # unanswered tries when a busy host lets its socket overflow.
    mp.poll("param set MIS_TAKEOFF_ALT 4\nparam show MIS_TAKEOFF_ALT", "MIS_TAKEOFF_ALT  4.0")
    mp.send("long DO_SET_MODE 1 4 2")  # AUTO.TAKEOFF
    mp.expect_all(["DO_SET_MODE: ACCEPTED", "Mode TAKEOFF"])
    mp.send("arm throttle")
    mp.expect_all(["COMPONENT_ARM_DISARM: ACCEPTED", "ARMED"])
    mp.expect_all(["Takeoff complete", "Mode LOITER"], 90)
    mp.send("status GLOBAL_POSITION_INT")
    mp.expect("relative_alt : ")
    relative_alt_mm = int(mp.text.split(",", 1)[0])
    assert relative_alt_mm == pytest.approx(4000, abs=250)
    mp.send("long DO_SET_MODE 1 4 6")  # AUTO.LAND
    mp.expect("Mode LAND")
    # Judged on state the vehicle repeats, not on its one-shot "Disarmed by landing"
    # STATUSTEXT (one UDP datagram: under load MAVProxy once showed "Landing detected"
    # and DISARMED without it): the heartbeat's armed flag, then EXTENDED_SYS_STATE's
    # landed_state = MAV_LANDED_STATE_ON_GROUND (1, common.xml) and the altitude.
    mp.expect("DISARMED", 120)
    mp.poll("status EXTENDED_SYS_STATE", "landed_state : 1", tries=30)
    mp.send("status GLOBAL_POSITION_INT")
    mp.expect("relative_alt : ")
    assert abs(int(mp.text.split(",", 1)[0])) < 250, mp.text  # on the ground, mm


def test_mavproxy_sets_up_signing_and_then_commands_signed(vehicle_and_mavproxy) -> None:  # noqa: ANN001
    """MAVProxy's own ``signing setup`` (SETUP_SIGNING with SHA-256 of the passphrase)
    switches the unsigned vehicle to signing; MAVProxy's signed commands still work."""
    from quadlink.mavlink.signing import SigningKey

    sitl, mp = vehicle_and_mavproxy
    mp.expect("Detected vehicle 1:1")
    mp.expect(f"Received {len(Vehicle().params)} parameters", 90)
    mp.send("signing setup quadlink-mavproxy")
    mp.expect("Signing key set")  # the vehicle's STATUSTEXT, signed with the new key
    mp.send("arm throttle")
    mp.expect_all(["COMPONENT_ARM_DISARM: ACCEPTED", "ARMED"])
    stopped = next(line for line in sitl.stop().splitlines() if line.startswith("STOPPED"))
    fields = dict(item.split("=", 1) for item in stopped.split()[1:])
    assert fields["signing"] == "on"
    assert fields["key"] == SigningKey.from_passphrase("quadlink-mavproxy").fingerprint
    assert int(fields["signed_ok"]) > 0
