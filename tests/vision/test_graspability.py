"""The graspability evaluation (holdsite.graspability, Domae et al. 2014) against a direct
computation by loops, and on synthetic depth maps whose answer is known."""

import math

import numpy as np
import pytest

from holdsite import graspability as gr

MM_PER_COUNT = 0.1
FLOOR_COUNTS = 10000  # 1.0 m from the camera


def depth_of(height_mm: np.ndarray) -> np.ndarray:
    """A depth frame (uint16 counts) of heights above a floor 1 m from the camera."""
    return np.round(FLOOR_COUNTS - np.asarray(height_mm) / MM_PER_COUNT).astype(np.uint16)


def box(shape, x0, x1, y0, y1, h_mm, base=None):
    """Heights of a box (pixel ranges inclusive-exclusive) on ``base`` (default a bare floor)."""
    h = np.zeros(shape) if base is None else base.copy()
    h[y0:y1, x0:x1] = np.maximum(h[y0:y1, x0:x1], h_mm)
    return h


# --- the hand's masks ------------------------------------------------------------------------

def test_masks_are_the_stated_rectangles_at_0_and_90_degrees():
    c, t = gr.hand_masks(0.0, opening_px=10.7, thickness_px=2.85, width_px=5.7)
    r = c.shape[0] // 2
    ys, xs = np.nonzero(c)
    # Pixel centres with |a| <= 5.35 and |b| <= 2.85: columns -5..5, rows -2..2.
    assert (xs.min() - r, xs.max() - r, ys.min() - r, ys.max() - r) == (-5, 5, -2, 2) and c.sum() == 11 * 5
    ys, xs = np.nonzero(t)
    # The fingers: 5.35 < |a| <= 8.2: columns ±6..±8, the same rows.
    assert sorted(set(np.abs(xs - r))) == [6, 7, 8] and (ys.min() - r, ys.max() - r) == (-2, 2) and t.sum() == 2 * 3 * 5
    assert not (c & t).any()
    c90, t90 = gr.hand_masks(90.0, 10.7, 2.85, 5.7)
    assert (c90 == c.T).all() and (t90 == t.T).all()


@pytest.mark.parametrize("angle", gr.ANGLES_DEG)
def test_masks_at_every_angle_are_symmetric_disjoint_and_of_the_rectangles_area(angle):
    c, t = gr.hand_masks(angle, 10.7, 2.85, 5.7)
    assert c.shape == gr.hand_masks(0.0, 10.7, 2.85, 5.7)[0].shape  # one radius at every angle
    assert (c == c[::-1, ::-1]).all() and (t == t[::-1, ::-1]).all()  # a convolution is a correlation
    assert not (c & t).any()
    assert c.sum() == pytest.approx(10.7 * 5.7, rel=0.15) and t.sum() == pytest.approx(2 * 2.85 * 5.7, rel=0.3)
    # The fingers lie along the closing direction, on both sides of the contact region.
    r = c.shape[0] // 2
    ys, xs = np.nonzero(t)
    a = (xs - r) * math.cos(math.radians(angle)) + (ys - r) * math.sin(math.radians(angle))
    assert (np.abs(a) > 5.35 - 1e-9).all() and (a > 0).any() and (a < 0).any()


def test_the_masks_are_sized_from_the_pj_hand():
    g = gr.hand_geometry("pj")
    assert g == pytest.approx({"opening": 30.0, "finger_thickness": 8.0, "finger_width": 16.0})
    with pytest.raises(ValueError, match="vacuum.*parallel-jaw"):
        gr.hand_geometry("vacuum")


# --- the frame, the levels ---------------------------------------------------------------------

def test_heights_fill_no_data_from_the_lower_side_and_refuse_other_frames():
    d = depth_of(box((8, 8), 2, 6, 2, 6, 12.0))
    d[4, 2] = 0  # the part's edge pixel: filled from the floor beside it, not the part
    d[0, 0] = 0
    h = gr.heights_mm(d, MM_PER_COUNT)
    assert h[4, 2] == pytest.approx(h[4, 1]) and h[0, 0] == pytest.approx(h[1, 1])
    assert h[3, 3] - h[1, 1] == pytest.approx(12.0)
    with pytest.raises(ValueError, match="uint16"):
        gr.heights_mm(np.zeros((8, 8), np.uint8), MM_PER_COUNT)
    blank = d.copy()
    blank[:5] = 0
    with pytest.raises(ValueError, match="no depth"):
        gr.heights_mm(blank, MM_PER_COUNT)


