"""``quadlink offboard`` flying a real ``quadlink sitl`` through ``quadlink lossy``.

The offboard link (the SITL's ``api``) goes through the proxy; the ``gcs`` link goes
straight to a pymavlink observer, which sees what the vehicle did whatever the proxy does.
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
    yield from rig(["--speedup", "4"], ["--drop", "0.1", "--seed", "3"])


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


def test_hover_holds_its_band_at_10_percent_loss(lossy10: Rig) -> None:
    proc = lossy10.offboard("--scenario", "hover", "--duration", "45", "--json")
    code, flight, err = _finish(proc, 120)
    assert code == 0, err
    stats = lossy10.proxy.stats()
    assert 0.08 < stats["fwd_dropped"] / stats["fwd_rx"] < 0.12, stats  # the loss was real
    assert 0.08 < stats["back_dropped"] / stats["back_rx"] < 0.12, stats
    err_m = flight["altitude_error_last_30s_m"]
    print("10 % loss: altitude error last 30 s", err_m, "losses", flight["link"])
    assert err_m["max"] < 0.05, err_m  # the lossless lockstep band: +-5 cm
    assert abs(flight["final"]["phi_rad"]) < 0.02 and abs(flight["final"]["theta_rad"]) < 0.02
    assert flight["link"]["losses"] == [] and flight["handback"] == "AUTO.LOITER"


def test_total_outage_trips_the_failsafe_and_the_program_recovers(clean: Rig) -> None:
    obs = clean.observer
    proc = clean.offboard("--scenario", "hover", "--duration", "40", "--json")
    try:
        watch_mode(obs, 30.0, lambda m: m == "OFFBOARD")
        wait_for(obs, "LOCAL_POSITION_NED", 20.0, lambda m: m.z < -2.3)  # type: ignore[arg-type]
        cut_ms = wait_for(obs, "ATTITUDE", 2.0).time_boot_ms  # type: ignore[arg-type]
        clean.proxy.outage(True)
        mode, at_ms = watch_mode(obs, 10.0, lambda m: m != "OFFBOARD")
        lost_s = (at_ms - cut_ms) / 1000.0
        # COM_OF_LOSS_T (1 s) and the heartbeat that shows it (1 s), simulated time
        assert mode == "AUTO.LOITER" and lost_s < 1.0 + 1.0 + 0.1, (mode, lost_s)
        wait_for(obs, "ATTITUDE", 10.0,
                 lambda m: m.time_boot_ms > at_ms + 3000)  # type: ignore[arg-type]  # fmt: skip
        clean.proxy.outage(False)
        _, back_ms = watch_mode(obs, 20.0, lambda m: m == "OFFBOARD")
        code, flight, err = _finish(proc, 90)
    finally:
        proc.kill()
        proc.wait()
    assert code == 0, err
    print(f"failsafe {lost_s:.2f} s after the cut; OFFBOARD again {back_ms / 1000:.1f} s;", err)
    lines = err.splitlines()
    lost = [line for line in lines if line.startswith("link lost at")]
    assert len(lost) == 1 and "recovering for up to 30 s" in lost[0], err
    assert any(line.startswith("link back at") for line in lines), err
    assert any(line.startswith("vehicle in failsafe (AUTO.LOITER)") for line in lines), err
    assert any(line.startswith("OFFBOARD again at") for line in lines), err
    assert flight["link"]["offboard_reentries"] == 1 and len(flight["link"]["losses"]) == 1
    assert flight["final"]["z_m"] == pytest.approx(2.5, abs=0.05), "the scenario went on"
    assert flight["handback"] == "AUTO.LOITER" and "Traceback" not in err


def test_a_link_that_never_returns_is_given_up_after_the_recovery_window(clean: Rig) -> None:
    proc = clean.offboard("--scenario", "hover", "--duration", "60", "--recover", "2")
    try:
        watch_mode(clean.observer, 30.0, lambda m: m == "OFFBOARD")
        wait_for(clean.observer, "LOCAL_POSITION_NED", 20.0,
                 lambda m: m.z < -2.0)  # type: ignore[arg-type]  # fmt: skip
        clean.proxy.outage(True)
        code, _, err = _finish(proc, 60)
    finally:
        proc.kill()
        proc.wait()
    assert code == 1 and "Traceback" not in err
    assert "quadlink offboard: link lost for 2 s: giving up" in err, err
    mode, _ = watch_mode(clean.observer, 5.0, lambda m: m != "OFFBOARD")
    assert mode == "AUTO.LOITER", "the vehicle's own failsafe has it"


def test_a_pilots_mode_change_still_stops_the_program(clean: Rig) -> None:
    """Recovery is for failsafes after our link was lost, not for a pilot taking over."""
    obs = clean.observer
    proc = clean.offboard("--scenario", "hover", "--duration", "60")
    try:
        watch_mode(obs, 30.0, lambda m: m == "OFFBOARD")
        wait_for(obs, "LOCAL_POSITION_NED", 20.0, lambda m: m.z < -1.0)  # type: ignore[arg-type]
        obs.mav.command_long_send(1, 1, 176, 0, 1, 3, 0, 0, 0, 0, 0)  # type: ignore[attr-defined]  # POSCTL
        code, _, err = _finish(proc, 60)
    finally:
        proc.kill()
        proc.wait()
    assert code == 1 and "vehicle left OFFBOARD" in err and "(now POSCTL" in err, err


@pytest.fixture
def gcs_failsafe() -> Iterator[Rig]:
    yield from rig(["--speedup", "2", "--param", "NAV_DLL_ACT=1", "--param", "COM_DL_LOSS_T=5"],
                   [])  # fmt: skip


def test_someone_elses_failsafe_is_not_overridden(gcs_failsafe: Rig) -> None:
    """A GCS-loss failsafe while our own link is fine is the GCS's: the program stops."""
    obs = gcs_failsafe.observer
    proc = gcs_failsafe.offboard("--scenario", "hover", "--duration", "60")
    try:
        watch_mode(obs, 30.0, lambda m: m == "OFFBOARD")  # (and the observer knows the vehicle)
        obs.mav.heartbeat_send(6, 8, 0, 0, 0)  # type: ignore[attr-defined]  # a GCS, heard once
        code, _, err = _finish(proc, 60)
    finally:
        proc.kill()
        proc.wait()
    assert code == 1 and "(now AUTO.LOITER, armed)" in err, err
    assert "GCS link lost" in err and "switching back" not in err, err
