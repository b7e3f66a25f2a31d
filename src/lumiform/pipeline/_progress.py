"""The progress callback every stage chain takes: ``progress(message)`` as a step starts."""

from __future__ import annotations

from collections.abc import Callable

__all__ = ["Progress", "quiet"]

#: Called with a short description of each step as it starts (the CLI shows it on a terminal).
Progress = Callable[[str], None]


def quiet(_: str) -> None:
    """The default progress: say nothing."""
    return None
