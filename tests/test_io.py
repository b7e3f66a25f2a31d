"""Tests of lumiform.io: images, scan folders, height-map TIFFs, previews, atomic writes.

Independent truth: OpenCV's own reader/writer (for RGB order and file content),
tifffile (for tags), tomllib (for scan.toml) and the TGA specification (for
hand-built TGA files). Round trips are exact: integer images and float32 heights
must come back bit-identical (tolerance 0).
"""

from __future__ import annotations

import json
import os
import shutil
import tomllib
from pathlib import Path

import cv2
import numpy as np
import pytest
import tifffile

import lumiform.io as lio
from lumiform.errors import InputError
from lumiform.io import (
    atomic_file,
    atomic_folder,
    atomic_write_bytes,
    read_heightmap_tiff,
    read_image,
    read_images,
    read_scan,
    write_gray_preview,
    write_height_preview,
    write_heightmap_tiff,
    write_image,
    write_normals_preview,
    write_scan,
)
from lumiform.io._atomic import is_temporary_name
from lumiform.types import HeightMap, Scan


def _rng() -> np.random.Generator:
    return np.random.default_rng(20240611)


def _image(dtype: type, color: bool, shape: tuple[int, int] = (17, 23)) -> np.ndarray:
    full = (*shape, 3) if color else shape
    return _rng().integers(0, np.iinfo(dtype).max, full, endpoint=True, dtype=dtype)


def _temporaries(folder: Path) -> list[str]:
    return sorted(n for n in os.listdir(folder) if is_temporary_name(n))


def _scan(k_part: int = 4) -> Scan:
    rng = _rng()
    frames = {
        "part": rng.integers(0, 65535, (k_part, 12, 16), endpoint=True, dtype=np.uint16),
        "chrome_sphere": rng.integers(0, 255, (3, 12, 16, 3), endpoint=True, dtype=np.uint8),
    }
    meta = {
        "modality": "photometric_stereo",
        "camera": {
            "pixel_size_mm": np.array([0.05, 0.0625]),
            "bit_depth": np.int64(16),
            "exposure_us": 8000.0,
            "model": "sim",
        },
        "lights": {
            "count": 4,
            "directions": np.array([[0.5, 0.0, 0.866], [0.0, 0.5, 0.866], [-0.5, 0.0, 0.866]]),
            "ring": {"radius_mm": 60.0, "enabled": [True, False, True, True]},
        },
        "part": {"name": "pyramid", "height_mm": np.float32(5.5)},
        "notes": [{"who": "test", "value": 1, "true": {"height_mm": np.float32(5.5)}}],
    }
    return Scan(frames, meta)


def _plain_meta() -> dict:
    """What _scan()'s meta reads back as (numpy converted to plain Python)."""
    return {
        "modality": "photometric_stereo",
        "camera": {
            "pixel_size_mm": [0.05, 0.0625],
            "bit_depth": 16,
            "exposure_us": 8000.0,
            "model": "sim",
        },
        "lights": {
            "count": 4,
            "directions": [[0.5, 0.0, 0.866], [0.0, 0.5, 0.866], [-0.5, 0.0, 0.866]],
            "ring": {"radius_mm": 60.0, "enabled": [True, False, True, True]},
        },
        "part": {"name": "pyramid", "height_mm": 5.5},
        "notes": [{"who": "test", "value": 1, "true": {"height_mm": 5.5}}],
    }


# --------------------------------------------------------------------------- public API


def test_public_names():
    assert {
        "atomic_file",
        "atomic_folder",
        "atomic_write_bytes",
        "read_heightmap_tiff",
        "read_image",
        "read_images",
        "read_scan",
        "write_gray_preview",
        "write_height_preview",
        "write_heightmap_tiff",
        "write_image",
        "write_normals_preview",
        "write_scan",
    } <= set(lio.__all__)


# --------------------------------------------------------------------------- images


@pytest.mark.parametrize("suffix", [".png", ".tif", ".tiff"])
@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
@pytest.mark.parametrize("color", [False, True])
def test_image_round_trip_is_exact(tmp_path, suffix, dtype, color):
    image = _image(dtype, color)
    before = image.copy()
    path = tmp_path / f"img{suffix}"
    write_image(path, image)
    back = read_image(path)
    assert back.dtype == dtype
    assert back.shape == image.shape
    np.testing.assert_array_equal(back, image)
    np.testing.assert_array_equal(image, before)  # input not modified
    assert _temporaries(tmp_path) == []


def test_write_image_is_rgb_in_opencv_terms(tmp_path):
    rgb = np.zeros((3, 4, 3), np.uint8)
    rgb[..., 0] = 200  # red
    write_image(tmp_path / "red.png", rgb)
    bgr = cv2.imread(str(tmp_path / "red.png"), cv2.IMREAD_UNCHANGED)
    assert bgr[0, 0].tolist() == [0, 0, 200]


def test_read_image_converts_bgr_and_drops_alpha(tmp_path):
    bgra = np.zeros((5, 6, 4), np.uint16)
    bgra[..., 0] = 10  # blue
    bgra[..., 1] = 20
    bgra[..., 2] = 30  # red
    bgra[..., 3] = 65535
    assert cv2.imwrite(str(tmp_path / "a.png"), bgra)
    back = read_image(tmp_path / "a.png")
    assert back.shape == (5, 6, 3)
    assert back.dtype == np.uint16
    assert back[0, 0].tolist() == [30, 20, 10]


