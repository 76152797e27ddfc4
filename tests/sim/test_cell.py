"""The simulated cell: determinism, piles, physical grasps, the envelope, motion limits, the image
model, conservation and penetration, bad input. Each scenario says what it checks in its name."""

from __future__ import annotations

import math

import numpy as np
import pytest

import holdsite
pytest.importorskip("holdsite.sim")  # built only with ODE
from holdsite.sim import Cell, defaults

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

FLOOR_Z = 0.02          # top of the bin floors, m (docs/sim.md)
WALL_H = 0.10           # bin wall height above the floor, m
PENETRATION_LIMIT = defaults()["physics.penetration_limit"]
FLOOR_REFLECTANCE, ROD_REFLECTANCE = 0.16, 0.72  # docs/sim.md, "Image model"


def poses(cell):
    return [(p["position"], p["quaternion"]) for p in cell.parts()]


@pytest.fixture(scope="module")
def pile():
    """Bin A with the standard load of 20 connecting rods (read-only use)."""
    return Cell(seed=11, parts={"A": {"connecting_rod": 20}})


# --- determinism ---------------------------------------------------------------------------------

def test_same_seed_gives_bit_identical_poses_and_images(pile):
    other = Cell(seed=11, parts={"A": {"connecting_rod": 20}})
    assert poses(other) == poses(pile)
    a_gray, a_depth = pile.render("A", depth=True)
    b_gray, b_depth = other.render("A", depth=True)
    assert a_gray.tobytes() == b_gray.tobytes()
    assert a_depth.tobytes() == b_depth.tobytes()
    # The n-th frame of a bin is the same in both; noise differs from frame to frame.
    assert pile.render("A").tobytes() == other.render("A").tobytes()
    assert not np.array_equal(pile.render("A"), a_gray)


def test_another_cell_stepping_in_between_does_not_disturb_a_replay():
    first = Cell(seed=21, parts={"A": {"connecting_rod": 6}})
    first.advance(0.3)
    second = Cell(seed=21)
    Cell(seed=99, parts={"A": {"connecting_rod": 6}}).advance(0.2)  # uses ODE's global RNG meanwhile
    second.load("A", {"connecting_rod": 6})
    second.advance(0.3)
    assert poses(first) == poses(second)


def test_different_seeds_give_different_piles(pile):
    other = Cell(seed=12, parts={"A": {"connecting_rod": 20}})
    assert poses(other) != poses(pile)


# --- loading ---------------------------------------------------------------------------------------

def test_twenty_rods_settle_into_a_real_pile(pile):
    rep = pile.load_reports[0]
    assert rep["dropped"] == 20 and rep["settled"], rep
    assert rep["settle_time"] < defaults()["physics.settle_timeout"]
    assert pile.census()["bin_A"] == 20
    layers = pile.layers("A")
    # Parts overlap: over a tenth of the floor lies under two or more rods (measured 0.14 for this
    # seed; docs/sim.md reports the share over ten seeds).
    assert (layers >= 2).mean() >= 0.10
    assert layers.max() >= 3
    depth, who = pile.max_penetration()
    assert depth <= PENETRATION_LIMIT, who


def test_every_part_type_loads_and_settles():
    cell = Cell(seed=4, parts={"A": {"yoke": 5, "cylinder": 3}, "B": {"connecting_rod": 4}})
    assert all(r["settled"] for r in cell.load_reports)
    assert cell.census() == {"bin_A": 8, "bin_B": 4, "hand": 0, "site_1": 0, "site_2": 0, "out": 0}
    assert {p["type"] for p in cell.parts()} == {"yoke", "cylinder", "connecting_rod"}


def test_frozen_bin_sleeps_and_stays_put():
    cell = Cell(seed=8, parts={"A": {"connecting_rod": 5}})
    cell.freeze("A")
    before = poses(cell)
    assert not any(p["awake"] for p in cell.parts())
    cell.advance(0.5)
    assert poses(cell) == before


# --- robot: physical grasps ----------------------------------------------------------------------

def _wrist_across(axis):
    w = math.atan2(axis[1], axis[0]) + math.pi / 2
    return (w + math.pi / 2) % math.pi - math.pi / 2


