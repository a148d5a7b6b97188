"""``quadlink gcs --serve``: the GCS in a real headless Chromium, against a real SITL.

The chain under test is the user's: ``quadlink sitl`` → UDP → a ``quadlink gcs`` session
started by the textual-serve server for the browser → websocket → xterm.js in Chromium.
What the page received over its websocket (read through the DevTools protocol's Network
events, i.e. what the terminal in the page was given to draw) must carry the vehicle's
own mode and arming state, and a key typed in the page must reach the app (``6``: the
fleet table's header comes back); the screenshot is kept (docs/testing.md says where).
"""

from __future__ import annotations

import asyncio
import os
import signal
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from browser import headless_chromium, open_page, terminal_text
from sitl_harness import SitlProcess, free_udp_port, start_sitl

from quadlink.io.process import Child


@pytest.fixture
def sitl_port() -> Iterator[tuple[SitlProcess, int]]:
    port = free_udp_port()
    sitl = start_sitl(["--gcs", f"127.0.0.1:{port}", "--api", "none", "--gcs-local-port", "0",
                       "--bind", "127.0.0.1"])  # fmt: skip
    try:
        yield sitl, port
    finally:
        sitl.stop()


@pytest.fixture
def artifacts(tmp_path: Path) -> Path:
    """Where the screenshot goes: $QUADLINK_ARTIFACTS if set (CI keeps it), else tmp_path."""
    where = Path(os.environ.get("QUADLINK_ARTIFACTS") or tmp_path)
    where.mkdir(parents=True, exist_ok=True)
    return where


def _pixels_drawn(png: Path) -> float:
    """Share of the screenshot's pixels that differ from its most common colour."""
    import matplotlib.image
    import numpy as np

    image = matplotlib.image.imread(png)[..., :3]
    flat = (image.reshape(-1, 3) * 255).astype(np.uint8)
    colours, counts = np.unique(flat, axis=0, return_counts=True)
    return 1.0 - counts.max() / counts.sum()


def test_served_gcs_renders_the_vehicle_in_headless_chromium(
    sitl_port: tuple[SitlProcess, int], artifacts: Path
) -> None:
    sitl, udp_port = sitl_port
    server = Child.start("gcs-serve", ["gcs", "--serve", "127.0.0.1:0",
                                       "--url", f"udpin:127.0.0.1:{udp_port}"])  # fmt: skip
    try:
        ready = server.wait_ready(60)
        url = ready.split("url=")[1].split()[0]
        assert url.startswith("http://127.0.0.1:")
        with headless_chromium() as endpoint:
            text, shot = asyncio.run(_load(endpoint, url, artifacts / "gcs-serve.png"))
            print(f"\nscreenshot of the served GCS: {shot}")
            for label in ("quadlink gcs", "POSCTL", "DISARMED", "[1]", "Attitude"):
                assert label in text, f"{label!r} not drawn in the browser's terminal"
            assert _pixels_drawn(shot) > 0.05, "the screenshot is blank"
            # the browser's session is one `quadlink gcs` process; a server killed outright
            # (no handler runs) takes it along: the kernel's parent-death signal
            (session,) = _children(server.proc.pid)
            os.kill(server.proc.pid, signal.SIGKILL)
            server.proc.wait(10)
            deadline = time.monotonic() + 30
            while Path(f"/proc/{session}").exists() and _state(session) != "Z":
                assert time.monotonic() < deadline, "the session outlived its server"
                time.sleep(0.05)
    finally:
        server.stop()
        try:  # a failed run leaves nothing behind: the session shares the server's group
            os.killpg(server.proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def _children(pid: int) -> list[int]:
    return [int(c) for task in Path(f"/proc/{pid}/task").iterdir()
            for c in (task / "children").read_text().split()]  # fmt: skip


def _state(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, IndexError):
        return "gone"


async def _load(endpoint: str, url: str, shot: Path) -> tuple[str, Path]:
    session, page = await open_page(endpoint)
    try:
        await page.call("Page.navigate", url=url)
        # the vehicle's mode arrives with its first heartbeat (1 Hz) after the app starts;
        # the wait is for a stuck run only (a busy host makes the session start slowly)
        deadline = time.monotonic() + 60
        while True:
            text = terminal_text(page.websocket_bytes())
            if "POSCTL" in text and "DISARMED" in text:
                break
            assert time.monotonic() < deadline, f"no vehicle drawn; page got {text[-300:]!r}"
            await asyncio.sleep(0.2)
        assert "-first-byte" in await page.evaluate("document.body.className")
        # xterm.js draws on its next animation frame: one round trip of the page's own
        # rendering before the picture (requestAnimationFrame twice)
        await page.evaluate("new Promise(r => requestAnimationFrame(() => "
                            "requestAnimationFrame(() => r(1))))")  # fmt: skip
        shot = await page.screenshot(shot)
        # a key typed in the page reaches the app: 6 shows the fleet table
        seen = len(page.websocket_bytes())
        await page.evaluate("document.querySelector('.xterm-helper-textarea').focus(), 1")
        await page.call("Input.insertText", text="6")
        while "warnings" not in terminal_text(page.websocket_bytes()[seen:]):
            assert time.monotonic() < deadline + 30, "the key never reached the app"
            await asyncio.sleep(0.2)
        return text, shot
    finally:
        await page.close()
        await session.close()
