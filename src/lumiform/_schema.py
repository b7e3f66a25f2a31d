"""Typed models of the files lumiform reads, and messages that name the file, line and key.

Every file a user hands to lumiform (``scan.toml``, ``rig.toml``, recipes,
calibration TOMLs, height-map metadata, result JSON) is parsed into a
pydantic v2 model derived from :class:`FileModel`: unknown keys are refused,
types and ranges are part of the schema (``Annotated[float, Field(gt=0)]``),
and :func:`validate_file` turns pydantic's errors into one
:class:`~lumiform.errors.InputError` that names the file, the line (for
TOML), the dotted key, what was expected, what was found and how to fix it.

Why pydantic (over msgspec): its errors carry the location, the input and a
type of error that can be turned into a sentence for a user, ``Field``
constraints state units and ranges in the schema itself, and the HTTP API
(FastAPI) speaks the same models, so a rig or recipe is validated the same way
from a file and from a request.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Annotated, Any, TypeVar

from pydantic import BaseModel, ConfigDict, Field, Strict, ValidationError

from lumiform.errors import InputError

__all__ = [
    "FileModel",
    "NonNegative",
    "NonNegativeWhole",
    "Number",
    "Positive",
    "PositivePair",
    "PositiveWhole",
    "Text",
    "Triple",
    "Whole",
    "toml_line",
    "validate_file",
]

# Numbers in files are strict: a TOML/JSON number (an integer is taken as a real), never
# text such as "0.1" or "5 mm", never a boolean; NaN and infinity are refused by FileModel.
Number = Annotated[float, Strict()]
"""A finite real number."""
Positive = Annotated[float, Strict(), Field(gt=0)]
"""A finite real number > 0 (a length, a pixel size, a radius)."""
NonNegative = Annotated[float, Strict(), Field(ge=0)]
"""A finite real number >= 0."""
Whole = Annotated[int, Strict()]
"""A whole number (not 2.0, not true)."""
PositiveWhole = Annotated[int, Strict(), Field(ge=1)]
"""A whole number >= 1 (a count, a size in pixels)."""
NonNegativeWhole = Annotated[int, Strict(), Field(ge=0)]
"""A whole number >= 0 (an index, a seed)."""
Triple = tuple[Number, Number, Number]
"""Three finite numbers ``[x, y, z]`` (a vector)."""
PositivePair = tuple[Positive, Positive]
"""Two numbers > 0, ``[dx, dy]`` (a pixel size)."""
Text = Annotated[str, Strict(), Field(min_length=1)]
"""Non-empty text."""

M = TypeVar("M", bound=BaseModel)

_HEADER = re.compile(r"^\s*(\[\[?)\s*([^\]]+?)\s*\]\]?\s*(#.*)?$")
_KEY = re.compile(r"""^\s*("[^"]*"|'[^']*'|[A-Za-z0-9_.-]+)\s*=""")


