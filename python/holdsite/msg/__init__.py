"""holdsite's LCM message types (lcmtypes/*.lcm), generated at build time by lcm-gen and shipped
inside the package, so ``import holdsite.msg`` is all a user needs.

    >>> from holdsite import msg
    >>> m = msg.clock_t(); m.kind = msg.clock_t.TICK; data = m.encode()
    >>> msg.clock_t.decode(data).kind

``CHANNELS`` maps each channel to its type; docs/messages.md describes every field.
"""

from __future__ import annotations

try:
    from .holdsite import (  # generated: holdsite/msg/holdsite/*.py
        arm_command_t,
        arm_status_t,
        camera_request_t,
        cell_truth_t,
        clock_t,
        cycle_stats_t,
        grasp_result_t,
        heartbeat_t,
        holdsite_list_t,
        holdsite_t,
        image_t,
    )
except ImportError as exc:  # pragma: no cover - only in a source tree without a build
    raise ImportError(
        "holdsite.msg: the generated message types are missing (they are made at build time by lcm-gen); "
        "install the package with `pip install .` (scripts/setup.sh) and do not import holdsite from the source tree"
    ) from exc

CHANNELS = {
    "HOLDSITE_CAMERA_A": image_t,
    "HOLDSITE_CAMERA_B": image_t,
    "HOLDSITE_CAMERA_REQUEST": camera_request_t,
    "HOLDSITE_VISION_A": holdsite_list_t,
    "HOLDSITE_VISION_B": holdsite_list_t,
    "HOLDSITE_ARM_COMMAND": arm_command_t,
    "HOLDSITE_ARM_STATUS": arm_status_t,
    "HOLDSITE_GRASP": grasp_result_t,
    "HOLDSITE_STATS": cycle_stats_t,
    "HOLDSITE_CLOCK": clock_t,
    "HOLDSITE_HEARTBEAT": heartbeat_t,
    "HOLDSITE_TRUTH": cell_truth_t,
}

TYPES = [arm_command_t, arm_status_t, camera_request_t, cell_truth_t, clock_t, cycle_stats_t, grasp_result_t,
         heartbeat_t, holdsite_list_t, holdsite_t, image_t]


def decode(channel: str, data: bytes):
    """Decodes a message of one of holdsite's channels; ValueError names an unknown channel."""
    try:
        t = CHANNELS[channel]
    except KeyError:
        raise ValueError(f"unknown holdsite channel {channel!r}; known: {', '.join(CHANNELS)}") from None
    return t.decode(data)


__all__ = ["CHANNELS", "TYPES", "decode"] + [t.__name__ for t in TYPES]
