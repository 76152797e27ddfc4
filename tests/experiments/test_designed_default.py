"""The designed rescoring filter as the controller's default (issue 13, item 5): designed in C++
at start-up from the shared part and hand models at the calibrated scale, one per part type named
in the configuration, a candidate scored by the best; checked against design.py's NumPy twin."""

import math
import re
from pathlib import Path

import numpy as np
import pytest

from holdsite import _core, design
from holdsite.config import load_toml

pytest.importorskip("holdsite.sim")
from holdsite import campaign  # noqa: E402
from holdsite.harness import Session, sets_rescore_parts, tell_parts  # noqa: E402
from holdsite.sim import Cell, defaults  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
OPEN_WIDTH = float(re.search(r"^open_width = (\S+)", _core.describe_controller_config(), re.M).group(1))


# --- one source of the models ------------------------------------------------------------------

def test_the_sim_is_built_from_the_shared_models():
    m = _core.part_models()
    d = defaults()
    assert (d["hand.finger_thickness"], d["hand.finger_width"]) == (m["finger_thickness"], m["finger_width"])
    assert (d["camera.gain"], d["camera.cos_exponent"], d["camera.c_w"], d["camera.blur_sigma"]) == (
        m["gain"], m["cos_exponent"], m["c_w"], m["blur_sigma_128"])
    assert Cell(seed=0).shaft_width == m["parts"]["connecting_rod"]["width"]
    assert set(m["parts"]) == set(campaign.PART_TYPES) == set(design.SECTIONS)


# --- the C++ design against its NumPy twin -----------------------------------------------------

@pytest.mark.parametrize("part,opening", [("connecting_rod", OPEN_WIDTH), ("yoke", OPEN_WIDTH), ("cylinder", 0.072)])
@pytest.mark.parametrize("m_per_px", [0.0028125, 0.00262, 0.0031])
def test_cpp_design_matches_the_numpy_twin(part, opening, m_per_px):
    got = _core.design_filter(part, m_per_px, opening, 128)
    want = design.design(geometry=design.model_geometry(part, opening, m_per_px, 128))
    assert (got["W"], got["Lm"], got["Lp"]) == (want.W, want.Lm, want.Lp)
    assert got["rendered_width_px"] == pytest.approx(want.geometry["rendered_width_px"], abs=1e-9)
    assert got["pattern"].shape == want.pattern.shape
    np.testing.assert_allclose(got["pattern"], want.pattern, rtol=0, atol=1e-9)
    np.testing.assert_allclose(got["template"], want.template, rtol=0, atol=1e-9)


@pytest.mark.parametrize("part,opening", [("connecting_rod", OPEN_WIDTH), ("yoke", OPEN_WIDTH), ("cylinder", 0.072)])
def test_the_depth_cameras_design_is_the_sections_height_and_matches_the_twin(part, opening):
    """On a depth camera the pattern is the section's height in mm above the surface it lies on,
    unblurred; the C++ design and the NumPy twin agree there too."""
    m_per_px = 0.0028125
    got = _core.design_filter(part, m_per_px, opening, 128, height=True)
    want = design.design(geometry=design.model_geometry(part, opening, m_per_px, 128, height=True))
    assert (got["W"], got["Lm"], got["Lp"]) == (want.W, want.Lm, want.Lp)
    np.testing.assert_allclose(got["pattern"], want.pattern, rtol=0, atol=1e-9)
    np.testing.assert_allclose(got["template"], want.template, rtol=0, atol=1e-9)
    section = _core.part_models()["parts"][part]
    P = got["pattern"]
    # Every row the same profile: the jaws' columns at 0 mm (the surface one section lower), the
    # middle at the section's height (a cylinder's crest, box-averaged over a pixel).
    assert np.all(P == P[0]) and P[0, 0] == 0 and P[0, -1] == 0
    assert P[0].max() == pytest.approx(1e3 * section["height"], rel=0.01)
    # Its width at half height is the section's, to the pixel (a cylinder's sides stand half its
    # height above the surface, so its half height falls at the step of its sides).
    assert got["rendered_width_px"] == pytest.approx(section["width"] / m_per_px, abs=1.0)
    # The intensity design of the same part is another pattern (gray levels, blurred).
    assert not np.allclose(_core.design_filter(part, m_per_px, opening, 128)["pattern"], P)


def test_the_twin_at_the_sims_floor_scale_is_holdsite_design_filter():
    want = design.design("connecting_rod", "pj")
    got = _core.design_filter("connecting_rod", want.mm_per_px / 1e3, OPEN_WIDTH, 128)
    assert (got["W"], got["Lm"], got["Lp"]) == (7, 5, 7) == (want.W, want.Lm, want.Lp)
    np.testing.assert_allclose(got["template"], want.template, atol=1e-9)


