"""``quadlink demo --headless``: the whole system, judged, and nothing left running.

The demo's children inherit the environment, so a marker variable finds every process it
started (even ones in their own sessions) after it has exited.
"""

from __future__ import annotations

import json
import math
import os
import select
import signal
import subprocess
import sys
import time
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest
from tlog_scan import scan

from studies.paper.paper import VARIANTS, run_variant

# Not in the "wall-clock" xdist group: the demo's flights are lockstep (the SITL steps on
# setpoints) and the mission vehicle flies its own mission, so no assertion here depends
# on the host keeping pace; waits are on lines, exits and the process table.

REPO = Path(__file__).resolve().parents[2]


def _marked(marker: str) -> list[int]:
    """Pids of live processes whose environment carries ``marker``."""
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            if marker.encode() in (entry / "environ").read_bytes():
                pids.append(int(entry.name))
        except OSError:
            continue
    return pids


@pytest.fixture
def demo(tmp_path: Path) -> Iterator[tuple[str, Path, list[subprocess.Popen[str]]]]:
    """(marker, out dir, started demos); afterwards kills whatever still carries the marker."""
    marker = f"QUADLINK_DEMO_TEST={uuid.uuid4().hex}"
    started: list[subprocess.Popen[str]] = []
    try:
        yield marker, tmp_path / "demo", started
    finally:
        for proc in started:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
        for pid in _marked(marker):
            os.kill(pid, signal.SIGKILL)


def _start(marker: str, *args: str) -> subprocess.Popen[str]:
    key, value = marker.split("=")
    return subprocess.Popen([sys.executable, "-m", "quadlink.cli", "demo", *args], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ, PYTHONUNBUFFERED="1", **{key: value}))  # fmt: skip


def _until_flying(proc: subprocess.Popen[str]) -> str:
    """The demo's output up to its first offboard flight (its line on stdout).

    Read from the pipe's descriptor, not through the text wrapper: the wrapper reads
    ahead, and a line already in its buffer would wait for the next ``select`` wake-up,
    which can be the end of the flight."""
    assert proc.stdout is not None
    fd = proc.stdout.fileno()
    deadline = time.monotonic() + 90  # a stuck start, not a pace
    seen = b""
    while b"OFFBOARD: flying paper" not in seen:
        left = deadline - time.monotonic()
        assert left > 0, seen.decode(errors="replace")
        ready, _, _ = select.select([fd], [], [], left)
        if ready:
            chunk = os.read(fd, 65536)
            assert chunk, f"demo exited before flying: {seen.decode(errors='replace')}"
            seen += chunk
    return seen.decode(errors="replace")


def test_headless_demo_passes_and_leaves_log_plots_summary(demo) -> None:  # type: ignore[no-untyped-def]
    marker, out, started = demo
    proc = _start(marker, "--headless", "--out", str(out))
    started.append(proc)
    stdout, stderr = proc.communicate(timeout=280)  # a stuck run, not a pace
    assert proc.returncode == 0, stdout + stderr
    assert _marked(marker) == []  # the SITL and both flights are gone
    assert "demo PASSED" in stdout and f"folder: {out}" in stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ok"] and not summary["errors"]
    assert 128.7 <= summary["flights"]["paper"]["settle_2pct_s"]["z"] <= 157.3
    # The demo's paper flight is `quadlink offboard --scenario paper` against `quadlink sitl
    # --lockstep --initial paper`: over MAVLink it matches the in-process run of the same
    # reading and vehicle model, the z loop at 250 Hz instead of 1 kHz (docs/offboard.md).
    paper = summary["flights"]["paper"]
    in_process = run_variant(VARIANTS["paper-realizable"]).metrics
    assert paper["settle_2pct_s"]["z"] == pytest.approx(in_process["settle_2pct_s"]["z"], rel=0.02)
    for angle in ("phi", "theta", "psi"):
        assert paper["settle_2pct_s"][angle] < 2.0
    assert paper["peak_abs"]["U1"] < 12.0
    assert paper["handback"] == "AUTO.LAND"
    assert paper["final"]["z_m"] < 0.01
    assert summary["hold"]["altitude_m"] <= 0.05
    for stem in ("altitude", "attitude", "controls"):
        assert (out / f"{stem}.png").stat().st_size > 10_000
    flight = scan(out / "flight.tlog")  # decodes what is read, not the 80 000 records
    assert {"HEARTBEAT", "ATTITUDE", "LOCAL_POSITION_NED", "ATTITUDE_TARGET",
            "SERVO_OUTPUT_RAW"} <= flight.kinds  # fmt: skip
    # Vehicle clock: the log spans the flights' simulated time (150 s + ~50 s), not the
    # ~25 s of wall time a lockstep run takes.
    span = flight.last_s - flight.first_s
    assert 180 < span < 260, span
    # The mission flight: a second vehicle flew the 10 m square in AUTO.MISSION; its
    # track came within 1 m of each corner (north, east) = (10, 0), (10, 10), (0, 10).
    positions = scan(out / "mission.tlog", ["LOCAL_POSITION_NED"]).messages["LOCAL_POSITION_NED"]
    track = [(m.x, m.y) for m in positions if m.get_srcSystem() == 2]
    for corner in ((10.0, 0.0), (10.0, 10.0), (0.0, 10.0)):
        assert min(math.dist(p, corner) for p in track) < 1.0, corner
    assert max(-m.z for m in positions) > 4.5  # 5 m up
    assert (out / "mission_track.png").stat().st_size > 10_000


