"""Child ``quadlink`` processes for the programs that orchestrate others (demo, soak, bench).

Every quadlink server prints one ``READY ...`` line once its sockets are bound and one
``STOPPED ...`` line with its counters on exit; a parent waits on the line, never on a
sleep, reads both pipes to the end in threads (a full pipe would block the child), and
stops the child's whole process group, so nothing outlives the parent.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

#: prctl(2) option: the signal a process gets when its parent dies (<linux/prctl.h>).
_PR_SET_PDEATHSIG = 1


def die_with_parent() -> None:
    """``preexec_fn`` for a child that must not outlive its parent, however the parent
    goes (SIGKILL and SIGHUP included, which no ``finally`` sees): the kernel sends it
    SIGTERM when the parent exits (Linux prctl PR_SET_PDEATHSIG). Elsewhere a no-op:
    the process-group stop in ``Child.stop`` still covers an orderly exit."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    if os.getppid() == 1:  # the parent died before prctl took effect
        os.kill(os.getpid(), signal.SIGTERM)


class ChildError(Exception):
    """A child that did not start or did not say what was expected; str() is one line."""


def free_udp_port() -> int:
    """A loopback UDP port nobody is bound to right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def counts(line: str) -> dict[str, float]:
    """The ``key=number`` pairs of a READY/STOPPED line."""
    return {k: float(v) for k, v in re.findall(r"(\w+)=(-?[\d.]+)(?:\s|$)", line)}


@dataclass
class Child:
    """One child process in its own process group, its output collected line by line."""

    name: str
    proc: subprocess.Popen[str]
    stdout: list[str] = field(default_factory=list)
    stderr: list[str] = field(default_factory=list)
    threads: list[threading.Thread] = field(default_factory=list)
    _changed: threading.Condition = field(default_factory=threading.Condition)

    @classmethod
    def start(
        cls,
        name: str,
        args: Sequence[str],
        on_line: Callable[[str], None] | None = None,
        *,
        module: str = "quadlink.cli",
        stdin: bool = False,
    ) -> Child:
        """``python -m MODULE ARGS``; ``on_line`` gets each stderr line as it comes."""
        proc = subprocess.Popen(
            [sys.executable, "-m", module, *args],
            stdin=subprocess.PIPE if stdin else subprocess.DEVNULL,
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
            env=dict(os.environ, PYTHONUNBUFFERED="1"), preexec_fn=die_with_parent,
        )  # fmt: skip
        child = cls(name, proc)
        child._drain("stdout", None)
        child._drain("stderr", on_line)
        return child

    def _drain(self, stream: str, on_line: Callable[[str], None] | None) -> None:
        pipe, sink = getattr(self.proc, stream), getattr(self, stream)

        def run() -> None:
            for line in pipe:
                with self._changed:
                    sink.append(line)
                    self._changed.notify_all()
                if on_line is not None:
                    on_line(line.rstrip())
            with self._changed:  # end of file: wake a waiter to look at the exit
                self._changed.notify_all()

        thread = threading.Thread(target=run, name=f"{self.name}-{stream}", daemon=True)
        thread.start()
        self.threads.append(thread)

    def wait_line(self, prefix: str, timeout_s: float) -> str:
        """The first stdout line starting with ``prefix`` (stripped); ``ChildError`` with the
        child's last stderr line if it exits or ``timeout_s`` passes first."""
        deadline = time.monotonic() + timeout_s
        with self._changed:
            while True:
                for line in self.stdout:
                    if line.startswith(prefix):
                        return line.strip()
                left = deadline - time.monotonic()
                stdout_done = not self.threads[0].is_alive()
                if left <= 0 or stdout_done:
                    break
                self._changed.wait(min(left, 0.5))
        err = "".join(self.stderr).strip().splitlines()
        said = err[-1] if err else f"no {prefix.strip()} line"
        raise ChildError(f"{self.name} did not start: {said}")

    def wait_ready(self, timeout_s: float) -> str:
        return self.wait_line("READY ", timeout_s)

    def send_line(self, text: str) -> None:
        """A line on the child's stdin (started with ``stdin=True``)."""
        assert self.proc.stdin is not None
        self.proc.stdin.write(text + "\n")
        self.proc.stdin.flush()

    def stop(self, timeout_s: float = 10.0) -> None:
        """SIGTERM the whole group, SIGKILL if it lingers; idempotent."""
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
            try:
                self.proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()
        for thread in self.threads:
            thread.join(timeout=2.0)
        if self.proc.stdin is not None:
            self.proc.stdin.close()
