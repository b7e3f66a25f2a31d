"""The ``lumiform`` application object, its consoles and the helpers every command shares."""

from __future__ import annotations

from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from lumiform import __version__

app = typer.Typer(
    name="lumiform",
    help="Optical 3D inspection: simulate, reconstruct and measure parts.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

out_console = Console()
err_console = Console(stderr=True)


def _progress(status):
    def update(message: str) -> None:
        status.update(f"[bold]{message}…")
        err_console.print(f"[dim]· {message}[/]", highlight=False)

    return update


def _print_table(table: dict, title: str) -> None:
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
        out_console.print(f"lumiform {__version__}")
        raise typer.Exit()


@app.callback()
def _main(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Show the version.")
    ] = False,
) -> None:
    """Optical 3D inspection of industrial parts."""


StoreOption = Annotated[
    str | None,
    typer.Option(
        "--store",
        help="Results store: an SQLite file or a postgresql://user:pw@host/db URL "
        "(default: $LUMIFORM_STORE, else lumiform-results.db).",
    ),
]
VerdictOption = Annotated[str | None, typer.Option(help="Only PASS or only FAIL.")]
PartOption = Annotated[str | None, typer.Option("--part", help="Only this part id.")]
HashOption = Annotated[str | None, typer.Option(help="Only results of this recipe hash.")]
SinceOption = Annotated[str | None, typer.Option(help="From this ISO 8601 time (inclusive).")]
UntilOption = Annotated[str | None, typer.Option(help="Before this ISO 8601 time.")]
