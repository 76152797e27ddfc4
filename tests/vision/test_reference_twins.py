"""The C++ vision core against the slow NumPy twins in holdsite.reference."""

import math

import numpy as np
import pytest

import holdsite
from holdsite import reference as ref
from holdsite import synthetic as syn

WINDOWS = [(9, 4, 7), (3, 1, 1), (5, 2, 3), (11, 3, 5), (1, 1, 1), (15, 6, 9)]


@pytest.mark.parametrize("W,Lm,Lp", WINDOWS)
@pytest.mark.parametrize("stride", [1, 2, 3])
def test_responses_equal_direct_summation(W, Lm, Lp, stride):
    rng = np.random.default_rng(W * 100 + Lm * 10 + Lp + stride)
    img = rng.integers(0, 256, (37, 44), dtype=np.uint8)
    det = holdsite.Detector(holdsite.DetectorConfig(W=W, Lm=Lm, Lp=Lp, stride=stride, T=1.0), img.shape)
    det.detect(img)
    r0, r90, mag = ref.pj_grid_direct(img, W, Lm, Lp, stride)
    # Numerators are integers: the fixed-point filter must agree exactly.
    np.testing.assert_array_equal(det.r0, r0)
    np.testing.assert_array_equal(det.r90, r90)
    np.testing.assert_array_equal(det.magnitude, mag)
    xs, ys = ref.grid_positions(img.shape, W, Lm, Lp, stride)
    g = det.grid
    assert (g["width"], g["height"]) == (len(xs), len(ys))
    assert (g["x0"], g["y0"]) == (xs[0], ys[0])


def _grid_by_cumsum(img, W, Lm, Lp, stride):
    """Clipped R0, R90 and M on the grid from an int64 integral image (no modular arithmetic)."""
    xs, ys = ref.grid_positions(img.shape, W, Lm, Lp, stride)
    I = np.zeros((img.shape[0] + 1, img.shape[1] + 1), np.int64)
    I[1:, 1:] = img.astype(np.int64).cumsum(0).cumsum(1)
    X, Y = np.meshgrid(np.asarray(xs), np.asarray(ys))
    hw, hl, hp = (W - 1) // 2, Lm + (Lp - 1) // 2, (Lp - 1) // 2

    def box(dx0, dy0, dx1, dy1):  # sum over [x + dx0, x + dx1] × [y + dy0, y + dy1]
        return I[Y + dy1 + 1, X + dx1 + 1] - I[Y + dy0, X + dx1 + 1] - I[Y + dy1 + 1, X + dx0] + I[Y + dy0, X + dx0]

    def numerator(outer, plus):
        return 2 * Lm * plus - Lp * (outer - plus)

    r0 = np.maximum(numerator(box(-hl, -hw, hl, hw), box(-hp, -hw, hp, hw)), 0)
    r90 = np.maximum(numerator(box(-hw, -hl, hw, hl), box(-hw, -hp, hw, hp)), 0)
    return r0, r90, r0 + r90


