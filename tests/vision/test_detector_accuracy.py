"""Angle and magnitude accuracy on synthetic holdsites (cf. the paper's Figs. 9–10), and piles."""

import math

import numpy as np
import pytest

import holdsite
from holdsite import synthetic as syn


def angdiff(a, b):
    return abs((a - b + 90.0) % 180.0 - 90.0)


@pytest.fixture(scope="module")
def sweep():
    """Both estimates and the magnitude at the centre of a bar of width Lp, 0–180° in 0.5° steps."""
    det = holdsite.Detector(holdsite.DetectorConfig(W=9, Lm=4, Lp=7), (64, 64))
    rows = []
    for a in np.arange(0.0, 180.0, 0.5):
        img = syn.bar_image(float(a), size=64, width=7.0)
        h = det.measure(img, 31, 31)
        rows.append((a, h.angle_paper, h.angle_steerable, h.magnitude))
    return np.array(rows)


def test_paper_four_filter_estimate_within_2_5_degrees(sweep):
    err = np.array([angdiff(p, a) for a, p, _, _ in sweep])
    print(f"paper 4-filter: max {err.max():.2f} deg, rms {math.sqrt((err**2).mean()):.2f} deg")
    assert err.max() <= 2.5


def test_steerable_estimate_error_reported(sweep):
    err = np.array([angdiff(s, a) for a, _, s, _ in sweep])
    print(f"steerable: max {err.max():.2f} deg, rms {math.sqrt((err**2).mean()):.2f} deg")
    # Not exact for box filters (they are not steerable), but it must still track the angle.
    assert err.max() <= 5.0


def test_default_method_is_the_more_accurate_one(sweep):
    paper = max(angdiff(p, a) for a, p, _, _ in sweep)
    steer = max(angdiff(s, a) for a, _, s, _ in sweep)
    best = "paper" if paper <= steer else "steerable"
    assert holdsite.DetectorConfig().angle_method == best


def test_magnitude_error(sweep):
    mag = sweep[:, 3]
    rel = (mag.max() - mag.min()) / mag.max()
    print(f"magnitude M=R0+R90: {mag.min():.1f}..{mag.max():.1f} gray levels, variation {100 * rel:.1f} %")
    # Largest at the filter axes, smallest between them (Fig. 10's shape), and never lost.
    assert mag[0] == pytest.approx(mag.max())
    assert mag.min() > 0.5 * mag.max()


def test_holdsites_lie_on_bars_and_point_across_them():
    # Bars that leave the image: a bar's end is a corner, where R0 and R90 both respond and the
    # angle is that of the end cap, not of the bar (the piles below have ends).
    bars = [syn.Bar(30, 40, 20, 7, 300, height=0), syn.Bar(90, 80, 110, 7, 300, height=1),
            syn.Bar(60, 100, 70, 7, 300, height=2)]
    img = syn.render_bars((128, 128), bars, noise=2.0, seed=1)
    sites = holdsite.detect(img)
    assert len(sites) >= 3
    for h in sites[:3]:
        near = [b for b in bars if _on_bar(b, h.x, h.y)]
        assert near, f"{h} is not on a bar"
        assert angdiff(h.angle_deg, near[0].angle_deg) <= 6.0, (h, near[0])


def _on_bar(b, x, y, slack=2.0):
    t = math.radians(b.angle_deg)
    dx, dy = x - b.x, y - b.y
    across = dx * math.cos(t) + dy * math.sin(t)
    along = -dx * math.sin(t) + dy * math.cos(t)
    return abs(across) <= b.width / 2 + slack and abs(along) <= b.length / 2


def test_uppermost_bar_wins_where_bars_cross():
    # Two crossing bars, the upper one brighter through depth shading: the best holdsite is on it.
    for upper_angle, lower_angle in ((0, 90), (90, 0), (30, 120)):
        bars = [syn.Bar(64, 64, lower_angle, 7, height=0), syn.Bar(64, 64, upper_angle, 7, height=1)]
        img = syn.render_bars((128, 128), bars, c_w=3.0, noise=1.0, seed=2)
        best = holdsite.detect(img)[0]
        assert _on_bar(bars[1], best.x, best.y)
        assert angdiff(best.angle_deg, upper_angle) <= 6.0, best


def test_random_piles_top_holdsites_on_top_bars():
    hits = total = 0
    for seed in range(5):
        bars = syn.random_pile((128, 128), n=10, seed=seed)
        img = syn.render_bars((128, 128), bars, c_w=3.0, noise=2.0, seed=seed)
        for h in holdsite.detect(img)[:3]:
            total += 1
            # The bar seen at the holdsite: the highest one covering it.
            cover = [b for b in bars if _on_bar(b, h.x, h.y, slack=0.5)]
            if cover:
                top = max(cover, key=lambda b: b.height)
                hits += angdiff(h.angle_deg, top.angle_deg) <= 10.0
    assert hits / total >= 0.8, f"{hits}/{total} top holdsites point across the visible bar"
