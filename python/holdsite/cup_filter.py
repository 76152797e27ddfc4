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


# The top line (docs/vision.md, "Where the cup is aimed"). Directions in steps of 180°/32, as
# integer unit vectors of 1024; a sample along the line is a block's sum (b × b pixels) centred on
# it; an edge is where a block falls below DROP_NUM/DROP_DEN of the block two pixels back (a rise
# by the inverse: something above the part); an edge is the part's end unless the line comes back
# brighter than the part within LOOK pixels (then it runs under another part).
DIRECTIONS = 32
DROP_NUM, DROP_DEN = 7, 10
LENGTH_SLACK = 4  # pixels a top seen whole may fall short of the part's length (its tilt, the edges' blur)


def direction_table() -> list[tuple[int, int]]:
    return [(math.floor(1024 * math.cos(k * math.pi / DIRECTIONS) + 0.5), math.floor(1024 * math.sin(k * math.pi / DIRECTIONS) + 0.5))
            for k in range(DIRECTIONS)]


def tilt_limits(lip: int, max_slope: float) -> tuple[int, int]:
    """The largest ratio (of 1024) between the lip's opposite column (row) sums, 2b apart, and its
    opposite corner blocks, 2b√2 apart, for a surface whose brightness changes by ``max_slope``
    (natural log) a pixel: the image model's exp(−3 d / c_w) on a surface tilted as far as the cup
    seals on."""
    b = lip // 3
    return (math.floor(1024 * math.exp(2 * b * max_slope) + 0.5), math.floor(1024 * math.exp(2 * math.sqrt(2) * b * max_slope) + 0.5))


def _walk(s1, X, Y, c, sn, b, tmax, look):
    """Along (c, sn) from (X, Y) (1/1024 px), blocks of b × b pixels one pixel apart: where the top
    ends, in half pixels from (X, Y) (the edge lies half a pixel before the first block that fell
    below DROP_NUM/DROP_DEN of the block two pixels back, or rose above its inverse), whether it
    is clean (nothing brighter than the top within ``look`` pixels past a drop: the part's end,
    not its top running under a higher part), and the blocks it cost. (None, False, n) when the
    image's border or tmax comes first."""
    H, W = s1.shape[0] - 1, s1.shape[1] - 1
    h = b // 2

    def block(t):
        px, py = (X + t * c + 512) >> 10, (Y + t * sn + 512) >> 10
        x0, y0 = px - h, py - h
        if x0 < 0 or y0 < 0 or x0 + b > W or y0 + b > H:
            return None
        return int(s1[y0 + b, x0 + b] - s1[y0, x0 + b] - s1[y0 + b, x0] + s1[y0, x0])

    vals = [block(0)]
    for t in range(1, tmax + 1):
        v = block(t)
        if v is None:
            return None, False, t
        ref = vals[max(t - 2, 0)]
        vals.append(v)
        if v * DROP_NUM > ref * DROP_DEN:
            return 2 * t - 1, False, t
        if v * DROP_DEN < ref * DROP_NUM:
            for u in range(t + 1, t + look + 1):
                w = block(u)
                if w is None:
                    return 2 * t - 1, True, u
                if w > ref:
                    return 2 * t - 1, False, u
            return 2 * t - 1, True, t + look
    return None, False, tmax


