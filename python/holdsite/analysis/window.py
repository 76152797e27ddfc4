"""PJ filter windows as sets of weighted taps, rotated and read bilinearly (NumPy).

The conventions are those of ``include/holdsite/orientation.hpp``: tap (u, v) of the window, u
along the jaws' closing direction and v across it, one tap per pixel centre, is read at

    (x, y) = (cx, cy) + u·(cos θ, sin θ) + v·(−sin θ, cos θ)

with x the column, y the row (rows point down), θ from +x towards +y. Weights are means
(``paper/NOTES.md``): +1/(W·L_p) on the plus band |u| ≤ (L_p−1)/2, −1/(2·W·L_m) on the two minus
bands beyond it, so a uniform patch gives 0 and the value is in gray levels.

A rotated window read with bilinear interpolation is a linear functional of the image; its
*kernel* K_θ (the taps' bilinear weights splatted onto the pixel grid) is what the image is
dotted with. The bandwidth and eigenfilter analyses are both computed from these kernels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# The 24 (W, L_m, L_p) triples listed under Table I of the paper, in the order printed there.
# Two look like scan slips of a regular 6 × 4 pattern ((9,5,5) for (9,5,9), (3,5,5) for (3,3,5));
# we keep them as printed and say so in docs/results.md.
TABLE_I_SIZES: tuple[tuple[int, int, int], ...] = (
    (9, 4, 9), (7, 4, 9), (5, 4, 9), (3, 4, 9),
    (9, 3, 7), (7, 3, 7), (5, 3, 7), (3, 3, 7),
    (9, 2, 5), (7, 2, 5), (5, 2, 5), (3, 2, 5),
    (9, 5, 5), (7, 5, 9), (5, 5, 9), (3, 5, 9),
    (9, 4, 7), (7, 4, 7), (5, 4, 7), (3, 4, 7),
    (9, 3, 5), (7, 3, 5), (5, 3, 5), (3, 5, 5),
)

# The paper's Fig. 6 panels (a)–(d).
FIG6_SIZES: tuple[tuple[int, int, int], ...] = ((7, 4, 9), (7, 5, 9), (9, 3, 7), (9, 4, 7))

CONNECTING_ROD = (9, 4, 7)  # the project's default detector window


@dataclass(frozen=True)
class Window:
    """A PJ window (W, L_m, L_p) in input pixels."""

    W: int
    Lm: int
    Lp: int

    def __post_init__(self) -> None:
        for name in ("W", "Lm", "Lp"):
            value = getattr(self, name)
            if not isinstance(value, (int, np.integer)) or isinstance(value, bool):
                raise ValueError(f"{name} must be an integer, got {value!r}")
        if self.W < 1 or self.W % 2 == 0:
            raise ValueError(f"W must be odd and >= 1, got {self.W}")
        if self.Lp < 1 or self.Lp % 2 == 0:
            raise ValueError(f"Lp must be odd and >= 1, got {self.Lp}")
        if self.Lm < 1:
            raise ValueError(f"Lm must be >= 1, got {self.Lm}")
        if self.W > 99 or self.Lm > 99 or self.Lp > 99:
            raise ValueError(f"window ({self.W},{self.Lm},{self.Lp}) is implausibly large (each value <= 99)")

    @property
    def half_length(self) -> int:
        return self.Lm + (self.Lp - 1) // 2

    @property
    def half_width(self) -> int:
        return (self.W - 1) // 2

    @property
    def half_plus(self) -> int:
        return (self.Lp - 1) // 2

    @property
    def radius(self) -> float:
        """Distance from the centre to the farthest tap."""
        return math.hypot(self.half_length, self.half_width)

    def astuple(self) -> tuple[int, int, int]:
        return (self.W, self.Lm, self.Lp)

    def __str__(self) -> str:
        return f"({self.W},{self.Lm},{self.Lp})"

    def taps(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(u, v, weight) of every tap, 1-D float64 arrays; weights are means (sum 0)."""
        hl, hw, hp = self.half_length, self.half_width, self.half_plus
        v, u = np.meshgrid(np.arange(-hw, hw + 1), np.arange(-hl, hl + 1), indexing="ij")
        u = u.ravel().astype(np.float64)
        v = v.ravel().astype(np.float64)
        plus = np.abs(u) <= hp
        w = np.where(plus, 1.0 / (self.W * self.Lp), -1.0 / (2.0 * self.W * self.Lm))
        return u, v, w


