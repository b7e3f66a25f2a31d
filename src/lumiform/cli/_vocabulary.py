"""The command line's one vocabulary: option choices, sizes and the names used before.

One concept has one option name in every command (``docs/cli.md`` lists the
rules and the names). A name used before stays for one release as a hidden
option that still works and warns on stderr (:func:`former`, :func:`renamed`).

The choices are spelled out here, not read from the algorithm packages, so
``lumiform --help`` and a usage error import none of them;
``tests/test_cli_vocabulary.py`` checks them against the packages' registries
(``lumiform.sim.PARTS``, ``lumiform.photometric.METHODS``, …).
"""

from __future__ import annotations

import re
from typing import Any, Literal, get_args

import typer

from lumiform.cli._console import err_console
from lumiform.errors import InputError

__all__ = [
    "Axis",
    "LightModel",
    "Part",
    "PartIdFrom",
    "PsIntegration",
    "PsSolver",
    "ReportFor",
    "RingCamera",
    "RingIntegration",
    "RingLights",
    "RingPart",
    "RingSense",
    "Scheme",
    "SlPart",
    "Verdict",
    "example",
    "former",
    "parse_size",
    "renamed",
    "sized",
]

#: The simulator's parts (``lumiform.sim.PARTS``).
Part = Literal[
    "pyramid-50",
    "pyramid-50-low",
    "pyramid-20",
    "cube-20",
    "plate",
    "sphere-cap",
    "hemisphere",
    "step-block",
]
#: The colour-ring samples of the seed (``lumiform.sim.parts.SEED_SAMPLES``) and the parts.
RingPart = Literal[
    "seed-convex",
    "seed-concave",
    "seed-angular",
    "seed-convex-concave",
    "sim-slot",
    Part,
]
#: Structured-light scenes (``lumiform.sim.structured.SCENES``) and the parts.
SlPart = Literal["plane", "sphere", "face", Part]
#: Light model of the ring (the former ``simulate ps --mode``).
LightModel = Literal["distant", "near"]
#: Photometric-stereo solvers (``lumiform.photometric.METHODS``).
PsSolver = Literal["ls", "robust", "trimmed", "specular"]
#: Normal integration (``lumiform.integrate.METHODS``).
PsIntegration = Literal["dct", "poisson", "fft", "bilateral"]
#: Colour-ring solvers (``lumiform.pipeline.ring.SOLVERS``).
RingSolver = Literal["fast", "pixel", "region"]
#: Colour-ring height from tilt (``lumiform.colorring.INTEGRATIONS``).
RingIntegration = Literal["auto", "poisson", "eikonal", "polar"]
RingSense = Literal["convex", "concave"]
#: Colour lights of the ring simulation (``lumiform.pipeline.ring.MODES``).
RingLights = Literal["ring", "sectors"]
#: Camera of the ring simulation: a Bayer sensor (channel crosstalk) or a 3-CCD camera.
RingCamera = Literal["bayer", "3ccd"]
#: Projector pattern schemes (``lumiform.structured.SCHEMES``) and coding axes.
Scheme = Literal["seed", "gray", "phase"]
Axis = Literal["x", "y", "xy"]
#: Where ``lumiform run`` takes each part's id (``lumiform.station.run.PART_ID_SOURCES``).
PartIdFrom = Literal["serial", "counter", "prompt"]
#: Which parts of a run get a report (``lumiform.station.run.REPORT_MODES``).
ReportFor = Literal["fail", "all", "none"]
Verdict = Literal["PASS", "FAIL"]


def choices(kind: Any) -> tuple[str, ...]:
    """The values of a Literal choice type above, nested ones flattened, in order."""
    out: list[str] = []
    for arg in get_args(kind):
        out.extend(choices(arg) if get_args(arg) else [arg])
    return tuple(out)


def example(*lines: str) -> str:
    """A help page's closing example: commands to copy (``# text`` explains a line)."""
    body = "\n\n".join(f"  {line}" for line in lines)
    return f"[b]Example{'s' if len(lines) > 1 else ''}[/b]\n\n{body}"


def _warn_former(name: str, now: str) -> Any:
    def warn(value: Any) -> Any:
        if value is not None:
            err_console.print(
                f"[yellow]warning:[/] {name} is a former name, accepted until the next "
                f"release; use {now}.",
                highlight=False,
                soft_wrap=True,
            )
        return value

    return warn


def former(name: str, now: str, *, metavar: str = "VALUE") -> Any:
    """A hidden option under the name `name` used before `now`: it works and warns.

    Declare the parameter as ``T | None = None`` and merge it with
    :func:`renamed`.
    """
    return typer.Option(name, hidden=True, metavar=metavar, callback=_warn_former(name, now))


def renamed(value: Any, former_value: Any, *, default: Any, now: str, name: str) -> Any:
    """The option's value given under its name `now` or its former `name`, not both."""
    if former_value is None:
        return value
    if value != default:
        raise InputError(f"give {now} only; {name} is its former name.")
    return former_value


def check_choice(value: str, kind: Any, option: str) -> Any:
    """`value` if it is one of the choices of `kind`, else an error listing them."""
    valid = choices(kind)
    if value not in valid:
        raise InputError(f"{option} must be one of {', '.join(valid)}; got {value!r}.")
    return value


_SIZE = re.compile(r"\s*(\d+)\s*[xX×]\s*(\d+)\s*")


def parse_size(text: str, option: str = "--size", *, least: int = 2) -> tuple[int, int]:
    """``(width, height)`` in pixels from ``"WIDTHxHEIGHT"`` (the one way to give a size).

    Examples
    --------
    >>> parse_size("1296x966")
    (1296, 966)
    """
    match = _SIZE.fullmatch(text)
    if match is None:
        raise InputError(f"{option} must be WIDTHxHEIGHT in pixels, e.g. 1296x966; got {text!r}.")
    width, height = int(match[1]), int(match[2])
    if width < least or height < least:
        raise InputError(
            f"{option} must be at least {least}x{least} pixels; got {width}x{height}."
        )
    return width, height


def sized(
    size: str, width: int | None, height: int | None, *, default: str, least: int = 2
) -> tuple[int, int]:
    """``(width, height)`` from ``--size``, or from the former ``--width`` / ``--height``."""
    w, h = parse_size(size, least=least)
    if width is None and height is None:
        return w, h
    if size != default:
        raise InputError("give --size only; --width and --height are its former names.")
    return parse_size(
        f"{w if width is None else width}x{h if height is None else height}", least=least
    )