def test_the_twin_of_the_wide_jaws_is_holdsite_design_filter_hand_pj_wide():
    """The controller designs with [arm] hand's fingers and opening (the pj-wide model's here)."""
    want = design.design("cylinder", "pj-wide")
    h = _core.part_models()["hands"]["pj-wide"]
    got = _core.design_filter("cylinder", want.mm_per_px / 1e3, h["open_width"], 128, 1, h["finger_thickness"], h["finger_width"])
    assert (got["W"], got["Lm"], got["Lp"]) == (want.W, want.Lm, want.Lp)
    np.testing.assert_allclose(got["template"], want.template, atol=1e-9)
    # Its fingers are wider than the default hand's: a wider window.
    assert got["W"] > _core.design_filter("cylinder", want.mm_per_px / 1e3, h["open_width"], 128)["W"]


def test_design_inputs_are_checked():
    with pytest.raises(ValueError, match='unknown part type "bolt".*connecting_rod, yoke, cylinder'):
        _core.design_filter("bolt", 0.0028, OPEN_WIDTH)
    with pytest.raises(ValueError, match="positive image scale"):
        _core.design_filter("yoke", 0.0, OPEN_WIDTH)
    with pytest.raises(ValueError, match="opening 28 mm is narrower than the cylinder's 60 mm"):
        _core.design_filter("cylinder", 0.0028, 0.028)


# --- at start-up -------------------------------------------------------------------------------

def _calibrated(session):
    while not session.controller.rescore_filters(0) or not session.controller.rescore_filters(1):
        assert session.step(50) or session.controller.error == ""
        assert not session.controller.error, session.controller.error


def test_the_default_is_designed_at_start_up_at_each_cameras_scale():
    s = Session(seed=11, parts={"connecting_rod": 3})
    # Nothing before the cameras are calibrated: the scale comes from the calibration.
    assert s.controller.rescore_filters(0) == [] and s.controller.rescore_filters(1) == []
    _calibrated(s)
    cfg = _core.describe_controller_config()
    floor_z = float(re.search(r"^floor_z = (\S+)", cfg, re.M).group(1))
    for b in (0, 1):
        [(part, m_per_px, rows, cols)] = s.controller.rescore_filters(b)
        assert part == "connecting_rod"
        # The controller's own camera model at the plane of a rod's top on the floor.
        cam = s.controller.camera(b)
        z = floor_z + _core.part_models()["parts"]["connecting_rod"]["height"]
        p0, px, py = (np.array(cam.point_at_z(u, v, z)[:2]) for u, v in ((62.5, 63.5), (64.5, 63.5), (63.5, 62.5)))
        p1 = np.array(cam.point_at_z(63.5, 64.5, z)[:2])
        jac = np.column_stack([(px - p0) / 2, (p1 - py) / 2])
        assert m_per_px == pytest.approx(math.sqrt(abs(np.linalg.det(jac))), rel=1e-9)
        # Close to the sim's floor over its image, and not the sim's number itself.
        assert m_per_px == pytest.approx(Cell(seed=0).bin_floor_size / 128, rel=0.03)
        f = _core.design_filter("connecting_rod", m_per_px, OPEN_WIDTH, 128)
        assert (rows, cols) == f["template"].shape
    assert s.controller.detector_config.S == 10  # the proposer keeps [rescore] candidates


def test_a_mixed_bin_gets_a_filter_per_part_and_the_best_score_ranks():
    s = Session(seed=12, parts={"connecting_rod": 2, "yoke": 2}, keep_images=50)
    _calibrated(s)
    assert [f[0] for f in s.controller.rescore_filters(0)] == ["connecting_rod", "yoke"]
    while not s.vision["A"]:
        s.step(200)
    v = s.vision["A"][0]
    assert list(v.filter_parts) == ["connecting_rod", "yoke"] and v.num_filters == 2
    im = next(i for i in s.images["A"] if i.image_index == v.image_index)
    img = np.frombuffer(bytes(im.data), np.uint8).reshape(im.height, im.width)
    filters = [_core.design_filter(p, mpp, OPEN_WIDTH, 128) for p, mpp in zip(v.filter_parts, v.filter_m_per_px)]
    best = [max(_core.Rescorer(f["template"], "ncc").score(img, h.x_px, h.y_px, math.degrees(h.angle_rad))
                for f in filters) for h in v.holdsites]
    assert best == sorted(best, reverse=True)
    # Scored by one of them only, the order would be another somewhere (they differ in height).
    assert filters[0]["template"].shape == filters[1]["template"].shape
    assert not np.allclose(filters[0]["pattern"], filters[1]["pattern"])