def parse_window(text: str, *, what: str = "--filter") -> Window:
    """``"9,4,7"`` → Window(9, 4, 7); a ValueError naming the input otherwise."""
    parts = [p.strip() for p in str(text).replace("(", "").replace(")", "").split(",")]
    if len(parts) != 3 or not all(p.lstrip("+").isdigit() for p in parts):
        raise ValueError(f"{what} {text!r}: expected three positive integers W,Lm,Lp such as 9,4,7")
    try:
        return Window(*(int(p) for p in parts))
    except ValueError as exc:
        raise ValueError(f"{what} {text!r}: {exc}") from None


def kernel_radius(radius: float) -> int:
    """Half-size of a kernel array that holds every bilinear read of taps within ``radius``."""
    return int(math.ceil(radius)) + 1


def rotated_kernels(u: np.ndarray, v: np.ndarray, w: np.ndarray, thetas: np.ndarray,
                    R: int | None = None) -> np.ndarray:
    """Kernels K_θ of the taps rotated by each θ (radians), read bilinearly.

    Returns an array (len(thetas), 2R+1, 2R+1), index [m, R + dy, R + dx]: the response at centre
    (cx, cy) is Σ K_θ[R+dy, R+dx] · image[cy+dy, cx+dx].
    """
    thetas = np.atleast_1d(np.asarray(thetas, dtype=np.float64))
    if R is None:
        R = kernel_radius(float(np.max(np.hypot(u, v))) if u.size else 0.0)
    size = 2 * R + 1
    c = np.cos(thetas)[:, None]
    s = np.sin(thetas)[:, None]
    ox = u[None, :] * c - v[None, :] * s
    oy = u[None, :] * s + v[None, :] * c
    x0 = np.floor(ox)
    y0 = np.floor(oy)
    fx = ox - x0
    fy = oy - y0
    ix = x0.astype(np.int64) + R
    iy = y0.astype(np.int64) + R
    if ix.min() < 0 or iy.min() < 0 or ix.max() + 1 >= size or iy.max() + 1 >= size:
        raise ValueError(f"kernel half-size R={R} is too small for these taps")
    n = thetas.size
    K = np.zeros((n, size * size), dtype=np.float64)
    rows = np.broadcast_to(np.arange(n)[:, None], ix.shape)
    for dx, dy, wt in ((0, 0, (1 - fx) * (1 - fy)), (1, 0, fx * (1 - fy)),
                       (0, 1, (1 - fx) * fy), (1, 1, fx * fy)):
        np.add.at(K, (rows, (iy + dy) * size + (ix + dx)), w[None, :] * wt)
    return K.reshape(n, size, size)


def window_kernels(window: Window, thetas: np.ndarray, R: int | None = None) -> np.ndarray:
    u, v, w = window.taps()
    return rotated_kernels(u, v, w, thetas, R=R)


def bilinear_read(image: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear interpolation of ``image`` at (x, y) (column, row); every read must be inside."""
    image = np.asarray(image, dtype=np.float64)
    x0 = np.floor(x).astype(np.int64)
    y0 = np.floor(y).astype(np.int64)
    if x0.min() < 0 or y0.min() < 0 or x0.max() + 1 >= image.shape[1] or y0.max() + 1 >= image.shape[0]:
        raise ValueError("bilinear read outside the image")
    fx = x - x0
    fy = y - y0
    return ((1 - fx) * (1 - fy) * image[y0, x0] + fx * (1 - fy) * image[y0, x0 + 1]
            + (1 - fx) * fy * image[y0 + 1, x0] + fx * fy * image[y0 + 1, x0 + 1])


def rotated_response_direct(image: np.ndarray, window: Window, cx: int, cy: int, theta: float) -> float:
    """The window's response at one centre and angle (radians) by summing bilinear reads tap by tap.

    The slow, obvious twin of ``rotated_kernels`` (used by the tests).
    """
    u, v, w = window.taps()
    c, s = math.cos(theta), math.sin(theta)
    x = cx + u * c - v * s
    y = cy + u * s + v * c
    return float(np.sum(w * bilinear_read(image, x, y)))
