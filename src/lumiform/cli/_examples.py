"""Examples for the help pages of commands whose module gives none (one per page).

A command module puts its example in its decorator (``epilog=example(...)``);
this table fills the pages of the modules that do not yet, keyed by the
command's path (``"calibrate camera"``). ``tests/test_cli_vocabulary.py``
checks that every help page ends with an example.
"""

from __future__ import annotations

from typing import Any

import typer

from lumiform.cli._vocabulary import example

__all__ = ["EXAMPLES", "add_missing_examples"]

EXAMPLES: dict[str, tuple[str, ...]] = {
    "measure": (
        "lumiform measure result/height.tiff --params iso25178,flatness",
        "lumiform measure result/height.tiff --profile=-30,0,30,0 --profile-csv profile.csv",
    ),
    "convert": (
        "lumiform convert result/height.tiff result/height.x3p   # or .sdf .gwy .csv .stl",
    ),
    "calibrate": (
        "lumiform calibrate camera photos/*.png --board 9x6 --square-mm 25 --out camera.toml",
        "lumiform calibrate procam captures/ --projector 1024x768 --board 9x7 --square-mm 75",
    ),
}


def _name(info: Any) -> str:
    if info.name:
        return str(info.name)
    return typer.main.get_command_name(info.callback.__name__)


def _unset(value: Any) -> bool:
    """No epilog given (typer's ``Default(None)`` placeholder counts as none)."""
    return getattr(value, "value", value) is None


def add_missing_examples(app: typer.Typer, prefix: str = "") -> None:
    """Give each command and group of `app` without an epilog its example from the table."""
    for info in app.registered_commands:
        path = f"{prefix}{_name(info)}"
        if _unset(info.epilog) and path in EXAMPLES:
            info.epilog = example(*EXAMPLES[path])
    for group in app.registered_groups:
        path = f"{prefix}{_name(group)}"
        sub = group.typer_instance
        if sub is None:
            continue
        if _unset(group.epilog) and _unset(sub.info.epilog) and path in EXAMPLES:
            sub.info.epilog = example(*EXAMPLES[path])
        add_missing_examples(sub, f"{path} ")