def test_read_bmp_and_jpeg_written_by_opencv(tmp_path):
    bgr = _image(np.uint8, True)
    assert cv2.imwrite(str(tmp_path / "a.bmp"), bgr)
    np.testing.assert_array_equal(read_image(tmp_path / "a.bmp"), bgr[..., ::-1])
    assert cv2.imwrite(str(tmp_path / "a.jpg"), bgr[..., 0])
    jpeg = read_image(tmp_path / "a.jpg")
    assert jpeg.shape == bgr.shape[:2]
    assert jpeg.dtype == np.uint8


def _tga(image_type: int, bits: int, width: int, height: int, descriptor: int, body: bytes):
    header = bytes([0, 0, image_type, 0, 0, 0, 0, 0, 0, 0, 0, 0])
    header += width.to_bytes(2, "little") + height.to_bytes(2, "little")
    return header + bytes([bits, descriptor]) + body


def test_read_tga_uncompressed_bottom_up_color(tmp_path):
    # TGA spec: pixels are B, G, R; descriptor bit 5 clear = first stored row is the bottom.
    rgb = _image(np.uint8, True, (3, 4))
    stored = rgb[::-1, :, ::-1].tobytes()
    (tmp_path / "c.tga").write_bytes(_tga(2, 24, 4, 3, 0x00, stored))
    np.testing.assert_array_equal(read_image(tmp_path / "c.tga"), rgb)


def test_read_tga_gray_top_down_and_rle(tmp_path):
    gray = np.array([[1, 2, 3], [4, 5, 6]], np.uint8)
    (tmp_path / "g.tga").write_bytes(_tga(3, 8, 3, 2, 0x20, gray.tobytes()))
    np.testing.assert_array_equal(read_image(tmp_path / "g.tga"), gray)
    # run-length encoded colour with alpha, as Pillow writes it (an independent encoder)
    from PIL import Image

    rgba = np.zeros((2, 2, 4), np.uint8)
    rgba[..., 0], rgba[..., 3] = 255, 128
    rgba[1, 1] = (0, 0, 255, 128)
    Image.fromarray(rgba, "RGBA").save(tmp_path / "r.tga", compression="tga_rle")
    np.testing.assert_array_equal(read_image(tmp_path / "r.tga"), rgba[..., :3])


def test_read_tga_truncated_or_unsupported(tmp_path):
    (tmp_path / "t.tga").write_bytes(_tga(2, 24, 4, 3, 0, b"\x00" * 20))
    with pytest.raises(InputError, match=r"t\.tga.*truncated"):
        read_image(tmp_path / "t.tga")
    (tmp_path / "m.tga").write_bytes(_tga(1, 8, 4, 3, 0, b"\x00" * 12))
    with pytest.raises(InputError, match=r"m\.tga.*(corrupt|not supported)"):
        read_image(tmp_path / "m.tga")


@pytest.mark.realdata
def test_read_real_tga(shared_data):
    folder = shared_data("ps/uw_chrome/chrome")
    image = read_image(folder / "chrome.0.tga")
    assert image.shape == (340, 512, 3)
    assert image.dtype == np.uint8
    stack = read_images([folder / f"chrome.{k}.tga" for k in range(12)])
    assert stack.shape == (12, 340, 512, 3)


def test_read_images_stacks_and_checks(tmp_path):
    files = []
    for k in range(3):
        files.append(tmp_path / f"{k}.png")
        write_image(files[-1], np.full((4, 5), k, np.uint16))
    stack = read_images(files)
    assert stack.shape == (3, 4, 5)
    assert stack.dtype == np.uint16
    assert stack[:, 0, 0].tolist() == [0, 1, 2]

    write_image(tmp_path / "big.png", np.zeros((4, 6), np.uint16))
    with pytest.raises(
        InputError, match=r"big\.png is 6x4 gray uint16 but the first image .*0\.png is 5x4"
    ):
        read_images([files[0], tmp_path / "big.png"])
    write_image(tmp_path / "rgb.png", np.zeros((4, 5, 3), np.uint16))
    with pytest.raises(InputError, match=r"rgb\.png is 5x4 RGB"):
        read_images([files[0], tmp_path / "rgb.png"])
    write_image(tmp_path / "eight.png", np.zeros((4, 5), np.uint8))
    with pytest.raises(InputError, match=r"eight\.png is 5x4 gray uint8.*bit depth"):
        read_images([files[0], tmp_path / "eight.png"])
    with pytest.raises(InputError, match="empty"):
        read_images([])
    with pytest.raises(InputError, match="single path"):
        read_images(str(files[0]))


def test_read_image_errors(tmp_path):
    with pytest.raises(InputError, match=r"not found: .*missing\.png"):
        read_image(tmp_path / "missing.png")
    with pytest.raises(InputError, match="is a folder"):
        read_image(tmp_path)
    (tmp_path / "empty.png").write_bytes(b"")
    with pytest.raises(InputError, match=r"empty\.png is empty"):
        read_image(tmp_path / "empty.png")
    (tmp_path / "text.png").write_text("not an image")
    with pytest.raises(InputError, match=r"cannot decode image file .*text\.png"):
        read_image(tmp_path / "text.png")