# Row lengths on both sides of the 16-centre blocks of the 16-bit path (and a short row), odd and
# even image widths; (5, 12, 25) brings a box sum of saturated 8-bit input to 62475, near 2^16;
# (15, 6, 9) and (13, 9, 19) take the 16-bit ring biased (a band above 2^15, the window above 2^16);
# (21, 8, 13) the 32-bit ring with 8-bit input.
@pytest.mark.parametrize("width", [31, 44, 61, 77, 130, 147])
@pytest.mark.parametrize("stride", [1, 2])
@pytest.mark.parametrize("W,Lm,Lp", [(9, 4, 7), (5, 12, 25), (15, 6, 9), (13, 9, 19), (21, 8, 13)])
@pytest.mark.parametrize("dtype", ["uint8", "uint16"])
def test_responses_exact_at_every_row_length(width, stride, W, Lm, Lp, dtype):
    rng = np.random.default_rng(width * 7 + stride)
    top = 255 if dtype == "uint8" else 65535
    img = rng.integers(0, top + 1, (53, width)).astype(dtype)
    img[:, : width // 3] = top  # saturated columns: the largest box sums
    if 2 * max(Lm + (Lp - 1) // 2, (W - 1) // 2) + 1 > min(img.shape):
        pytest.skip("window larger than the image")
    det = holdsite.Detector(holdsite.DetectorConfig(W=W, Lm=Lm, Lp=Lp, stride=stride, T=1.0), img.shape, dtype)
    det.detect(img)
    r0, r90, mag = _grid_by_cumsum(img, W, Lm, Lp, stride)
    np.testing.assert_array_equal(det.r0, r0)
    np.testing.assert_array_equal(det.r90, r90)
    np.testing.assert_array_equal(det.magnitude, mag)


def test_uint16_responses_equal_direct_summation():
    rng = np.random.default_rng(7)
    img = rng.integers(0, 65536, (30, 33), dtype=np.uint16)
    det = holdsite.Detector(holdsite.DetectorConfig(T=1.0), img.shape, "uint16")
    det.detect(img)
    _, _, mag = ref.pj_grid_direct(img, 9, 4, 7, 2)
    np.testing.assert_array_equal(det.magnitude, mag)


def test_pj_response_matches_reference_at_every_pixel():
    rng = np.random.default_rng(3)
    img = rng.integers(0, 256, (31, 29), dtype=np.uint8)
    W, Lm, Lp = 5, 2, 3
    den = 2 * W * Lm * Lp
    for angle, (mx, my) in ((0, (3, 2)), (90, (2, 3))):  # (half-length, half-width) swapped at 90°
        r = holdsite.pj_response(img, W, Lm, Lp, angle, clip=False)
        assert np.isnan(r[: my, :]).all() and np.isnan(r[:, : mx]).all()
        for y in range(my, img.shape[0] - my, 3):
            for x in range(mx, img.shape[1] - mx, 3):
                want = ref.pj_numerator_direct(img, x, y, W, Lm, Lp, angle) / den
                assert r[y, x] == pytest.approx(want, abs=1e-4)
    r = holdsite.pj_response(img, W, Lm, Lp, 30.0, clip=False)
    for y, x in ((12, 14), (15, 15), (20, 10)):
        assert r[y, x] == pytest.approx(ref.pj_rotated(img, x, y, W, Lm, Lp, 30.0), abs=2e-3)


def _compare_detect(img, **cfg):
    got = holdsite.detect(img, holdsite.DetectorConfig(**cfg))
    want = ref.detect(img, **cfg)
    assert [(h.x, h.y, h.rank) for h in got] == [(w["x"], w["y"], w["rank"]) for w in want]
    four_filter = cfg.get("angle_method", holdsite.DetectorConfig().angle_method) != "harmonic"
    for h, w in zip(got, want):
        assert h.magnitude == pytest.approx(w["magnitude"], abs=1e-9)
        assert h.r0 == pytest.approx(w["r0"], abs=1e-9) and h.r90 == pytest.approx(w["r90"], abs=1e-9)
        if four_filter:  # the harmonic estimate does not need the 45°/135° pass, so detect() skips it
            assert h.r45 == pytest.approx(w["r45"], abs=1e-3)
            assert h.r135 == pytest.approx(w["r135"], abs=1e-3)
        diff = abs((h.angle_deg - w["angle_deg"] + 90.0) % 180.0 - 90.0)
        assert diff < 0.1, (h, w)
        # The bands are read at the estimated angle, which agrees to ~1e-4° (Q16 45°/135° taps);
        # the core reads them at Q16 positions, 1/65536 px, which across a 100-gray step moves a
        # read by 1.5e-3 gray.
        for k in ("plus", "jaw_neg", "jaw_pos"):
            assert getattr(h, k) == pytest.approx(w[k], rel=1e-4, abs=2e-3), k
        assert h.clearance == pytest.approx(w["clearance"], abs=1e-4)
        assert (h.cx, h.cy) == (pytest.approx(w["cx"], abs=2e-3), pytest.approx(w["cy"], abs=2e-3))
    return got


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("method", ["paper", "steerable", "harmonic"])
@pytest.mark.parametrize("rank", ["magnitude", "clearance"])
def test_peak_lists_identical_on_random_images(seed, method, rank):
    rng = np.random.default_rng(seed)
    img = rng.integers(0, 256, (48, 52), dtype=np.uint8)
    got = _compare_detect(img, S=7, T=2.0, D=6.0, angle_method=method, rank=rank, candidates=12)
    assert len(got) == 7


def test_clearance_prefers_the_site_whose_worse_jaw_is_freer():
    # Two vertical bars (closing direction 0°) of the same brightness. Bar A has both jaws over
    # mid-dark gray 60: M = 200 − 60 = 140, clearance 1 − 60/200 = 0.70. Bar B has one jaw over
    # a neighbour at 100 and the other over black: M = 200 − 50 = 150 but clearance 0.50.
    img = np.zeros((64, 96), np.uint8)
    img[20:44, 14:34] = 60
    img[20:44, 21:28] = 200          # bar A at x = 24, plus band 7 px
    img[20:44, 63:70] = 200          # bar B at x = 66
    img[20:44, 70:78] = 100          # B's u > 0 jaw over a neighbour
    cfg = dict(S=2, T=5.0, D=30.0, stride=1, W=9, Lm=4, Lp=7)
    paper = holdsite.detect(img, holdsite.DetectorConfig(rank="magnitude", **cfg))
    clear = _compare_detect(img, rank="clearance", **cfg)
    assert paper[0].x == 66 and clear[0].x == 24
    a, b = clear
    assert a.clearance == pytest.approx(0.70, abs=0.02) and b.clearance == pytest.approx(0.50, abs=0.02)
    # The angle is ~0° or ~180°, so the neighbour is on either side; one jaw sees it, one black.
    assert max(b.jaw_neg, b.jaw_pos) > 80 and min(b.jaw_neg, b.jaw_pos) < 10
    assert holdsite.DetectorConfig().rank == "clearance"


def test_peak_lists_identical_with_ties():
    # A tiled pattern repeats every magnitude: ties must go to the site scanned first.
    rng = np.random.default_rng(11)
    img = np.ascontiguousarray(np.tile(rng.integers(0, 256, (8, 8), dtype=np.uint8), (6, 6)))
    # The paper's list (rank="magnitude"): its tie rule is what is tested; tied clearances of
    # repeated tiles differ in the last bits between the two implementations.
    got = _compare_detect(img, S=10, T=1.0, D=4.0, stride=1, rank="magnitude")
    mags = [h.magnitude for h in got]
    assert len(set(mags)) < len(mags), "the test image should produce tied magnitudes"


def test_peak_lists_identical_on_structured_scene():
    bars = syn.random_pile((96, 96), n=8, seed=5)
    img = syn.render_bars((96, 96), bars, c_w=3.0)
    _compare_detect(img, S=5, T=10.0, D=10.0)


def test_ordered_list_rules_by_hand():
    # Three peaks along a row; D decides which survive.
    mag = np.zeros((1, 10), np.int64)
    mag[0, 2], mag[0, 4], mag[0, 8] = 50, 80, 60
    xs, ys = np.arange(10), np.array([0])
    assert ref.ordered_peaks(mag, xs, ys, S=3, T_num=10, D=3.0) == [(80, 4, 0), (60, 8, 0)]
    assert ref.ordered_peaks(mag, xs, ys, S=3, T_num=10, D=1.0) == [(80, 4, 0), (60, 8, 0), (50, 2, 0)]
    assert ref.ordered_peaks(mag, xs, ys, S=3, T_num=70, D=1.0) == [(80, 4, 0)]
    # And the core agrees on a real image built from the same idea.
    img = np.full((21, 41), 10, np.uint8)
    for x, v in ((8, 120), (20, 250), (32, 180)):
        img[:, x - 3 : x + 4] = v
    got = holdsite.detect(img, holdsite.DetectorConfig(S=3, T=5.0, D=30.0, stride=1))
    assert [(h.x, h.rank) for h in got] == [(20, 1)]


@pytest.mark.parametrize("W,Lm,Lp", [(9, 4, 7), (3, 1, 1), (15, 6, 9), (7, 5, 7)])
def test_harmonic_estimate_matches_reference_everywhere(W, Lm, Lp):
    # Inside and near the edges (clamped reads), uint8 and uint16.
    rng = np.random.default_rng(W + Lm + Lp)
    img = rng.integers(0, 256, (40, 45), dtype=np.uint8)
    det8 = holdsite.Detector(holdsite.DetectorConfig(W=W, Lm=Lm, Lp=Lp, T=1.0), img.shape)
    det16 = holdsite.Detector(holdsite.DetectorConfig(W=W, Lm=Lm, Lp=Lp, T=1.0), img.shape, "uint16")
    m = holdsite.DetectorConfig(W=W, Lm=Lm, Lp=Lp).margin
    for x, y in ((m, m), (22, 20), (img.shape[1] - 1 - m, 25), (30, img.shape[0] - 1 - m)):
        want = ref.harmonic_angle(img, x, y, W, Lm, Lp)
        for det, im in ((det8, img), (det16, img.astype(np.uint16) * 257)):
            got = det.measure(im, x, y).angle_harmonic
            assert abs((got - want + 90.0) % 180.0 - 90.0) < 2e-3, (x, y, got, want)


def test_harmonic_kernels_have_the_window_symmetries():
    for W, Lm, Lp in ((9, 4, 7), (3, 1, 1), (41, 16, 25)):
        R, kc, ks = ref.harmonic_kernels(W, Lm, Lp)
        assert kc.shape == (2 * R + 1, 2 * R + 1)
        # Symmetries of the window: Kc is even in x and y, Ks odd; both vanish at the centre.
        np.testing.assert_allclose(kc, kc[:, ::-1], atol=1e-12)
        np.testing.assert_allclose(kc, kc[::-1, :], atol=1e-12)
        np.testing.assert_allclose(ks, -ks[:, ::-1], atol=1e-12)
        # The closed form against the definition, integrated over ψ.
        psi = (np.arange(200000) + 0.5) * (2 * math.pi / 200000)
        for r in np.linspace(0.1, math.hypot(Lp / 2 + Lm, W / 2) + 1, 37):
            u, v = np.abs(r * np.cos(psi)), np.abs(r * np.sin(psi))
            w = np.where(v <= W / 2, np.where(u <= Lp / 2, 1 / (W * Lp), np.where(u <= Lp / 2 + Lm, -1 / (2 * W * Lm), 0.0)), 0.0)
            want = float((w * np.cos(2 * psi)).mean() * 2)
            assert ref.harmonic_profile(r, W, Lm, Lp) == pytest.approx(want, abs=1e-4 / (W * Lp))
        # Inside the plus band's inscribed circle the window is uniform: no second harmonic.
        assert ref.harmonic_profile(0.45 * min(W, Lp), W, Lm, Lp) == pytest.approx(0.0, abs=1e-12)
        assert ref.harmonic_profile(math.hypot(Lp / 2 + Lm, W / 2) + 0.01, W, Lm, Lp) == 0.0


def test_angle_estimators_match_reference_formulas():
    rng = np.random.default_rng(2)
    for _ in range(500):
        r = rng.uniform(-5, 100, 4)
        a, _ = holdsite.paper_angle(*r)
        assert a == pytest.approx(ref.paper_angle(*r), abs=1e-9)
        assert holdsite.steerable_angle(*r) == pytest.approx(ref.steerable_angle(*r), abs=1e-9)
        assert 0.0 <= a < 180.0


def test_paper_angle_ambiguity_when_sign_pair_is_zero():
    a, amb = holdsite.paper_angle(50.0, 50.0, 0.0, 0.0)
    assert amb and a == pytest.approx(45.0)
    a, amb = holdsite.paper_angle(80.0, 0.0, 40.0, 40.0)
    assert not amb and a == pytest.approx(0.0)


def test_detector_views_are_zero_copy_and_keep_detector_alive():
    img = syn.bar_image(30.0)
    det = holdsite.Detector(holdsite.DetectorConfig(), img.shape)
    det.detect(img)
    m = det.magnitude
    assert m.dtype == np.int32 and not m.flags.owndata
    del det
    assert int(m.max()) > 0  # still readable: the view owns a reference to the detector


@pytest.mark.parametrize("W,Lm,Lp", [(3, 1, 1), (21, 11, 13), (41, 16, 25)])
def test_clearance_bands_match_reference_for_large_windows(W, Lm, Lp):
    # Windows longer than 9 are sampled on 9 points per band dimension, the same in both.
    rng = np.random.default_rng(W)
    img = rng.integers(0, 256, (120, 110), dtype=np.uint8)
    _compare_detect(img, W=W, Lm=Lm, Lp=Lp, S=4, T=1.0, D=8.0, candidates=8)
