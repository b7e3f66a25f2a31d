"""The program's two consoles: results on stdout, everything else on stderr."""

from __future__ import annotations

from rich.console import Console

out_console = Console()
err_console = Console(stderr=True)
