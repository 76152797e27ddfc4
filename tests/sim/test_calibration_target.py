"""The calibration target supports the paper's two-plane camera model: fitted from images at two
known heights (no access to the sim's projection), it predicts where a third height's dots are."""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest

pytest.importorskip("holdsite.sim")  # built only with ODE
from holdsite.sim import Cell


def dot_centroids(img: np.ndarray) -> np.ndarray:
    """Darkness-weighted centroids (u = column, v = row) of the dark blobs, as a controller would find them."""
    dark = img < 0.5 * np.median(img)
    seen = np.zeros_like(dark)
    weight = 255.0 - img.astype(float)
    out = []
    for r0, c0 in zip(*np.nonzero(dark)):
        if seen[r0, c0]:
            continue
        seen[r0, c0] = True
        queue, pix = deque([(r0, c0)]), []
        while queue:
            r, c = queue.popleft()
            pix.append((r, c))
            for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                rr, cc = r + dr, c + dc
                if 0 <= rr < img.shape[0] and 0 <= cc < img.shape[1] and dark[rr, cc] and not seen[rr, cc]:
                    seen[rr, cc] = True
                    queue.append((rr, cc))
        if 8 <= len(pix) <= 80:
            rs, cs = np.array(pix).T
            w = weight[rs, cs]
            out.append(((cs * w).sum() / w.sum(), (rs * w).sum() / w.sum()))
    return np.array(out)


def ordered(uv: np.ndarray) -> np.ndarray:
    """Row-major 7×7 order of the dots: image rows run towards -y, the target's rows towards +y."""
    assert uv.shape == (49, 2), uv.shape
    by_row = uv[np.argsort(-uv[:, 1])]
    return np.concatenate([row[np.argsort(row[:, 0])] for row in by_row.reshape(7, 7, 2)])


def fit_plane(uv: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Affine map from pixels to the plane's robot x, y (least squares)."""
    A = np.c_[uv, np.ones(len(uv))]
    coef, *_ = np.linalg.lstsq(A, xy, rcond=None)
    return coef


def apply(coef: np.ndarray, uv: np.ndarray) -> np.ndarray:
    return np.c_[uv, np.ones(len(uv))] @ coef


def test_two_plane_model_from_target_images_predicts_a_third_height():
    cell = Cell(seed=5)
    model = {}
    for h in (0.02, 0.12):
        pts = cell.place_calibration_target("A", h)
        uv = ordered(dot_centroids(cell.render("A")))
        coef = fit_plane(uv, pts[:, :2])
        assert np.sqrt(((apply(coef, uv) - pts[:, :2]) ** 2).sum(1)).max() < 0.001  # < 1 mm on the plane
        model[pts[0, 2]] = coef
    (z1, c1), (z2, c2) = sorted(model.items())
    pts = cell.place_calibration_target("A", 0.07)
    uv = ordered(dot_centroids(cell.render("A")))
    # Each pixel's line of sight passes through its two calibrated plane points.
    p1, p2 = apply(c1, uv), apply(c2, uv)
    predicted = p1 + (pts[:, 2:3] - z1) / (z2 - z1) * (p2 - p1)
    assert np.sqrt(((predicted - pts[:, :2]) ** 2).sum(1)).max() < 0.001
    # The camera is not vertical: the line of sight leans by a few mm over 0.1 m.
    lean = np.linalg.norm(p2 - p1, axis=1)
    assert 0.0005 < lean.mean() < 0.01
