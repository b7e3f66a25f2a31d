"""The station's web application: ``lumiform serve``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from lumiform.cli._app import app, err_console, out_console
from lumiform.cli._vocabulary import example
from lumiform.errors import InputError


def _web_modules():
    try:
        import uvicorn

        from lumiform.station.web import app as web_app
        from lumiform.station.web import auth, config
    except ImportError as err:
        raise InputError(
            f"`lumiform serve` needs the web extra ({err.name} is missing): "
            "pip install 'lumiform[web]'."
        ) from None
    return uvicorn, web_app, auth, config


@app.command(
    "serve",
    epilog=example(
        "lumiform serve   # the built-in simulated station on http://127.0.0.1:8080",
        "lumiform serve --rig rig.toml --recipe part.toml --host 0.0.0.0 --port 8080",
    ),
)
def serve(
    rig: Annotated[
        Path | None, typer.Option("--rig", help="Rig file (default: the simulated station).")
    ] = None,
    recipe: Annotated[
        Path | None,
        typer.Option("--recipe", help="Recipe (default: the simulated station's built-in one)."),
    ] = None,
    host: Annotated[
        str,
        typer.Option(
            help="Address to listen on. Anything but 127.0.0.1/localhost turns tokens on."
        ),
    ] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="TCP port.")] = 8080,
    data: Annotated[
        Path,
        typer.Option(
            "--data",
            help="The station's data folder: results, scans, reports, recipes, audit log.",
        ),
    ] = Path("."),
    store: Annotated[
        str | None,
        typer.Option(help="Results store (default <data>/lumiform-results.db; or postgresql://)."),
    ] = None,
    new_tokens: Annotated[
        bool,
        typer.Option(
            "--new-tokens", help="Make new operator and engineer tokens (old ones stop)."
        ),
    ] = False,
    max_upload_mb: Annotated[
        float, typer.Option(help="Largest request body accepted, MB.")
    ] = 64.0,
    report: Annotated[
        str,
        typer.Option(help="Which parts get an HTML report: all, fail (the NG parts) or none."),
    ] = "fail",
) -> None:
    """Serve the station's web pages and HTTP API (Run, Live, Teach, Calibrate, Results).

    With no --rig and --recipe the station is the built-in simulated one, made
    (calibrated and taught) in <data>/station on the first start.

    On 127.0.0.1 (the default) no token is asked. On any other address every
    request needs the operator or engineer token: the first such start makes
    both, prints them once and keeps only their hashes in the data folder.
    """
    uvicorn, web_app, auth, config_mod = _web_modules()
    if not max_upload_mb > 0:
        raise InputError(f"`--max-upload-mb` must be > 0; got {max_upload_mb!r}.")
    config = config_mod.ServeConfig(
        data_dir=data,
        host=host,
        port=port,
        rig_file=rig,
        recipe_file=recipe,
        store=store,
        max_upload_bytes=int(max_upload_mb * 1024 * 1024),
        report=report,
        progress=lambda line: err_console.print(f"  {line}", highlight=False, markup=False),
    ).prepare()
    if config.auth_required:
        tokens = auth.TokenFile(config.data_dir)
        if new_tokens or not tokens.exists():
            made = tokens.create(replace=new_tokens)
            out_console.print(
                "[bold]Station tokens[/] (shown once; only their hashes are kept in "
                f"{tokens.path}):",
                highlight=False,
                soft_wrap=True,
            )
            for role, what in (("operator", "run, view"), ("engineer", "also teach, calibrate")):
                out_console.print(
                    f"  {role:<9} ({what}): {made[role]}", highlight=False, soft_wrap=True
                )
    elif new_tokens:
        raise InputError(
            "`--new-tokens` applies to a station that listens beyond 127.0.0.1 (pass --host)."
        )
    application = web_app.create_app(config)
    shown = f"[{host}]" if ":" in host else host
    err_console.print(
        f"lumiform station on http://{shown}:{port}/ — data in {config.data_dir}"
        + (" — tokens required" if config.auth_required else " — this machine only"),
        highlight=False,
    )
    uvicorn.run(
        application,
        host=host,
        port=port,
        log_level="warning",
        server_header=False,
        proxy_headers=False,
        ws="none",
    )