def test_read_truncated_png(tmp_path):
    path = tmp_path / "half.png"
    write_image(path, _image(np.uint16, False, (64, 80)))
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match=r"half\.png is a truncated PNG"):
        read_image(path)
    # Only the last chunk missing: OpenCV might decode every row, we still refuse it.
    path.write_bytes(data[:-12])
    with pytest.raises(InputError, match="truncated PNG"):
        read_image(path)


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="needs POSIX non-root")
def test_read_unreadable_file(tmp_path):
    path = tmp_path / "locked.png"
    write_image(path, np.zeros((2, 2), np.uint8))
    path.chmod(0)
    try:
        with pytest.raises(InputError, match=r"cannot read image file .*locked\.png.*permission"):
            read_image(path)
    finally:
        path.chmod(0o644)


def test_read_unreadable_file_any_user(tmp_path, monkeypatch):
    # Root can read a chmod-0 file, so simulate the OS refusing the read.
    path = tmp_path / "locked.png"
    write_image(path, np.zeros((2, 2), np.uint8))

    def refuse(self):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(Path, "read_bytes", refuse)
    with pytest.raises(InputError, match=r"cannot read image file .*locked\.png: Permission"):
        read_image(path)


def test_write_image_refuses_float_and_out_of_range(tmp_path):
    with pytest.raises(InputError, match=r"got float64.*quantise it first"):
        write_image(tmp_path / "f.png", np.zeros((4, 4)))
    with pytest.raises(InputError, match=r"got float32"):
        write_image(tmp_path / "f.tif", np.zeros((4, 4), np.float32))
    with pytest.raises(InputError, match=r"int64.*\[-1, 70000\], outside 0\.\.65535"):
        write_image(tmp_path / "i.png", np.array([[-1, 70000]]))
    with pytest.raises(InputError, match=r"int64.*astype\(np\.uint16\)"):
        write_image(tmp_path / "i.png", np.array([[0, 300]]))
    with pytest.raises(InputError, match=r"shape \(H, W\) or \(H, W, 3\); got \(4, 4, 4\)"):
        write_image(tmp_path / "a.png", np.zeros((4, 4, 4), np.uint8))
    with pytest.raises(InputError, match=r"\.jpg"):
        write_image(tmp_path / "a.jpg", np.zeros((4, 4), np.uint8))
    assert os.listdir(tmp_path) == []


