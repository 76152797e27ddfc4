"""Angle and magnitude accuracy on synthetic holdsites (cf. the paper's Figs. 9–10), and piles."""

import math
from collections import deque

import numpy as np
import pytest

import holdsite
from holdsite import synthetic as syn

# One pytest-xdist worker runs the whole module: its module fixtures (the angle sweeps) are computed once.
pytestmark = pytest.mark.xdist_group("detect_sweeps")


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


# --- rendered rods (holdsite.sim), truth from the part poses ------------------------------------

def _dot_centroids(img):
    """Darkness-weighted centroids (u, v) of the calibration target's dots (as tests/sim does)."""
    dark = img < 0.5 * np.median(img)
    seen = np.zeros_like(dark); weight = 255.0 - img.astype(float); out = []
    for r0, c0 in zip(*np.nonzero(dark)):
        if seen[r0, c0]: continue
        seen[r0, c0] = True; queue, pix = deque([(r0, c0)]), []
        while queue:
            r, c = queue.popleft(); pix.append((r, c))
            for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                rr, cc = r + dr, c + dc
                if 0 <= rr < img.shape[0] and 0 <= cc < img.shape[1] and dark[rr, cc] and not seen[rr, cc]:
                    seen[rr, cc] = True; queue.append((rr, cc))
        if 8 <= len(pix) <= 80:
            rs, cs = np.array(pix).T; w = weight[rs, cs]
            out.append(((cs * w).sum() / w.sum(), (rs * w).sum() / w.sum()))
    return np.array(out)

def _ordered(uv):
    by_row = uv[np.argsort(-uv[:, 1])]
    return np.concatenate([row[np.argsort(row[:, 0])] for row in by_row.reshape(7, 7, 2)])


def _rod_scene(seed):
    """A rendered bin of 20 rods and, for each rod lying within ~20° of flat, its shaft's height and
    its centre and a point 40 mm along its axis in pixels: the camera is mapped from two images of
    the calibration target (affine per plane, interpolated in height), never from the sim's projection."""
    from holdsite.sim import Cell

    cell = Cell(seed=seed)
    planes = []
    for h in (0.02, 0.12):
        pts = cell.place_calibration_target("A", h)
        uv = _ordered(_dot_centroids(cell.render("A")))
        coef, *_ = np.linalg.lstsq(np.c_[uv, np.ones(len(uv))], pts[:, :2], rcond=None)
        planes.append((pts[0, 2], coef))
    cell.remove_calibration_target("A")
    (z1, c1), (z2, c2) = planes
    def to_pixel(p):
        M = c1 + (p[2] - z1) / (z2 - z1) * (c2 - c1)  # [u, v, 1] @ M = (x, y)
        return np.linalg.solve(M[:2].T, np.asarray(p[:2]) - M[2])
    cell.load("A", {"connecting_rod": 20})
    img = cell.render("A")
    rods = []
    for p in cell.parts():
        if p["location"] != "bin_A": continue
        c, a = np.array(p["feature_centre"]), np.array(p["feature_axis"])
        if abs(a[2]) > 0.35: continue
        pc, pe = to_pixel(c), to_pixel(c + 0.04 * a)
        rods.append((c[2], pc, pe))
    return img, rods

def _rod_truth(rods, x, y):
    """The closing direction across the highest rod whose shaft (±40 mm, 9 px wide) holds (x, y)."""
    best = None
    for z, pc, pe in rods:
        d = pe - pc; L = np.linalg.norm(d); u = d / L
        q = np.array([x, y]) - pc
        along, across = q @ u, abs(q[0] * u[1] - q[1] * u[0])
        if abs(along) <= L and across <= 4.5 and (best is None or z > best[0]):
            best = (z, (math.degrees(math.atan2(u[1], u[0])) + 90.0) % 180.0)
    return None if best is None else best[1]


@pytest.mark.slow
def test_harmonic_no_worse_than_steerable_on_rendered_rods():
    pytest.importorskip("holdsite.sim")
    err = {"harmonic": [], "steerable": []}
    for seed in range(8):
        img, rods = _rod_scene(seed)
        det = holdsite.Detector(holdsite.DetectorConfig(), img.shape)
        for h in holdsite.detect(img):
            a = _rod_truth(rods, h.cx, h.cy)
            if a is None:
                continue
            m = det.measure(img, h.x, h.y)  # both estimates at the same site
            err["harmonic"].append(angdiff(m.angle_harmonic, a))
            err["steerable"].append(angdiff(m.angle_steerable, a))
    rms = {k: math.sqrt(float(np.mean(np.square(v)))) for k, v in err.items()}
    print(f"rendered rods, {len(err['harmonic'])} holdsites on shafts: " +
          ", ".join(f"{k} mean {np.mean(v):.2f}° rms {rms[k]:.2f}°" for k, v in err.items()))
    assert len(err["harmonic"]) >= 15
    assert rms["harmonic"] <= rms["steerable"]
