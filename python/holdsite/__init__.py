"""holdsite: bin picking with parallel-jaw matched filters.

After Matched Filters for Bin Picking (1984). The vision core is C++ (``holdsite._core``); this
package re-exports it with NumPy in and out, and adds the command line and the experiments.

    >>> import holdsite
    >>> sites = holdsite.detect(image)                      # 2-D uint8 or uint16 array
    >>> [(h.x, h.y, h.angle_deg, h.magnitude, h.rank) for h in sites]
"""

from __future__ import annotations

from . import _core
from ._core import (
    ConfigError,
    Detector,
    DetectorConfig,
    FailureMemory,
    Holdsite,
    ImageFileError,
    MatchedFilter,
    ordered_peaks,
    paper_angle,
    pj_response,
    steerable_angle,
    two_filter_angle,
)
from .imageio import depth_to_uint16, read_image, to_detector_input, write_image
from .node import VisionNode, vision_node

__version__ = _core.__version__

__all__ = [
    "ConfigError",
    "Detector",
    "DetectorConfig",
    "FailureMemory",
    "Holdsite",
    "ImageFileError",
    "MatchedFilter",
    "ordered_peaks",
    "depth_to_uint16",
    "detect",
    "overlay",
    "paper_angle",
    "pj_response",
    "read_image",
    "steerable_angle",
    "to_detector_input",
    "two_filter_angle",
    "VisionNode",
    "vision_node",
    "write_image",
]


# Configured detectors, reused from call to call: configuring one (buffers, kernels, thread pool)
# costs far more than analysing a 128² image. Keyed by the config object itself (configs are
# immutable; the entry keeps it alive, so its id stays its own), the shape and the dtype; the
# last one used is also kept on its own, checked first. A call takes its detector out while it
# runs and puts it back after, so two threads never share one.
_DETECTORS: dict = {}
_DETECTORS_MAX = 8
_LAST = None  # (config, shape, dtype, detector, its bound _detect_if_matching) of the last call
_DEFAULT_CONFIG = None


def detect(image, config: DetectorConfig | None = None, memory: FailureMemory | None = None) -> list[Holdsite]:
    """Holdsites in one image, strongest first.

    ``image``: 2-D C-contiguous uint8 (gray) or uint16 (depth, higher is brighter) array; it is
    read in place, not copied. ``memory``: an optional FailureMemory whose active sites are
    inhibited; the call counts one image for it. Returns an empty list for an empty bin.
    The detector configured for a (config, shape, dtype) is kept and reused by later calls.
    """
    global _LAST
    # Taken out with no call in between, so no other thread runs between the read and the write.
    entry = _LAST
    _LAST = None
    try:
        # The fast path: the last detector, if it was configured for this config and the image's
        # shape and dtype (checked in C++: it answers None otherwise).
        out = entry[4](image, memory) if entry is not None and entry[0] is config else None
        if out is None:
            last, entry = entry, None  # _configured puts it back in the cache
            entry = _configured(image, config, last)
            out = entry[3].detect(image, memory)
        return out
    finally:
        if entry is not None:  # (None: no detector for this image, which is no array detect takes)
            if _LAST is None:
                _LAST = entry
            else:
                _keep(entry)


def _configured(image, config, last):
    """The cache entry for (config, image's shape and dtype): kept, or configured now. ``last``,
    the entry taken out by the caller that did not match, goes back to the cache."""
    global _DEFAULT_CONFIG
    if last is not None:
        _keep(last)
    try:
        shape, dtype = image.shape, image.dtype
    except AttributeError:
        _core.check_image(image)  # says what is wrong with it
        raise
    entry = _DETECTORS.pop((id(config), shape, dtype.num), None)
    if entry is None or entry[0] is not config:
        image = _core.check_image(image)
        if config is None and _DEFAULT_CONFIG is None:
            _DEFAULT_CONFIG = DetectorConfig()
        det = Detector(config if config is not None else _DEFAULT_CONFIG, image.shape, image.dtype.name)
        entry = (config, shape, dtype, det, det._detect_if_matching)
    return entry


def _keep(entry):
    if len(_DETECTORS) >= _DETECTORS_MAX:
        _DETECTORS.pop(next(iter(_DETECTORS)))
    _DETECTORS[(id(entry[0]), entry[1], entry[2].num)] = entry


def overlay(image, holdsites, config: DetectorConfig | None = None, scale: int = 4, rank_by_order: bool = False,
            max_side: int | None = None):
    """An RGB uint8 picture of ``image`` with the jaws of each holdsite drawn, enlarged ``scale``×
    (``rank_by_order``: numbered in list order rather than by their own rank). ``max_side``: the
    picture's longer side at most this many pixels (memory and file size grow with its square):
    the enlargement shrinks to fit, and an image longer than that is drawn at its own size and
    reduced by averaging blocks of f×f pixels, f the smallest integer that fits."""
    import numpy as np

    config = config or DetectorConfig()
    gray = image if image.dtype == np.uint8 else to_detector_input(image, bits=8)
    k = scale
    if max_side is not None:
        if max_side < 1:
            raise ValueError(f"overlay: max_side {max_side} must be >= 1")
        k = max(1, min(scale, max_side // max(gray.shape)))
    bgr = _core.draw_overlay(np.ascontiguousarray(gray), list(holdsites), config.W, config.Lm, config.Lp, k, rank_by_order)
    rgb = bgr[:, :, ::-1]
    if max_side is not None and max(rgb.shape[:2]) > max_side:
        rgb = _shrink(rgb, -(-max(rgb.shape[:2]) // max_side))
    return np.ascontiguousarray(rgb)


def _shrink(rgb, f: int):
    """``rgb`` reduced f times by the mean of each f×f block (the last blocks padded with edge pixels)."""
    import numpy as np

    h, w = rgb.shape[:2]
    H, W = -(-h // f) * f, -(-w // f) * f
    if (H, W) != (h, w):
        rgb = np.pad(rgb, ((0, H - h), (0, W - w), (0, 0)), mode="edge")
    blocks = rgb.reshape(H // f, f, W // f, f, 3)
    return ((blocks.sum(axis=(1, 3), dtype=np.uint32) + f * f // 2) // (f * f)).astype(np.uint8)