def test_levels_every_step_from_the_top_while_the_fingertips_stay_above_the_floor():
    h = box((10, 10), 2, 5, 2, 5, 31.0)
    assert gr.levels_mm(h, 5.0, 8.0, 4.0) == pytest.approx([31, 26, 21, 16, 12])  # the last: 4 + 8 over the floor
    assert gr.levels_mm(h, 5.0, 8.0, 2.0) == pytest.approx([31, 26, 21, 16, 11, 10])
    assert gr.levels_mm(h, 5.0, 40.0, 4.0) == []  # a pile lower than the insertion: nothing to grasp


# --- every stage against loops ----------------------------------------------------------------

def slow_graspability(h, p, mm_per_px):
    """Rules 3-4 of holdsite.graspability written as loops over levels, angles and pixels."""
    g = gr.hand_geometry(p.hand)
    masks = [gr.hand_masks(a, g["opening"] / mm_per_px, g["finger_thickness"] / mm_per_px, g["finger_width"] / mm_per_px)
             for a in gr.ANGLES_DEG]
    levels = gr.levels_mm(h, p.level_step_mm, p.insertion_mm, p.clearance_mm)
    H, W = h.shape
    raw = np.zeros((len(levels), len(masks), H, W))
    for li, level in enumerate(levels):
        for ai, (cm, tm) in enumerate(masks):
            r = cm.shape[0] // 2
            offs_c = [(dy - r, dx - r) for dy, dx in zip(*np.nonzero(cm))]
            offs_t = [(dy - r, dx - r) for dy, dx in zip(*np.nonzero(tm))]
            for y in range(H):
                for x in range(W):
                    contact = sum(1 for dy, dx in offs_c
                                  if 0 <= y + dy < H and 0 <= x + dx < W and h[y + dy, x + dx] >= level)
                    collide = sum(1 for dy, dx in offs_t
                                  if not (0 <= y + dy < H and 0 <= x + dx < W) or h[y + dy, x + dx] > level - p.insertion_mm)
                    raw[li, ai, y, x] = contact / len(offs_c) * (1 - collide / len(offs_t))
    if p.sigma_px <= 0:
        return raw, levels
    k = gr.gaussian_kernel(p.sigma_px)
    rg = k.shape[0] // 2
    out = np.zeros_like(raw)
    for y in range(H):
        for x in range(W):
            for dy in range(-rg, rg + 1):
                for dx in range(-rg, rg + 1):
                    if 0 <= y + dy < H and 0 <= x + dx < W:  # zero beyond the frame
                        out[..., y, x] += k[dy + rg, dx + rg] * raw[..., y + dy, x + dx]
    return out, levels


@pytest.mark.parametrize("sigma", [0.0, 1.0])
@pytest.mark.parametrize("maps", [gr.graspability_maps, gr.graspability_maps_numpy], ids=["cpp", "numpy"])
def test_the_graspability_is_the_direct_computation(maps, sigma):
    rng = np.random.default_rng(5)
    h = box((18, 22), 4, 16, 6, 11, 12.0)  # a bar, a block on it, and noise: several levels
    h = box(h.shape, 9, 13, 5, 9, 22.0, base=h) + rng.normal(0, 0.8, h.shape)
    h -= h.min()
    p = gr.params(mm_per_px=5.0, sigma_px=sigma)  # small masks: the loops stay quick
    fast, levels = maps(h, p, 5.0)
    slow, slow_levels = slow_graspability(h, p, 5.0)
    assert levels == slow_levels and len(levels) >= 2
    assert fast.shape == slow.shape and np.abs(fast - slow).max() < 1e-4
    assert slow.max() > 0.3  # not a comparison of two zero arrays


