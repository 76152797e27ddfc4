"""holdsite's LCM message types (lcmtypes/*.lcm), generated at build time by lcm-gen and shipped
inside the package, so ``import holdsite.msg`` is all a user needs.

    >>> from holdsite import msg
    >>> m = msg.clock_t(); m.kind = msg.clock_t.TICK; data = m.encode()
    >>> msg.clock_t.decode(data).kind

``CHANNELS`` maps each channel to its type; docs/messages.md describes every field.
"""

from __future__ import annotations

import re
from typing import NamedTuple

try:
    from .holdsite import (  # generated: holdsite/msg/holdsite/*.py
        arm_command_t,
        arm_status_t,
        arm_status_v1_t,
        camera_info_t,
        camera_request_t,
        cell_truth_t,
        clock_t,
        cycle_stats_t,
        ext_vision_t,
        grasp_result_t,
        grasp_result_v1_t,
        heartbeat_t,
        holdsite_list_t,
        holdsite_skip_t,
        holdsite_t,
        image_t,
        image_v1_t,
    )
except ImportError as exc:  # pragma: no cover - only in a source tree without a build
    raise ImportError(
        "holdsite.msg: the generated message types are missing (they are made at build time by lcm-gen); "
        "install the package with `pip install .` (scripts/setup.sh) and do not import holdsite from the source tree"
    ) from exc

# The channel names (docs/messages.md). Code names a channel by these, never by a literal.
CAMERA = ("HOLDSITE_CAMERA_A", "HOLDSITE_CAMERA_B")  # per bin: index 0 is bin A, 1 bin B
VISION = ("HOLDSITE_VISION_A", "HOLDSITE_VISION_B")  # per bin, as CAMERA
EXT_VISION = ("HOLDSITE_EXT_VISION_A", "HOLDSITE_EXT_VISION_B")  # an external node's answers, per bin as CAMERA
CAMERA_REQUEST = "HOLDSITE_CAMERA_REQUEST"
CAMERA_INFO = "HOLDSITE_CAMERA_INFO"
ARM_COMMAND = "HOLDSITE_ARM_COMMAND"
ARM_STATUS = "HOLDSITE_ARM_STATUS"
GRASP = "HOLDSITE_GRASP"
SKIP = "HOLDSITE_SKIP"  # holdsites passed over without an attempt (they enter the failure memory)
STATS = "HOLDSITE_STATS"
CLOCK = "HOLDSITE_CLOCK"
HEARTBEAT = "HOLDSITE_HEARTBEAT"
TRUTH = "HOLDSITE_TRUTH"

CHANNELS = {
    CAMERA[0]: image_t,
    CAMERA[1]: image_t,
    CAMERA_REQUEST: camera_request_t,
    CAMERA_INFO: camera_info_t,
    VISION[0]: holdsite_list_t,
    VISION[1]: holdsite_list_t,
    EXT_VISION[0]: ext_vision_t,
    EXT_VISION[1]: ext_vision_t,
    ARM_COMMAND: arm_command_t,
    ARM_STATUS: arm_status_t,
    GRASP: grasp_result_t,
    SKIP: holdsite_skip_t,
    STATS: cycle_stats_t,
    CLOCK: clock_t,
    HEARTBEAT: heartbeat_t,
    TRUTH: cell_truth_t,
}


class Outcome(NamedTuple):
    key: str    # in JSON records (holdsite train, compare-filters)
    words: str  # in lines for people (holdsite run, replay --summary)


# The one table of grasp outcomes (grasp_result_t.outcome).
OUTCOMES = {
    grasp_result_t.SUCCESS: Outcome("success", "removed"),
    grasp_result_t.EMPTY: Outcome("empty", "empty grasp"),
    grasp_result_t.NO_CONTACT: Outcome("no_contact", "no contact"),
    grasp_result_t.OVERLOAD: Outcome("overload", "overload"),
    grasp_result_t.DROPPED: Outcome("dropped", "dropped"),
    grasp_result_t.REJECTED: Outcome("rejected", "out of reach"),
}
# The site was not a holdsite (holdsite train learns from these); DROPPED and REJECTED say nothing about it.
IMPRACTICAL = frozenset({grasp_result_t.EMPTY, grasp_result_t.NO_CONTACT, grasp_result_t.OVERLOAD})


