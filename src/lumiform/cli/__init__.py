"""The ``lumiform`` command: a thin shell over :mod:`lumiform.pipeline`.

One module per command group; this one registers them and runs the program.
Every error lumiform raises on purpose is printed as one line and the program
exits with status 2; nothing else is caught, so a real bug still shows its
traceback.
"""

from __future__ import annotations

import sys

import typer
from rich.markup import escape as rich_escape

from lumiform.cli import (  # noqa: F401  (each module registers its commands on import)
    acquire,
    calibrate,
    demo,
    inspect,
    measure,
    reconstruct,
    results,
    serve,
    simulate,
    sl,
    station,
)
from lumiform.cli._app import app, err_console
from lumiform.errors import LumiformError

app.add_typer(simulate.simulate_app, name="simulate")
app.add_typer(results.results_app, name="results")
app.add_typer(sl.sl_app, name="sl")
app.add_typer(calibrate.calibrate_app, name="calibrate")
app.add_typer(reconstruct.reconstruct_app, name="reconstruct")
app.add_typer(station.rig_app, name="rig")
app.add_typer(station.recipe_app, name="recipe")

__all__ = ["app", "main", "run"]


def main(argv: list[str] | None = None) -> int:
    """Run the program; return its exit status (2 for a lumiform error)."""
    try:
        status = app(args=argv, standalone_mode=False)
    except LumiformError as err:
        # the message as text (a recipe's "[rig]" is not markup), on one line for logs
        err_console.print(
            f"[bold red]error:[/] {rich_escape(str(err))}", highlight=False, soft_wrap=True
        )
        return 2
    except typer.Exit as exit_:
        return int(exit_.exit_code or 0)
    except typer.Abort:
        err_console.print("aborted")
        return 130
    except KeyboardInterrupt:
        err_console.print(
            "[bold red]error:[/] interrupted (a second Ctrl-C): the part in progress was not "
            "recorded; every part shown before is. Run again for the rest.",
            highlight=False,
        )
        return 2
    except typer.TyperException as err:  # usage errors: wrong option, missing argument
        show = getattr(err, "show", None)
        if callable(show):
            show()
        else:
            err_console.print(f"error: {err.format_message()}", highlight=False)
        return int(err.exit_code)
    # without standalone mode, click returns the code of a typer.Exit raised inside
    return status if isinstance(status, int) else 0


def run() -> None:
    """Console-script entry point."""
    sys.exit(main())


if __name__ == "__main__":
    run()