def test_write_image_replaces_and_failure_keeps_old(tmp_path, monkeypatch):
    path = tmp_path / "a.png"
    write_image(path, np.full((2, 2), 1, np.uint8))
    write_image(path, np.full((2, 2), 2, np.uint8))
    assert read_image(path)[0, 0] == 2

    def crash(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", crash)
    with pytest.raises(InputError, match=r"cannot write .*a\.png: No space left"):
        write_image(path, np.full((2, 2), 3, np.uint8))
    monkeypatch.undo()
    assert read_image(path)[0, 0] == 2
    assert _temporaries(tmp_path) == []


# --------------------------------------------------------------------------- atomic helpers


def test_atomic_file_failure_leaves_nothing(tmp_path):
    target = tmp_path / "x.bin"
    atomic_write_bytes(target, b"old")
    seen = []
    with pytest.raises(RuntimeError, match="boom"), atomic_file(target) as fh:
        fh.write(b"new, half")
        seen.extend(_temporaries(tmp_path))
        raise RuntimeError("boom")
    assert target.read_bytes() == b"old"
    assert _temporaries(tmp_path) == []
    assert len(seen) == 1
    assert seen[0].startswith(".x.bin.")
    assert seen[0].endswith(".tmp")


def test_atomic_folder_names_and_exists(tmp_path):
    target = tmp_path / "out"
    with atomic_folder(target) as tmp:
        assert tmp.parent == tmp_path
        assert is_temporary_name(tmp.name)
        assert not target.exists()
        (tmp / "a").write_text("1")
    assert (target / "a").read_text() == "1"
    with pytest.raises(InputError, match=r"out already exists.*overwrite"):
        with atomic_folder(target):
            pass  # pragma: no cover
    (tmp_path / "file").write_text("x")
    with pytest.raises(InputError, match="not a folder"):
        with atomic_folder(tmp_path / "file", overwrite=True):
            pass  # pragma: no cover
    assert _temporaries(tmp_path) == []


def test_atomic_write_into_a_file_as_folder(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(InputError, match=r"cannot write .*file.*writable"):
        atomic_write_bytes(tmp_path / "file" / "a.bin", b"1")


# --------------------------------------------------------------------------- scans


def test_scan_round_trip(tmp_path):
    scan = _scan()
    folder = write_scan(scan, tmp_path / "scan_01")
    assert folder == tmp_path / "scan_01"
    back = read_scan(folder)
    assert set(back.frames) == {"part", "chrome_sphere"}
    for role, stack in scan.frames.items():
        assert back.frames[role].dtype == stack.dtype
        np.testing.assert_array_equal(back.frames[role], stack)
    assert dict(back.meta) == _plain_meta()
    assert back.path == folder
    assert back.pixel_size_mm == (0.05, 0.0625)
    assert _temporaries(tmp_path) == []


def test_scan_folder_layout(tmp_path):
    folder = write_scan(_scan(), tmp_path / "s")
    names = sorted(os.listdir(folder))
    assert names == [
        "chrome_sphere_00.png",
        "chrome_sphere_01.png",
        "chrome_sphere_02.png",
        "part_00.png",
        "part_01.png",
        "part_02.png",
        "part_03.png",
        "scan.toml",
    ]
    # 16-bit part frames are 16-bit PNGs by OpenCV's own reading.
    assert cv2.imread(str(folder / "part_00.png"), cv2.IMREAD_UNCHANGED).dtype == np.uint16
    text = (folder / "scan.toml").read_text()
    assert text.startswith('format = "lumiform-scan"\nformat_version = 1\n')
    assert "[[images]]" in text
    assert "shape = [12, 16]" in text
    doc = tomllib.loads(text)
    first = doc["images"][0]
    assert first["file"] == "part_00.png"
    assert first["role"] == "part"
    assert first["index"] == 0
    assert first["shape"] == [12, 16]
    assert first["dtype"] == "uint16"
    import hashlib

    assert first["sha256"] == hashlib.sha256((folder / "part_00.png").read_bytes()).hexdigest()
    colour = [e for e in doc["images"] if e["role"] == "chrome_sphere"]
    assert [e["index"] for e in colour] == [0, 1, 2]
    assert colour[0]["shape"] == [12, 16, 3]
    assert colour[0]["dtype"] == "uint8"


def test_scan_meta_edge_values_round_trip(tmp_path):
    import datetime

    meta = {
        "note": 'brackets [\n and "quotes", 1,\n',
        "lists": {"strings": ["a[", "1,", "]"], "empty": [], "mixed": [1, "x", 2.5]},
        "values": {"nan": float("nan"), "neg_inf": -np.inf, "tiny": 1e-300, "big": 2**62},
        "when": datetime.datetime(2024, 6, 11, 8, 30, 0),
        "path": Path("some/where"),
        "tuple": (1, 2),
    }
    back = read_scan(
        write_scan(Scan({"part": np.zeros((1, 2, 2), np.uint8)}, meta), tmp_path / "s")
    )
    got = dict(back.meta)
    assert np.isnan(got["values"].pop("nan"))
    assert got == {
        "note": meta["note"],
        "lists": {"strings": ["a[", "1,", "]"], "empty": [], "mixed": [1, "x", 2.5]},
        "values": {"neg_inf": -np.inf, "tiny": 1e-300, "big": 2**62},
        "when": meta["when"],
        "path": "some/where",  # paths are stored as strings, tuples as lists
        "tuple": [1, 2],
    }


def test_scan_many_frames_pad_indexes(tmp_path):
    scan = Scan({"part": np.zeros((101, 2, 2), np.uint8)}, {})
    folder = write_scan(scan, tmp_path / "s")
    assert (folder / "part_000.png").is_file()
    assert (folder / "part_100.png").is_file()
    assert read_scan(folder).images.shape == (101, 2, 2)


def test_write_scan_refuses_bad_input(tmp_path):
    with pytest.raises(InputError, match=r"float64.*Quantise the float frames first"):
        write_scan(Scan({"part": np.zeros((2, 3, 3))}, {}), tmp_path / "a")
    with pytest.raises(InputError, match=r"shape \(K, H, W\) or \(K, H, W, 3\)"):
        write_scan(Scan({"part": np.zeros((3, 3), np.uint8)}, {}), tmp_path / "a")
    with pytest.raises(InputError, match="role 'Part Two'"):
        frames = {"part": np.zeros((1, 2, 2), np.uint8), "Part Two": np.zeros((1, 2, 2), np.uint8)}
        write_scan(Scan(frames, {}), tmp_path / "a")
    ok = {"part": np.zeros((1, 2, 2), np.uint8)}
    with pytest.raises(InputError, match="reserved key"):
        write_scan(Scan(ok, {"images": 3}), tmp_path / "a")
    with pytest.raises(InputError, match=r"scan\.meta\['camera'\]\['gain'\]` is None"):
        write_scan(Scan(ok, {"camera": {"gain": None}}), tmp_path / "a")
    with pytest.raises(InputError, match="cannot store"):
        write_scan(Scan(ok, {"x": object()}), tmp_path / "a")
    with pytest.raises(InputError, match=r"must be a lumiform\.types\.Scan"):
        write_scan({"part": ok}, tmp_path / "a")
    with pytest.raises(InputError, match="reserved for temporary folders"):
        write_scan(Scan(ok, {}), tmp_path / ".a.1234.tmp")
    assert os.listdir(tmp_path) == []


def test_write_scan_does_not_modify_input(tmp_path):
    frames = {"part": _image(np.uint16, False)[None].repeat(2, axis=0)}
    meta = {"camera": {"pixel_size_mm": np.array([0.1, 0.1])}}
    before = frames["part"].copy()
    write_scan(Scan(frames, meta), tmp_path / "s")
    np.testing.assert_array_equal(frames["part"], before)
    assert frames["part"].flags.writeable
    assert isinstance(meta["camera"]["pixel_size_mm"], np.ndarray)


def test_write_scan_exists_and_overwrite(tmp_path):
    target = tmp_path / "s"
    write_scan(_scan(k_part=5), target)
    with pytest.raises(InputError, match=r"s already exists: replace it with --overwrite"):
        write_scan(_scan(), target)
    assert read_scan(target).images.shape[0] == 5
    new = Scan({"part": np.full((2, 3, 3), 7, np.uint8)}, {"modality": "color_ring"})
    write_scan(new, target, overwrite=True)
    back = read_scan(target)
    assert back.images.shape == (2, 3, 3)
    assert dict(back.meta) == {"modality": "color_ring"}
    assert sorted(os.listdir(target)) == ["part_00.png", "part_01.png", "scan.toml"]
    assert _temporaries(tmp_path) == []


def _crash_after_first(monkeypatch):
    """Make the scan's image writer fail on its second call, as a crash mid-write."""
    import lumiform.io.scan as scan_module

    calls = []
    real = scan_module.write_image

    def flaky(path, image):
        calls.append(path)
        if len(calls) > 1:
            raise OSError(5, "Input/output error")
        real(path, image)

    monkeypatch.setattr(scan_module, "write_image", flaky)
    return calls


def test_crash_mid_write_leaves_no_scan(tmp_path, monkeypatch):
    calls = _crash_after_first(monkeypatch)
    target = tmp_path / "s"
    with pytest.raises(InputError, match="Input/output error"):
        write_scan(_scan(), target)
    assert len(calls) == 2
    assert calls[0].parent.name.startswith(".s.")  # it was writing into a temporary folder
    assert not target.exists()
    assert os.listdir(tmp_path) == []
    with pytest.raises(InputError, match="scan folder not found"):
        read_scan(target)


def test_any_exception_mid_write_cleans_up(tmp_path, monkeypatch):
    import lumiform.io.scan as scan_module

    def boom(path, image):
        raise RuntimeError("camera unplugged")

    monkeypatch.setattr(scan_module, "write_image", boom)
    with pytest.raises(RuntimeError, match="camera unplugged"):
        write_scan(_scan(), tmp_path / "s")
    assert os.listdir(tmp_path) == []


def test_crash_during_overwrite_keeps_old_scan(tmp_path, monkeypatch):
    target = tmp_path / "s"
    old = _scan(k_part=5)
    write_scan(old, target)
    _crash_after_first(monkeypatch)
    with pytest.raises(InputError, match="Input/output error"):
        write_scan(Scan({"part": np.zeros((3, 2, 2), np.uint8)}, {}), target, overwrite=True)
    back = read_scan(target)
    np.testing.assert_array_equal(back.images, old.images)
    assert os.listdir(tmp_path) == ["s"]


def test_failed_rename_during_overwrite_restores_old(tmp_path, monkeypatch):
    target = tmp_path / "s"
    write_scan(_scan(k_part=5), target)
    real_rename = os.rename

    def rename(src, dst):
        if Path(dst) == target and ".old." not in Path(src).name:  # new folder cannot move in
            raise OSError(18, "Invalid cross-device link")
        real_rename(src, dst)

    monkeypatch.setattr(os, "rename", rename)
    with pytest.raises(InputError, match="cross-device"):
        write_scan(Scan({"part": np.zeros((3, 2, 2), np.uint8)}, {}), target, overwrite=True)
    monkeypatch.undo()
    assert read_scan(target).images.shape[0] == 5
    assert os.listdir(tmp_path) == ["s"]


def test_leftover_temporary_folders_are_not_scans(tmp_path):
    complete = write_scan(_scan(), tmp_path / "src")
    # A hard crash (power cut) after all files were written but before the rename.
    leftover = tmp_path / ".s.1a2b3c4d.tmp"
    shutil.copytree(complete, leftover)
    with pytest.raises(InputError, match=r"not found.*interrupted write \(\.s\.1a2b3c4d\.tmp\)"):
        read_scan(tmp_path / "s")
    with pytest.raises(InputError, match="temporary folder left by an interrupted write"):
        read_scan(leftover)
    # A stale temporary file inside a real scan folder is ignored.
    (complete / ".part_00.png.deadbeef.tmp").write_bytes(b"half")
    assert read_scan(complete).images.shape == (4, 12, 16)


def test_read_scan_missing_folder_and_toml(tmp_path):
    with pytest.raises(InputError, match=r"scan folder not found: .*nowhere"):
        read_scan(tmp_path / "nowhere")
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match=r"empty is not a lumiform scan folder: scan\.toml"):
        read_scan(tmp_path / "empty")
    (tmp_path / "file").write_text("x")
    with pytest.raises(InputError, match="is a file, not a scan folder"):
        read_scan(tmp_path / "file")


def _edit_toml(folder: Path, old: str, new: str, count: int = 1) -> None:
    path = folder / "scan.toml"
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, count))


