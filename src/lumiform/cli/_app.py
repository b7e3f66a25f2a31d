"""The ``lumiform`` application object, its consoles and the helpers every command shares.

Output rules (``docs/cli.md``): results (tables, the verdict, ``--json``) go to
stdout, everything else (what was written, warnings, progress) to stderr, so
``lumiform … --json | jq`` always reads one JSON document. Progress is drawn
only on a terminal: piped or captured, a command prints no progress at all.
"""

from __future__ import annotations

import contextlib
import json
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Annotated, Any

import typer
from typer.core import TyperGroup

from lumiform.cli._console import err_console, out_console
from lumiform.cli._vocabulary import Verdict, example
from lumiform.errors import InputError

#: The panels of ``lumiform --help``, in order, and the commands in each.
PANELS: dict[str, tuple[str, ...]] = {
    "Set up": ("demo", "devices", "calibrate", "sl"),
    "Measure": ("simulate", "capture", "reconstruct", "measure"),
    "Inspect": ("inspect", "inspect-batch", "results"),
    "Station": ("teach", "run", "recipe", "rig", "serve"),
    "Files": ("convert",),
}
PANEL_OF = {name: panel for panel, names in PANELS.items() for name in names}


class _Grouped(TyperGroup):
    """Lists the commands panel by panel (:data:`PANELS`), in the order given there."""

    def list_commands(self, ctx: Any) -> list[str]:
        order = [name for names in PANELS.values() for name in names]
        names = super().list_commands(ctx)
        return sorted(names, key=lambda n: order.index(n) if n in order else len(order))


app = typer.Typer(
    name="lumiform",
    cls=_Grouped,
    help="Optical 3D inspection of industrial parts: capture or simulate scans, reconstruct "
    "height maps (photometric stereo, colour ring light, structured light), measure them "
    "and judge them against inspection recipes.\n\n"
    "Exit status: 0 success or PASS, 1 FAIL (an inspection verdict only), 2 an error in "
    "the input, 3 an internal error.",
    epilog=example(
        "lumiform demo   # the seed's pyramid on the simulated rig, measured",
        "lumiform simulate ps --out scan/ && lumiform reconstruct ps scan/ --out result/",
        "lumiform COMMAND --help   # every command's options, with an example",
    ),
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def note(message: str) -> None:
    """Tell the user something that is not the result (a file written): stderr."""
    err_console.print(message, highlight=False, soft_wrap=True)


def check_file(path: Path, what: str) -> Path:
    """`path` if it is a file, else the one-line input error (before any heavy import)."""
    if not path.is_file():
        state = "is a folder" if path.is_dir() else "not found"
        raise InputError(f"{what} {state}: {path}. Check the path and the file name.")
    return path


def print_json(payload: Any) -> None:
    """Print `payload` as the command's one JSON document on stdout (no NaN: JSON has none)."""
    text = json.dumps(payload, indent=2, ensure_ascii=False, allow_nan=False)
    if out_console.is_terminal:
        out_console.print_json(text)
    else:
        sys.stdout.write(text + "\n")
        sys.stdout.flush()


class Step:
    """The callback :func:`progress` yields: ``step(message, done=None, total=None)``."""

    def __init__(self, update: Callable[[str, int | None, int | None], None] | None = None):
        self._update = update
        self._live: Any = None

    def __call__(self, message: str, done: int | None = None, total: int | None = None) -> None:
        if self._update is not None:
            self._update(message, done, total)

    @contextlib.contextmanager
    def paused(self) -> Iterator[None]:
        """Hide the progress line while the terminal asks the user something."""
        if self._live is None:
            yield
            return
        self._live.stop()
        try:
            yield
        finally:
            self._live.start()


@contextlib.contextmanager
def progress(what: str) -> Iterator[Step]:
    """Show a long command's steps on stderr on a terminal; nothing when piped or captured.

    Yields a :class:`Step`, ``step(message, done=None, total=None)``: the line
    shows `what`, the current step and the elapsed time (a bar when `total` is
    known); each finished step stays as one dim line with its duration.
    """
    if not err_console.is_terminal:
        yield Step()
        return
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        SpinnerColumn,
        TextColumn,
        TimeElapsedColumn,
    )

    with Progress(
        SpinnerColumn(),
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=err_console,
        transient=True,
    ) as bar:
        task = bar.add_task(what, total=None)
        current: list[Any] = [None, time.perf_counter()]

        def done_line() -> None:
            seconds = time.perf_counter() - current[1]
            bar.console.print(f"[dim]· {current[0]} ({seconds:.1f} s)[/]", highlight=False)

        def update(message: str, done: int | None, total: int | None) -> None:
            if message != current[0]:
                if current[0] is not None:
                    done_line()
                current[:] = [message, time.perf_counter()]
            bar.update(task, description=f"{what}: {message}", completed=done or 0, total=total)

        step = Step(update)
        step._live = bar
        yield step
        if current[0] is not None:
            done_line()


def _print_table(table: dict, title: str) -> None:
    from rich.table import Table

    view = Table(title=title)
    view.add_column("Measurement")
    view.add_column("Measured (mm)", justify="right")
    view.add_column("True (mm)", justify="right")
    view.add_column("Error (%)", justify="right")
    for name, row in table.items():
        true = "—" if row["true_mm"] is None else f"{row['true_mm']:.4f}"
        error = "—" if row["error_pct"] is None else f"{row['error_pct']:.3f}"
        view.add_row(name.capitalize(), f"{row['measured_mm']:.4f}", true, error)
    out_console.print(view)


def _version(value: bool) -> None:
    if value:
        import lumiform

        out_console.print(f"lumiform {lumiform.__version__}")
        raise typer.Exit()


@app.callback()
def _main(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Show the version.")
    ] = False,
) -> None:
    """Optical 3D inspection of industrial parts."""


OutDir = Annotated[
    Path, typer.Option("--out", help="Output folder to write (refused if it exists).")
]
Overwrite = Annotated[bool, typer.Option("--overwrite", help="Replace the output if it exists.")]
JsonFlag = Annotated[
    bool, typer.Option("--json", help="Print the result as one JSON document on stdout.")
]
StoreOption = Annotated[
    str | None,
    typer.Option(
        "--store",
        help="Results store: an SQLite file or a postgresql://user:pw@host/db URL "
        "(default: $LUMIFORM_STORE, else lumiform-results.db).",
    ),
]
VerdictOption = Annotated[Verdict | None, typer.Option(help="Only PASS or only FAIL.")]
PartIdOption = Annotated[str | None, typer.Option("--part-id", help="Only this part id.")]
HashOption = Annotated[str | None, typer.Option(help="Only results of this recipe hash.")]
SinceOption = Annotated[str | None, typer.Option(help="From this ISO 8601 time (inclusive).")]
UntilOption = Annotated[str | None, typer.Option(help="Before this ISO 8601 time.")]
