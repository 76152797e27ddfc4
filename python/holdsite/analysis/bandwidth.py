"""Angular bandwidth of a PJ filter from white noise (paper Section VI-A-1, Table I, Fig. 6).

The method, exactly as ``paper/NOTES.md`` pins it:

* noise: independent integers uniform on 0..255 (seeded);
* 36 window centres on a 6×6 grid, spaced so that no two windows (at any rotation, with their
  bilinear neighbours) overlap;
* at each centre the filter is applied at 512 rotations θ_m = m·π/512, m = 0..511 (rotated
  coordinates, bilinear reads), weights as means;
* X_k = Σ_m f_m·e^(−2πikm/512), no normalisation; P_k = mean over the points of |X_k|², for
  k = 0..256 only (not doubled); harmonic k = k cycles per 180° of rotation;
* total = Σ_{k=0..256} P_k (DC included); BW90 = smallest k with Σ_{j≤k} P_j ≥ 0.9·total;
  power ratio = that sum / total; DC component = mean over the points of |X_0|;
* filters needed (Nyquist) = 2·BW90.

Besides the 36-point estimate we compute the *expected* spectrum (what infinitely many points
would give): for noise of variance σ², E|X_k|² = σ² Σ_pixels |Σ_m K_m(p)·e^(−2πikm/512)|², where
K_m is the rotated filter's kernel (the noise mean contributes nothing, the kernels sum to 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .window import Window, kernel_radius, rotated_kernels

N_ROTATIONS = 512
GRID = 6
DEFAULT_SEED = 1984
NOISE_VARIANCE = (256.0**2 - 1.0) / 12.0  # integers uniform on 0..255
MIN_SPACING = 32  # so that every Table I size shares one noise image and one set of points


@dataclass
class Spectrum:
    """Angular power spectrum of one filter, and the figures derived from it."""

    window: Window | None
    power: np.ndarray  # P_k, k = 0..n/2
    bw90: int
    power_ratio: float
    dc: float
    total: float
    n_rotations: int
    n_points: int
    seed: int | None
    expected_power: np.ndarray | None = None  # E[|X_k|²] for the same kernels (infinitely many points)
    expected_bw90: int | None = None
    expected_power_ratio: float | None = None
    expected_dc: float | None = None
    bw90_one_sided: int | None = None  # same criterion on the one-sided spectrum (0 < k < n/2 doubled)
    power_ratio_one_sided: float | None = None
    expected_bw90_one_sided: int | None = None
    expected_power_ratio_one_sided: float | None = None
    extra: dict = field(default_factory=dict)

    @property
    def filters_needed(self) -> int:
        return 2 * self.bw90

    def row(self) -> dict:
        """The pinned figures: what ``--json`` prints."""
        w = self.window
        return {
            "W": w.W if w else None, "Lm": w.Lm if w else None, "Lp": w.Lp if w else None,
            "bw90": int(self.bw90), "power_ratio": float(self.power_ratio), "dc": float(self.dc),
            "filters_needed": int(self.filters_needed),
        }

    def details(self) -> dict:
        """The row plus the cross-checks (expected spectrum, one-sided criterion)."""
        out = self.row()
        if self.expected_power is not None:
            out.update({"expected_bw90": int(self.expected_bw90),
                        "expected_power_ratio": float(self.expected_power_ratio),
                        "expected_dc": float(self.expected_dc)})
        if self.bw90_one_sided is not None:
            out.update({"bw90_one_sided": int(self.bw90_one_sided),
                        "power_ratio_one_sided": float(self.power_ratio_one_sided)})
        if self.expected_bw90_one_sided is not None:
            out.update({"expected_bw90_one_sided": int(self.expected_bw90_one_sided),
                        "expected_power_ratio_one_sided": float(self.expected_power_ratio_one_sided)})
        return out


def bw90_of(power: np.ndarray, fraction: float = 0.9) -> tuple[int, float]:
    """(smallest k with Σ_{j≤k} P_j ≥ fraction·total, that sum / total)."""
    power = np.asarray(power, dtype=np.float64)
    total = float(power.sum())
    if not total > 0.0:
        raise ValueError("the power spectrum is zero: the filter does not respond to the noise")
    cum = np.cumsum(power)
    k = int(np.argmax(cum >= fraction * total))
    return k, float(cum[k] / total)


def grid_spacing(radius: float) -> int:
    """Centre spacing of the 6×6 grid: the footprints (radius + bilinear neighbour) never touch."""
    return max(MIN_SPACING, 2 * kernel_radius(radius) + 2)


def noise_image(size: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, size=(size, size), dtype=np.int64).astype(np.float64)


def grid_centres(spacing: int, grid: int = GRID) -> np.ndarray:
    """(grid², 2) integer (cx, cy) centres."""
    c = spacing // 2 + spacing * np.arange(grid)
    cy, cx = np.meshgrid(c, c, indexing="ij")
    return np.stack([cx.ravel(), cy.ravel()], axis=1)


def angular_signals(kernels: np.ndarray, image: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """f[point, m] = Σ K_m · image patch at the point; kernels (n, 2R+1, 2R+1)."""
    n, size, _ = kernels.shape
    R = size // 2
    patches = np.stack([image[cy - R:cy + R + 1, cx - R:cx + R + 1].ravel() for cx, cy in centres])
    return patches @ kernels.reshape(n, -1).T


def spectrum_of_taps(u, v, w, *, window: Window | None = None, seed: int = DEFAULT_SEED,
                     n_rotations: int = N_ROTATIONS, grid: int = GRID, expected: bool = True) -> Spectrum:
    """The Section VI-A-1 measurement for any set of taps (u, v, weight)."""
    if n_rotations < 2 or n_rotations % 2:
        raise ValueError(f"n_rotations must be even and >= 2, got {n_rotations}")
    radius = float(np.max(np.hypot(u, v))) if np.size(u) else 0.0
    R = kernel_radius(radius)
    spacing = grid_spacing(radius)
    image = noise_image(spacing * grid, seed)
    centres = grid_centres(spacing, grid)
    thetas = np.arange(n_rotations) * math.pi / n_rotations
    K = rotated_kernels(np.asarray(u, float), np.asarray(v, float), np.asarray(w, float), thetas, R=R)
    f = angular_signals(K, image, centres)  # (points, rotations)
    X = np.fft.fft(f, axis=1)
    half = n_rotations // 2
    P = np.mean(np.abs(X[:, :half + 1]) ** 2, axis=0)
    bw, ratio = bw90_of(P)
    spec = Spectrum(window=window, power=P, bw90=bw, power_ratio=ratio, dc=float(np.mean(np.abs(X[:, 0]))),
                    total=float(P.sum()), n_rotations=n_rotations, n_points=len(centres), seed=seed)
    spec.extra["signals"] = f
    one_sided = P.copy()
    one_sided[1:half] *= 2.0
    spec.bw90_one_sided, spec.power_ratio_one_sided = bw90_of(one_sided)
    if expected:
        Khat = np.fft.fft(K.reshape(n_rotations, -1), axis=0)[:half + 1]
        EP = NOISE_VARIANCE * np.sum(np.abs(Khat) ** 2, axis=1)
        ebw, eratio = bw90_of(EP)
        spec.expected_power = EP
        spec.expected_bw90 = ebw
        spec.expected_power_ratio = eratio
        # X_0 is a sum of many independent terms, close to Gaussian: E|X_0| = sqrt(2·E[X_0²]/π).
        spec.expected_dc = math.sqrt(2.0 * EP[0] / math.pi)
        e1 = EP.copy()
        e1[1:half] *= 2.0
        spec.expected_bw90_one_sided, spec.expected_power_ratio_one_sided = bw90_of(e1)
    return spec


def spectrum(window: Window, *, seed: int = DEFAULT_SEED, n_rotations: int = N_ROTATIONS,
             grid: int = GRID, expected: bool = True) -> Spectrum:
    u, v, w = window.taps()
    return spectrum_of_taps(u, v, w, window=window, seed=seed, n_rotations=n_rotations, grid=grid,
                            expected=expected)


def table(windows, *, seed: int = DEFAULT_SEED, n_rotations: int = N_ROTATIONS) -> list[Spectrum]:
    return [spectrum(w, seed=seed, n_rotations=n_rotations) for w in windows]


def seed_spread(window: Window, seeds) -> dict:
    """BW90 and power ratio over several seeds (how much 36 points scatter)."""
    specs = [spectrum(window, seed=s, expected=False) for s in seeds]
    bws = [s.bw90 for s in specs]
    ratios = [s.power_ratio for s in specs]
    return {"seeds": list(seeds), "bw90": bws, "power_ratio": ratios}


# ---------------------------------------------------------------------------------------------
# Output


def format_table(specs: list[Spectrum]) -> str:
    head = (f"{'(W,Lm,Lp)':>10} {'BW90':>5} {'ratio %':>8} {'DC':>9} {'filters':>8}"
            f" | {'E[BW90]':>7} {'E ratio %':>9} {'E[DC]':>9} | {'1-sided BW90':>12} {'ratio %':>8} {'E':>3}")
    lines = [head, "-" * len(head)]
    for s in specs:
        lines.append(f"{str(s.window):>10} {s.bw90:>5d} {100 * s.power_ratio:>8.2f} {s.dc:>9.1f} {s.filters_needed:>8d}"
                     f" | {s.expected_bw90:>7d} {100 * s.expected_power_ratio:>9.2f} {s.expected_dc:>9.1f}"
                     f" | {s.bw90_one_sided:>12d} {100 * s.power_ratio_one_sided:>8.2f} {s.expected_bw90_one_sided:>3d}")
    return "\n".join(lines)


def markdown_table(specs: list[Spectrum]) -> str:
    lines = ["| (W, L_m, L_p) | BW90 (cycles / 180°) | power ratio (%) | DC component (magnitude) "
             "| filters needed (2·BW90) | expected BW90 | expected ratio (%) | expected DC "
             "| one-sided BW90 | one-sided ratio (%) | expected one-sided BW90 |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for s in specs:
        lines.append(f"| {s.window} | {s.bw90} | {100 * s.power_ratio:.2f} | {s.dc:.1f} | {s.filters_needed} "
                     f"| {s.expected_bw90} | {100 * s.expected_power_ratio:.2f} | {s.expected_dc:.1f} "
                     f"| {s.bw90_one_sided} | {100 * s.power_ratio_one_sided:.2f} | {s.expected_bw90_one_sided} |")
    return "\n".join(lines)


def plot_spectra(specs: list[Spectrum], path, *, kmax: int = 24, title: str | None = None) -> None:
    """Fig. 6 style: P_k in linear-log scale, one panel per filter (up to 4 a figure)."""
    from ._plot import plt

    n = len(specs)
    cols = 2 if n > 1 else 1
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 3.4 * rows), squeeze=False)
    for ax, s, letter in zip(axes.ravel(), specs, "abcdefghijklmnopqrstuvwxyz"):
        k = np.arange(min(kmax, len(s.power) - 1) + 1)
        ax.semilogy(k, s.power[k], "o-", ms=3, label="36 points (measured)")
        if s.expected_power is not None:
            ax.semilogy(k, s.expected_power[k], "--", color="0.4", lw=1, label="expected (∞ points)")
        ax.axvline(s.bw90, color="tab:red", lw=1, ls=":", label=f"BW90 = {s.bw90} ({100 * s.power_ratio:.1f} %)")
        ax.set_title(f"({letter}) {s.window}")
        ax.set_xlabel("harmonic k (cycles per 180° of rotation)")
        ax.set_ylabel("power P_k")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_table(specs: list[Spectrum], path) -> None:
    """BW90 and the power ratio of every size, as bars."""
    from ._plot import plt

    labels = [str(s.window) for s in specs]
    x = np.arange(len(specs))
    fig, ax1 = plt.subplots(figsize=(11, 3.8))
    ax1.bar(x, [s.bw90 for s in specs], color="tab:blue", alpha=0.7, label="BW90 (36 points)")
    ax1.plot(x, [s.expected_bw90 for s in specs], "k_", ms=14, mew=2, label="expected BW90")
    ax1.set_ylabel("BW90 (cycles / 180°)")
    ax1.set_xticks(x, labels, rotation=60, fontsize=8)
    ax2 = ax1.twinx()
    ax2.plot(x, [100 * s.power_ratio for s in specs], "o", color="tab:orange", label="power ratio (%)")
    ax2.set_ylabel("power within BW90 (%)")
    ax2.set_ylim(88, 100)
    h1, l1 = ax1.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax1.legend(h1 + h2, l1 + l2, fontsize=8, loc="upper right")
    ax1.set_title("Angular bandwidth of the 24 Table I filters (pseudo-white noise, 36 points, 512 rotations)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def docs_section(specs: list[Spectrum], *, seed: int, command: str, plots: list[str]) -> str:
    """The ``bandwidth`` section of docs/results.md, every figure taken from ``specs``."""
    by = {s.window.astuple(): s for s in specs}
    rod = by.get((9, 4, 7))
    bws = sorted({s.bw90 for s in specs})
    agree = sum(1 for s in specs if s.bw90 == s.expected_bw90)
    differ = [s for s in specs if s.bw90 != s.expected_bw90]
    differ_text = ("; where they differ, " + ", ".join(
        f"{s.window} (36 points: BW90 = {s.bw90} at {100 * s.power_ratio:.2f} %; expected: {s.expected_bw90}, "
        f"its harmonics up to {s.bw90} holding {100 * np.sum(s.expected_power[:s.bw90 + 1]) / np.sum(s.expected_power):.2f} %)"
        for s in differ) + ": a size near the 90 % line, where the scatter of a 36-point estimate decides") if differ else ""
    lines = [
        "## Angular bandwidth of the PJ filter (Section VI-A-1, Table I, Fig. 6)",
        "",
        f"Regenerate: `{command}` (about a second; seed {seed}; plots in "
        + ", ".join(f"`{p}`" for p in plots) + ").",
        "",
        "Method, as `paper/NOTES.md` pins it: integer noise uniform on 0..255; 36 window centres on a "
        "6×6 grid spaced so that no two windows overlap at any rotation; at each, the filter (weights "
        "are means: +1/(W·L_p) on the plus band, −1/(2·W·L_m) on the minus bands, one tap per pixel "
        "centre) at 512 rotations θ_m = m·π/512 with bilinear reads; X_k the unnormalised DFT over m; "
        "P_k the mean of |X_k|² over the points for k = 0..256 (not doubled); BW90 the smallest k whose "
        "cumulative power reaches 90 % of the total (DC included); power ratio that share; DC the mean "
        "of |X_0|; filters needed = 2·BW90. Harmonic k is k cycles per 180° of rotation.",
        "",
        "The *expected* columns are the same figures for the exact expected spectrum (infinitely many "
        "points): E|X_k|² = σ²·Σ_pixels |Σ_m K_m(p)e^(−2πikm/512)|² with K_m the rotated filter's "
        "bilinear kernel and σ² = (256²−1)/12; expected DC = √(2·E|X_0|²/π). The *one-sided* columns "
        "apply the 90 % criterion to the one-sided spectrum (P_k doubled for 0 < k < 256, as the "
        "power at k and 512−k belong to the same harmonic).",
        "",
        markdown_table(specs),
        "",
        "What we measured:",
        "",
    ]
    if rod is not None:
        lines.append(
            f"- Connecting-rod filter (9,4,7): BW90 = {rod.bw90} cycle(s) per 180° holding "
            f"{100 * rod.power_ratio:.1f} % of the power (expected spectrum: BW90 = {rod.expected_bw90}, "
            f"{100 * rod.expected_power_ratio:.1f} %), DC component {rod.dc:.0f}, so 2·BW90 = "
            f"{rod.filters_needed} filters by the pinned definition. DC alone holds "
            f"{100 * rod.power[0] / rod.total:.1f} % of the (not doubled) total, harmonic 1 "
            f"{100 * rod.power[1] / rod.total:.1f} %.")
    lines += [
        f"- Over the 24 sizes BW90 takes the values {', '.join(map(str, bws))}; the 36-point estimate "
        f"agrees with the expected spectrum's BW90 for {agree} of {len(specs)} sizes{differ_text}.",
        "- Mean BW90 by width: " + ", ".join(
            f"W = {w}: {np.mean([s.bw90 for s in specs if s.window.W == w]):.2f}"
            for w in sorted({s.window.W for s in specs})) + ". Narrow windows have the wider angular "
        "bandwidth, as the paper's Fig. 7 argument (a wider window averages over a wider angular "
        "sector) predicts.",
    ]
    if rod is not None:
        spread = seed_spread(rod.window, range(10))
        lines.append(f"- Scatter of the 36-point estimate: over seeds 0–9, (9,4,7) gives BW90 "
                     f"{'/'.join(str(b) for b in sorted(set(spread['bw90'])))} and power ratios "
                     f"{100 * min(spread['power_ratio']):.1f}–{100 * max(spread['power_ratio']):.1f} %.")
    if rod is not None and len(rod.power) > 20:
        lines.append(f"- All are low-pass: for (9,4,7), P_20 is {10 * np.log10(rod.power[0] / rod.power[20]):.0f} dB "
                     "below P_0 (`bandwidth_fig6.png`, linear-log like the paper's Fig. 6).")
    one = sum(1 for s in specs if (s.bw90_one_sided or 0) > s.bw90)
    lines += [
        "",
        "Beside the paper:",
        "",
        "- Table I's figures are withheld from our copy, so there is nothing to set "
        "ours against row by row. The text says the bandwidth is \"limited for practical values to the "
        "range 1–2 cycles per 360°\" and that the connecting-rod and yoke filters have \"a bandwidth of "
        "two cycles per revolution\", hence four filters. Our harmonic 1 (one cycle per 180°) *is* two "
        "cycles per revolution, so our BW90 = 1 for (9,4,7) is the paper's figure in the paper's units. "
        "`paper/NOTES.md` adds that 2·BW90 \"for the connecting-rod filter gives 4\"; by its own pinned "
        "definition we measure BW90 = " + (f"{rod.bw90} ({100 * rod.power_ratio:.1f} %), i.e. {rod.filters_needed} filters" if rod else "n/a")
        + ", not 4. Four comes out (a) if the paper's \"cycles per 360°\" is read literally: harmonic 1 per 180° is "
        "two cycles per revolution, and 2 × 2 = 4; or (b) with the one-sided spectrum (P_k doubled for "
        "0 < k < 256, the power at k and 512 − k being one harmonic), whose expected BW90 for (9,4,7) is "
        + (f"{rod.expected_bw90_one_sided} ({100 * rod.expected_power_ratio_one_sided:.1f} %), while this seed's "
           f"36-point one-sided estimate is {rod.bw90_one_sided} ({100 * rod.power_ratio_one_sided:.1f} %)" if rod else "n/a")
        + ". The pinned definition weights DC against one of the two halves of each harmonic, which "
        "favours a small BW90. Either way four filters are what the detector needs: two 90° apart "
        "cannot tell θ from −θ (the sign ambiguity the paper resolves with the 45°/135° pair). "
        f"The one-sided criterion gives a larger BW90 than the pinned one for {one} of {len(specs)} sizes.",
        "- The size list printed under Table I is kept as printed. Two entries break the regular "
        "6 × 4 pattern of the list and are probably scan slips: (9,5,5) where the row has "
        "(7,5,9), (5,5,9), (3,5,9), and (3,5,5) where the row has (9,3,5), (7,3,5), (5,3,5).",
        "- The paper's earlier paragraph mentions 180 rotations at 1°; we follow the procedure "
        "paragraph (512 rotations), as NOTES.md says.",
    ]
    return "\n".join(lines)