def test_read_scan_corrupt_toml(tmp_path):
    folder = write_scan(_scan(), tmp_path / "s")
    _edit_toml(folder, "format_version = 1\n", "format_version = 1\nbroken = [1, \n")
    with pytest.raises(InputError, match=r"scan\.toml is not valid TOML: .*line \d+, column \d+"):
        read_scan(folder)
    (folder / "scan.toml").write_bytes(b"\xff\xfe")
    with pytest.raises(InputError, match="not UTF-8"):
        read_scan(folder)


def test_read_scan_format_and_version(tmp_path):
    folder = write_scan(_scan(), tmp_path / "s")
    _edit_toml(folder, "format_version = 1", "format_version = 2")
    with pytest.raises(InputError, match=r"format_version = 2.*newer lumiform: upgrade"):
        read_scan(folder)
    _edit_toml(folder, "format_version = 2", 'format_version = "one"')
    with pytest.raises(InputError, match="format_version = 'one'"):
        read_scan(folder)
    _edit_toml(folder, 'format_version = "one"', "format_version = 1")
    _edit_toml(folder, '"lumiform-scan"', '"other-scan"')
    with pytest.raises(InputError, match="format = 'other-scan'"):
        read_scan(folder)


def test_read_scan_missing_image(tmp_path):
    folder = write_scan(_scan(), tmp_path / "s")
    (folder / "part_02.png").unlink()
    with pytest.raises(InputError, match=r"image file .*part_02\.png .* is missing"):
        read_scan(folder)


