"""Shared input validators with uniform messages.

Each checker names the parameter, the value it received and what was expected,
and raises :class:`lumiform.errors.InputError`. Algorithms call these instead of
writing their own ``if`` ladders, so every message in lumiform reads the same.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from lumiform.errors import InputError

__all__ = [
    "as_float",
    "check_any_valid",
    "check_choice",
    "check_finite",
    "check_image_stack",
    "check_mask",
    "check_memory",
    "check_positive",
    "check_seed",
    "check_unit_vectors",
    "coerce_float_field",
    "coerce_float_tuple",
    "coerce_int_field",
    "shape_str",
]


def shape_str(shape: tuple[int, ...]) -> str:
    """Format a shape as ``(2, 480, 640)`` (or ``(4,)``) for messages."""
    return str(tuple(int(s) for s in shape))


def as_float(array: Any, name: str) -> np.ndarray:
    """Return `array` as float32 or float64 without modifying it.

    float32 and float64 are kept; integers, booleans and float16 are promoted to
    float64 (STYLE.md rule 5). The result may share memory with the input, so
    callers must not write into it.
    """
    arr = np.asarray(array)
    if arr.dtype == np.float32 or arr.dtype == np.float64:
        return arr
    if arr.dtype.kind in "biuf":
        return arr.astype(np.float64)
    raise InputError(
        f"`{name}` must be a real numeric array; got dtype {arr.dtype}. "
        "Pass the image or array as numbers (for example np.uint16 or np.float64)."
    )


def check_finite(array: np.ndarray, name: str) -> None:
    """Raise if `array` holds NaN or infinity, saying how many and where the first is."""
    bad = ~np.isfinite(array)
    if bad.any():
        first = tuple(int(i) for i in np.argwhere(bad)[0])
        raise InputError(
            f"`{name}` holds {int(bad.sum())} NaN or infinite values (first at index {first}). "
            "Replace or mask them before calling."
        )


def check_image_stack(
    images: Any, name: str = "images", *, min_images: int = 1, finite: bool = True
) -> tuple[np.ndarray, bool]:
    """Validate an image stack ``(K, H, W)`` (gray) or ``(K, H, W, 3)`` (colour).

    Returns
    -------
    stack : numpy.ndarray
        The stack as float32/float64 (see :func:`as_float`), not a copy when it
        already was one.
    is_color : bool
        True for ``(K, H, W, 3)``.

    Notes
    -----
    ``finite=False`` skips the NaN/infinity scan, for a caller that detects
    non-finite values in its own (smaller) output and then calls
    :func:`check_finite` for the message — one pass less over the stack.
    """
    stack = as_float(images, name)
    is_color = stack.ndim == 4 and stack.shape[-1] == 3
    if not (stack.ndim == 3 or is_color) or stack.shape[0] < min_images:
        raise InputError(
            f"`{name}` must have shape (K, H, W) or (K, H, W, 3) with K >= {min_images}; "
            f"got {shape_str(stack.shape)}."
        )
    if stack.shape[1] < 2 or stack.shape[2] < 2:
        raise InputError(
            f"`{name}` images must be at least 2x2 pixels; got {shape_str(stack.shape)}."
        )
    if finite:
        check_finite(stack, name)
    return stack, is_color


def check_mask(mask: Any, shape: tuple[int, int], name: str = "mask") -> np.ndarray:
    """Validate a boolean mask of `shape` that selects at least one pixel.

    ``None`` means every pixel. Numeric masks are accepted where they hold only 0
    and 1 (as read from an 8-bit mask image divided by 255, say); anything else
    raises, since silently thresholding would hide a wrong file.
    """
    if mask is None:
        return np.ones(shape, dtype=bool)
    arr = np.asarray(mask)
    if arr.shape != tuple(shape):
        raise InputError(
            f"`{name}` must have shape {shape_str(shape)} to match the images; "
            f"got {shape_str(arr.shape)}."
        )
    if arr.dtype != bool:
        values = np.unique(arr)
        if not np.all(np.isin(values, (0, 1))):
            raise InputError(
                f"`{name}` must be boolean (or hold only 0 and 1); got values "
                f"{values[:5].tolist()}{'…' if values.size > 5 else ''}. Threshold it first, "
                "for example `mask > 0`."
            )
        arr = arr.astype(bool)
    if not arr.any():
        raise InputError(
            f"`{name}` selects no pixels. Pass a mask with at least one True pixel, or None."
        )
    return arr


def check_unit_vectors(
    vectors: Any, name: str, *, count: int | None = None, atol: float = 1e-3
) -> np.ndarray:
    """Validate ``(K, 3)`` unit vectors and return them as float64."""
    arr = as_float(vectors, name).astype(np.float64, copy=False)
    if arr.ndim != 2 or arr.shape[1] != 3 or (count is not None and arr.shape[0] != count):
        want = f"({count}, 3)" if count is not None else "(K, 3)"
        raise InputError(f"`{name}` must have shape {want}; got {shape_str(arr.shape)}.")
    check_finite(arr, name)
    norms = np.linalg.norm(arr, axis=1)
    off = np.abs(norms - 1.0) > atol
    if off.any():
        k = int(np.argmax(off))
        raise InputError(
            f"`{name}` must hold unit vectors; row {k} has length {norms[k]:.6g}. "
            f"Normalise them, e.g. `{name} / np.linalg.norm({name}, axis=1, keepdims=True)`."
        )
    return arr


def check_positive(value: float, name: str, *, allow_zero: bool = False) -> float:
    """Validate a finite positive (or non-negative) scalar and return it as float."""
    try:
        val = float(value)
    except (TypeError, ValueError):
        raise InputError(f"`{name}` must be a number; got {value!r}.") from None
    if not np.isfinite(val) or val < 0 or (val == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise InputError(f"`{name}` must be finite and {bound}; got {value!r}.")
    return val


def check_choice(value: str, choices: Mapping[str, Any] | Iterable[str], name: str) -> str:
    """Validate that `value` is one of `choices` (a registry or a list of names)."""
    names = sorted(choices)
    if value not in names:
        raise InputError(
            f"`{name}` must be one of {', '.join(repr(n) for n in names)}; got {value!r}."
        )
    return value


def check_any_valid(mask: np.ndarray, name: str, purpose: str) -> None:
    """Raise unless `mask` (a height map's valid pixels) has at least one True.

    The message reads ``"{name} has no valid pixels (all NaN); {purpose}."``,
    so each caller says what it could not do.
    """
    if not np.any(mask):
        raise InputError(f"{name} has no valid pixels (all NaN); {purpose}.")


def coerce_float_field(obj: Any, name: str, *, positive: bool = False) -> None:
    """Coerce ``obj.name`` to a finite float in place (frozen dataclass)."""
    value = getattr(obj, name)
    try:
        val = float(value)
    except (TypeError, ValueError):
        raise InputError(f"`{name}` must be a number; got {value!r}.") from None
    if not math.isfinite(val) or (positive and val <= 0):
        want = "finite and > 0" if positive else "finite"
        raise InputError(f"`{name}` must be {want}; got {value!r}.")
    object.__setattr__(obj, name, val)


def coerce_int_field(obj: Any, name: str, *, minimum: int) -> None:
    """Coerce ``obj.name`` to an int >= `minimum` in place (frozen dataclass)."""
    value = getattr(obj, name)
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise InputError(f"`{name}` must be an integer >= {minimum}; got {value!r}.")
    if int(value) < minimum:
        raise InputError(f"`{name}` must be an integer >= {minimum}; got {value!r}.")
    object.__setattr__(obj, name, int(value))


def coerce_float_tuple(obj: Any, name: str, length: int) -> None:
    """Coerce ``obj.name`` to a tuple of `length` finite floats in place."""
    value = getattr(obj, name)
    arr = np.asarray(value, dtype=np.float64).reshape(-1)
    if arr.size != length or not np.all(np.isfinite(arr)):
        raise InputError(f"`{name}` must be {length} finite numbers; got {value!r}.")
    object.__setattr__(obj, name, tuple(float(v) for v in arr))


def check_seed(seed: Any, name: str = "seed") -> int:
    """Validate a random seed: a whole number >= 0 (what ``numpy.random.default_rng`` takes).

    Examples
    --------
    >>> check_seed(7)
    7
    >>> check_seed(-1)
    Traceback (most recent call last):
    ...
    lumiform.errors.InputError: `seed` must be a whole number >= 0; got -1.
    """
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or int(seed) < 0:
        raise InputError(f"`{name}` must be a whole number >= 0; got {seed!r}.")
    return int(seed)


def available_memory_bytes() -> int | None:
    """Memory this process can still get without swapping, or None where it cannot be told.

    Linux's ``MemAvailable`` (``/proc/meminfo``), lowered to the address-space
    limit (``ulimit -v``) when one is set; elsewhere the free physical pages.
    """
    avail: int | None = None
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    avail = int(line.split()[1]) * 1024
                    break
    except (OSError, ValueError):
        try:
            avail = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (AttributeError, OSError, ValueError):
            avail = None
    try:
        import resource

        limit = resource.getrlimit(resource.RLIMIT_AS)[0]
        if limit != resource.RLIM_INFINITY and limit > 0:
            avail = limit if avail is None else min(avail, limit)
    except (ImportError, OSError, ValueError):
        pass
    return avail


def check_memory(nbytes: float, what: str, fix: str) -> None:
    """Refuse work whose arrays would not fit in the memory available now.

    Parameters
    ----------
    nbytes : float
        Estimated peak bytes of the work (its largest arrays together).
    what : str
        The work, for the message (``"a 20000 x 20000 px simulation"``).
    fix : str
        What to do instead (``"give a smaller --size"``).

    Raises
    ------
    InputError
        `nbytes` exceeds :func:`available_memory_bytes` (never raised where the
        available memory cannot be told).

    Examples
    --------
    >>> check_memory(1024, "a tiny array", "nothing")  # fits
    >>> check_memory(1e30, "a 1e15 px image", "use a smaller one")
    Traceback (most recent call last):
    ...
    lumiform.errors.InputError: a 1e15 px image needs about 1e+21 GB of memory ...
    """
    avail = available_memory_bytes()
    if avail is None or nbytes <= avail:
        return
    raise InputError(
        f"{what} needs about {nbytes / 1e9:.3g} GB of memory and {avail / 1e9:.3g} GB are "
        f"available; {fix}."
    )
