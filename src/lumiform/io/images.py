"""Read and write camera images (PNG, TIFF, TGA, BMP, JPEG; 8 or 16 bit).

Images are NumPy arrays ``(H, W)`` for gray or ``(H, W, 3)`` for colour in
**RGB** order (OpenCV's own order is BGR; the conversion happens here and
nowhere else). The dtype of the file is kept: 8-bit files give ``uint8``,
16-bit files ``uint16``. An alpha channel is dropped.

Decoding uses OpenCV (``cv2.IMREAD_UNCHANGED``), and Pillow for Truevision
TGA, which OpenCV does not read. Writing
supports PNG and TIFF, ``uint8`` or ``uint16``, and is atomic.
"""

from __future__ import annotations

import io
import os
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from lumiform._checks import shape_str
from lumiform.errors import InputError
from lumiform.io._atomic import atomic_write_bytes

__all__ = ["read_image", "read_images", "write_image"]

READ_SUFFIXES = (".bmp", ".jpeg", ".jpg", ".png", ".tga", ".tif", ".tiff")
"""File name endings :func:`read_image` is meant for (others are tried by content)."""

WRITE_SUFFIXES = (".png", ".tif", ".tiff")
"""File name endings :func:`write_image` writes."""

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_PNG_IEND = b"\x00\x00\x00\x00IEND\xae\x42\x60\x82"


def _read_bytes(path: str | os.PathLike[str], what: str = "image file") -> bytes:
    """Read a whole file, turning every OS failure into an :class:`InputError`.

    Parameters
    ----------
    path : str or os.PathLike
        File to read.
    what : str
        How to call the file in messages (``"image file"``, ``"scan.toml"``).

    Returns
    -------
    bytes
        The file content.

    Raises
    ------
    InputError
        If the file does not exist, is a folder or cannot be read.
    """
    p = Path(path)
    if not p.exists():
        raise InputError(f"{what} not found: {p}. Check the path and the file name.")
    if p.is_dir():
        raise InputError(f"{what} {p} is a folder, not a file. Pass the path of a file.")
    try:
        return p.read_bytes()
    except OSError as err:
        raise InputError(
            f"cannot read {what} {p}: {err.strerror or err}. "
            "Check the file permissions and that the disk is readable."
        ) from err


def _decode(data: bytes, path: str | os.PathLike[str]) -> np.ndarray:
    """Decode image file content to ``(H, W)`` or ``(H, W, 3)`` RGB, dtype kept.

    Parameters
    ----------
    data : bytes
        The whole file content.
    path : str or os.PathLike
        Where it came from: used for messages and to recognise TGA files.

    Returns
    -------
    numpy.ndarray
        The image, alpha dropped, colour in RGB order.

    Raises
    ------
    InputError
        If the content is empty, truncated or in a format that cannot be read.
    """
    p = Path(path)
    if len(data) == 0:
        raise InputError(f"image file {p} is empty (0 bytes). Capture or copy it again.")
    if data.startswith(_PNG_SIGNATURE) and data.rfind(_PNG_IEND) < 0:
        # OpenCV may decode the rows it has; a PNG without its end chunk is incomplete.
        raise InputError(
            f"image file {p} is a truncated PNG (its end marker is missing, "
            f"{len(data)} bytes). The write or copy was interrupted: capture or copy it again."
        )
    if p.suffix.lower() == ".tga":
        image = _decode_tga(data, p)
    else:
        import cv2  # on first use: OpenCV costs a quarter of a second to import

        buffer = np.frombuffer(data, dtype=np.uint8)
        decoded: np.ndarray | None
        try:
            decoded = cv2.imdecode(buffer, cv2.IMREAD_UNCHANGED)
        except cv2.error:
            decoded = None
        if decoded is None:
            raise InputError(
                f"cannot decode image file {p} ({len(data)} bytes): it is truncated, corrupt "
                f"or not an image OpenCV reads (expected one of {', '.join(READ_SUFFIXES)}). "
                "Check the file, or convert it to PNG or TIFF."
            )
        image = _from_opencv(decoded)
    if image.dtype not in (np.dtype(np.uint8), np.dtype(np.uint16), np.dtype(np.float32)):
        raise InputError(
            f"image file {p} holds {image.dtype} pixels; lumiform reads 8-bit, 16-bit "
            "(or 32-bit float) images. Convert the file to 8- or 16-bit PNG or TIFF."
        )
    return image