def test_the_cpp_loop_and_its_numpy_twin_agree_on_a_full_frame():
    rng = np.random.default_rng(8)
    h = np.zeros((128, 128))
    for _ in range(25):  # a pile of bars of random sizes and heights, then the sensor's noise
        x, y, w, l = rng.integers(0, 120), rng.integers(0, 120), rng.integers(4, 10), rng.integers(10, 30)
        h[y:y + w, x:x + l] = np.maximum(h[y:y + w, x:x + l], rng.uniform(10, 60))
    h += rng.normal(0, 1.2, h.shape)
    p = gr.params()
    a, levels = gr.graspability_maps(h, p, 360 / 128)
    b, _ = gr.graspability_maps_numpy(h, p, 360 / 128)
    assert len(levels) >= 8 and a.shape == b.shape == (len(levels), 8, 128, 128) and a.dtype == np.float32
    assert np.abs(a - b).max() < 1e-5 and a.max() > 0.5
    assert gr.peaks(a, p.D_px, p.min_score, p.max_sites)[0][:3] == gr.peaks(b, p.D_px, p.min_score, p.max_sites)[0][:3]
    from holdsite import _core

    with pytest.raises(ValueError, match="odd squares"):
        _core.graspability_maps(h, np.array([10.0]), 6.0, np.ones((8, 4, 4), np.uint8), np.ones((8, 4, 4), np.uint8), np.ones(1))


def test_peaks_are_the_greedy_maxima_at_least_D_apart():
    rng = np.random.default_rng(1)
    G = rng.random((3, 8, 20, 20)) * 0.5
    G[1, 3, 5, 5], G[2, 6, 6, 7], G[0, 0, 15, 12] = 0.95, 0.9, 0.8  # the second is within D of the first
    sites = gr.peaks(G, D_px=4.0, min_score=0.0, max_sites=10)
    assert sites[0] == (5.0, 5.0, 67.5, pytest.approx(0.95)) and sites[1] == (12.0, 15.0, 0.0, pytest.approx(0.8))
    for i, a in enumerate(sites):
        for b in sites[:i]:
            assert math.hypot(a[0] - b[0], a[1] - b[1]) >= 4.0
    assert [s[3] for s in sites] == sorted((s[3] for s in sites), reverse=True)
    assert gr.peaks(G, 4.0, 0.85, 10) == [sites[0]] and len(gr.peaks(G, 4.0, 0.0, 2)) == 2


# --- known answers ----------------------------------------------------------------------------

MM_PX = 2.8125  # the sim's camera at 128² (360 mm / 128)


def rod(shape, cx, cy, along_x=True, h_mm=12.0, base=None, hw=3):
    """A box 12 mm high centred on (cx, cy), 2 hw + 1 pixels wide (7: 20 mm) and 21 long (60 mm)."""
    hl = 10
    if along_x:
        return box(shape, cx - hl, cx + hl + 1, cy - hw, cy + hw + 1, h_mm, base)
    return box(shape, cx - hw, cx + hw + 1, cy - hl, cy + hl + 1, h_mm, base)


@pytest.mark.parametrize("along_x, across", [(True, 90.0), (False, 0.0)])
def test_a_single_box_is_grasped_at_its_centre_across_its_short_axis(along_x, across):
    # 25 x 60 mm (9 x 21 px): nearly the 30 mm opening across. (A 20 mm bar scores 5 % higher
    # 22.5° off square: the contact region crosses it over 20 / cos 22.5° with the fingers still
    # clear; docs/external.md.)
    rng = np.random.default_rng(2)
    h = rod((64, 64), 32, 30, along_x, hw=4) + rng.normal(0, 0.5, (64, 64))
    sites = gr.detect(depth_of(h), mm_per_px=MM_PX)
    x, y, angle, score = sites[0]
    # Centred across the box, to a pixel; along it anywhere the fingers (16 mm, 6 px wide) stay
    # on its 21 px (the graspability is flat there, its smoothing falls off towards the ends).
    u, v = (x - 32, y - 30) if along_x else (y - 30, x - 32)
    assert abs(v) <= 1 and abs(u) <= 10 - 3 and angle == across and score > 0.5
    # Along its long axis the fingers would stand on it: that angle scores nearly nothing there
    # (what it has is smoothed in from the box's ends, where one finger clears it).
    G = gr.evaluate(depth_of(h), gr.params(mm_per_px=MM_PX))["G"]
    along = gr.ANGLES_DEG.index((across + 90.0) % 180.0)
    assert G[:, along, 30, 32].max() < 0.25 * score
    unsmoothed = gr.evaluate(depth_of(h), gr.params(mm_per_px=MM_PX, sigma_px=0.0))["G"]
    assert unsmoothed[:, along, 30, 32].max() < 0.01