def test_read_scan_truncated_image(tmp_path):
    folder = write_scan(_scan(), tmp_path / "s")
    path = folder / "part_01.png"
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match=r"part_01\.png does not match scan\.toml.*truncated"):
        read_scan(folder)


def test_read_scan_edited_image(tmp_path):
    folder = write_scan(_scan(), tmp_path / "s")
    image = read_image(folder / "chrome_sphere_01.png")
    image[0, 0, 0] ^= 1
    write_image(folder / "chrome_sphere_01.png", image)  # a valid PNG, different pixels
    with pytest.raises(InputError, match=r"chrome_sphere_01\.png does not match.*SHA-256"):
        read_scan(folder)


def test_read_scan_recorded_shape_mismatch(tmp_path):
    folder = write_scan(Scan({"part": np.zeros((1, 2, 3), np.uint8)}, {}), tmp_path / "s")
    _edit_toml(folder, "shape = [2, 3]", "shape = [3, 2]")
    with pytest.raises(InputError, match=r"part_00\.png is \(2, 3\) uint8 but scan\.toml records"):
        read_scan(folder)


def test_read_scan_index_gap_and_roles(tmp_path):
    folder = write_scan(_scan(), tmp_path / "s")
    _edit_toml(folder, "index = 3", "index = 4")
    with pytest.raises(InputError, match=r"role 'part' has image indexes \[0, 1, 2, 4\]"):
        read_scan(folder)
    folder = write_scan(_scan(), tmp_path / "t")
    _edit_toml(folder, 'role = "part"', 'role = "other"', count=4)
    with pytest.raises(InputError, match="no 'part' images"):
        read_scan(folder)
    folder = write_scan(_scan(), tmp_path / "u")
    _edit_toml(folder, 'file = "part_01.png"', 'file = "../part_01.png"')
    with pytest.raises(InputError, match="plain name"):
        read_scan(folder)
    folder = write_scan(_scan(), tmp_path / "v")
    _edit_toml(folder, "index = 2\n", "")
    with pytest.raises(InputError, match=r"`images\[2\].index` is required but missing"):
        read_scan(folder)


# --------------------------------------------------------------------------- height maps


def _heightmap() -> HeightMap:
    z = _rng().normal(0.0, 3.0, (31, 47)).astype(np.float32)
    z[0, 0] = np.nan
    z[10:12, 20:25] = np.nan
    meta = {"method": "dct", "options": {"iterations": np.int64(3), "tol": 1e-9}, "ok": True}
    return HeightMap(z, (0.0123456789, 0.045), meta)


def test_heightmap_round_trip_is_exact(tmp_path):
    hm = _heightmap()
    path = tmp_path / "z.tif"
    write_heightmap_tiff(path, hm)
    back = read_heightmap_tiff(path)
    assert back.z_mm.dtype == np.float32
    np.testing.assert_array_equal(back.z_mm, hm.z_mm)  # NaN positions included
    np.testing.assert_array_equal(back.mask, hm.mask)
    assert back.pixel_size_mm == (0.0123456789, 0.045)
    expected_meta = {"method": "dct", "options": {"iterations": 3, "tol": 1e-9}, "ok": True}
    assert dict(back.meta) == expected_meta
    assert _temporaries(tmp_path) == []


def test_heightmap_float64_is_stored_as_float32(tmp_path):
    z = np.array([[1.0 / 3.0, 123.456789012345], [np.nan, -1e-7]])
    write_heightmap_tiff(tmp_path / "z.tiff", HeightMap(z, (0.1, 0.1)))
    back = read_heightmap_tiff(tmp_path / "z.tiff")
    assert back.z_mm.dtype == np.float32
    np.testing.assert_array_equal(back.z_mm, z.astype(np.float32))
    # float32 keeps ~7 significant digits: relative error below 2**-24.
    finite = np.isfinite(z)
    rel = np.abs(back.z_mm[finite] - z[finite]) / np.abs(z[finite])
    assert rel.max() < 2.0**-24


def test_heightmap_resolution_tags(tmp_path):
    write_heightmap_tiff(tmp_path / "z.tif", _heightmap())
    with tifffile.TiffFile(tmp_path / "z.tif") as tif:
        page = tif.pages.first
        assert page.dtype == np.float32
        assert page.resolutionunit == tifffile.RESUNIT.CENTIMETER
        x_res, y_res = page.resolution  # pixels per cm
        info = json.loads(page.description)
    assert 10.0 / x_res == pytest.approx(0.0123456789, rel=1e-6)  # rationals: approximate
    assert 10.0 / y_res == pytest.approx(0.045, rel=1e-6)
    assert info["format"] == "lumiform-heightmap"
    assert info["pixel_size_mm"] == [0.0123456789, 0.045]


@pytest.mark.parametrize(
    ("unit", "res", "expected"), [("CENTIMETER", 400, 0.025), ("INCH", 254, 0.1)]
)
def test_foreign_tiff_pixel_size_from_tags(tmp_path, unit, res, expected):
    path = tmp_path / "foreign.tif"
    z = np.arange(12, dtype=np.float32).reshape(3, 4)
    tifffile.imwrite(path, z, resolution=(res, res / 2), resolutionunit=unit)
    back = read_heightmap_tiff(path)
    assert back.pixel_size_mm == pytest.approx((expected, 2 * expected), rel=1e-12)
    np.testing.assert_array_equal(back.z_mm, z)
    assert dict(back.meta) == {}


