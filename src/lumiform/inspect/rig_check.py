"""Is this scan from the recipe's rig? The ``[rig]`` check made before reconstruction."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from lumiform.errors import InputError
from lumiform.inspect.recipe import (
    Recipe,
)

__all__ = ["check_rig"]


def _stated_rig(meta: Mapping[str, Any]) -> tuple[str | None, str | None]:
    """The rig name and modality a scan's (or a height map's) metadata states."""
    acq = meta.get("acquisition")
    name = acq.get("rig") if isinstance(acq, Mapping) else None
    modality = meta.get("modality")
    return (
        str(name) if name not in (None, "") else None,
        str(modality) if modality not in (None, "") else None,
    )


def check_rig(
    recipe: Recipe,
    meta: Mapping[str, Any],
    /,
    *,
    resolution_px: tuple[int, int] | None = None,
    pixel_size_mm: tuple[float, float] | None = None,
    what: str = "the scan",
    require_stated: bool = True,
) -> dict[str, str]:
    r"""Check that a scan (or height map) comes from the rig the recipe's ``[rig]`` names.

    Parameters
    ----------
    recipe : Recipe
        Without ``[rig]`` nothing is checked.
    meta : mapping
        The scan's metadata (``scan.toml``: ``modality``, ``camera``,
        ``acquisition``) or a height map's ``meta``.
    resolution_px : tuple of int, keyword-only, optional
        ``(width, height)`` of the images (or the map); default
        ``meta["camera"]["resolution_px"]``.
    pixel_size_mm : tuple of float, keyword-only, optional
        Default ``meta["camera"]["pixel_size_mm"]``.
    what : str, keyword-only
        How the input is named in messages (``"scan scans/A-17"``).
    require_stated : bool, keyword-only
        True (a scan): a checked value the input does not state is an error.
        False (a height map file, which records only its grid): such a value
        is reported as ``"not stated"`` and not checked.

    Returns
    -------
    dict of str to str
        For each ``[rig]`` key checked: ``"ok"`` or ``"not stated"``.

    Raises
    ------
    InputError
        A value differs (the message names both, for every key that differs)
        or, with `require_stated`, is not stated.

    Examples
    --------
    >>> from lumiform.inspect import parse_recipe
    >>> r = parse_recipe('name = "p"\n[rig]\nmodality = "photometric_stereo"\n'
    ...                  '[[measurement]]\nname = "h"\ntool = "height"\nnominal = 25\ntol = 0.1\n')
    >>> check_rig(r, {"modality": "photometric_stereo"})
    {'modality': 'ok'}
    >>> check_rig(r, {"modality": "structured_light"})
    Traceback (most recent call last):
    ...
    lumiform.errors.InputError: the scan does not match the rig of recipe 'p' (<recipe> [rig]):...
    """
    spec = recipe.rig
    if spec is None:
        return {}
    camera = meta.get("camera")
    camera = camera if isinstance(camera, Mapping) else {}
    stated_name, stated_modality = _stated_rig(meta)
    if pixel_size_mm is None and camera.get("pixel_size_mm") is not None:
        ps = camera["pixel_size_mm"]
        pixel_size_mm = (float(ps[0]), float(ps[1]))
    if resolution_px is None and camera.get("resolution_px") is not None:
        rs = camera["resolution_px"]
        resolution_px = (int(rs[0]), int(rs[1]))
    record: dict[str, str] = {}
    wrong: list[str] = []
    missing: list[str] = []

    def unstated(key: str, where: str) -> None:
        if require_stated:
            missing.append(f"'{key}' ({what} states no {where})")
        record[key] = "not stated"

    if spec.name is not None:
        if stated_name is None:
            unstated("name", "rig name: scan.toml [acquisition] rig")
        elif stated_name != spec.name:
            wrong.append(f"rig name {stated_name!r}, but the recipe expects {spec.name!r}")
        else:
            record["name"] = "ok"
    if spec.modality is not None:
        if stated_modality is None:
            unstated("modality", "modality")
        elif stated_modality != spec.modality:
            wrong.append(f"modality {stated_modality!r}, but the recipe expects {spec.modality!r}")
        else:
            record["modality"] = "ok"
    if spec.pixel_size_mm is not None:
        if pixel_size_mm is None:
            unstated("pixel_size_mm", "pixel size: [camera] pixel_size_mm")
        elif not all(
            math.isclose(a, b, rel_tol=spec.pixel_size_rtol, abs_tol=0.0)
            for a, b in zip(pixel_size_mm, spec.pixel_size_mm, strict=True)
        ):
            wrong.append(
                f"pixel size {pixel_size_mm[0]:g} × {pixel_size_mm[1]:g} mm, but the recipe "
                f"expects {spec.pixel_size_mm[0]:g} × {spec.pixel_size_mm[1]:g} mm "
                f"(± {spec.pixel_size_rtol * 100:g} %)"
            )
        else:
            record["pixel_size_mm"] = "ok"
    if spec.resolution_px is not None:
        if resolution_px is None:
            unstated("resolution_px", "image size: [camera] resolution_px")
        elif tuple(resolution_px) != spec.resolution_px:
            wrong.append(
                f"resolution {resolution_px[0]} × {resolution_px[1]} px, but the recipe "
                f"expects {spec.resolution_px[0]} × {spec.resolution_px[1]} px"
            )
        else:
            record["resolution_px"] = "ok"
    if wrong or missing:
        problems = wrong + [f"cannot check {m}" for m in missing]
        raise InputError(
            f"{what} does not match the rig of recipe {recipe.name!r} ({recipe.source} [rig]): "
            + "; ".join(problems)
            + ". Inspect it with the recipe for the rig that took it, or correct the recipe's "
            "[rig] if the rig was changed on purpose."
        )
    return record
