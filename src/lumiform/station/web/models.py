"""The HTTP API's request and response bodies (pydantic): what the OpenAPI schema publishes.

Every route of :mod:`~lumiform.station.web.api` declares one of these as its
``response_model``, so FastAPI checks what it sends against the schema a line
controller or MES reads from ``/api/openapi.json``; errors are
:class:`ErrorDetail` (``{"detail": "…"}``) with the status codes of
:data:`ERRORS`.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

__all__ = [
    "ERRORS",
    "AuditEntry",
    "CalibrationView",
    "CameraCalibrationReport",
    "CameraSettings",
    "Counters",
    "ErrorDetail",
    "InspectRequest",
    "LiveFrame",
    "NextPartId",
    "PartSummary",
    "PreviewReport",
    "RecipeInfo",
    "RecipeVersion",
    "ResultPage",
    "RunStart",
    "RunState",
    "SavedRecipe",
    "SessionInfo",
    "StationSnapshot",
    "SummaryReport",
    "TeachDraft",
    "TeachPart",
    "Trend",
]


class ErrorDetail(BaseModel):
    """An error: one sentence naming the problem and the fix."""

    detail: str


def _err(text: str) -> dict[str, Any]:
    return {"model": ErrorDetail, "description": text}


#: The error answers every API route may give (besides FastAPI's 422 for a malformed body).
ERRORS: dict[int | str, dict[str, Any]] = {
    400: _err("Bad input: a filter, option or file that cannot be used (the message says why)."),
    401: _err("No valid token (authentication is on beyond 127.0.0.1)."),
    403: _err("The token's role may not do this, or a cross-site request was refused."),
    404: _err("No such record or file."),
    409: _err("The rig is busy (a run or another capture)."),
    413: _err("The request body is larger than the station accepts."),
}


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid")


class SessionInfo(_Model):
    """Who the request acts as."""

    role: Literal["operator", "engineer"]
    who: str = Field(description="role:token-id, as the audit log records it")
    auth_required: bool
    csrf_token: str | None = Field(
        None, description="Send it as X-CSRF-Token with state-changing requests of this session"
    )


class Pictures(_Model):
    """URLs of a part's pictures."""

    height: str
    deviation: str | None
    overlay: str


class PartSummary(_Model):
    """One inspected part, as the pages and the event stream show it."""

    id: int
    time: str
    part_id: str
    serial: str | None = None
    operator: str | None = None
    run_id: str | None = None
    verdict: Literal["PASS", "FAIL"]
    ok: bool
    reasons: list[str]
    recipe_name: str
    recipe_hash: str
    measurements: dict[str, float | None]
    n_defects: int
    pictures: Pictures | None
    report: str | None
    timings: dict[str, float] | None = None
    report_pending: bool | None = None
    verdict_at: float | None = Field(None, description="Unix time the verdict was reached")
    published: float | None = Field(None, description="Unix time the verdict was pushed")
    truth: dict[str, Any] | None = Field(
        None, description="Simulated line only: the part's placement and defects"
    )


class ResultPage(_Model):
    """One page of the results history, newest first."""

    total: int
    offset: int
    limit: int
    items: list[PartSummary]


class Counters(_Model):
    """Parts since the counters were reset."""

    since: str
    total: int
    ok: int
    ng: int
    yield_pct: float | None


class RunState(_Model):
    """The run loop."""

    state: Literal["idle", "running", "stopping"]
    target: int | None
    done: int
    started: str | None
    started_by: str
    error: str | None
    run_id: str | None = None


class RecipeVersion(_Model):
    """A recipe version seen in the store (its content hash) and how many parts used it."""

    name: str
    hash: str
    parts: int
    current: bool


class ArchivedVersion(_Model):
    """A version of the recipe kept in its archive (never overwritten)."""

    hash: str
    saved_utc: str
    current: bool
    file: str