def test_the_operator_names_the_parts_not_the_sim():
    assert tell_parts("", {"connecting_rod": 3, "yoke": 0}).endswith('[rescore]\nparts = "connecting_rod"\n')
    own = '[rescore]\nparts = "yoke"  # what the bins hold\n'
    assert sets_rescore_parts(own) and tell_parts(own, {"connecting_rod": 3}) == own
    assert not sets_rescore_parts('[detector]\nparts = "x"\n')
    # A session told another part than it holds designs for what it was told.
    s = Session(seed=11, parts={"connecting_rod": 3}, config='[rescore]\nparts = "yoke"\n')
    _calibrated(s)
    assert [f[0] for f in s.controller.rescore_filters(0)] == ["yoke"]


def test_rescore_none_and_the_papers_list_are_named_configurations(tmp_path):
    s = Session(seed=11, parts={"connecting_rod": 3}, config='[rescore]\nfilter = "none"\n')
    s.step(400)
    assert s.controller.rescore_filters(0) == [] and s.controller.rescore_shape == (0, 0)
    # The campaign's paper arm is examples/paper_list.toml's configuration: the list by M, no rescoring.
    arm = tmp_path / "arm.toml"
    arm.write_text(campaign.ARMS["paper"])
    paper = load_toml(ROOT / "examples" / "paper_list.toml")
    assert paper == load_toml(arm) == {"detector": {"rank": "magnitude"}, "rescore": {"filter": "none"}}


@pytest.mark.parametrize("config,match", [
    ('[rescore]\nparts = "bolt"\n', r'rescore.parts: unknown part type "bolt"'),
    ('[rescore]\nparts = "yoke,yoke"\n', "twice"),
    ('[rescore]\nparts = " , "\n', "names no part type"),
    ('[rescore]\nfilter = ""\n', r'rescore.filter is empty: "designed", "none"'),
    ('[rescore]\npj_sizes = true\n', "pj_sizes needs a filter file"),
])
def test_rescore_config_errors_name_the_key(config, match):
    with pytest.raises(ValueError, match=match):
        Session(seed=1, parts={"connecting_rod": 1}, config=config)


# --- campaigns ---------------------------------------------------------------------------------

def test_campaign_arms_are_configurations_of_the_pj_method():
    specs = {a: campaign.session_spec("yoke", "pj", 1000, 20, "", a) for a in campaign.ARMS}
    assert 'filter = "designed"' in specs["designed"].config and 'filter = "none"' in specs["clearance"].config
    assert 'rank = "magnitude"' in specs["paper"].config and 'rank = "magnitude"' not in specs["clearance"].config
    assert {s.name for s in specs.values()} == {"yoke/designed/seed_1000", "yoke/clearance/seed_1000", "yoke/paper/seed_1000"}
    # The baselines are never rescored, whatever the arm.
    blind = campaign.session_spec("yoke", "blind", 1000, 20, "", "designed")
    assert blind.name == "yoke/blind/seed_1000" and blind.config.rstrip().endswith('method = "blind"')
    assert 'filter = "none"' in blind.config
    with pytest.raises(ValueError, match="arm 'best'"):
        campaign.session_spec("yoke", "pj", 1000, 20, "", "best")
    # Each arm's configuration is one the controller takes.
    for s in specs.values():
        Session(seed=1, parts={"yoke": 1}, config=s.config)


def test_the_jaw_check_on_a_height_image_ranks_a_crowded_jaw_last_and_matches_the_twin():
    """[rescore] jaw_clearance on a depth camera: a rod with a neighbour under one jaw band ranks
    after a clear rod, whatever their NCC; the C++ stage and design.rescore agree."""
    f = design.design(geometry=design.model_geometry("connecting_rod", OPEN_WIDTH, 0.0028125, 128, height=True))
    floor, rod = 50000, 120  # counts of 0.1 mm: a 12 mm rod
    img = np.full((64, 96), floor, np.uint16)
    img[:, 20:27] += rod                          # a clear rod across x = 23
    img[:, 60:67] += rod                          # a rod across x = 63 ...
    img[:, 70:73] += rod + 40                     # ... with a taller part under its right jaw band
    sites = [{"x": 63, "y": 32, "angle_deg": 0.0, "rank": 1}, {"x": 23, "y": 32, "angle_deg": 0.0, "rank": 2}]
    for clearance_mm, first in ((0.0, None), (6.0, 23)):
        got = design.rescore(img, sites, f, jaw_clearance=clearance_mm / 0.1)
        if first is not None:
            assert got[0]["x"] == first and got[1]["score"] < -0.5, got
        c = _core.Rescorer(f.template, "ncc")
        if clearance_mm:
            c.set_jaw_check(f.W, f.Lm, f.Lp, clearance_mm / 0.1)
        for d in got:
            assert c.score(img, float(d["x"]), float(d["y"]), 0.0) == pytest.approx(d["score"], abs=1e-9)
    # Random heights and poses: the twin's jaw test is the stage's.
    rng = np.random.default_rng(5)
    c = _core.Rescorer(f.template, "ncc")
    c.set_jaw_check(f.W, f.Lm, f.Lp, 40.0)
    noisy = (floor + rng.integers(0, 200, size=(48, 48))).astype(np.uint16)
    for _ in range(50):
        x, y, a = (float(v) for v in (rng.uniform(10, 38), rng.uniform(10, 38), rng.uniform(0, 180)))
        [d] = design.rescore(noisy, [{"x": x, "y": y, "angle_deg": a}], f, jaw_clearance=40.0)
        assert c.score(noisy, x, y, a) == pytest.approx(d["score"], abs=1e-9)
    with pytest.raises(ValueError, match="not centred"):
        c.set_jaw_check(f.W + 1, f.Lm, f.Lp, 1.0)


