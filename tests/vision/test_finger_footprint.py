"""The finger footprints' check of the clearance ranking on a height image (issue 18): a candidate
where either finger would land on something above the fingertips' depth ranks after every clear
one; the C++ check against its NumPy twin (reference.finger_room)."""

import numpy as np
import pytest

from holdsite import _core, reference

FLOOR = 1000  # counts of 0.1 mm
SHAFT = 120  # a rod's shaft, 12 mm
# The default hand at 2.78 mm a pixel: inner faces 15 mm out, fingers 8 × 16 mm; 10 mm down.
FOOT = dict(inner=5.4, thickness=2.9, width=5.8, insertion=10.0)


def _bar(neighbour: bool) -> np.ndarray:
    """A shaft along y at columns 61..67, a little higher at rows 36..64 (so the plain clearance
    ranks that stretch first), and, with `neighbour`, a part beside that stretch 8 px out along
    +x: under a finger's footprint, beyond the PJ window's jaw band (which ends at 7 px)."""
    h = np.full((128, 128), FLOOR, np.uint16)
    h[10:118, 61:68] = FLOOR + SHAFT
    h[36:65, 61:68] = FLOOR + SHAFT + 30
    if neighbour:
        h[36:65, 71:76] = FLOOR + 80  # 8 mm high: above the fingertips (15 mm below the shaft's top there)
    return h


def _detector(**cfg):
    cfg.setdefault("footprint_check", True)
    # S = candidates: every candidate is listed, the blocked ones last.
    return _core.Detector(_core.DetectorConfig(S=16, candidates=16, D=10.0, T=2.0, **cfg), (128, 128), "uint16")


def test_a_neighbour_under_a_finger_ranks_the_site_after_the_clear_ones():
    d = _detector()
    plain = d.detect(_bar(True))
    assert plain and all(not h.footprint_checked for h in plain)
    # Without the check the raised stretch comes first, the neighbour beside it or not.
    assert 36 <= plain[0].y <= 64
    d.set_footprint(**FOOT)
    got = d.detect(_bar(True))
    assert len(got) == len(plain) and all(h.footprint_checked for h in got)
    blocked = [h for h in got if h.finger_room < 0]
    assert blocked and all(36 <= h.y <= 64 for h in blocked)
    # Every clear site first, each blocked one after them.
    rooms = [h.finger_room for h in got]
    assert rooms.index(min(rooms)) > 0 and all(r >= 0 for r in rooms[:len(got) - len(blocked)])
    assert not 36 <= got[0].y <= 64
    # Without the neighbour the same stretch is clear and first again.
    alone = d.detect(_bar(False))
    assert all(h.finger_room >= 0 for h in alone) and 36 <= alone[0].y <= 64


def test_the_check_matches_its_numpy_twin():
    rng = np.random.default_rng(7)
    d = _detector()
    d.set_footprint(**FOOT)
    for image in (_bar(True), _bar(False)):
        noisy = (image.astype(int) + rng.integers(-6, 7, image.shape)).astype(np.uint16)
        sites = d.detect(noisy)
        assert sites
        for h in sites:
            want = reference.finger_room(noisy, h.x, h.y, h.angle_deg, **FOOT)  # mm
            assert h.finger_room == pytest.approx(want, abs=0.01)


def test_the_margin_and_the_key():
    h = _bar(False)
    d = _detector()
    d.set_footprint(**FOOT)
    base = d.detect(h)[0].finger_room
    strict = _detector(footprint_margin=2.5)
    strict.set_footprint(**FOOT)
    assert strict.detect(h)[0].finger_room == pytest.approx(base - 2.5, abs=1e-6)
    off = _detector(footprint_check=False)
    off.set_footprint(**FOOT)
    assert not any(s.footprint_checked for s in off.detect(_bar(True)))
    # The paper's list stays the paper's: no check under rank = magnitude.
    mag = _detector(rank="magnitude")
    mag.set_footprint(**FOOT)
    assert not any(s.footprint_checked for s in mag.detect(_bar(True)))


