"""The general matched filter (Eq. 7) and normalised correlation against NumPy twins."""

import numpy as np
import pytest

import holdsite
from holdsite import matched
from holdsite import reference as ref
from holdsite import synthetic as syn


def pattern_bar(size=9, width=3):
    p = -np.ones((size, size))
    c = size // 2
    p[:, c - width // 2 : c + width // 2 + 1] = 2.0
    return p


@pytest.mark.parametrize("shape", [(20, 23), (17, 16)])
@pytest.mark.parametrize("pshape", [(5, 5), (4, 7)])
def test_white_matched_filter_is_direct_correlation(shape, pshape):
    rng = np.random.default_rng(sum(shape) + sum(pshape))
    img = rng.integers(0, 256, shape, dtype=np.uint8)
    p = rng.normal(size=pshape)
    mf = holdsite.MatchedFilter(p, img.shape)
    got = mf.apply(img)
    want = ref.matched_filter_direct(img, p)
    np.testing.assert_array_equal(np.isnan(got), np.isnan(want))
    np.testing.assert_allclose(got[~np.isnan(got)], want[~np.isnan(want)], rtol=1e-5, atol=1e-2)


def test_ncc_matches_direct_and_is_amplitude_invariant():
    rng = np.random.default_rng(5)
    img = rng.integers(1, 120, (24, 24), dtype=np.uint8)
    p = pattern_bar(7, 3)
    mf = holdsite.MatchedFilter(p, img.shape)
    got = mf.apply(img, "ncc")
    want = ref.matched_filter_direct(img, p, "ncc")
    ok = ~np.isnan(want)
    np.testing.assert_allclose(got[ok], want[ok], atol=1e-5)
    doubled = mf.apply((img.astype(np.uint16) * 2).astype(np.uint8), "ncc")
    np.testing.assert_allclose(doubled[ok], got[ok], atol=1e-5)
    assert np.nanmax(got) <= 1.0 + 1e-6


def test_coloured_noise_filter_matches_numpy_fft():
    rng = np.random.default_rng(9)
    img = rng.integers(0, 256, (30, 28), dtype=np.uint8)
    p = pattern_bar(9, 3)
    mf = holdsite.MatchedFilter(p, img.shape)
    psd = matched.estimate_noise_psd([rng.integers(0, 256, (30, 28)) for _ in range(3)], mf.dft_shape)
    mf = holdsite.MatchedFilter(p, img.shape, noise_psd=psd)
    got = mf.apply(img)
    want = ref.matched_filter_fft(img, p, mf.dft_shape, psd)
    ok = ~np.isnan(want)
    np.testing.assert_allclose(got[ok], want[ok], rtol=1e-4, atol=1e-3 * np.abs(want[ok]).max())
    H = mf.transfer()
    np.testing.assert_allclose(H, np.conj(np.fft.fft2(p, s=mf.dft_shape)) / psd, rtol=1e-9, atol=1e-9)


def test_whitening_suppresses_slow_illumination():
    # A bar beside a bright, slowly varying light spot. A pattern with a DC term (as a rendered
    # pattern has) correlates best with the spot; with W estimated from light-only images
    # (Eq. 7), the slow variation is attenuated and the bar wins.
    yy, xx = np.mgrid[0:64, 0:64]

    def spot(cx, cy):
        return 150 * np.exp(-((xx - cx) ** 2 + (yy - cy) ** 2) / (2 * 10.0**2))

    bar = syn.render_bars((64, 64), [syn.Bar(16, 32, 0, 5)], background=0, bright=60).astype(np.float64)
    img = np.clip(spot(46, 32) + bar + 20, 0, 255).astype(np.uint8)
    p = pattern_bar(11, 5)
    assert p.sum() != 0
    white = holdsite.MatchedFilter(p, img.shape)
    assert abs(matched.detect(img, white, S=1, T=1e-9, normalize="none")[0]["x"] - 46) <= 3
    rng = np.random.default_rng(0)
    samples = [np.clip(spot(cx, cy) + 20, 0, 255) for cx, cy in rng.uniform(10, 54, (6, 2))]
    psd = matched.estimate_noise_psd(samples, white.dft_shape, floor=1e-2)
    coloured = holdsite.MatchedFilter(p, img.shape, noise_psd=psd)
    best = matched.detect(img, coloured, S=1, T=1e-9, normalize="none")[0]
    assert abs(best["x"] - 16) <= 2, best


def test_detect_uses_the_ordered_list():
    img = syn.render_bars((64, 64), [syn.Bar(16, 32, 0, 3, 300), syn.Bar(46, 32, 0, 3, 300)], background=10, bright=200)
    mf = holdsite.MatchedFilter(pattern_bar(9, 3), img.shape)
    sites = matched.detect(img, mf, S=4, T=0.5, D=12.0)
    xs = sorted({s["x"] for s in sites})
    assert all(abs(x - 16) <= 1 or abs(x - 46) <= 1 for x in xs)
    assert [s["rank"] for s in sites] == list(range(1, len(sites) + 1))
    for a in sites:
        for b in sites:
            if a is not b:
                assert (a["x"] - b["x"]) ** 2 + (a["y"] - b["y"]) ** 2 >= 12**2


def test_bad_matched_filter_input():
    img = np.zeros((16, 16), np.uint8)
    with pytest.raises(ValueError, match="smaller than the pattern"):
        holdsite.MatchedFilter(np.ones((20, 3)), img.shape)
    with pytest.raises(ValueError, match="all zeros"):
        holdsite.MatchedFilter(np.zeros((3, 3)), img.shape)
    with pytest.raises(ValueError, match="NaN"):
        holdsite.MatchedFilter(np.full((3, 3), np.nan), img.shape)
    mf = holdsite.MatchedFilter(np.ones((3, 3)), img.shape)
    with pytest.raises(ValueError, match="DFT shape"):
        holdsite.MatchedFilter(np.ones((3, 3)), img.shape, noise_psd=np.ones((4, 4)))
    with pytest.raises(ValueError, match="> 0"):
        holdsite.MatchedFilter(np.ones((3, 3)), img.shape, noise_psd=np.zeros(mf.dft_shape))
    with pytest.raises(ValueError, match="image_shape"):
        mf.apply(np.zeros((10, 10), np.uint8))
    with pytest.raises(ValueError, match="normalize"):
        mf.apply(img, "zscore")
    with pytest.raises(ValueError, match="NaN"):
        matched.estimate_noise_psd([np.full((4, 4), np.nan)], mf.dft_shape)


def test_ordered_peaks_binding_matches_reference():
    rng = np.random.default_rng(3)
    vals = rng.integers(0, 50, (12, 15)).astype(np.int32)
    got = holdsite.ordered_peaks(vals, 6, 10, 3.0)
    want = ref.ordered_peaks(vals, np.arange(15), np.arange(12), 6, 10, 3.0)
    assert [tuple(g) for g in got] == want