def _pick(cell, x, y, wrist):
    """Open, go above (x, y), guarded approach down, close, lift clear of the bin."""
    log = []
    for cmd in (lambda: cell.open(), lambda: cell.move_to(x, y, 0.15, wrist), lambda: cell.guarded_move_down(0.125, 0.05),
                lambda: cell.close(), lambda: cell.move_to(x, y, 0.25, wrist)):
        reply = cmd()
        assert reply, reply.reason
        assert cell.wait(15.0)
        s = cell.status()
        log.append((s["arm"]["reason"], s["gripper"]["reason"]))
        if s["arm"]["state"] == "failed":
            # An aborted attempt: back off upwards, as a controller would; the retreat from what the
            # hand is still pressing on must not trip the overload again.
            assert cell.move_to(s["x"], s["y"], 0.25, s["wrist"])
            assert cell.wait(15.0)
            assert cell.status()["arm"]["reason"] == "reached"
            break
    return log


def _fresh_lone_rod():
    cell = Cell(seed=3, parts={"A": {"connecting_rod": 1}})
    rod = cell.parts()[0]
    centre, axis, com = (np.array(rod[k]) for k in ("feature_centre", "feature_axis", "position"))
    # The shaft point nearest the centre of mass (kept clear of the big end's ring).
    s = float(np.clip(np.dot(com - centre, axis), -0.025, 0.04))
    return cell, centre + s * axis, axis


@pytest.fixture
def lone_rod():
    return _fresh_lone_rod()


def test_rod_alone_is_lifted_when_gripped_across_its_shaft(lone_rod):
    cell, grip, axis = lone_rod
    log = _pick(cell, grip[0], grip[1], _wrist_across(axis))
    assert log[2][0] == "proximity"          # the approach stopped on the proximity sensor
    assert log[3][1] == "holding"
    s = cell.status()
    assert s["grasp"] and s["gap"] > 0.015   # held across the 20 mm shaft, not closed on air
    assert s["finger_contact"] == (True, True) and not s["palm_contact"]
    rod = cell.parts()[0]
    assert rod["location"] == "hand" and cell.parts_in_hand() == [0]
    assert rod["position"][2] > FLOOR_Z + WALL_H  # clear of the bin
    # Carry it to receiving site 1 and let go.
    sx, sy, _ = cell.site_centre(1)
    assert cell.move_to(sx, sy, 0.20, 0.0) and cell.wait(10)
    assert cell.status()["arm"]["reason"] == "reached" and cell.parts()[0]["location"] == "hand"
    assert cell.open() and cell.wait(5)
    cell.advance(1.0)
    assert cell.parts()[0]["location"] == "site_1"
    assert cell.census()["site_1"] == 1 and sum(cell.census().values()) == 1


@pytest.mark.parametrize("field", [None, 0.495])
def test_leftovers_say_which_parts_lie_on_a_wall_and_whether_the_camera_sees_them(field):
    from holdsite.harness import leftovers
    from holdsite.sim import Cell

    # The cell's camera (the paper's, field 0.36 m: the floor) sees no wall; the wide one sees the opening.
    cell = Cell(seed=3, parts={"connecting_rod": 20}, **({} if field is None else dict(image_size=176, params={"camera.field": field})))
    left = leftovers(cell)
    assert len(left) == sum(q["location"] in ("bin_A", "bin_B") for q in cell.parts()) == 40
    half, view = cell.bin_floor_size / 2, cell.camera_field / 2
    assert view == pytest.approx(0.18 if field is None else 0.2475)
    for q, row in zip([q for q in cell.parts() if q["location"] in ("bin_A", "bin_B")], left):
        cx, cy, _ = cell.bin_floor_centre(row["bin"])
        off = max(abs(q["feature_centre"][0] - cx), abs(q["feature_centre"][1] - cy))
        assert row["id"] == q["id"] and row["beyond_floor_m"] == pytest.approx(off - half, abs=1e-4)
        assert row["in_view"] == (off <= view) and row["why"].startswith("on a wall") == (off > half)
        assert row["why"].endswith("out of the camera's view") == (off > view)
        assert row["why"].startswith("in view, in the open") == (row["beyond_floor_m"] <= -0.03)


