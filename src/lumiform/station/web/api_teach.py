"""Teaching through the API (``/api/teach``, ``/api/recipes``): parts, previews, new versions.

* ``GET /api/teach/parts`` — the newest parts whose height maps the station
  kept (for picking good parts and for previews);
* ``POST /api/teach/model`` — teach the part from stored good parts
  (:func:`lumiform.station.teach` on their kept height maps): the golden
  model and a starter recipe, a new version the next part uses (engineer);
* ``GET /api/teach/recipe`` — the recipe in use as TOML, with its hash;
* ``POST /api/teach/preview`` — a draft (regions drawn on the reference,
  limits, removals) judged against stored parts, nothing saved;
* ``POST /api/recipes`` — the draft saved as a new recipe version, which the
  next part uses (engineer; audited with the old and the new hash).
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Query, Request

from lumiform.errors import InputError
from lumiform.station.web import models
from lumiform.station.web.api import Engineer, Operator, StationDep, client_of

__all__ = ["router"]

router = APIRouter(prefix="/api", responses=models.ERRORS)


@router.get("/teach/parts", response_model=list[models.TeachPart], tags=["teach"])
def teach_parts(
    station: StationDep, _: Operator, limit: Annotated[int, Query(ge=1, le=200)] = 30
) -> list[dict[str, Any]]:
    """The newest stored parts with a kept height map, newest first."""
    return [
        {k: s[k] for k in ("id", "part_id", "time", "verdict", "pictures")}
        for s, _path in station.teach_parts(limit)
    ]


@router.post("/teach/model", response_model=models.TaughtRecipe, tags=["teach"])
def teach_model(
    body: models.TeachRequest, request: Request, station: StationDep, principal: Engineer
) -> dict[str, Any]:
    """Build the golden model and a starter recipe from stored good parts; use it from now on."""
    taught = station.teach_model(body.ids, name=body.name, sigma=body.sigma, who=principal.who)
    station.audit.record(
        "recipe.teach",
        who=principal.who,
        client=client_of(request),
        target=taught["recipe"],
        details={
            "hash": taught["recipe_hash"],
            "previous_hash": taught["previous_hash"],
            "model_sha256": taught["model_sha256"],
            "parts": taught["parts"],
        },
    )
    return taught


@router.get("/teach/recipe", tags=["teach"])
def teach_recipe(station: StationDep, _: Operator) -> dict[str, Any]:
    """The recipe in use: its TOML text, hash and what the Teach page draws."""
    return {**station.recipe_info(), "text": station.recipe_text()}


@router.post("/teach/preview", response_model=models.PreviewReport, tags=["teach"])
def teach_preview(body: models.PreviewRequest, station: StationDep, _: Engineer) -> dict[str, Any]:
    """Judge stored parts by a draft of the recipe (nothing is saved)."""
    from lumiform.station.web.teach import compose_recipe, preview
    from lumiform.store.files import read_reference

    recipe = station.draft(body.draft)
    text, _parsed = compose_recipe(station.recipe_text(), body.draft)
    parts = station.teach_parts(200 if body.ids else body.limit)
    if body.ids:
        wanted = set(body.ids)
        parts = [p for p in parts if p[0]["id"] in wanted]
        if not parts:
            raise InputError(
                "none of the parts given has a kept height map (see /api/teach/parts)."
            )
    reference = read_reference(recipe)
    return {
        "recipe_hash": recipe.content_hash,
        "recipe_text": text,
        "parts": preview(recipe, parts, reference=reference),
    }


@router.post("/recipes", response_model=models.SavedRecipe, tags=["recipes"])
def save_recipe(
    body: models.TeachDraft, request: Request, station: StationDep, principal: Engineer
) -> dict[str, Any]:
    """Save the draft as a new version of the station's recipe; the next part uses it."""
    saved = station.save_recipe(body, who=principal.who)
    station.audit.record(
        "recipe.save",
        who=principal.who,
        client=client_of(request),
        target=saved["file"],
        details={"hash": saved["hash"], "previous_hash": saved["previous_hash"]},
    )
    return saved
