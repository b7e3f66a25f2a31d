"""The README's command section runs as written, in an empty folder.

The first ``console`` block under "## The command line" is read from
README.md and each ``lumiform …`` line is run with bash in a temporary folder,
in order, with the ``lumiform`` of this environment on PATH. A line may state
its expected status in its comment (``# exit 1: …``); every other line must
exit 0. The second block (your own rig and photos) needs files a fresh machine
does not have and is not run.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

README = Path(__file__).parents[1] / "README.md"


def readme_commands() -> list[tuple[str, int]]:
    text = README.read_text(encoding="utf-8")
    section = text[text.index("## The command line") :]
    block = section[section.index("```console") + len("```console") :]
    block = block[: block.index("```")]
    out = []
    for line in block.splitlines():
        line = line.strip()
        if not line.startswith("lumiform"):
            continue
        command, _, comment = line.partition("  #")
        expected = re.search(r"exit (\d)\b(?!\s*PASS)", comment)
        status = int(expected.group(1)) if expected and comment.strip().startswith("exit") else 0
        out.append((command.strip(), status))
    return out


def test_readme_commands_are_parsed():
    commands = readme_commands()
    assert commands[0] == ("lumiform rig init rig.toml", 0)
    assert ("lumiform run --rig rig.toml --recipe part.toml --count 20", 1) in commands
    assert ("lumiform inspect scan/ --recipe part.toml", 0) in commands
    assert len(commands) >= 20


@pytest.mark.slow
def test_readme_command_section_runs_as_written(tmp_path):
    bindir = Path(sys.executable).parent
    if shutil.which("lumiform", path=str(bindir)) is None:
        pytest.skip(f"no `lumiform` command in {bindir} (install the package: make test)")
    env = {k: v for k, v in os.environ.items() if k != "LUMIFORM_STORE"}
    env["PATH"] = f"{bindir}{os.pathsep}{env.get('PATH', '')}"
    env["COLUMNS"] = "160"
    for command, expected in readme_commands():
        done = subprocess.run(
            ["bash", "-c", command],
            cwd=tmp_path,
            env=env,
            capture_output=True,
            text=True,
            timeout=900,
            check=False,
        )
        assert done.returncode == expected, (
            f"`{command}` exited {done.returncode}, expected {expected}:\n"
            f"{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
        )
    assert (tmp_path / "regions.png").is_file() and (tmp_path / "lumiform-results.db").is_file()