def test_the_section_check_ranks_a_straight_shaft_over_a_rings_side_and_matches_the_twin():
    """[rescore] section_length on a depth camera: a shaft that goes on straight either way of
    the holdsite ranks before the side of an end ring, which turns away within a finger's width
    (both a finger wide and clear at the jaws); the C++ stage and design.rescore agree."""
    m_per_px = 0.0028125
    f = design.design(geometry=design.model_geometry("connecting_rod", OPEN_WIDTH, m_per_px, 128, height=True))
    floor, rod = 50000, 120  # counts of 0.1 mm: a 12 mm section
    img = np.full((80, 80), floor, np.uint16)
    img[5:75, 17:24] += rod                      # a shaft 70 px (197 mm) long across x = 20
    img[30:40, 57:64] += rod                     # a side 10 px (28 mm) long across x = 60
    sites = [{"x": 60, "y": 35, "angle_deg": 0.0, "rank": 1}, {"x": 20, "y": 35, "angle_deg": 0.0, "rank": 2}]
    rows = design.section_half_rows(60.0, m_per_px)
    assert rows == 11 and _core.section_half_rows(60.0, m_per_px) == rows
    plain = design.rescore(img, sites, f, jaw_clearance=100.0)
    assert plain[0]["x"] == 60  # the same profile: NCC alone keeps the PJ order
    got = design.rescore(img, sites, f, jaw_clearance=100.0, section_rows=rows, section_drop=60.0)
    assert [d["x"] for d in got] == [20, 60] and got[1]["score"] < -0.5, got
    c = _core.Rescorer(f.template, "ncc")
    c.set_jaw_check(f.W, f.Lm, f.Lp, 100.0)
    c.set_section_check(rows, 60.0)
    for d in got:
        assert c.score(img, float(d["x"]), float(d["y"]), 0.0) == pytest.approx(d["score"], abs=1e-9)
    # Charged on the simulated clock by its reads: 10 operations a sample of its rows, 10 more.
    jaw_only = _core.Rescorer(f.template, "ncc")
    jaw_only.set_jaw_check(f.W, f.Lm, f.Lp, 100.0)
    jaw_only.score(img, 20.0, 35.0, 0.0)
    before = c.ops
    c.score(img, 20.0, 35.0, 0.0)
    assert c.ops - before - jaw_only.ops == (2 * rows + 1) * f.Lp * 10 + 10
    # A section the site lies on the end of (its ring side rising, not falling) goes on.
    tall = img.copy()
    tall[5:30, 17:24] += 40
    assert design.section_continues(tall, 20, 35, 0.0, f, rows, 60.0)
    # Random heights and poses: the twin's test is the stage's, at every drop.
    rng = np.random.default_rng(9)
    noisy = (floor + rng.integers(0, 400, size=(60, 60))).astype(np.uint16)
    for drop in (30.0, 120.0, 250.0):
        c = _core.Rescorer(f.template, "ncc")
        c.set_jaw_check(f.W, f.Lm, f.Lp, 0.0)
        c.set_section_check(rows, drop)
        for _ in range(40):
            x, y, a = (float(v) for v in (rng.uniform(0, 60), rng.uniform(0, 60), rng.uniform(0, 180)))
            [d] = design.rescore(noisy, [{"x": x, "y": y, "angle_deg": a}], f, section_rows=rows, section_drop=drop)
            assert c.score(noisy, x, y, a) == pytest.approx(d["score"], abs=1e-9)
    with pytest.raises(ValueError, match="jaw window"):
        _core.Rescorer(f.template, "ncc").set_section_check(rows, 1.0)
    with pytest.raises(ValueError, match="drop"):
        c.set_section_check(rows, -1.0)
    with pytest.raises(ValueError, match="section_rows"):
        design.rescore(img, sites, [f, f], section_rows=[rows])