def test_foreign_tiff_without_scale_needs_pixel_size(tmp_path):
    path = tmp_path / "plain.tif"
    tifffile.imwrite(path, np.zeros((3, 4), np.uint16))
    with pytest.raises(
        InputError, match=r"plain\.tif does not state its pixel size.*pixel_size_mm="
    ):
        read_heightmap_tiff(path)
    back = read_heightmap_tiff(path, pixel_size_mm=(0.2, 0.3))
    assert back.pixel_size_mm == (0.2, 0.3)
    assert back.z_mm.dtype == np.float64  # integer heights promoted as HeightMap does


def test_pixel_size_override_beats_metadata(tmp_path):
    write_heightmap_tiff(tmp_path / "z.tif", _heightmap())
    assert read_heightmap_tiff(tmp_path / "z.tif", pixel_size_mm=(1, 2)).pixel_size_mm == (1, 2)
    with pytest.raises(InputError, match=r"pixel_size_mm\[1\]"):
        read_heightmap_tiff(tmp_path / "z.tif", pixel_size_mm=(1, 0))


def test_heightmap_read_errors(tmp_path):
    with pytest.raises(InputError, match=r"height-map file not found: .*none\.tif"):
        read_heightmap_tiff(tmp_path / "none.tif")
    (tmp_path / "text.tif").write_text("not a tiff")
    with pytest.raises(InputError, match=r"cannot read height map .*text\.tif"):
        read_heightmap_tiff(tmp_path / "text.tif")
    write_heightmap_tiff(tmp_path / "z.tif", _heightmap())
    data = (tmp_path / "z.tif").read_bytes()
    (tmp_path / "half.tif").write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match=r"cannot read height map .*half\.tif.*truncated"):
        read_heightmap_tiff(tmp_path / "half.tif")
    tifffile.imwrite(tmp_path / "rgb.tif", np.zeros((3, 4, 3), np.uint8), photometric="rgb")
    with pytest.raises(InputError, match=r"rgb\.tif has shape \(3, 4, 3\)"):
        read_heightmap_tiff(tmp_path / "rgb.tif", pixel_size_mm=(1, 1))
    tifffile.imwrite(tmp_path / "inf.tif", np.array([[np.inf, 0]], np.float32))
    with pytest.raises(InputError, match=r"inf\.tif holds 1 infinite"):
        read_heightmap_tiff(tmp_path / "inf.tif", pixel_size_mm=(1, 1))


def test_heightmap_write_errors(tmp_path):
    with pytest.raises(InputError, match=r"must be a lumiform\.types\.HeightMap"):
        write_heightmap_tiff(tmp_path / "z.tif", np.zeros((2, 2)))
    with pytest.raises(InputError, match=r"\.tif or \.tiff"):
        write_heightmap_tiff(tmp_path / "z.png", _heightmap())
    with pytest.raises(InputError, match="cannot be stored"):
        bad_meta = HeightMap(np.zeros((2, 2)), (1, 1), {"x": {1, 2}})
        write_heightmap_tiff(tmp_path / "z.tif", bad_meta)
    assert os.listdir(tmp_path) == []


# --------------------------------------------------------------------------- previews


def _count(rgb: np.ndarray, colour) -> int:
    """Pixels of exactly `colour` (RGB) in a preview."""
    return int((rgb == np.asarray(colour, np.uint8)).all(axis=2).sum())


def _cmap(name: str, value: float) -> list[int]:
    """matplotlib's colour for `value` in [0, 1] (independent of previews.py)."""
    from matplotlib import colormaps

    return list(colormaps[name](value, bytes=True)[:3])


MAGENTA = (255, 0, 255)


def test_height_preview_true_range_colour_bar_and_invalid(tmp_path):
    """Two flat halves at the ends of the scale, a NaN corner: the colours and the scale."""
    z = np.zeros((40, 60))
    z[:, 30:] = 25.0
    z[:10, :15] = np.nan
    before = z.copy()
    scale = write_height_preview(tmp_path / "z.png", HeightMap(z, (0.5, 0.5)))
    np.testing.assert_array_equal(z, before)
    assert (scale.low, scale.high) == (0.0, 25.0)  # the true range: nothing clipped
    assert (scale.data_min, scale.data_max, scale.unit) == (0.0, 25.0, "mm")
    assert not scale.clipped and scale.extend == "neither"
    assert scale.valid == pytest.approx(1 - 150 / 2400)
    rgb = read_image(tmp_path / "z.png")
    assert rgb.dtype == np.uint8 and rgb.ndim == 3 and rgb.shape[1] >= 480  # a figure
    # flat ground keeps its exact colour under the relief shading; the halves are
    # drawn at least 480 px wide in all (the map is scaled up, nearest pixel)
    area = rgb.shape[1] * rgb.shape[0]
    low, high = _count(rgb, _cmap("viridis", 0.0)), _count(rgb, _cmap("viridis", 1.0))
    assert low > 0.08 * area and high > 0.12 * area
    assert _count(rgb, MAGENTA) > 0.02 * area  # the NaN corner (and the caption's swatch)


def test_height_preview_clipping_is_marked(tmp_path):
    z = np.linspace(0.0, 10.0, 200).reshape(10, 20)
    scale = write_height_preview(tmp_path / "c.png", z, value_range=(2, 8), colormap="turbo")
    assert (scale.low, scale.high) == (2.0, 8.0)
    assert scale.below == pytest.approx((z < 2).mean()) and scale.above == (z > 8).mean()
    assert scale.extend == "both" and "beyond the colour scale" in " ".join(scale.caption())
    robust = write_height_preview(tmp_path / "r.png", z, robust=True)
    assert (robust.low, robust.high) == (np.percentile(z, 1), np.percentile(z, 99))
    assert robust.below == pytest.approx(0.01) and robust.extend == "both"
    assert _count(read_image(tmp_path / "c.png"), MAGENTA) == 0  # no invalid pixel, no swatch


