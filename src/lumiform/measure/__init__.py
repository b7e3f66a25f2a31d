"""Measurement on height maps: leveling, processing, profiles, fits, volumes, parameters.

Pure functions on :class:`lumiform.types.HeightMap`; every length is in mm.
"""

from lumiform.measure.areal import (
    ArealParameters,
    areal_parameters,
    height_at_material_ratio,
    material_ratio,
    material_ratio_curve,
    material_volume,
    void_volume,
)
from lumiform.measure.dimensions import (
    PartDimensions,
    error_pct,
    part_dimensions,
    z_scale_from_reference,
)
from lumiform.measure.features import (
    FeatureParameters,
    Segmentation,
    feature_parameters,
    segment_motifs,
)
from lumiform.measure.filters import (
    GAUSSIAN_ALPHA,
    filter_state,
    gaussian_filter,
    gaussian_sigma_mm,
    gaussian_transmission,
    l_filter,
    robust_gaussian_filter,
    s_filter,
)
from lumiform.measure.fits import (
    CylinderFit,
    Flatness,
    SphereFit,
    fit_cylinder,
    fit_sphere,
    flatness,
)
from lumiform.measure.form import FORMS, FormRemoval, parse_form, remove_form
from lumiform.measure.leveling import Plane, border_region, fit_plane, level_plane
from lumiform.measure.processing import (
    OutlierRemoval,
    PolynomialSurface,
    crop,
    fill_invalid,
    level_polynomial,
    level_three_point,
    remove_outliers,
    resample,
    rotate,
)
from lumiform.measure.profile_parameters import (
    ProfileParameters,
    profile_parameters,
    scale_limited_profile,
)
from lumiform.measure.profiles import (
    ArealStepHeight,
    Profile,
    StepHeight,
    areal_step_height,
    band_profile,
    line_profile,
    step_height,
)
from lumiform.measure.spatial import SpatialParameters, autocorrelation, spatial_parameters
from lumiform.measure.summary import (
    CONVENTIONS,
    PARAMETER_GROUPS,
    UNITS,
    measure_report,
    scale_limited,
)
from lumiform.measure.volume import VolumeResult, volume

__all__ = [
    "CONVENTIONS",
    "FORMS",
    "GAUSSIAN_ALPHA",
    "PARAMETER_GROUPS",
    "UNITS",
    "ArealParameters",
    "ArealStepHeight",
    "CylinderFit",
    "FeatureParameters",
    "Flatness",
    "FormRemoval",
    "OutlierRemoval",
    "PartDimensions",
    "Plane",
    "PolynomialSurface",
    "Profile",
    "ProfileParameters",
    "Segmentation",
    "SpatialParameters",
    "SphereFit",
    "StepHeight",
    "VolumeResult",
    "areal_parameters",
    "areal_step_height",
    "autocorrelation",
    "band_profile",
    "border_region",
    "crop",
    "error_pct",
    "feature_parameters",
    "fill_invalid",
    "filter_state",
    "fit_cylinder",
    "fit_plane",
    "fit_sphere",
    "flatness",
    "gaussian_filter",
    "gaussian_sigma_mm",
    "gaussian_transmission",
    "height_at_material_ratio",
    "l_filter",
    "level_plane",
    "level_polynomial",
    "level_three_point",
    "line_profile",
    "material_ratio",
    "material_ratio_curve",
    "material_volume",
    "measure_report",
    "parse_form",
    "part_dimensions",
    "profile_parameters",
    "remove_form",
    "remove_outliers",
    "resample",
    "robust_gaussian_filter",
    "rotate",
    "s_filter",
    "scale_limited",
    "scale_limited_profile",
    "segment_motifs",
    "spatial_parameters",
    "step_height",
    "void_volume",
    "volume",
    "z_scale_from_reference",
]
