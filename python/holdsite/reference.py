"""Slow, obvious NumPy twins of every vision stage, for tests and for reading.

Each function computes what the C++ core computes by the most direct route: window sums by
explicit slicing, rotated filters by explicit bilinear reads, the peak list by the paper's
insertion procedure written out. Nothing here is fast; everything here is easy to check by eye.
Units follow the core: "numerator units" are 2·Lm·P − Lp·Msum (P the plus-band sum, Msum the
sum of both minus bands); divide by 2·W·Lm·Lp for gray levels.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np


def margin(W: int, Lm: int, Lp: int) -> int:
    return max(Lm + (Lp - 1) // 2, (W - 1) // 2)


def grid_positions(shape, W, Lm, Lp, stride):
    """Input-pixel x and y coordinates of the output grid (where both windows fit)."""
    h = margin(W, Lm, Lp)
    rows, cols = shape
    xs = np.arange(h, cols - h, stride)
    ys = np.arange(h, rows - h, stride)
    return xs, ys


def pj_numerator_direct(image: np.ndarray, x: int, y: int, W: int, Lm: int, Lp: int, angle: int) -> int:
    """Unclipped numerator of the 0° or 90° PJ filter at (x, y), by summing the window's pixels."""
    g = image.astype(np.int64)
    hl, hw, hp = Lm + (Lp - 1) // 2, (W - 1) // 2, (Lp - 1) // 2
    if angle == 0:
        band = g[y - hw : y + hw + 1, x - hl : x + hl + 1]  # rows across, columns along the closing axis
        along = np.arange(-hl, hl + 1)[None, :]
    elif angle == 90:
        band = g[y - hl : y + hl + 1, x - hw : x + hw + 1].T
        along = np.arange(-hl, hl + 1)[None, :]
    else:
        raise ValueError("direct box sums are for 0 and 90 degrees")
    plus = int(band[:, np.abs(along[0]) <= hp].sum())
    minus = int(band[:, np.abs(along[0]) > hp].sum())
    return 2 * Lm * plus - Lp * minus


def pj_grid_direct(image, W, Lm, Lp, stride):
    """Clipped R0, R90 and M = R0 + R90 numerators on the output grid, by direct summation."""
    xs, ys = grid_positions(image.shape, W, Lm, Lp, stride)
    r0 = np.zeros((len(ys), len(xs)), np.int64)
    r90 = np.zeros_like(r0)
    for j, y in enumerate(ys):
        for i, x in enumerate(xs):
            r0[j, i] = max(0, pj_numerator_direct(image, x, y, W, Lm, Lp, 0))
            r90[j, i] = max(0, pj_numerator_direct(image, x, y, W, Lm, Lp, 90))
    return r0, r90, r0 + r90


def bilinear_clamped(image: np.ndarray, x: float, y: float) -> float:
    """Bilinear read at (x, y); reads outside the image take the nearest edge pixel."""
    rows, cols = image.shape
    x0, y0 = math.floor(x), math.floor(y)
    fx, fy = x - x0, y - y0

    def px(xx, yy):
        return float(image[min(max(yy, 0), rows - 1), min(max(xx, 0), cols - 1)])

    return ((1 - fx) * (1 - fy) * px(x0, y0) + fx * (1 - fy) * px(x0 + 1, y0)
            + (1 - fx) * fy * px(x0, y0 + 1) + fx * fy * px(x0 + 1, y0 + 1))


def pj_rotated(image: np.ndarray, x: int, y: int, W: int, Lm: int, Lp: int, angle_deg: float) -> float:
    """PJ filter at any angle by direct summation over rotated coordinates, in gray levels, unclipped.

    Sample (u, v) — u along the closing direction, v across — is read at
    (x, y) + u·(cos θ, sin θ) + v·(−sin θ, cos θ).
    """
    t = math.radians(angle_deg)
    c, s = math.cos(t), math.sin(t)
    hl, hw, hp = Lm + (Lp - 1) // 2, (W - 1) // 2, (Lp - 1) // 2
    plus = minus = 0.0
    for v in range(-hw, hw + 1):
        for u in range(-hl, hl + 1):
            val = bilinear_clamped(image, x + u * c - v * s, y + u * s + v * c)
            if abs(u) <= hp:
                plus += val
            else:
                minus += val
    return (2 * Lm * plus - Lp * minus) / (2 * W * Lm * Lp)


