"""Matched filters from models (the paper's Section V and its conclusion): ``holdsite design-filter``.

The holdsite pattern P of a part and a hand is the camera's view of the part's graspable section
with the regions where the jaws go down left free, rendered through the sim's image model
(sim/render.cpp, paper Eqs. 11-12 as NOTES.md reads them): I = 255·gain·c·cos^k(a)·exp(-3d/c_w),
then the lens's Gaussian defocus. Parameters come from the sim (``holdsite.sim.defaults()``), the
section's geometry from the part models of sim/cell.cpp (SECTIONS below), the hand's from the sim
and the controller's default opening.

Pattern frame: columns run along the jaws' closing direction (image angle 0°), rows across it;
the centre is ((cols-1)/2, (rows-1)/2). Sample (u, v) of a holdsite at (x, y) and angle θ is the
image at (x, y) + u·(cos θ, sin θ) + v·(−sin θ, cos θ), exactly as the detector's rotated pass.

A filter file (JSON, ``FORMAT``) holds the PJ sizes, the pattern P, the template h that the
rescoring stage correlates with (h = IDFT(H), Eqs. 13/15) and the noise spectrum W of training
(Eq. 14); the Python API (``load_filter``), ``holdsite detect --filter`` and the controller's
``[rescore] filter`` key all read it.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field

import numpy as np

from . import _core

FORMAT = "holdsite-filter"
VERSION = 1

# Graspable section of each part model: the width the jaws close on, its height, its
# cross-section ("box": flat top; "round": a cylinder's cos² profile), and the part's base
# reflectance. From the cell's shared models (include/holdsite/models.hpp), which the sim builds
# its parts from and the controller designs its default rescoring filters with.
SECTIONS = {name: dict(d) for name, d in _core.part_models()["parts"].items()}

# Hands: the jaws of the cell's hand models (include/holdsite/models.hpp, which the sim and the
# controller build theirs from) at the opening the controller uses for a grasp ([arm] open_width).
# The vacuum cup has no PJ pattern (its own filter is another design).
HAND_MODELS = {name: dict(d) for name, d in _core.part_models()["hands"].items()}
HANDS = tuple(name for name, d in HAND_MODELS.items() if d["kind"] == "jaws")


def _hand(hand: str) -> dict:
    if hand not in HANDS:
        why = "the vacuum cup has no jaws to design a PJ filter for" if HAND_MODELS.get(hand, {}).get("kind") == "vacuum" else "unknown hand"
        raise ValueError(f"--hand {hand!r}: {why}; expected one of {', '.join(HANDS)}")
    return HAND_MODELS[hand]


def hand_opening(hand: str) -> float:
    """The jaws' opening for a grasp under ``hand`` (its model's [arm] open_width), m."""
    return float(_hand(hand)["open_width"])


@dataclass
class HoldsiteFilter:
    """What a filter file holds. ``template`` is the h the rescoring stage correlates with."""

    part: str
    hand: str
    mm_per_px: float
    W: int
    Lm: int
    Lp: int
    pattern: np.ndarray            # P, rows × cols, gray levels
    template: np.ndarray           # h = real(IDFT(H)), rows × cols
    noise: np.ndarray              # W of Eq. 14, rows × cols (DC at [0, 0]); zeros before training
    score: str = "ncc"
    training: dict = field(default_factory=lambda: {"k": None, "iterations": 0, "failures": 0, "loads": []})
    geometry: dict = field(default_factory=dict)

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.pattern.shape)

    def to_json(self) -> dict:
        def arr(a):
            a = np.asarray(a, dtype=float)
            return {"rows": int(a.shape[0]), "cols": int(a.shape[1]), "data": [float(v) for v in a.ravel()]}

        return {"format": FORMAT, "version": VERSION, "part": self.part, "hand": self.hand,
                "mm_per_px": self.mm_per_px, "pj": {"W": self.W, "Lm": self.Lm, "Lp": self.Lp},
                "score": self.score, "geometry": self.geometry, "training": self.training,
                "pattern": arr(self.pattern), "template": arr(self.template), "noise": arr(self.noise)}


def _odd_nearest(x: float) -> int:
    return max(1, 2 * int(math.floor((x - 1) / 2 + 0.5)) + 1)


def _odd_cover(x: float) -> int:
    n = max(1, math.ceil(x - 1e-9))
    return n if n % 2 else n + 1


def model_geometry(part: str, opening: float, m_per_px: float, image_size: int = 128, hand: str = "",
                   fingers: tuple[float, float] | None = None, *, height: bool = False) -> dict:
    """The numbers a design starts from, in metres and pixels, from the cell's shared models
    (``_core.part_models()``): what the controller designs its default filters from at start-up,
    with ``m_per_px`` its calibrated scale and ``opening`` its [arm] open_width; ``fingers``
    (thickness, width, m): the default hand's unless given. ``height``: for a depth camera, the
    pattern in mm of height above the surface one section lower, with no defocus (the depth
    sensor samples each pixel)."""
    if part not in SECTIONS:
        raise ValueError(f"--part {part!r}: unknown part; expected one of {', '.join(SECTIONS)}")
    if not (m_per_px > 0 and math.isfinite(m_per_px)):
        raise ValueError(f"m_per_px {m_per_px!r}: expected a positive scale")
    m = _core.part_models()
    g = dict(SECTIONS[part])
    thickness, width = fingers if fingers is not None else (m["finger_thickness"], m["finger_width"])
    g.update(part=part, hand=hand, opening=float(opening), finger_thickness=float(thickness),
             finger_width=float(width), image_size=int(image_size), m_per_px=float(m_per_px), gain=m["gain"],
             cos_exponent=m["cos_exponent"], c_w=m["c_w"], height_image=bool(height),
             blur_sigma_px=0.0 if height else m["blur_sigma_m"] / m_per_px)
    if g["opening"] < g["width"]:
        raise ValueError(f"--hand {hand or 'opening'!r}: opening {g['opening'] * 1e3:.0f} mm is narrower than the "
                         f"{part}'s {g['width'] * 1e3:.0f} mm section")
    return g


def cell_geometry(part: str, hand: str) -> dict:
    """The design's numbers for ``holdsite design-filter``: the scale of the sim's bin floor over
    the camera's image (the controller uses its calibration's instead)."""
    from . import sim

    if part not in SECTIONS:
        raise ValueError(f"--part {part!r}: unknown part; expected one of {', '.join(SECTIONS)}")
    h = _hand(hand)
    size = int(sim.defaults()["camera.size"])
    floor = sim.Cell(seed=0).bin_floor_size  # the bin floor is the camera's field of view
    return model_geometry(part, h["open_width"], floor / size, size, hand, (h["finger_thickness"], h["finger_width"]))


def pj_sizes(g: dict, plus_width_px: float) -> tuple[int, int, int]:
    """(W, Lm, Lp) in pixels. Lp: the section's width as rendered (nearest odd). The minus bands
    must cover where the jaws go down, from the section's edge to a finger's outer face when
    open, and W a finger's width: those are rounded up (odd W), since a jaw region left partly
    outside the window is not checked free."""
    s = g["m_per_px"]
    Lp = _odd_nearest(plus_width_px)
    outer = (g["opening"] / 2 + g["finger_thickness"]) / s  # finger's outer face, px from the centre
    Lm = max(1, math.ceil(outer - Lp / 2 - 1e-9))
    W = _odd_cover(g["finger_width"] / s)
    return W, Lm, Lp


def render_pattern(g: dict, rows: int, cols: int, *, supersample: int = 8) -> np.ndarray:
    """P: the section across the closing direction (columns), running along the rows, lying on
    top of the pile; everything else is the surface it lies on, one section height lower (the
    free space the jaws need). Eqs. 11-12 per sub-pixel sample, box-averaged, then the sim's
    Gaussian defocus; no illumination variation or sensor noise (those are the noise W)."""
    s = g["m_per_px"]
    pad = int(math.ceil(4 * g["blur_sigma_px"])) + 2
    n = cols + 2 * pad
    ss = supersample
    u = ((np.arange(n * ss) + 0.5) / ss - n / 2.0) * s  # m along the closing direction
    half = g["width"] / 2
    inside = np.abs(u) <= half
    c = g["reflectance"]
    k = g["cos_exponent"]
    if g["shape"] == "round":
        r = half
        z = np.sqrt(np.clip(r * r - u * u, 0, None))
        depth = np.where(inside, r - z, 0.0)
        cosa = np.where(inside, z / r, 0.0)
    else:
        depth = np.zeros_like(u)
        cosa = np.ones_like(u)
    if g.get("height_image"):  # a depth camera's view: mm above the surface the section lies on
        lit, free = 1e3 * (g["height"] - depth), 0.0
    else:
        lit = 255.0 * g["gain"] * c * cosa**k * np.exp(-3.0 * depth / g["c_w"])
        free = 255.0 * g["gain"] * c * math.exp(-3.0 * g["height"] / g["c_w"])
    prof = np.where(inside, lit, free).reshape(n, ss).mean(axis=1)
    sigma = g["blur_sigma_px"]
    if sigma > 0.05:
        rad = max(1, int(math.ceil(3 * sigma)))
        w = np.exp(-0.5 * (np.arange(-rad, rad + 1) / sigma) ** 2)
        w /= w.sum()
        prof = np.convolve(np.pad(prof, rad, mode="edge"), w, mode="valid")
    prof = prof[pad:pad + cols]
    # The section runs along the rows, so blurring along them changes nothing.
    return np.tile(prof, (rows, 1))


def fwhm(profile: np.ndarray) -> float:
    """Width at half height between the profile's lowest and highest values, pixels (linear
    interpolation at both crossings)."""
    p = np.asarray(profile, dtype=float)
    lo, hi = p.min(), p.max()
    h = (lo + hi) / 2
    above = np.nonzero(p >= h)[0]
    if hi - lo <= 0 or not above.size:
        return 0.0
    i0, i1 = above[0], above[-1]
    left = i0 - (p[i0] - h) / (p[i0] - p[i0 - 1]) if i0 > 0 else float(i0)
    right = i1 + (p[i1] - h) / (p[i1] - p[i1 + 1]) if i1 + 1 < p.size else float(i1)
    return float(right - left)


def initial_template(pattern: np.ndarray) -> np.ndarray:
    """h⁽⁰⁾ = IDFT[P / (1 + δ(0,0))] (Eq. 15): the pattern with its DC term halved."""
    P = np.fft.fft2(pattern)
    P[0, 0] /= 2.0
    return np.real(np.fft.ifft2(P))


def design(part: str = "connecting_rod", hand: str = "pj", *, pad: int = 1, geometry: dict | None = None) -> HoldsiteFilter:
    """The designed filter for ``part`` and ``hand`` (or for ``geometry``, a ``model_geometry``):
    PJ sizes from the rendered pattern, P, h⁽⁰⁾."""
    g = geometry if geometry is not None else cell_geometry(part, hand)
    part, hand = g["part"], g["hand"]
    # First a wide profile to measure the section's rendered width, then the pattern on the
    # PJ window's footprint plus ``pad`` pixels all round.
    probe = render_pattern(g, 1, 4 * int(math.ceil(g["width"] / g["m_per_px"])) + 9)
    width_px = fwhm(probe[0])
    W, Lm, Lp = pj_sizes(g, width_px)
    rows, cols = W + 2 * pad, Lp + 2 * Lm + 2 * pad
    P = render_pattern(g, rows, cols)
    geometry = {k: g[k] for k in ("width", "height", "shape", "reflectance", "opening", "finger_thickness",
                                  "finger_width", "image_size", "m_per_px", "c_w", "gain", "blur_sigma_px")}
    geometry["height_image"] = bool(g.get("height_image", False))
    geometry["rendered_width_px"] = width_px
    geometry["pad"] = pad
    return HoldsiteFilter(part=part, hand=hand, mm_per_px=g["m_per_px"] * 1e3, W=W, Lm=Lm, Lp=Lp, pattern=P,
                          template=initial_template(P), noise=np.zeros_like(P), geometry=geometry)


# --- files --------------------------------------------------------------------------------------

def save_filter(f: HoldsiteFilter, path: str | os.PathLike, *, png: bool = True) -> list[str]:
    """Writes the JSON filter file (atomically) and, with ``png``, pictures of P and h beside it."""
    path = os.fspath(path)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    tmp = path + ".tmp"
    with open(tmp, "w") as fh:
        json.dump(f.to_json(), fh)
    os.replace(tmp, path)
    written = [path]
    if png:
        written.append(plot_filter(f, os.path.splitext(path)[0] + ".png"))
    return written


def _array(doc: dict, key: str, path: str, shape=None) -> np.ndarray:
    a = doc.get(key)
    if not isinstance(a, dict) or not {"rows", "cols", "data"} <= set(a):
        raise ValueError(f"{path}: '{key}' must be an object with rows, cols and data")
    r, c, data = a["rows"], a["cols"], a["data"]
    if not (isinstance(r, int) and isinstance(c, int) and r > 0 and c > 0):
        raise ValueError(f"{path}: '{key}' rows and cols must be positive integers, got {r!r}, {c!r}")
    if not isinstance(data, list) or len(data) != r * c:
        raise ValueError(f"{path}: '{key}' must hold rows × cols = {r * c} numbers, got "
                         f"{len(data) if isinstance(data, list) else type(data).__name__}")
    arr = np.asarray(data, dtype=float).reshape(r, c)
    if not np.isfinite(arr).all():
        raise ValueError(f"{path}: '{key}' contains NaN or infinite values")
    if shape is not None and arr.shape != shape:
        raise ValueError(f"{path}: '{key}' is {arr.shape[0]}x{arr.shape[1]}, expected the pattern's {shape[0]}x{shape[1]}")
    return arr


def load_filter(path: str | os.PathLike) -> HoldsiteFilter:
    """Reads a filter file; a clear ValueError naming the file and what was expected otherwise."""
    path = os.fspath(path)
    try:
        with open(path) as fh:
            doc = json.load(fh)
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no such filter file") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not a holdsite filter file (not JSON: {exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise ValueError(f"{path}: not a holdsite filter file (expected \"format\": \"{FORMAT}\")")
    if doc.get("version") != VERSION:
        raise ValueError(f"{path}: filter file version {doc.get('version')!r}; this holdsite reads version {VERSION}")
    pj = doc.get("pj", {})
    for k in ("W", "Lm", "Lp"):
        if not isinstance(pj.get(k), int) or pj[k] < 1:
            raise ValueError(f"{path}: pj.{k} must be a positive integer, got {pj.get(k)!r}")
    P = _array(doc, "pattern", path)
    h = _array(doc, "template", path, P.shape)
    noise = _array(doc, "noise", path, P.shape)
    if not np.any(h):
        raise ValueError(f"{path}: 'template' is all zeros")
    score = doc.get("score", "ncc")
    if score not in ("ncc", "mf"):
        raise ValueError(f"{path}: score must be \"ncc\" or \"mf\", got {score!r}")
    return HoldsiteFilter(part=str(doc.get("part", "")), hand=str(doc.get("hand", "")),
                          mm_per_px=float(doc.get("mm_per_px", 0.0)), W=pj["W"], Lm=pj["Lm"], Lp=pj["Lp"],
                          pattern=P, template=h, noise=noise, score=score,
                          training=dict(doc.get("training") or {}), geometry=dict(doc.get("geometry") or {}))


def plot_filter(f: HoldsiteFilter, out: str, *, before: HoldsiteFilter | None = None) -> str:
    """PNG of the pattern P and the template h (and h before training, when given), with the
    PJ window's bands marked on P."""
    from .analysis._plot import plt

    panels = [("pattern P (gray levels)", f.pattern)]
    if before is not None:
        panels.append(("h before training", before.template))
    panels.append(("template h" + (" after training" if before is not None else ""), f.template))
    if f.training.get("iterations"):
        panels.append(("noise spectrum W (fftshift)", np.fft.fftshift(f.noise)))
    fig, axes = plt.subplots(1, len(panels), figsize=(3.4 * len(panels), 3.0))
    for ax, (title, a) in zip(np.atleast_1d(axes), panels):
        im = ax.imshow(a, cmap="gray" if "W" not in title else "viridis", interpolation="nearest")
        ax.set_title(title, fontsize=9)
        fig.colorbar(im, ax=ax, fraction=0.046)
        ax.set_xticks([]), ax.set_yticks([])
    ax0 = np.atleast_1d(axes)[0]
    rows, cols = f.shape
    cx, cy = (cols - 1) / 2, (rows - 1) / 2
    for x in (cx - f.Lp / 2, cx + f.Lp / 2, cx - f.Lp / 2 - f.Lm, cx + f.Lp / 2 + f.Lm):
        ax0.plot([x, x], [cy - f.W / 2, cy + f.W / 2], color="tab:red", lw=1)
    for y in (cy - f.W / 2, cy + f.W / 2):
        ax0.plot([cx - f.Lp / 2 - f.Lm, cx + f.Lp / 2 + f.Lm], [y, y], color="tab:red", lw=1)
    fig.suptitle(f"{f.part}, hand {f.hand}: PJ (W, Lm, Lp) = ({f.W}, {f.Lm}, {f.Lp}) px at {f.mm_per_px:.3f} mm/px",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


# --- the rescoring stage's mathematics (numpy twin of the C++ stage) ----------------------------

def sample_patch(image: np.ndarray, x: float, y: float, angle_deg: float, shape) -> np.ndarray:
    """The image in the pattern's frame at a holdsite: rows × cols bilinear reads (clamped to the
    edge) at (x, y) + u·(cos θ, sin θ) + v·(−sin θ, cos θ)."""
    rows, cols = shape
    img = np.asarray(image, dtype=float)
    t = math.radians(angle_deg)
    c, s = math.cos(t), math.sin(t)
    u = np.arange(cols) - (cols - 1) / 2
    v = np.arange(rows) - (rows - 1) / 2
    U, V = np.meshgrid(u, v)
    X = x + U * c - V * s
    Y = y + U * s + V * c
    x0, y0 = np.floor(X).astype(int), np.floor(Y).astype(int)
    fx, fy = X - x0, Y - y0
    H, Wd = img.shape

    def px(xx, yy):
        return img[np.clip(yy, 0, H - 1), np.clip(xx, 0, Wd - 1)]

    return ((1 - fx) * (1 - fy) * px(x0, y0) + fx * (1 - fy) * px(x0 + 1, y0)
            + (1 - fx) * fy * px(x0, y0 + 1) + fx * fy * px(x0 + 1, y0 + 1))


def score_patch(patch: np.ndarray, template: np.ndarray, score: str = "ncc") -> float:
    """"ncc": Σ(h−h̄)(b−b̄) / sqrt(Σ(h−h̄)² Σ(b−b̄)²) (Eqs. 8-9 with the means removed, so
    neither the amplitude nor the level of the light matters), 0 for a flat patch; "mf": Σ h·b
    / Σ|h| (the filter output y of Eq. 17, in gray levels)."""
    b = np.asarray(patch, dtype=float)
    h = np.asarray(template, dtype=float)
    if score == "mf":
        return float((h * b).sum() / np.abs(h).sum())
    hc, bc = h - h.mean(), b - b.mean()
    den = math.sqrt(float((hc * hc).sum()) * float((bc * bc).sum()))
    return float((hc * bc).sum() / den) if den > 0 else 0.0


def jaws_clear(patch: np.ndarray, f: HoldsiteFilter, min_clearance: float) -> bool:
    """Whether both jaw bands of ``f``'s PJ window (W × Lm either side of the plus band Lp,
    centred in the template) stay at least ``min_clearance`` below the plus band's mean: on a
    height image, whether a finger can come down beside the part (Rescorer::set_jaw_check)."""
    rows, cols = f.template.shape
    r0, c0 = (rows - f.W) // 2, (cols - f.Lp - 2 * f.Lm) // 2
    band = np.asarray(patch, dtype=float)[r0:r0 + f.W, c0:c0 + 2 * f.Lm + f.Lp]
    plus = band[:, f.Lm:f.Lm + f.Lp].mean()
    jaw = max(band[:, :f.Lm].max(), band[:, f.Lm + f.Lp:].max())
    return bool(plus - jaw >= min_clearance)


def section_half_rows(length_mm: float, m_per_px: float) -> int:
    """``[rescore] section_length`` as rows either way of a candidate's centre (0: off), as the
    controller's section_half_rows."""
    return math.ceil(length_mm * 1e-3 / 2 / m_per_px - 1e-9) if length_mm > 0 else 0


def section_continues(image, x: float, y: float, angle_deg: float, f: HoldsiteFilter, half_rows: int,
                      max_drop: float) -> bool:
    """Whether the section at a holdsite goes on straight ``half_rows`` rows either way of its
    centre on a height image: no row's mean over the plus band's columns (the template's frame)
    falls more than ``max_drop`` below the plus band's mean over the jaw window's W rows
    (Rescorer::set_section_check). A rod's shaft does; the side of its end ring turns away."""
    return bool(section_fall(image, x, y, angle_deg, f.W, f.Lm, f.Lp, f.template.shape[1], half_rows) <= max_drop)


def section_fall(image, x: float, y: float, angle_deg: float, W: int, Lm: int, Lp: int, cols: int, half_rows: int) -> float:
    """section_continues' measure: how far the lowest row's mean over the plus band (of a window
    (W, Lm, Lp) centred in ``cols`` columns) falls below the plus band's mean over the W middle
    rows, within ``half_rows`` rows either way of the holdsite; in the image's units."""
    c0 = (cols - Lp - 2 * Lm) // 2 + Lm
    patch = sample_patch(image, x, y, angle_deg, (2 * half_rows + 1, cols))[:, c0:c0 + Lp]
    hw = (W - 1) // 2
    return float(patch[half_rows - hw:half_rows + hw + 1].mean() - patch.mean(axis=1).min())


# VisionTask::kVetoedScore: below any NCC less the jaw, section and footprint checks' mark-downs.
VETOED_SCORE = -10.0


def rescore(image, holdsites, f, keep: int | None = None, *, score: str | None = None,
            jaw_clearance: float = 0.0, section_rows=0, section_drop: float = 0.0, veto=()) -> list[dict]:
    """Candidates (dicts or Holdsite objects with x, y, angle_deg) re-ranked by the filter's
    score at their position and angle, best first (ties keep the PJ order). ``f``: a filter, or a
    list of them (a mixed bin's), a candidate then scored by the best of them. 8-bit images are
    scored by the controller's own C++ stage (so results match the cell), others by the twin.
    ``jaw_clearance`` > 0 (a height image's units): a candidate a filter finds a jaw band too high
    for scores 2 less by that filter (``jaws_clear``), as ``[rescore] jaw_clearance`` on a depth
    camera; ``section_rows`` > 0: one whose section does not go on that many rows either way
    (``section_continues``, ``section_drop`` in the image's units) scores 2 less, as ``[rescore]
    section_length`` (a list: each filter's, a mixed bin's filters being at their own scales).
    ``veto``: filters of parts the jaws cannot close on (``[rescore] veto_wide`` with both tools,
    docs/vision.md): a candidate that scores higher by one of them than by every filter of ``f``
    scores VETOED_SCORE and so ranks after every other (the cell gives it to the jaws only as a
    last resort, after an image where neither tool had a site). The veto reads no section or jaw check (a depth camera's: not in the cell)."""
    vetoes = list(veto) if isinstance(veto, (list, tuple)) else [veto]
    filters = list(f) if isinstance(f, (list, tuple)) else [f]
    if not filters:
        raise ValueError("rescore: no filter")
    rows_of = list(section_rows) if isinstance(section_rows, (list, tuple)) else [section_rows] * len(filters)
    if len(rows_of) != len(filters):
        raise ValueError(f"rescore: {len(rows_of)} section_rows for {len(filters)} filters")
    kind = score or filters[0].score
    img = np.asarray(image)
    fast = ([_core.Rescorer(q.template, kind) for q in filters]
            if img.dtype == np.uint8 and img.ndim == 2 and not jaw_clearance and not any(rows_of) else None)
    fast_veto = [_core.Rescorer(q.template, kind) for q in vetoes] if fast is not None else None
    out = []
    for i, h in enumerate(holdsites):
        d = h if isinstance(h, dict) else h.to_dict()
        d = dict(d)
        d["pj_rank"] = d.get("rank", i + 1)
        # Scored where the arm aims: the detector's refined centre when it has one.
        x, y = float(d.get("cx", d["x"])), float(d.get("cy", d["y"]))
        if fast is not None:
            d["score"] = max(r.score(np.ascontiguousarray(img), x, y, float(d["angle_deg"])) for r in fast)
        else:
            scores = []
            for q, half in zip(filters, rows_of):
                patch = sample_patch(img, x, y, d["angle_deg"], q.shape)
                v = score_patch(patch, q.template, kind)
                if jaw_clearance > 0 and not jaws_clear(patch, q, jaw_clearance):
                    v -= 2.0
                if half > 0 and not section_continues(img, x, y, d["angle_deg"], q, half, section_drop):
                    v -= 2.0
                scores.append(v)
            d["score"] = max(scores)
        if vetoes:
            if fast_veto is not None:  # the controller's own stage, as the filters' scores were
                other = max(r.score(np.ascontiguousarray(img), x, y, float(d["angle_deg"])) for r in fast_veto)
            else:
                other = max(score_patch(sample_patch(img, x, y, d["angle_deg"], q.shape), q.template, kind) for q in vetoes)
            if other > d["score"]:
                d["score"] = VETOED_SCORE
        out.append(d)
    out.sort(key=lambda d: (-d["score"], d["pj_rank"]))
    for r, d in enumerate(out):
        d["rank"] = r + 1
    return out[:keep] if keep else out


def detect(image, f: HoldsiteFilter | str, config=None, *, candidates: int = 10, pj_sizes: bool = False,
           keep: int | None = None, memory=None) -> list[dict]:
    """The hierarchical detector the cell runs with ``[rescore]``: the PJ filter proposes
    ``candidates`` holdsites, the matched filter re-ranks them. ``f``: a filter or its file."""
    from . import DetectorConfig
    from . import detect as pj_detect

    if not isinstance(f, HoldsiteFilter):
        f = load_filter(f)
    if not 1 <= candidates <= 16:
        raise ValueError(f"candidates must be in 1..16, got {candidates}")
    d = (config or DetectorConfig()).to_dict()
    d["S"] = candidates
    if pj_sizes:
        d.update(W=f.W, Lm=f.Lm, Lp=f.Lp)
    sites = pj_detect(image, DetectorConfig(**d), memory)
    return rescore(image, sites, f, keep)


# --- command line -------------------------------------------------------------------------------

def add_parser(sub) -> None:
    p = sub.add_parser("design-filter", help="render a part's holdsite pattern and size the PJ filter from it",
                       description="Render the holdsite pattern P of a part under a hand through the sim's image "
                                   "model, size the PJ filter (W, Lm, Lp) from it, and save both (JSON + PNG).")
    p.add_argument("--part", default="connecting_rod", help=f"one of {', '.join(SECTIONS)} (default connecting_rod)")
    p.add_argument("--hand", default="pj", help=f"one of {', '.join(HANDS)}: the jaws' model at its [arm] open_width (default pj); "
                                                 "vacuum: the cup's filter (lip size and thresholds) instead")
    p.add_argument("--pad", type=int, default=1, help="pixels of pattern around the PJ window (default 1)")
    p.add_argument("--out", default=None, help="filter file (default results/filters/PART.json)")
    p.add_argument("--json", action="store_true", help="print the design as JSON")
    p.set_defaults(func=run)


def run_cup(args) -> int:
    """design-filter --hand vacuum: the cup's filter (holdsite.cup_filter.design_cup)."""
    from .cup_filter import design_cup

    d = design_cup(args.part, args.hand)
    out = args.out or os.path.join("results", "filters", f"{args.part}-{args.hand}.json")
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    with open(out, "w", encoding="utf-8") as f:
        json.dump(d, f, indent=2)
        f.write("\n")
    if args.json:
        print(json.dumps({"file": out, **d}, indent=2))
    else:
        print(f"{d['part']} under the {d['hand']} cup at {d['mm_per_px']:.4f} mm/px: lip {d['lip']} px "
              f"(3 x 3 blocks of {d['block']} px); max_spread {d['max_spread']}, max_var {d['max_var']} "
              f"(the rendered top: spread {d['rendered']['spread']:.1f}, variance {d['rendered']['var']:.1f})")
        if not d["seals"]:
            print(f"the {d['part']}'s section deviates {d['deviation_mm']:.1f} mm from a plane under the lip, more than its "
                  f"{d['lip_compliance_mm']:.1f} mm compliance: no part of that type seals, the filter finds only flat faces")
        print(f"as controller keys: [detector] method = \"cup\", cup_lip = {d['lip']}, cup_max_spread = {d['max_spread']}, "
              f"cup_max_var = {d['max_var']}, cup_T = {d['T_gray']}"
              + (f", cup_part_length = {d['part_length']}" if d["part_length"] else "") + f", cup_max_slope = {d['max_slope']}"
              + f", cup_face_T = {d['face_T']}")
        print("written: " + out)
    return 0


def run(args) -> int:
    if args.pad < 0 or args.pad > 20:
        raise ValueError(f"--pad {args.pad}: expected 0..20")
    if HAND_MODELS.get(args.hand, {}).get("kind") == "vacuum":
        return run_cup(args)
    f = design(args.part, args.hand, pad=args.pad)
    out = args.out or os.path.join("results", "filters", f"{args.part}.json")
    written = save_filter(f, out)
    g = f.geometry
    summary = {"file": out, "png": written[1] if len(written) > 1 else None, "part": f.part, "hand": f.hand,
               "W": f.W, "Lm": f.Lm, "Lp": f.Lp, "mm_per_px": f.mm_per_px, "pattern_shape": list(f.shape),
               "rendered_width_px": g["rendered_width_px"]}
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"{f.part} with hand {f.hand}: section {g['width'] * 1e3:.0f} mm = {g['rendered_width_px']:.2f} px "
              f"rendered at {f.mm_per_px:.4f} mm/px; opening {g['opening'] * 1e3:.0f} mm, fingers "
              f"{g['finger_thickness'] * 1e3:.0f} × {g['finger_width'] * 1e3:.0f} mm")
        print(f"PJ filter (W, Lm, Lp) = ({f.W}, {f.Lm}, {f.Lp}) px; pattern {f.shape[0]}x{f.shape[1]} px")
        print("written: " + ", ".join(w for w in written if w))
    return 0
