"""Every configuration value has a documented range, checked when it is loaded, at every entry
point: a hostile value, an unknown table or key, a directory, a binary or cut-short file gives
exit 2 and one line naming the file, the key, the value and what was expected (issue 14, item 1).
"""

from __future__ import annotations

import math
import subprocess
import sys

import pytest

from holdsite import _core, config
from holdsite.executables import exe

HOLDSITE = [sys.executable, "-m", "holdsite"]

# (table, key, value as written, words the error must hold besides file, key and value)
HOSTILE = [
    ("cpu", "ns_per_op", "1e9", ["[0.0, 100000.0]"]),
    ("cell", "bin_size", "-0.36", ["[0.05, 1.0]"]),
    ("cell", "bin_size", "0", ["[0.05, 1.0]"]),
    ("detector", "T", "1e9", ["(0.0, 1000000.0]"]),
    ("arm", "guarded_speed", "1e9", ["(0.0, 0.1]", "guarded-speed limit"]),
    ("arm", "grip_force", "1e308", ["(0.0, 80.0]", "rated force"]),
    ("arm", "open_width", "10", ["(0.0, 0.2]", "hand_opening"]),
    ("session", "image_width", "100000", ["16..4096"]),
    ("session", "max_sim_seconds", "1e300", ["[1.0, 86400.0]"]),
    ("executive", "idle_grant_seconds", "0", ["[0.001, 3600.0]"]),
    ("detector", "S", "0", ["1..64"]),
    ("detector", "method", '"fastest"', ['"pj"', '"cup"', '"blind"', '"brightest"']),
    ("detector", "depth_mm_per_count", "0", ["(0.0, 10.0]"]),
    ("cell", "home", "[0.6, 0.5, 40.0]", ["[0.015, 0.6]", "envelope"]),
]
IDS = [f"{t}.{k}={v}" for t, k, v, _ in HOSTILE]


def _value_in(msg: str, table: str, key: str):
    """The value the error repeats after 'table.key = ', parsed back (a number, or the text)."""
    start = msg.index(f"{table}.{key} = ") + len(f"{table}.{key} = ")
    text = msg[start:msg.index(": out of range", start)]
    try:
        return float(text)
    except ValueError:
        return text


def _check_message(err: str, path, table, key, value, words):
    assert str(path) in err, err
    assert f"{table}.{key}" in err, err
    assert "expected" in err, err
    for w in words:
        assert w in err, (w, err)


def test_every_key_has_a_range_and_its_default_is_inside():
    for k in _core.config_keys():
        assert k["range"], f"[{k['table']}] {k['name']} has no documented range"
        if k["min"] is None:
            continue
        lo, hi = k["min"], k["max"]
        vals = k["default"] if isinstance(k["default"], list) else [k["default"]]
        los = lo if isinstance(lo, list) else [lo] * len(vals)
        his = hi if isinstance(hi, list) else [hi] * len(vals)
        for v, a, b in zip(vals, los, his):
            assert math.isfinite(a) and math.isfinite(b), k["name"]
            assert (a < v if k["min_open"] else a <= v) and (v < b if k["max_open"] else v <= b), (k["name"], v)


def test_limits_come_from_the_robot_and_hand():
    keys = {(k["table"], k["name"]): k for k in _core.config_keys()}
    sim = pytest.importorskip("holdsite.sim")
    d = sim.defaults()
    # The range is the strongest hand model's rating (each hand's own is checked with [arm] hand);
    # the default cell's is the default hand's.
    hands = _core.part_models()["hands"]
    assert keys[("arm", "grip_force")]["max"] == max(h["grip_force_max"] for h in hands.values())
    assert d["limits.grip_force_max"] == hands["pj"]["grip_force_max"]
    assert keys[("arm", "guarded_speed")]["max"] == d["limits.guarded_speed_max"]
    assert keys[("arm", "hand_opening")]["default"] == d["hand.max_opening"]
    assert keys[("cell", "home")]["max"] == [d["envelope.hi_x"], d["envelope.hi_y"], d["envelope.hi_z"]]
    assert keys[("session", "image_width")]["max"] == _core.SIM_MAX_IMAGE_SIDE


