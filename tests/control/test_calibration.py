"""Calibration as a real cell does it (issue 13, item 1): the hand holds the dot target at the two
planes over each bin of the empty cell, the dots' robot-frame positions come from the robot's
reported position and the target's mount, and `holdsite calibrate` writes a calibration file
that `holdsite run` and `holdsited` load — refusing one made for another camera or whose
residuals are over the bound."""

from __future__ import annotations

import os
import re

import numpy as np
import pytest

from holdsite import _core
from holdsite.calibration import MAX_RESIDUAL_PX, calibrate, check_for_cell, read
from holdsite.cli import main
from holdsite.harness import Session, prepare_cell
from holdsite.sim import Cell

SHORT = "[session]\nmax_sim_seconds = 60\n"


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    path = tmp_path_factory.mktemp("cal") / "calibration.txt"
    assert main(["calibrate", "--seed", "0", "--out", str(path)]) == 0
    return path


def test_calibrate_writes_the_file_atomically_with_model_residuals_camera_and_date(made):
    text = made.read_text()
    assert re.search(r"^date \d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ$", text, re.M)
    assert [p.name for p in made.parent.iterdir()] == ["calibration.txt"]  # no temporary file left
    cal = read(made)
    cell = Cell(seed=0)
    for b, cam in zip("AB", cal["cameras"]):
        assert cam["image_size"] == (172, 172)
        assert cam["pose_fingerprint"] == cell.camera_fingerprint(b)
        assert all(0 < r < MAX_RESIDUAL_PX for r in cam["residual_px"])
        assert all(0 < r < 0.5 for r in cam["residual_mm"])
        assert cam["model"].valid and cam["model"].z_low == pytest.approx(0.10, abs=0.002)
    # Each camera's model in the file is CameraModel::save's text: it reads back to the same model.
    block = text[text.index("camera_model 1"):text.index("end camera_model") + len("end camera_model")]
    m = _core.CameraModel.from_text(block)
    assert m.to_text().strip() == block.strip()
    assert cal["cameras"][0]["model"].to_text() == m.to_text()


def test_the_held_target_gives_a_model_as_good_as_the_fixture(made):
    """The model from the held target maps the fixture's dots (placed by the sim over the bin, its
    truth) to where they are, within a fraction of a pixel (2.8 mm)."""
    cal = read(made)
    cell = Cell(seed=0)
    for b, cam in zip("AB", cal["cameras"]):
        for h in (0.05, 0.12):
            pts = cell.place_calibration_target(b, h)
            dots = _core.find_dots(cell.render(b), True)
            cell.remove_calibration_target(b)
            errs = []
            for u, v, _ in dots:
                x, y, _ = cam["model"].point_at_z(u, v, pts[0, 2])
                errs.append(np.min(np.hypot(pts[:, 0] - x, pts[:, 1] - y)))
            assert len(errs) >= 40
            assert np.sqrt(np.mean(np.square(errs))) < 0.0008, (b, h, np.sqrt(np.mean(np.square(errs))))


def test_the_target_is_rendered_where_the_hand_is():
    cell = Cell(seed=0)
    mount = cell.calibration_target_mount
    cx, cy, fz = cell.bin_floor_centre("A")
    cell.move_to(cx - mount[0] + 0.02, cy - mount[1], 0.20 - mount[2])
    assert cell.wait(20)
    cell.hold_calibration_target("A")
    shifted = _core.find_dots(cell.render("A"), True)
    cell.hold_calibration_target("A", False)
    cell.move_to(cx - mount[0], cy - mount[1], 0.20 - mount[2])
    assert cell.wait(20)
    cell.hold_calibration_target("A")
    centred = _core.find_dots(cell.render("A"), True)
    cell.hold_calibration_target("A", False)
    assert len(centred) == 49 and len(shifted) >= 42
    # 20 mm along +x is about 7 px along +u (the image's columns run along +x).
    du = np.mean([d[0] for d in shifted]) - np.mean([d[0] for d in centred])
    assert 5 < du < 9 or len(shifted) < 49


def test_a_file_for_another_camera_is_refused(made, tmp_path):
    with pytest.raises(ValueError, match=r"calibration.txt: it was made for a 172x172 camera A, this camera A takes 96x96"):
        check_for_cell(made, Cell(seed=0, image_size=96))
    moved = tmp_path / "moved.txt"
    fp = Cell(seed=0).camera_fingerprint("B")
    moved.write_text(made.read_text().replace(fp, "0123456789abcdef"))
    with pytest.raises(ValueError, match=r"moved.txt: it was made for camera B with pose fingerprint 0123456789abcdef"):
        check_for_cell(moved, Cell(seed=0))
    # holdsite run: exit 2, naming the file and what differs.
    cfg = tmp_path / "cell.toml"
    cfg.write_text(SHORT + f'[calibration]\nfile = "{moved}"\n')
    assert main(["run", "--seed", "0", "--parts", "connecting_rod:1", "--quiet", "--config", str(cfg), "--out", str(tmp_path / "r")]) == 2
    # The controller itself (holdsited) refuses it at the camera's first frame: the session stops there.
    s = Session(seed=0, parts={"connecting_rod": 1}, config=cfg.read_text(), cell=Cell(seed=0, parts={"connecting_rod": 1}))
    s.run()
    assert "moved.txt is not for this cell's camera" in s.stats()["failure"]
    assert s.stats()["attempts"] == 0


