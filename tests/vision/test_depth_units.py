"""Depth in physical units (issue 14, item 3): a 16-bit depth image is read in mm
([detector] depth_mm_per_count, or the PNG's own text chunk), so T and the magnitudes are mm
there and gray levels on 8-bit images: one setting means the same on both."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

import holdsite
from holdsite import reference as ref

FLAT = 30000


def flat_depth(noise_share=0.0006, seed=0, shape=(96, 96)):
    """A flat depth image with Gaussian noise of `noise_share` of the 16-bit range (0.06 %: 39 counts)."""
    rng = np.random.default_rng(seed)
    img = FLAT + rng.normal(0, noise_share * 65535, shape)
    return np.clip(np.round(img), 1, 65535).astype(np.uint16)


def bar_depth(height_mm, mm_per_count, x=49, shape=(96, 96)):
    """A bar of width Lp = 7 px standing `height_mm` above a flat floor, in counts of `mm_per_count`."""
    img = np.full(shape, FLAT, np.uint16)
    img[:, x - 3:x + 4] += np.uint16(round(height_mm / mm_per_count))
    return img


def test_flat_noisy_depth_is_an_empty_bin():
    img = flat_depth()
    assert holdsite.detect(img) == []  # default 0.1 mm a count: noise of 3.9 mm, responses far below T = 10 mm
    # As before the depth had a unit (T = 10 counts): the same image gave holdsites.
    assert len(holdsite.detect(img, holdsite.DetectorConfig(depth_mm_per_count=1.0))) > 0


@pytest.mark.parametrize("mm_per_count", [0.05, 0.1, 0.5])
def test_magnitude_is_in_mm_whatever_the_scale(mm_per_count):
    img = bar_depth(12.0, mm_per_count)
    sites = holdsite.detect(img, holdsite.DetectorConfig(depth_mm_per_count=mm_per_count))
    assert sites and sites[0].x == 49 and sites[0].angle_deg == pytest.approx(0.0, abs=1.0)
    assert sites[0].magnitude == pytest.approx(12.0, rel=1e-6)


def test_one_threshold_means_the_same_on_8_bit_and_depth():
    cfg = holdsite.DetectorConfig(T=10.0, depth_mm_per_count=0.2)
    for height, found in ((12.0, True), (8.0, False)):
        gray = np.full((96, 96), 60, np.uint8)
        gray[:, 46:53] += np.uint8(height)
        depth = bar_depth(height, 0.2)
        g, d = holdsite.detect(gray, cfg), holdsite.detect(depth, cfg)
        assert bool(g) == bool(d) == found, height
        if found:
            assert g[0].magnitude == pytest.approx(d[0].magnitude) == pytest.approx(height)


@pytest.mark.parametrize("seed", [1, 2])
def test_depth_detection_matches_the_numpy_reference(seed):
    rng = np.random.default_rng(seed)
    img = flat_depth(0.0006, seed)
    for _ in range(4):  # a few raised bars, 5..40 mm, at 0.1 mm a count
        x, y = rng.integers(20, 76, 2)
        img[y - 12:y + 12, x - 3:x + 4] += np.uint16(rng.integers(50, 400))
    for scale, T in ((0.1, 10.0), (0.05, 3.0)):
        got = holdsite.detect(img, holdsite.DetectorConfig(T=T, depth_mm_per_count=scale))
        want = ref.detect(img, T=T, depth_mm_per_count=scale)
        assert [(h.x, h.y, h.rank) for h in got] == [(w["x"], w["y"], w["rank"]) for w in want]
        for h, w in zip(got, want):
            assert h.magnitude == pytest.approx(w["magnitude"], rel=1e-9)
            # R45 and R135 are Q16 fixed point in the core: the angle agrees to far below a degree.
            assert abs((h.angle_deg - w["angle_deg"] + 90.0) % 180.0 - 90.0) < 1e-3
        # The magnitudes are mm: the NumPy mean-difference of the bands, times the scale.
        if got:
            h = got[0]
            W, Lm, Lp = 9, 4, 7
            r0 = ref.pj_numerator_direct(img, h.x, h.y, W, Lm, Lp, 0) / (2 * W * Lm * Lp) * scale
            r90 = ref.pj_numerator_direct(img, h.x, h.y, W, Lm, Lp, 90) / (2 * W * Lm * Lp) * scale
            assert h.magnitude == pytest.approx(max(r0, 0) + max(r90, 0), rel=1e-9)


def test_png_states_its_depth_scale(tmp_path):
    path = tmp_path / "d.png"
    img = bar_depth(6.0, 0.01)  # 600 counts: 6 mm at 0.01 mm a count
    holdsite.write_image(path, img, depth_mm_per_count=0.01)
    assert holdsite.imageio.read_depth_scale(path) == 0.01
    np.testing.assert_array_equal(holdsite.read_image(path), img)  # the chunk leaves the pixels alone

    def detect(*extra):
        p = subprocess.run([sys.executable, "-m", "holdsite", "detect", str(path), "--json", *extra],
                           capture_output=True, text=True, timeout=60)
        assert p.returncode == 0, p.stderr
        return json.loads(p.stdout)

    out = detect()
    assert out["empty"] and out["units"] == "mm" and str(path) in out["depth_scale_from"]  # 6 mm < T = 10 mm
    out = detect("--depth-mm-per-count", "0.1")  # read as 60 mm
    assert not out["empty"] and out["holdsites"][0]["magnitude"] == pytest.approx(60.0)
    plain = tmp_path / "plain.png"
    holdsite.write_image(plain, img)
    assert holdsite.imageio.read_depth_scale(plain) is None


def test_bad_depth_scales_are_refused(tmp_path):
    with pytest.raises(ValueError, match=r"depth_mm_per_count = 0.0: out of range"):
        holdsite.DetectorConfig(depth_mm_per_count=0.0)
    path = tmp_path / "d.png"
    with pytest.raises(ValueError, match="16-bit PNG"):
        holdsite.write_image(path, np.zeros((8, 8), np.uint8), depth_mm_per_count=0.1)
    holdsite.write_image(path, bar_depth(6.0, 0.1))
    holdsite.imageio._add_png_text(str(path), holdsite.imageio.DEPTH_SCALE_KEY, "lots")
    p = subprocess.run([sys.executable, "-m", "holdsite", "detect", str(path)], capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and str(path) in p.stderr and "'lots'" in p.stderr and "(0, 10]" in p.stderr, p.stderr