MAX_ALONG, MAX_ACROSS = 9, 5  # band samples along / across the closing direction at most


def _band_positions(lo: int, hi: int, length: int, cap: int = MAX_ALONG) -> list[float]:
    n = min(length, cap)
    return [lo + (hi - lo) * k / (n - 1) for k in range(n)] if n > 1 else [0.5 * (lo + hi)]


def jaw_bands(image: np.ndarray, x: int, y: int, W: int, Lm: int, Lp: int, angle_deg: float):
    """Means of the plus band and of the minus bands at u < 0 and u > 0 at any angle, gray levels,
    and the clearance 1 − max(minus)/plus. Bilinear reads at (x, y) + u·(cos θ, sin θ) +
    v·(−sin θ, cos θ) like pj_rotated, on at most 9 evenly spaced points from end to end along
    the closing direction (u) and 5 across it (v), both ends included: the integer positions
    themselves when a band is that short (the cost stays flat in the window)."""
    t = math.radians(angle_deg)
    c, s = math.cos(t), math.sin(t)
    hl, hw, hp = Lm + (Lp - 1) // 2, (W - 1) // 2, (Lp - 1) // 2
    vs, ups, ums = _band_positions(-hw, hw, W, MAX_ACROSS), _band_positions(-hp, hp, Lp), _band_positions(hp + 1, hl, Lm)

    def read(u, v):
        return bilinear_clamped(image, x + u * c - v * s, y + u * s + v * c)

    plus = sum(read(u, v) for v in vs for u in ups) / (len(vs) * len(ups))
    neg = sum(read(-u, v) for v in vs for u in ums) / (len(vs) * len(ums))
    pos = sum(read(u, v) for v in vs for u in ums) / (len(vs) * len(ums))
    return plus, neg, pos, (1.0 - max(neg, pos) / plus) if plus > 0 else -1.0


MAX_FOOTPRINT = 16


def _footprint_positions(lo: float, hi: float) -> list[float]:
    n = min(max(math.ceil(hi - lo - 1e-9) + 1, 1), MAX_FOOTPRINT)
    return [lo + (hi - lo) * k / (n - 1) for k in range(n)] if n > 1 else [0.5 * (lo + hi)]


def finger_room(image: np.ndarray, x: int, y: int, angle_deg: float, inner: float, thickness: float, width: float,
                insertion: float, *, mm_per_count: float = 0.1, falloff: float = 0.0) -> float:
    """The finger footprints' check of the clearance ranking (Detector::set_footprint): the
    fingertips' level at a candidate less the highest bilinear sample of either finger's footprint,
    the fingers ``thickness`` along and ``width`` across the closing direction (pixels) with their
    inner faces ``inner`` either side of the centre, sampled at most a pixel apart from edge to
    edge. The level: on a uint16 height image the centre's height less ``insertion`` mm (result in
    mm); on 8-bit intensity (``falloff`` = the image model's c_w, mm) exp(−3·insertion/falloff) of
    the centre's brightness (result in gray levels). < 0: a finger lands on something."""
    t = math.radians(angle_deg)
    c, s = math.cos(t), math.sin(t)
    us, vs = _footprint_positions(inner, inner + thickness), _footprint_positions(-0.5 * width, 0.5 * width)
    highest = max(bilinear_clamped(image, x + sign * u * c - v * s, y + sign * u * s + v * c)
                  for v in vs for u in us for sign in (-1, 1))
    centre = float(image[y, x])
    if image.dtype == np.uint16:
        return (centre - insertion / mm_per_count - highest) * mm_per_count
    if falloff <= 0:
        raise ValueError("finger_room: an intensity image needs the image model's falloff (c_w, mm)")
    return centre * min(1.0, math.exp(-3.0 * insertion / falloff)) - highest


