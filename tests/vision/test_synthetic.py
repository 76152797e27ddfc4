"""holdsite.synthetic.render_bars against the direct computation it replaced: every point sample of
every pixel tested against every bar. The same image, bit for bit."""

import math

import numpy as np
import pytest

from holdsite import synthetic as syn


def _reference(shape, bars, *, background=20.0, bright=220.0, c_w=None, supersample=8, noise=0.0, seed=0):
    rows, cols = shape
    off = (np.arange(supersample) + 0.5) / supersample - 0.5
    X, Y = np.meshgrid((np.arange(cols)[:, None] + off[None, :]).reshape(-1), (np.arange(rows)[:, None] + off[None, :]).reshape(-1))
    top = np.full(X.shape, -np.inf)
    value = np.full(X.shape, float(background))
    pile_top = max((b.height for b in bars), default=0.0)
    for b in sorted(bars, key=lambda b: b.height):
        t = math.radians(b.angle_deg)
        ex, ey = math.cos(t), math.sin(t)
        dx, dy = X - b.x, Y - b.y
        across = dx * ex + dy * ey
        along = -dx * ey + dy * ex
        inside = (np.abs(across) <= b.width / 2) & (np.abs(along) <= b.length / 2) & (b.height >= top)
        value[inside] = bright * b.reflectance * (1.0 if c_w is None else math.exp(-3.0 * (pile_top - b.height) / c_w))
        top[inside] = b.height
    img = value.reshape(rows, supersample, cols, supersample).mean(axis=(1, 3))
    if noise > 0:
        img = img + np.random.default_rng(seed).normal(0.0, noise, img.shape)
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


@pytest.mark.parametrize("angle", [0.0, 0.5, 17.3, 45.0, 90.0, 133.7, 179.5])
@pytest.mark.parametrize("width", [5.0, 7.0, 8.0, 11.0])
def test_a_bar_across_the_image(angle, width):
    bars = [syn.Bar(63, 63, angle, width)]
    np.testing.assert_array_equal(syn.render_bars((128, 128), bars), _reference((128, 128), bars))


@pytest.mark.parametrize("seed", range(6))
def test_piles_with_shading_noise_and_edges_on_sample_points(seed):
    # Integer and half-integer centres and widths put bar edges exactly on sample points.
    rng = np.random.default_rng(seed)
    bars = [syn.Bar(float(rng.integers(0, 96)) / 2, float(rng.integers(0, 80)) / 2, float(rng.choice([0.0, 90.0, rng.uniform(0, 180)])),
                    float(rng.integers(6, 20)) / 2, float(rng.choice([math.inf, rng.integers(8, 60)])), height=float(rng.integers(0, 4)),
                    reflectance=float(rng.uniform(0.5, 1.0))) for _ in range(10)]
    kw = dict(c_w=3.0 if seed % 2 else None, supersample=int(rng.choice([1, 2, 4, 8])), noise=5.0 * (seed % 3), seed=seed)
    np.testing.assert_array_equal(syn.render_bars((40, 48), bars, **kw), _reference((40, 48), bars, **kw))
    pile = syn.random_pile((64, 64), n=8, seed=seed)
    np.testing.assert_array_equal(syn.render_bars((64, 64), pile, c_w=3.0), _reference((64, 64), pile, c_w=3.0))


def test_no_bars_is_the_floor():
    np.testing.assert_array_equal(syn.render_bars((8, 9), []), np.full((8, 9), 20, np.uint8))
