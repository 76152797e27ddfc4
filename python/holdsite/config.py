"""Reading holdsite configuration files (TOML). One [detector] table configures the vision."""

from __future__ import annotations

import os
import tomllib

from . import _core

DETECTOR_KEYS = {"W": int, "Lm": int, "Lp": int, "S": int, "T": float, "D": float, "stride": int, "angle_method": str,
                 "rank": str, "candidates": int}


def detector_config_from_mapping(table: dict, *, source: str = "config") -> _core.DetectorConfig:
    unknown = set(table) - set(DETECTOR_KEYS)
    if unknown:
        raise ValueError(f"{source}: unknown key(s) in [detector]: {', '.join(sorted(unknown))}; "
                         f"expected some of {', '.join(DETECTOR_KEYS)}")
    kwargs = {}
    for key, value in table.items():
        want = DETECTOR_KEYS[key]
        if want is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, want) or isinstance(value, bool):
            raise ValueError(f"{source}: [detector] {key} must be {want.__name__}, got {value!r}")
        kwargs[key] = value
    try:
        return _core.DetectorConfig(**kwargs)
    except ValueError as exc:
        raise ValueError(f"{source}: [detector]: {exc}") from None


def load_toml(path: str | os.PathLike) -> dict:
    path = os.fspath(path)
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no such config file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: not valid TOML ({exc})") from None


def load_detector_config(path: str | os.PathLike) -> _core.DetectorConfig:
    data = load_toml(path)
    return detector_config_from_mapping(data.get("detector", {}), source=os.fspath(path))
