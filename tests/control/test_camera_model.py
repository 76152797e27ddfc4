"""The two-plane camera model: calibrated from target images (never from the true projection),
lines of sight that hit the true points, wrist angles right for both image handednesses, and a
deliberately wrong model making grasps fail (so the model is really in the loop)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from holdsite import _core
from fakecell import FLOOR_Z, FakeCell, fake_camera_config, run_fake

TARGET = {"nx": 7, "ny": 7, "pitch": 0.04, "center_x": 0.35, "center_y": 0.35}


def calibrated(handedness, bin=0, seed=0):
    cell = FakeCell(_core.Bus("memq://"), seed=seed, handedness=handedness)
    t = dict(TARGET, center_x=cell.centers[bin][0], center_y=cell.centers[bin][1])
    if handedness > 0:
        t["prior_v"] = (0.0, 1.0)
    lo, hi = cell.render(bin, 0.10), cell.render(bin, 0.20)
    return cell, _core.CameraModel.calibrate(lo, 0.10, hi, 0.20, t)


@pytest.mark.parametrize("handedness", [-1, +1], ids=["rows-along-minus-y", "rows-along-plus-y"])
def test_lines_of_sight_hit_the_true_points(handedness):
    cell, cam = calibrated(handedness)
    assert cam.rms_residual(0) < 0.5e-3 and cam.rms_residual(1) < 0.5e-3
    rng = np.random.default_rng(1)
    for _ in range(50):
        x, y, z = 0.35 + rng.uniform(-0.15, 0.15), 0.35 + rng.uniform(-0.15, 0.15), rng.uniform(FLOOR_Z, 0.1)
        u, v = cell.project(0, x, y, z)
        p = cam.point_at_z(u, v, z)
        assert math.hypot(p[0] - x, p[1] - y) < 0.6e-3  # 0.2 pixel at 2.8 mm/pixel
    point, direction = cam.line_of_sight(64, 64)
    assert direction[2] < 0 and abs(np.linalg.norm(direction) - 1) < 1e-12
    # The fake camera is tilted: the line of sight is not vertical, and the model knows it.
    assert math.hypot(direction[0], direction[1]) > 0.005


@pytest.mark.parametrize("handedness", [-1, +1], ids=["rows-along-minus-y", "rows-along-plus-y"])
def test_image_angle_to_wrist_angle(handedness):
    cell, cam = calibrated(handedness)
    for axis_deg in (0, 20, 45, 70, 90, 120, 160):
        a = math.radians(axis_deg)
        x, y, z = 0.36, 0.33, FLOOR_Z + 0.03
        u0, v0 = cell.project(0, x, y, z)
        u1, v1 = cell.project(0, x + 0.01 * math.cos(a), y + 0.01 * math.sin(a), z)
        image_angle = math.atan2(v1 - v0, u1 - u0) % math.pi  # from +x towards +y (down)
        w = cam.wrist_angle(u0, v0, image_angle, z)
        assert -math.pi / 2 < w <= math.pi / 2
        diff = (w - a + math.pi / 2) % math.pi - math.pi / 2
        assert abs(diff) < math.radians(0.5), (axis_deg, math.degrees(w))
    # The handedness shows in the sign: image angle 30° (towards image +y, rows) turns towards
    # robot -y for a camera seen from above, +y for the mirrored one.
    w = cam.wrist_angle(64, 64, math.radians(30), z)
    assert (w < 0) == (handedness < 0)


def test_symmetric_target_needs_a_mounting_prior_that_decides():
    cell, _ = calibrated(-1)
    img = cell.render(0, 0.10)
    dots = [(d[0], d[1]) for d in _core.find_dots(img, True)]
    assert len(dots) == 49
    with pytest.raises(ValueError, match="mounting prior"):
        _core.match_target(dots, dict(TARGET, prior_u=(1.0, 1.0), prior_v=(1.0, -1.0)))
    good = _core.match_target(dots, TARGET)
    wrong = _core.match_target(dots, dict(TARGET, prior_v=(0.0, 1.0)))  # claims the mirror image
    assert len(good) == len(wrong) == 49 and good != wrong


def test_bad_calibration_images_are_named():
    cell, _ = calibrated(-1)
    with pytest.raises(ValueError, match="dots"):
        _core.CameraModel.calibrate(np.full((128, 128), 200, np.uint8) + np.eye(128, dtype=np.uint8) * 40, 0.1,
                                    cell.render(0, 0.2), 0.2, TARGET)
    with pytest.raises(ValueError, match="image_low must be uint8"):
        _core.CameraModel.calibrate(np.zeros((128, 128), np.uint16), 0.1, cell.render(0, 0.2), 0.2, TARGET)


def _wrong_model(ctl, cell, bin):
    """A model calibrated as if the target had been 15 mm further along +x than it was."""
    t = dict(TARGET, center_x=cell.centers[bin][0] + 0.015, center_y=cell.centers[bin][1])
    return _core.CameraModel.calibrate(cell.render(bin, 0.10), 0.10, cell.render(bin, 0.20), 0.20, t)


class WrongModelCell(FakeCell):
    """Swaps in a wrong camera model as soon as the controller has calibrated."""

    def __init__(self, bus, ctl, **kw):
        super().__init__(bus, **kw)
        self.ctl, self.swapped = ctl, False

    def on_request(self, r):
        if not self.swapped and r.kind == 0 and self.ctl.camera(0).valid:
            for b in (0, 1):
                self.ctl.set_camera(b, _wrong_model(self.ctl, self, b))
            self.swapped = True
        super().on_request(r)


def test_a_wrong_camera_model_makes_grasps_fail():
    right, rcell = run_fake("", seed=7, parts_per_bin=5)
    bus = _core.Bus("memq://")
    ctl = _core.Controller(bus, fake_camera_config(""))
    cell = WrongModelCell(bus, ctl, seed=7, parts_per_bin=5)
    cell.start()
    cell.pump()
    assert cell.swapped
    ok_right = sum(g.outcome == 0 for g in rcell.grasps) / len(rcell.grasps)
    ok_wrong = sum(g.outcome == 0 for g in cell.grasps) / max(1, len(cell.grasps))
    assert ok_right > 0.8
    assert ok_wrong < 0.2, ok_wrong
    assert right.stats()["parts_removed"] > ctl.stats()["parts_removed"]
