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
    "write_image",
]


def detect(image, config: DetectorConfig | None = None, memory: FailureMemory | None = None) -> list[Holdsite]:
    """Holdsites in one image, strongest first.

    ``image``: 2-D C-contiguous uint8 (gray) or uint16 (depth, higher is brighter) array; it is
    read in place, not copied. ``memory``: an optional FailureMemory whose active sites are
    inhibited; the call counts one image for it. Returns an empty list for an empty bin.
    For many frames of one size, make a ``Detector`` once and call its ``detect``.
    """
    config = config or DetectorConfig()
    image = _core.check_image(image)
    return Detector(config, image.shape, image.dtype.name).detect(image, memory)


def overlay(image, holdsites, config: DetectorConfig | None = None, scale: int = 4, rank_by_order: bool = False):
    """An RGB uint8 picture of ``image`` with the jaws of each holdsite drawn, enlarged ``scale``×
    (``rank_by_order``: numbered in list order rather than by their own rank)."""
    import numpy as np

    config = config or DetectorConfig()
    gray = image if image.dtype == np.uint8 else to_detector_input(image, bits=8)
    bgr = _core.draw_overlay(np.ascontiguousarray(gray), list(holdsites), config.W, config.Lm, config.Lp, scale, rank_by_order)
    return bgr[:, :, ::-1].copy()
