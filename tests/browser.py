"""A real headless Chromium (Debian's package) driven over the DevTools protocol.

No Playwright: the protocol is JSON over one websocket, and aiohttp (textual-serve's own
dependency) speaks websockets. Chromium is a child that dies with the test (its own
process group, the kernel's parent-death signal), found by its "DevTools listening" line.

Chromium missing: the test is skipped with the reason on a user's machine, and FAILS
under CI (``CI=true``), where ``.ci/run`` installs it.
"""

from __future__ import annotations

import asyncio
import base64
import itertools
import json
import os
import re
import shutil
import signal
import subprocess
import tempfile
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest

from quadlink.io.process import die_with_parent

#: Debian's flags for a quiet, local-only headless run: no GPU, no sandbox (root in CI),
#: no QUIC, no first-run, background, component-update or sync traffic, and no name
#: lookups but loopback (the page asks Google for a font; nothing leaves this machine).
CHROMIUM_FLAGS = (
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--host-resolver-rules=MAP * ~NOTFOUND , EXCLUDE 127.0.0.1",
)  # fmt: skip


def chromium_or_skip() -> str:
    """The Chromium binary; skip (fail under CI=true) when it is not installed."""
    found = shutil.which("chromium") or shutil.which("chromium-browser")
    if found:
        return found
    why = "Chromium is not installed (Debian: apt-get install chromium)"
    if os.environ.get("CI") == "true":
        pytest.fail(f"{why}; .ci/run installs it, so CI must have it")
    pytest.skip(why)


class Page:
    """One page target: send a DevTools command, collect events."""

    def __init__(self, ws: Any) -> None:
        self.ws = ws
        self._ids = itertools.count(1)
        self._replies: dict[int, asyncio.Future[dict[str, Any]]] = {}
        self.events: list[dict[str, Any]] = []
        self._task = asyncio.create_task(self._read())

    async def _read(self) -> None:
        async for message in self.ws:
            data = json.loads(message.data)
            if "id" in data and data["id"] in self._replies:
                self._replies.pop(data["id"]).set_result(data)
            elif "method" in data:
                self.events.append(data)

    async def call(self, method: str, timeout_s: float = 30.0, **params: Any) -> dict[str, Any]:
        msg_id = next(self._ids)
        reply: asyncio.Future[dict[str, Any]] = asyncio.get_running_loop().create_future()
        self._replies[msg_id] = reply
        await self.ws.send_str(json.dumps({"id": msg_id, "method": method, "params": params}))
        data = await asyncio.wait_for(reply, timeout_s)
        if "error" in data:
            raise RuntimeError(f"{method}: {data['error']}")
        return dict(data.get("result", {}))

    async def evaluate(self, expression: str) -> Any:
        result = await self.call("Runtime.evaluate", expression=expression, returnByValue=True,
                                awaitPromise=True)
        return result["result"].get("value")

    def websocket_bytes(self) -> bytes:
        """Every binary websocket frame the page received, in order (the terminal stream)."""
        out = bytearray()
        for event in self.events:
            if event["method"] == "Network.webSocketFrameReceived":
                response = event["params"]["response"]
                if response.get("opcode") == 2:
                    out += base64.b64decode(response["payloadData"])
        return bytes(out)

    async def screenshot(self, path: Path) -> Path:
        shot = await self.call("Page.captureScreenshot", format="png")
        path.write_bytes(base64.b64decode(shot["data"]))
        return path

    async def close(self) -> None:
        self._task.cancel()
        await self.ws.close()


#: CSI and OSC escape sequences, and the other two-byte escapes, of a terminal stream.
_ESCAPES = re.compile(r"\x1b\[[0-?]*[ -/]*[@-~]|\x1b\][^\x07\x1b]*(?:\x07|\x1b\\)|\x1b[@-Z\\-_]")


def terminal_text(stream: bytes) -> str:
    """The printable text of a terminal byte stream (escape sequences removed)."""
    return _ESCAPES.sub("", stream.decode("utf-8", "replace"))


@contextmanager
def headless_chromium(profile_dir: Path | None = None, size: tuple[int, int] = (1280, 800),
                      timeout_s: float = 60.0) -> Iterator[str]:  # fmt: skip
    """Start Chromium with DevTools on a free loopback port; yields its HTTP endpoint."""
    binary = chromium_or_skip()
    with tempfile.TemporaryDirectory(prefix="quadlink-chromium-") as tmp:
        profile = profile_dir or Path(tmp)
        proc = subprocess.Popen(
            [binary, *CHROMIUM_FLAGS, f"--user-data-dir={profile}",
             f"--window-size={size[0]},{size[1]}", "--remote-debugging-address=127.0.0.1",
             "--remote-debugging-port=0", "about:blank"],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
            text=True, start_new_session=True, preexec_fn=die_with_parent,
        )  # fmt: skip
        try:
            assert proc.stderr is not None
            deadline = time.monotonic() + timeout_s
            endpoint = None
            seen: list[str] = []
            while endpoint is None and time.monotonic() < deadline:
                line = proc.stderr.readline()
                if not line:
                    break
                seen.append(line)
                found = re.search(r"DevTools listening on ws://([\d.]+:\d+)/", line)
                if found:
                    endpoint = f"http://{found[1]}"
            if endpoint is None:
                raise RuntimeError(f"chromium did not start: {''.join(seen[-5:])}")
            # keep reading stderr so a chatty Chromium never blocks on a full pipe
            threading.Thread(target=proc.stderr.read, daemon=True).start()
            yield endpoint
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGTERM)
                try:
                    proc.wait(10)
                except subprocess.TimeoutExpired:
                    os.killpg(proc.pid, signal.SIGKILL)
                    proc.wait()


async def open_page(endpoint: str) -> tuple[Any, Page]:
    """The first page target of the browser at ``endpoint``, with Page and Network on."""
    import aiohttp

    session = aiohttp.ClientSession()
    async with session.get(f"{endpoint}/json/list") as reply:
        targets = await reply.json()
    url = next(t["webSocketDebuggerUrl"] for t in targets if t["type"] == "page")
    page = Page(await session.ws_connect(url, max_msg_size=0))
    await page.call("Page.enable")
    await page.call("Network.enable")
    return session, page