def refine_centre(image, h, W, Lm, Lp):
    """The centre moved across the part: the PJ response at the estimated angle (jaw_bands) at
    −1, 0, +1 pixel along the closing direction, and the vertex of the symmetric triangle
    through them (at most one pixel)."""
    t = math.radians(h["angle_deg"])
    c, s = math.cos(t), math.sin(t)

    def response(d):
        p, n, q, _ = jaw_bands(image, h["x"] + d * c, h["y"] + d * s, W, Lm, Lp, h["angle_deg"])
        return p - 0.5 * (n + q)

    r0, rm, rp = response(0), response(-1), response(1)
    drop = r0 - min(rm, rp)
    if r0 >= rm and r0 >= rp and drop > 0:
        d = min(1.0, max(-1.0, (rp - rm) / (2 * drop)))
    elif rp > r0 and rp >= rm:
        d = 1.0
    elif rm > r0:
        d = -1.0
    else:
        d = 0.0
    return h["x"] + d * c, h["y"] + d * s


def paper_angle(r0, r90, r45, r135):
    """The paper's 4-filter estimate (Eqs. 18–19): the more balanced pair gives the angle, the other the sign."""
    r0, r90, r45, r135 = (max(v, 0.0) for v in (r0, r90, r45, r135))

    def balance(a, b):
        hi = max(a, b)
        return min(a, b) / hi if hi > 0 else -1.0

    if balance(r0, r90) >= balance(r45, r135):
        a = math.degrees(math.atan(math.sqrt(r90 / max(r0, 1e-300))))
        ang = a if r45 >= r135 else 180.0 - a
    else:
        b = math.degrees(math.atan(math.sqrt(r135 / max(r45, 1e-300))))
        ang = 45.0 - b if r0 >= r90 else 45.0 + b
    return ang % 180.0


def steerable_angle(r0, r90, r45, r135):
    return (0.5 * math.degrees(math.atan2(r45 - r135, r0 - r90))) % 180.0


def harmonic_profile(r: float, W: int, Lm: int, Lp: int) -> float:
    """f1(r) = (1/π)∫ w(r, ψ)·cos 2ψ dψ of the PJ window's box weights w (+1/(W·Lp) on the plus
    band |u| ≤ Lp/2, −1/(2·W·Lm) on the minus bands, |v| ≤ W/2), in closed form: by the two mirror
    symmetries, 4/π times the integral over the first quadrant, where the circle of radius r lies
    in the plus band for ψ in [acos(Lp/2r), asin(W/2r)] and in a minus band for
    ψ in [acos((Lp/2 + Lm)/r), min(acos(Lp/2r), asin(W/2r))]; ∫cos 2ψ dψ = sin 2ψ / 2.
    (tests/test_vision_reference.py checks it against integration over ψ.)"""
    if r <= 0:
        return 0.0
    pv = math.asin(min(1.0, W / 2 / r))
    pp = math.acos(min(1.0, Lp / 2 / r))
    po = math.acos(min(1.0, (Lp / 2 + Lm) / r))
    F = lambda p: 0.5 * math.sin(2 * p)  # noqa: E731
    plus = F(pv) - F(pp) if pv > pp else 0.0
    top = min(pp, pv)
    minus = F(top) - F(po) if top > po else 0.0
    return 4 / math.pi * (plus / (W * Lp) - minus / (2 * W * Lm))


