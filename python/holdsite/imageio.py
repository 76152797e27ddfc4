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


def write_image(path: str | os.PathLike, image: np.ndarray) -> None:
    """Writes a uint8/uint16 gray or an RGB uint8 (rows, cols, 3) array; the format follows the extension."""
    image = np.asarray(image)
    if image.ndim == 3:
        image = np.ascontiguousarray(image[:, :, ::-1])  # RGB in, BGR for OpenCV
    _core.write_image(os.fspath(path), image)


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
