"""lumiform._schema: typed file models and the messages they give (file, line, key, fix)."""

from __future__ import annotations

import tomllib
from typing import Annotated

import pytest
from pydantic import Field

from lumiform._schema import FileModel, toml_line, validate_file
from lumiform.errors import InputError


class Camera(FileModel):
    exposure_us: Annotated[float, Field(gt=0)]
    pixel_size_mm: tuple[Annotated[float, Field(gt=0)], Annotated[float, Field(gt=0)]]
    model: str = "sim"


class Scan(FileModel):
    camera: Camera


TEXT = """\
[rig]
name = "line 3"

[camera]
model = "acA1300"
exposure_us = -5.0
pixel_size_mm = [0.1, 0.1]
"""


def _error(text: str, **kw) -> str:
    data = tomllib.loads(text)
    data.pop("rig", None)
    with pytest.raises(InputError) as info:
        validate_file(Scan, data, source="scan.toml", text=text, **kw)
    return str(info.value)


def test_message_names_file_line_key_value():
    msg = _error(TEXT)
    assert msg.startswith("scan.toml, line 6: `camera.exposure_us` must be greater than 0")
    assert "got -5.0" in msg


def test_unknown_key_is_refused_with_its_line():
    msg = _error(TEXT.replace("exposure_us = -5.0", "exposure_us = 5.0\nexposure_ms = 5.0"))
    assert msg.startswith("scan.toml, line 7: `camera.exposure_ms` is not a known key")


def test_missing_key_points_at_its_table_and_gives_the_fix():
    text = TEXT.replace("pixel_size_mm = [0.1, 0.1]\n", "").replace("-5.0", "5.0")
    msg = _error(text, fixes={"camera.pixel_size_mm": "run lumiform calibrate camera --rig"})
    assert msg.startswith("scan.toml, line 4: `camera.pixel_size_mm` is required but missing.")
    assert msg.endswith("Run lumiform calibrate camera --rig.")


def test_nan_and_swapped_types_are_refused():
    nan = _error(TEXT.replace("-5.0", "nan"))
    assert "must be a finite number" in nan
    swapped = _error(TEXT.replace("[0.1, 0.1]", '"0.1"'))
    assert "`camera.pixel_size_mm`" in swapped


def test_several_errors_are_counted():
    msg = _error(TEXT.replace("[0.1, 0.1]", "[0, -1]"))
    assert "Also wrong: `camera.pixel_size_mm[0]`, `camera.pixel_size_mm[1]`" in msg


def test_toml_line_follows_array_tables_and_falls_back_to_the_header():
    text = "[[m]]\nx = 1\n[[m]]\ny = 2\n"
    assert toml_line(text, ("m", 1, "y")) == 4
    assert toml_line(text, ("m", 1, "x")) == 3  # missing key: the header of its table
    assert toml_line(text, ("n", "x")) is None


def test_valid_file_gives_the_typed_model():
    data = tomllib.loads(TEXT.replace("-5.0", "5"))
    scan = validate_file(Scan, {"camera": data["camera"]}, source="scan.toml")
    assert scan.camera.exposure_us == 5.0 and isinstance(scan.camera.exposure_us, float)
    assert scan.camera.pixel_size_mm == (0.1, 0.1)
