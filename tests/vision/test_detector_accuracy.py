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
    """The three estimates and the magnitude at the centre of a bar of width Lp, 0–180° in 0.5° steps."""
    det = holdsite.Detector(holdsite.DetectorConfig(W=9, Lm=4, Lp=7), (64, 64))
    rows = []
    for a in np.arange(0.0, 180.0, 0.5):
        img = syn.bar_image(float(a), size=64, width=7.0)
        h = det.measure(img, 31, 31)
        rows.append((a, h.angle_paper, h.angle_steerable, h.magnitude, h.angle_harmonic))
    return np.array(rows)


METHODS = ("harmonic", "steerable", "paper")


def _bar_sweep(width, step, noise=0.0):
    """Through holdsite.detect, as a user calls it: the top holdsite's angle on a bar of `width`
    crossing a 128² image through (63, 63) at 0–180°, for each angle method. Returns
    {method: errors in degrees}."""
    dets = {m: holdsite.Detector(holdsite.DetectorConfig(W=9, Lm=4, Lp=7, angle_method=m), (128, 128)) for m in METHODS}
    err = {m: [] for m in METHODS}
    for a in np.arange(0.0, 180.0, step):
        img = syn.render_bars((128, 128), [syn.Bar(63, 63, float(a), width)], noise=noise, seed=int(a * 10))
        for m, det in dets.items():
            h = det.detect(img)
            err[m].append(angdiff(h[0].angle_deg, a) if h else 90.0)
    return {m: np.array(e) for m, e in err.items()}


def _summary(err):
    return {m: (float(e.max()), math.sqrt(float((e ** 2).mean()))) for m, e in err.items()}


@pytest.fixture(scope="module")
def detect_sweeps():
    out = {(7.0, 0.0): _summary(_bar_sweep(7.0, 0.5))}
    for w in (5.0, 9.0, 11.0):  # 2° steps: rendering dominates the test's time
        out[(w, 0.0)] = _summary(_bar_sweep(w, 2.0))
    out[(7.0, 10.0)] = _summary(_bar_sweep(7.0, 1.0, noise=10.0))
    for (w, n), r in out.items():
        print(f"bar width {w:g}, noise {n:g}: " + ", ".join(f"{m} max {r[m][0]:.2f}° rms {r[m][1]:.2f}°" for m in METHODS))
    return out


@pytest.mark.slow
def test_harmonic_estimate_within_1_degree_through_detect(detect_sweeps):
    # Issue 16's bar test: the default angle method, the top holdsite, filter (9, 4, 7).
    mx, rms = detect_sweeps[(7.0, 0.0)]["harmonic"]
    assert mx <= 1.0 and rms <= 0.5
    assert holdsite.DetectorConfig().angle_method == "harmonic"


@pytest.mark.slow
@pytest.mark.parametrize("width", [5.0, 9.0, 11.0])
def test_harmonic_no_worse_than_steerable_on_other_widths(detect_sweeps, width):
    r = detect_sweeps[(width, 0.0)]
    assert r["harmonic"][0] <= r["steerable"][0] and r["harmonic"][1] <= r["steerable"][1]


@pytest.mark.slow
def test_harmonic_no_worse_than_steerable_with_noise(detect_sweeps):
    r = detect_sweeps[(7.0, 10.0)]
    assert r["harmonic"][1] <= r["steerable"][1]
    assert r["harmonic"][0] <= 2.0


def test_paper_four_filter_estimate_within_2_5_degrees(sweep):
    err = np.array([angdiff(p, a) for a, p, _, _, _ in sweep])
    print(f"paper 4-filter: max {err.max():.2f} deg, rms {math.sqrt((err**2).mean()):.2f} deg")
    assert err.max() <= 2.5


def test_steerable_estimate_error_reported(sweep):
    err = np.array([angdiff(s, a) for a, _, s, _, _ in sweep])
    print(f"steerable: max {err.max():.2f} deg, rms {math.sqrt((err**2).mean()):.2f} deg")
    # Not exact for box filters (they are not steerable), but it must still track the angle.
    assert err.max() <= 5.0


def test_harmonic_estimate_at_the_bar_centre(sweep):
    err = np.array([angdiff(h, a) for a, _, _, _, h in sweep])
    print(f"harmonic: max {err.max():.2f} deg, rms {math.sqrt((err**2).mean()):.2f} deg")
    assert err.max() <= 0.5


def test_default_method_is_the_most_accurate_one(sweep):
    maxima = {m: max(angdiff(row[i], row[0]) for row in sweep) for m, i in (("paper", 1), ("steerable", 2), ("harmonic", 4))}
    assert holdsite.DetectorConfig().angle_method == min(maxima, key=maxima.get)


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
