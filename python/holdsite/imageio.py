"""Image files and conversions for the detector (file I/O through OpenCV's imgcodecs in _core)."""

from __future__ import annotations

import os

import numpy as np

from . import _core


def read_image(path: str | os.PathLike, *, invert_depth: bool = False) -> np.ndarray:
    """Reads a gray PNG/PGM (uint8) or a 16-bit depth PNG (uint16) for the detector.

    Depth images are taken as "higher is brighter"; ``invert_depth=True`` flips a 16-bit image
    whose values grow away from the camera (0 stays 0: no return). Colour files raise a
    ValueError naming the file: the detector wants one channel.
    """
    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(f"{path}: no such file")
    if os.path.isdir(path):
        raise _core.ImageFileError(f"{path}: is a directory, expected an image file")
    img = _core.read_image(path)
    if img.ndim == 3:
        raise _core.ImageFileError(
            f"{path}: has {img.shape[2]} channels; expected a single-channel gray (8-bit) or depth (16-bit) image"
        )
    if invert_depth:
        if img.dtype != np.uint16:
            raise ValueError(f"{path}: invert_depth applies to 16-bit depth images, this one is {img.dtype}")
        valid = img > 0
        img = np.where(valid, 65535 - img, 0).astype(np.uint16)
    return img


# A 16-bit depth PNG may state its scale in a tEXt chunk with this keyword (mm per count, as a
# decimal number): `holdsite render --depth` writes it, `holdsite detect` reads it.
DEPTH_SCALE_KEY = b"depth_mm_per_count"
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _png_chunks(data: bytes):
    """(type, body, offset) of each chunk of a PNG file's bytes, up to IEND or a cut-short chunk."""
    i = len(_PNG_SIGNATURE)
    while i + 8 <= len(data):
        n = int.from_bytes(data[i:i + 4], "big")
        kind = data[i + 4:i + 8]
        if i + 12 + n > len(data):
            return
        yield kind, data[i + 8:i + 8 + n], i
        if kind == b"IEND":
            return
        i += 12 + n


def read_depth_scale(path: str | os.PathLike) -> float | None:
    """The mm per count a PNG states in its ``depth_mm_per_count`` tEXt chunk; None when it has
    none (or is no PNG). A chunk that is not a number in (0, 10] is a ValueError naming the file."""
    path = os.fspath(path)
    with open(path, "rb") as f:
        data = f.read()
    if not data.startswith(_PNG_SIGNATURE):
        return None
    for kind, body, _ in _png_chunks(data):
        if kind == b"tEXt" and body.split(b"\0", 1)[0] == DEPTH_SCALE_KEY:
            text = body.split(b"\0", 1)[1].decode("latin-1") if b"\0" in body else ""
            try:
                v = float(text)
            except ValueError:
                v = float("nan")
            if not 0 < v <= 10:
                raise ValueError(f"{path}: tEXt {DEPTH_SCALE_KEY.decode()} = {text!r}: out of range; "
                                 "expected a number of mm per count in (0, 10]")
            return v
    return None


def _add_png_text(path: str, key: bytes, value: str) -> None:
    """Inserts a tEXt chunk right after IHDR of the PNG at ``path`` (OpenCV writes none)."""
    import zlib

    with open(path, "rb") as f:
        data = f.read()
    body = key + b"\0" + value.encode("latin-1")
    chunk = len(body).to_bytes(4, "big") + b"tEXt" + body + zlib.crc32(b"tEXt" + body).to_bytes(4, "big")
    ihdr_end = len(_PNG_SIGNATURE) + 12 + int.from_bytes(data[8:12], "big")
    with open(path, "wb") as f:
        f.write(data[:ihdr_end] + chunk + data[ihdr_end:])


def write_image(path: str | os.PathLike, image: np.ndarray, *, depth_mm_per_count: float | None = None) -> None:
    """Writes a uint8/uint16 gray or an RGB uint8 (rows, cols, 3) array; the format follows the extension.
    ``depth_mm_per_count``: a uint16 depth image's scale, stated in the PNG (read_depth_scale)."""
    image = np.asarray(image)
    if image.ndim == 3:
        image = np.ascontiguousarray(image[:, :, ::-1])  # RGB in, BGR for OpenCV
    path = os.fspath(path)
    if depth_mm_per_count is not None:
        v = float(depth_mm_per_count)
        if image.dtype != np.uint16 or not path.lower().endswith(".png"):
            raise ValueError(f"{path}: depth_mm_per_count is stated only in a 16-bit PNG")
        if not 0 < v <= 10:
            raise ValueError(f"{path}: depth_mm_per_count = {v}: out of range; expected (0, 10] mm per count")
    _core.write_image(path, image)
    if depth_mm_per_count is not None:
        _add_png_text(path, DEPTH_SCALE_KEY, repr(float(depth_mm_per_count)))


def depth_to_uint16(depth: np.ndarray, *, near: float | None = None, far: float | None = None) -> np.ndarray:
    """Converts a float depth image (distance from the camera, e.g. metres) to uint16 "higher is brighter".

    ``near``..``far`` maps to 65535..1; 0 marks no return. NaN or infinite values raise a
    ValueError, since a silent fill would invent surfaces.
    """
    depth = np.asarray(depth)
    if depth.ndim != 2 or depth.size == 0:
        raise ValueError(f"depth must be a non-empty 2-D array, got shape {depth.shape}")
    if depth.dtype.kind != "f":
        raise ValueError(f"depth must be a float array, got dtype {depth.dtype}")
    bad = ~np.isfinite(depth)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise ValueError(f"depth has {int(bad.sum())} NaN or infinite values (first at row {r}, col {c}); "
                         "mask or fill them before detection")
    near = float(depth.min()) if near is None else float(near)
    far = float(depth.max()) if far is None else float(far)
    if not far > near:
        return np.full(depth.shape, 32768, np.uint16)
    t = np.clip((far - depth) / (far - near), 0.0, 1.0)
    return (1 + np.round(t * 65534)).astype(np.uint16)


def to_detector_input(image: np.ndarray, *, bits: int = 8) -> np.ndarray:
    """Scales a uint16 image to uint8 (min..max → 0..255) for display or 8-bit pipelines."""
    image = np.asarray(image)
    if bits != 8:
        raise ValueError("only bits=8 is supported")
    if image.dtype == np.uint8:
        return image
    lo, hi = int(image.min()), int(image.max())
    if hi == lo:
        return np.zeros(image.shape, np.uint8)
    return np.round((image.astype(np.float64) - lo) * (255.0 / (hi - lo))).astype(np.uint8)