@pytest.mark.parametrize("table,key,value,words", HOSTILE, ids=IDS)
def test_parser_refuses_out_of_range(table, key, value, words):
    with pytest.raises(ValueError) as e:
        _core.check_controller_config(f"[{table}]\n{key} = {value}\n", "cell.toml")
    msg = str(e.value)
    _check_message(msg, "cell.toml:2", table, key, value, words)
    got = _value_in(msg, table, key)
    assert got == (float(value) if isinstance(got, float) else value), (got, msg)


def test_hand_opening_bounds_open_width():
    with pytest.raises(ValueError, match=r"arm.open_width = 0.05 must be at most arm.hand_opening = 0.03"):
        _core.check_controller_config("[arm]\nopen_width = 0.05\n", "cell.toml")
    _core.check_controller_config("[arm]\nhand_opening = 0.075\nopen_width = 0.072\n", "cell.toml")


def test_detector_config_from_python_checks_the_same_ranges():
    with pytest.raises(ValueError, match=r"detector.T = 1000000000.0: out of range"):
        _core.DetectorConfig(T=1e9)


@pytest.fixture
def bad_files(tmp_path):
    """name -> (path, words its error must hold)."""
    out = {}
    for i, (table, key, value, words) in enumerate(HOSTILE[:7]):
        p = tmp_path / f"hostile{i}.toml"
        p.write_text(f"[{table}]\n{key} = {value}\n")
        out[f"{table}.{key}={value}"] = (p, [f"{table}.{key}", "expected", *words])
    p = tmp_path / "table.toml"
    p.write_text("[detectr]\nT = 12\n")
    out["unknown table"] = (p, ["unknown table [detectr]", "expected one of", "detector"])
    p = tmp_path / "key.toml"
    p.write_text("[arm]\nspeed = 3\n")
    out["unknown key"] = (p, ["unknown key 'speed'", "expected one of", "guarded_speed"])
    d = tmp_path / "adir.toml"
    d.mkdir()
    out["directory"] = (d, ["is a directory"])
    p = tmp_path / "binary.toml"
    p.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR")
    out["binary"] = (p, ["not a text file", "byte 0x89 at offset 0"])
    p = tmp_path / "cut.toml"
    p.write_text("[cell]\nhome = [0.6, 0.5")
    out["cut short"] = (p, ["cut.toml:2", "unterminated array"])
    p = tmp_path / "missing.toml"
    out["missing"] = (p, ["no such"])
    return out


CASES = ["cpu.ns_per_op=1e9", "cell.bin_size=-0.36", "detector.T=1e9", "arm.open_width=10", "unknown table",
         "unknown key", "directory", "binary", "cut short", "missing"]


def _assert_refused(p: subprocess.CompletedProcess, path, words):
    assert p.returncode == 2, (p.returncode, p.stderr)
    assert "Traceback" not in p.stderr and "terminate called" not in p.stderr, p.stderr
    assert str(path) in p.stderr, p.stderr
    for w in words:
        assert w in p.stderr, (w, p.stderr)


@pytest.mark.parametrize("case", CASES)
def test_holdsite_run_refuses(bad_files, case, tmp_path):
    pytest.importorskip("holdsite.sim")
    path, words = bad_files[case if case in bad_files else "cut short"]
    p = subprocess.run([*HOLDSITE, "run", "--config", str(path), "--out", str(tmp_path / "o"), "--timeout", "20"],
                       capture_output=True, text=True, timeout=60)
    _assert_refused(p, path, words)


@pytest.mark.parametrize("case", CASES)
def test_holdsited_refuses(bad_files, case):
    path, words = bad_files[case]
    words = [w for w in words if w != "no such"] + (["cannot open"] if case == "missing" else [])
    p = subprocess.run([exe("holdsited"), "--config", str(path), "--lcm-url", "memq://"], capture_output=True, text=True,
                       timeout=30)
    _assert_refused(p, path, words)


