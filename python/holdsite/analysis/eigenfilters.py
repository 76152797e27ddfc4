"""Eigenfilters: the effective dimension of a filter's rotated copies (Sections IV-B, VI-A-2).

The paper: "a filter corresponding to a parallel-jaw gripper is copied 360 times with one degree
of rotation ... when the space is orthogonalized, the actual space dimension, and thereby the
minimum number of (eigen) filters, may be found." Each copy is the rotated window's kernel K_θ
(its taps read bilinearly, ``window.rotated_kernels``: exactly the linear functional the
detector's 45°/135° pass applies to the image), flattened to a vector; the SVD of the stack
gives singular values σ_i, the energy of basis filter i is σ_i², and we count the basis filters
that hold 90 % and 99 % of Σσ².

Relation to the bandwidth analysis: the Gram matrix K Kᵀ of copies evenly spaced over a full
turn is (nearly) circulant, its eigenvalues are the angular power spectrum, and each harmonic
k > 0 contributes a cos/sin pair of eigenfilters. A filter whose angular spectrum held only
harmonics 0 and 1 would have exactly three eigenfilters.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .window import Window, kernel_radius, rotated_kernels


@dataclass
class EigenResult:
    window: Window | None
    n_rotations: int
    singular_values: np.ndarray  # descending
    basis: np.ndarray  # (k, S, S) first eigenfilters (unit vectors)

    @property
    def energy(self) -> np.ndarray:
        e = self.singular_values ** 2
        return e / e.sum()

    def count(self, fraction: float) -> int:
        """Fewest basis filters whose energy reaches ``fraction`` of the total."""
        cum = np.cumsum(self.energy)
        return int(np.argmax(cum >= fraction - 1e-12)) + 1

    @property
    def n90(self) -> int:
        return self.count(0.90)

    @property
    def n99(self) -> int:
        return self.count(0.99)

    def rank(self, rtol: float = 1e-9) -> int:
        s = self.singular_values
        return int(np.sum(s > rtol * s[0])) if s.size and s[0] > 0 else 0

    def row(self, k: int = 8) -> dict:
        w = self.window
        return {"W": w.W if w else None, "Lm": w.Lm if w else None, "Lp": w.Lp if w else None,
                "rotations": self.n_rotations, "n90": self.n90, "n99": self.n99,
                "energy": [float(x) for x in self.energy[:k]],
                "singular_values": [float(x) for x in self.singular_values[:k]]}


def analyse_taps(u, v, w, *, window: Window | None = None, n_rotations: int = 360,
                 span_deg: float = 360.0, keep: int = 8) -> EigenResult:
    """SVD of ``n_rotations`` copies of the taps, evenly spaced over ``span_deg`` degrees."""
    if n_rotations < 2:
        raise ValueError(f"n_rotations must be >= 2, got {n_rotations}")
    u, v, w = (np.asarray(a, dtype=np.float64) for a in (u, v, w))
    R = kernel_radius(float(np.max(np.hypot(u, v))) if u.size else 0.0)
    thetas = np.arange(n_rotations) * math.radians(span_deg) / n_rotations
    K = rotated_kernels(u, v, w, thetas, R=R)
    A = K.reshape(n_rotations, -1)
    _, s, vt = np.linalg.svd(A, full_matrices=False)
    size = 2 * R + 1
    return EigenResult(window=window, n_rotations=n_rotations, singular_values=s,
                       basis=vt[:keep].reshape(-1, size, size))


def analyse(window: Window, *, n_rotations: int = 360, span_deg: float = 360.0) -> EigenResult:
    u, v, w = window.taps()
    return analyse_taps(u, v, w, window=window, n_rotations=n_rotations, span_deg=span_deg)


# ---------------------------------------------------------------------------------------------


def format_table(results: list[EigenResult]) -> str:
    head = f"{'(W,Lm,Lp)':>10} {'n90':>4} {'n99':>4}   energy share of basis filters 1..6 (%)"
    lines = [head, "-" * (len(head) + 8)]
    for r in results:
        shares = " ".join(f"{100 * e:6.2f}" for e in r.energy[:6])
        lines.append(f"{str(r.window):>10} {r.n90:>4d} {r.n99:>4d}   {shares}")
    return "\n".join(lines)


def markdown_table(results: list[EigenResult]) -> str:
    lines = ["| (W, L_m, L_p) | filters for 90 % | filters for 99 % | energy of basis filters 1–6 (%) |",
             "|---|---:|---:|---|"]
    for r in results:
        lines.append(f"| {r.window} | {r.n90} | {r.n99} | " + ", ".join(f"{100 * e:.1f}" for e in r.energy[:6]) + " |")
    return "\n".join(lines)


def plot(result: EigenResult, path, *, show: int = 30) -> None:
    from ._plot import plt

    fig = plt.figure(figsize=(11, 4.6))
    gs = fig.add_gridspec(2, 5, width_ratios=[2.2, 2.2, 1, 1, 1])
    ax = fig.add_subplot(gs[:, :2])
    n = min(show, result.energy.size)
    i = np.arange(1, n + 1)
    ax.semilogy(i, result.energy[:n], "o-", ms=3, label="energy share σ_i² / Σσ²")
    ax.set_xlabel("basis filter i")
    ax.set_ylabel("energy share")
    ax.grid(True, which="both", alpha=0.3)
    ax2 = ax.twinx()
    ax2.plot(i, 100 * np.cumsum(result.energy[:n]), "s-", ms=3, color="tab:orange", label="cumulative (%)")
    for level, k in ((90, result.n90), (99, result.n99)):
        ax2.axhline(level, color="0.5", lw=0.8, ls=":")
        ax2.annotate(f"{level} %: {k} filters", (k, level), textcoords="offset points", xytext=(6, -12), fontsize=8)
    ax2.set_ylabel("cumulative energy (%)")
    ax2.set_ylim(0, 101)
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, fontsize=8, loc="center right")
    ax.set_title(f"{result.window}: SVD of {result.n_rotations} rotated copies")
    for j in range(min(6, result.basis.shape[0])):
        axj = fig.add_subplot(gs[j // 3, 2 + j % 3])
        b = result.basis[j]
        lim = np.max(np.abs(b)) or 1.0
        axj.imshow(b, cmap="RdBu_r", vmin=-lim, vmax=lim)
        axj.set_title(f"#{j + 1}: {100 * result.energy[j]:.1f} %", fontsize=8)
        axj.set_xticks([])
        axj.set_yticks([])
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_table(results: list[EigenResult], path) -> None:
    from ._plot import plt

    x = np.arange(len(results))
    fig, ax = plt.subplots(figsize=(11, 3.6))
    ax.bar(x - 0.2, [r.n90 for r in results], width=0.4, label="basis filters for 90 % of the energy")
    ax.bar(x + 0.2, [r.n99 for r in results], width=0.4, label="for 99 %")
    ax.set_xticks(x, [str(r.window) for r in results], rotation=60, fontsize=8)
    ax.set_ylabel("eigenfilters")
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Eigenfilters of the 24 Table I sizes (360 copies at 1°)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def docs_section(results: list[EigenResult], focus: EigenResult, *, command: str, plots: list[str]) -> str:
    r = focus
    n90s = [x.n90 for x in results]
    n99s = [x.n99 for x in results]
    e = r.energy
    lines = [
        "## Eigenfilters (Sections IV-B, VI-A-2)",
        "",
        f"Regenerate: `{command}` (a few seconds; plots in " + ", ".join(f"`{p}`" for p in plots) + ").",
        "",
        f"Method: each filter is copied {r.n_rotations} times, {360 / r.n_rotations:g}° apart over a full turn "
        "(the paper's example); each copy is the rotated window's bilinear kernel (the weights the "
        "detector's rotated pass applies to the pixels), flattened to a vector; the stack is "
        "orthogonalised by SVD; basis filter i carries energy σ_i². We count the fewest basis filters "
        "holding 90 % and 99 % of Σσ².",
        "",
        markdown_table(results),
        "",
        "What we measured:",
        "",
        f"- Connecting-rod filter {r.window}: {r.n90} basis filters hold 90 % of the energy "
        f"({100 * np.sum(e[:r.n90]):.1f} %), {r.n99} hold 99 %. The first three carry "
        f"{100 * e[0]:.1f} %, {100 * e[1]:.1f} % and {100 * e[2]:.1f} % "
        f"({100 * np.sum(e[:3]):.1f} % together); the second and third are the cos 2θ / sin 2θ pair "
        "(harmonic 1 of the bandwidth analysis), the first the rotation-invariant part (harmonic 0).",
        f"- Over the 24 sizes: 90 % needs {min(n90s)}–{max(n90s)} basis filters, 99 % needs "
        f"{min(n99s)}–{max(n99s)}.",
        "",
        "Beside the paper: it reports that \"four (eigen) filters prove sufficient for a two degree "
        "angular resolution, and two of them already yield a practically useful similarity measure\". "
        "That criterion is task performance (angle error, detection), not energy, so the counts are "
        "not the same measure. By energy, " + f"{r.n90}" + " basis filters reach 90 % for " + f"{r.window}"
        + ", in line with the paper's four. Four filters evenly spaced over 180° (0°, 45°, 90°, 135°, the "
        "detector's) sample harmonics 0 and 1 exactly and alias the rest; the harmonic-0/1 triple "
        "(basis filters 1–3 in the plot: a ring, and a cos 2θ / sin 2θ pair) is what the steerable "
        "estimate assumes. "
        "See the `angles` section for the angle error those four filters give.",
    ]
    return "\n".join(lines)
