"""The picking baselines: blind sites and the brightest spot, through the same ordered list."""

import numpy as np
import pytest

import holdsite
from holdsite import _core
from holdsite import synthetic as syn


def angdiff(a, b):
    return abs((a - b + 90.0) % 180.0 - 90.0)


def test_brightest_spot_finds_bars_and_points_across_them():
    bars = [syn.Bar(40, 64, 30, 7, 60), syn.Bar(90, 60, 100, 7, 60, reflectance=0.8)]
    img = syn.render_bars((128, 128), bars, noise=1.0)
    sites = _core.propose("brightest", img, holdsite.DetectorConfig(S=5, D=15.0))
    hit = set()
    for h in sites:
        k = min(range(2), key=lambda i: (h.x - bars[i].x) ** 2 + (h.y - bars[i].y) ** 2)
        assert (h.x - bars[k].x) ** 2 + (h.y - bars[k].y) ** 2 <= 31**2
        assert angdiff(h.angle_deg, bars[k].angle_deg) <= 10.0, (h, bars[k])
        hit.add(k)
    assert hit == {0, 1}


def test_brightest_spot_and_blind_report_empty_bins():
    rng = np.random.default_rng(0)
    empty = np.clip(40 + rng.normal(0, 1.5, (128, 128)), 0, 255).astype(np.uint8)
    for method in ("brightest", "blind", "pj"):
        assert _core.propose(method, empty, holdsite.DetectorConfig()) == [], method


def test_blind_is_seeded_and_honours_the_failure_memory():
    img = syn.render_bars((128, 128), [syn.Bar(64, 64, 0, 7, 80)])
    cfg = holdsite.DetectorConfig(S=5)
    a = _core.propose("blind", img, cfg, seed=7)
    b = _core.propose("blind", img, cfg, seed=7)
    c = _core.propose("blind", img, cfg, seed=8)
    assert [(h.x, h.y, h.angle_deg) for h in a] == [(h.x, h.y, h.angle_deg) for h in b]
    assert [(h.x, h.y) for h in a] != [(h.x, h.y) for h in c]
    m = cfg.margin
    assert all(m <= h.x < 128 - m and m <= h.y < 128 - m and 0 <= h.angle_deg < 180 for h in a)
    mem = holdsite.FailureMemory(radius=200, images=5)
    mem.record_failure(64, 64)  # inhibits everything
    assert _core.propose("blind", img, cfg, seed=7, memory=mem) == []


def test_pj_through_propose_equals_detect():
    img = syn.render_bars((96, 96), syn.random_pile((96, 96), n=6, seed=2), c_w=3.0)
    cfg = holdsite.DetectorConfig()
    assert [h.to_dict() for h in _core.propose("pj", img, cfg)] == [h.to_dict() for h in holdsite.detect(img, cfg)]


def test_unknown_method():
    with pytest.raises(ValueError, match="blind"):
        _core.propose("random", np.zeros((64, 64), np.uint8), holdsite.DetectorConfig())
