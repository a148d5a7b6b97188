"""``quadlink lossy``: a lossy UDP link between two MAVLink components, for fault tests.

Put it where a component sends: ``quadlink sitl --api 127.0.0.1:P`` with
``quadlink lossy --listen 127.0.0.1:P --to 127.0.0.1:14540`` and the offboard program on
14540 sees the vehicle through the faults, both ways. Prints ``READY ...`` once bound and
``STOPPED ...`` with the counts on SIGTERM/Ctrl-C (exit 0). Lines on stdin steer it at
run time: ``outage on``, ``outage off``, ``stats``; each is acknowledged with a line.
Bad input is one line on stderr and exit 2; an address that cannot be bound, exit 1.
"""

from __future__ import annotations

import argparse
import asyncio
import math
import signal
import sys
from collections.abc import Sequence

from quadlink.cliutil import ArgumentParser, CliError, UsageError, run_main
from quadlink.io.faults import LinkFaults
from quadlink.io.udp import Address, parse_host_port


def build_parser() -> argparse.ArgumentParser:
    p = ArgumentParser(prog="quadlink lossy", description=(
        "Lossy UDP proxy between two MAVLink components: drop, duplicate, reorder, delay, "
        "jitter and outages, seeded. See docs/sitl.md 'Link faults'."))  # fmt: skip
    p.add_argument("--listen", required=True, metavar="HOST:PORT",
                   help="where the client (e.g. the SITL's --api remote) sends; port 0: any")
    p.add_argument("--to", required=True, metavar="HOST:PORT",
                   help="where datagrams go on (e.g. the offboard program's udpin port)")
    p.add_argument("--drop", type=float, default=0.0, metavar="P",
                   help="probability a datagram is lost (0..1, default 0)")  # fmt: skip
    p.add_argument("--duplicate", type=float, default=0.0, metavar="P",
                   help="probability a datagram is delivered twice")  # fmt: skip
    p.add_argument("--reorder", type=float, default=0.0, metavar="P",
                   help="probability a datagram is held back --reorder-ms")  # fmt: skip
    p.add_argument("--reorder-ms", type=float, default=20.0, metavar="MS",
                   help="how long a reordered datagram is held back (default 20)")  # fmt: skip
    p.add_argument("--delay-ms", type=float, default=0.0, metavar="MS",
                   help="fixed one-way delay (default 0)")  # fmt: skip
    p.add_argument("--jitter-ms", type=float, default=0.0, metavar="MS",
                   help="extra uniform random delay 0..MS per datagram")  # fmt: skip
    p.add_argument("--outage", action="append", default=[], metavar="START:END",
                   help="total outage from START to END seconds after READY (repeatable)")
    p.add_argument("--direction", choices=("both", "forward", "back"), default="both",
                   help="which way the faults apply: forward (listen -> to), back, or both")
    p.add_argument("--seed", type=int, default=1, help="random seed of the pattern (default 1)")
    return p


def _outage(text: str) -> tuple[float, float]:
    start, sep, end = text.partition(":")
    try:
        window = float(start), float(end)
    except ValueError:
        raise UsageError(f"--outage expects START:END in seconds, got {text!r}") from None
    if not sep or not (math.isfinite(window[1]) and 0.0 <= window[0] < window[1]):
        raise UsageError(f"--outage expects START:END with 0 <= START < END, got {text!r}")
    return window


def parse_args(argv: Sequence[str]) -> tuple[Address, Address, LinkFaults, LinkFaults, int]:
    """(listen, to, forward faults, back faults, seed); UsageError on bad input."""
    args = build_parser().parse_args(list(argv))
    try:
        listen = parse_host_port(args.listen)
        to = parse_host_port(args.to)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if to[1] == 0:
        raise UsageError("--to needs a real port")
    if to[0] == "0.0.0.0":
        to = ("127.0.0.1", to[1])
    for option in ("delay_ms", "jitter_ms", "reorder_ms"):
        value = getattr(args, option)
        if not (math.isfinite(value) and 0.0 <= value <= 3_600_000.0):
            raise UsageError(f"--{option.replace('_', '-')} must be 0..3600000 ms, got {value:g}")
    try:
        faults = LinkFaults(
            drop=args.drop, duplicate=args.duplicate, reorder=args.reorder,
            delay_s=args.delay_ms / 1000.0, jitter_s=args.jitter_ms / 1000.0,
            reorder_hold_s=args.reorder_ms / 1000.0,
            outages=tuple(_outage(t) for t in args.outage),
        )  # fmt: skip
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    perfect = LinkFaults()
    forward = faults if args.direction in ("both", "forward") else perfect
    back = faults if args.direction in ("both", "back") else perfect
    return listen, to, forward, back, args.seed


async def _serve(listen: Address, to: Address, forward: LinkFaults, back: LinkFaults,
                 seed: int) -> int:  # fmt: skip
    from quadlink.io.proxy import LossyProxy

    proxy = LossyProxy(listen, to, forward, back, seed)
    try:
        await proxy.open()
    except OSError as exc:
        raise CliError(f"cannot bind {listen[0]}:{listen[1]}: {exc.strerror or exc}") from None
    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)

    def on_stdin() -> None:
        line = sys.stdin.readline()
        if not line:  # EOF: no more commands (stdin closed or /dev/null); keep running
            loop.remove_reader(sys.stdin.fileno())
            return
        word = line.strip().lower()
        if word in ("outage on", "outage off"):
            proxy.set_outage(word.endswith("on"))
            print(f"OUTAGE {word.split()[1]} t={proxy.now_s():.3f}", flush=True)
        elif word == "stats":
            print(f"STATS t={proxy.now_s():.3f} {proxy.counters_text()}", flush=True)
        elif word:
            print(f"quadlink lossy: unknown command {word!r} (outage on|off, stats)",
                  file=sys.stderr, flush=True)  # fmt: skip

    try:
        loop.add_reader(sys.stdin.fileno(), on_stdin)
    except (OSError, ValueError, NotImplementedError):
        pass  # no usable stdin (a regular file, a closed descriptor): no run-time control
    f = forward if not forward.is_perfect else back
    print(f"READY listen={proxy.listen_port} to={to[0]}:{to[1]} upstream={proxy.upstream_port} "
          f"drop={f.drop:g} duplicate={f.duplicate:g} reorder={f.reorder:g} "
          f"delay_ms={f.delay_s * 1000:g} jitter_ms={f.jitter_s * 1000:g} "
          f"outages={len(f.outages)} seed={seed}", flush=True)  # fmt: skip
    try:
        await stop.wait()
    finally:
        proxy.close()
        print(f"STOPPED t={proxy.now_s():.3f} {proxy.counters_text()}", flush=True)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    # Ctrl-C is how a proxy is meant to stop: exit 0, like SIGTERM.
    return run_main("quadlink lossy", lambda: _serve(*parse_args(args)), interrupted=0)


if __name__ == "__main__":
    raise SystemExit(main())
