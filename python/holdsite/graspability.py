"""A published peer of the PJ filter: the graspability evaluation of Domae et al., "Fast
graspability evaluation on single depth maps for bin picking with general grippers" (ICRA 2014),
written here from its description in issue 18 (no code of it was copied), as an external vision
node on the depth camera (docs/external.md, "A published peer: graspability").

The method, on one depth frame:

1. **The hand as two binary masks per angle** θ = 0°, 22.5°, …, 157.5° (the jaws' closing
   direction in the image, from +x towards +y): the *contact* mask is the rectangle between the
   open fingers, ``opening`` long along the closing direction and ``finger_width`` across it; the
   *collision* mask is the two finger footprints beside it, each ``finger_thickness`` long and
   ``finger_width`` across, their inner faces at ± opening / 2. Sizes come from the hand model
   (``_core.part_models()["hands"][hand]``: the `pj` hand's 30 mm opening, 8 mm thick and 16 mm
   wide fingers) at ``mm_per_px``. The rule that makes them binary: a pixel belongs to a mask
   when its centre lies inside the rectangle (edges included for contact; the collision
   rectangles are half-open, so that no pixel is in both).
2. **Depth levels** (on the heights smoothed by a Gaussian of ``presmooth_px``, 1 px: beyond the
   paper, against the sensor's noise; ``presmooth``) every ``level_step_mm`` (5 mm) from the top
   of the pile (the highest pixel) downwards, while the fingertips ``insertion_mm`` below the
   level stay ``clearance_mm`` (the controller's ``[arm] floor_clearance``, 4 mm) above the floor
   (the lowest pixel), and that deepest level, floor + clearance + insertion, last: the level of
   a part lying alone on the floor, where the controller's descent ends.
3. At each level, the **contact map** (pixels at or above L) and the **collision map** (pixels
   above L − insertion); beyond the frame's edge counts as collision (the bin's walls rise
   there) and as no contact.
4. **Graspability** = (contact map ∗ contact mask) × (1 − collision map ∗ collision mask), each
   convolution normalised to [0, 1] by its mask's pixel count (the share of the region that is
   part, the share of the fingers' footprint that would hit something), then smoothed with a
   Gaussian of ``sigma_px`` pixels (2.5 px, 7 mm, tuned; radius ⌈3σ⌉, zero beyond the frame).
5. **Holdsites**: the best value over levels and angles at each pixel; greedily the highest
   pixel, then the highest at least ``D_px`` from every one taken, while the score is at least
   ``min_score``, at most ``max_sites``: ``[(x, y, angle_deg, score)]``, strongest first. None
   above ``min_score`` (or no level: a pile lower than the insertion depth) says the bin is empty.

Heights are h = 65535 − d counts of ``mm_per_count`` (the controller's reading of a depth frame,
src/vision/depth.cpp); a no-data pixel (d = 0) takes the lowest valid height around it (a
shadow or a steep flank lies beside the lower surface), repeatedly, and the floor's height if
none is near. The default scale is the sim's camera: its field is the bin floor, 360 mm across
the frame (2.81 mm a pixel at 128²), 0.1 mm a count (docs/sim.md).

Rules 3-4 run in C++ (holdsite/vision/graspability.hpp: each mask row a run summed over the
binary map's row prefix sums), their NumPy twin by FFT convolutions beside it
(graspability_maps_numpy); ``python -m holdsite.graspability FRAME.npy`` times both on a saved
frame. tests/vision/test_graspability.py checks every stage against a direct computation by
loops, and the two against each other.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

import numpy as np

ANGLES_DEG = tuple(22.5 * k for k in range(8))
SIM_FIELD_MM = 360.0  # the sim's bin camera sees the bin floor, 0.36 m across (docs/sim.md)
SIM_MM_PER_COUNT = 0.1  # the sim's camera.depth_mm_per_count default


@dataclass(frozen=True)
class Params:
    """The method's parameters (module docstring). insertion_mm and sigma_px were tuned on the
    seeds 4000-4003 (docs/external.md, "A published peer: graspability"); the others are stated
    by the method (the 5 mm step), the hand or the controller (the clearance), or chosen once."""

    hand: str = "pj"
    mm_per_px: float | None = None      # None: the sim's camera, SIM_FIELD_MM / the frame's width
    mm_per_count: float = SIM_MM_PER_COUNT
    level_step_mm: float = 5.0
    insertion_mm: float = 4.0
    clearance_mm: float = 4.0           # the fingertips' least height over the floor ([arm] floor_clearance)
    presmooth_px: float = 1.0
    sigma_px: float = 2.5
    D_px: float = 8.0
    min_score: float = 0.2
    max_sites: int = 10

    def check(self) -> "Params":
        """Self, or ValueError naming the parameter that is out of range."""
        if not (isinstance(self.clearance_mm, (int, float)) and 0 <= self.clearance_mm <= 50):
            raise ValueError(f"graspability: clearance_mm must be in [0, 50], got {self.clearance_mm!r}")
        positive = ("mm_per_count", "level_step_mm", "insertion_mm", "D_px")
        for k in positive:
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"graspability: {k} must be a finite number > 0, got {v!r}")
        if self.mm_per_px is not None and not (math.isfinite(self.mm_per_px) and self.mm_per_px > 0):
            raise ValueError(f"graspability: mm_per_px must be > 0 (or None: the sim's camera), got {self.mm_per_px!r}")
        for k in ("sigma_px", "presmooth_px"):
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and 0 <= v <= 10):
                raise ValueError(f"graspability: {k} must be in [0, 10] pixels (0: no smoothing), got {v!r}")
        if not (0 <= self.min_score <= 1):
            raise ValueError(f"graspability: min_score must be in [0, 1], got {self.min_score!r}")
        if not (isinstance(self.max_sites, int) and 1 <= self.max_sites <= 1000):
            raise ValueError(f"graspability: max_sites must be an integer in 1..1000, got {self.max_sites!r}")
        hand_geometry(self.hand)
        return self


def params(**kw) -> Params:
    """Params with ``kw`` replacing the defaults; ValueError names an unknown or bad one."""
    names = {f.name for f in fields(Params)}
    bad = sorted(set(kw) - names)
    if bad:
        raise ValueError(f"graspability: unknown parameter(s) {', '.join(bad)}; expected some of {', '.join(sorted(names))}")
    return replace(Params(), **kw).check()


def hand_geometry(hand: str) -> dict:
    """The hand model's opening and fingers, mm: what the masks are sized from."""
    from . import _core

    hands = _core.part_models()["hands"]
    if hand not in hands or hands[hand]["kind"] != "jaws":
        jaws = [n for n, h in hands.items() if h["kind"] == "jaws"]
        raise ValueError(f"graspability: hand {hand!r}: expected a parallel-jaw hand, one of {', '.join(jaws)}")
    h = hands[hand]
    return {"opening": h["open_width"] * 1e3, "finger_thickness": h["finger_thickness"] * 1e3,
            "finger_width": h["finger_width"] * 1e3}


