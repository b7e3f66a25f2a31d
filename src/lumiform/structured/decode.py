"""Decode captured structured-light frames into projector coordinates per camera pixel.

One entry point, :func:`decode`, dispatched on ``patterns.scheme``:

``"seed"``
    The seed's hybrid pipeline (``seeds/001``, §2.2 and §3): average intensity
    ``A`` and modulation ``B`` from the four ``2^0`` frames (Eq. 5); stripe
    boundaries at the sub-pixel zero crossings of ``2^0 − anti-phase 2^0``; a
    code map constant between boundaries (each stripe segment takes the
    majority vote of its pixels for every higher bit, weighted by the distance
    from the boundary, which is how the anti-phase pattern corrects the code
    errors near boundaries of the seed's Fig. 2(c)); the wrapped phase (Eq. 6);
    code-guided unwrapping with the hazard-region correction (as
    :func:`~lumiform.structured.unwrap.unwrap_code_guided`, fused in the kernel).
``"gray"``
    Each bit is ``pattern > inverse`` (as OpenCV's ``GrayCodePattern``); Gray to
    binary gives the integer projector pixel. A pixel is valid when all bits
    but one of each axis have ``|pattern − inverse|`` above the threshold: the
    one weak bit is the bit whose edge the pixel sees, and neighbouring Gray
    codes differ in it only (so the pixel is off by one at most), where
    OpenCV rejects the pixel. One compiled pass over the rows
    (:func:`lumiform.structured._kernels.gray_rows`, two threads) reads each
    frame once.
``"phase"``
    N-step phase per period, then temporal unwrapping
    (:func:`~lumiform.structured.unwrap.unwrap_temporal`).

The binary ``2^0`` frames are square waves; Eq. 6 on square waves carries an
error of up to ~0.3 rad from the 3rd and 5th harmonics (they alias onto the
fundamental in 4-step phase shifting). The seed "filtered out the higher
frequency components in the frequency domain"; here the four ``2^0`` frames are
low-pass filtered along the coding axis by two box filters of width P/3 and P/5
(P the ``2^0`` period in camera pixels), whose zeros fall on the 3rd and 5th
harmonics. A short spatial filter (about half a period) instead of a global
FFT keeps a depth edge from spreading beyond half a period. P is the strongest
peak of the ``2^0 − anti-phase`` row spectra (24 rows) unless `lowpass` gives it.

The seed decoder runs as compiled passes over blocks of rows
(:mod:`lumiform.structured._kernels`, numba, two threads): one decodes, marks
coordinate jumps down the columns and, with ``model=``, computes the Eq. 4
height; a short serial pass adds the jumps across the blocks' seams; the last
invalidates near the jumps and erodes by the filter reach. Pixels whose filter
support reaches a saturated or dark pixel, and pixels near a jump of the
decoded coordinate larger than `jump_px` (a depth edge: the filter and the
camera mix both sides; or a wrong stripe order) are invalid.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.fft

from lumiform._checks import check_positive, shape_str
from lumiform.errors import InputError
from lumiform.structured import _kernels
from lumiform.structured.gamma import ResponseCurve
from lumiform.structured.patterns import SCHEMES, PatternSet
from lumiform.structured.triangulate import ReferencePlaneModel
from lumiform.structured.unwrap import unwrap_temporal

__all__ = ["DecodeResult", "decode"]


@dataclass(frozen=True)
class DecodeResult:
    """Projector coordinates per camera pixel and the decoding diagnostics.

    Attributes
    ----------
    projector_px : numpy.ndarray, float64, shape (H, W) or (2, H, W)
        Projector coordinate along the coding axis (pixel ``j`` centred at ``j``),
        NaN where invalid. For Gray ``axis="xy"``: ``[0]`` columns, ``[1]`` rows.
    code : numpy.ndarray of int32, shape like `projector_px`
        Seed: stripe code; Gray: decoded integer pixel; phase: fringe order of the
        finest period. −1 where invalid.
    wrapped_phase : numpy.ndarray or None, shape (H, W)
        Seed: Eq. 6 phase of the ``2^0`` period; phase: finest period. Radians.
    phase : numpy.ndarray or None, shape (H, W)
        Unwrapped (absolute) phase, radians, NaN where invalid. Seed: computed
        from `projector_px` on first access, ``π (u + ½) / s − 3π/2`` (``s`` the
        stripe width in projector px; the decoder's own value to ~1e-13 rad),
        so a decode does not write another full-size float64 map.
    modulation : numpy.ndarray, shape (H, W)
        Quality: modulation ``B`` (seed Eq. 5; phase: smallest over periods;
        Gray: half the second-smallest ``|pattern − inverse|`` of each axis), in
        capture units.
    average : numpy.ndarray, shape (H, W)
        Average intensity ``A`` (mean of the coding frames), capture units.
    valid, saturated, dark : numpy.ndarray of bool, shape (H, W)
        ``valid`` = not saturated, not dark, modulation above threshold, decoded
        in range.
    boundaries_px : numpy.ndarray or None, shape (H, W)
        Seed only: at ``[r, c]`` the sub-pixel camera position (along the coding
        axis) of a stripe boundary between pixels ``c`` and ``c + 1``, else NaN.
    hazard : numpy.ndarray of bool or None
        Seed only: pixels treated as hazard region.
    scheme, axis : str
    height_mm : numpy.ndarray or None, float64, shape (H, W)
        Seed only, when ``decode(..., model=)`` is given: height above the
        reference plane (seed Eq. 4, as
        :func:`~lumiform.structured.height_from_reference_plane`), mm, NaN where
        invalid; computed in the decoder's last pass.
    """

    projector_px: np.ndarray
    code: np.ndarray
    wrapped_phase: np.ndarray | None
    _phase: np.ndarray | None
    modulation: np.ndarray
    average: np.ndarray
    valid: np.ndarray
    saturated: np.ndarray
    dark: np.ndarray
    boundaries_px: np.ndarray | None
    hazard: np.ndarray | None
    scheme: str
    axis: str
    height_mm: np.ndarray | None = None
    # seed: (scale, offset) of phase = (projector_px + ½)·scale − offset
    _phase_from_px: tuple[float, float] | None = None

    @property
    def phase(self) -> np.ndarray | None:
        """Unwrapped (absolute) phase, radians, NaN where invalid (see the class notes)."""
        if self._phase is None and self._phase_from_px is not None:
            scale, offset = self._phase_from_px
            phase = (self.projector_px + 0.5) * scale - offset
            object.__setattr__(self, "_phase", phase)  # computed once, then kept
        return self._phase


def _frames(captures: Any, patterns: PatternSet) -> np.ndarray:
    if not isinstance(patterns, PatternSet):
        raise InputError(
            f"`patterns` must be a PatternSet from make_patterns; got {type(patterns).__name__}."
        )
    if isinstance(captures, list | tuple):
        shapes = {np.shape(c) for c in captures}
        if len(shapes) > 1:
            raise InputError(
                f"the capture frames differ in size ({sorted(shapes)}): every frame must come "
                "from the same camera at the same resolution."
            )
    arr = np.asarray(captures)
    if arr.dtype.kind not in "biuf":
        raise InputError(f"`captures` must be a real numeric array; got dtype {arr.dtype}.")
    if arr.ndim != 3 or arr.shape[0] != patterns.n_patterns:
        raise InputError(
            f"`captures` must have shape (N, H, W) with N = {patterns.n_patterns} frames for "
            f"this {patterns.scheme!r} pattern set (roles {patterns.roles[0]!r} … "
            f"{patterns.roles[-1]!r}); got {shape_str(arr.shape)}."
        )
    if arr.shape[1] < 2 or arr.shape[2] < 2:
        raise InputError(f"`captures` frames must be at least 2x2; got {shape_str(arr.shape)}.")
    if arr.dtype.kind == "f" and not np.isfinite(arr).all():
        raise InputError("`captures` holds NaN or infinite values; replace or mask them.")
    return arr


def _f32(frame: np.ndarray) -> np.ndarray:
    return np.asarray(frame, dtype=np.float32)


def _groups(ps: PatternSet) -> list[list[int]]:
    """Groups of frames whose sums are the same light at every pixel (when in order)."""
    if ps.scheme == "seed":
        return [
            [ps.index("bit0"), ps.index("bit0_inv")],
            [ps.index("bit0_shift90"), ps.index("bit0_shift270")],
        ]
    if ps.scheme == "gray":
        pairs = [r for r in ps.roles if r.startswith("gray_") and not r.endswith("_inv")]
        return [[ps.index(r), ps.index(r + "_inv")] for r in pairs]
    steps = int(ps.steps or 0)
    return [[ps.index(f"phase_p{p:g}_s{k}") for k in range(steps)] for p in ps.period_px]


def _check_order(arr: np.ndarray, ps: PatternSet, full_scale: float, dark_thr: float) -> None:
    """Refuse captures that do not fit the pattern set's structure (wrong set or order).

    Complementary frames (a pattern and its inverse; the phase steps of one
    period) add up to the same light at every pixel. On a sparse grid of lit,
    unsaturated pixels the spread of those sums across the groups must stay
    well below the fringe contrast; a shuffled or foreign sequence breaks it.
    """
    groups = _groups(ps)
    if len(groups) < 2:
        return
    step = max(1, min(arr.shape[1], arr.shape[2]) // 64)
    sub = arr[:, ::step, ::step].astype(np.float64)
    lit = (sub.max(axis=0) >= dark_thr * full_scale) & (sub.max(axis=0) < full_scale)
    if lit.sum() < 16:
        return  # nothing to judge: the decoder reports dark / saturated frames
    means = np.stack([sub[g].mean(axis=0) for g in groups])[:, lit]
    contrast = np.stack([np.ptp(sub[g], axis=0) for g in groups])[:, lit].mean(axis=0)
    spread = np.minimum(means.std(axis=0) / np.maximum(contrast, 1e-9 * full_scale), 1.0)
    if spread.mean() > 0.1:  # in order: 0.004–0.007 measured (plane, face)
        names = [[ps.roles[i] for i in g] for g in groups[:2]]
        raise InputError(
            f"the captures do not match this {ps.scheme!r} pattern set in its order: frames "
            f"{names[0]} and {names[1]} should add up to the same light at every pixel, but "
            f"they differ by {spread.mean():.0%} of the fringe contrast on average. Check "
            f"that the frames are in the order of `patterns.roles` ({ps.roles[0]!r} first) "
            "and come from this pattern set."
        )


def _estimate_period(diff: np.ndarray) -> float:
    spec = np.abs(scipy.fft.rfft(diff - diff.mean(axis=-1, keepdims=True), axis=-1, workers=2))
    power = (spec**2).sum(axis=0)
    power[0] = 0.0
    k = int(np.argmax(power))
    if k < 2:
        raise InputError(
            "cannot find the 2^0 fringe period in the captures (fewer than 2 periods across "
            "the image, or no fringes); pass `lowpass=` the 2^0 period in camera pixels."
        )
    return diff.shape[-1] / k


def _decode_seed(
    arr: np.ndarray,
    ps: PatternSet,
    full_scale: float,
    min_mod: float,
    dark_thr: float,
    lowpass: float | str | None,
    hazard_px: float,
    jump_px: float | None,
    model: ReferencePlaneModel | None,
    cam_axis: str,
) -> dict[str, Any]:
    bits = ps.bits[0]
    roles = [f"bit{b}" for b in range(bits - 1, 0, -1)]
    roles += ["bit0", "bit0_shift90", "bit0_inv", "bit0_shift270"]
    idx = np.array([ps.index(role) for role in roles], dtype=np.int64)
    if arr.dtype not in (np.uint8, np.uint16, np.float32, np.float64):
        arr = arr.astype(np.float64)
    period = 0.0
    if lowpass == "auto":
        rows = np.linspace(0, arr.shape[1] - 1, min(arr.shape[1], 24)).astype(int)
        i1 = arr[idx[-4]][rows].astype(np.float64)
        i3 = arr[idx[-2]][rows].astype(np.float64)
        lit = np.maximum(i1, i3)
        if ((lit < dark_thr * full_scale) | (lit >= full_scale)).all():
            period = 0.0  # nothing to filter: every pixel ends up dark or saturated
        else:
            period = _estimate_period(i1 - i3)
    elif lowpass is not None:
        period = float(lowpass)
    shape = arr.shape[1:]
    out = {
        "coord": np.empty(shape, np.float64),
        "code": np.empty(shape, np.int32),
        "wrapped": np.empty(shape, np.float32),
        "modulation": np.empty(shape, np.float32),
        "average": np.empty(shape, np.float32),
        "valid": np.empty(shape, bool),
        "saturated": np.empty(shape, bool),
        "dark": np.empty(shape, bool),
        "boundaries": np.empty(shape, np.float32),
        "hazard": np.empty(shape, bool),
    }
    jump = float(ps.stripe_px or 0.0) / 2.0 if jump_px is None else float(jump_px)
    # jumps across the rows (camera blur mixes two depths there) are marked in
    # the decoding pass within each block of rows, then across the block seams;
    # Eq. 4 when a model is given, in the same pass
    n_blocks = min(shape[0], 64)
    flags = np.empty(shape, np.uint8) if jump > 0 else np.empty((1, 1), np.uint8)
    with_height = model is not None
    out["height"] = np.empty(shape if with_height else (1, 1), np.float64)
    m = model if model is not None else ReferencePlaneModel(1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0)
    params = [m.L_mm, m.t_mm, m.d_mm, m.proj_origin_px, m.proj_pitch_mm]
    params += [m.cam_origin_px, m.cam_pitch_mm]
    _kernels.seed_rows(
        arr,
        idx,
        bits,
        float(full_scale),
        float(min_mod * full_scale),
        float(dark_thr * full_scale),
        period,
        1,
        float(hazard_px),
        12,
        float(ps.stripe_px or 0.0),
        float(ps.extent_px(ps.axis)),
        jump,
        out["coord"],
        out["code"],
        out["wrapped"],
        out["modulation"],
        out["average"],
        out["valid"],
        out["saturated"],
        out["dark"],
        out["boundaries"],
        out["hazard"],
        n_blocks,
        flags,
        with_height,
        tuple(float(v) for v in params),
        (m.axis == "x") == (cam_axis == "x"),
        out["height"],
    )
    if jump > 0:
        _kernels.seam_jump_flags(out["coord"], out["valid"], jump, flags, n_blocks)
    # then the erosion by the filter reach (an invalid pixel may be another
    # surface: the filter mixed it in): one more pass over the rows
    reach = int(np.ceil(0.5 * (period / 3.0 + period / 5.0))) if period > 0 else 0
    _kernels.finish_rows(
        out["coord"],
        out["valid"],
        out["code"],
        flags,
        jump > 0,
        2,
        reach,
        with_height,
        out["height"],
    )
    if not with_height:
        out["height"] = None
    out["phase"] = None  # from the coordinate, on access (DecodeResult.phase)
    return out


def _decode_gray(
    arr: np.ndarray, ps: PatternSet, full_scale: float, min_mod: float, dark_thr: float
) -> dict[str, Any]:
    # one compiled pass over the rows (lumiform.structured._kernels.gray_rows)
    if arr.dtype not in (np.uint8, np.uint16, np.float32, np.float64):
        arr = arr.astype(np.float32)
    n_axes = len(ps.axis)
    shape = (n_axes, *arr.shape[1:])
    pairs = np.array(
        [
            (ps.index(f"gray_{ax}{b}"), ps.index(f"gray_{ax}{b}_inv"))
            for a, ax in enumerate(ps.axis)
            for b in range(ps.bits[a] - 1, -1, -1)
        ],
        dtype=np.int64,
    )
    out: dict[str, np.ndarray] = {
        "coord": np.empty(shape, np.float64),
        "code": np.empty(shape, np.int32),
        "modulation": np.empty(shape[1:], np.float64),
        "average": np.empty(shape[1:], np.float64),
        "valid": np.empty(shape[1:], bool),
        "saturated": np.empty(shape[1:], bool),
        "dark": np.empty(shape[1:], bool),
    }
    _kernels.gray_rows(
        arr,
        pairs,
        np.array(ps.bits, dtype=np.int64),
        np.array([ps.extent_px(ax) for ax in ps.axis], dtype=np.int64),
        np.float32(full_scale),
        np.float32(dark_thr * full_scale),
        np.float32(min_mod * full_scale),
        out["coord"],
        out["code"],
        out["modulation"],
        out["average"],
        out["valid"],
        out["saturated"],
        out["dark"],
    )
    if n_axes == 1:
        out["coord"], out["code"] = out["coord"][0], out["code"][0]
    return {**out, "wrapped": None, "phase": None, "boundaries": None, "hazard": None}


def _decode_phase(
    arr: np.ndarray, ps: PatternSet, full_scale: float, min_mod: float, dark_thr: float
) -> dict[str, Any]:
    steps = int(ps.steps or 0)
    shape = arr.shape[1:]
    wrapped, mods = [], []
    peak = np.zeros(shape, np.float32)
    total = np.zeros(shape, np.float64)
    saturated = np.zeros(shape, bool)
    delta = 2 * np.pi * np.arange(steps) / steps
    for p in ps.period_px:
        sin_sum = np.zeros(shape, np.float64)
        cos_sum = np.zeros(shape, np.float64)
        for k in range(steps):
            frame = _f32(arr[ps.index(f"phase_p{p:g}_s{k}")])
            np.maximum(peak, frame, out=peak)
            saturated |= frame >= full_scale
            total += frame
            sin_sum += np.sin(delta[k]) * frame
            cos_sum += np.cos(delta[k]) * frame
        wrapped.append(np.arctan2(-sin_sum, cos_sum))
        mods.append(2.0 / steps * np.hypot(sin_sum, cos_sum))
    modulation = np.min(mods, axis=0)
    phase = unwrap_temporal(np.stack(wrapped), ps.period_px)
    n = ps.extent_px(ps.axis)
    coord = (n - 1) / 2.0 + phase * ps.period_px[-1] / (2 * np.pi)
    dark = peak < dark_thr * full_scale
    ok = ~saturated & ~dark & (modulation >= min_mod * full_scale)
    ok &= (coord > -1.0) & (coord < n)
    order = np.rint((phase - wrapped[-1]) / (2 * np.pi)).astype(np.int64)
    return {
        "coord": coord,
        "code": order,
        "wrapped": wrapped[-1],
        "phase": phase,
        "modulation": modulation,
        "average": total / (steps * len(ps.period_px)),
        "valid": ok,
        "saturated": saturated,
        "dark": dark,
        "boundaries": None,
        "hazard": None,
    }


def decode(
    captures: Any,
    patterns: PatternSet,
    /,
    *,
    full_scale: float | None = None,
    min_modulation: float = 0.02,
    dark_threshold: float = 0.05,
    lowpass: float | str | None = None,
    hazard_px: float | None = None,
    camera_axis: str | None = None,
    response: ResponseCurve | None = None,
    jump_px: float | None = None,
    model: ReferencePlaneModel | None = None,
) -> DecodeResult:
    """Decode captures of a pattern set into projector coordinates per camera pixel.

    Parameters
    ----------
    captures : numpy.ndarray, shape (N, H, W)
        One camera frame per pattern, in the pattern set's order; any real dtype.
    patterns : PatternSet
        The set that was projected (from :func:`make_patterns`).
    full_scale : float, optional
        Camera full scale (saturation level), in capture units; default the
        integer dtype's maximum, 1.0 for floats. Pass 4095 for 12-bit data in
        uint16.
    min_modulation : float
        Smallest modulation for a valid pixel, as a fraction of `full_scale`.
    dark_threshold : float
        A pixel whose brightest coding frame stays below this fraction of
        `full_scale` is dark (invalid). With the seed's low-pass filter the
        half period at each row end counts as dark too (the filter rings there).
    lowpass : "auto", float or None
        Seed only: low-pass filter the ``2^0`` frames before Eq. 5/6 (see the
        module notes); ``"auto"`` (default) finds the period, a number gives
        the ``2^0`` period in camera pixels, ``"off"`` skips the filter (for
        already sinusoidal, well-blurred captures).
    hazard_px : float, optional
        Seed only: pixels closer than this to a stripe boundary are the hazard
        region (default 1.5).
    camera_axis : {"x", "y"}, optional
        Seed only: camera direction along which the stripes are crossed
        (default the pattern axis): boundaries, segments and the hazard fit run
        along it.
    jump_px : float, optional
        Seed only: neighbouring pixels (along either camera axis) whose
        projector coordinates differ by more than this many projector pixels
        mark a depth discontinuity or a stripe-order error; the pixels there
        (within the filter support along the coding axis, 2 px across) are
        invalid. Default half a stripe; 0 turns the check off.
    response : ResponseCurve, optional
        Calibrated projector–camera response
        (:func:`~lumiform.structured.gamma.calibrate_response`): the captures are
        linearised first (:meth:`~lumiform.structured.gamma.ResponseCurve.linearize`
        with the calibration's black and white maps, in capture units), which
        removes the gamma waviness of phase decoding. Pixels saturated in any raw
        frame are then flagged saturated.
    model : ReferencePlaneModel, optional
        Seed only: also compute the height (seed Eq. 4, camera geometry for
        ``y_C``) in the decoder's last pass, into ``DecodeResult.height_mm``;
        the same values as
        :func:`~lumiform.structured.height_from_reference_plane` on
        ``projector_px``, without another pass over the image.

    Returns
    -------
    DecodeResult

    Raises
    ------
    InputError
        Wrong number of frames, a non-PatternSet, non-finite values, an option
        that does not apply to the scheme, or no valid pixel at all (all dark,
        all saturated or no modulation — the message gives the counts).

    Examples
    --------
    >>> from lumiform.structured import make_patterns
    >>> ps = make_patterns(64, 4, scheme="gray")
    >>> res = decode(ps.stack, ps)
    >>> res.projector_px[0, :5].tolist()
    [0.0, 1.0, 2.0, 3.0, 4.0]
    """
    arr = _frames(captures, patterns)
    scheme = patterns.scheme
    if scheme not in SCHEMES:
        raise InputError(
            f"cannot decode a {scheme!r} pattern set; decode() knows {list(SCHEMES)} (make the "
            "set with make_patterns)."
        )
    if scheme != "seed":
        for name, value in (("lowpass", lowpass), ("hazard_px", hazard_px), ("jump_px", jump_px)):
            if value is not None:
                raise InputError(f"`{name}` applies to scheme 'seed' only; got {scheme!r}.")
        if camera_axis is not None:
            raise InputError(f"`camera_axis` applies to scheme 'seed' only; got {scheme!r}.")
        if model is not None:
            raise InputError(
                f"`model` (height in the decoder) applies to scheme 'seed' only; got {scheme!r}: "
                "call height_from_reference_plane on `projector_px`."
            )
    if model is not None and not isinstance(model, ReferencePlaneModel):
        raise InputError(f"`model` must be a ReferencePlaneModel; got {type(model).__name__}.")
    if full_scale is None:
        fs = float(np.iinfo(arr.dtype).max) if arr.dtype.kind in "iu" else 1.0
        if arr.dtype == bool:
            fs = 1.0
    else:
        fs = check_positive(full_scale, "full_scale")
    min_mod = check_positive(min_modulation, "min_modulation", allow_zero=True)
    dark_thr = check_positive(dark_threshold, "dark_threshold", allow_zero=True)
    raw_saturated = None
    if response is not None:
        if not isinstance(response, ResponseCurve):
            raise InputError(
                "`response` must be a ResponseCurve from calibrate_response; got "
                f"{type(response).__name__}."
            )
        raw_saturated = (arr >= fs).any(axis=0)
        arr = np.nan_to_num(response.linearize(arr, capture_units=True), nan=0.0)
    _check_order(arr, patterns, fs, dark_thr)
    if scheme == "seed":
        lp: float | str | None = "auto" if lowpass is None else lowpass
        if lp == "off":
            lp = None
        elif lp != "auto":
            if isinstance(lp, str) or lp is None:
                raise InputError(
                    f"`lowpass` must be 'auto', 'off' or a period in camera px; got {lp!r}."
                )
            lp = check_positive(float(lp), "lowpass")
        hz = 1.5 if hazard_px is None else check_positive(hazard_px, "hazard_px", allow_zero=True)
        cam_axis = patterns.axis if camera_axis is None else camera_axis
        if cam_axis not in ("x", "y"):
            raise InputError(f"`camera_axis` must be 'x' or 'y'; got {camera_axis!r}.")
        work = arr if cam_axis == "x" else np.swapaxes(arr, 1, 2)
        jp = None if jump_px is None else check_positive(jump_px, "jump_px", allow_zero=True)
        out = _decode_seed(work, patterns, fs, min_mod, dark_thr, lp, hz, jp, model, cam_axis)
        if cam_axis == "y":
            out = {k: (v.T if isinstance(v, np.ndarray) else v) for k, v in out.items()}
    elif scheme == "gray":
        out = _decode_gray(arr, patterns, fs, min_mod, dark_thr)
    else:
        out = _decode_phase(arr, patterns, fs, min_mod, dark_thr)
    if raw_saturated is not None:
        out["saturated"] = out["saturated"] | raw_saturated
        out["valid"] = out["valid"] & ~raw_saturated
        if out.get("height") is not None:
            out["height"] = np.where(out["valid"], out["height"], np.nan)
    valid = out["valid"]
    if not valid.any():
        raise InputError(
            f"no pixel could be decoded: {int(out['dark'].sum())} dark, "
            f"{int(out['saturated'].sum())} saturated of {valid.size}; the rest have "
            f"modulation below {min_mod:g} of full scale {fs:g}. Check the exposure, the "
            "projector and the frame order."
        )
    if scheme in ("seed", "gray") and raw_saturated is None:  # the kernel marked them
        coord, code, phase = out["coord"], out["code"], out["phase"]
    else:
        coord = np.where(valid, out["coord"], np.nan)
        code = np.where(valid, out["code"], -1).astype(np.int32)
        phase = None if out["phase"] is None else np.where(valid, out["phase"], np.nan)
    stripe = float(patterns.stripe_px or 0.0)
    return DecodeResult(
        projector_px=coord,
        code=code,
        wrapped_phase=out["wrapped"],
        _phase=phase,
        modulation=out["modulation"],
        average=out["average"],
        valid=valid,
        saturated=out["saturated"],
        dark=out["dark"],
        boundaries_px=out["boundaries"],
        hazard=out["hazard"],
        scheme=scheme,
        axis=patterns.axis,
        height_mm=out.get("height"),
        _phase_from_px=(np.pi / stripe, 1.5 * np.pi) if scheme == "seed" else None,
    )
