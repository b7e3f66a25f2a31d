"""The ``lumiform`` command: a thin shell over :mod:`lumiform.pipeline`.

One module per command group; this one registers them and runs the program.
The exit status is a contract (README, "Exit codes"):

* 0 — success, or an inspection that PASSed;
* 1 — an inspection that FAILed (a verdict; nothing else exits with 1);
* 2 — an input or usage error: every error lumiform raises on purpose
  (:class:`~lumiform.errors.LumiformError`) and every wrong option, printed as
  one line naming the problem and the fix;
* 3 — an internal error: any other exception (a bug) prints one line naming a
  log file that holds the traceback (:func:`lumiform._crash.crash_report`),
  so a crash never reads as a FAIL and never floods an operator's screen;
* 130 — interrupted (Ctrl-C).
"""

from __future__ import annotations

import sys

import typer
from rich.markup import escape as rich_escape

from lumiform._crash import EXIT_INPUT, EXIT_INTERNAL, crash_report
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
from lumiform.cli._app import PANEL_OF, app, err_console
from lumiform.cli._examples import add_missing_examples
from lumiform.errors import LumiformError

app.add_typer(simulate.simulate_app, name="simulate")
app.add_typer(results.results_app, name="results")
app.add_typer(sl.sl_app, name="sl")
app.add_typer(calibrate.calibrate_app, name="calibrate")
app.add_typer(reconstruct.reconstruct_app, name="reconstruct")
app.add_typer(station.rig_app, name="rig")
app.add_typer(station.recipe_app, name="recipe")

# the help's panels (set up / measure / inspect / station / files): one table for
# every command, whichever module registers it (lumiform.cli._app.PANELS)
_infos: list[typer.models.CommandInfo | typer.models.TyperInfo] = [
    *app.registered_commands,
    *app.registered_groups,
]
for _info in _infos:
    _callback = _info.callback
    _name = _info.name or typer.main.get_command_name(getattr(_callback, "__name__", ""))
    _info.rich_help_panel = PANEL_OF.get(_name, _info.rich_help_panel)
add_missing_examples(app)

__all__ = ["app", "main", "run"]


def main(argv: list[str] | None = None) -> int:
    """Run the program; return its exit status (0, 1 only for FAIL, 2 input, 3 internal)."""
    try:
        status = app(args=argv, standalone_mode=False)
    except LumiformError as err:
        # the message as text (a recipe's "[rig]" is not markup), on one line for logs
        _error_line(f"[bold red]error:[/] {rich_escape(_flat(str(err)))}")
        return EXIT_INPUT
    except typer.Exit as exit_:
        return int(exit_.exit_code or 0)
    except typer.Abort:
        err_console.print("aborted")
        return 130
    except KeyboardInterrupt:  # `lumiform run` stops cleanly on the first Ctrl-C (exit 2)
        err_console.print(
            "[bold red]error:[/] interrupted (Ctrl-C): the work in progress was not finished "
            "(a part in progress is not recorded; every part shown before is).",
            highlight=False,
        )
        return 130
    except typer.TyperException as err:  # usage errors: wrong option, missing argument
        show = getattr(err, "show", None)
        if callable(show):
            show()
        else:
            _error_line(f"error: {rich_escape(_flat(err.format_message()))}")
        code = int(getattr(err, "exit_code", EXIT_INPUT))
        return EXIT_INPUT if code in (0, 1) else code  # 1 is FAIL's alone
    except SystemExit as exit_:  # a library calling sys.exit(); 1 must not read as FAIL
        if exit_.code is None:
            return 0
        code = exit_.code if isinstance(exit_.code, int) else EXIT_INTERNAL
        return EXIT_INTERNAL if code == 1 else code
    except Exception as err:  # a bug: one line, the traceback in a log file
        _error_line(rich_escape(crash_report(err, argv=_argv(argv))))
        return EXIT_INTERNAL
    # without standalone mode, click returns the code of a typer.Exit raised inside
    return status if isinstance(status, int) else 0


def _flat(text: str) -> str:
    """A message on one line (a log line, a line controller's display)."""
    return " ".join(text.split())


def _error_line(markup: str) -> None:
    err_console.print(markup, highlight=False, soft_wrap=True)


def _argv(argv: list[str] | None) -> list[str]:
    return ["lumiform", *(sys.argv[1:] if argv is None else argv)]


def run() -> None:
    """Console-script entry point."""
    sys.exit(main())


if __name__ == "__main__":
    run()
