"""Every command shown in README.md and docs/*.md (fenced ``sh`` blocks) is checked here.

``quadlink`` commands: the subcommand exists, ``--help`` exits 0, and every ``--option``
shown is one its parser accepts (their behaviour runs in the programs' own tests; the
table in docs/quickstart.md says which). Scripts: exist, executable, ``bash -n`` clean.
Anything else must be a known tool, so no new kind of command slips in unchecked.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from functools import cache
from pathlib import Path

import pytest

from quadlink.cli import SUBCOMMANDS

REPO = Path(__file__).resolve().parents[2]
DOCS = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
#: Commands the docs may show that are not quadlink's: run (or not) elsewhere.
KNOWN_TOOLS = {"mavproxy.py", "ip", ".", "source", "export", "cd", "pip", "python", "python3",
               "dask"}
FENCE = re.compile(r"^```(sh|bash|shell)\n(.*?)^```", re.S | re.M)


def doc_commands() -> list[tuple[str, list[str]]]:
    """(where, argv) of every command line in a fenced sh block, comments and & dropped;
    ``ip netns exec NS cmd`` and ``a && b`` yield each command."""
    out: list[tuple[str, list[str]]] = []
    for doc in DOCS:
        text = doc.read_text()
        for block in FENCE.finditer(text):
            first_line = text[: block.start()].count("\n") + 2
            for i, line in enumerate(block.group(2).splitlines()):
                words = shlex.split(line, comments=True)
                where = f"{doc.name}:{first_line + i}"
                command: list[str] = []
                for word in [*words, "&&"]:
                    if word in ("&&", "&", ";", "|"):
                        if command:
                            if command[:3] == ["ip", "netns", "exec"] and len(command) > 4:
                                out.append((where, command[:4]))
                                command = command[4:]
                            out.append((where, command))
                        command = []
                    else:
                        command.append(word)
    return out


@cache
def help_text(sub: str) -> str:
    proc = subprocess.run([sys.executable, "-m", "quadlink.cli", sub, "--help"], cwd=REPO,
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert proc.returncode == 0, f"quadlink {sub} --help: {proc.stderr}"
    return proc.stdout


COMMANDS = doc_commands()


def test_the_docs_show_the_commands_we_expect() -> None:
    """The extraction itself: if it found nothing, every check below would pass vacuously."""
    shown = {argv[1] for _, argv in COMMANDS if argv[0] == "quadlink" and len(argv) > 1}
    assert {"sitl", "gcs", "offboard", "bridge", "demo", "plot", "replay"} <= shown, shown
    assert any(argv[0] == "./scripts/demo.sh" for _, argv in COMMANDS)


@pytest.mark.parametrize(("where", "argv"), COMMANDS, ids=[w for w, _ in COMMANDS])
def test_doc_command(where: str, argv: list[str]) -> None:
    name = argv[0]
    if name == "quadlink":
        sub = argv[1]
        assert sub in SUBCOMMANDS, f"{where}: no subcommand {sub!r}"
        text = help_text(sub)
        for word in argv[2:]:
            if word.startswith("--"):
                option = word.split("=", 1)[0]
                assert re.search(rf"(^|[\s,\[]){re.escape(option)}\b", text), \
                    f"{where}: quadlink {sub} has no {option}"  # fmt: skip
    elif name.startswith("./scripts/"):
        script = REPO / name
        assert script.is_file() and os.access(script, os.X_OK), f"{where}: {name}"
        subprocess.run(["bash", "-n", str(script)], check=True, timeout=30)
    else:
        assert name in KNOWN_TOOLS, f"{where}: unknown command {name!r} (add a test, or the tool)"