@pytest.mark.parametrize("conveyor", [True, False])
def test_a_part_at_rest_on_a_site_is_carried_off_by_its_conveyor(conveyor):
    cell = Cell(seed=3, parts={"A": {"connecting_rod": 1}}, params={"site.conveyor": conveyor})
    rod = cell.parts()[0]
    centre, axis, com = (np.array(rod[k]) for k in ("feature_centre", "feature_axis", "position"))
    grip = centre + float(np.clip(np.dot(com - centre, axis), -0.025, 0.04)) * axis
    _pick(cell, grip[0], grip[1], _wrist_across(axis))
    assert cell.parts_in_hand() == [0]
    sx, sy, sz = cell.site_centre(1)
    assert cell.move_to(sx, sy, 0.13, 0.0) and cell.wait(10)
    assert cell.open() and cell.wait(5)
    assert cell.parts()[0]["location"] == "site_1"
    assert cell.parts()[0]["position"][2] > sz - 0.01   # on its way down or on the plate
    assert cell.move_to(sx, sy, 0.30, 0.0) and cell.wait(10)
    cell.advance(3.0)                                   # at rest by now
    rod = cell.parts()[0]
    assert rod["location"] == "site_1" and cell.census()["site_1"] == 1 and sum(cell.census().values()) == 1
    if conveyor:
        assert rod["position"][2] < -5                  # taken away: the plate is free again
    else:
        assert sz < rod["position"][2] < sz + 0.05      # still lying on the plate
    assert defaults()["site.conveyor"] is True


def test_approach_along_a_tilted_line_of_sight_stops_on_proximity_and_lifts(lone_rod):
    cell, grip, axis = lone_rod
    w = _wrist_across(axis)
    # A line of sight leaning 3° (as through a real camera pixel), through the grip point at the
    # shaft's top, started 0.12 m above it.
    lean = np.radians(3.0)
    d = np.array([math.sin(lean) * math.cos(0.7), math.sin(lean) * math.sin(0.7), -math.cos(lean)])
    top = np.array([grip[0], grip[1], cell.parts()[0]["feature_centre"][2] + 0.006])
    start = top - d * 0.12
    assert cell.open() and cell.move_to(*start, w) and cell.wait(10)
    assert cell.guarded_move(d, 0.13, 0.05) and cell.wait(10)
    s = cell.status()
    assert s["arm"]["reason"] == "proximity"
    # It stopped on the line: the TCP is off the line by well under a millimetre.
    p = np.array([s["x"], s["y"], s["z"]])
    assert np.linalg.norm(np.cross(p - start, d)) < 0.0005
    assert cell.close() and cell.wait(5) and cell.status()["gripper"]["reason"] == "holding"
    assert cell.move_to(s["x"], s["y"], 0.25, w) and cell.wait(10)
    assert cell.parts_in_hand() == [0] and cell.status()["grasp"]


def test_a_rod_dropped_outside_bins_and_sites_is_out_of_the_cell(lone_rod):
    cell, grip, axis = lone_rod
    _pick(cell, grip[0], grip[1], _wrist_across(axis))
    assert cell.parts_in_hand() == [0]
    assert cell.move_to(0.60, 0.75, 0.20, 0.0) and cell.wait(10)   # over the cell floor, between the sites
    assert cell.open() and cell.wait(5)
    cell.advance(1.5)
    assert cell.parts()[0]["location"] == "out"
    assert cell.census() == {"bin_A": 0, "bin_B": 0, "hand": 0, "site_1": 0, "site_2": 0, "out": 1}
    # Let go between the bins and the sites: the sim names that cause, and only that one.
    assert cell.parts()[0]["fall_cause"] == "dropped_in_carry"
    by_cause = cell.fallen_by_cause()
    assert by_cause["dropped_in_carry"] == 1 and sum(by_cause.values()) == 1


