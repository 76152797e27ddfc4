"""The vacuum cup's holdsite filter: its NumPy reference (the C++ one, include/holdsite/vision/
cup_filter.hpp, ``_core.cup_filter``, is checked against it) and its design from the cup and part
models (``holdsite design-filter --hand vacuum``). Issue 17, part 2; not yet run by the controller.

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
        m_per_px = float(d["camera.field"]) / size  # the camera's field at the floor over its pixels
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
    top = render_pattern(g if seals else dict(g, shape="box", width=4 * cup["max_opening"]), lip, lip)
    blocks = _blocks(top)
    spread, var = float(blocks.max() - blocks.min()), float(top.var())
    sigma = float(d["camera.noise_sigma"])
    # The peak list's threshold T on the score: brighter than the surface one section height below
    # the top (a part's flank near its silhouette and the floor beside it are dark and flat too).
    below = 255.0 * g["gain"] * sec["reflectance"] * math.exp(-3.0 * sec["height"] / g["c_w"])
    return {"format": FORMAT, "version": VERSION, "part": part, "hand": hand, "mm_per_px": m_per_px * 1e3,
            "lip": lip, "block": b, "T": int(math.ceil(b * b * below + NOISE_SIGMAS * sigma * b)),
            "max_spread": int(math.ceil(spread + NOISE_SIGMAS * math.sqrt(2) * sigma / b)),
            "max_var": int(math.ceil(var + sigma * sigma + 1 / 12 + NOISE_SIGMAS * 2 * sigma * math.sqrt(var / (lip * lip)))),
            "rendered": {"spread": spread, "var": var, "mean": float(top.mean())},
            "deviation_mm": deviation * 1e3 if math.isfinite(deviation) else None,
            "lip_compliance_mm": cup["lip_compliance"] * 1e3, "seals": bool(seals)}
