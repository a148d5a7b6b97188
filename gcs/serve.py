"""``quadlink gcs --serve [HOST:]PORT``: the same Textual app in a web browser.

textual-serve (Textualize's package) runs one app process per browser session and relays
its terminal over a websocket to xterm.js in the page. Two things are ours on top:

- every app process dies with the server (``die_with_parent``: the kernel's parent-death
  signal), however the server goes, and is started with ``exec`` semantics (no shell);
- the server binds first and prints ``READY gcs-serve url=...`` after, with the real port
  (``PORT`` 0 picks a free one), so a test or a script waits on the line, never a sleep.

There is no authentication in textual-serve: whoever reaches the port flies the vehicle.
Hence 127.0.0.1 by default and the advice in docs/gcs.md (SSH tunnel, reverse proxy).
"""

from __future__ import annotations

import asyncio
import ipaddress
import signal
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from quadlink.cliutil import UsageError
from quadlink.io.process import die_with_parent

#: Default bind address: only this machine (textual-serve has no login of its own).
DEFAULT_HOST = "127.0.0.1"


@dataclass(frozen=True, slots=True)
class ServeAddress:
    host: str
    port: int
    """TCP port; 0: a free one, told on the READY line."""


def parse_serve_address(text: str) -> ServeAddress:
    """``PORT``, ``HOST:PORT`` or ``[V6]:PORT``; UsageError with a one-line reason."""
    host, sep, port_text = text.rpartition(":")
    if not sep:
        host, port_text = DEFAULT_HOST, text
    host = host.strip("[]") or DEFAULT_HOST
    try:
        port = int(port_text)
    except ValueError:
        raise UsageError(f"--serve wants [HOST:]PORT, got {text!r}") from None
    if not 0 <= port <= 65535:
        raise UsageError(f"--serve port must be 0..65535, got {port}")
    return ServeAddress(host, port)


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def app_argv(argv: Sequence[str]) -> list[str]:
    """The ``quadlink gcs`` arguments of one browser session: ours minus ``--serve`` and
    ``--public-url`` (each session is a plain terminal GCS on textual's web driver)."""
    out: list[str] = []
    skip = False
    for arg in argv:
        if skip:
            skip = False
            continue
        name = arg.split("=", 1)[0]
        if name in ("--serve", "--public-url"):
            skip = "=" not in arg
            continue
        out.append(arg)
    return out


def serve(address: ServeAddress, gcs_argv: Sequence[str], public_url: str | None) -> int:
    """Serve until SIGTERM/SIGINT; each browser session runs ``quadlink gcs GCS_ARGV``."""
    if not is_loopback(address.host):
        print(
            f"quadlink gcs: WARNING serving on {address.host}: textual-serve has no login, "
            "anyone who reaches this port commands the vehicle (docs/gcs.md: use an SSH "
            "tunnel or an authenticating reverse proxy)",
            file=sys.stderr,
        )
    command = [sys.executable, "-m", "quadlink.cli", "gcs", *gcs_argv]
    return asyncio.run(_serve(address, command, public_url))


async def _serve(address: ServeAddress, command: list[str], public_url: str | None) -> int:
    from aiohttp import web

    server = _make_server(command, address)
    runner = web.AppRunner(await server._make_app(), handle_signals=False)
    await runner.setup()
    site = web.TCPSite(runner, address.host, address.port)
    try:
        await site.start()
    except OSError as exc:
        await runner.cleanup()
        raise UsageError(f"cannot serve on {address.host}:{address.port}: {exc.strerror}") from None
    port = _bound_port(site, address.port)
    host = f"[{address.host}]" if ":" in address.host else address.host
    server.public_url = public_url.rstrip("/") if public_url else f"http://{host}:{port}"
    print(f"READY gcs-serve url={server.public_url} port={port}", flush=True)
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP):
        loop.add_signal_handler(sig, stop.set)
    try:
        await stop.wait()
    finally:
        await server.stop_sessions()
        await runner.cleanup()
    print(f"STOPPED gcs-serve sessions={server.sessions_started}", flush=True)
    return 0


def _bound_port(site: Any, asked: int) -> int:
    server = site._server  # aiohttp keeps the asyncio Server here; its sockets tell port 0's
    sockets = getattr(server, "sockets", None) or ()
    return int(sockets[0].getsockname()[1]) if sockets else asked


def _make_server(command: list[str], address: ServeAddress) -> Any:
    """A textual-serve Server whose sessions are our ``_Session`` (no shell, die with us)."""
    from aiohttp import web
    from textual_serve.app_service import AppService
    from textual_serve.server import Server, to_int

    class _Session(AppService):
        """One app process, ``exec``'d directly and killed by the kernel if we die."""

        async def _open_app_process(self, width: int = 80, height: int = 24) -> Any:
            env = self._build_environment(width=width, height=height)
            env["PYTHONUNBUFFERED"] = "1"
            self._process = process = await asyncio.create_subprocess_exec(
                *command, stdin=asyncio.subprocess.PIPE, stdout=asyncio.subprocess.PIPE,
                stderr=asyncio.subprocess.PIPE, env=env, preexec_fn=die_with_parent,
            )  # fmt: skip
            assert process.stdin is not None
            self._stdin = process.stdin
            return process

    class _Server(Server):
        def __init__(self) -> None:
            super().__init__(" ".join(["quadlink", "gcs", *command[4:]]), address.host,
                             address.port, title="quadlink gcs")  # fmt: skip
            self.sessions: set[_Session] = set()
            self.sessions_started = 0

        async def on_startup(self, app: Any) -> None:
            pass  # the READY line says where we are, after the bind (textual-serve: before)

        async def stop_sessions(self) -> None:
            for session in list(self.sessions):
                process = session._process
                if process is not None and process.returncode is None:
                    process.terminate()

        async def handle_websocket(self, request: Any) -> Any:
            """textual-serve's handler with our session class (its own is hard-wired)."""
            websocket = web.WebSocketResponse(heartbeat=15)
            width = to_int(request.query.get("width", "80"), 80)
            height = to_int(request.query.get("height", "24"), 24)
            session: _Session | None = None

            async def close() -> None:
                await websocket.close()

            try:
                await websocket.prepare(request)
                session = _Session(
                    self.command, write_bytes=websocket.send_bytes,
                    write_str=websocket.send_str, close=close,
                    download_manager=self.download_manager, debug=self.debug,
                )  # fmt: skip
                self.sessions.add(session)
                self.sessions_started += 1
                await session.start(width, height)
                try:
                    await self._process_messages(websocket, session)
                finally:
                    await session.stop()
            except asyncio.CancelledError:
                await websocket.close()
            finally:
                if session is not None:
                    self.sessions.discard(session)
                    await session.stop()
            return websocket

    return _Server()
