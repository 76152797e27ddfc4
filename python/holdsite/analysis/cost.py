"""Cost model: measured time against window size M and image size N (paper Eq. 10).

Eq. 10: naive matching of an M×M pattern in an N×N image costs L = c·M⁵·N² — about M³ filters
(pitch, yaw, roll) each of M²N² multiply-adds. The PJ filter with running sums (Eqs. 21–27)
costs a constant per pixel whatever the window size. Timed here, in one process:

* ``running sums``: ``holdsite.pj_response`` at 0° (C++, integral image, stride 1);
* ``detector``: ``holdsite.Detector.detect`` at stride 1 (R0 and R90 by running sums, peaks, and
  the 45°/135° rotated pass at the S = 5 peaks, whose cost does grow with M², at 5 points);
* ``float direct``: an M×M float32 correlation by M² shifted multiply-adds in NumPy — the
  direct algorithm of a float filter such as OpenCV's ``filter2D`` for small kernels (OpenCV's
  Python module is not available here, so this is our float baseline, not OpenCV itself);
* ``float FFT``: the same correlation through ``numpy.fft`` (the route ``filter2D`` takes for
  large kernels): N² log N, flat in M;
* ``naive matching``: M³ different M×M float32 filters over the image, every multiply-add of
  Eq. 10 done, as one matrix product per chunk of filters (image windows × filter bank).

Every timed result is checked against another method in the same run (sanity checks), and the
exponents a, b of t ≈ k·M^a·N^b are fitted by least squares in log space.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ._blas import single_thread_blas

METHODS = ("running sums", "detector", "float direct", "float FFT", "naive matching")


def default_grid() -> dict:
    return {"sizes": [5, 9, 13, 17, 25, 33], "images": [64, 128, 256, 512],
            "naive_sizes": [5, 9, 13, 17, 21, 25], "naive_images": [48, 64, 96]}


def quick_grid() -> dict:
    return {"sizes": [5, 9, 13], "images": [48, 64], "naive_sizes": [3, 5], "naive_images": [24, 32]}


def window_for(M: int) -> tuple[int, int, int]:
    """A square M×M PJ window (W, L_m, L_p) = (M, L_m, M − 2·L_m), L_m ≈ M/4."""
    if M < 3 or M % 2 == 0:
        raise ValueError(f"window size M must be odd and >= 3, got {M}")
    Lm = max(1, int(round(M / 4)))
    return (M, Lm, M - 2 * Lm)


def pj_kernel(M: int) -> np.ndarray:
    """The 0° PJ window as an M×M float32 kernel (rows = across, columns = along the closing axis)."""
    W, Lm, Lp = window_for(M)
    k = np.full((W, M), -1.0 / (2 * W * Lm), dtype=np.float64)
    k[:, Lm:Lm + Lp] = 1.0 / (W * Lp)
    return k.astype(np.float32)


def correlate_direct(image: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """Valid-region correlation, out[y, x] = Σ k[i, j]·image[y + i, x + j], float32, M² multiply-adds."""
    kh, kw = kernel.shape
    H, W = image.shape
    out = np.zeros((H - kh + 1, W - kw + 1), dtype=np.float32)
    for i in range(kh):
        for j in range(kw):
            out += kernel[i, j] * image[i:i + H - kh + 1, j:j + W - kw + 1]
    return out


def correlate_fft(image: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """The same valid-region correlation through the FFT."""
    kh, kw = kernel.shape
    H, W = image.shape
    F = np.fft.rfft2(image, s=(H, W))
    K = np.fft.rfft2(kernel[::-1, ::-1], s=(H, W))
    full = np.fft.irfft2(F * K, s=(H, W))
    return full[kh - 1:H, kw - 1:W].astype(np.float32)


def naive_bank(M: int, seed: int = 0) -> np.ndarray:
    """M³ distinct M×M filters (the count of Eq. 10), float32, shape (M², M³)."""
    rng = np.random.default_rng(seed)
    return rng.standard_normal((M * M, M ** 3)).astype(np.float32)


def naive_match(image: np.ndarray, bank: np.ndarray, M: int, chunk_elems: int = 1 << 22) -> np.ndarray:
    """Every filter of ``bank`` over the image; returns the best response per pixel (float32)."""
    win = np.lib.stride_tricks.sliding_window_view(image, (M, M))
    h, w = win.shape[:2]
    A = np.ascontiguousarray(win.reshape(h * w, M * M))
    best = np.full(h * w, -np.inf, dtype=np.float32)
    step = max(1, chunk_elems // (h * w))
    for s in range(0, bank.shape[1], step):
        np.maximum(best, (A @ bank[:, s:s + step]).max(axis=1), out=best)
    return best.reshape(h, w)


def _time(fn, repeats: int, min_time: float = 0.03) -> float:
    """Best per-call time of ``fn`` over ``repeats`` batches, each batch at least ``min_time`` long."""
    t0 = time.perf_counter()
    fn()
    once = time.perf_counter() - t0
    loops = max(1, int(min_time / max(once, 1e-7)))
    best = once if loops == 1 and repeats == 1 else math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(loops):
            fn()
        best = min(best, (time.perf_counter() - t0) / loops)
    return best


@dataclass
class CostResult:
    times: dict = field(default_factory=dict)  # (method, M, N) -> seconds
    skipped: list = field(default_factory=list)  # (method, M, N, predicted seconds)
    checks: list = field(default_factory=list)  # (what, max abs difference)
    repeats: int = 3
    blas_threads: int | None = None

    def rows(self) -> list[dict]:
        return [{"method": m, "M": M, "N": N, "window": list(window_for(M)), "seconds": t,
                 "ns_per_pixel": 1e9 * t / (N * N)} for (m, M, N), t in sorted(self.times.items(), key=lambda kv: (METHODS.index(kv[0][0]), kv[0][1], kv[0][2]))]

    def local_exponent(self, method: str):
        """d log t / d log M between the two largest M measured at one N (the largest such N)."""
        best = None
        for N in sorted({N for (m, _, N) in self.times if m == method}):
            Ms = sorted(M for (m, M, NN) in self.times if m == method and NN == N)
            if len(Ms) >= 2:
                a, b = Ms[-2], Ms[-1]
                best = (a, b, N, math.log(self.times[(method, b, N)] / self.times[(method, a, N)]) / math.log(b / a))
        return best

    def fit(self, method: str, positions: bool = False):
        """(a, b, k) of t ≈ k·M^a·N^b by least squares in log space, or None. With ``positions``
        N is replaced by N − M + 1, the side of the region where the window fits."""
        pts = [(M, (N - M + 1) if positions else N, t) for (m, M, N), t in self.times.items() if m == method]
        Ms = {p[0] for p in pts}
        Ns = {p[1] for p in pts}
        if len(pts) < 3 or len(Ms) < 2 or len(Ns) < 2:
            return None
        X = np.array([[math.log(M), math.log(N), 1.0] for M, N, _ in pts])
        y = np.array([math.log(t) for _, _, t in pts])
        (a, b, c), *_ = np.linalg.lstsq(X, y, rcond=None)
        return float(a), float(b), float(math.exp(c))


def measure(sizes, images, **kwargs) -> CostResult:
    with single_thread_blas() as blas:
        res = _measure(sizes, images, **kwargs)
    res.blas_threads = blas.threads
    return res


def _measure(sizes, images, *, budget: float = 1.5, repeats: int = 3, naive_sizes=None, naive_images=None,
             seed: int = 1984, progress=None) -> CostResult:
    import holdsite

    res = CostResult(repeats=repeats)
    rng = np.random.default_rng(seed)
    # Warm up every code path once (allocators, FFT plans, BLAS threads) before anything is timed.
    warm = rng.integers(0, 256, size=(32, 32), dtype=np.uint8)
    holdsite.pj_response(warm, 5, 1, 3, 0.0)
    holdsite.Detector(holdsite.DetectorConfig(W=5, Lm=1, Lp=3, stride=1), (32, 32), "uint8").detect(warm)
    correlate_direct(warm.astype(np.float32), pj_kernel(5))
    correlate_fft(warm.astype(np.float32), pj_kernel(5))
    naive_match(warm.astype(np.float32), naive_bank(3), 3)
    naive_sizes = list(naive_sizes or sizes)
    naive_images = list(naive_images or images)
    for N in sorted(set(images) | set(naive_images)):
        img8 = rng.integers(0, 256, size=(N, N), dtype=np.uint8)
        imgf = img8.astype(np.float32)
        for M in sorted(set(sizes) | set(naive_sizes)):
            if N < 2 * M:
                continue
            W, Lm, Lp = window_for(M)
            if M in sizes and N in images:
                k = pj_kernel(M)
                rs = holdsite.pj_response(img8, W, Lm, Lp, 0.0, clip=False)
                direct = correlate_direct(imgf, k)
                fft = correlate_fft(imgf, k)
                hw, hl = (W - 1) // 2, (M - 1) // 2
                ref = rs[hw:N - hw, hl:N - hl]
                res.checks.append((f"running sums vs float direct, M={M} N={N}", float(np.max(np.abs(ref - direct)))))
                res.checks.append((f"float FFT vs float direct, M={M} N={N}", float(np.max(np.abs(fft - direct)))))
                res.times[("running sums", M, N)] = _time(lambda: holdsite.pj_response(img8, W, Lm, Lp, 0.0), repeats)
                det = holdsite.Detector(holdsite.DetectorConfig(W=W, Lm=Lm, Lp=Lp, stride=1), (N, N), "uint8")
                res.times[("detector", M, N)] = _time(lambda: det.detect(img8), repeats)
                res.times[("float direct", M, N)] = _time(lambda: correlate_direct(imgf, k), repeats)
                res.times[("float FFT", M, N)] = _time(lambda: correlate_fft(imgf, k), repeats)
                if progress:
                    progress(f"M={M} N={N}")
            if M in naive_sizes and N in naive_images:
                flops = M ** 5 * (N - M + 1) ** 2
                rate = _naive_rate(res)
                predicted = flops / rate if rate else 0.0
                if predicted > budget:
                    res.skipped.append(("naive matching", M, N, predicted))
                    if progress:
                        progress(f"skipped naive M={M} N={N}")
                    continue
                bank = naive_bank(M)
                if M == min(naive_sizes):
                    got = naive_match(imgf, bank[:, :1], M)
                    want = correlate_direct(imgf, bank[:, 0].reshape(M, M))
                    res.checks.append((f"naive matching (1 filter) vs float direct, M={M} N={N}",
                                       float(np.max(np.abs(got - want)))))
                res.times[("naive matching", M, N)] = _time(lambda: naive_match(imgf, bank, M), repeats)
                if progress:
                    progress(f"naive M={M} N={N}")
    return res


def _naive_rate(res: CostResult) -> float | None:
    """Multiply-adds per second of the naive matches timed so far (for the budget)."""
    pts = [(M ** 5 * (N - M + 1) ** 2, t) for (m, M, N), t in res.times.items() if m == "naive matching"]
    if not pts:
        return None
    f, t = max(pts)
    return f / t


# ---------------------------------------------------------------------------------------------

PREDICTED = {"running sums": (0, 2), "detector": (0, 2), "float direct": (2, 2), "float FFT": (0, 2),
             "naive matching": (5, 2)}


def format_table(res: CostResult) -> str:
    lines = [f"{'method':>15} {'M':>3} {'(W,Lm,Lp)':>11} {'N':>5} {'time (ms)':>11} {'ns/pixel':>10}"]
    for r in res.rows():
        w = "({},{},{})".format(*r["window"])
        lines.append(f"{r['method']:>15} {r['M']:>3} {w:>11} {r['N']:>5} {1e3 * r['seconds']:>11.3f} {r['ns_per_pixel']:>10.1f}")
    lines.append("")
    lines.append(f"{'method':>15} {'fitted a (M)':>12} {'fitted b (N)':>12} {'model a, b':>11}")
    for m in METHODS:
        f = res.fit(m)
        if f:
            pa, pb = PREDICTED[m]
            lines.append(f"{m:>15} {f[0]:>12.2f} {f[1]:>12.2f} {pa:>6}, {pb}")
    for what, d in res.checks:
        lines.append(f"check: {what}: max |difference| = {d:.2e}")
    for m, M, N, p in res.skipped:
        lines.append(f"skipped: {m} M={M} N={N} (predicted {p:.1f} s > budget)")
    return "\n".join(lines)


def plot(res: CostResult, path_m, path_n) -> None:
    from ._plot import plt

    styles = {"running sums": "o-", "detector": "s-", "float direct": "^-", "float FFT": "v-", "naive matching": "D-"}
    # Against M, one line per method at its largest measured N.
    fig, ax = plt.subplots(figsize=(7, 4.6))
    for m in METHODS:
        Ns = sorted({N for (mm, _, N) in res.times if mm == m})
        if not Ns:
            continue
        N = Ns[-1]
        pts = sorted((M, t) for (mm, M, NN), t in res.times.items() if mm == m and NN == N)
        ax.loglog([p[0] for p in pts], [p[1] for p in pts], styles[m], ms=4, label=f"{m} (N = {N})")
    nN = sorted({N for (mm, _, N) in res.times if mm == "naive matching"})
    if nN:
        ref = sorted((M, t) for (mm, M, N), t in res.times.items() if mm == "naive matching" and N == nN[-1])
        Mr = np.array([p[0] for p in ref], dtype=float)
        # Anchored at the largest (most efficient) case, where the rate is closest to constant.
        ax.loglog(Mr, ref[-1][1] * (Mr / Mr[-1]) ** 5, "k:", lw=1, label=f"∝ M⁵ (Eq. 10), N = {nN[-1]}")
    allM = sorted({M for (_, M, _) in res.times})
    ax.set_xticks(allM, [str(M) for M in allM])
    ax.minorticks_off()
    ax.set_xlabel("window size M (pixels)")
    ax.set_ylabel("time per image (s)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Measured time against window size")
    fig.tight_layout()
    fig.savefig(path_m, dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 4.6))
    for m in METHODS:
        Ms = sorted({M for (mm, M, _) in res.times if mm == m})
        if not Ms:
            continue
        M = Ms[len(Ms) // 2]
        pts = sorted((N, t) for (mm, MM, N), t in res.times.items() if mm == m and MM == M)
        ax.loglog([p[0] for p in pts], [p[1] for p in pts], styles[m], ms=4, label=f"{m} (M = {M})")
    ax.legend(fontsize=8)
    allN = sorted({N for (_, _, N) in res.times})
    rsN = sorted((N, t) for (mm, M, N), t in res.times.items() if mm == "float direct" and M == sorted({M for (m2, M, _) in res.times if m2 == "float direct"})[0])
    if rsN:
        Nr = np.array([p[0] for p in rsN], dtype=float)
        ax.loglog(Nr, rsN[-1][1] * (Nr / Nr[-1]) ** 2 / 3, "k:", lw=1, label="∝ N² (Eq. 10)")
    ax.set_xticks(allN, [str(N) for N in allN])
    ax.minorticks_off()
    ax.set_xlabel("image size N (pixels on a side)")
    ax.set_ylabel("time per image (s)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Measured time against image size (Eq. 10: ∝ N²)")
    fig.tight_layout()
    fig.savefig(path_n, dpi=110)
    plt.close(fig)


def docs_section(res: CostResult, *, command: str, plots: list[str]) -> str:
    import platform

    fits = {m: res.fit(m) for m in METHODS}
    pfits = {m: res.fit(m, positions=True) for m in METHODS}
    lines = [
        "## Cost model (Eq. 10)",
        "",
        f"Regenerate: `{command}` (under a minute; plots in "
        + ", ".join(f"`{p}`" for p in plots) + "). Times are best-of-" + f"{res.repeats}"
        + f" wall-clock on this machine ({platform.machine()}, Python {platform.python_version()}, "
        f"NumPy {np.__version__}, BLAS threads: {res.blas_threads if res.blas_threads else 'library default'}; "
        "every method on one core); they move with the load of a shared machine, the exponents much less.",
        "",
        "Methods: *running sums* = `holdsite.pj_response` at 0° (C++ integral image, every pixel); "
        "*detector* = `Detector.detect` at stride 1 (R0 and R90 by running sums, the peak list, and the "
        "45°/135° rotated pass at the S = 5 peaks); *float direct* = one M×M float32 correlation by M² "
        "shifted multiply-adds in NumPy, the direct algorithm of a float filter such as OpenCV's "
        "`filter2D` (OpenCV's Python module is not available here, so this NumPy twin is the float "
        "baseline); *float FFT* = the same correlation by `numpy.fft`; *naive matching* = M³ distinct M×M "
        "filters over the image, every multiply-add of Eq. 10 performed (a matrix product of the image's "
        "windows and the filter bank, BLAS). The window for size M is the square PJ window "
        "(M, L_m, M − 2L_m), L_m ≈ M/4.",
        "",
        "Fitted exponents of t ≈ k·M^a·N^b (least squares in log space over the measured grid), and "
        "the same fit with N replaced by N − M + 1, the side of the region where the window fits (the "
        "number of window positions, which is what a valid-region filter's work is proportional to; "
        "Eq. 10's N² stands for it):",
        "",
        "| method | fitted a (M) | fitted b (N) | a, with N − M + 1 | b, with N − M + 1 | model a | model b | grid |",
        "|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    for m in METHODS:
        f = fits[m]
        if not f:
            continue
        Ms = sorted({M for (mm, M, _) in res.times if mm == m})
        Ns = sorted({N for (mm, _, N) in res.times if mm == m})
        pa, pb = PREDICTED[m]
        pf = pfits[m]
        lines.append(f"| {m} | {f[0]:.2f} | {f[1]:.2f} | {pf[0]:.2f} | {pf[1]:.2f} | {pa} | {pb} | M ∈ {{{', '.join(map(str, Ms))}}}, N ∈ {{{', '.join(map(str, Ns))}}} |")
    lines += ["", "Measured times (ms):", ""]
    Ms = sorted({M for (_, M, _) in res.times})
    Ns = sorted({N for (_, _, N) in res.times})
    for m in METHODS:
        mN = [N for N in Ns if any((m, M, N) in res.times for M in Ms)]
        mM = [M for M in Ms if any((m, M, N) in res.times for N in Ns)]
        if not mN:
            continue
        lines.append(f"| {m} | " + " | ".join(f"N = {N}" for N in mN) + " |")
        lines.append("|---|" + "---:|" * len(mN))
        for M in mM:
            cells = [f"{1e3 * res.times[(m, M, N)]:.3g}" if (m, M, N) in res.times else "–" for N in mN]
            lines.append(f"| M = {M} | " + " | ".join(cells) + " |")
        lines.append("")
    if res.skipped:
        lines.append("Skipped (predicted over the time budget): " + ", ".join(
            f"{m} M={M} N={N} (~{p:.0f} s)" for m, M, N, p in res.skipped) + ".")
        lines.append("")
    worst = max((d for w, d in res.checks if w.startswith("running")), default=float("nan"))
    lines += [f"Sanity checks in the same run: running sums against the float direct correlation, max "
              f"|difference| {worst:.1e} gray levels; FFT against direct "
              f"{max((d for w, d in res.checks if w.startswith('float FFT')), default=float('nan')):.1e}; "
              "naive matching (one filter) against direct "
              f"{max((d for w, d in res.checks if w.startswith('naive')), default=float('nan')):.1e}.", ""]
    rs, nv, fd = fits.get("running sums"), fits.get("naive matching"), fits.get("float direct")
    lines += ["What we measured:", ""]
    if rs:
        lines.append(f"- Running sums: t ∝ M^{rs[0]:.2f}·N^{rs[1]:.2f} — flat in the window size, as Eqs. 21–27 promise.")
    if rs:
        per = {N: 1e9 * res.times[("running sums", M, N)] / N ** 2 for (m, M, N) in res.times if m == "running sums" and M == 9}
        if per:
            lines.append("- Running sums per pixel (M = 9): " + ", ".join(f"{v:.1f} ns at N = {N}" for N, v in sorted(per.items()))
                         + "; the per-pixel cost rises with the image size (probably memory traffic, as the integral "
                         "image outgrows the caches), not with the window.")
    if fd:
        pfd = pfits.get("float direct")
        lines.append(f"- Float direct correlation: M^{fd[0]:.2f}·N^{fd[1]:.2f}, or M^{pfd[0]:.2f}·(N−M+1)^{pfd[1]:.2f} "
                     "counting window positions (one orientation; the model is M²N²).")
    loc = res.local_exponent("naive matching")
    if nv:
        pnv = pfits.get("naive matching")
        lines.append(f"- Naive matching: M^{nv[0]:.2f}·N^{nv[1]:.2f} over the whole grid, or "
                     f"M^{pnv[0]:.2f}·(N−M+1)^{pnv[1]:.2f} counting window positions, against Eq. 10's M⁵N²"
                     + (f"; between M = {loc[0]} and M = {loc[1]} (N = {loc[2]}) the local exponent in M is {loc[3]:.2f}" if loc else "")
                     + ". Every multiply-add of Eq. 10 is done (exactly M³ filters × M² × (N − M + 1)² positions), "
                     "but the machine does them at a rate that depends on the size of the matrix product, "
                     "so time does not follow the count exactly.")
        N64 = sorted({N for (m, _, N) in res.times if m == "naive matching"})
        if N64:
            Nr = 64 if 64 in N64 else N64[-1]
            rates = sorted((M, M ** 5 * (Nr - M + 1) ** 2 / t) for (m, M, N), t in res.times.items()
                           if m == "naive matching" and N == Nr)
            lines.append(f"- Naive matching rate at N = {Nr}: " + ", ".join(f"{r / 1e9:.2g} G multiply-adds/s at M = {M}" for M, r in rates)
                         + "; where it rises with M, the time exponent falls below the count's 5.")
        fl = [(M ** 5 * (N - M + 1) ** 2 / t, M, N) for (m, M, N), t in res.times.items() if m == "naive matching"]
        lo, hi = min(fl), max(fl)
        lines.append(f"- Naive matching ran at {lo[0] / 1e9:.2g} G multiply-adds/s (M = {lo[1]}, N = {lo[2]}) to "
                     f"{hi[0] / 1e9:.2g} G/s (M = {hi[1]}, N = {hi[2]}).")
    if rs and fd:
        bigM = max(M for (m, M, _) in res.times if m == "float direct")
        bigN = max(N for (m, M, N) in res.times if m == "float direct" and M == bigM)
        ratio = res.times[("float direct", bigM, bigN)] / res.times[("running sums", bigM, bigN)]
        lines.append(f"- At M = {bigM}, N = {bigN} the float direct filter takes {ratio:.0f}× the running-sum time.")
    lines += ["", "Beside the paper: Eq. 10 is a model (an operation count), not a measurement, and the paper "
              "gives no timings of it; what it predicts, the operation count, our naive matcher performs "
              "exactly. The measured time follows it only as far as the hardware's rate is constant (see the "
              "rates above). The running-sum filter is the paper's remedy, and it removes M from the cost."]
    return "\n".join(lines)