def hand_masks(angle_deg: float, opening_px: float, thickness_px: float, width_px: float) -> tuple[np.ndarray, np.ndarray]:
    """The contact and collision masks at ``angle_deg`` (module docstring, rule 1): two boolean
    (2r+1, 2r+1) arrays centred on the hand's axis, r the smallest radius that holds both."""
    half_open, half_w = opening_px / 2, width_px / 2
    r = int(math.ceil(math.hypot(half_open + thickness_px, half_w)))
    off = np.arange(-r, r + 1, dtype=float)
    dx, dy = off[None, :], off[:, None]  # columns are x, rows are y
    c, s = math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))
    a = np.abs(dx * c + dy * s)   # along the closing direction
    b = np.abs(-dx * s + dy * c)  # across it
    # Rounding: a centre 1e-9 px off an edge is on it (the 0° and 90° masks are exact rectangles).
    eps = 1e-9
    across = b <= half_w + eps
    contact = across & (a <= half_open + eps)
    collision = across & (a > half_open + eps) & (a <= half_open + thickness_px + eps)
    return contact, collision


def heights_mm(depth: np.ndarray, mm_per_count: float) -> np.ndarray:
    """A depth frame (uint16 distance counts, 0 = no data) as heights in mm, h = (65535 − d) ·
    mm_per_count, no-data pixels filled from the lowest valid height beside them (repeatedly; the
    floor's height where none is near). ValueError for an image that is not such a frame."""
    depth = np.asarray(depth)
    if depth.ndim != 2 or depth.dtype != np.uint16:
        raise ValueError(f"graspability reads a depth frame: a 2-D uint16 array of distance counts (the depth camera, "
                         f"--camera depth), got a {depth.ndim}-D {depth.dtype} array")
    valid = depth > 0
    if valid.sum() < depth.size / 2:
        raise ValueError(f"graspability: {depth.size - int(valid.sum())} of {depth.size} pixels have no depth "
                         "(more than half: not a usable frame)")
    h = (65535.0 - depth.astype(np.float64)) * mm_per_count
    floor = float(h[valid].min())
    h[~valid] = np.inf
    for _ in range(4):  # a no-data run is a pixel or two wide here (docs/sim.md, "Depth camera")
        missing = ~np.isfinite(h)
        if not missing.any():
            break
        p = np.pad(h, 1, constant_values=np.inf)
        low = np.minimum.reduce([p[1 + dy:p.shape[0] - 1 + dy, 1 + dx:p.shape[1] - 1 + dx]
                                 for dy in (-1, 0, 1) for dx in (-1, 0, 1)])
        h[missing] = low[missing]
    h[~np.isfinite(h)] = floor
    return h


