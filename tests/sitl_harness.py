"""Start a real ``quadlink sitl`` process on free loopback ports and talk to it.

Shared by the SITL process tests: the vehicle is a child process, found by its READY
line (never by sleeping), and always killed by the fixture that started it.
"""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"  # before pymavlink's mavutil is imported anywhere

import math  # noqa: E402
import re  # noqa: E402
import select  # noqa: E402
import signal  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable, Sequence  # noqa: E402
from dataclasses import dataclass, field  # noqa: E402
from pathlib import Path  # noqa: E402

from pymavlink import mavutil  # noqa: E402

from quadlink.io.process import counts, free_udp_port  # noqa: E402, F401 - re-exported for tests

REPO = Path(__file__).resolve().parent.parent
NAN = math.nan


def terminate(proc: subprocess.Popen, timeout_s: float = 10.0) -> str:
    """SIGTERM a child (SIGKILL if it lingers) and return the rest of its stdout."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        out, _ = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
    return out or ""


def watch_mode(link: mavutil.mavfile, timeout_s: float,
               wanted: Callable[[str], bool]) -> tuple[str, int]:  # fmt: skip
    """Until a vehicle heartbeat's PX4 mode satisfies ``wanted``: (mode, vehicle time ms
    of the last ATTITUDE before it); AssertionError on timeout."""
    from quadlink.mavlink.px4_modes import mode_from_custom_mode

    deadline = time.monotonic() + timeout_s
    last_ms = 0
    while time.monotonic() < deadline:
        msg = link.recv_match(type=["HEARTBEAT", "ATTITUDE"], blocking=True, timeout=0.2)
        if msg is None:
            continue
        if msg.get_type() == "ATTITUDE":
            last_ms = msg.time_boot_ms
        elif msg.get_srcComponent() == 1:
            mode = mode_from_custom_mode(msg.custom_mode)
            if mode is not None and wanted(mode.name):
                return mode.name, last_ms
    raise AssertionError("mode never reached")


@dataclass
class SitlProcess:
    proc: subprocess.Popen
    ready_line: str
    ports: dict[str, int]
    output: list[str] = field(default_factory=list)

    def stop(self, timeout_s: float = 10.0) -> str:
        """SIGTERM, wait, and return everything printed after READY."""
        self.output.append(terminate(self.proc, timeout_s))
        return "".join(self.output)

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.communicate()


def start_sitl(args: Sequence[str], timeout_s: float = 90.0) -> SitlProcess:
    """Run ``python -m quadlink.cli sitl ARGS`` and wait for its READY line."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "quadlink.cli", "sitl", *args],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    deadline = time.monotonic() + timeout_s
    assert proc.stdout is not None
    lines: list[str] = []
    while time.monotonic() < deadline:
        ready, _, _ = select.select([proc.stdout], [], [], 0.5)
        if ready:
            line = proc.stdout.readline()
            if not line:
                break
            lines.append(line)
            if line.startswith("READY "):
                # Links are NAME=PORT or NAME=PORT->REMOTE; other numbers are not ports.
                ports = {}
                for token in line.split():
                    key, _, value = token.partition("=")
                    port = re.fullmatch(r"(\d+)(->\S+)?", value)
                    if port and key not in ("sysid", "physics_hz", "seed"):
                        ports[key] = int(port.group(1))
                return SitlProcess(proc, line.strip(), ports, lines)
        elif proc.poll() is not None:
            break
    proc.kill()
    _, err = proc.communicate()
    raise RuntimeError(f"sitl did not become READY: {''.join(lines)} {err}")


def connect(port: int) -> mavutil.mavfile:
    """A pymavlink GCS (sysid 255) listening where the vehicle sends."""
    return mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255,
                                      source_component=190, dialect="common")  # fmt: skip


def wait_for(
    conn: mavutil.mavfile,
    kind: str | list[str],
    timeout_s: float = 10.0,
    condition: Callable[[object], bool] | None = None,
):  # noqa: ANN201
    """The next message of ``kind`` satisfying ``condition``; AssertionError on timeout."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        msg = conn.recv_match(type=kind, blocking=True, timeout=0.2)
        if msg is not None and (condition is None or condition(msg)):
            return msg
    raise AssertionError(f"no {kind} within {timeout_s} s")


def command(
    conn: mavutil.mavfile,
    cmd: int,
    *params: float,
    timeout_s: float = 5.0,
    target: tuple[int, int] | None = None,
) -> int:
    """COMMAND_LONG (unset params NaN, as MAVSDK sends them); returns the ACK result."""
    p = list(params) + [NAN] * (7 - len(params))
    ts, tc = target or (conn.target_system or 1, 1)
    conn.mav.command_long_send(ts, tc, cmd, 0, *p)
    ack = wait_for(conn, "COMMAND_ACK", timeout_s, lambda m: m.command == cmd)
    return ack.result


@dataclass
class LossyProcess:
    """A ``quadlink lossy`` proxy child; ``outage(True)`` cuts the link at once."""

    proc: subprocess.Popen
    ready_line: str
    listen_port: int

    def _reply(self, line: str, prefix: str, timeout_s: float = 10.0) -> str:
        assert self.proc.stdin is not None and self.proc.stdout is not None
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()
        ready, _, _ = select.select([self.proc.stdout], [], [], timeout_s)
        assert ready, f"lossy did not answer {line!r}"
        reply = self.proc.stdout.readline().strip()
        assert reply.startswith(prefix), reply
        return reply

    def outage(self, on: bool) -> str:
        return self._reply(f"outage {'on' if on else 'off'}", "OUTAGE")

    def stats(self) -> dict[str, int]:
        reply = self._reply("stats", "STATS")
        return {k: int(v) for k, v in re.findall(r"(\w+)=(\d+)(?:\s|$)", reply)}

    def stop(self, timeout_s: float = 10.0) -> str:
        """SIGTERM and return what it printed after READY (the STOPPED line)."""
        return terminate(self.proc, timeout_s)


def start_lossy(args: Sequence[str], timeout_s: float = 30.0) -> LossyProcess:
    """Run ``python -m quadlink.cli lossy ARGS`` and wait for its READY line."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "quadlink.cli", "lossy", *args], cwd=REPO,
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)  # fmt: skip
    assert proc.stdout is not None
    ready, _, _ = select.select([proc.stdout], [], [], timeout_s)
    line = proc.stdout.readline() if ready else ""
    if not line.startswith("READY "):
        proc.kill()
        _, err = proc.communicate()
        raise RuntimeError(f"lossy did not become READY: {line} {err}")
    port = int(re.search(r"listen=(\d+)", line).group(1))  # type: ignore[union-attr]
    return LossyProcess(proc, line.strip(), port)

