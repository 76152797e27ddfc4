"""The vacuum cup's nonlinear holdsite filter, NumPy reference (holdsite.cup_filter): a flat patch
the size of the lip is accepted, a hole or an edge under the lip rejects it where a linear filter
(the window's mean) hardly changes; the integer sums equal a direct computation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from holdsite.cup_filter import REJECTED, cup_propose, cup_response

L = 15          # the lip: 3 x 3 blocks of 5 px
SPREAD, VAR = 12, 60


def plate(h=80, w=80, top=200, floor=40):
    """A flat bright plate (a part's top) on a dark floor, with a little grey noise."""
    rng = np.random.default_rng(0)
    img = np.full((h, w), floor, np.int16)
    img[10:70, 10:70] = top
    img += rng.integers(-3, 4, img.shape).astype(np.int16)
    return img.clip(0, 255).astype(np.uint8)


def test_a_flat_patch_bigger_than_the_lip_is_accepted_where_the_whole_lip_is_on_it():
    img = plate()
    r = cup_response(img, L, SPREAD, VAR)
    assert (r[17:63, 17:63] > 0).all()  # the lip (7 px either side) wholly on the plate
    assert (r[:7] == REJECTED).all() and (r[:, :7] == REJECTED).all()  # the lip would leave the image
    # Half on the plate, half on the floor: an edge under the lip.
    assert (r[40, 4:14] == REJECTED).all()
    # The worst block is the score: about 25 px of 200.
    assert 25 * 196 <= r[40, 40] <= 25 * 200


def test_a_small_hole_under_the_lip_rejects_it_though_the_mean_hardly_changes():
    img = plate()
    img[38:41, 38:41] = 40  # a 3 x 3 px bore (about 8 mm at 2.8 mm a pixel) in the plate
    r = cup_response(img, L, SPREAD, VAR)
    # Every lip that covers the hole leaks ...
    for y, x in ((39, 39), (33, 39), (39, 45), (44, 34)):
        assert r[y, x] == REJECTED, (y, x)
    # ... one whose lip clears it holds.
    assert r[39, 55] > 0 and r[22, 22] > 0
    # A linear filter of the lip's size sees the hole as a 3 % dip (6 grey levels of 200).
    mean = img[32:47, 32:47].mean()
    assert mean > 0.96 * 200


def test_a_strip_narrower_than_the_lip_is_rejected_along_its_whole_length():
    """A 20 mm shaft under a 30 mm lip: its edges are under the lip wherever it is put."""
    img = np.full((60, 80), 40, np.uint8)
    img[23:33, :] = 200  # 10 px wide, the lip 15
    r = cup_response(img, L, SPREAD, VAR)
    assert (r[16:40, 7:73] == REJECTED).all()  # every lip that touches the strip
    # The bare floor is flat too, and scores as what it is, the lowest surface (a threshold on the
    # score, as the PJ filter's T, leaves it out).
    assert (r[7:16, 7:73] <= 25 * 40).all() and (r[7:16, 7:73] > 0).all()
    img[20:36, :] = 200  # 16 px: now a lip fits on it
    assert (cup_response(img, L, SPREAD, VAR)[28, 7:73] > 0).all()


def test_texture_all_over_is_no_flat_patch():
    rng = np.random.default_rng(1)
    img = rng.integers(100, 200, (60, 60)).astype(np.uint8)  # no block differs much in mean, all vary
    r = cup_response(img, L, 255, VAR)
    assert (r == REJECTED).all()
    assert (cup_response(img, L, 255, 65025)[7:53, 7:53] > 0).all()  # without the variance test it passes


def test_the_integer_sums_equal_a_direct_computation():
    rng = np.random.default_rng(2)
    img = rng.integers(0, 256, (40, 50)).astype(np.uint8)
    img[5:35, 5:45] = rng.integers(150, 160, (30, 40))
    spread, var = 6, 15
    r = cup_response(img, 9, spread, var)
    b, n = 3, 81
    for y in range(4, 36):
        for x in range(4, 46):
            win = img[y - 4:y + 5, x - 4:x + 5].astype(np.int64)
            blocks = [win[i:i + b, j:j + b].sum() for i in (0, 3, 6) for j in (0, 3, 6)]
            flat = max(blocks) - min(blocks) <= spread * b * b and n * (win ** 2).sum() - win.sum() ** 2 <= var * n * n
            assert r[y, x] == (min(blocks) if flat else REJECTED), (y, x)


@pytest.mark.parametrize("args, says", [((14, 12, 60), "lip_px = 14"), ((18, 12, 60), "lip_px = 18"),
                                        ((15, -1, 60), "max_spread = -1"), ((15, 12, 70000), "max_var = 70000")])
def test_bad_sizes_are_refused_naming_them(args, says):
    with pytest.raises(ValueError, match=says):
        cup_response(plate(), *args)
    with pytest.raises(ValueError, match="uint8"):
        cup_response(plate().astype(np.float32), 15, 12, 60)


@pytest.mark.parametrize("stride", [1, 2, 3])
def test_the_cpp_filter_equals_its_numpy_twin(stride):
    from holdsite import _core

    rng = np.random.default_rng(3)
    img = plate(97, 83)
    img[30:33, 50:52] = 40                        # a hole
    img[60:, :] = rng.integers(0, 256, (37, 83))  # texture
    for lip, spread, var in ((15, SPREAD, VAR), (9, 6, 400), (3, 0, 0), (27, 40, 2000)):
        got = _core.cup_filter(img, lip, spread, var, stride)
        ref = cup_response(img, lip, spread, var)
        h = lip // 2
        assert (got["x0"], got["y0"], got["stride"]) == (h, h, stride)
        want = ref[h:img.shape[0] - h:stride, h:img.shape[1] - h:stride]
        np.testing.assert_array_equal(got["score"], want)
        # The cost: 5 a pixel for the running sums of the rows the lip reaches, then 37 a cell
        # whatever the lip's size.
        rows = stride * (want.shape[0] - 1) + lip
        assert got["ops"] == 5 * img.shape[1] * rows + 37 * want.size


def test_the_cpp_filter_refuses_bad_sizes_naming_them():
    from holdsite import _core

    for args, says in (((14, 12, 60, 1), "lip = 14"), ((15, 300, 60, 1), "max_spread = 300"), ((15, 12, 60, 0), "stride")):
        with pytest.raises(ValueError, match=says):
            _core.cup_filter(plate(), *args)
    with pytest.raises(ValueError, match="smaller than the lip"):
        _core.cup_filter(plate(10, 10), 15, 12, 60)
    with pytest.raises(ValueError, match="uint8"):
        _core.cup_filter(plate().astype(np.uint16), 15, 12, 60)


# --- the design (holdsite design-filter --hand vacuum) ---------------------------------------------

def cylinder_scene(d, *, hole=None, seed=4):
    """A cylinder lying along the rows on the bin floor, rendered through the sim's image model at
    the design's scale, with the sim's sensor noise; ``hole``: (row, col) of a 1 px bore."""
    from holdsite import sim
    from holdsite.design import SECTIONS, model_geometry, render_pattern

    g = model_geometry("cylinder", SECTIONS["cylinder"]["width"], d["mm_per_px"] / 1e3, 128)
    img = render_pattern(g, 45, 45)
    rng = np.random.default_rng(seed)
    img = img + rng.normal(0, sim.defaults()["camera.noise_sigma"], img.shape)
    if hole is not None:
        img[hole] = render_pattern(dict(g, shape="box"), 1, 1)[0, 0] * np.exp(-3 * 0.06 / g["c_w"])  # the floor's grey
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def test_the_cylinder_design_accepts_its_crest_and_rejects_its_flanks_and_a_hole():
    from holdsite.cup_filter import design_cup

    d = design_cup("cylinder")
    assert d["seals"] and d["lip"] == 9 and d["block"] == 3  # a 30 mm lip, 2.8 mm a pixel
    assert 3.5 < d["deviation_mm"] < d["lip_compliance_mm"]  # the 60 mm cylinder's sagitta under it: 4 mm
    c = 22  # the cylinder's axis: the middle column
    for seed in range(20):
        r = cup_response(cylinder_scene(d, seed=seed), d["lip"], d["max_spread"], d["max_var"])
        site = r >= d["T"]  # what the peak list keeps
        assert site[5:40, c].all(), seed  # the crest, all along
        # 11 mm or more off the crest the flank's shading spreads the blocks; nearer the silhouette
        # flank and floor are both dark and flat, and below T.
        assert not site[5:40, c + 4:].any() and not site[5:40, :c - 3].any()
        assert (r[5:40, c + 4:c + 12] == REJECTED).all() and (r[5:40, c - 11:c - 3] == REJECTED).all()
        holed = cup_response(cylinder_scene(d, seed=seed, hole=(22, c)), d["lip"], d["max_spread"], d["max_var"])
        assert (holed[18:27, c] == REJECTED).all() and holed[10, c] >= d["T"] and holed[34, c] >= d["T"]


def test_the_rod_design_says_no_rod_seals_and_takes_only_flat_faces():
    from holdsite.cup_filter import design_cup

    d = design_cup("connecting_rod")
    assert not d["seals"] and d["deviation_mm"] == pytest.approx(12.0)
    # Its thresholds are the sensor noise's alone: 6 sigma of a difference of two 3 x 3 px block
    # means, sigma^2 and the rounding's 1/12 of variance.
    assert d["max_spread"] == 5 and d["max_var"] == 3
    with pytest.raises(ValueError, match="not a vacuum cup"):
        design_cup("connecting_rod", "pj")


def test_design_filter_for_the_cup(tmp_path):
    import json
    import subprocess
    import sys

    out = tmp_path / "cup.json"
    r = subprocess.run([sys.executable, "-m", "holdsite", "design-filter", "--part", "cylinder", "--hand", "vacuum", "--out", str(out), "--json"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    printed, written = json.loads(r.stdout), json.loads(out.read_text())
    assert printed["file"] == str(out) and {k: v for k, v in printed.items() if k != "file"} == written
    assert written["format"] == "holdsite-cup-filter" and written["lip"] == 9


# --- the proposer ([detector] method = "cup"): C++ CupProposer against cup_propose ----------------

def test_the_cup_proposer_equals_its_numpy_twin_on_rendered_cylinders_with_failures_remembered():
    """On rendered piles of cylinders, frame after frame with the failure memory filling from the
    first aim: the same sites, aims and magnitudes, the same memory afterwards. The aims lie on
    the accepted cells' regions, one per region."""
    pytest.importorskip("holdsite.sim")
    import holdsite
    from holdsite import _core, reference
    from holdsite.sim import Cell

    cfg = _core.DetectorConfig()
    for seed in (3000, 3003):
        img = Cell(seed=seed, parts={"cylinder": 6}).render("A")
        mem, twin = holdsite.FailureMemory(), reference.FailureMemoryRef()
        for frame in range(4):
            got = _core.propose("cup", img, cfg, memory=mem)
            want = cup_propose(img, memory=twin)
            assert [(h.x, h.y, h.cx, h.cy, h.rank) for h in got] == [(w["x"], w["y"], w["cx"], w["cy"], w["rank"]) for w in want]
            assert [h.magnitude for h in got] == pytest.approx([w["magnitude"] for w in want], abs=1e-12)
            assert len({(h.cx, h.cy) for h in got}) == len(got)  # one aim per region
            if frame == 0:
                assert got, seed  # the pile's tops are found
            if got:
                x, y = (int(np.floor(v + 0.5)) for v in (got[0].cx, got[0].cy))
                mem.record_failure(x, y)
                twin.record_failure(x, y)
        assert mem.active_count == sum(twin.active(s) for s in twin.sites)


def test_a_lying_cylinders_crest_is_aimed_at_its_middle():
    """The best-scoring patch of a crest may lie near one end; the aim is the middle of the crest."""
    from holdsite.cup_filter import design_cup

    d = design_cup("cylinder")
    img = np.zeros((70, 90), np.uint8) + 30
    # A cylinder along the rows, its crest brighter towards its left end (the light's gradient).
    crest = cylinder_scene(d)[:, 10:35]  # 45 rows along the axis, 25 columns across
    body = np.vstack([crest, crest[:15]])[:55].T.astype(float)  # 25 rows across, 55 columns along
    body *= np.linspace(1.02, 0.98, body.shape[1])
    img[20:45, 15:70] = np.clip(body, 0, 255).astype(np.uint8)
    sites = cup_propose(img, S=5, D=10.0)
    assert sites, "no site on the crest"
    top = sites[0]
    assert abs(top["cx"] - 42) <= 3 and abs(top["cy"] - 32) <= 2, top  # the body's middle: column 42, row 32
    assert top["x"] < 35  # the peak itself, brightest, near the left end


# --- where the cup is aimed: the top line's middle ------------------------------------------------

def lying(angle_deg, *, slope=0.0, centre=(64.0, 64.0), length=53.3, size=128, floor=20, gain=1.0, seed=7, noise=True):
    """A cylinder lying with its axis at ``angle_deg`` to the image's rows, its section rendered
    through the sim's image model (design.render_pattern's profile across it) at 128², ``gain`` as
    bright, its top brightening by ``slope`` (natural log a pixel) along the axis (a tilted part),
    on a dark floor, with the sensor's noise. Returns (image, the part's pixels)."""
    from holdsite import sim
    from holdsite.design import SECTIONS, model_geometry, render_pattern

    m_per_px = 0.36 / 128
    g = model_geometry("cylinder", SECTIONS["cylinder"]["width"], m_per_px, 128)
    n = 41
    prof = render_pattern(g, 1, n)[0]
    ys, xs = np.mgrid[0:size, 0:size].astype(float)
    t = math.radians(angle_deg)
    dx, dy = xs - centre[0], ys - centre[1]
    along, across = dx * math.cos(t) + dy * math.sin(t), -dx * math.sin(t) + dy * math.cos(t)
    part = (np.abs(along) <= length / 2) & (np.abs(across) <= SECTIONS["cylinder"]["width"] / 2 / m_per_px)
    img = np.where(part, gain * np.interp(across + n // 2, np.arange(n), prof) * np.exp(slope * along), floor)
    if noise:
        img = img + np.random.default_rng(seed).normal(0, sim.defaults()["camera.noise_sigma"], img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8), part


def _same(img, **kw):
    """The C++ proposer's sites on img, checked equal to the twin's."""
    from holdsite import _core

    cfg = _core.DetectorConfig(**{k: v for k, v in kw.items() if k.startswith("cup_")})
    got = _core.propose("cup", img, cfg)
    want = cup_propose(img, **{k[4:] if k.startswith("cup_") else k: v for k, v in kw.items()})
    assert [(h.x, h.y, h.cx, h.cy) for h in got] == [(w["x"], w["y"], w["cx"], w["cy"]) for w in want]
    return want


@pytest.mark.parametrize("angle", [0, 17, 90, 123, 160])
def test_a_lying_cylinder_is_aimed_at_the_middle_of_its_top_line_at_any_angle(angle):
    """The region of flat patches runs along the top line wherever its brightest peak is; the walk
    to both ends puts the aim within a pixel of the part's middle (1 px = 2.8 mm; the peel allows
    about 1.5 cm, a carry less)."""
    img, _ = lying(angle, centre=(61.0, 67.0))
    sites = _same(img)
    assert len(sites) == 1, sites
    assert math.hypot(sites[0]["cx"] - 61.0, sites[0]["cy"] - 67.0) <= 1.0, sites


def test_the_aim_is_the_middle_though_the_brightest_patch_is_near_one_end():
    # The light's gradient: 0.8 % a pixel brighter to one end (well within the cup's tilt).
    img, _ = lying(0, slope=0.008)
    sites = _same(img)
    assert len(sites) == 1 and math.hypot(sites[0]["cx"] - 64.0, sites[0]["cy"] - 64.0) <= 1.0, sites
    assert sites[0]["x"] > 64 + 5  # the strongest patch itself lies towards the brighter end


def test_a_top_tilted_beyond_the_bellows_is_not_proposed():
    """Under the image model a top tilted by a brightens by 3 tan(a) m_per_px / c_w a pixel: 25°
    (beyond the bellows' 20°) is refused, 10° is aimed at."""
    from holdsite.cup_filter import design_cup

    d = design_cup("cylinder")
    slope = lambda deg: 3 * math.tan(math.radians(deg)) * d["mm_per_px"] / 1e3 / 0.10  # noqa: E731
    assert slope(20) == pytest.approx(d["max_slope"], abs=1e-4)
    assert len(_same(lying(0, slope=slope(10))[0])) == 1
    assert _same(lying(0, slope=slope(25))[0]) == []


def end_face(tilt_deg, *, centre=(64.0, 64.0), size=128, floor=20, seed=7):
    """A cylinder's end face seen from above in the pile's top layer (the image model's depth term
    1 there, d = 0): a 60 mm disc at 128², shaded cos^k of its turn from the optical axis (the
    ellipse's foreshortening, under a pixel or two, left out), on a dark floor, with the sensor's
    noise."""
    from holdsite import sim
    from holdsite.design import SECTIONS

    d = sim.defaults()
    r = SECTIONS["cylinder"]["width"] / 2 / (0.36 / 128)
    ys, xs = np.mgrid[0:size, 0:size].astype(float)
    disc = np.hypot(xs - centre[0], ys - centre[1]) <= r
    level = 255 * d["camera.gain"] * SECTIONS["cylinder"]["reflectance"] * math.cos(math.radians(tilt_deg)) ** d["camera.cos_exponent"]
    img = np.where(disc, level, floor) + np.random.default_rng(seed).normal(0, d["camera.noise_sigma"], (size, size))
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


@pytest.mark.parametrize("tilt, proposed", [(0, True), (15, True), (32, False), (45, False)])
def test_an_end_face_is_proposed_only_when_its_shading_shows_it_within_the_bellows(tilt, proposed):
    """A standing cylinder's face and the raised end of a steep one look alike flat and level in
    the pile's top layer (both seen short, both ends clean); the face turned 32° or more (the
    tuning piles' faces of cylinders pitched 40-60°, aimed at and never sealed) is darker by
    cos² of its turn than cup_face_T allows."""
    from holdsite.cup_filter import design_cup

    d = design_cup("cylinder")
    assert 255 * 1.15 * 0.80 * math.cos(math.radians(32)) ** 2 < d["face_T"] < 255 * 1.15 * 0.80 * math.cos(math.radians(20)) ** 2
    sites = _same(end_face(tilt))
    assert len(sites) == int(proposed), sites
    if proposed:
        assert math.hypot(sites[0]["cx"] - 64.0, sites[0]["cy"] - 64.0) <= 1.0, sites  # the face's middle
    details = {}
    from holdsite.cup_filter import cup_propose

    cup_propose(end_face(tilt), details=details)
    assert ("a face turned beyond the bellows" in details["regions"]) == (not proposed), details


def test_one_end_under_a_higher_part_is_aimed_half_the_length_from_the_other():
    img, _ = lying(0)
    # Another cylinder across the first's right end, higher (brighter): the first's top runs under it.
    over, where = lying(90, centre=(82.0, 64.0), gain=1.1, seed=8)
    img = np.where(where, over, img).astype(np.uint8)
    sites = _same(img)
    mine = [s for s in sites if s["cx"] < 70]
    assert len(mine) == 1 and math.hypot(mine[0]["cx"] - 64.0, mine[0]["cy"] - 64.0) <= 1.5, sites
    # Both ends under other parts: the middle is not known, nothing is proposed on it.
    other, there = lying(90, centre=(46.0, 64.0), gain=1.1, seed=9)
    img = np.where(there, other, img).astype(np.uint8)
    assert [s for s in _same(img) if 52 < s["cx"] < 76] == []


def test_a_hole_at_the_middle_leaves_no_site_though_the_ends_are_flat():
    img, _ = lying(0)
    assert len(_same(img)) == 1
    img[63:66, 63:66] = 20  # a bore at the middle: the lip there leaks
    assert _same(img) == []


def test_the_proposer_says_it_sees_parts_when_every_top_is_inhibited():
    """The bin's empty verdict (the vision task: empty only when the frame shows no parts) reads
    sees_parts: with every top a remembered failure nothing is proposed, but the parts are seen."""
    import holdsite
    from holdsite import _core, reference

    img, _ = lying(17)
    cfg = _core.DetectorConfig()
    mem, twin = holdsite.FailureMemory(), reference.FailureMemoryRef()
    details, want = {}, {}
    got = _core.propose("cup", img, cfg, memory=mem, details=details)
    assert len(got) == 1 and details["sees_parts"]
    x, y = (int(np.floor(v + 0.5)) for v in (got[0].cx, got[0].cy))
    for _ in range(2):
        mem.record_failure(x, y)
        twin.record_failure(x, y)
    details = {}
    assert _core.propose("cup", img, cfg, memory=mem, details=details) == []
    assert cup_propose(img, memory=twin, details=want) == []
    assert details["sees_parts"] and want["sees_parts"]
    dark = np.full((128, 128), 20, np.uint8)
    assert _core.propose("cup", dark, cfg, details=details) == [] and not details["sees_parts"]
    assert cup_propose(dark, details=want) == [] and not want["sees_parts"]
