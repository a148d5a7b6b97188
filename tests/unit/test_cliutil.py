"""The one CLI runner: exit statuses from exception types, one line on stderr.

Expected statuses are the project's rules (a usage error is 2, --help 0) and the shell's
(Ctrl-C is 128 + SIGINT = 130), not values read from the module.
"""

from __future__ import annotations

import asyncio
import signal

import pytest

from quadlink.cliutil import ArgumentParser, CliError, InputError, UsageError, run_main


class _LinkTrouble(Exception):
    pass


class _BadAddress(_LinkTrouble):
    pass


def _parse(argv: list[str]) -> int:
    p = ArgumentParser(prog="quadlink demo-test")
    p.add_argument("--rate", type=float, required=True)
    args = p.parse_args(argv)
    if args.rate <= 0:
        raise UsageError("--rate must be > 0")
    return 0


def _one_line(err: str) -> str:
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err


def test_usage_errors_from_the_parser_and_the_program_are_one_line_and_exit_2(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert run_main("quadlink demo-test", lambda: _parse(["--rate", "x"])) == 2
    err = _one_line(capsys.readouterr().err)
    assert err.startswith("quadlink demo-test: error: ") and "--rate" in err
    assert run_main("quadlink demo-test", lambda: _parse(["--rate", "-1"])) == 2
    assert "--rate must be > 0" in _one_line(capsys.readouterr().err)


def test_help_exits_0_and_a_good_run_returns_its_status(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert run_main("quadlink demo-test", lambda: _parse(["--help"])) == 0
    assert "--rate" in capsys.readouterr().out
    assert run_main("quadlink demo-test", lambda: _parse(["--rate", "2"])) == 0
    assert run_main("p", lambda: 3) == 3


def test_exit_status_comes_from_the_exception_type_not_its_text(
    capsys: pytest.CaptureFixture[str],
) -> None:
    def fail(exc: Exception) -> int:
        raise exc

    statuses = {_LinkTrouble: 1, _BadAddress: 2}
    # the same words, different types: the type decides
    assert run_main("p", lambda: fail(_LinkTrouble("bad address")), exit_statuses=statuses) == 1
    assert run_main("p", lambda: fail(_BadAddress("bad address")), exit_statuses=statuses) == 2
    assert capsys.readouterr().err.splitlines() == ["p: bad address", "p: bad address"]
    assert run_main("p", lambda: fail(CliError("no heartbeat"))) == 1
    assert run_main("p", lambda: fail(InputError("cannot write x"))) == 2
    assert capsys.readouterr().err.splitlines() == ["p: no heartbeat", "p: cannot write x"]


def test_an_unmapped_exception_is_a_bug_and_keeps_its_traceback() -> None:
    def broken() -> int:
        raise ZeroDivisionError("bug")

    with pytest.raises(ZeroDivisionError):
        run_main("p", broken, exit_statuses={_LinkTrouble: 1})


def test_async_mains_run_in_asyncio_and_ctrl_c_is_130_unless_told() -> None:
    async def serve() -> int:
        await asyncio.sleep(0)
        return 5

    async def interrupted() -> int:
        raise KeyboardInterrupt

    assert run_main("p", serve) == 5
    assert run_main("p", interrupted) == 128 + signal.SIGINT
    assert run_main("p", interrupted, interrupted=0) == 0