def test_height_preview_shading_is_neutral_on_flat_ground():
    """Flat ground keeps its colour; a 45° slope facing the light (upper left) gets lighter,
    one facing away darker."""
    from lumiform.io.previews import false_colour, preview_scale

    x = np.arange(90)
    z = np.select([x < 30, x < 60], [0.0, 40.0 + (x - 30)], 40.0 + (89 - x))
    z = np.repeat(z[None, :].astype(float), 40, axis=0)  # flat | rises to +x | falls to +x
    scale = preview_scale(z, unit="mm")
    plain = false_colour(z, scale, "viridis").astype(int)
    shaded = false_colour(z, scale, "viridis", shade_by=z, pixel_size_mm=(1.0, 1.0)).astype(int)
    np.testing.assert_array_equal(shaded[:, :29], plain[:, :29])  # flat: unchanged
    # rising to +x: the normal leans to −x, toward the light → lighter
    assert shaded[:, 32:58].sum() > plain[:, 32:58].sum()
    assert shaded[:, 62:88].sum() < plain[:, 62:88].sum()  # facing away → darker


def test_height_preview_edges(tmp_path):
    flat = np.full((30, 40), 2.0)
    scale = write_height_preview(tmp_path / "flat.png", flat)
    assert (scale.low, scale.high) == (1.999, 2.001) and scale.data_min == 2.0
    rgb = read_image(tmp_path / "flat.png")
    assert _count(rgb, _cmap("viridis", 0.5)) > 0.2 * rgb.shape[0] * rgb.shape[1]
    empty = np.full((30, 40), np.nan)
    scale = write_height_preview(tmp_path / "nan.png", empty)
    assert np.isnan(scale.low) and np.isnan(scale.data_max) and scale.valid == 0.0
    assert scale.caption() == ("no valid pixel",)
    assert _count(read_image(tmp_path / "nan.png"), MAGENTA) > 1000
    with pytest.raises(InputError, match="`colormap` must be one of"):
        write_height_preview(tmp_path / "a.png", flat, colormap="jet")
    with pytest.raises(InputError, match=r"must end in \.png"):
        write_height_preview(tmp_path / "a.jpg", flat)
    with pytest.raises(InputError, match=r"shape \(H, W\)"):
        write_height_preview(tmp_path / "a.png", np.zeros((2, 2, 2)))
    with pytest.raises(InputError, match="low < high"):
        write_height_preview(tmp_path / "a.png", flat, value_range=(1, 1))
    with pytest.raises(InputError, match="pixel_size_mm"):
        write_height_preview(tmp_path / "a.png", flat, pixel_size_mm=(0.1, -1))


def test_normals_preview_encoding(tmp_path):
    n = np.zeros((40, 60, 3))
    n[..., 2] = 1.0
    n[:, 30:] = [1.0, 0.0, 0.0]  # facing right → red
    n[:20, :30] = [0.0, 1.0, 0.0]  # facing up (lumiform's y) → green
    n[30:, :10] = np.nan
    before = n.copy()
    write_normals_preview(tmp_path / "n.png", n, pixel_size_mm=(0.1, 0.1))
    rgb = read_image(tmp_path / "n.png")
    np.testing.assert_array_equal(n, before)
    area = rgb.shape[0] * rgb.shape[1]
    assert _count(rgb, (128, 128, 255)) > 0.05 * area  # facing the camera
    assert _count(rgb, (255, 128, 128)) > 0.15 * area
    assert _count(rgb, (128, 255, 128)) > 0.08 * area
    assert _count(rgb, MAGENTA) > 0.01 * area
    with pytest.raises(InputError, match="unit vectors"):
        write_normals_preview(tmp_path / "bad.png", np.full((2, 2, 3), 2.0))
    with pytest.raises(InputError, match=r"\(H, W, 3\)"):
        write_normals_preview(tmp_path / "bad.png", np.zeros((2, 2)))


def test_gray_preview(tmp_path):
    albedo = np.full((30, 60), 0.25)
    albedo[:, 20:40] = 0.5
    albedo[:, 40:] = 0.75
    albedo[0, 0] = np.nan
    scale = write_gray_preview(tmp_path / "a.png", albedo, label="albedo")
    assert (scale.low, scale.high, scale.clipped) == (0.25, 0.75, False)
    rgb = read_image(tmp_path / "a.png")
    area = rgb.shape[0] * rgb.shape[1]
    assert _count(rgb, _cmap("gray", 0.5)) > 0.1 * area and _count(rgb, MAGENTA) > 0
    ramp = np.linspace(0.0, 1.0, 1800).reshape(30, 60)
    ramp[0, 0] = np.nan
    colour = np.stack([ramp, ramp / 2, ramp / 4], axis=-1)
    scale = write_gray_preview(tmp_path / "c.png", colour, robust=True)
    assert scale.valid == pytest.approx(1 - 1 / 1800) and scale.clipped
    with pytest.raises(InputError, match="infinite"):
        write_gray_preview(tmp_path / "x.png", np.array([[np.inf, 0.0]]))
    assert _temporaries(tmp_path) == []
