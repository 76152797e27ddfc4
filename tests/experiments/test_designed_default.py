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
        c = (_core.part_models()["camera_size"] - 1) / 2  # the image's centre
        p0, px, py = (np.array(cam.point_at_z(u, v, z)[:2]) for u, v in ((c - 1, c), (c + 1, c), (c, c - 1)))
        p1 = np.array(cam.point_at_z(c, c + 1, z)[:2])
        jac = np.column_stack([(px - p0) / 2, (p1 - py) / 2])
        assert m_per_px == pytest.approx(math.sqrt(abs(np.linalg.det(jac))), rel=1e-9)
        # Close to the sim's floor over its image, and not the sim's number itself.
        cell = Cell(seed=0)
        assert m_per_px == pytest.approx(cell.camera_field("A") / cell.image_size, rel=0.03)
        f = _core.design_filter("connecting_rod", m_per_px, OPEN_WIDTH, cell.image_size)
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
