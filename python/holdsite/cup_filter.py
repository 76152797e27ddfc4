"""The vacuum cup's holdsite filter: its NumPy reference (the C++ one, include/holdsite/vision/
cup_filter.hpp, ``_core.cup_filter``, is checked against it) and its design from the cup and part
models (``holdsite design-filter --hand vacuum``), and the twin of the controller's cup proposer
(``cup_propose``; [detector] method = "cup", which follows [arm] hand = "vacuum").

A cup holds where the surface under its whole lip is one flat, unbroken patch: a small hole or an
edge under one side of the lip lets the air in (the paper's Fig. 14(a)). A linear filter averages
such a hole away; this one is nonlinear. At each pixel it looks at the L × L square the lip covers,
split into a 3 × 3 grid of blocks (the lip's ring, eight sectors, and its centre), and

- rejects the patch when its blocks' means differ by more than ``max_spread`` grey levels (a hole,
  an edge or another part under one sector: that sector is darker or brighter than the rest), or
  when its grey variance exceeds ``max_var`` (texture all over: no flat patch);
- scores an accepted patch by its worst (darkest) block: in the cell's image model a surface is the
  brighter the nearer the camera, so a high worst block is a patch on top of the pile, all of it.

Everything is integer: running sums (integral images) of I and I² in int64, one pass, O(1) per
pixel whatever L, as the PJ filter's sums are. The thresholds are compared in the sums' own units
(block sums against max_spread times the block's area; n·ΣI² − (ΣI)² against max_var·n²), so no
division is made and the twin is exact.
"""

from __future__ import annotations

import math

import numpy as np

REJECTED = -1  # the score of a patch that is not one flat, unbroken surface (or off the image)


def _integral(a: np.ndarray) -> np.ndarray:
    """(h+1) x (w+1) int64 running sums, a zero row and column first."""
    s = np.zeros((a.shape[0] + 1, a.shape[1] + 1), np.int64)
    s[1:, 1:] = a.astype(np.int64).cumsum(0).cumsum(1)
    return s


def _box(s: np.ndarray, y0: int, x0: int, size: int, h: int, w: int) -> np.ndarray:
    """Sums of the size × size boxes whose top-left corner is (y0 + i, x0 + j), for the h × w
    window origins (i, j)."""
    return (s[y0 + size:y0 + size + h, x0 + size:x0 + size + w] - s[y0:y0 + h, x0 + size:x0 + size + w]
            - s[y0 + size:y0 + size + h, x0:x0 + w] + s[y0:y0 + h, x0:x0 + w])