def test_a_rod_let_go_over_the_site_and_off_it_is_named_off_site(lone_rod):
    cell, grip, axis = lone_rod
    _pick(cell, grip[0], grip[1], _wrist_across(axis))
    sx, sy, _ = cell.site_centre(1)
    # Let go just beyond the plate's corner (within 2 cm of it): the rod lands across the edge
    # and tips off. 3 cm further in it stays on the plate, and then no cause is named (1.5 cm in
    # is on the edge: the contact order of the exact sim checkpoint tipped it off).
    for inset, where, cause in ((0.11, "out", "off_site"), (0.08, "site_1", None)):
        if inset == 0.08:
            cell, grip, axis = _fresh_lone_rod()
            _pick(cell, grip[0], grip[1], _wrist_across(axis))
        assert cell.move_to(sx - inset, sy + inset, 0.30, 0.0) and cell.wait(10)
        assert cell.open() and cell.wait(5)
        cell.advance(2.0)
        rod = cell.parts()[0]
        assert (rod["location"], rod["fall_cause"]) == (where, cause)
        assert sum(cell.fallen_by_cause().values()) == (where == "out")


def test_rod_is_not_lifted_when_gripped_along_its_shaft(lone_rod):
    cell, grip, axis = lone_rod
    log = _pick(cell, grip[0], grip[1], _wrist_across(axis) + math.pi / 2 - (math.pi if _wrist_across(axis) > 0 else 0))
    # The fingers land on the shaft before the proximity sensor sees it: overload aborts.
    assert log[2][0] == "overload"
    assert not cell.status()["grasp"]
    assert cell.parts()[0]["location"] == "bin_A" and cell.parts_in_hand() == []


def test_a_weak_grip_lets_the_rod_slip_and_says_so(lone_rod):
    cell, grip, axis = lone_rod
    w = _wrist_across(axis)
    for cmd in (lambda: cell.open(), lambda: cell.move_to(grip[0], grip[1], 0.15, w),
                lambda: cell.guarded_move_down(0.125, 0.05), lambda: cell.close(3.0)):
        assert cmd() and cell.wait(15)
    assert cell.status()["gripper"]["reason"] == "holding"
    assert cell.move_to(grip[0], grip[1], 0.25, w) and cell.wait(15)
    # 3 N per finger cannot hold 0.63 kg by friction: it falls back, and the gripper reports it.
    s = cell.status()
    assert s["gripper"]["reason"] == "slipped" and not s["grasp"]
    assert cell.parts()[0]["location"] == "bin_A"


def test_nothing_is_lifted_from_empty_floor(lone_rod):
    cell, grip, _ = lone_rod
    cx, cy, _ = cell.bin_floor_centre("A")
    x = cx - 0.12 if grip[0] > cx else cx + 0.12   # the far side of the bin from the rod
    log = _pick(cell, x, cy, 0.0)
    # 125 mm of guarded travel from z = 0.15 ends 5 mm above the floor: nothing within reach.
    assert log[2][0] == "depth_limit"
    # Further down, the fingertips reach bare floor 8 mm before the proximity sensor would trip.
    assert cell.move_to(x, cy, 0.03, 0.0) and cell.wait(5)
    assert cell.guarded_move_down(0.014, 0.05) and cell.wait(5)
    assert cell.status()["arm"]["reason"] == "overload" and "bin A" in cell.status()["overload_detail"]
    assert not cell.status()["grasp"] and cell.parts_in_hand() == []
    assert cell.parts()[0]["location"] == "bin_A"
    # Closing there finds nothing.
    assert cell.close() and cell.wait(5)
    assert cell.status()["gripper"]["reason"] == "closed_empty" and cell.status()["gap"] < 0.002


def test_a_motion_sent_without_abort_on_overload_pushes_on_and_only_reports_it(lone_rod):
    # arm_command_t.abort_on_overload false: the slides push at their force limits instead of
    # stopping at the overload (the sim ignored the field before: every command aborted).
    cell, grip, _ = lone_rod
    cx, cy, _ = cell.bin_floor_centre("A")
    x = cx - 0.12 if grip[0] > cx else cx + 0.12
    ends = {}
    for abort in (True, False):
        assert cell.move_to(x, cy, 0.05, 0.0) and cell.wait(5)
        assert cell.move_to(x, cy, 0.0155, 0.0, abort_on_overload=abort) and cell.wait(5)
        s = cell.status()
        ends[abort] = (s["arm"]["reason"], s["overload"], s["hand_force"])
    assert ends[True][0] == "overload"
    # Into the floor it cannot finish: blocked, still pressing far past the 30 N limit.
    assert ends[False][0] == "blocked" and ends[False][1] and ends[False][2] > 2 * ends[True][2]
    assert cell.move_to(x, cy, 0.05, 0.0) and cell.wait(5) and cell.status()["arm"]["reason"] == "reached"
    # "false" is not False.
    for bad in ("false", 0, None):
        with pytest.raises(ValueError, match="abort_on_overload must be True or False"):
            cell.move_to(x, cy, 0.05, 0.0, abort_on_overload=bad)
        with pytest.raises(ValueError, match="abort_on_overload must be True or False"):
            cell.guarded_move((0, 0, -1), 0.01, 0.05, abort_on_overload=bad)


