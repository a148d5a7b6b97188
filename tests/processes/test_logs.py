"""Logs: the recorder's clocks, plot + CSV, and replay timing over loopback."""

from __future__ import annotations

import csv
import json
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

from quadlink.logs.recorder import Recorder, RecorderConfig
from quadlink.logs.replay import ReplayConfig, Replayer
from quadlink.logs.tlogfile import TlogError, read_tlog
from quadlink.mavlink.tlog import TlogWriter

REPO = Path(__file__).resolve().parents[2]
T0 = 1_700_000_000.0


def _vehicle_codec() -> mavlink2.MAVLink:
    return mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)


def _flight_tlog(path: Path, seconds: float = 2.0, rate_hz: float = 50.0) -> int:
    """A synthetic vehicle log with every message the plots use; returns its frame count."""
    mav, writer = _vehicle_codec(), TlogWriter(path)
    n = int(seconds * rate_hz)
    for i in range(n):
        ms = int(i * 1000 / rate_hz)
        z = -1.0 - i / n
        msgs = [
            mav.heartbeat_encode(2, 12, 0, 6 << 16, 4),
            mav.attitude_encode(ms, 0.01 * i, -0.02, 0.5, 0, 0, 0),
            mav.local_position_ned_encode(ms, 0.1, 0.2, z, 0, 0, 0),
            mav.attitude_target_encode(ms, 7, [1.0, 0.0, 0.0, 0.0], 0, 0, 0, 0.4),
            mav.servo_output_raw_encode(ms * 1000, 0, 1500, 1510, 1520, 1530, 0, 0, 0, 0),
        ]
        for msg in msgs:
            msg.pack(mav)
            writer.write(msg, T0 + ms / 1e3)
    writer.close()
    return 5 * n


def _run(*args: str, timeout: float = 60) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "quadlink.cli", *args], cwd=REPO,
                          capture_output=True, text=True, timeout=timeout)  # fmt: skip


def test_recorder_vehicle_clock_follows_time_boot_ms(tmp_path: Path) -> None:
    path = tmp_path / "r.tlog"
    rec = Recorder(RecorderConfig(path, clock="vehicle"))
    rec.start()
    mav = _vehicle_codec()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for ms in (0, 4, 8, 1000, 5000):
            s.sendto(mav.attitude_encode(ms, 0, 0, 0, 0, 0, 0).pack(mav), ("127.0.0.1", rec.port))
        s.sendto(mav.heartbeat_encode(2, 12, 0, 0, 0).pack(mav), ("127.0.0.1", rec.port))
    rec.stop()  # drains what is already queued
    records = read_tlog(path)
    stamps = [r.stamp_s - records[0].stamp_s for r in records]
    assert [r.msg.get_type() for r in records] == ["ATTITUDE"] * 5 + ["HEARTBEAT"]
    # Vehicle clock: spaced as the vehicle's time, not as the (instant) arrival; a message
    # without a time takes the latest.
    assert stamps == pytest.approx([0, 0.004, 0.008, 1.0, 5.0, 5.0], abs=2e-6)


def test_plot_and_csv(tmp_path: Path) -> None:
    log = tmp_path / "f.tlog"
    frames = _flight_tlog(log)
    out, table = tmp_path / "png", tmp_path / "all.csv"
    proc = _run("plot", str(log), "--out", str(out), "--csv", str(table))
    assert proc.returncode == 0, proc.stderr
    for stem in ("altitude", "position", "attitude", "controls"):
        png = out / f"{stem}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    rows = list(csv.DictReader(table.open()))
    assert len(rows) == frames  # full rate: every message, none thinned
    att = [r for r in rows if r["type"] == "ATTITUDE"]
    assert [json.loads(r["fields"])["roll"] for r in att[:3]] == pytest.approx([0, 0.01, 0.02])
    assert float(att[10]["vehicle_time_s"]) == pytest.approx(0.2)
    assert float(att[10]["stamp_s"]) == pytest.approx(T0 + 0.2)
    servo = next(r for r in rows if r["type"] == "SERVO_OUTPUT_RAW")
    assert json.loads(servo["fields"])["servo3_raw"] == 1520 and servo["sysid"] == "1"


@pytest.mark.parametrize("content", [None, b"", b"not a tlog at all" * 50])
def test_plot_and_replay_bad_file_one_line_exit_2(tmp_path: Path, content: bytes | None) -> None:
    path = tmp_path / "bad.tlog"
    if content is not None:
        path.write_bytes(content)
    for cmd in ("plot", "replay"):
        proc = _run(cmd, str(path))
        assert proc.returncode == 2, proc.stderr
        assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr, proc.stderr
        assert proc.stderr.startswith(f"quadlink {cmd}: ")


