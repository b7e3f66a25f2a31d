"""One call that measures a height map for the command line: ``lumiform measure``.

:func:`measure_report` applies the ISO 25178 operator chain — F-operator (form
removal over the whole area by default), S-filter λs, L-filter λc (linear Gaussian
or robust), an edge zone left out against filter end effects — takes a line or band
profile (optional), computes the requested parameter groups, and returns plain
numbers, strings and lists (JSON-ready: NaN becomes ``None``). ``conditions``
states every operator, the pixel size, the evaluation area and the conventions;
``parameters`` lists ``{group, symbol, value, unit}`` rows in the chosen unit
(lengths in µm or mm; Sdr, Smr1, Smr2, Rmr in %; Std in degrees; Spd per mm²).
The per-group sections keep the values in mm with the unit in each key.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

from lumiform._checks import check_choice, check_positive
from lumiform.errors import InputError
from lumiform.measure.areal import areal_parameters
from lumiform.measure.features import feature_parameters
from lumiform.measure.filters import filter_state, gaussian_filter, robust_gaussian_filter
from lumiform.measure.fits import flatness
from lumiform.measure.form import remove_form
from lumiform.measure.leveling import level_plane
from lumiform.measure.processing import _check_heightmap, crop
from lumiform.measure.profile_parameters import profile_parameters
from lumiform.measure.profiles import band_profile
from lumiform.measure.spatial import spatial_parameters
from lumiform.measure.volume import volume
from lumiform.types import HeightMap

__all__ = ["CONVENTIONS", "PARAMETER_GROUPS", "UNITS", "measure_report", "scale_limited"]

#: Parameter groups :func:`measure_report` can compute.
PARAMETER_GROUPS = ("features", "flatness", "iso21920", "iso25178", "spatial", "volume")

#: Output units of lengths.
UNITS = ("um", "mm")

#: The conventions behind the numbers, stated in every report.
CONVENTIONS = {
    "reference": "heights relative to the mean of the valid heights after the operators",
    "Sdq": "two-point differences between neighbouring pixels, each axis over its own pairs",
    "Sdr": "ISO 25178-2:2021 Eq. D.15: each cell's two triangulations averaged",
    "Sk": "ISO 13565-2 least-squares line in the 40 % window of least secant slope",
    "Smr": "fraction at or above the height (a plateau at the height counts whole)",
    "Sal/Str": "unbiased FFT autocorrelation, s = 0.2, lags up to half the map",
    "Std": "direction of the lay, degrees counter-clockwise from +x, y up",
    "features": "watershed, Wolf pruning 5 % of Sz; Spd, Spc, S5p, S5v all motifs; "
    "Sha, Sda closed motifs",
    "profile": "ISO 21920-2; least-squares line, Gaussian λs/λc (ISO 16610-21), λc/2 left "
    "out at each end, Rz over λc sections, Rdq seven-point slope, Rsm 10 % Rz "
    "discrimination, Rmr at the mean line",
}

_UNIT_SUFFIX = {"mm": "_mm", "mm³/mm²": "_mm3_per_mm2", "1": ""}
_PERCENT = {"Sdr", "Smr1", "Smr2"}


def _plain(value: float) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None


def _row(group: str, symbol: str, value: float, unit: str, target: str) -> dict[str, Any]:
    """One parameter row converted to the output unit."""
    scale = 1000.0 if target == "um" else 1.0
    if symbol in _PERCENT or symbol.endswith("mr"):
        out, shown = 100.0 * value, "%"
    elif unit in ("mm", "mm³/mm²"):
        out, shown = value * scale, ("µm" if target == "um" else "mm")
        if unit == "mm³/mm²":
            shown = f"{shown}³/{shown}²"
    elif unit == "mm²":
        out, shown = value * scale**2, ("µm²" if target == "um" else "mm²")
    elif unit == "1/mm":
        out, shown = value / scale, ("1/µm" if target == "um" else "1/mm")
    else:
        out, shown = value, unit
    return {"group": group, "symbol": symbol, "value": _plain(out), "unit": shown}


def scale_limited(
    heightmap: HeightMap,
    /,
    *,
    form: str = "plane",
    ls_mm: float | None = None,
    lc_mm: float | None = None,
    robust: bool = False,
    edge_mm: float = 0.0,
) -> tuple[HeightMap, dict[str, Any]]:
    """F-operator, S-filter, L-filter and edge zone, in ISO 25178 order.

    Parameters
    ----------
    heightmap : HeightMap
        The measured map.
    form : str
        F-operator: ``"plane"`` (least squares over the whole area), ``"poly:N"``,
        ``"sphere"``, ``"cylinder"`` or ``"none"``
        (:func:`lumiform.measure.remove_form`).
    ls_mm, lc_mm : float, optional
        S-filter λs and L-filter λc in mm (ISO 16610-61 Gaussian).
    robust : bool
        The L-filter is the ISO 16610-71 robust Gaussian regression filter.
    edge_mm : float
        Width left out along every side after filtering (the filters' end effects
        reach λc from the border).

    Returns
    -------
    surface : HeightMap
        The scale-limited surface (cropped by the edge zone).
    conditions : dict
        The operators applied, in plain data.

    Raises
    ------
    InputError
        Bad options, `robust` without λc, an edge zone that leaves no pixel.

    Examples
    --------
    >>> import numpy as np
    >>> from lumiform._grid import grid_mm
    >>> x, y = grid_mm((100, 120), (0.01, 0.01))
    >>> hm = HeightMap(0.1 * x + 0.001 * np.sin(2 * np.pi * x / 0.1), (0.01, 0.01))
    >>> sl, cond = scale_limited(hm, lc_mm=0.25, edge_mm=0.25)
    >>> sl.shape, cond["filter_state"]
    ((50, 70), 'L=0.25 mm')
    """
    hm = _check_heightmap(heightmap)
    if robust and lc_mm is None:
        raise InputError("`robust` applies to the L-filter; give `lc_mm` as well.")
    edge = check_positive(edge_mm, "edge_mm", allow_zero=True)
    removed = remove_form(hm, form)
    out = removed.heightmap
    if ls_mm is not None:
        out = gaussian_filter(out, ls_mm, kind="lowpass")
    if lc_mm is not None:
        out = (
            robust_gaussian_filter(out, lc_mm)
            if robust
            else gaussian_filter(out, lc_mm, kind="highpass")
        )
    if edge > 0:
        half_w, half_h = out.extent_mm[0] / 2 - edge, out.extent_mm[1] / 2 - edge
        if half_w <= 0 or half_h <= 0:
            raise InputError(
                f"`edge_mm` = {edge_mm!r} leaves no pixel of the {out.extent_mm[0]:g} × "
                f"{out.extent_mm[1]:g} mm map; use a smaller edge zone."
            )
        out = crop(out, x_mm=(-half_w, half_w), y_mm=(-half_h, half_h))
    record = (out.meta.get("filter") or {}) if out.meta else {}
    conditions = {
        "form": str(form),
        "form_rms_mm": _plain(removed.rms_mm),
        "S_filter_mm": None if ls_mm is None else float(ls_mm),
        "L_filter_mm": None if lc_mm is None else float(lc_mm),
        "filter_state": filter_state(out),
        "filter_standard": record.get("standard"),
        "edge_mm": edge,
        "pixel_size_mm": list(out.pixel_size_mm),
        "evaluation_area_mm": list(out.extent_mm),
        "n_valid_pixels": int(out.mask.sum()),
    }
    return out, conditions


def measure_report(
    heightmap: HeightMap,
    /,
    *,
    profile: Any = None,
    band_width_mm: float = 0.0,
    params: Iterable[str] = ("iso25178",),
    level: bool = True,
    form: str = "plane",
    ls_mm: float | None = None,
    lc_mm: float | None = None,
    robust: bool = False,
    edge_mm: float = 0.0,
    unit: str = "um",
) -> dict[str, Any]:
    """Measure a height map: operators, a profile and parameter groups, as plain data.

    Parameters
    ----------
    heightmap : HeightMap
        The map (z in mm).
    profile : (x0, y0, x1, y1), optional
        Profile end points in mm (x right, y up, 0 at the image centre), taken on the
        form-removed map (before the areal filters).
    band_width_mm : float
        Width of the profile's averaging band (0: a line profile). Only with `profile`.
    params : iterable of str
        Groups from :data:`PARAMETER_GROUPS`: ``"iso25178"`` (height, hybrid,
        functional and volume parameters), ``"spatial"`` (Sal, Str, Std),
        ``"features"`` (Spd, Spc, S5p, S5v, S10z, Sha, Sda), ``"iso21920"`` (profile
        parameters of `profile`, with the same λs and λc as 1-D filters),
        ``"flatness"`` (least squares and minimum zone of the form-removed map),
        ``"volume"`` (above and below the base: the plane through the border band,
        :func:`lumiform.measure.level_plane`, unless `level` is False).
    level : bool
        Apply the F-operator `form`; False is ``form="none"``.
    form : str
        F-operator (:func:`scale_limited`), fitted over the whole area.
    ls_mm, lc_mm : float, optional
        S- and L-filter cut-offs in mm.
    robust : bool
        Robust (ISO 16610-71) L-filter.
    edge_mm : float
        Edge zone left out after filtering, mm.
    unit : {"um", "mm"}
        Length unit of the ``parameters`` rows.

    Returns
    -------
    dict
        ``conditions`` (operators, pixel size, evaluation area, conventions),
        ``parameters`` (rows), ``shape_px``, ``pixel_size_mm``, ``n_valid_pixels``,
        ``leveling`` (the form removed, if any), ``profile`` (if given), and one
        section per group in `params`.

    Raises
    ------
    InputError
        No valid pixel, an unknown group or unit, a malformed profile, a band width or
        ``iso21920`` without a profile; and whatever the measurements raise.

    Examples
    --------
    >>> import numpy as np
    >>> from lumiform._grid import grid_mm
    >>> x, y = grid_mm((50, 50), (0.1, 0.1))
    >>> hm = HeightMap(0.001 * np.sin(2 * np.pi * x), (0.1, 0.1))
    >>> rep = measure_report(hm, profile=(-2, 0, 2, 0), level=False)
    >>> round(rep["iso25178"]["Sq_mm"], 6), rep["profile"]["n_samples"]
    (0.000707, 41)
    >>> row = rep["parameters"][1]
    >>> row["symbol"], round(row["value"], 4), row["unit"]
    ('Sq', 0.7071, 'µm')
    """
    hm = _check_heightmap(heightmap)
    groups = [str(g) for g in ([params] if isinstance(params, str) else params)]
    for group in groups:
        check_choice(group, PARAMETER_GROUPS, "params")
    check_choice(unit, UNITS, "unit")
    points = None
    if profile is not None:
        try:
            points = tuple(float(v) for v in profile)
        except (TypeError, ValueError):
            points = ()
        if len(points) != 4:
            raise InputError(
                f"`profile` must be four numbers x0, y0, x1, y1 in mm; got {profile!r}."
            )
    elif band_width_mm:
        raise InputError("`band_width_mm` applies to a profile; pass `profile` as well.")
    if "iso21920" in groups and points is None:
        raise InputError("the `iso21920` group measures a profile; pass `profile` as well.")
    form_used = form if level else "none"
    sl, conditions = scale_limited(
        hm, form=form_used, ls_mm=ls_mm, lc_mm=lc_mm, robust=robust, edge_mm=edge_mm
    )
    conditions["unit"] = unit
    conditions["conventions"] = dict(CONVENTIONS)
    formed = remove_form(hm, form_used)
    leveled = formed.heightmap
    rows: list[dict[str, Any]] = []
    report: dict[str, Any] = {
        "conditions": conditions,
        "parameters": rows,
        "shape_px": list(hm.shape),
        "pixel_size_mm": list(hm.pixel_size_mm),
        "n_valid_pixels": int(hm.mask.sum()),
    }
    if form_used != "none":
        report["leveling"] = {
            "method": f"least-squares {form_used}, whole area",
            "rms_mm": formed.rms_mm,
            **{k: v for k, v in formed.detail.items() if isinstance(v, int | float)},
        }
        if "slope_x" in formed.detail:
            slope = math.hypot(formed.detail["slope_x"], formed.detail["slope_y"])
            report["leveling"]["tilt_deg"] = math.degrees(math.atan(slope))
    if "iso25178" in groups:
        par = areal_parameters(sl)
        section: dict[str, Any] = {
            f"{symbol}{_UNIT_SUFFIX[u]}": _plain(value) for symbol, value, u in par.as_rows()
        }
        section["filter_state"] = par.filter_state
        section["n_pixels"] = par.n_pixels
        report["iso25178"] = section
        rows += [_row("iso25178", s, v, u, unit) for s, v, u in par.as_rows()]
    if "spatial" in groups:
        sp = spatial_parameters(sl)
        report["spatial"] = {
            "Sal_mm": _plain(sp.sal_mm),
            "Str": _plain(sp.str_),
            "Std_deg": _plain(sp.std_deg),
            "str_defined": sp.str_defined,
        }
        rows += [_row("spatial", s, v, u, unit) for s, v, u in sp.as_rows()]
    if "features" in groups:
        ft = feature_parameters(sl)
        report["features"] = {
            "Spd_per_mm2": _plain(ft.spd_per_mm2),
            "Spc_per_mm": _plain(ft.spc_per_mm),
            "S5p_mm": _plain(ft.s5p_mm),
            "S5v_mm": _plain(ft.s5v_mm),
            "S10z_mm": _plain(ft.s10z_mm),
            "Sha_mm2": _plain(ft.sha_mm2),
            "Sda_mm2": _plain(ft.sda_mm2),
            "n_hills": ft.n_hills,
            "n_dales": ft.n_dales,
        }
        rows += [_row("features", s, v, u, unit) for s, v, u in ft.as_rows()]
    if points is not None:
        x0, y0, x1, y1 = points
        prof = band_profile(leveled, (x0, y0), (x1, y1), width_mm=band_width_mm)
        valid = prof.z_mm[prof.valid]
        report["profile"] = {
            "start_mm": [x0, y0],
            "end_mm": [x1, y1],
            "band_width_mm": prof.band_width_mm,
            "length_mm": prof.length_mm,
            "n_samples": int(prof.z_mm.size),
            "n_valid": int(valid.size),
            "z_min_mm": _plain(valid.min()) if valid.size else None,
            "z_max_mm": _plain(valid.max()) if valid.size else None,
            "z_mean_mm": _plain(valid.mean()) if valid.size else None,
            "distance_mm": [float(v) for v in prof.distance_mm],
            "z_mm": [_plain(v) for v in prof.z_mm],
        }
        if "iso21920" in groups:
            pp = profile_parameters(prof, ls_mm=ls_mm, lc_mm=lc_mm)
            report["iso21920"] = {
                f"{s}{_UNIT_SUFFIX[u]}": _plain(v) for s, v, u in pp.as_rows()
            } | {
                "evaluation_length_mm": pp.evaluation_length_mm,
                "n_sections": pp.n_sections,
            }
            rows += [_row("iso21920", s, v, u, unit) for s, v, u in pp.as_rows()]
    if "flatness" in groups:
        ls = flatness(leveled)
        mz = flatness(leveled, method="minimum-zone")
        report["flatness"] = {
            "least_squares_mm": ls.flatness_mm,
            "minimum_zone_mm": mz.flatness_mm,
            "rms_mm": ls.rms_mm,
        }
        rows += [
            _row("flatness", "FLTt (LS)", ls.flatness_mm, "mm", unit),
            _row("flatness", "FLTt (MZ)", mz.flatness_mm, "mm", unit),
        ]
    if "volume" in groups:
        # a part's volume is measured from its base: the plane through the border band
        base = level_plane(hm)[0] if form_used != "none" else hm
        vol = volume(base)
        report["volume"] = {
            "reference": vol.reference,
            "volume_above_mm3": vol.volume_above_mm3,
            "volume_below_mm3": vol.volume_below_mm3,
            "area_above_mm2": vol.area_above_mm2,
            "area_below_mm2": vol.area_below_mm2,
        }
        rows += [
            {"group": "volume", "symbol": "V above", "value": vol.volume_above_mm3, "unit": "mm³"},
            {"group": "volume", "symbol": "V below", "value": vol.volume_below_mm3, "unit": "mm³"},
        ]
    return report
