"""The sim's depth camera against its stated model (docs/sim.md, "Depth camera"): 16-bit distance
in counts of camera.depth_mm_per_count mm, noise sigma(z) = z^2 s / (f b) (Intel's RMS error of
stereo depth, D415 figures), no data (0) in the occlusion shadows of the second imager and on
steep slopes; checked in NumPy against the exact distances the same frame was rendered from."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("holdsite.sim")  # built only with ODE
from holdsite.sim import Cell, defaults  # noqa: E402

D = defaults()
MM = D["camera.depth_mm_per_count"]
B, F, S = D["camera.depth_baseline"], D["camera.depth_focal_px"], D["camera.depth_subpixel"]
CAMERA_DISTANCE = 1.0  # m, camera plane to the bin floor's centre (docs/sim.md)


def sigma(z):
    """The stated noise, m, at distance z (m)."""
    return z * z * S / (F * B)


def frame(cell, bin="A"):
    """One exposure's exact distances (m) and the sensor's counts: render() and render_depth()
    are two exposures of the same still scene, so the distances are the same."""
    _, z = cell.render(bin, depth=True)
    return z.astype(float), cell.render_depth(bin).astype(float)


def shadow_mask(z, pitch, z0=CAMERA_DISTANCE, tol=1e-4, baseline=None):
    """The occlusion shadow as stated: pixel u is hidden if its ray towards the second imager
    (shift b / z0 in +u per unit of distance) passes behind a nearer surface further along +u."""
    per_px = pitch * z0 / (baseline or B)
    n = z.shape[1]
    out = np.zeros(z.shape, bool)
    u = np.arange(n)
    for v in range(z.shape[0]):
        row = z[v]
        for i in range(n - 1):
            beyond = row[i + 1:] + (u[i + 1:] - i) * per_px
            out[v, i] = row[i] > beyond.min() + tol
    return out


@pytest.fixture(scope="module")
def pile():
    return Cell(seed=4, parts={"connecting_rod": 20}, params={"camera.kind": "depth"})


def test_counts_are_distance_with_the_stated_noise_growing_with_distance():
    # The empty bin's floor, about 1 m away: unbiased, sigma as stated.
    cell = Cell(seed=2, parts=None, params={"camera.kind": "depth"})
    z, d = frame(cell)
    ok = d > 0
    err = d[ok] * MM * 1e-3 - z[ok]
    assert ok.all()  # a bare floor has no shadows and no steep slopes
    assert abs(err.mean()) < 0.1e-3
    assert err.std() == pytest.approx(sigma(z[ok]).mean(), rel=0.05)
    # A pile: the nearest and the farthest surfaces each have the noise the law gives at their distance.
    cell = Cell(seed=4, parts={"connecting_rod": 20}, params={"camera.kind": "depth"})
    z, d = frame(cell)
    ok = d > 0
    err = d[ok] * MM * 1e-3 - z[ok]
    for sel in (z[ok] < np.quantile(z[ok], 0.3), z[ok] > np.quantile(z[ok], 0.7)):
        assert err[sel].std() == pytest.approx(sigma(z[ok][sel]).mean(), rel=0.08)


def test_noise_is_inverse_in_the_baseline():
    # The same floor seen with a baseline half as long: sigma doubles, as the law says.
    a = Cell(seed=2, parts=None, params={"camera.kind": "depth"})
    b = Cell(seed=2, parts=None, params={"camera.kind": "depth", "camera.depth_baseline": B / 2})
    (za, da), (zb, db) = frame(a), frame(b)
    ea, eb = da[da > 0] * MM * 1e-3 - za[da > 0], db[db > 0] * MM * 1e-3 - zb[db > 0]
    assert eb.std() / ea.std() == pytest.approx(2.0, rel=0.05)


@pytest.mark.parametrize("baseline, at_least", [(B, 10), (0.25, 300)])
def test_no_data_in_the_occlusion_shadows_exactly_where_the_model_puts_them(baseline, at_least):
    # Slopes up to grazing return data here, so every dropout is a shadow and every shadow a
    # dropout. The D415's 55 mm baseline at 1 m casts shadows of a fraction of a 2.8 mm pixel
    # (0.7 mm beside a rod on the floor): few pixels; a wide-baseline sensor (an Ensenso-like
    # 250 mm) many.
    cell = Cell(seed=4, parts={"connecting_rod": 20},
                params={"camera.kind": "depth", "camera.depth_max_incidence": math.pi / 2, "camera.depth_baseline": baseline})
    z, d = frame(cell)
    expected = shadow_mask(z, D["camera.field"] / z.shape[1], baseline=baseline) | ~np.isfinite(z)
    got = d == 0
    assert expected.sum() >= at_least
    assert (got != expected).sum() <= 2, np.argwhere(got != expected)[:10]
    # On the -u side of what stands up: each shadow pixel has a nearer surface to its +u side.
    v, u = np.nonzero(expected[:, :-1])
    assert (z[v, u + 1] < z[v, u] + 1e-9).mean() > 0.3


def test_steep_slopes_drop_out_beside_the_shadows(pile):
    z, d = frame(pile)
    shadows = shadow_mask(z, D["camera.field"] / z.shape[1])
    drop = d == 0
    assert not (shadows & ~drop).any()  # every shadow is no data
    steep = drop & ~shadows
    assert steep.sum() > 20  # the rods' rounded ends and edges, steeper than 75 degrees
    # Where they are: the distance changes fast there (a flat floor or shaft top never drops out).
    gy, gx = np.gradient(np.where(np.isfinite(z), z, np.nanmax(z[np.isfinite(z)])))
    slope = np.hypot(gx, gy) / (D["camera.field"] / z.shape[1])
    # Over the floor: the walls in view beyond it are steep too (1.73) but face the camera 60 degrees
    # off its axis, inside the 75 degrees that drop out.
    n = z.shape[1]
    m = int(round(n * (1 - pile.bin_floor_size / D["camera.field"]) / 2))
    floor = np.zeros_like(drop)
    floor[m:n - m, m:n - m] = True
    assert np.median(slope[steep]) > 1.0 > np.median(slope[~drop & floor])
    assert 0.005 < drop.mean() < 0.10  # a few per cent of a full bin, as such sensors give


def test_the_intensity_image_is_the_same_with_a_depth_camera():
    a = Cell(seed=5, parts={"connecting_rod": 5})
    b = Cell(seed=5, parts={"connecting_rod": 5}, params={"camera.kind": "depth"})
    assert np.array_equal(a.render("A"), b.render("A"))
    assert a.camera_kind == "intensity" and b.camera_kind == "depth"
    # ... but it is another camera: a calibration file of one is refused by the other.
    assert a.camera_fingerprint("A") != b.camera_fingerprint("A")


def test_bad_camera_kind_and_parameters_name_the_input():
    with pytest.raises(ValueError, match="camera.kind"):
        Cell(seed=0, params={"camera.kind": "thermal"})
    with pytest.raises(ValueError, match="camera.depth_baseline"):
        Cell(seed=0, params={"camera.depth_baseline": 0})