@pytest.mark.parametrize("case", CASES)
def test_detect_refuses(bad_files, case, tmp_path):
    import numpy as np

    import holdsite

    img = tmp_path / "img.png"
    holdsite.write_image(img, np.full((32, 32), 90, np.uint8))
    path, words = bad_files[case]
    p = subprocess.run([*HOLDSITE, "detect", str(img), "--config", str(path)], capture_output=True, text=True, timeout=60)
    _assert_refused(p, path, words)


@pytest.mark.parametrize("case", ["cpu.ns_per_op=1e9", "unknown table", "directory", "binary"])
def test_campaign_refuses(bad_files, case, tmp_path):
    pytest.importorskip("holdsite.sim")
    path, words = bad_files[case]
    p = subprocess.run([*HOLDSITE, "campaign", "--config", str(path), "--out", str(tmp_path / "c")],
                       capture_output=True, text=True, timeout=60)
    _assert_refused(p, path, words)


@pytest.mark.parametrize("spec,words", [
    ("connecting_rod:1000", ["1000", "at most 200"]),
    ("connecting_rod:150,yoke:100", ["at most 200"]),
    ("connecting_rod:99999999999999999999", ["not a non-negative integer"]),
    ("sprocket:3", ["unknown part type 'sprocket'"]),
    ("connecting_rod:-1", ["not a non-negative integer"]),
])
def test_holdsite_sim_parts_refused(spec, words):
    p = subprocess.run([exe("holdsite-sim"), "--parts", spec, "--lcm-url", "memq://"], capture_output=True, text=True,
                       timeout=30)
    assert p.returncode == 2, (p.returncode, p.stderr)
    assert "terminate called" not in p.stderr and spec in p.stderr, p.stderr
    for w in words:
        assert w in p.stderr, (w, p.stderr)


def test_python_parts_and_cell_parameters_refused():
    sim = pytest.importorskip("holdsite.sim")
    with pytest.raises(ValueError, match="at most 200 parts per bin"):
        sim.parse_parts("connecting_rod:1000")
    with pytest.raises(ValueError, match="at most 200 parts per bin"):
        sim.Cell(parts={"connecting_rod": 201})
    with pytest.raises(ValueError, match=r"hand.max_opening = 1: out of range; expected a number in \(0.005, 0.2\)"):
        sim.Cell(params={"hand.max_opening": 1.0})
    with pytest.raises(ValueError, match=r"physics.iterations = 0: out of range"):
        sim.Cell(params={"physics.iterations": 0})
    with pytest.raises(ValueError, match="camera.gain must be a number"):
        sim.Cell(params={"camera.gain": "bright"})


def test_every_sim_parameter_has_a_range_holding_its_default():
    sim = pytest.importorskip("holdsite.sim")
    r = sim.ranges()
    numbers = {k: v for k, v in sim.defaults().items() if not isinstance(v, (bool, str)) and k != "camera.size"}
    assert set(numbers) == set(r), set(numbers) ^ set(r)
    for k, v in numbers.items():
        e = r[k]
        assert (e["min"] < v if e["min_open"] else e["min"] <= v) and (v < e["max"] if e["max_open"] else v <= e["max"]), k


def test_daemons_end_on_config_errors_found_late(tmp_path):
    # idle_grant_seconds below a microsecond passed the parser once and aborted holdsited later,
    # naming a key that does not exist (idle_grant_utime).
    f = tmp_path / "idle.toml"
    f.write_text("[executive]\nidle_grant_seconds = 1e-9\n")
    p = subprocess.run([exe("holdsited"), "--config", str(f), "--lcm-url", "memq://"], capture_output=True, text=True,
                       timeout=30)
    assert p.returncode == 2 and "executive.idle_grant_seconds" in p.stderr and "idle_grant_utime" not in p.stderr, p.stderr


def test_read_config_text_names_the_file(tmp_path):
    p = tmp_path / "big.toml"
    p.write_bytes(b"# x\n" * (config.MAX_CONFIG_BYTES // 4 + 1))
    with pytest.raises(ValueError, match="big.toml: more than"):
        config.read_config_text(p)
    p = tmp_path / "nul.toml"
    p.write_bytes(b"[arm]\n\x00\n")
    with pytest.raises(ValueError, match=r"nul.toml: not a text file \(byte 0x00 at offset 6\)"):
        config.read_config_text(p)