def pattern(*channels: str) -> str:
    """A subscription pattern (regular expression) for exactly these channels."""
    return "|".join(re.escape(c) for c in channels)


def outcome_words(code: int) -> str:
    o = OUTCOMES.get(code)
    return o.words if o is not None else f"outcome {code}"

TYPES = [arm_command_t, arm_status_t, camera_request_t, cell_truth_t, clock_t, cycle_stats_t, ext_vision_t, grasp_result_t,
         heartbeat_t, holdsite_list_t, holdsite_skip_t, holdsite_t, image_t, image_v1_t]


def decode_frame(data: bytes):
    """A camera frame as an image_t, also from a log recorded before image_t had its format field
    (an image_v1_t: 8-bit gray, given format FORMAT_GRAY8; OLDER). ValueError if it is neither."""
    return decode(CAMERA[0], data)


def frame_pixels(im):
    """An image_t's pixels as a (height, width) NumPy array: uint8 gray or infrared, or uint16
    depth counts (0 = no data)."""
    import numpy as np

    if im.format == image_t.FORMAT_DEPTH16:
        return np.frombuffer(bytes(im.data), "<u2").reshape(im.height, im.width).astype(np.uint16)
    return np.frombuffer(bytes(im.data), np.uint8).reshape(im.height, im.width).copy()


def _arm_status_from_v1(old) -> arm_status_t:
    """A status of a cell from before the hands: it had the pj jaws, and no vacuum switch."""
    m = arm_status_t()
    for name in arm_status_v1_t.__slots__:
        setattr(m, name, getattr(old, name))
    m.hand, m.vacuum = "pj", False
    return m


def _image_from_v1(old) -> image_t:
    """A frame from before image_t's format field: 8-bit gray."""
    im = image_t()
    for name in image_v1_t.__slots__:
        setattr(im, name, getattr(old, name))
    im.format, im.depth_mm_per_count = image_t.FORMAT_GRAY8, 0.0
    return im


def _grasp_result_from_v1(old) -> grasp_result_t:
    """An attempt's outcome from before the tool fields: the tool was not recorded (""), and there
    was no tool changer."""
    m = grasp_result_t()
    for name in grasp_result_v1_t.__slots__:
        setattr(m, name, getattr(old, name))
    m.tool, m.num_tools, m.tools, m.rates, m.parts_per_second, m.change_seconds = "", 0, [], [], [], 0.0
    return m


# Earlier definitions of a channel's type (lcmtypes/older/), each with what makes its message the
# current type: logs recorded before a type changed still decode (holdsite replay, spy).
OLDER = {
    ARM_STATUS: ((arm_status_v1_t, _arm_status_from_v1),),
    GRASP: ((grasp_result_v1_t, _grasp_result_from_v1),),
    **{ch: ((image_v1_t, _image_from_v1),) for ch in CAMERA},
}


def type_of(channel: str, data: bytes):
    """The type a message of one of holdsite's channels was encoded with, the current or an
    earlier one (OLDER), from its fingerprint; the current one when none matches (decoding it then
    fails as for any foreign message). ValueError names an unknown channel."""
    try:
        t = CHANNELS[channel]
    except KeyError:
        raise ValueError(f"unknown holdsite channel {channel!r}; known: {', '.join(CHANNELS)}") from None
    head = bytes(data[:8])
    for older, _ in OLDER.get(channel, ()):
        if head == older._get_packed_fingerprint():
            return older
    return t


def decode(channel: str, data: bytes):
    """Decodes a message of one of holdsite's channels as its current type, also from an earlier
    definition of it (OLDER: a log recorded before the type changed); ValueError names an unknown
    channel, and a message of neither type fails as LCM's decode does."""
    t = type_of(channel, data)
    m = t.decode(data)
    for older, upgrade in OLDER.get(channel, ()):
        if t is older:
            return upgrade(m)
    return m


__all__ = ["CHANNELS", "OLDER", "TYPES", "OUTCOMES", "IMPRACTICAL", "Outcome", "decode", "decode_frame", "frame_pixels", "type_of",
           "outcome_words", "pattern",
           "CAMERA", "VISION", "EXT_VISION", "CAMERA_REQUEST", "CAMERA_INFO", "ARM_COMMAND", "ARM_STATUS", "GRASP", "STATS", "CLOCK", "HEARTBEAT",
           "TRUTH"] + [t.__name__ for t in TYPES]