def top_line_aim(image, s1, cx, cy, *, lip, part_length, dirs=None):
    """Where on the flat top through (cx, cy) the cup goes, and the operations it cost: the line of
    least brightness change through it (the top line of a lying cylinder; across a face, any), walked
    both ways to the top's edges. Seen whole (as long as the part, ``part_length`` pixels, within
    LENGTH_SLACK), or shorter with both edges clean: the middle between them. Shorter with one
    edge clean: half the part's length from that end, if that lies on the top seen. Otherwise
    (the middle hidden or not known) None. Returns ((ax, ay) in pixels, exact binary fractions, or
    None, ops, face): ``face`` when the top was seen shorter than the part with both ends clean
    (an end face, which cup_propose holds to ``face_T``)."""
    img = np.asarray(image, np.int64)
    H, W = img.shape
    dirs = dirs or direction_table()
    X, Y = math.floor(cx * 1024 + 0.5), math.floor(cy * 1024 + 0.5)
    px, py = (X + 512) >> 10, (Y + 512) >> 10
    h = lip // 2
    # The structure tensor over the lip's square (central differences inside the image).
    y0, y1 = max(py - h, 1), min(py + h, H - 2)
    x0, x1 = max(px - h, 1), min(px + h, W - 2)
    gx = img[y0:y1 + 1, x0 + 1:x1 + 2] - img[y0:y1 + 1, x0 - 1:x1]
    gy = img[y0 + 1:y1 + 2, x0:x1 + 1] - img[y0 - 1:y1, x0:x1 + 1]
    jxx, jyy, jxy = int((gx * gx).sum()), int((gy * gy).sum()), int((gx * gy).sum())
    ops = 8 * gx.size
    best = None
    for k, (c, sn) in enumerate(dirs):
        e = c * c * jxx + 2 * c * sn * jxy + sn * sn * jyy
        if best is None or e < best[0]:
            best = (e, k)
    ops += 7 * len(dirs)
    c, sn = dirs[best[1]]
    b = lip // 3
    tmax = math.floor(part_length) + lip
    look = lip + 3
    ep, cp, np_ = _walk(s1, X, Y, c, sn, b, tmax, look)
    em, cm, nm = _walk(s1, X, Y, -c, -sn, b, tmax, look)
    ops += 12 * (np_ + nm + 2)
    length = math.floor(part_length * 1024 + 0.5)  # the part's length, 1/1024 px
    whole = ep is not None and em is not None and (ep + em) * 512 >= length - 1024 * LENGTH_SLACK
    face = not whole and cp and cm
    if whole or (cp and cm):
        t2 = (ep - em) * 256                  # the middle, 1/1024 px along (c, sn)
    elif cp:
        t2 = ep * 512 - length // 2
        if em is not None and t2 <= -em * 512:
            return None, ops, face
    elif cm:
        t2 = -em * 512 + length // 2
        if ep is not None and t2 >= ep * 512:
            return None, ops, face
    else:
        return None, ops, face
    ax, ay = X * 1024 + t2 * c, Y * 1024 + t2 * sn
    return (ax / 2 ** 20, ay / 2 ** 20), ops, face