@functools.lru_cache(maxsize=16)
def harmonic_kernels(W: int, Lm: int, Lp: int, sub: int = 4):
    """Kc = f1(r)·cos 2ψ and Ks = f1(r)·sin 2ψ averaged over each pixel (sub × sub points), as
    (2R+1)² arrays indexed [dy + R, dx + R], with R = ceil(the window's corner radius)."""
    R = math.ceil(math.hypot(Lp / 2 + Lm, W / 2))
    off = (np.arange(sub) + 0.5) / sub - 0.5
    d = np.arange(-R, R + 1, dtype=float)
    x = (d[None, :, None, None] + off[None, None, None, :])
    y = (d[:, None, None, None] + off[None, None, :, None])
    x, y = np.broadcast_arrays(x, y)
    r = np.hypot(x, y)
    radii = np.unique(r)
    f1 = np.interp(r, radii, [harmonic_profile(q, W, Lm, Lp) for q in radii])
    kc = (f1 * (x * x - y * y) / (r * r)).mean(axis=(2, 3))
    ks = (f1 * 2 * x * y / (r * r)).mean(axis=(2, 3))
    return R, kc, ks


def harmonic_angle(image: np.ndarray, x: int, y: int, W: int, Lm: int, Lp: int) -> float:
    """½·atan2(Σ I·Ks, Σ I·Kc) at (x, y), reads beyond the image clamped to the edge; degrees."""
    R, kc, ks = harmonic_kernels(W, Lm, Lp)
    rows, cols = image.shape
    yy = np.clip(np.arange(y - R, y + R + 1), 0, rows - 1)
    xx = np.clip(np.arange(x - R, x + R + 1), 0, cols - 1)
    patch = image.astype(np.float64)[np.ix_(yy, xx)]
    return (0.5 * math.degrees(math.atan2(float((patch * ks).sum()), float((patch * kc).sum())))) % 180.0


def ordered_peaks(magnitude: np.ndarray, xs, ys, S: int, T_num: int, D: float, mask=None):
    """The paper's ordered list, written out: row-major scan, at most S entries, ties to the first scanned.

    Returns [(magnitude, x, y), ...] strongest first.
    """
    d2min = math.ceil(D * D - 1e-9)
    peaks: list[tuple[int, int, int]] = []
    for j, y in enumerate(ys):
        for i, x in enumerate(xs):
            if mask is not None and mask[j, i]:
                continue
            m = int(magnitude[j, i])
            if m < T_num:
                continue
            if len(peaks) == S and m <= peaks[-1][0]:
                continue
            stronger = [p for p in peaks if p[0] >= m]
            if any((p[1] - x) ** 2 + (p[2] - y) ** 2 < d2min for p in stronger):
                continue
            weaker = [p for p in peaks if p[0] < m and (p[1] - x) ** 2 + (p[2] - y) ** 2 >= d2min]
            peaks = (stronger + [(m, int(x), int(y))] + weaker)[:S]
    return peaks


@dataclass
class FailureMemoryRef:
    """Twin of holdsite.FailureMemory (without the capacity limit)."""

    radius: float = 6.0
    images: int = 3
    max_failures: int = 2
    sites: list = field(default_factory=list)  # [x, y, failures, images_left, permanent]

    def _d2(self, s, x, y):
        return (s[0] - x) ** 2 + (s[1] - y) ** 2

    def _near(self, s, x, y):
        return self._d2(s, x, y) <= math.floor(self.radius * self.radius)

    def record_failure(self, x, y):
        near = [s for s in self.sites if self._near(s, x, y)]
        if near:
            s = min(near, key=lambda q: self._d2(q, x, y))  # the nearest (first of equals)
            s[2] += 1
            s[3] = self.images
            s[4] = s[4] or s[2] >= self.max_failures
            if self._d2(s, x, y) <= math.floor(self.radius * self.radius / 4):
                return s[4]
            # Off centre: remembered at its own place too, with the site's count.
            self.sites.append([x, y, s[2], self.images, s[4]])
            return s[4]
        self.sites.append([x, y, 1, self.images, self.max_failures <= 1])
        return self.sites[-1][4]

    def active(self, s):
        return s[4] or s[3] > 0

    def inhibited(self, x, y):
        return any(self.active(s) and self._near(s, x, y) for s in self.sites)

    def advance(self):
        for s in self.sites:
            if not s[4] and s[3] > 0:
                s[3] -= 1