def presmooth(h: np.ndarray, sigma: float) -> np.ndarray:
    """The heights smoothed by a sampled Gaussian of ``sigma`` pixels (gaussian_kernel), the edge
    pixels repeated beyond the frame; sigma 0: ``h``. Beyond the paper: the sensor's noise (1.45 mm
    at the floor, docs/sim.md) is a tenth of a rod's height, and the deepest level's collision
    threshold lies just above the floor, so that unsmoothed, noise on the floor beside a part
    reads as collision at random; sigma 1 px brings it to 0.4 mm."""
    if sigma <= 0:
        return h
    k1 = gaussian_kernel(sigma)
    k1 = k1.sum(axis=0)  # the separable 1-D kernel
    r = k1.size // 2
    H, W = h.shape
    p = np.pad(h, r, mode="edge")
    rows = sum(w * p[:, i:i + W] for i, w in enumerate(k1))
    return sum(w * rows[i:i + H, :] for i, w in enumerate(k1))


def levels_mm(h: np.ndarray, step_mm: float, insertion_mm: float, clearance_mm: float) -> list[float]:
    """The depth levels (rule 2): from the highest pixel down every ``step_mm`` while the
    fingertips, ``insertion_mm`` below the level, stay ``clearance_mm`` above the lowest pixel,
    then that deepest level itself (where the controller's descent ends on a bare floor), unless
    the pile is lower than it."""
    top, floor = float(h.max()), float(h.min())
    deepest = floor + clearance_mm + insertion_mm
    out, k = [], 0
    while top - k * step_mm >= deepest:
        out.append(top - k * step_mm)
        k += 1
    if out and out[-1] - deepest > 1e-9:
        out.append(deepest)
    return out


def fast_len(n: int) -> int:
    """The smallest 2^a 3^b 5^c >= n: an FFT length pocketfft does quickly (164 = 4 * 41 is slow)."""
    m = n
    while True:
        k = m
        for f in (2, 3, 5):
            while k % f == 0:
                k //= f
        if k == 1:
            return m
        m += 1


def gaussian_kernel(sigma: float) -> np.ndarray:
    """The sampled 2-D Gaussian of ``sigma`` pixels, radius ceil(3 sigma), weights summing to 1."""
    r = int(math.ceil(3 * sigma))
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    k /= k.sum()
    return np.outer(k, k)


def _masks_and_levels(h: np.ndarray, p: Params, mm_per_px: float):
    g = hand_geometry(p.hand)
    masks = [hand_masks(a, g["opening"] / mm_per_px, g["finger_thickness"] / mm_per_px, g["finger_width"] / mm_per_px)
             for a in ANGLES_DEG]
    return masks, levels_mm(h, p.level_step_mm, p.insertion_mm, p.clearance_mm)