# --- robot: envelope and limits --------------------------------------------------------------------

def test_commands_outside_the_envelope_are_refused_and_not_executed():
    cell = Cell(seed=1)
    before = cell.status()
    for reply, axis in ((cell.move_to(1.5, 0.5, 0.3), "x"), (cell.move_to(0.5, -0.2, 0.3), "y"),
                        (cell.move_to(0.5, 0.5, 0.001), "z"), (cell.move_to(0.5, 0.5, 0.3, 4.0), "wrist"),
                        (cell.guarded_move_down(0.5, 0.05), "z"), (cell.guarded_move([1, 0, 0], 0.9, 0.05), "x")):
        assert not reply and f"{axis} = " in reply.reason, reply.reason
    for reply in (cell.open(0.05), cell.close(500.0), cell.guarded_move_down(0.1, 2.0)):
        assert not reply and reply.reason
    cell.advance(0.5)
    after = cell.status()
    assert after["arm"]["state"] == "idle" and after["gripper"]["state"] == "idle"
    assert all(abs(after[k] - before[k]) < 1e-4 for k in ("x", "y", "z", "wrist", "gap"))


def test_motions_respect_speed_and_acceleration_limits_and_take_plausible_time():
    d = defaults()
    cell = Cell(seed=1)
    start = cell.status()
    target = (0.2, 0.15, 0.25)
    assert cell.move_to(*target, 1.0)
    t, xyz, wrist = [], [], []
    while cell.status()["arm"]["state"] == "running" and cell.time < 10:
        cell.advance(0.005)
        s = cell.status()
        t.append(s["time"])
        xyz.append((s["x"], s["y"], s["z"]))
        wrist.append(s["wrist"])
    assert cell.status()["arm"]["reason"] == "reached"
    xyz, t = np.array(xyz), np.array(t)
    assert np.abs(np.diff(wrist) / np.diff(t)).max() <= d["limits.wrist_vmax"] * 1.05
    assert abs(wrist[-1] - 1.0) < 0.005
    v = np.diff(xyz, axis=0) / np.diff(t)[:, None]
    for k, name in enumerate("xyz"):
        assert np.abs(v[:, k]).max() <= d[f"limits.vmax_{name}"] * 1.05
    acc = np.diff(v, axis=0) / np.diff(t)[1:, None]
    assert np.abs(acc).max() <= max(d["limits.amax_x"], d["limits.amax_y"], d["limits.amax_z"]) * 1.3
    # Straight line at the most limited axis' pace: no faster than the trapezoid allows, and not slow.
    dist = math.dist(target, (start["x"], start["y"], start["z"]))
    u = np.abs(np.subtract(target, (start["x"], start["y"], start["z"]))) / dist
    vmax = min(d[f"limits.vmax_{n}"] / u[k] for k, n in enumerate("xyz") if u[k] > 0)
    amax = min(d[f"limits.amax_{n}"] / u[k] for k, n in enumerate("xyz") if u[k] > 0)
    t_min = dist / vmax + vmax / amax
    took = t[-1] - start["time"]
    assert t_min * 0.98 <= took <= t_min + 0.6
    # A guarded move goes no faster than asked.
    assert cell.guarded_move_down(0.1, 0.04)
    z = []
    while cell.status()["arm"]["state"] == "running" and cell.time < 20:
        cell.advance(0.01)
        z.append(cell.status()["z"])
    assert cell.status()["arm"]["reason"] == "depth_limit"  # ends at z = 0.15: nothing within the sensor's reach
    assert np.abs(np.diff(z) / 0.01).max() <= 0.04 * 1.05