def check_sizes(lip_px: int, max_spread: int, max_var: int) -> None:
    if not (isinstance(lip_px, (int, np.integer)) and lip_px >= 3 and lip_px % 3 == 0 and (lip_px // 3) % 2 == 1):
        raise ValueError(f"lip_px = {lip_px!r}: expected 3 times an odd block side (3, 9, 15, ...), the lip's diameter in pixels")
    if not (isinstance(max_spread, (int, np.integer)) and 0 <= max_spread <= 255):
        raise ValueError(f"max_spread = {max_spread!r}: expected an integer number of grey levels in 0..255")
    if not (isinstance(max_var, (int, np.integer)) and 0 <= max_var <= 255 * 255):
        raise ValueError(f"max_var = {max_var!r}: expected an integer grey variance in 0..65025")


def cup_response(image: np.ndarray, lip_px: int, max_spread: int, max_var: int) -> np.ndarray:
    """int64 score per pixel, the L × L lip (L = ``lip_px``) centred on it: the worst block's sum
    of grey levels where the patch is flat and unbroken, REJECTED elsewhere (and where the lip
    would leave the image)."""
    img = np.asarray(image)
    if img.ndim != 2 or img.dtype != np.uint8:
        raise ValueError(f"image: expected a 2-D uint8 grey image, got {img.dtype} of shape {img.shape}")
    check_sizes(lip_px, max_spread, max_var)
    H, W = img.shape
    L, b = lip_px, lip_px // 3
    out = np.full((H, W), REJECTED, np.int64)
    h, w = H - L + 1, W - L + 1
    if h <= 0 or w <= 0:
        return out
    s1, s2 = _integral(img), _integral(img.astype(np.int64) ** 2)
    blocks = np.stack([_box(s1, by * b, bx * b, b, h, w) for by in range(3) for bx in range(3)])
    worst, best = blocks.min(0), blocks.max(0)
    n = L * L
    t1, t2 = _box(s1, 0, 0, L, h, w), _box(s2, 0, 0, L, h, w)
    flat = (best - worst <= max_spread * b * b) & (n * t2 - t1 * t1 <= max_var * n * n)
    out[L // 2:L // 2 + h, L // 2:L // 2 + w] = np.where(flat, worst, REJECTED)
    return out


# --- the proposer ([detector] method = "cup"; C++: include/holdsite/vision/cup_proposer.hpp) -------

def threshold_sum(T: float, lip_px: int) -> int:
    """cup_T (the worst block's mean grey level) in the score's units, rounded up, at least 1."""
    b = lip_px // 3
    return max(1, math.ceil(T * b * b - 1e-9))


def cup_propose(image: np.ndarray, *, lip=9, max_spread=55, max_var=518, T=41.9, S=5, candidates=16, D=10.0, stride=2,
                memory=None) -> list[dict]:
    """The cup's holdsites on ``image``, as the controller proposes them: the filter's score on the
    grid (every ``stride`` pixels from the lip's margin), the paper's ordered peak list on it
    (max(S, candidates) peaks D apart, the failure memory's inhibited cells skipped;
    reference.ordered_peaks), then per peak, strongest
    first, its region — the grid cells whose score reaches T, joined where their lip squares
    overlap (at most (lip - 1) // stride grid steps apart either way) — and the aim (cx, cy) at
    the region's centroid, or at the region's cell nearest the centroid (the first in row-major order
    of equals) when the centroid's own cell is not in it. A peak inside an earlier peak's region, or
    whose aim ``memory`` (reference.FailureMemoryRef) inhibits, is dropped. Afterwards ``memory``
    counts one image down, as the controller's does. The first S regions are proposed."""
    from collections import deque

    from .reference import ordered_peaks

    r = cup_response(image, lip, max_spread, max_var)
    h = lip // 2
    H, W = r.shape
    ys, xs = np.arange(h, H - h, stride), np.arange(h, W - h, stride)
    grid = r[np.ix_(ys, xs)]
    t = threshold_sum(T, lip)
    mask = None
    if memory is not None:
        mask = np.array([[memory.inhibited(int(x), int(y)) for x in xs] for y in ys], bool)
    peaks = ordered_peaks(np.maximum(grid, 0), xs, ys, max(S, candidates), t, D, mask)
    owner = np.zeros(grid.shape, np.int32)
    gh, gw = grid.shape
    R = (lip - 1) // stride  # grid steps within which two cells' lip squares overlap
    out = []
    for k, (m, x, y) in enumerate(peaks, 1):
        if len(out) >= S:
            break
        j, i = (y - h) // stride, (x - h) // stride
        if owner[j, i]:
            continue
        owner[j, i] = k
        cells, queue = [], deque([(j, i)])
        while queue:
            cj, ci = queue.popleft()
            cells.append((cj, ci))
            for qj in range(max(cj - R, 0), min(cj + R, gh - 1) + 1):
                for qi in range(max(ci - R, 0), min(ci + R, gw - 1) + 1):
                    if not owner[qj, qi] and grid[qj, qi] >= t:
                        owner[qj, qi] = k
                        queue.append((qj, qi))
        n = len(cells)
        mi, mj = sum(c[1] for c in cells) / n, sum(c[0] for c in cells) / n
        if owner[math.floor(mj + 0.5), math.floor(mi + 0.5)] != k:
            cj, ci = min(cells, key=lambda c: ((c[1] - mi) ** 2 + (c[0] - mj) ** 2, c[0] * gw + c[1]))
            mi, mj = float(ci), float(cj)
        cx, cy = h + stride * mi, h + stride * mj
        if memory is not None and memory.inhibited(math.floor(cx + 0.5), math.floor(cy + 0.5)):
            continue
        out.append({"x": int(x), "y": int(y), "cx": cx, "cy": cy, "magnitude": m / (lip // 3) ** 2, "rank": len(out) + 1})
    if memory is not None:
        memory.advance()
    return out


# --- design ---------------------------------------------------------------------------------------

FORMAT = "holdsite-cup-filter"
VERSION = 1
# The sensor noise (the sim's camera.noise_sigma σ, grey levels) the thresholds allow for beyond the
# rendered surface, at six standard deviations of each test's own statistic: the difference of two
# block means (b² pixels each) moves by √2·σ/b; the square's variance gains σ² (and 1/12 of
# rounding to integers) and a cross term of the surface with the noise whose deviation is
# 2σ·√(var/n), n = L² pixels: a curved top's shading makes that the larger part.
NOISE_SIGMAS = 6.0


def lip_pixels(lip_diameter: float, m_per_px: float) -> int:
    """The lip's square side: the square of the lip's area (side D·√π/2), in pixels, to the
    nearest 3 × an odd block (at least 3)."""
    side = lip_diameter * math.sqrt(math.pi) / 2 / m_per_px
    b = max(1, int(round((side / 3 - 1) / 2)) * 2 + 1)
    return 3 * b


def _blocks(patch: np.ndarray) -> np.ndarray:
    b = patch.shape[0] // 3
    return np.array([patch[i * b:(i + 1) * b, j * b:(j + 1) * b].mean() for i in range(3) for j in range(3)])


def _top_at(g: dict, lip: int, deg: float) -> np.ndarray:
    """The lip's square over the section's top, the section running at ``deg`` to the square's
    columns: design.render_pattern's profile across it (blurred, as the sim's isotropic defocus
    blurs a straight section), read at each pixel's distance from the crest. At 0° it is
    render_pattern's own patch."""
    from .design import render_pattern

    n = 4 * lip + 1
    prof = render_pattern(g, 1, n)[0]
    ys, xs = np.mgrid[0:lip, 0:lip]
    c, t = (lip - 1) / 2, math.radians(deg)
    u = (xs - c) * math.cos(t) + (ys - c) * math.sin(t)
    return np.interp(u + n // 2, np.arange(n), prof)


def design_cup(part: str, hand: str = "vacuum", *, m_per_px: float | None = None, image_size: int | None = None) -> dict:
    """The cup filter for ``part`` under the cup model ``hand``: the lip's square in pixels at the
    scale of the sim's bin floor over its camera (or ``m_per_px``), and the thresholds that the
    part's top under the lip, rendered through the sim's image model (design.render_pattern),
    passes with the sensor noise's allowance, and the peak list's threshold T on the score. A part whose top under the lip is not flat within
    the cup's compliance (a shaft narrower than the lip) is said so: ``seals`` False."""
    from . import sim
    from .design import HAND_MODELS, SECTIONS, model_geometry, render_pattern

    cup = HAND_MODELS.get(hand)
    if cup is None or cup.get("kind") != "vacuum":
        raise ValueError(f"--hand {hand!r}: not a vacuum cup; expected one of "
                         f"{', '.join(n for n, h in HAND_MODELS.items() if h.get('kind') == 'vacuum')}")
    if part not in SECTIONS:
        raise ValueError(f"--part {part!r}: unknown part; expected one of {', '.join(SECTIONS)}")
    d = sim.defaults()
    size = int(image_size or d["camera.size"])
    if m_per_px is None:
        m_per_px = sim.Cell(seed=0).bin_floor_size / size  # the bin floor is the camera's field of view
    sec = SECTIONS[part]
    g = model_geometry(part, sec["width"], m_per_px, size, hand)  # the opening is the jaws'; unused here
    lip = lip_pixels(cup["max_opening"], m_per_px)
    b = lip // 3
    # Flat within the compliance: the section's height over the lip's half-width (a round section's
    # sagitta; a flat one narrower than the lip has an edge under it).
    half = cup["max_opening"] / 2
    if sec["shape"] == "round":
        r = sec["width"] / 2
        deviation = r - math.sqrt(max(r * r - half * half, 0.0)) if half < r else math.inf
    else:
        deviation = 0.0 if sec["width"] >= cup["max_opening"] else sec["height"]
    seals = deviation <= cup["lip_compliance"]
    # The surface the filter must accept: the section's top under the lip's centre; for a part
    # that has none the lip seals on, a flat face of its material (so the thresholds are the
    # noise's, and every patch of that part with an edge or hole under the lip is rejected).
    # The square lip meets a crest at any angle: along an image axis its side blocks lie 1 block
    # off the crest, at 45° its corner blocks lie √2 blocks off it, on the darker flanks (the
    # rendered cylinder: spread 25.8 against 50.2, variance 276 against 471). The thresholds take
    # the worse, or a crest diagonal to the image is accepted only on a sparse line of cells.
    surface = g if seals else dict(g, shape="box", width=4 * cup["max_opening"])
    tops = {deg: _top_at(surface, lip, deg) for deg in (0.0, 45.0)}
    spread = max(float(np.ptp(_blocks(t))) for t in tops.values())
    var = max(float(t.var()) for t in tops.values())
    top = tops[0.0]
    sigma = float(d["camera.noise_sigma"])
    # The peak list's threshold T on the score: brighter than the surface one section height below
    # the top (a part's flank near its silhouette and the floor beside it are dark and flat too).
    below = 255.0 * g["gain"] * sec["reflectance"] * math.exp(-3.0 * sec["height"] / g["c_w"])
    T = int(math.ceil(b * b * below + NOISE_SIGMAS * sigma * b))
    return {"format": FORMAT, "version": VERSION, "part": part, "hand": hand, "mm_per_px": m_per_px * 1e3,
            "lip": lip, "block": b, "T": T,
            # [detector] cup_T: T as the worst block's mean grey level, rounded up to a tenth
            "T_gray": math.ceil(10 * T / (b * b) - 1e-9) / 10,
            "max_spread": int(math.ceil(spread + NOISE_SIGMAS * math.sqrt(2) * sigma / b)),
            "max_var": int(math.ceil(var + sigma * sigma + 1 / 12 + NOISE_SIGMAS * 2 * sigma * math.sqrt(var / (lip * lip)))),
            "rendered": {"spread": spread, "var": var, "mean": float(top.mean())},
            "deviation_mm": deviation * 1e3 if math.isfinite(deviation) else None,
            "lip_compliance_mm": cup["lip_compliance"] * 1e3, "seals": bool(seals)}