class RecipeInfo(_Model):
    """The recipe in use."""

    name: str
    hash: str
    file: str
    description: str
    measurements: list[dict[str, Any]]
    defect_rules: list[dict[str, Any]]
    versions: list[RecipeVersion] = []
    archived: list[ArchivedVersion] = []


class StationSnapshot(_Model):
    """Everything the Run page shows when it opens."""

    run: RunState
    counters: Counters
    recent: list[PartSummary]
    last: PartSummary | None
    recipe: dict[str, str]
    next_part_id: str | None


class InspectRequest(_Model):
    """Inspect one part now."""

    part_id: str | None = Field(
        None, description="The part's id; default the id typed at the station, else its own"
    )


class RunStart(_Model):
    """Start the run loop."""

    count: int | None = Field(None, ge=1, le=1_000_000, description="Parts; default until stopped")


class NextPartId(_Model):
    """The id of the next part (typed or scanned at the station)."""

    part_id: str | None = Field(None, max_length=64)


class CapabilityRow(_Model):
    """One measurement over the selected parts."""

    name: str
    unit: str
    n: int
    n_missing: int
    mean: float | None
    std: float | None
    yield_pct: float
    lower: float | None
    upper: float | None
    cp: float | None
    cpk: float | None
    histogram: dict[str, list[float]] | None = None


class SummaryReport(_Model):
    """Yield and capability (Cp, Cpk) of the selected parts, per recipe version."""

    recipe_name: str
    recipe_hash: str
    n: int
    n_pass: int
    yield_pct: float
    measurements: list[CapabilityRow]
    truncated: bool = Field(description="More parts matched than were summarised (see limit)")


class Trend(_Model):
    """One measurement over the selected parts, oldest first."""

    measurement: str
    unit: str | None
    ids: list[int]
    times: list[str]
    part_ids: list[str]
    values: list[float | None]
    verdicts: list[str]
    lower: float | None
    upper: float | None


class Feedback(_Model):
    """Exposure and saturation of a live frame (:class:`lumiform.acquire.ExposureFeedback`)."""

    max_level: float
    mean_level: float
    p99_level: float
    full_scale: int
    saturated_fraction: float
    exposure_us: float
    suggested_exposure_us: float
    status: str
    text: str


class LiveFrame(_Model):
    """One live frame: the picture (saturated pixels red), its histogram and feedback."""

    image: str = Field(description="data:image/png;base64,…")
    segment: str
    width_px: int
    height_px: int
    histogram: dict[str, list[float]]
    feedback: Feedback
    camera: dict[str, Any]
    simulated: bool


class CameraSettings(_Model):
    """Exposure and gain of the camera."""

    exposure_us: float | None = Field(None, gt=0)
    gain_db: float | None = None


class CalibrationView(_Model):
    """One view of a camera calibration and its residual."""

    name: str
    used: bool
    rms_px: float | None
    reason: str


class CameraCalibrationReport(_Model):
    """A camera calibration made from uploaded board photos."""

    rms_px: float
    views: list[CalibrationView]
    intrinsics: dict[str, float]
    distortion: dict[str, float]
    image_size_px: list[int]
    board: str
    file: str = Field(description="The rig file it was written into ([calibration.camera])")
    sha256: str = Field(description="The calibration's hash, as scans and records carry it")
    replaced: bool = Field(description="An earlier camera calibration went to the history")
    residual_plot: str = Field(description="data:image/png;base64,… per-view residuals")
    report: str


class DrawnShape(_Model):
    """A shape drawn on the reference height map, in mm (x right, y up, 0 at the centre)."""

    kind: Literal["rectangle", "polygon", "line"]
    points_mm: list[tuple[float, float]] = Field(
        min_length=2, max_length=200, description="Two corners, the polygon's corners, or the ends"
    )


class _Limits(_Model):
    nominal: float | None = None
    tol: float | None = Field(None, ge=0)
    min: float | None = None
    max: float | None = None