def detect(image: np.ndarray, *, W=9, Lm=4, Lp=7, S=5, T=10.0, D=10.0, stride=2, angle_method="harmonic",
           rank="clearance", candidates=16, depth_mm_per_count=0.1, memory: FailureMemoryRef | None = None):
    """The whole pipeline by the slow route; returns dicts like Holdsite.to_dict() plus the responses.

    rank="clearance": the first `candidates` peaks of the ordered list, re-ranked (stably) by
    jaw_bands' clearance at the estimated angle, cut to S; "magnitude": the paper's S peaks.
    A uint16 image is depth in counts of ``depth_mm_per_count`` mm: T and the responses are in mm."""
    unit = float(depth_mm_per_count) if np.asarray(image).dtype == np.uint16 else 1.0
    den = 2 * W * Lm * Lp
    _, _, mag = pj_grid_direct(image, W, Lm, Lp, stride)
    xs, ys = grid_positions(image.shape, W, Lm, Lp, stride)
    mask = None
    if memory is not None:
        mask = np.array([[memory.inhibited(x, y) for x in xs] for y in ys], bool).reshape(len(ys), len(xs))
    T_num = max(1, math.ceil(T / unit * den - 1e-9))
    peaks = ordered_peaks(mag, xs, ys, max(S, candidates) if rank == "clearance" else S, T_num, D, mask)
    out = []
    for rank_, (m, x, y) in enumerate(peaks, start=1):
        r0 = pj_numerator_direct(image, x, y, W, Lm, Lp, 0) / den * unit
        r90 = pj_numerator_direct(image, x, y, W, Lm, Lp, 90) / den * unit
        r45 = pj_rotated(image, x, y, W, Lm, Lp, 45.0) * unit
        r135 = pj_rotated(image, x, y, W, Lm, Lp, 135.0) * unit
        if angle_method == "harmonic":
            ang = harmonic_angle(image, x, y, W, Lm, Lp)
        elif angle_method == "paper":
            ang = paper_angle(r0, r90, r45, r135)
        else:
            ang = steerable_angle(r0, r90, r45, r135)
        plus, neg, pos, clearance = jaw_bands(image, x, y, W, Lm, Lp, ang)
        out.append({"x": x, "y": y, "angle_deg": ang, "magnitude": m / den * unit, "rank": rank_,
                    "r0": r0, "r90": r90, "r45": r45, "r135": r135,
                    "plus": plus, "jaw_neg": neg, "jaw_pos": pos, "clearance": clearance})
    for h in out:
        h["cx"], h["cy"] = float(h["x"]), float(h["y"])
    if rank == "clearance":
        out = sorted(out, key=lambda h: -h["clearance"])[:S]  # sorted() is stable
        for i, h in enumerate(out, start=1):
            h["rank"] = i
            h["cx"], h["cy"] = refine_centre(image, h, W, Lm, Lp)
    if memory is not None:
        memory.advance()
    return out


def matched_filter_direct(image: np.ndarray, pattern: np.ndarray, normalize: str = "none") -> np.ndarray:
    """Cross-correlation Σ p·f of the pattern centred at every pixel (white noise), by explicit sums.

    ``normalize="ncc"`` divides by sqrt(Σ p² · Σ f²) over the window. NaN where it does not fit.
    """
    f = image.astype(np.float64)
    p = np.asarray(pattern, np.float64)
    ph, pw = p.shape
    cy, cx = (ph - 1) // 2, (pw - 1) // 2
    out = np.full(f.shape, np.nan)
    ep = float((p * p).sum())
    for y in range(cy, f.shape[0] - (ph - 1 - cy)):
        for x in range(cx, f.shape[1] - (pw - 1 - cx)):
            win = f[y - cy : y - cy + ph, x - cx : x - cx + pw]
            v = float((win * p).sum())
            if normalize == "ncc":
                e = float((win * win).sum())
                v = v / math.sqrt(e * ep) if e > 0 else 0.0
            out[y, x] = v
    return out