def _receive(conn: mavutil.mavfile, n: int, timeout_s: float) -> list[tuple[float, int]]:
    """(arrival monotonic, time_boot_ms) of n ATTITUDE messages."""
    got: list[tuple[float, int]] = []
    deadline = time.monotonic() + timeout_s
    while len(got) < n and time.monotonic() < deadline:
        msg = conn.recv_match(type="ATTITUDE", blocking=True, timeout=0.2)
        if msg is not None:
            got.append((time.monotonic(), msg.time_boot_ms))
    return got


@pytest.mark.xdist_group("wall-clock")  # judges the replay's pace on the wall clock
@pytest.mark.parametrize("speed", [1.0, 4.0])
def test_replay_to_udp_keeps_order_and_timing(tmp_path: Path, speed: float) -> None:
    log = tmp_path / "f.tlog"
    _flight_tlog(log, seconds=2.0, rate_hz=50.0)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    rx = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", dialect="common")
    args = ["replay", str(log), "--udp", f"127.0.0.1:{port}", "--speed", str(speed),
            "--start", "0.5"]  # fmt: skip
    proc = subprocess.Popen([sys.executable, "-m", "quadlink.cli", *args], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        got = _receive(rx, 75, timeout_s=30)
        out, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
        rx.close()
    assert proc.returncode == 0, err
    # --start 0.5: the first ATTITUDE is the one recorded at 0.5 s, then every one in order.
    assert [ms for _, ms in got] == [500 + 20 * i for i in range(75)]
    arrival0, ms0 = got[0]
    for arrival, ms in got:
        expected = (ms - ms0) / 1e3 / speed
        assert abs((arrival - arrival0) - expected) < 0.05, (ms, arrival - arrival0, expected)
    assert "sent 375 frames" in out


def test_replayer_pause_seek_speed() -> None:
    """The position arithmetic, on a clock the test moves."""
    now = [100.0]
    sent: list[bytes] = []
    frames = [(0.1 * i, bytes([i])) for i in range(101)]  # 10 s of log
    r = Replayer(frames, sent.append, ReplayConfig(speed=2.0), clock=lambda: now[0])
    now[0] += 1.0
    assert r.position_s() == pytest.approx(2.0)
    assert r.toggle_pause() is True
    now[0] += 5.0
    assert r.position_s() == pytest.approx(2.0)  # paused: the log stands still
    assert r.seek(3.0) == pytest.approx(5.0)
    r.toggle_pause()
    r.set_speed(0.5)
    now[0] += 2.0
    assert r.position_s() == pytest.approx(6.0)
    assert r.seek(-100.0) == 0.0 and r.seek(100.0) == pytest.approx(10.0)


def test_read_tlog_missing_is_tlog_error(tmp_path: Path) -> None:
    with pytest.raises(TlogError, match="no such file"):
        read_tlog(tmp_path / "nope.tlog")


def test_replay_into_the_gcs_pause_seek_speed_keys(tmp_path: Path) -> None:
    """`quadlink replay --gcs`'s app: the vehicle shows up from the log; keys drive it."""
    import asyncio

    from textual import events

    from gcs.replay import make_replay_app
    from quadlink.logs.replay import load_frames

    log = tmp_path / "f.tlog"
    _flight_tlog(log, seconds=30.0, rate_hz=10.0)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    replayer = Replayer(load_frames(log), lambda f: sender.sendto(f, ("127.0.0.1", port)),
                        ReplayConfig(speed=1.0))  # fmt: skip
    app = make_replay_app(replayer, port)

    async def until(pilot, cond, timeout_s: float, what: str) -> None:  # type: ignore[no-untyped-def]
        deadline = time.monotonic() + timeout_s
        while not cond():
            assert time.monotonic() < deadline, f"timed out waiting for {what}"
            await pilot.pause(0.05)

    async def key(pilot, name: str, char: str | None) -> None:  # type: ignore[no-untyped-def]
        app.post_message(events.Key(name, char))
        await pilot.pause(0.1)

    async def body() -> None:
        async with app.run_test(size=(100, 30)) as pilot:
            await until(pilot, lambda: app.current_vehicle() is not None, 10, "the vehicle")
            await until(pilot, lambda: app.current_vehicle().mode == "OFFBOARD", 5, "its mode")
            await key(pilot, "space", " ")
            assert replayer.paused
            assert "paused" in str(app.main.query_one("#replay-bar").render())
            sent = replayer.sent
            await pilot.pause(0.5)
            assert replayer.sent == sent  # paused: nothing goes out
            before = replayer.position_s()
            await key(pilot, "right", None)
            assert replayer.position_s() == pytest.approx(before + 10.0)
            await key(pilot, "space", " ")
            await key(pilot, "plus", "+")
            assert replayer.speed == 2.0 and not replayer.paused
            await until(pilot, lambda: replayer.sent > sent, 5, "frames again")
            assert "2x" in app.sub_title

    try:
        asyncio.run(body())
    finally:
        replayer.stop()
        sender.close()