def test_a_file_over_the_residual_bound_or_damaged_is_refused(made, tmp_path):
    bad = tmp_path / "bad.txt"
    text = made.read_text()
    i = text.index("\nrms ") + 1
    line = text[i:text.index("\n", i)]
    bad.write_text(text.replace(line, "rms 0.004 0.004", 1))  # 4 mm: about 1.4 px
    with pytest.raises(ValueError, match=r"bad.txt: camera A's plane 0 .* over the bound of 0.25 px"):
        read(bad)
    with pytest.raises(ValueError, match=r"bad.txt: camera A's plane 0"):
        _core.Controller(_core.Bus("memq://"), f'[calibration]\nfile = "{bad}"\n')
    bad.write_text(text.replace("camera B", "camera C"))
    with pytest.raises(ValueError, match=r"bad.txt, line \d+: expected camera B, got camera C"):
        read(bad)
    with pytest.raises(ValueError, match=r"missing.txt: cannot be read"):
        read(tmp_path / "missing.txt")
    # Another image size in the controller's configuration than the file's.
    with pytest.raises(ValueError, match=r"made for a 172x172 camera A, this camera A takes 96x96"):
        _core.Controller(_core.Bus("memq://"), f'[calibration]\nfile = "{made}"\n[session]\nimage_width = 96\nimage_height = 96\n')


def test_a_run_loads_the_file_and_does_not_calibrate_again(made, tmp_path):
    cfg = SHORT + f'[calibration]\nfile = "{made}"\n'
    s = Session(seed=2, parts={"connecting_rod": 1}, config=cfg)
    assert s.controller.camera(0).valid  # before the first message
    while s.stats()["attempts"] == 0 and s.run_cycle():
        pass
    assert not any(e[2] == "calibrated" for e in s.trace())
    assert s.controller.camera(0).to_text() == read(made)["cameras"][0]["model"].to_text()
    assert s.stats()["failure"] == "" and s.stats()["attempts"] >= 1


MIXES = [{"connecting_rod": 20}, {"yoke": 20}, {"connecting_rod": 10, "yoke": 10}]
# 50 seeds in all with HOLDSITE_CALIBRATION_SEEDS=50 (5 s each on an idle machine, 16.5 min for the 50 on a busy one); by default a
# representative subset: each mix, seeds whose bins stopped the old calibration (3, 5, 11).
N_SEEDS = int(os.environ.get("HOLDSITE_CALIBRATION_SEEDS", "6"))
CASES = [(seed, MIXES[i % 3]) for i, seed in enumerate([3, 5, 11, 0, 1, 2, 4, 6, 7, 8] + list(range(12, 52)))][:N_SEEDS]


@pytest.mark.slow
@pytest.mark.parametrize("seed,mix", CASES, ids=[f"{s}-{'+'.join(m)}" for s, m in CASES])
def test_every_loaded_session_starts(seed, mix):
    """The bins are loaded before the session starts (and the parts poke above the lower plane),
    yet nothing stops at calibration: it is made on the empty cell before the drop."""
    cell, text, _ = prepare_cell(seed, mix, config=SHORT)
    assert sum(cell.census().get(b, 0) for b in ("bin_A", "bin_B")) >= 0.9 * 2 * sum(mix.values())
    s = Session(seed=seed, parts=mix, config=SHORT, cell=cell, calibration=text)
    while s.stats()["images"] == 0 and s.run_cycle():
        pass
    assert s.stats()["failure"] == ""
    assert s.stats()["images"] >= 1


def test_holdsited_refuses_a_file_for_another_image_size(made, tmp_path):
    import subprocess

    from holdsite.executables import exe

    cfg = tmp_path / "cell.toml"
    cfg.write_text(f'[calibration]\nfile = "{made}"\n[session]\nimage_width = 96\nimage_height = 96\n')
    r = subprocess.run([exe("holdsited"), "--lcm-url", "memq://", "--config", str(cfg)], capture_output=True, text=True, timeout=30)
    assert r.returncode == 2
    assert f"calibration file {made} does not fit: it was made for a 172x172 camera A, this camera A takes 96x96" in r.stderr