def matched_filter_fft(image: np.ndarray, pattern: np.ndarray, dft_shape, noise_psd=None) -> np.ndarray:
    """g = IDFT(F · conj(P) / W) with NumPy's FFT, on the same grid and geometry as the C++ filter."""
    rows, cols = dft_shape
    p = np.asarray(pattern, np.float64)
    ph, pw = p.shape
    F = np.fft.fft2(image.astype(np.float64), s=(rows, cols))
    P = np.fft.fft2(p, s=(rows, cols))
    H = np.conj(P) / (1.0 if noise_psd is None else noise_psd)
    g = np.real(np.fft.ifft2(F * H))
    cy, cx = (ph - 1) // 2, (pw - 1) // 2
    out = np.full(image.shape, np.nan)
    for y in range(cy, image.shape[0] - (ph - 1 - cy)):
        for x in range(cx, image.shape[1] - (pw - 1 - cx)):
            out[y, x] = g[y - cy, x - cx]
    return out


# --- learning from failed grasps (holdsite.train, Eqs. 13-17) ---------------------------------

def dft2_direct(x: np.ndarray, inverse: bool = False) -> np.ndarray:
    """The 2-D DFT by its definition, X[p, q] = Σ_m Σ_n x[m, n]·e^(∓2πi(pm/R + qn/C)) (÷RC inverse)."""
    x = np.asarray(x, dtype=complex)
    R, C = x.shape
    sign = 1.0 if inverse else -1.0
    er = np.exp(sign * 2j * np.pi * np.outer(np.arange(R), np.arange(R)) / R)
    ec = np.exp(sign * 2j * np.pi * np.outer(np.arange(C), np.arange(C)) / C)
    out = np.zeros((R, C), dtype=complex)
    for p in range(R):
        for q in range(C):
            out[p, q] = (er[p][:, None] * ec[q][None, :] * x).sum()
    return out / (R * C) if inverse else out


def train_direct(pattern, h0, patches, impractical, k):
    """Eqs. 13-16 one holdsite at a time, with direct DFTs: returns (h, W) after the sequence.
    B = |DFT(b̂)|²/N, b̂ = (b − mean)/std (skipped for a flat patch); δ(0,0) adds 1 at DC."""
    pattern = np.asarray(pattern, dtype=float)
    R, C = pattern.shape
    P = dft2_direct(pattern)
    H = dft2_direct(h0)
    W = np.zeros((R, C))
    delta = np.zeros((R, C))
    delta[0, 0] = 1.0
    for b, bad in zip(patches, impractical):
        b = np.asarray(b, dtype=float)
        if bad and b.std() > 1e-9:
            z = (b - b.mean()) / b.std()
            W = (1 - k) * W + k * np.abs(dft2_direct(z)) ** 2 / (R * C)
        H = (1 - k) * H + k * P / (1.0 + delta + W)
    return np.real(dft2_direct(H, inverse=True)), W


def rescore_direct(image, x, y, angle_deg, template, score="ncc"):
    """One candidate's score by direct summation: bilinear reads (clamped) in the template's frame."""
    t = np.asarray(template, dtype=float)
    R, C = t.shape
    c, s = math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))
    b = np.empty((R, C))
    for i in range(R):
        for j in range(C):
            u, v = j - (C - 1) / 2, i - (R - 1) / 2
            b[i, j] = bilinear_clamped(image, x + u * c - v * s, y + u * s + v * c)
    if score == "mf":
        return float((t * b).sum() / np.abs(t).sum())
    tc, bc = t - t.mean(), b - b.mean()
    den = math.sqrt((tc * tc).sum() * (bc * bc).sum())
    return float((tc * bc).sum() / den) if den > 0 else 0.0