def _gray(neighbour: bool) -> np.ndarray:
    """_bar's scene in the image model's intensity: brightness exp(−3 d / c_w) of depth d below
    the top (c_w = 100 mm), reflectance 0.8."""
    depth_mm = (float(_bar(True).max()) - _bar(neighbour).astype(float)) * 0.1
    return np.round(255 * 0.8 * np.exp(-3 * depth_mm / 100.0)).astype(np.uint8)


def test_on_intensity_the_footprint_is_read_through_the_fall_off():
    d = _core.Detector(_core.DetectorConfig(S=16, candidates=16, D=10.0, T=2.0, footprint_check=True), (128, 128), "uint8")
    foot = dict(FOOT, falloff=100.0)
    d.set_footprint(**foot)
    got = d.detect(_gray(True))
    blocked = [h for h in got if h.finger_room < 0]
    assert blocked and all(36 <= h.y <= 64 for h in blocked) and not 36 <= got[0].y <= 64
    assert all(h.finger_room >= 0 for h in d.detect(_gray(False)))
    for h in got:
        want = reference.finger_room(_gray(True), h.x, h.y, h.angle_deg, **foot)  # gray levels
        assert h.finger_room == pytest.approx(want, abs=0.01)


def test_bad_footprints_are_refused():
    with pytest.raises(ValueError, match="falloff"):
        _core.Detector(_core.DetectorConfig(footprint_check=True), (128, 128), "uint8").set_footprint(**FOOT)
    with pytest.raises(ValueError, match="falloff"):
        _detector().set_footprint(**FOOT, falloff=100.0)
    d = _detector()
    with pytest.raises(ValueError, match="thickness and width"):
        d.set_footprint(inner=5, thickness=-1, width=float("nan"), insertion=10)
    with pytest.raises(ValueError, match="inner"):
        d.set_footprint(inner=-2, thickness=3, width=5, insertion=10)
    with pytest.raises(ValueError, match="insertion"):
        d.set_footprint(inner=5, thickness=3, width=5, insertion=-1)
    with pytest.raises(ValueError, match="footprint_margin"):
        _core.DetectorConfig(footprint_margin=float("inf"))


# --- sized by the controller at start-up -------------------------------------------------------

def _calibrated_footprints(config):
    pytest.importorskip("holdsite.sim")
    from holdsite.harness import Session, camera_params

    s = Session(seed=11, parts={"connecting_rod": 3}, config=config, cell_params=camera_params(config))
    while not s.controller.rescore_filters(0) or not s.controller.rescore_filters(1):
        assert s.step(50) or s.controller.error == ""
        assert not s.controller.error, s.controller.error
    return s, [s.controller.footprint(b) for b in (0, 1)]


def test_the_controller_sizes_the_footprints_from_the_hand_and_the_calibration():
    from holdsite.harness import with_camera

    hand = _core.part_models()["hands"]["pj"]
    s, feet = _calibrated_footprints(with_camera("[detector]\nfootprint_check = true", "depth"))
    for b, f in enumerate(feet):
        # The rescoring filter's scale is at a rod's top on the floor, the footprints' at the floor:
        # within a few per cent of each other at this camera's distance.
        [(_, m_per_px, _, _)] = s.controller.rescore_filters(b)
        assert f["inner"] == pytest.approx(hand["open_width"] / 2 / m_per_px, rel=0.03)
        assert f["thickness"] == pytest.approx(hand["finger_thickness"] / m_per_px, rel=0.03)
        assert f["width"] == pytest.approx(hand["finger_width"] / m_per_px, rel=0.03)
        # The fingertips' depth when the proximity sensor trips, mm; no fall-off on heights.
        assert f["insertion"] == pytest.approx((hand["length"] - hand["proximity_range"]) * 1e3)
        assert f["falloff"] == 0
    _, off = _calibrated_footprints(with_camera("", "depth"))  # the default: off
    assert all(f["thickness"] == 0 and f["width"] == 0 for f in off)