def graspability_maps(h: np.ndarray, p: Params, mm_per_px: float) -> tuple[np.ndarray, list[float]]:
    """The smoothed graspability (rules 3-4) as a (levels, angles, H, W) float32 array, and the
    levels in mm: the C++ loop (holdsite/vision/graspability.hpp, by the masks' row runs over
    prefix sums), whose twin is graspability_maps_numpy."""
    from . import _core

    masks, levels = _masks_and_levels(h, p, mm_per_px)
    kernel = gaussian_kernel(p.sigma_px).sum(axis=0) if p.sigma_px > 0 else np.ones(1)
    G = _core.graspability_maps(np.ascontiguousarray(h, np.float64), np.asarray(levels, np.float64), float(p.insertion_mm),
                                np.stack([c for c, _ in masks]).astype(np.uint8), np.stack([t for _, t in masks]).astype(np.uint8),
                                kernel)
    return G, levels


def graspability_maps_numpy(h: np.ndarray, p: Params, mm_per_px: float) -> tuple[np.ndarray, list[float]]:
    """graspability_maps by FFT convolutions in NumPy, the C++ loop's twin. Every convolution is
    linear (the transforms are long enough not to wrap round) and in float32: the shares are sums
    of at most a few hundred pixels, exact to 1e-5."""
    masks, levels = _masks_and_levels(h, p, mm_per_px)
    r = masks[0][0].shape[0] // 2  # one radius at every angle (hand_masks: the rectangles' corner)
    H, W = h.shape
    A = len(ANGLES_DEG)
    if not levels:
        return np.zeros((0, A, H, W), np.float32), levels
    # The frame padded by r (the pad: no part, and collision, rule 3), and transforms of at least
    # the padded frame plus a mask: a mask centred on a frame pixel sums the pad beyond the edge.
    shape = (fast_len(H + 4 * r), fast_len(W + 4 * r))
    lv = np.asarray(levels, np.float64)[:, None, None]
    contact = np.pad((h[None] >= lv).astype(np.float32), ((0, 0), (r, r), (r, r)), constant_values=0.0)
    collide = np.pad((h[None] > lv - p.insertion_mm).astype(np.float32), ((0, 0), (r, r), (r, r)), constant_values=1.0)
    cf = np.fft.rfft2(contact, s=shape)[:, None]   # (L, 1, ...)
    tf = np.fft.rfft2(collide, s=shape)[:, None]
    mc = np.fft.rfft2(np.stack([c for c, _ in masks]).astype(np.float32), s=shape)[None]  # (1, A, ...)
    mt = np.fft.rfft2(np.stack([t for _, t in masks]).astype(np.float32), s=shape)[None]
    n_c = np.array([c.sum() for c, _ in masks], np.float32)[None, :, None, None]
    n_t = np.array([t.sum() for _, t in masks], np.float32)[None, :, None, None]
    # Full-convolution index of frame pixel y: y + r (the pad) + r (the mask's centre).
    sl = (Ellipsis, slice(2 * r, 2 * r + H), slice(2 * r, 2 * r + W))
    c_share = np.fft.irfft2(cf * mc, s=shape)[sl] / n_c
    t_share = np.fft.irfft2(tf * mt, s=shape)[sl] / n_t
    # Round-off leaves +-1e-6 where a share is exactly 0 or 1.
    G = np.clip(c_share, 0, 1) * (1 - np.clip(t_share, 0, 1))
    return gaussian_smooth(G, p.sigma_px), levels


def gaussian_smooth(G: np.ndarray, sigma: float) -> np.ndarray:
    """``G`` (..., H, W) smoothed over its last two axes by gaussian_kernel(sigma), zero beyond
    the frame (a hand centred there would stand on the walls: no graspability); sigma 0: ``G``."""
    if sigma <= 0:
        return G
    k = gaussian_kernel(sigma)
    rg = k.shape[0] // 2
    H, W = G.shape[-2:]
    shape = (fast_len(H + 2 * rg), fast_len(W + 2 * rg))
    out = np.fft.irfft2(np.fft.rfft2(G, s=shape) * np.fft.rfft2(k.astype(G.dtype), s=shape), s=shape)
    return out[..., rg:rg + H, rg:rg + W]