def test_stop_brakes_at_the_acceleration_limit_and_holds():
    d = defaults()
    cell = Cell(seed=1)
    assert cell.move_to(0.15, 0.5, 0.40, 0.0)       # 0.45 m along x
    cell.advance(0.4)                                # cruising at 0.5 m/s by now
    s0 = cell.status()
    assert cell.move_to(0.6, 0.5, 0.4).reason.startswith("move_to: arm busy")
    assert cell.stop()
    assert cell.wait(2.0)
    s1 = cell.status()
    assert s1["arm"]["state"] == "done" and s1["arm"]["reason"] == "stopped"
    v = d["limits.vmax_x"]
    braking = v * v / (2 * d["limits.amax_x"])       # 62.5 mm
    assert abs((s0["x"] - s1["x"]) - braking) < 0.01
    assert s1["x"] > 0.15 + 0.05                     # it did not carry on to the target
    cell.advance(0.5)
    assert abs(cell.status()["x"] - s1["x"]) < 1e-4  # and it holds there


# --- camera ------------------------------------------------------------------------------------------

MODEL = {"camera.noise_sigma": 0.0, "camera.blur_sigma": 0.0, "camera.illumination_variation": 0.0,
         "camera.cos_exponent": 0.0, "camera.reflectance_spread": 0.0}


@pytest.mark.parametrize("c_w", [0.05, 0.10])
def test_brightness_falls_with_depth_as_the_model_says(c_w):
    cell = Cell(seed=11, parts={"A": {"connecting_rod": 20}}, params={**MODEL, "camera.c_w": c_w})
    gray, depth = cell.render("A", depth=True)
    layers = cell.layers("A")
    part_t = np.sort(depth[layers > 0].astype(np.float64))
    t_top = part_t[len(part_t) // 20]           # top of the pile: 5 % of part surface above it
    d = np.maximum(0.0, depth.astype(np.float64) - t_top)
    gain = defaults()["camera.gain"]
    c = np.where(layers > 0, ROD_REFLECTANCE, FLOOR_REFLECTANCE)
    expected = np.clip(np.round(255 * gain * c * np.exp(-3 * d / c_w)), 0, 255)
    inner = (slice(12, -12), slice(12, -12))    # the bin walls show at the very edge
    assert np.abs(gray[inner].astype(int) - expected[inner]).max() <= 1
    assert d[inner].max() > 0.02                 # a pile deep enough to test the fall-off
    deep = (layers > 0) & (d > 0.03)
    top = (layers > 0) & (d == 0)
    assert gray[deep].mean() < 0.5 * gray[top].mean()


def test_default_images_give_holdsites_on_rods(pile):
    img = pile.render("A")
    assert img.shape == (128, 128) and img.dtype == np.uint8
    sites = holdsite.detect(img)
    assert len(sites) >= 3
    layers = pile.layers("A")
    # The jaws' centre of each of the best holdsites is on a part, never on bare floor.
    assert all(layers[h.y, h.x] > 0 for h in sites[:3])


def test_render_size_and_depth_image():
    cell = Cell(seed=2, parts={"B": {"connecting_rod": 3}})
    gray, depth = cell.render("B", depth=True, size=256)
    assert gray.shape == depth.shape == (256, 256) and depth.dtype == np.float32
    assert np.isfinite(depth).all()
    assert cell.render("A").mean() < gray.mean() + 50  # the other bin renders too, empty


def test_calibration_target_is_seen_at_two_known_heights():
    cell = Cell(seed=5, params={"camera.noise_sigma": 0.0})
    images = {}
    for h in (0.02, 0.12):
        pts = cell.place_calibration_target("A", h)
        assert pts.shape == (49, 3) and np.allclose(pts[:, 2], FLOOR_Z + h)
        images[h] = cell.render("A")
    cell.remove_calibration_target("A")
    assert cell.calibration_points("A").shape == (0, 3)
    for img in images.values():
        dark = img < 0.5 * np.median(img)
        # 49 dots of 8 mm radius on 0.36 m / 128 px: about 7.6 % of the frame.
        assert 0.05 < dark.mean() < 0.10
    # The camera is not exactly vertical, so the dots move between the two heights.
    assert not np.array_equal(images[0.02] < 100, images[0.12] < 100)


# --- conservation and penetration -----------------------------------------------------------------

command = st.one_of(
    st.tuples(st.just("move"), st.floats(0.0, 1.2), st.floats(0.0, 1.0), st.floats(0.0, 0.5), st.floats(-3.5, 3.5)),
    st.tuples(st.just("down"), st.floats(0.05, 0.3)),
    st.tuples(st.just("open"), st.floats(0.0, 0.04)),
    st.tuples(st.just("close"), st.floats(1.0, 80.0)),
    st.tuples(st.just("wait"), st.floats(0.0, 1.0)),
)


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 1000), rods=st.sampled_from([6, 20]), commands=st.lists(command, min_size=3, max_size=8))
def test_no_part_is_ever_unaccounted_for_and_none_penetrates(seed, rods, commands):
    cell = Cell(seed=seed, parts={"A": {"connecting_rod": rods}})
    cx, cy, _ = cell.bin_floor_centre("A")
    for cmd in commands:
        if cmd[0] == "move":
            # Half the moves go over the bin, where things happen; some fall outside the envelope.
            x, y = (cx + (cmd[1] - 0.6) * 0.3, cy + (cmd[2] - 0.5) * 0.3) if cmd[1] < 0.6 else cmd[1:3]
            cell.move_to(x, y, cmd[3], cmd[4])
        elif cmd[0] == "down":
            cell.guarded_move_down(cmd[1], 0.05)
        elif cmd[0] == "open":
            cell.open(cmd[1])
        elif cmd[0] == "close":
            cell.close(cmd[1])
        cell.wait(3.0)
        cell.advance(cmd[1] if cmd[0] == "wait" else 0.05)
        census = cell.census()
        assert sum(census.values()) == rods, census
        assert all(p["location"] in census for p in cell.parts())
        depth, who = cell.max_penetration()
        assert depth <= PENETRATION_LIMIT, (depth, who)


