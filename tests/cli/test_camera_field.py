"""The cameras' field as a user meets it: the cell's cameras see the floor, as the paper's did;
cameras that see the whole bin opening (a part on a sloped wall in view) are one configuration
away (examples/wide_camera.toml: [camera] field, [session] image size), in-process and in two
processes alike; bad fields are clear errors."""

from __future__ import annotations

import json
import random
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("holdsite.sim")  # the simulated cell

from holdsite import _core  # noqa: E402
from holdsite.harness import Session, camera_params  # noqa: E402
from holdsite.sim import Cell  # noqa: E402
from conftest import needs_udp  # noqa: E402

BIN = Path(sys.executable).parent
ROOT = Path(__file__).resolve().parents[2]
WIDE = (ROOT / "examples" / "wide_camera.toml").read_text()


def holdsite_cmd(*args, **kw):
    return subprocess.run([str(BIN / "holdsite"), *map(str, args)], capture_output=True, text=True, timeout=600, **kw)


def test_the_wide_camera_sees_the_sloped_walls_that_the_floor_camera_does_not():
    wide, floor = Cell(seed=0, params=camera_params(WIDE)), Cell(seed=0)
    assert (wide.image_size, wide.camera_field) == (176, pytest.approx(0.495))
    assert (floor.image_size, floor.camera_field) == (128, pytest.approx(0.36))
    pitch = wide.camera_field / wide.image_size
    assert pitch == pytest.approx(floor.camera_field / floor.image_size)  # the same 2.81 mm a pixel: the filters fit both
    # The empty bin's depth, each axis's two sides averaged (the cameras' 1-2° tilt cancels): the
    # floor camera sees floor to its edges; the wide one sees the walls rise, 30 mm beyond the
    # floor's edge by 30 mm / tan 30° = 52 mm (a part resting there is in view).
    def rise(cell, beyond):
        _, d = cell.render("A", depth=True)
        n = cell.image_size
        mid, k = n // 2, int(round(beyond / (cell.camera_field / n)))
        return [float(d[mid, mid] - (d[mid, mid + k] + d[mid, mid - k]) / 2), float(d[mid, mid] - (d[mid + k, mid] + d[mid - k, mid]) / 2)]

    assert rise(floor, 0.17) == pytest.approx([0, 0], abs=0.003)
    assert rise(wide, wide.bin_floor_size / 2 + 0.03) == pytest.approx([0.03 / np.tan(np.radians(30))] * 2, abs=0.004)


def test_camera_params_carry_the_configurations_cameras():
    assert camera_params("") == {}
    assert camera_params(WIDE) == {"camera.field": 0.495, "camera.size": 176}
    with pytest.raises(ValueError, match=r"image_width 128 and image_height 96: the cell's cameras are square"):
        camera_params("[session]\nimage_width = 128\nimage_height = 96\n")
    with pytest.raises(ValueError, match=r"\[camera\] field = 'wide': expected the side"):
        camera_params("[camera]\nfield = wide\n")
    with pytest.raises(ValueError, match=r"image_size 64 and cell parameter camera.size 128 differ"):
        Cell(image_size=64, params={"camera.size": 128})
    for bad in (0.05, 0.7, float("nan")):
        with pytest.raises(ValueError, match="camera.field"):
            Cell(params={"camera.field": bad})


@pytest.mark.parametrize("field", ["0.7", "-1", "nan", "wide"])
def test_the_controller_refuses_a_field_it_cannot_calibrate(field, tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text(f"[camera]\nfield = {field}\n")
    p = holdsite_cmd("run", "--config", cfg, "--parts", "connecting_rod:1", "--out", tmp_path / "o", "--quiet")
    assert p.returncode == 2, p.stderr
    assert "field" in p.stderr and "Traceback" not in p.stderr


def test_a_session_on_the_wide_camera_runs():
    s = Session(seed=4, parts={"connecting_rod": 3}, config=WIDE)
    assert (s.cell.image_size, s.cell.camera_field) == (176, pytest.approx(0.495))
    out = s.run()
    assert out["verdict"] in ("emptied", "finished") and out["parts_removed"] >= 4
    floor = Session(seed=4, parts={"connecting_rod": 3})
    assert floor.cell.image_size == 128
    assert floor.run()["parts_removed"] >= 4


@pytest.mark.parametrize("args, words", [(["--field", "0.7"], "--field '0.7' must be"), (["--field", "x"], "--field 'x' must be"),
                                         (["--size", "8"], "--size '8' must be")])
def test_holdsite_sim_refuses_a_bad_field_or_size(args, words):
    p = subprocess.run([str(BIN / "holdsite-sim"), *args], capture_output=True, text=True, timeout=10)
    assert p.returncode == 2 and words in p.stderr


@needs_udp
def test_the_wide_camera_in_two_processes_gives_the_in_process_summary(tmp_path):
    cfg = ROOT / "examples" / "wide_camera.toml"
    url = f"udpm://239.255.76.67:{random.randint(7700, 7990)}?ttl=0"
    runs = {}
    for mode, extra in (("in", []), ("proc", ["--processes", "--lcm-url", url])):
        p = holdsite_cmd("run", "--config", cfg, "--parts", "connecting_rod:2", "--seed", 3, "--out", tmp_path / mode, "--quiet", *extra)
        assert p.returncode in (0, 3), p.stderr
        runs[mode] = json.loads((tmp_path / mode / "summary.json").read_text())
    skip = {"wall_seconds", "real_time_factor", "mode", "restarts", "overlays"}
    a, b = runs["in"], runs["proc"]
    assert a["parts_removed"] >= 3
    assert {k: v for k, v in a.items() if k not in skip} == {k: v for k, v in b.items() if k not in skip}
    cal = _core.read_calibration_file(str(tmp_path / "proc" / "calibration.txt"))
    assert [tuple(c["image_size"]) for c in cal["cameras"]] == [(176, 176), (176, 176)]
