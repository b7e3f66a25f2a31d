"""Inspection recipes: TOML files of measurements, tolerances and defect rules.

The records of a recipe and its format. A recipe is parsed and validated by
:func:`lumiform.inspect.recipe_parse.parse_recipe`
(:func:`lumiform.store.read_recipe` reads one from a file); every error names
the file, the line and the key.

The recipe's **content hash** is the SHA-256 of its canonical form: the
validated recipe with every default filled in, serialised as JSON with sorted
keys and all numbers as floats. Key order, whitespace, comments and writing
``25`` for ``25.0`` do not change it; any change of meaning does. The hash is
stored with every result.

The format (every key but ``name`` optional)::

    name = "pyramid-50"
    description = "…"

    [level]
    method = "plane"            # "plane" (base plane from the border band) or "none"

    [rig]                       # the rig the recipe is for; a scan of another is refused
    name = "line 3 station"     # scan.toml [acquisition] rig (`lumiform capture --rig`)
    modality = "photometric_stereo"
    pixel_size_mm = [0.075, 0.075]   # [camera] pixel_size_mm (the height map's pixel size)
    pixel_size_rtol = 0.001     # relative tolerance on the pixel size (default 0.1 %)
    resolution_px = [1296, 966] # width, height: [camera] resolution_px / the image size

    [reference]
    heightmap = "golden.tiff"   # a golden height map, or golden_model = "golden.npz",
                                # or cad = "part.stl" / "part.ply" (a CAD mesh, rendered
                                # on the measured map's grid)
    cad_base_mm = 0.0           # with cad: height where the model covers no pixel (else NaN)
    align = true
    max_shift_mm = 5.0

    [[measurement]]
    name = "height"
    tool = "height"             # see TOOLS
    unit = "mm"                 # if given, must be the tool's unit
    nominal = 25.0
    tol_plus = 0.1              # or tol = 0.1 for ±; or min = … / max = …
    tol_minus = 0.1
    region_mm = [-10, -10, 10, 10]   # x0, y0, x1, y1 (tools that take a region)
    # or polygon_mm = [[x, y], [x, y], [x, y], …]: a polygon of >= 3 corners instead
    # tool "profile_height" (the profile's peak-to-valley) takes line_mm = [x0, y0, x1, y1]
    # areal tools (Sa … Vvv) may name the ISO 25178 operators applied to the region:
    # form = "plane" | "poly:N" | "sphere" | "cylinder" | "none", s_filter_um = 2.5,
    # l_filter_mm = 0.8, robust = false, edge_mm = 0.8

    [[defect_rule]]
    name = "dents"
    kinds = ["dent", "crack", "missing"]
    threshold_mm = 0.05         # |deviation| beyond which a pixel is out of tolerance
    threshold_sigma = 4.0       # with a golden model: |deviation| / spread
    min_area_mm2 = 1.0
    min_depth_mm = 0.05
    min_volume_mm3 = 0.0
    max_count = 0               # more matching defects than this: FAIL
    region_mm = [-25, -25, 25, 25]   # or polygon_mm = [[x, y], …] (by the defect's centroid)
    guard_band = 2.0            # a defect within 2 uncertainties below the limits counts
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from typing import Any

from lumiform.inspect.defects import DEFECT_KINDS

__all__ = [
    "AREAL_TOOLS",
    "MODALITIES",
    "TOOLS",
    "DefectRule",
    "MeasurementSpec",
    "Recipe",
    "ReferenceSpec",
    "RigSpec",
]

#: Scan modalities a ``[rig]`` may name (``scan.toml`` ``modality``).
MODALITIES = ("photometric_stereo", "color_ring", "structured_light")

#: Measurement tools by name: ``(unit, needs)`` where ``needs`` is "" or
#: "region" (region_mm or polygon_mm allowed), "regions" (region_mm and
#: reference_region_mm required), "line" (line_mm required) or "reference"
#: (needs a golden reference).
TOOLS: dict[str, tuple[str, str]] = {
    "width": ("mm", ""),
    "length": ("mm", ""),
    "height": ("mm", ""),
    "flatness": ("mm", "region"),
    "Sa": ("mm", "region"),
    "Sq": ("mm", "region"),
    "Sp": ("mm", "region"),
    "Sv": ("mm", "region"),
    "Sz": ("mm", "region"),
    "Ssk": ("1", "region"),
    "Sku": ("1", "region"),
    "Sdq": ("1", "region"),
    "Sdr": ("1", "region"),
    "Sk": ("mm", "region"),
    "Spk": ("mm", "region"),
    "Svk": ("mm", "region"),
    "Smr1": ("1", "region"),
    "Smr2": ("1", "region"),
    "Vmp": ("mm3/mm2", "region"),
    "Vmc": ("mm3/mm2", "region"),
    "Vvc": ("mm3/mm2", "region"),
    "Vvv": ("mm3/mm2", "region"),
    "volume_above": ("mm3", ""),
    "volume_below": ("mm3", ""),
    "step_height": ("mm", "regions"),
    "profile_height": ("mm", "line"),
    "max_deviation": ("mm", "reference"),
    "min_deviation": ("mm", "reference"),
    "rms_deviation": ("mm", "reference"),
}

_TOP_KEYS = {
    "name",
    "description",
    "reconstruction",
    "level",
    "reference",
    "measurement",
    "defect_rule",
    "rig",
}
_RIG_KEYS = {"name", "modality", "pixel_size_mm", "pixel_size_rtol", "resolution_px"}
_RECONSTRUCTION_KEYS = {"method", "integrator", "near_light"}
_LEVEL_KEYS = {"method"}
_LEVEL_METHODS = ("none", "plane")
_REFERENCE_KEYS = {"heightmap", "golden_model", "cad", "cad_base_mm", "align", "max_shift_mm"}
_CAD_SUFFIXES = (".stl", ".ply")  # lumiform.io.cad.CAD_SUFFIXES (inspect does not import io)
_MEASUREMENT_KEYS = {
    "name",
    "tool",
    "unit",
    "nominal",
    "tol",
    "tol_plus",
    "tol_minus",
    "min",
    "max",
    "region_mm",
    "reference_region_mm",
    "polygon_mm",
    "line_mm",
    "form",
    "s_filter_um",
    "l_filter_mm",
    "robust",
    "edge_mm",
}

#: The tools the ISO 25178 operator keys (form, s_filter_um, …) apply to.
AREAL_TOOLS = frozenset(t for t in TOOLS if t[0] in "SV" and t[1].islower())
_RULE_KEYS = {
    "name",
    "kinds",
    "threshold_mm",
    "threshold_sigma",
    "min_area_mm2",
    "min_depth_mm",
    "min_volume_mm3",
    "max_count",
    "region_mm",
    "guard_band",
    "polygon_mm",
}

Region = tuple[float, float, float, float]
#: A polygon's corners ``((x, y), …)`` in mm, at least three.
Polygon = tuple[tuple[float, float], ...]


@dataclass(frozen=True)
class ReferenceSpec:
    """What to compare against: a golden map, a golden model or a CAD model (paths as written).

    ``cad`` is an STL or PLY mesh rendered top-down onto the measured map's grid
    (``lumiform.store.files.reference_for``); ``cad_base_mm`` is the height of the
    pixels the model does not cover (None: they are invalid).
    """

    heightmap: str | None = None
    golden_model: str | None = None
    align: bool = True
    max_shift_mm: float | None = None
    cad: str | None = None
    cad_base_mm: float | None = None


@dataclass(frozen=True)
class RigSpec:
    """The rig a recipe is for (``[rig]``); every field left None is not checked.

    Attributes
    ----------
    name : str or None
        The rig's name, as a captured scan records it (``scan.toml``
        ``[acquisition] rig``, from the ``[rig] name`` of ``rig.toml``).
    modality : str or None
        One of :data:`MODALITIES`.
    pixel_size_mm : tuple of float or None
        ``(dx, dy)`` on the base plane.
    pixel_size_rtol : float
        Relative tolerance of the pixel-size check (0.001: 0.1 %).
    resolution_px : tuple of int or None
        ``(width, height)`` of the camera image.
    """

    name: str | None = None
    modality: str | None = None
    pixel_size_mm: tuple[float, float] | None = None
    pixel_size_rtol: float = 0.001
    resolution_px: tuple[int, int] | None = None

    def to_dict(self) -> dict[str, Any]:
        """Canonical plain form (numbers as floats, the resolution as integers)."""
        return {
            "name": self.name,
            "modality": self.modality,
            "pixel_size_mm": None
            if self.pixel_size_mm is None
            else [float(v) for v in self.pixel_size_mm],
            "pixel_size_rtol": float(self.pixel_size_rtol),
            "resolution_px": None
            if self.resolution_px is None
            else [int(v) for v in self.resolution_px],
        }


@dataclass(frozen=True)
class MeasurementSpec:
    """A measurement with its acceptance interval ``[lower, upper]`` (tool units)."""

    name: str
    tool: str
    unit: str
    lower: float | None
    upper: float | None
    nominal: float | None = None
    region_mm: Region | None = None
    reference_region_mm: Region | None = None
    polygon_mm: Polygon | None = None
    line_mm: Region | None = None
    form: str | None = None
    s_filter_um: float | None = None
    l_filter_mm: float | None = None
    robust: bool = False
    edge_mm: float = 0.0

    @property
    def has_operators(self) -> bool:
        """True when the measurement names ISO 25178 operators of its own."""
        return (
            self.form is not None
            or self.s_filter_um is not None
            or self.l_filter_mm is not None
            or self.robust
            or self.edge_mm > 0
        )


#: Standard uncertainties by which a defect's measured area and depth may fall short of a
#: rule's limits and still count (ISO 14253-1: a defect is only accepted as smaller than
#: the limit when the measurement shows it; at 2, a defect exactly at the limits counts
#: with a probability of about 95 %: 98 % for each of area and depth).
DEFAULT_GUARD_BAND = 2.0


@dataclass(frozen=True)
class DefectRule:
    """A defect rule: detection thresholds, size limits and the allowed count.

    ``guard_band``: a defect counts when its area is at least ``min_area_mm2 −
    guard_band · area_sigma_mm2`` and its depth at least ``min_depth_mm − guard_band ·
    depth_sigma_mm`` (the defect's standard uncertainties; 0 compares the measured
    values alone).
    """

    name: str
    kinds: tuple[str, ...] = DEFECT_KINDS
    threshold_mm: float | None = None
    threshold_sigma: float | None = None
    min_area_mm2: float = 0.0
    min_depth_mm: float = 0.0
    min_volume_mm3: float = 0.0
    max_count: int = 0
    region_mm: Region | None = None
    guard_band: float = DEFAULT_GUARD_BAND
    polygon_mm: Polygon | None = None


@dataclass(frozen=True)
class ReconstructionSpec:
    """How a scan is reconstructed before it is inspected (``[reconstruction]``).

    Attributes
    ----------
    method : str
        Photometric solver (:data:`lumiform.photometric.METHODS`).
    integrator : str
        Normal integration (:data:`lumiform.integrate.METHODS`).
    near_light : bool
        Near-light photometric stereo with calibrated point lights.
    """

    method: str = "ls"
    integrator: str = "dct"
    near_light: bool = False


@dataclass(frozen=True)
class Recipe:
    """A validated inspection recipe.

    Attributes
    ----------
    name, description : str
    level : str
        ``"plane"`` or ``"none"``.
    reference : ReferenceSpec or None
    reconstruction : ReconstructionSpec
        Used when the inspected input is a scan rather than a height map.
    measurements : tuple of MeasurementSpec
    defect_rules : tuple of DefectRule
    source : str
        Where it was read from (for messages); not part of the hash.
    base_dir : str
        Folder that relative reference paths start from; not part of the hash.
    rig : RigSpec or None
        The rig the recipe is for (``[rig]``), checked by :func:`check_rig`.
    """

    name: str
    description: str = ""
    level: str = "plane"
    reference: ReferenceSpec | None = None
    reconstruction: ReconstructionSpec = field(default_factory=lambda: ReconstructionSpec())
    measurements: tuple[MeasurementSpec, ...] = ()
    defect_rules: tuple[DefectRule, ...] = ()
    source: str = "<recipe>"
    base_dir: str = "."
    rig: RigSpec | None = None

    def to_dict(self) -> dict[str, Any]:
        """Canonical plain form (defaults filled in; numbers as floats)."""

        def region(r: Region | None) -> list[float] | None:
            return None if r is None else [float(v) for v in r]

        def num(v: float | None) -> float | None:
            return None if v is None else float(v)

        def shapes(item: Any) -> dict[str, Any]:
            # only when given, so the hashes of earlier recipes do not change
            out: dict[str, Any] = {}
            if getattr(item, "polygon_mm", None) is not None:
                out["polygon_mm"] = [[float(x), float(y)] for x, y in item.polygon_mm]
            if getattr(item, "line_mm", None) is not None:
                out["line_mm"] = region(item.line_mm)
            return out

        ref = self.reference
        # [rig] only when given, so the hashes of earlier recipes do not change
        rig = {} if self.rig is None else {"rig": self.rig.to_dict()}
        return {
            **rig,
            "name": self.name,
            "description": self.description,
            "reconstruction": {
                "method": self.reconstruction.method,
                "integrator": self.reconstruction.integrator,
                "near_light": self.reconstruction.near_light,
            },
            "level": {"method": self.level},
            "reference": None
            if ref is None
            else {
                "heightmap": ref.heightmap,
                "golden_model": ref.golden_model,
                "align": ref.align,
                "max_shift_mm": num(ref.max_shift_mm),
                # only with a CAD model, so the hashes of earlier recipes do not change
                **(
                    {}
                    if ref.cad is None
                    else {"cad": ref.cad, "cad_base_mm": num(ref.cad_base_mm)}
                ),
            },
            "measurement": [
                {
                    "name": m.name,
                    "tool": m.tool,
                    "unit": m.unit,
                    "nominal": num(m.nominal),
                    "lower": num(m.lower),
                    "upper": num(m.upper),
                    "region_mm": region(m.region_mm),
                    "reference_region_mm": region(m.reference_region_mm),
                    **shapes(m),
                    # operators only when named, so recipes without them keep their hash
                    **(
                        {
                            "form": m.form,
                            "s_filter_um": num(m.s_filter_um),
                            "l_filter_mm": num(m.l_filter_mm),
                            "robust": bool(m.robust),
                            "edge_mm": float(m.edge_mm),
                        }
                        if m.has_operators
                        else {}
                    ),
                }
                for m in self.measurements
            ],
            "defect_rule": [
                {
                    "name": r.name,
                    "kinds": list(r.kinds),
                    "threshold_mm": num(r.threshold_mm),
                    "threshold_sigma": num(r.threshold_sigma),
                    "min_area_mm2": float(r.min_area_mm2),
                    "min_depth_mm": float(r.min_depth_mm),
                    "min_volume_mm3": float(r.min_volume_mm3),
                    "max_count": int(r.max_count),
                    "region_mm": region(r.region_mm),
                    "guard_band": float(r.guard_band),
                    **shapes(r),
                }
                for r in self.defect_rules
            ],
        }

    @property
    def content_hash(self) -> str:
        """``sha256:<hex>`` of the canonical JSON of :meth:`to_dict`."""
        canon = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return "sha256:" + hashlib.sha256(canon.encode("utf-8")).hexdigest()


# ---------------------------------------------------------------- line lookup
