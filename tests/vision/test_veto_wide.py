"""[rescore] veto_wide (both tools): a jaw candidate that looks more like a part the jaws cannot
close on (the 60 mm cylinder) than like any part they hold is left to the cup. The NumPy twin's
rule (design.rescore(..., veto=): such a candidate ranks last) on sections rendered from the cell's own models, and the
controller's configuration of it."""

import numpy as np
import pytest

from holdsite import _core, design

MPP = 0.00278  # m a pixel: the default camera's at the bin floor, about 2.78 mm


def _filters():
    # The jaws' filters as the controller designs them with both tools (the pj jaws' 30 mm), and
    # the cylinder's for the narrowest jaws that open wider than it (pj-wide's 72 mm).
    rod = design.design(geometry=design.model_geometry("connecting_rod", 0.030, MPP, 128))
    yoke = design.design(geometry=design.model_geometry("yoke", 0.030, MPP, 128))
    cyl = design.design(geometry=design.model_geometry("cylinder", 0.072, MPP, 128))
    return [rod, yoke], cyl


def _scene(rng):
    # A rod's and a cylinder's rendered sections pasted on a dark pile, each lying along the
    # image's y axis so that the jaws close along x (angle 0): the filters' own patterns.
    rods, cyl = _filters()
    img = np.full((128, 128), 30.0)
    sites = []
    for f, cx in ((rods[0], 32), (cyl, 92)):
        p = f.pattern
        rows, cols = p.shape
        # The pattern's rows run across the closing direction: repeat them along y.
        profile = p[rows // 2]
        x0 = cx - cols // 2
        img[10:118, x0:x0 + cols] = np.maximum(img[10:118, x0:x0 + cols], profile[None, :])
        sites.append({"x": cx, "y": 64, "angle_deg": 0.0, "rank": len(sites) + 1})
    img += rng.normal(0.0, 2.0, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8), sites, rods, cyl


def test_the_cylinder_ranks_after_the_rod_at_the_veto_score():
    img, sites, rods, cyl = _scene(np.random.default_rng(7))
    plain = design.rescore(img, sites, rods)
    assert {(d["x"], d["y"]) for d in plain} == {(32, 64), (92, 64)}
    got = design.rescore(img, sites, rods, veto=[cyl])
    # The rod first, then the cylinder at the veto's score (the cell's VisionTask::kVetoedScore),
    # which the jaws try only when the cup has no site.
    assert [(d["x"], d["y"]) for d in got] == [(32, 64), (92, 64)], got
    assert got[0]["score"] > 0.9 and got[1]["score"] == design.VETOED_SCORE
    # What decides it: the cylinder's filter scores its own section above the jaws' filters, the
    # rod's section below them.
    for d in plain:
        by_cyl = _core.Rescorer(cyl.template, "ncc").score(img, float(d["x"]), float(d["y"]), 0.0)
        assert (by_cyl > d["score"]) == (d["x"] == 92), (d, by_cyl)


def test_the_twin_agrees_with_the_controllers_scores_on_a_height_image():
    # Off the 8-bit fast path (the twin's own NCC) the rule is the same: a uint16 copy drops the same.
    img, sites, rods, cyl = _scene(np.random.default_rng(8))
    got = design.rescore(img.astype(np.uint16), sites, rods, veto=[cyl])
    assert [d["score"] == design.VETOED_SCORE for d in got] == [False, True]


def test_no_veto_leaves_the_ranking_as_it_was():
    img, sites, rods, _ = _scene(np.random.default_rng(9))
    assert design.rescore(img, sites, rods, veto=[]) == design.rescore(img, sites, rods)


@pytest.mark.parametrize("value", ["true", "false"])
def test_veto_wide_is_a_documented_rescore_key(value):
    keys = {(k["table"], k["name"]): k for k in _core.config_keys()}
    k = keys[("rescore", "veto_wide")]
    assert k["type"] == "bool" and "cup" in k["doc"]
    assert _core.config_value(f"[rescore]\nveto_wide = {value}\n", "rescore", "veto_wide") == (value == "true")