def _from_opencv(image: np.ndarray) -> np.ndarray:
    """OpenCV's (H, W[, C]) BGR[A] to (H, W) gray or (H, W, 3) RGB."""
    if image.ndim == 3:
        channels = image.shape[2]
        if channels == 1:
            return image[:, :, 0]
        if channels == 2:  # gray + alpha
            return np.ascontiguousarray(image[:, :, 0])
        return np.ascontiguousarray(image[:, :, 2::-1])  # BGR(A) → RGB, alpha dropped
    return image


def _decode_tga(data: bytes, path: Path) -> np.ndarray:
    """Decode a Truevision TGA with Pillow (OpenCV has no TGA codec)."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(io.BytesIO(data), formats=["TGA"]) as tga:
            tga.load()
            img: Image.Image = tga
            if img.mode in ("P", "PA", "LA", "RGBA"):
                img = img.convert("L" if img.mode == "LA" else "RGB")
            if img.mode not in ("L", "RGB"):
                raise InputError(
                    f"cannot read TGA file {path}: pixel mode {img.mode!r} is not supported. "
                    "Convert it to an 8-bit gray or RGB PNG or TIFF."
                )
            return np.array(img)
    except (OSError, UnidentifiedImageError, SyntaxError, ValueError) as err:
        raise InputError(
            f"cannot read TGA file {path}: it is truncated, corrupt or not a TGA image ({err}). "
            "Convert it to PNG or TIFF, or capture it again."
        ) from err


def read_image(path: str | os.PathLike[str]) -> np.ndarray:
    """Read one image file.

    Parameters
    ----------
    path : str or os.PathLike
        A PNG, TIFF (first page), TGA, BMP or JPEG file, 8 or 16 bit.

    Returns
    -------
    numpy.ndarray
        ``(H, W)`` for gray or ``(H, W, 3)`` in RGB order, with the file's dtype
        (``uint8`` or ``uint16``; ``float32`` for float TIFFs). Alpha is dropped.

    Raises
    ------
    InputError
        If the file is missing, unreadable, empty, truncated or not an image.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> with tempfile.TemporaryDirectory() as d:
    ...     path = pathlib.Path(d) / "frame.png"
    ...     write_image(path, np.full((2, 3), 4000, dtype=np.uint16))
    ...     image = read_image(path)
    >>> image.shape, image.dtype, int(image[0, 0])
    ((2, 3), dtype('uint16'), 4000)
    """
    return _decode(_read_bytes(path), path)


def read_images(paths: Iterable[str | os.PathLike[str]]) -> np.ndarray:
    """Read images of one size into a stack.

    Parameters
    ----------
    paths : iterable of str or os.PathLike
        Image files in stack order (at least one).

    Returns
    -------
    numpy.ndarray
        ``(K, H, W)`` for gray or ``(K, H, W, 3)`` RGB, with the files' dtype.

    Raises
    ------
    InputError
        If `paths` is empty, any file cannot be read (see :func:`read_image`),
        or the images differ in size, channel count or bit depth (the message
        names the first file that differs and the first file).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> with tempfile.TemporaryDirectory() as d:
    ...     files = [pathlib.Path(d) / f"{k}.png" for k in range(3)]
    ...     for k, f in enumerate(files):
    ...         write_image(f, np.full((4, 5, 3), k, dtype=np.uint8))
    ...     stack = read_images(files)
    >>> stack.shape, stack.dtype
    ((3, 4, 5, 3), dtype('uint8'))
    """
    path_list = [Path(p) for p in paths] if not isinstance(paths, str | os.PathLike) else None
    if path_list is None:
        raise InputError(
            f"`paths` must be a list of image files; got the single path {paths!r}. "
            "Use read_image for one file, or pass [path]."
        )
    if not path_list:
        raise InputError("`paths` is empty; pass at least one image file.")
    images = [read_image(p) for p in path_list]
    first = images[0]
    for p, image in zip(path_list[1:], images[1:], strict=True):
        if image.shape != first.shape or image.dtype != first.dtype:
            raise InputError(
                f"image file {p} is {_describe(image)} but the first image {path_list[0]} "
                f"is {_describe(first)}. All images of a stack need the same size, "
                "channels and bit depth: re-capture or convert the odd one."
            )
    return np.stack(images)


def _describe(image: np.ndarray) -> str:
    h, w = image.shape[:2]
    kind = "RGB" if image.ndim == 3 else "gray"
    return f"{w}x{h} {kind} {image.dtype}"


def _encode(image: np.ndarray, suffix: str, name: str = "image") -> bytes:
    """Encode a ``uint8``/``uint16`` gray or RGB image as PNG or TIFF bytes.

    Parameters
    ----------
    image : numpy.ndarray
        ``(H, W)`` or ``(H, W, 3)`` RGB, dtype ``uint8`` or ``uint16``.
    suffix : str
        ``".png"``, ``".tif"`` or ``".tiff"``.
    name : str
        Parameter name for messages.

    Returns
    -------
    bytes
        The complete file content.

    Raises
    ------
    InputError
        For another suffix, shape or dtype (floats and other integer types are
        refused, not clipped: convert them first).
    """
    suffix = suffix.lower()
    if suffix not in WRITE_SUFFIXES:
        raise InputError(
            f"cannot write images as {suffix or 'files without a suffix'}; "
            f"use one of {', '.join(WRITE_SUFFIXES)}."
        )
    arr = np.asarray(image)
    if arr.dtype not in (np.uint8, np.uint16):
        if arr.dtype.kind in "iub" and arr.size:
            lo, hi = arr.min(), arr.max()
            fix = (
                f"values span [{lo}, {hi}], outside 0..65535: rescale them first"
                if lo < 0 or hi > 65535
                else f"values span [{lo}, {hi}]: convert with `{name}.astype(np.uint16)` "
                "(or np.uint8 if they fit in 0..255)"
            )
        elif arr.dtype.kind == "f":
            fix = (
                "quantise it first, for example "
                f"`np.round(np.clip({name}, 0, 1) * 65535).astype(np.uint16)` for values in "
                "0..1 (lumiform does not clip or rescale silently)"
            )
        else:
            fix = "convert it to np.uint8 or np.uint16"
        raise InputError(
            f"`{name}` must be uint8 or uint16 to be written as an image; got {arr.dtype}: {fix}."
        )
    if not (arr.ndim == 2 or (arr.ndim == 3 and arr.shape[2] == 3)) or 0 in arr.shape:
        raise InputError(
            f"`{name}` must have shape (H, W) or (H, W, 3); got {shape_str(arr.shape)}."
        )
    import cv2  # on first use: OpenCV costs a quarter of a second to import

    bgr = arr if arr.ndim == 2 else np.ascontiguousarray(arr[:, :, ::-1])
    try:
        ok, buffer = cv2.imencode(suffix, bgr)
    except cv2.error as err:  # pragma: no cover - shapes and dtypes are checked above
        raise InputError(f"OpenCV could not encode `{name}` as {suffix}: {err}") from err
    if not ok:  # pragma: no cover
        raise InputError(f"OpenCV could not encode `{name}` as {suffix}.")
    return buffer.tobytes()


def write_image(path: str | os.PathLike[str], image: np.ndarray) -> None:
    """Write a ``uint8`` or ``uint16`` image as PNG or TIFF, atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Target file ending in ``.png``, ``.tif`` or ``.tiff``; replaced if it
        exists. Missing parent folders are created.
    image : numpy.ndarray
        ``(H, W)`` gray or ``(H, W, 3)`` RGB, dtype ``uint8`` or ``uint16``.
        Not modified.

    Raises
    ------
    InputError
        For another suffix, shape or dtype (float images are refused with the
        conversion to use, never clipped), or if the file cannot be written.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> rgb = np.zeros((4, 5, 3), dtype=np.uint8)
    >>> rgb[..., 0] = 255  # red
    >>> with tempfile.TemporaryDirectory() as d:
    ...     write_image(pathlib.Path(d) / "red.png", rgb)
    ...     back = read_image(pathlib.Path(d) / "red.png")
    >>> back[0, 0].tolist()
    [255, 0, 0]
    """
    target = Path(path)
    atomic_write_bytes(target, _encode(image, target.suffix))
