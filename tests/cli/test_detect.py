"""`holdsite detect` as a user runs it: the installed console command."""

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

import holdsite
from holdsite import synthetic as syn

EXE = shutil.which("holdsite") or str(__import__("pathlib").Path(sys.executable).with_name("holdsite"))


def run(*args, ok=True):
    p = subprocess.run([EXE, *map(str, args)], capture_output=True, text=True, timeout=60)
    if ok:
        assert p.returncode == 0, p.stderr
    return p


@pytest.fixture
def scene(tmp_path):
    img = syn.render_bars((96, 96), [syn.Bar(30, 48, 0, 7, 300), syn.Bar(70, 48, 60, 7, 300, height=1)])
    path = tmp_path / "scene.png"
    holdsite.write_image(path, img)
    return path, img


def test_json_matches_python_api(scene, tmp_path):
    path, img = scene
    out = json.loads(run("detect", path, "--json").stdout)
    want = [h.to_dict() for h in holdsite.detect(img)]
    assert out["holdsites"] == want
    assert set(out["holdsites"][0]) == {"x", "y", "angle_deg", "magnitude", "rank", "clearance", "cx", "cy"}
    assert out["empty"] is False and out["width"] == 96


def test_overlay_is_written(scene, tmp_path):
    path, img = scene
    ov = tmp_path / "ov.png"
    run("detect", path, "--overlay", ov)
    pic = holdsite._core.read_image(str(ov))
    assert pic.shape == (96 * 4, 96 * 4, 3)
    # Jaws are drawn in colour on a gray picture.
    assert (np.abs(pic[:, :, 2].astype(int) - pic[:, :, 0]) > 100).any()


def test_config_file(scene, tmp_path):
    path, _ = scene
    cfg = tmp_path / "cell.toml"
    cfg.write_text("[detector]\nS = 2\nT = 20\nangle_method = 'paper'\n")
    out = json.loads(run("detect", path, "--json", "--config", cfg).stdout)
    assert len(out["holdsites"]) == 2 and out["config"]["angle_method"] == "paper"
    cfg.write_text("[detector]\nW = 8\n")
    p = run("detect", path, "--config", cfg, ok=False)
    assert p.returncode == 2 and "cell.toml" in p.stderr and "W" in p.stderr
    cfg.write_text("[detector]\nwidth = 9\n")
    p = run("detect", path, "--config", cfg, ok=False)
    assert p.returncode == 2 and "unknown key" in p.stderr


def test_depth_png_and_invert(tmp_path):
    depth = np.full((64, 64), 1000, np.uint16)
    depth[:, 29:36] = 3000  # a raised bar: higher is brighter
    path = tmp_path / "depth.png"
    holdsite.write_image(path, depth)
    out = json.loads(run("detect", path, "--json").stdout)
    assert out["dtype"] == "uint16" and out["holdsites"][0]["angle_deg"] == pytest.approx(0.0, abs=1.0)
    inv = json.loads(run("detect", path, "--json", "--invert-depth").stdout)
    assert inv["holdsites"] == [] or inv["holdsites"][0]["magnitude"] < out["holdsites"][0]["magnitude"]


def test_empty_bin(tmp_path):
    path = tmp_path / "empty.png"
    holdsite.write_image(path, np.full((64, 64), 90, np.uint8))
    out = json.loads(run("detect", path, "--json").stdout)
    assert out["empty"] is True and out["holdsites"] == []
    assert "empty bin" in run("detect", path).stdout


def test_bad_files(tmp_path):
    bogus = tmp_path / "bogus.png"
    bogus.write_bytes(b"\x00\x01garbage")
    for target, words in ((bogus, "bogus.png"), (tmp_path / "nope.png", "no such file")):
        p = run("detect", target, ok=False)
        assert p.returncode == 2 and words in p.stderr and "Traceback" not in p.stderr
    small = tmp_path / "small.png"
    holdsite.write_image(small, np.zeros((5, 5), np.uint8))
    p = run("detect", small, ok=False)
    assert p.returncode == 2 and "smaller than the filter window" in p.stderr