def test_a_box_beside_a_wall_is_penalised_by_collision():
    rng = np.random.default_rng(3)
    noise = rng.normal(0, 0.5, (64, 64))
    alone = rod((64, 64), 32, 30) + noise
    # A wall 60 mm high along the box, 2 px (5.6 mm) from its side: less than a finger's 8 mm.
    walled = box((64, 64), 0, 64, 36, 40, 60.0, base=alone)
    p = gr.params(mm_per_px=MM_PX)
    free, near = gr.evaluate(depth_of(alone), p), gr.evaluate(depth_of(walled), p)
    at_box = (Ellipsis, slice(27, 34), slice(22, 43))  # the box's pixels, every level and angle
    assert free["G"][at_box].max() > 0.4
    assert near["G"][at_box].max() < 0.9 * free["G"][at_box].max()
    # Centred across it, one finger of the two stands on the wall: the collision share is a half,
    # the score (before smoothing) half the free one's.
    across = (slice(None), gr.ANGLES_DEG.index(90.0), 30, slice(25, 40))
    assert near["G"][across].max() < 0.7 * free["G"][across].max()
    # The box's own sites, if any, score below the free box's.
    own = [s for s in near["sites"] if 22 <= s[0] <= 42 and 26 <= s[1] <= 34]
    assert all(s[3] < free["sites"][0][3] for s in own)


def test_a_bare_floor_has_no_holdsite():
    rng = np.random.default_rng(4)
    assert gr.detect(depth_of(rng.normal(0, 1.45, (64, 64))), mm_per_px=MM_PX) == []


def test_bad_parameters_are_refused_naming_them():
    with pytest.raises(ValueError, match="insertion_mm"):
        gr.params(insertion_mm=-1)
    with pytest.raises(ValueError, match="unknown parameter.*spread"):
        gr.params(spread=2)
    with pytest.raises(ValueError, match="min_score"):
        gr.params(min_score=2.0)


def test_as_a_node_it_answers_a_depth_frame_and_refuses_an_intensity_frame():
    import holdsite
    from holdsite import msg

    node = holdsite.vision_node(gr.detect)
    h = rod((128, 128), 64, 64)

    def frame(pixels, fmt, rid):
        im = msg.image_t()
        im.request_id, im.bin, im.image_index, im.height, im.width = rid, 0, rid, *pixels.shape
        im.kind, im.format = msg.image_t.KIND_BIN, fmt
        im.depth_mm_per_count = MM_PER_COUNT if fmt == msg.image_t.FORMAT_DEPTH16 else 0.0
        im.data = pixels.astype("<u2" if fmt == msg.image_t.FORMAT_DEPTH16 else np.uint8).tobytes()
        im.size = len(im.data)
        return im.encode()

    ((ch, data),) = node.handle(msg.CAMERA[0], frame(depth_of(h), msg.image_t.FORMAT_DEPTH16, 1))
    reply = msg.ext_vision_t.decode(data)
    assert ch == msg.EXT_VISION[0] and reply.error == "" and reply.num_sites >= 1
    assert abs(reply.x_px[0] - 64) <= 1 and abs(reply.y_px[0] - 64) <= 1 and reply.compute_seconds > 0
    ((_, data),) = node.handle(msg.CAMERA[0], frame(np.full((128, 128), 80), msg.image_t.FORMAT_GRAY8, 2))
    assert "depth frame" in msg.ext_vision_t.decode(data).error
