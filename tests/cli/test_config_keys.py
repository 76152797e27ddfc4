"""The configuration keys have one source, the C++ key table: Python and docs/cli.md follow it."""

import pathlib
import tomllib

import pytest

from holdsite import _core, config

ROOT = pathlib.Path(__file__).resolve().parents[2]


def test_docs_cli_key_list_is_the_generated_one():
    text = (ROOT / "docs" / "cli.md").read_text(encoding="utf-8")
    assert config.update_cli_docs(text) == text, "docs/cli.md is stale: python -m holdsite.config --update-docs docs/cli.md"


def test_every_key_of_the_table_is_in_docs_cli_with_its_default():
    text = (ROOT / "docs" / "cli.md").read_text(encoding="utf-8")
    start = text.index("```toml\n", text.index(config.CLI_DOCS_HEADING)) + len("```toml\n")
    documented = tomllib.loads(text[start:text.index("```\n", start)])
    keys = _core.config_keys()
    assert sum(len(t) for t in documented.values()) == len(keys)
    for k in keys:
        assert documented[k["table"]][k["name"]] == k["default"], (k["table"], k["name"])


def test_the_key_table_parses_its_own_defaults_back():
    keys = _core.config_keys()
    assert len({(k["table"], k["name"]) for k in keys}) == len(keys)
    assert all(k["doc"] and k["field"] for k in keys)
    types = {"int": int, "float": float, "bool": bool, "str": str, "vec2": list, "vec3": list}
    for k in keys:
        assert type(k["default"]) is types[k["type"]], (k["name"], k["default"])
    # The description is TOML that the parser takes, giving the defaults again.
    text = _core.describe_controller_config()
    assert tomllib.loads(text) == {t: {k["name"]: k["default"] for k in keys if k["table"] == t}
                                   for t in dict.fromkeys(k["table"] for k in keys)}
    # ... and the C++ parser takes it (cpu_ns_per_op parses its config text), to the same configuration.
    assert _core.cpu_ns_per_op(text) == _core.cpu_ns_per_op("")


def test_detector_keys_are_the_tables_and_configure_the_detector():
    table = [k for k in _core.config_keys() if k["table"] == "detector" and k["field"].startswith("detector.")]
    assert list(config.DETECTOR_KEYS) == [k["name"] for k in table]
    default = _core.DetectorConfig()
    for k in table:
        assert getattr(default, k["name"]) == k["default"], k["name"]
    # Every key reaches the detector, through the same setters as cell.toml's [detector].
    c = config.detector_config_from_mapping({"W": 7, "Lm": 3, "Lp": 5, "S": 4, "T": 12, "D": 8.5, "stride": 1,
                                             "angle_method": "paper", "rank": "magnitude", "candidates": 9,
                                             "depth_mm_per_count": 0.5, "cup_lip": 15, "cup_max_spread": 20,
                                             "cup_max_var": 100, "cup_T": 50, "cup_part_length": 40.5, "cup_max_slope": 0.02,
                                             "cup_face_T": 150, "footprint_check": True, "footprint_margin": -2})
    assert c.to_dict() == {"W": 7, "Lm": 3, "Lp": 5, "S": 4, "T": 12.0, "D": 8.5, "stride": 1,
                           "angle_method": "paper", "rank": "magnitude", "candidates": 9, "depth_mm_per_count": 0.5,
                           "footprint_check": True, "footprint_margin": -2.0,
                           "cup_lip": 15, "cup_max_spread": 20, "cup_max_var": 100, "cup_T": 50.0,
                           "cup_part_length": 40.5, "cup_max_slope": 0.02, "cup_face_T": 150.0}
    with pytest.raises(TypeError, match="method"):
        _core.DetectorConfig(method="pj")  # the controller's key, not the detector's
    with pytest.raises(TypeError, match="W must be int"):
        _core.DetectorConfig(W=9.0)
    with pytest.raises(ValueError, match="angle_method"):
        _core.DetectorConfig(angle_method="sideways")