def test_ctrl_c_stops_everything(demo) -> None:  # type: ignore[no-untyped-def]
    marker, out, started = demo
    proc = _start(marker, "--headless", "--out", str(out))
    started.append(proc)
    _until_flying(proc)
    assert len(_marked(marker)) >= 3  # the demo, the SITL, the offboard flight
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=30)
    assert proc.returncode == 130, stderr
    assert "interrupted; everything stopped" in stderr
    assert _marked(marker) == []


@pytest.mark.parametrize("sig", [signal.SIGHUP, signal.SIGKILL], ids=["hangup", "kill"])
def test_a_demo_that_dies_takes_its_children_with_it(demo, sig: signal.Signals) -> None:  # type: ignore[no-untyped-def]
    """Closing the terminal (SIGHUP) or killing the demo outright (SIGKILL, which no
    ``finally`` sees) leaves no SITL or offboard program holding ports."""
    marker, out, started = demo
    proc = _start(marker, "--headless", "--out", str(out))
    started.append(proc)
    seen = _until_flying(proc)
    assert len(_marked(marker)) >= 3, seen  # the demo, the SITL, the offboard flight
    proc.send_signal(sig)
    proc.communicate(timeout=30)
    deadline = time.monotonic() + 20
    while _marked(marker) and time.monotonic() < deadline:
        time.sleep(0.05)  # polling the kernel's process table: nothing to wait on
    assert _marked(marker) == [], "children outlived the demo"


def test_bad_out_is_one_line_exit_2(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    proc = subprocess.run([sys.executable, "-m", "quadlink.cli", "demo", "--headless", "--out",
                           str(blocker / "sub")], cwd=REPO, capture_output=True, text=True,
                          timeout=60)  # fmt: skip
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and proc.stderr.startswith("quadlink demo: "), proc.stderr


def test_demo_with_gcs_shows_the_flight_and_quit_stops_everything(tmp_path: Path) -> None:
    """The non-headless demo's app (Textual's pilot instead of a terminal): the GCS sees
    the vehicle armed in OFFBOARD and descending; q quits; then every child is gone."""
    import asyncio
    import threading

    from textual import events

    from quadlink.apps.demo import DemoConfig, DemoError, Session, make_demo_app

    lines: list[str] = []
    session = Session(DemoConfig(out_dir=tmp_path / "demo", headless=False), lines.append)
    stopped: list[str] = []

    def fly() -> None:
        try:
            session.fly_all()
        except DemoError as exc:
            stopped.append(str(exc))

    director = threading.Thread(target=fly, daemon=True)

    async def body() -> None:
        app = make_demo_app(session, director)
        async with app.run_test(size=(100, 30)) as pilot:
            deadline = time.monotonic() + 60
            alts: list[float] = []
            while len(alts) < 2 or not alts[-1] < alts[0] - 0.05:
                assert time.monotonic() < deadline, f"GCS never showed the descent: {lines}"
                v = app.current_vehicle()
                if v is not None and v.armed and v.mode == "OFFBOARD":
                    alts.append(v.alt_m)
                await pilot.pause(0.1)
            app.post_message(events.Key("q", "q"))
            await pilot.pause(0.5)
        assert not app.is_running

    try:
        session.start_vehicle()
        asyncio.run(body())
    finally:
        session.stop()
    director.join(timeout=15)
    assert not director.is_alive() and stopped == ["paper flight stopped"]
    assert all(child.proc.poll() is not None for child in session.children)
    assert [c.name for c in session.children] == ["sitl", "paper"]
