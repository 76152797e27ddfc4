"""Synthetic test images: bright bars (the simplest holdsite) and piles of bars shaded by depth.

Rendered by supersampling (anti-aliased), with the paper's shading by depth below the top of the
pile, I = I0 · exp(−3 d / c_w) (NOTES.md, Eq. 12). Used by the accuracy tests, the angle
experiments and the example image; the physical cell (holdsite.sim) renders real parts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Bar:
    """A flat-topped bar. ``angle_deg`` is the closing direction of jaws gripping it (across the bar)."""

    x: float
    y: float
    angle_deg: float
    width: float
    length: float = math.inf
    height: float = 0.0      # top surface height above the floor (higher = nearer the camera)
    reflectance: float = 1.0


def render_bars(shape, bars, *, background=20.0, bright=220.0, c_w=None, supersample=8, noise=0.0, seed=0):
    """uint8 image of ``bars`` over a dark floor; the highest bar at each point is the one seen.

    Brightness of a bar: bright · reflectance · exp(−3 d / c_w), d = (top of pile − bar height).
    ``c_w=None`` disables depth shading. Pixel centres are at integer coordinates.

    Each pixel is the mean of ``supersample``² point samples. Bars are painted lowest first, so a
    sample shows the last bar that covers it. A pixel whose samples all lie inside a bar (or all
    outside) is decided from its centre with a margin; only the pixels a bar's edge crosses are
    sampled point by point, with the arithmetic of sampling every point (the same image, bit for
    bit: tests/vision/test_synthetic.py), in a fifth of the time for a bar across a 128² image.
    """
    rows, cols = shape
    ss = supersample
    off = (np.arange(ss) + 0.5) / ss - 0.5
    value = np.full((rows, ss, cols, ss), float(background))
    blocks = value.transpose(0, 2, 1, 3)  # [row, col, sub-row, sub-col], a view
    py, px = np.mgrid[0:rows, 0:cols]
    pile_top = max((b.height for b in bars), default=0.0)
    for b in sorted(bars, key=lambda b: b.height):
        t = math.radians(b.angle_deg)
        ex, ey = math.cos(t), math.sin(t)   # across the bar
        hw, hl = b.width / 2, b.length / 2
        dx, dy = px - b.x, py - b.y
        across = np.abs(dx * ex + dy * ey)
        along = np.abs(-dx * ey + dy * ex)
        # How far a pixel's samples reach from its centre across or along the bar, and a margin
        # far above the rounding of a few operations on values of a few hundred.
        r = float(off[-1]) * (abs(ex) + abs(ey)) + 1e-9
        full = (across + r < hw) & (along + r < hl)
        edge = ~full & (across - r <= hw) & (along - r <= hl)
        shade = 1.0 if c_w is None else math.exp(-3.0 * (pile_top - b.height) / c_w)
        v = bright * b.reflectance * shade
        blocks[full] = v
        er, ec = np.nonzero(edge)
        if er.size:
            sx = ec[:, None, None] + off[None, None, :]
            sy = er[:, None, None] + off[None, :, None]
            sdx, sdy = sx - b.x, sy - b.y
            inside = (np.abs(sdx * ex + sdy * ey) <= hw) & (np.abs(-sdx * ey + sdy * ex) <= hl)
            cells = blocks[er, ec]
            cells[inside] = v
            blocks[er, ec] = cells
    img = value.mean(axis=(1, 3))
    if noise > 0:
        img = img + np.random.default_rng(seed).normal(0.0, noise, img.shape)
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


def bar_image(angle_deg, *, size=64, width=7.0, background=20.0, bright=220.0, supersample=8):
    """One infinite bright bar of ``width`` through the image centre ((size−1)/2 rounded down)."""
    c = (size - 1) // 2
    return render_bars((size, size), [Bar(c, c, angle_deg, width)], background=background, bright=bright,
                       supersample=supersample)


def random_pile(shape=(128, 128), n=12, *, width=7.0, length=40.0, c_w=3.0, seed=0, margin=12):
    """``n`` bars at random positions, angles and heights (one per layer): a crude pile."""
    rng = np.random.default_rng(seed)
    rows, cols = shape
    bars = [Bar(float(rng.uniform(margin, cols - margin)), float(rng.uniform(margin, rows - margin)),
                float(rng.uniform(0, 180)), width, length, height=float(k), reflectance=float(rng.uniform(0.8, 1.0)))
            for k in range(n)]
    return bars