# --- bad input -----------------------------------------------------------------------------------------

@pytest.mark.parametrize("make, words", [
    (lambda: Cell(parts={"A": {"piston": 3}}), "unknown part type 'piston'"),
    (lambda: Cell(parts={"A": {"connecting_rod": -1}}), "must be >= 0"),
    (lambda: Cell(parts={"A": {"connecting_rod": 2.5}}), "must be an integer"),
    (lambda: Cell(seed=-1), "seed"),
    (lambda: Cell(image_size=8), "camera.size"),
    (lambda: Cell(params={"camera.nope": 1.0}), "unknown cell parameter 'camera.nope'"),
    (lambda: Cell(params={"camera.c_w": float("nan")}), "camera.c_w"),
])
def test_bad_configuration_is_a_clear_value_error(make, words):
    with pytest.raises(ValueError, match=words.replace("(", r"\(").replace(".", r"\.")):
        make()


def test_bad_commands_are_clear_value_errors():
    cell = Cell(seed=0)
    with pytest.raises(ValueError, match="x must be finite"):
        cell.move_to(float("nan"), 0.5, 0.3)
    with pytest.raises(ValueError, match="wrist must be finite"):
        cell.move_to(0.5, 0.5, 0.3, float("inf"))
    with pytest.raises(ValueError, match="direction"):
        cell.guarded_move([0, 0, float("nan")], 0.1)
    with pytest.raises(ValueError, match="direction must not be zero"):
        cell.guarded_move([0, 0, 0], 0.1)
    with pytest.raises(ValueError, match="bin must be 'A' or 'B'"):
        cell.render("C")
    with pytest.raises(ValueError, match="seconds must be >= 0"):
        cell.advance(-1)
    with pytest.raises(ValueError, match="unknown part type"):
        cell.load("A", {"bolt": 1})
    with pytest.raises(ValueError, match="size must be"):
        cell.render("A", size=3)


def test_a_part_that_leaves_the_world_while_its_load_settles_is_counted_out():
    """Seed 3002's 20 cylinders a bin: two roll over the walls and come to rest on the cell floor
    while the load settles, which takes them out of the ODE world (their bodies destroyed); the
    settling goes on without them (it used to read the destroyed bodies: an ODE abort)."""
    c = Cell(seed=3002, parts={"cylinder": 20})
    census = c.census()
    assert census["out"] >= 1 and sum(census.values()) == 40, census
    assert c.parts_in_world == 40 - census["out"]
