"""``quadlink offboard`` flying a real ``quadlink sitl`` through ``quadlink lossy``.

The offboard link (the SITL's ``api``) goes through the proxy; the ``gcs`` link goes
straight to a pymavlink observer, which sees what the vehicle did whatever the proxy does.
Only what processes show is here (real sockets, the proxy, exit codes and stderr); loss,
outage, failsafe and recovery rules are judged on simulated time in
tests/unit/test_offboard_link_faults.py.
"""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass

import pytest
from sitl_harness import (
    REPO,
    LossyProcess,
    SitlProcess,
    connect,
    free_udp_port,
    start_lossy,
    start_sitl,
    wait_for,
    watch_mode,
)


@dataclass
class Rig:
    sitl: SitlProcess
    proxy: LossyProcess
    offboard_port: int
    observer: object

    def offboard(self, *args: str) -> subprocess.Popen:
        return subprocess.Popen([sys.executable, "-m", "quadlink.cli", "offboard", "--url",
                                 f"udpin:127.0.0.1:{self.offboard_port}", *args], cwd=REPO,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def rig(sitl_args: list[str], proxy_args: list[str]) -> Iterator[Rig]:
    offboard_port, listen, gcs_port = free_udp_port(), free_udp_port(), free_udp_port()
    proxy = start_lossy(["--listen", f"127.0.0.1:{listen}", "--to",
                         f"127.0.0.1:{offboard_port}", *proxy_args])  # fmt: skip
    observer = connect(gcs_port)
    sitl = start_sitl(["--api", f"127.0.0.1:{listen}", "--gcs", f"127.0.0.1:{gcs_port}",
                       "--api-local-port", "0", "--gcs-local-port", "0", "--bind", "127.0.0.1",
                       *sitl_args])  # fmt: skip
    try:
        yield Rig(sitl, proxy, offboard_port, observer)
    finally:
        sitl.stop()
        proxy.stop()
        observer.close()  # type: ignore[attr-defined]


@pytest.fixture
def lossy10() -> Iterator[Rig]:
    yield from rig(["--speedup", "2"], ["--drop", "0.1", "--seed", "3"])


@pytest.fixture
def clean() -> Iterator[Rig]:
    yield from rig(["--speedup", "2"], [])


def _finish(proc: subprocess.Popen, timeout_s: float) -> tuple[int, dict, str]:  # type: ignore[type-arg]
    try:
        out, err = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        raise AssertionError(f"offboard did not finish: {err}") from None
    return proc.returncode, (json.loads(out) if out.strip().startswith("{") else {}), err


def test_hover_flies_through_a_real_proxy_at_10_percent_loss(lossy10: Rig) -> None:
    """What only processes show: the real proxy loses a tenth both ways and the program
    still flies and hands back. The band itself is judged on simulated time in
    tests/unit/test_offboard_link_faults.py (here a stalled host would move it)."""
    proc = lossy10.offboard("--scenario", "hover", "--duration", "20", "--json")
    code, flight, err = _finish(proc, 120)
    assert code == 0, err
    stats = lossy10.proxy.stats()
    assert 0.08 < stats["fwd_dropped"] / stats["fwd_rx"] < 0.12, stats  # the loss was real
    assert 0.08 < stats["back_dropped"] / stats["back_rx"] < 0.12, stats
    assert flight["final"]["z_m"] == pytest.approx(2.5, abs=0.5), flight["final"]
    assert flight["handback"] == "AUTO.LOITER" and "Traceback" not in err


def test_a_link_that_never_returns_is_given_up_after_the_recovery_window(clean: Rig) -> None:
    proc = clean.offboard("--scenario", "hover", "--duration", "60", "--recover", "2")
    try:
        try:
            watch_mode(clean.observer, 60.0, lambda m: m == "OFFBOARD")
            wait_for(clean.observer, "LOCAL_POSITION_NED", 30.0,
                     lambda m: m.z < -2.0)  # type: ignore[arg-type]  # fmt: skip
        except AssertionError as exc:
            proc.kill()
            raise AssertionError(f"{exc}; offboard said: {proc.communicate()[1]}") from None
        clean.proxy.outage(True)
        code, _, err = _finish(proc, 60)
    finally:
        proc.kill()
        proc.wait()
    assert code == 1 and "Traceback" not in err
    assert "quadlink offboard: link lost for 2 s: giving up" in err, err
    mode, _ = watch_mode(clean.observer, 5.0, lambda m: m != "OFFBOARD")
    assert mode == "AUTO.LOITER", "the vehicle's own failsafe has it"