def peaks(G: np.ndarray, D_px: float, min_score: float, max_sites: int) -> list[tuple[float, float, float, float]]:
    """Rule 5 on a (levels, angles, H, W) graspability: the holdsites, strongest first."""
    if G.shape[0] == 0:
        return []
    L, A, H, W = G.shape
    # The best over levels and angles, plane by plane (an argmax along the first axis of a
    # (L·A, H, W) array walks it with a stride of H·W: ten times slower); ties keep the first.
    best = G[0, 0].copy()
    which = np.zeros((H, W), np.intp)
    for k in range(1, L * A):
        plane = G[k // A, k % A]
        better = plane > best
        best[better] = plane[better]
        which[better] = k
    angle = np.asarray(ANGLES_DEG)[which % A]
    yy, xx = np.mgrid[0:H, 0:W]
    score = best.copy()
    out = []
    while len(out) < max_sites:
        k = int(np.argmax(score))
        y, x = divmod(k, W)
        s = float(score[y, x])
        if not (s >= min_score) or s <= 0:
            break
        out.append((float(x), float(y), float(angle[y, x]), s))
        score[(xx - x) ** 2 + (yy - y) ** 2 < D_px ** 2] = -np.inf  # what is left is at least D away
    return out


def evaluate(depth: np.ndarray, p: Params | None = None) -> dict:
    """Every stage's result on one depth frame: heights (mm), levels, the smoothed graspability
    (levels, angles, H, W), the scale and the holdsites."""
    p = (p or Params()).check()
    h = presmooth(heights_mm(depth, p.mm_per_count), p.presmooth_px)
    mm_per_px = p.mm_per_px or SIM_FIELD_MM / h.shape[1]
    G, levels = graspability_maps(h, p, mm_per_px)
    return {"heights": h, "levels": levels, "G": G, "mm_per_px": mm_per_px,
            "sites": peaks(G, p.D_px, p.min_score, p.max_sites)}


def detect(image: np.ndarray, **kw) -> list[tuple[float, float, float, float]]:
    """The node function (holdsite.vision_node): a depth frame → [(x, y, angle_deg, score)],
    with the tuned defaults (Params) unless ``kw`` names others."""
    return evaluate(image, params(**kw) if kw else None)["sites"]


NODE = "holdsite.graspability:detect"  # what `holdsite campaign --methods graspability` runs


def main(argv=None) -> int:
    """``python -m holdsite.graspability FRAME.npy [--repeat N]``: the holdsites of a saved depth
    frame (a uint16 .npy), and the time per frame."""
    import argparse
    import time

    ap = argparse.ArgumentParser(description=main.__doc__.splitlines()[0])
    ap.add_argument("frame", help="a depth frame saved with numpy.save (uint16 counts, 0 = no data)")
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args(argv)
    depth = np.load(a.frame)
    t = []
    for _ in range(max(1, a.repeat)):
        t0 = time.perf_counter()
        sites = detect(depth)
        t.append(time.perf_counter() - t0)
    p = Params()
    h = presmooth(heights_mm(depth, p.mm_per_count), p.presmooth_px)
    tn = []
    for _ in range(max(1, a.repeat)):
        t0 = time.perf_counter()
        graspability_maps_numpy(h, p, SIM_FIELD_MM / h.shape[1])
        tn.append(time.perf_counter() - t0)
    for s in sites:
        print(f"x {s[0]:6.1f}  y {s[1]:6.1f}  angle {s[2]:6.1f}  score {s[3]:.3f}")
    print(f"detect: {min(t) * 1e3:.1f} ms a frame (best of {len(t)}), median {sorted(t)[len(t) // 2] * 1e3:.1f} ms; "
          f"the NumPy twin's maps alone: {min(tn) * 1e3:.1f} ms, median {sorted(tn)[len(tn) // 2] * 1e3:.1f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
