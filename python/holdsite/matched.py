"""General matched filters (the paper's Section III): H = k·P*/W and normalised correlation.

The PJ filter is the fast special case the cell runs per frame; these filters are for
re-scoring PJ candidates and for experiments with patterns rendered from models.

    >>> mf = holdsite.MatchedFilter(pattern, image.shape, noise_psd=estimate_noise_psd(images, ...))
    >>> sites = detect(image, mf, normalize="ncc", T=0.6)
"""

from __future__ import annotations

import numpy as np

from . import _core

MatchedFilter = _core.MatchedFilter

# Float responses are ranked by the same integer ordered list as the PJ detector, after scaling
# to fixed point: 2^24 steps per unit keeps NCC scores ([-1, 1]) exact to 6e-8.
SCORE_SCALE = float(1 << 24)


def estimate_noise_psd(images, dft_shape, *, floor: float = 1e-3) -> np.ndarray:
    """Noise power spectrum W on the DFT grid from sample images (mean removed, zero-padded).

    The average periodogram of the images: the slow illumination and depth variation the paper
    names shows up at low frequencies, so H = P*/W attenuates them. ``floor`` (a fraction of
    the mean power) keeps W > 0 where the samples have no power. DC at [0, 0].
    """
    images = [np.asarray(im) for im in images]
    if not images:
        raise ValueError("estimate_noise_psd needs at least one image")
    rows, cols = int(dft_shape[0]), int(dft_shape[1])
    acc = np.zeros((rows, cols))
    for k, im in enumerate(images):
        if im.ndim != 2 or im.shape[0] > rows or im.shape[1] > cols:
            raise ValueError(f"images[{k}] has shape {im.shape}; expected 2-D and at most the DFT shape {dft_shape}")
        f = im.astype(np.float64)
        if not np.isfinite(f).all():
            raise ValueError(f"images[{k}] contains NaN or infinite values")
        padded = np.zeros((rows, cols))
        padded[: f.shape[0], : f.shape[1]] = f - f.mean()
        acc += np.abs(np.fft.fft2(padded)) ** 2
    psd = acc / len(images)
    psd /= psd.mean() if psd.mean() > 0 else 1.0
    return np.maximum(psd, floor)


def detect(image, mf: MatchedFilter, *, S: int = 5, T: float = 0.5, D: float = 10.0, normalize: str = "ncc", mask=None):
    """Holdsites where the matched filter responds most: [{'x', 'y', 'score', 'rank'}, ...].

    The peaks come from the paper's ordered list (the same code as the PJ detector), on the
    response scaled to fixed point by SCORE_SCALE. ``T`` is in response units (NCC: [-1, 1]).
    """
    resp = mf.apply(image, normalize)
    valid = np.isfinite(resp)
    if not valid.any():
        return []
    r = np.where(valid, resp, -np.inf)
    lim = float(np.abs(r[valid]).max())
    scale = SCORE_SCALE if normalize == "ncc" else SCORE_SCALE / max(lim, 1e-300) * 0.5
    q = np.where(valid, np.clip(np.round(r * scale), -(2**31) + 1, 2**31 - 1), -(2**31) + 1).astype(np.int32)
    thr = int(np.ceil(T * scale))
    if thr < 1:
        raise ValueError(f"T = {T} must be > 0 (in response units)")
    peaks = _core.ordered_peaks(np.ascontiguousarray(q), S, thr, D, mask=mask)
    return [{"x": x, "y": y, "score": float(resp[y, x]), "rank": i + 1} for i, (_, x, y) in enumerate(peaks)]