def tilted(s1, left, top, b, limits):
    """True when the lip's square at (left, top) brightens across it faster than the cup's tilt
    allows (the column, row or corner sums' ratio beyond ``limits``, of 1024)."""
    B = [int(s1[top + (k // 3 + 1) * b, left + (k % 3 + 1) * b] - s1[top + (k // 3) * b, left + (k % 3 + 1) * b]
             - s1[top + (k // 3 + 1) * b, left + (k % 3) * b] + s1[top + (k // 3) * b, left + (k % 3) * b]) for k in range(9)]
    pairs = [(B[0] + B[3] + B[6], B[2] + B[5] + B[8], limits[0]), (B[0] + B[1] + B[2], B[6] + B[7] + B[8], limits[0]),
             (B[0], B[8], limits[1]), (B[2], B[6], limits[1])]
    return any(max(p, q) * 1024 > min(p, q) * lim for p, q, lim in pairs)


def cup_propose(image: np.ndarray, *, lip=9, max_spread=55, max_var=518, T=41.9, S=5, candidates=16, D=10.0, stride=2,
                part_length=53.3, max_slope=0.0307, face_T=179.2, memory=None, details=None) -> list[dict]:
    """The cup's holdsites on ``image``, as the controller proposes them: the filter's score on the
    grid (every ``stride`` pixels from the lip's margin), the paper's ordered peak list on it
    (max(S, candidates) peaks D apart, the failure memory's inhibited cells skipped;
    reference.ordered_peaks), then per peak, strongest first, its region — the grid cells whose
    score reaches T, joined where their lip squares overlap (at most (lip - 1) // stride grid steps
    apart either way) — from the region's centroid (or its cell nearest the centroid, the first in
    row-major order of equals, when the centroid's own cell is not in it) the top line's middle
    (top_line_aim), and the checks there: the lip centred on the aim's pixel must score T (its
    square flat and whole there) and not be tilted beyond the cup (``max_slope``); an end face (a top
    seen shorter than the part with both ends clean: a standing cylinder's, or a steep one's raised
    end, which the pile's top layer renders level) must score ``face_T`` there, the face's shading
    turned as far as the bellows follow. A peak inside an
    earlier peak's region, one whose aim fails, lies within D of an earlier site's or is inhibited
    by ``memory`` (reference.FailureMemoryRef), is dropped. Afterwards ``memory`` counts one image
    down, as the controller's does. The first S sites are proposed. ``details`` (a dict) gets
    ``sees_parts``: whether any cell, inhibited or not, reached T, and ``regions``: what became of
    each region measured, in order ("proposed", "tilted", ...)."""
    from collections import deque

    from .reference import ordered_peaks

    img = np.asarray(image)
    r = cup_response(img, lip, max_spread, max_var)
    h = lip // 2
    H, W = r.shape
    ys, xs = np.arange(h, H - h, stride), np.arange(h, W - h, stride)
    grid = r[np.ix_(ys, xs)]
    t = threshold_sum(T, lip)
    t_face = threshold_sum(face_T, lip)
    if details is not None:
        details["sees_parts"] = bool((grid >= t).any())
    mask = None
    if memory is not None:
        mask = np.array([[memory.inhibited(int(x), int(y)) for x in xs] for y in ys], bool)
    peaks = ordered_peaks(np.maximum(grid, 0), xs, ys, max(S, candidates), t, D, mask)
    owner = np.zeros(grid.shape, np.int32)
    gh, gw = grid.shape
    R = (lip - 1) // stride  # grid steps within which two cells' lip squares overlap
    s1 = _integral(img)
    b = lip // 3
    limits = tilt_limits(lip, max_slope)
    d2min = math.ceil(D * D - 1e-9)
    out, why = [], []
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
        aim, _, face = top_line_aim(img, s1, h + stride * mi, h + stride * mj, lip=lip, part_length=part_length)
        if aim is None:
            why.append("middle not known (no clean end, or the middle under another part)")
            continue
        cx, cy = aim
        ax, ay = math.floor(cx + 0.5), math.floor(cy + 0.5)
        if not (0 <= ax < W and 0 <= ay < H) or r[ay, ax] < t:
            why.append("middle not flat")  # another part, an edge or a hole under the lip there
            continue
        if face and r[ay, ax] < t_face:
            why.append("a face turned beyond the bellows")
            continue
        if tilted(s1, ax - h, ay - h, b, limits):
            why.append("tilted")
            continue
        if any((o["cx"] - cx) ** 2 + (o["cy"] - cy) ** 2 < d2min for o in out):
            why.append("the same top as a site before")
            continue
        if memory is not None and memory.inhibited(math.floor(cx + 0.5), math.floor(cy + 0.5)):
            why.append("inhibited")
            continue
        why.append("proposed")
        out.append({"x": int(x), "y": int(y), "cx": cx, "cy": cy, "magnitude": m / (lip // 3) ** 2, "rank": len(out) + 1})
    if memory is not None:
        memory.advance()
    if details is not None:
        details["regions"] = why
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
    # Where the cup is aimed (cup_propose): the part's straight top in pixels, to a tenth (none for a
    # part with no top the lip seals on), and the steepest brightness slope of a surface tilted as
    # far as the bellows follow: d ln I / dx = 3 tan(tilt) m_per_px / c_w under the image model's
    # exp(-3 d / c_w), to four decimals, rounded down.
    part_length = math.floor(10 * sec.get("top_length", 0.0) / m_per_px + 0.5) / 10
    max_slope = math.floor(1e4 * 3 * math.tan(math.radians(cup["bellows_tilt_deg"])) * m_per_px / g["c_w"]) / 1e4
    # An end face (cup_propose): above the pile's top layer the image model's depth term is 1
    # (d = 0), so a raised face looks level whatever its tilt, and only its shading, cos^k of its
    # angle to the optical axis, tells. The part's face turned as far as the bellows follow, in
    # the top layer, under the light's fall-off at the field's corners (1 - illumination_variation),
    # less the noise's allowance on a block's mean; rounded down to a tenth.
    face = (255.0 * g["gain"] * sec["reflectance"] * math.cos(math.radians(cup["bellows_tilt_deg"])) ** g["cos_exponent"]
            * (1.0 - float(d["camera.illumination_variation"])))
    face_T = math.floor(10 * (face - NOISE_SIGMAS * sigma / b)) / 10
    return {"format": FORMAT, "version": VERSION, "part": part, "hand": hand, "mm_per_px": m_per_px * 1e3,
            "lip": lip, "block": b, "T": T, "part_length": part_length if seals and part_length >= 1 else None,
            "max_slope": max_slope, "face_T": face_T,
            # [detector] cup_T: T as the worst block's mean grey level, rounded up to a tenth
            "T_gray": math.ceil(10 * T / (b * b) - 1e-9) / 10,
            "max_spread": int(math.ceil(spread + NOISE_SIGMAS * math.sqrt(2) * sigma / b)),
            "max_var": int(math.ceil(var + sigma * sigma + 1 / 12 + NOISE_SIGMAS * 2 * sigma * math.sqrt(var / (lip * lip)))),
            "rendered": {"spread": spread, "var": var, "mean": float(top.mean())},
            "deviation_mm": deviation * 1e3 if math.isfinite(deviation) else None,
            "lip_compliance_mm": cup["lip_compliance"] * 1e3, "seals": bool(seals)}
