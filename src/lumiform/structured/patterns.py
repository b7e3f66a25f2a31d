"""Projector pattern sets: the seed's binary code + phase, Gray code, N-step sinusoids.

Conventions
-----------
The *projector coordinate* ``u`` along the coding axis is in projector pixels
with pixel ``j`` centred at ``u = j`` (column index for ``axis="x"``, row index
for ``axis="y"``); a decoder returns it per camera pixel. Every
:class:`PatternSet` carries the metadata its decoder needs (scheme, axis, bits,
stripe width, periods, the role of every frame), so
``decode(captures, patterns)`` needs nothing else.

Schemes
-------
``"seed"``
    The seed's hybrid scheme (``seeds/001``, §2.2): ``bits`` binary-code
    patterns ``2^(bits-1) … 2^0`` (most significant first; stripe ``k`` covers
    projector pixels ``[k·s, (k+1)·s)`` with ``s = stripe_px``), the anti-phase
    ``2^0`` pattern, and the ``2^0`` pattern shifted by π/2 and by 3π/2 (a
    quarter and three quarters of its period ``2s``): ``bits + 3`` frames, 10
    for the seed's 7 bits. The four ``2^0`` frames are the seed's Eq. 5
    ``I1 … I4`` (phase 0, π/2, π, 3π/2).
``"gray"``
    Reflected binary Gray code, each pattern followed by its inverse, most
    significant bit first, in the layout of OpenCV's ``GrayCodePattern``
    (columns, then rows for ``axis="xy"``), optionally followed by a white and
    a black frame.
``"phase"``
    ``steps``-step sinusoidal phase shifting at several periods
    ``I_n = ½ + ½·cos(2π(u − c)/P + 2πn/steps)`` with ``c = (n_px − 1)/2``; the
    coarsest period must cover the projector so temporal (hierarchical)
    multi-frequency unwrapping gives an absolute phase.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lumiform._checks import check_choice, check_memory
from lumiform.errors import InputError

__all__ = ["SCHEMES", "PatternSet", "make_patterns"]

#: Pattern schemes known to :func:`make_patterns` and :func:`lumiform.structured.decode`.
SCHEMES = ("gray", "phase", "seed")


@dataclass(frozen=True)
class PatternSet:
    """A stack of projector patterns and the metadata needed to decode them.

    Attributes
    ----------
    stack : numpy.ndarray of uint8, shape (N, H, W)
        The patterns, projector resolution ``H × W``, read-only.
    scheme : {"seed", "gray", "phase"}
    axis : {"x", "y", "xy"}
        Coding direction: ``"x"`` codes projector columns, ``"y"`` rows,
        ``"xy"`` (Gray code only) both, columns first.
    roles : tuple of str
        The role of each frame, e.g. ``"bit6"``, ``"bit0_inv"``, ``"bit0_shift90"``,
        ``"gray_x9"``, ``"gray_x9_inv"``, ``"phase_p128_s2"``, ``"white"``.
    bits : tuple of int
        Code bits per coded axis (``()`` for ``"phase"``).
    stripe_px : float or None
        Seed scheme: width of one ``2^0`` stripe in projector pixels.
    period_px : tuple of float
        Seed: ``(2·stripe_px,)``, the ``2^0`` period; phase: the periods,
        coarsest first; Gray: ``()``.
    steps : int or None
        Phase scheme: phase steps per period.
    """

    stack: np.ndarray
    scheme: str
    axis: str
    roles: tuple[str, ...]
    bits: tuple[int, ...] = ()
    stripe_px: float | None = None
    period_px: tuple[float, ...] = ()
    steps: int | None = None

    def __post_init__(self) -> None:
        stack = np.asarray(self.stack)
        if stack.ndim != 3 or stack.dtype != np.uint8 or stack.shape[0] != len(self.roles):
            raise InputError(
                "`stack` must be uint8 of shape (N, H, W) with one role per frame; got "
                f"{stack.dtype} {stack.shape} and {len(self.roles)} roles."
            )
        view = stack.view()
        view.flags.writeable = False
        object.__setattr__(self, "stack", view)

    @property
    def n_patterns(self) -> int:
        """Number of frames ``N``."""
        return int(self.stack.shape[0])

    @property
    def shape(self) -> tuple[int, int]:
        """Projector resolution ``(H, W)``."""
        return (int(self.stack.shape[1]), int(self.stack.shape[2]))

    def extent_px(self, axis: str) -> int:
        """Number of projector pixels along ``axis`` ("x": width, "y": height)."""
        return self.shape[1] if axis == "x" else self.shape[0]

    def index(self, role: str) -> int:
        """Index of the frame with `role`."""
        if role not in self.roles:
            raise InputError(f"pattern set has no frame {role!r}; roles are {list(self.roles)}.")
        return self.roles.index(role)


def _stack_1d(rows: list[np.ndarray], axis: str, width: int, height: int) -> np.ndarray:
    """Expand 1-D profiles (along `axis`) to full ``(N, H, W)`` frames."""
    prof = np.asarray(rows, dtype=np.uint8)
    if axis == "x":
        return np.ascontiguousarray(np.broadcast_to(prof[:, None, :], (len(rows), height, width)))
    return np.ascontiguousarray(np.broadcast_to(prof[:, :, None], (len(rows), height, width)))


def _seed(width: int, height: int, axis: str, bits: int, stripe_px: float | None) -> PatternSet:
    n = width if axis == "x" else height
    if stripe_px is None:
        s = math.ceil(n / 2**bits)
        s += s % 2  # even, so the π/2 shift is a whole number of pixels
    else:
        s = int(stripe_px)
        if s != stripe_px or s < 2 or s % 2:
            raise InputError(
                f"`stripe_px` must be an even integer >= 2 (the π/2 shift is s/2 pixels); "
                f"got {stripe_px!r}."
            )
        if s * 2**bits < n:
            raise InputError(
                f"{bits} bits of {s}-px stripes cover {s * 2**bits} px, fewer than the "
                f"projector's {n}; raise `bits` or `stripe_px`."
            )
    j = np.arange(n)
    code = j // s
    rows = [((code >> b) & 1) * 255 for b in range(bits - 1, -1, -1)]
    bit0 = rows[-1]
    rows.append(255 - bit0)
    for shift in (s // 2, 3 * s // 2):  # cos(θ + π/2) = square(u + s/2)
        rows.append((((j + shift) // s) & 1) * 255)
    roles = (
        *(f"bit{b}" for b in range(bits - 1, -1, -1)),
        "bit0_inv",
        "bit0_shift90",
        "bit0_shift270",
    )
    return PatternSet(
        _stack_1d(rows, axis, width, height),
        "seed",
        axis,
        roles,
        bits=(bits,),
        stripe_px=float(s),
        period_px=(2.0 * s,),
    )


def _gray(width: int, height: int, axis: str, bits: int | None, white_black: bool) -> PatternSet:
    frames: list[np.ndarray] = []
    roles: list[str] = []
    bits_out: list[int] = []
    for ax in axis:
        n = width if ax == "x" else height
        nb = max(1, math.ceil(math.log2(n))) if bits is None else bits
        if 2**nb < n:
            raise InputError(
                f"`bits` = {nb} codes {2**nb} positions, fewer than the projector's {n} "
                f"along {ax}; use bits >= {math.ceil(math.log2(n))}."
            )
        bits_out.append(nb)
        j = np.arange(n)
        gray = j ^ (j >> 1)
        for b in range(nb - 1, -1, -1):
            prof = (((gray >> b) & 1) * 255).astype(np.uint8)
            full = _stack_1d([prof, 255 - prof], ax, width, height)
            frames.extend(full)
            roles.extend([f"gray_{ax}{b}", f"gray_{ax}{b}_inv"])
    if white_black:
        frames.extend(
            [np.full((height, width), 255, np.uint8), np.zeros((height, width), np.uint8)]
        )
        roles.extend(["white", "black"])
    return PatternSet(np.stack(frames), "gray", axis, tuple(roles), bits=tuple(bits_out))


def _default_periods(n: int) -> tuple[float, ...]:
    periods = [float(n)]
    while periods[-1] / 8 >= 16:
        periods.append(periods[-1] / 8)
    return tuple(periods)


def _phase(
    width: int, height: int, axis: str, periods_px: tuple[float, ...] | None, steps: int
) -> PatternSet:
    n = width if axis == "x" else height
    periods = _default_periods(n) if periods_px is None else tuple(float(p) for p in periods_px)
    if not periods or any(not (p >= 2) for p in periods):
        raise InputError(f"`periods_px` must be periods >= 2 px; got {periods_px!r}.")
    if periods[0] < n:
        raise InputError(
            f"the first (coarsest) of `periods_px` must be >= the projector's {n} px so the "
            f"phase is absolute; got {periods[0]:g}."
        )
    if steps < 3:
        raise InputError(f"`steps` must be >= 3 for N-step phase shifting; got {steps!r}.")
    c = (n - 1) / 2.0
    j = np.arange(n)
    rows, roles = [], []
    for p in periods:
        for k in range(steps):
            phi = 2 * np.pi * (j - c) / p + 2 * np.pi * k / steps
            rows.append(np.rint(127.5 + 127.5 * np.cos(phi)))
            roles.append(f"phase_p{p:g}_s{k}")
    return PatternSet(
        _stack_1d(rows, axis, width, height),
        "phase",
        axis,
        tuple(roles),
        period_px=periods,
        steps=steps,
    )


def make_patterns(
    width: int,
    height: int,
    *,
    scheme: str = "seed",
    bits: int | None = None,
    axis: str = "x",
    stripe_px: float | None = None,
    periods_px: tuple[float, ...] | None = None,
    steps: int | None = None,
    white_black: bool | None = None,
) -> PatternSet:
    """Make a projector pattern set.

    Parameters
    ----------
    width, height : int
        Projector resolution in pixels.
    scheme : {"seed", "gray", "phase"}
        See the module notes.
    bits : int, optional
        Seed: binary-code bits (default 7, the seed's 2⁶…2⁰; fewer when the part
        is small, as the seed notes). Gray: bits per axis (default
        ``ceil(log2(n))``, as OpenCV). Not used by ``"phase"``.
    axis : {"x", "y"} or "xy"
        Coding direction; ``"xy"`` for Gray code only.
    stripe_px : int, optional
        Seed only: ``2^0`` stripe width, even (default the smallest even width
        whose ``2^bits`` stripes cover the projector).
    periods_px : tuple of float, optional
        Phase only: periods, coarsest first; the first must be >= the projector
        extent (default: extent, then /8 while the period stays >= 16 px).
    steps : int, optional
        Phase only: steps per period (default 4).
    white_black : bool, optional
        Gray only: append a white and a black frame (default False).

    Returns
    -------
    PatternSet

    Raises
    ------
    InputError
        Unknown scheme or axis, an option that does not apply to the scheme, or
        values that cannot code the projector.

    Examples
    --------
    >>> ps = make_patterns(1024, 768)
    >>> ps.n_patterns, ps.stack.shape, ps.stripe_px, ps.roles[7:]
    (10, (10, 768, 1024), 8.0, ('bit0_inv', 'bit0_shift90', 'bit0_shift270'))
    """
    check_choice(scheme, SCHEMES, "scheme")
    check_choice(axis, ("x", "y", "xy"), "axis")
    for name, value in (("width", width), ("height", height)):
        if (
            isinstance(value, bool)
            or not isinstance(value, int | float | np.integer | np.floating)
            or not math.isfinite(value)
            or int(value) != value
            or value < 2
        ):
            raise InputError(
                f"`{name}` must be an integer >= 2 (projector pixels); got {value!r}."
            )
    width, height = int(width), int(height)
    # about 2.5 bytes per pixel and pattern at the peak (measured); Gray xy has the most
    frames = {
        "seed": 10,
        "gray": 4 * math.ceil(math.log2(max(width, height))) + 2,
        "phase": (steps if isinstance(steps, int) and steps > 0 else 4)
        * (len(periods_px) if isinstance(periods_px, tuple | list) and periods_px else 3),
    }[scheme]
    check_memory(
        2.5 * frames * width * height,
        f"a {width} x {height} px {scheme} pattern set",
        "give the projector's resolution in pixels (width x height)",
    )
    if axis == "xy" and scheme != "gray":
        raise InputError(f"`axis='xy'` is only available for scheme 'gray'; got {scheme!r}.")
    unused = {
        "seed": ("periods_px", "steps", "white_black"),
        "gray": ("stripe_px", "periods_px", "steps"),
        "phase": ("bits", "stripe_px", "white_black"),
    }[scheme]
    given = {
        "bits": bits,
        "stripe_px": stripe_px,
        "periods_px": periods_px,
        "steps": steps,
        "white_black": white_black,
    }
    for name in unused:
        if given[name] is not None:
            raise InputError(f"`{name}` does not apply to scheme {scheme!r}; leave it unset.")
    if bits is not None and (int(bits) != bits or not 1 <= bits <= 16):
        raise InputError(f"`bits` must be an integer in [1, 16]; got {bits!r}.")
    if scheme == "seed":
        return _seed(width, height, axis, 7 if bits is None else int(bits), stripe_px)
    if scheme == "gray":
        return _gray(width, height, axis, None if bits is None else int(bits), bool(white_black))
    return _phase(width, height, axis, periods_px, 4 if steps is None else int(steps))