class NewMeasurement(_Limits):
    """A measurement over a drawn shape."""

    name: str = Field(min_length=1, max_length=80)
    tool: str = Field(min_length=1, max_length=40, description="A region tool, or profile_height")
    shape: DrawnShape


class NewDefectRule(_Model):
    """A defect rule over a drawn rectangle or polygon."""

    name: str = Field(min_length=1, max_length=80)
    shape: DrawnShape
    kinds: list[Literal["dent", "bump", "crack", "missing"]] | None = None
    threshold_mm: float | None = Field(None, gt=0)
    threshold_sigma: float | None = Field(None, gt=0)
    min_area_mm2: float | None = Field(None, ge=0)
    min_depth_mm: float | None = Field(None, ge=0)
    max_count: int = Field(0, ge=0, le=10_000)


class LimitEdit(_Limits):
    """New limits of an existing measurement."""

    name: str = Field(min_length=1, max_length=80)


class TeachDraft(_Model):
    """Changes to the recipe in use: the draft the Teach page previews and saves."""

    measurements: list[NewMeasurement] = Field([], max_length=100)
    defect_rules: list[NewDefectRule] = Field([], max_length=100)
    limits: list[LimitEdit] = Field([], max_length=100)
    remove: list[str] = Field([], max_length=100)
    name: str | None = Field(None, max_length=120)
    description: str | None = Field(None, max_length=2000)


class PreviewRequest(_Model):
    """Preview a draft on the newest stored parts (or the ones given)."""

    draft: TeachDraft
    ids: list[int] | None = Field(None, max_length=50)
    limit: int = Field(6, ge=1, le=50)


class PreviewRow(_Model):
    """One stored part judged by the draft."""

    id: int
    part_id: str
    stored: str
    verdict: str | None
    reasons: list[str]
    measurements: dict[str, float | None]
    error: str | None


class PreviewReport(_Model):
    """A draft's recipe and how it judges stored parts."""

    recipe_hash: str
    recipe_text: str
    parts: list[PreviewRow]


class SavedRecipe(_Model):
    """A recipe version written by the Teach page."""

    name: str
    hash: str
    previous_hash: str
    file: str
    versions: int


class TeachRequest(_Model):
    """Teach the part from stored good parts (their kept height maps)."""

    ids: list[int] = Field(..., min_length=3, max_length=100, description="Stored parts' ids")
    name: str | None = Field(None, max_length=100, description="The recipe's name")
    sigma: float = Field(6.0, gt=0, le=50, description="Tolerances: ± sigma standard deviations")


class Proposal(_Model):
    """One measurement proposed by teaching."""

    name: str
    tool: str
    unit: str
    n: int
    mean: float
    sigma: float
    tolerance: float
    basis: str
    region: str | None = None


class TaughtRecipe(_Model):
    """What teaching wrote: the starter recipe (a new version) and its golden model."""

    recipe: str
    model: str
    recipe_hash: str
    model_sha256: str
    previous_hash: str | None
    proposals: list[Proposal]
    rule: dict[str, Any]
    regions: dict[str, list[float]]
    parts: list[int]


class CalibrationWritten(_Model):
    """A calibration written into the rig file (the previous one kept in its history)."""

    kind: str
    sha256: str
    method: str
    replaced: bool
    rig_file: str


class LightCalibrationReport(CalibrationWritten):
    """Light directions from the chrome sphere."""

    directions: list[list[float]]
    circle_rms_px: float
    elevation_deg: list[float]
    azimuth_deg: list[float]


class TeachPart(_Model):
    """A stored part whose height map the station kept (for teaching and previews)."""

    id: int
    part_id: str
    time: str
    verdict: Literal["PASS", "FAIL"]
    pictures: Pictures | None


class AuditEntry(_Model):
    """One line of the audit log."""

    time: str
    who: str
    client: str
    action: str
    target: str
    outcome: str
    details: dict[str, Any]