class FileModel(BaseModel):
    """Base of the file models: unknown keys refused, NaN and infinity refused, frozen."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


def toml_line(text: str, path: tuple[str | int, ...]) -> int | None:
    r"""1-based line of the key at `path` in a TOML text (e.g. ``("measurement", 1, "tol")``).

    Table headers ``[a.b]`` and array-of-tables headers ``[[name]]`` are
    followed (the second ``[[measurement]]`` is index 1). Falls back to the line
    of the enclosing table's header when the key itself is absent (a missing
    required key), and to None when neither is found.

    Examples
    --------
    >>> toml_line('[camera]\nexposure_us = 5\n[[m]]\nx = 1\n[[m]]\nx = 2\n', ("m", 1, "x"))
    6
    >>> toml_line('[camera]\n', ("camera", "gain_db"))
    1
    """
    table: tuple[str | int, ...] = ()
    counters: dict[str, int] = {}
    header_line: dict[tuple[str | int, ...], int] = {}
    for number, line in enumerate(text.splitlines(), start=1):
        head = _HEADER.match(line)
        if head:
            name = head.group(2).strip().strip("\"'")
            if head.group(1) == "[[":
                index = counters.get(name, -1) + 1
                counters[name] = index
                table = (name, index)
            else:
                table = tuple(name.split("."))
            header_line.setdefault(table, number)
            continue
        key = _KEY.match(line)
        if key:
            parts = tuple(p.strip().strip("\"'") for p in key.group(1).split("."))
            if (*table, *parts) == tuple(path):
                return number
    for cut in range(len(path), 0, -1):
        if path[:cut] in header_line:
            return header_line[path[:cut]]
    return None


# Where pydantic names the member of a union (``constrained-int``, ``list[int]``) in the
# location; not a key of the file.
_TYPE_TAG = re.compile(
    r"^(constrained-|function-|lax-|strict-|json-|list\[|tuple\[|dict\[|union\[|literal\[)"
    r"|^(int|float|str|bool|none|list|dict|tuple)$"
)


def _dotted(loc: tuple[str | int, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, str) and _TYPE_TAG.match(part):
            continue
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def _sentence(error: Mapping[str, Any]) -> str:
    """What was expected, as a sentence (pydantic's message, with its jargon removed)."""
    kind = error.get("type", "")
    msg = str(error.get("msg", "is not valid"))
    if kind == "extra_forbidden":
        return "is not a known key"
    if kind == "missing":
        return "is required but missing"
    if kind == "finite_number":
        return "must be a finite number (not NaN or infinity)"
    if kind in ("tuple_type", "list_type"):
        return "must be an array of values in brackets, such as [0.1, 0.1]"
    if kind == "float_type":
        return "must be a number (no quotes, no unit)"
    if kind == "dict_type":
        return "must be a table (a TOML [table] or a JSON object)"
    if kind == "int_type":
        return "must be a whole number (no quotes, no decimal point)"
    msg = msg.replace("Input should be", "must be").replace("Value error, ", "")
    return msg[0].lower() + msg[1:] if msg else "is not valid"


def validate_file(
    model: type[M],
    data: Any,
    /,
    *,
    source: str,
    text: str | None = None,
    prefix: tuple[str | int, ...] = (),
    fixes: Mapping[str, str] | None = None,
    fix: str | None = None,
) -> M:
    """Validate parsed file contents against `model`; raise one clear InputError.

    Parameters
    ----------
    model : type of FileModel
        The schema.
    data : object
        The parsed file (a dict from ``tomllib`` or ``json``), or one table of it.
    source : str, keyword-only
        The file's name, as the message should show it.
    text : str, keyword-only, optional
        The TOML text, to find the line of the offending key.
    prefix : tuple, keyword-only
        Where `data` sits in the file (``("camera",)`` for one table), so keys
        are named as the file names them.
    fixes : mapping, keyword-only, optional
        A fix per dotted key (``{"camera.pixel_size_mm": "measure it with
        lumiform calibrate camera"}``), added to the message.
    fix : str, keyword-only, optional
        The fix for every other key (``"write the file again with lumiform
        calibrate camera"``).

    Returns
    -------
    FileModel
        The validated model.

    Raises
    ------
    InputError
        Naming the file, line, key, expectation, value found and fix; when
        several keys are wrong, the first is described and the others counted.

    Examples
    --------
    >>> from pydantic import Field
    >>> class Camera(FileModel):
    ...     exposure_us: float = Field(gt=0)
    >>> validate_file(Camera, {"exposure_us": 5000}, source="scan.toml").exposure_us
    5000.0
    >>> validate_file(Camera, {"exposure_us": -1}, source="scan.toml", prefix=("camera",))
    Traceback (most recent call last):
    ...
    lumiform.errors.InputError: scan.toml: `camera.exposure_us` must be greater than 0; got -1.
    """
    try:
        return model.model_validate(data)
    except ValidationError as err:
        errors = err.errors(include_url=False)
        first = errors[0]
        loc = tuple(
            p
            for p in (*prefix, *first.get("loc", ()))
            if not (isinstance(p, str) and _TYPE_TAG.match(p))
        )
        key = _dotted(loc)
        line = toml_line(text, loc) if text is not None and loc else None
        where = f"{source}, line {line}" if line else source
        what = _sentence(first)
        if first.get("type") == "value_error":  # a validator's text names its keys itself
            message = f"{where}: in `{key}`: {what}" if key else f"{where}: {what}"
        else:
            message = f"{where}: `{key}` {what}"
        found = first.get("input")
        if first.get("type") != "missing" and not isinstance(found, Mapping):
            shown = repr(found)
            message += f"; got {shown if len(shown) <= 80 else shown[:77] + '...'}"
        if not message.endswith((".", "?")):
            message += "."
        advice = (fixes or {}).get(key) or fix
        if advice:
            message += f" {advice[0].upper()}{advice[1:]}."
        rest = list(dict.fromkeys(_dotted((*prefix, *e.get("loc", ()))) for e in errors[1:]))
        rest = [k for k in rest if k != key]
        if rest:
            more = "" if len(rest) <= 3 else f" and {len(rest) - 3} more"
            message += f" Also wrong: {', '.join(f'`{k}`' for k in rest[:3])}{more}."
        raise InputError(message) from None
