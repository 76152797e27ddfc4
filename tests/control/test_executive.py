"""The executive: vision slices interleaved with arm events, the arm dispatched within one slice
or quantum (plus one cell time step) of becoming ready, overruns forced by a slow vision model
detected and counted, and the same seed giving the same trace. Against the small fake cell
(fakecell.py)."""

from __future__ import annotations

import math

import pytest

from fakecell import STEP_US, FakeCell, run_fake
from holdsite import msg

LSI2 = '[cpu]\nmodel = "lsi2"\n'


def events(trace, kind):
    return [e for e in trace if e[2] == kind]


@pytest.fixture(scope="module")
def lsi2_run():
    return run_fake(LSI2, seed=3, parts_per_bin=4)


def test_session_completes_and_bins_are_emptied(lsi2_run):
    ctl, cell = lsi2_run
    st = ctl.stats()
    assert st["finished"] and st["failure"] == "" and st["bin_empty"] == (True, True)
    assert sum(p["where"] == "site" for p in cell.parts) == st["parts_removed"] > 0
    assert sum(st["removed_at"]) + st["not_removed"] == st["image_cycles"]


def test_vision_slices_interleave_with_arm_events(lsi2_run):
    ctl, _ = lsi2_run
    tr = ctl.trace()
    # Between two consecutive arm commands there are vision slices (the analysis of the other
    # bin runs while the arm moves), and slices of one frame are spread over many arm events.
    kinds = [e[2] for e in tr if e[2] in ("vision_slice", "arm_command", "arm_done")]
    switches = sum(1 for a, b in zip(kinds, kinds[1:]) if (a == "vision_slice") != (b == "vision_slice"))
    assert switches > 20
    starts = events(tr, "vision_start")
    dones = events(tr, "vision_done")
    assert len(starts) == len(dones) > 4
    # At least one analysis spans arm events: a robot command finished while it ran.
    spans = 0
    for s, d in zip(starts, dones):
        spans += any(s[0] < e[0] < d[0] for e in events(tr, "arm_done"))
    assert spans >= 1
    # The paper's cost: about 5 s per 128x128 analysis on the LSI-2 model.
    costs = [(d[0] - s[0]) * 1e-6 for s, d in zip(starts, dones)]
    assert 2.0 < sorted(costs)[len(costs) // 2] < 10.0


def test_arm_never_waits_more_than_one_slice(lsi2_run):
    ctl, _ = lsi2_run
    tr = ctl.trace()
    # Every charge on the clock is one slice or one quantum of a dearer one: at most
    # [executive] max_slice_seconds (10 ms by default; an LSI-2 image row costs about 70 ms).
    max_slice = max(e[4] for e in events(tr, "vision_slice"))
    assert max_slice == ctl.max_slice_us == 10_000
    waits = [e[4] for e in events(tr, "arm_dispatch")]
    assert max(waits) == ctl.max_arm_wait_us
    # One slice or quantum, plus the cell's 1 ms step (commands act at step boundaries).
    assert ctl.max_arm_wait_us <= max_slice + STEP_US
    # And it did wait for slices sometimes (the bound is not vacuous).
    assert max(waits) > STEP_US


def test_dear_slices_are_charged_in_quanta_and_their_results_wait_for_the_last():
    whole, _ = run_fake(LSI2 + "[executive]\nmax_slice_seconds = 0.0\n", seed=3, parts_per_bin=4)
    quanta, _ = run_fake(LSI2 + "[executive]\nmax_slice_seconds = 0.005\n", seed=3, parts_per_bin=4)
    tw, tq = whole.trace(), quanta.trace()
    # Whole slices: the dearest (an image row, or one peak's angle stage) is far above 5 ms, and
    # the arm waits behind it; in quanta of 5 ms it waits at most one quantum and a step.
    assert whole.max_slice_us > 20_000 and whole.max_arm_wait_us > 20_000
    assert quanta.max_slice_us == 5_000 and quanta.max_arm_wait_us <= 5_000 + STEP_US
    # The first analysis of each bin (the same start-up frames in both runs) costs the same in
    # total; charged in quanta, it has more charges, and its VisionDone comes at the end of the
    # last one: its results are not visible before the whole cost is paid.
    def first_frames(tr):
        out = {}
        for i, e in enumerate(tr):
            if e[2] == "vision_start" and e[3] not in out:
                j = next(k for k in range(i, len(tr)) if tr[k][2] == "vision_done" and tr[k][3] == e[3])
                charges = [x for x in tr[i:j] if x[2] == "vision_slice" and x[3] == e[3]]
                out[e[3]] = (tr[j][0] - e[0], len(charges), sum(x[4] for x in charges), charges[-1][0] + charges[-1][4], tr[j][0])
        return out
    fw, fq = first_frames(tw), first_frames(tq)
    for b in (0, 1):
        assert fw[b][2] == fq[b][2] > 2_000_000  # µs charged: the same, about 5 s
        assert fq[b][1] > 5 * fw[b][1]
        assert fq[b][3] == fq[b][4]  # done exactly when the last quantum is paid
    # Quanta do not change what the vision finds.
    assert [h[:2] for h in _first_lists(whole)] == [h[:2] for h in _first_lists(quanta)]


def _first_lists(ctl):
    """The first VISION result of each bin: (bin, number of holdsites)."""
    tr = ctl.trace()
    seen, out = set(), []
    for e in events(tr, "vision_done"):
        if e[3] not in seen:
            seen.add(e[3])
            out.append((e[3], e[4]))
    return out


def test_a_frame_is_analysed_as_soon_as_it_arrives(lsi2_run):
    # The grant after a camera request is a zero advance when the vision is idle, so a frame's
    # analysis starts when it arrives, not after an idle advance to the next robot event.
    ctl, _ = lsi2_run
    tr = ctl.trace()
    busy, delays = False, []
    for i, e in enumerate(tr):
        busy = True if e[2] == "vision_start" else False if e[2] == "vision_done" else busy
        # Bin frames (a calibration frame, value -1, arrives while the hand tours the poses: no analysis).
        if e[2] == "image_arrived" and e[4] >= 0 and not busy:
            delays.append(next(x[0] for x in tr[i:] if x[2] == "vision_start") - e[0])
    assert len(delays) > 4 and max(delays) == 0


def test_slow_vision_forces_counted_overruns():
    fast, _ = run_fake("", seed=3, parts_per_bin=4)
    slow, _ = run_fake('[cpu]\nmodel = "lsi2"\nlsi2_frame_seconds = 40.0\n', seed=3, parts_per_bin=4)
    assert fast.stats()["vision_overruns"] == 0
    n = slow.stats()["vision_overruns"]
    assert n > 0
    tr = slow.trace()
    assert len(events(tr, "overrun")) == n
    # Every overrun is a wait for a bin's analysis while the other bin was still going.
    for e in events(tr, "overrun"):
        assert e[1] == "arm" and e[3] in (0, 1)


def test_same_seed_same_trace_and_picks():
    a, ca = run_fake(LSI2, seed=5, parts_per_bin=3)
    b, cb = run_fake(LSI2, seed=5, parts_per_bin=3)
    assert a.trace() == b.trace()
    assert [(g.bin, g.attempt, g.outcome, g.x_px, g.y_px) for g in ca.grasps] == \
           [(g.bin, g.attempt, g.outcome, g.x_px, g.y_px) for g in cb.grasps]
    c, _ = run_fake(LSI2, seed=6, parts_per_bin=3)
    assert c.trace() != a.trace()


def test_vision_cost_follows_the_operations_that_ran():
    """Default model: cost = operations x ns_per_op, so a frame costs what its detector did."""
    ctl, _ = run_fake('[cpu]\nns_per_op = 2000.0\n', seed=2, parts_per_bin=3)
    tr = ctl.trace()
    per_frame = []
    for s, d in zip(events(tr, "vision_start"), events(tr, "vision_done")):
        per_frame.append(d[0] - s[0])
    assert per_frame and all(p > 0 for p in per_frame)
    assert ctl.ns_per_op == 2000.0
    # The holdsite lists report the same ops count the clock was charged for.
    free, _ = run_fake('[cpu]\nns_per_op = 0.0\n', seed=2, parts_per_bin=3)
    assert all(e[4] == 0 for e in events(free.trace(), "vision_slice"))


@pytest.mark.parametrize("rank", ["magnitude", "clearance"])
def test_free_vision_changes_the_lsi2_cycle_by_under_5_percent(rank):
    """Arm-bound: with the arm's limits fixed, making vision free moves the dual-bin cycle time
    per piece by under 5 %. (The start-up analysis and the one-bin tail, where the arm must wait
    for each analysis, are outside the dual-bin cycle; the whole-session figure is asserted to
    differ, so the comparison is not vacuous.) For the paper's list (what ran on the LSI-2) and
    for the clearance ranking (the default)."""
    from holdsite.harness import steady_cycle, vision_waits

    # The fake cell's arm is fast (about 8 s a piece against the sim's 10-12), and its physics
    # does not depend on timing, so the two runs make the same picks and differ only by the
    # arm's waits on the vision. Before the executive charged dear slices in quanta (and while
    # the angle stage was one slice of about 0.9 s) this was 5.0 % on seed 4 (paper's list, before the transit carry);
    # with whole slices it is 1.1-2.0 %, in 10 ms quanta 0.2-0.3 % (seeds 4-6, with the transit carry).
    cfg = f'[detector]\nrank = "{rank}"\n'
    lsi2, _ = run_fake(cfg + LSI2, seed=4, parts_per_bin=8)
    free, _ = run_fake(cfg + '[cpu]\nns_per_op = 0.0\n', seed=4, parts_per_bin=8)
    a, b = steady_cycle(lsi2.trace()), steady_cycle(free.trace())
    assert a["pieces"] >= 8 and b["pieces"] >= 8
    assert abs(a["seconds_per_piece"] - b["seconds_per_piece"]) / b["seconds_per_piece"] < 0.05, (a, b)
    whole = [(c.stats()["end_seconds"] - c.stats()["start_seconds"]) / c.stats()["parts_removed"] for c in (lsi2, free)]
    assert whole[0] > whole[1] * 1.02
    assert lsi2.vision_seconds > 10 * max(free.vision_seconds, 1e-9)
    # Paired: the LSI-2 run's own waits on the vision (none with free vision), and they account
    # for the difference, since the picks are the same.
    w, wf = vision_waits(lsi2.trace()), vision_waits(free.trace())
    assert wf["dispatch_seconds"] == wf["overrun_seconds"] == 0.0
    assert 0 < w["share"] < 0.01, w
    assert a["pieces"] == b["pieces"]
    assert a["seconds"] - b["seconds"] == pytest.approx(w["dispatch_seconds"] + w["overrun_seconds"], abs=0.05)


def test_bad_config_names_the_key():
    from holdsite import _core

    bus = _core.Bus("memq://")
    with pytest.raises(ValueError, match=r"cell.toml:2: unknown key 'modle' in \[cpu\]"):
        _core.Controller(bus, "[cpu]\nmodle = 1\n", "cell.toml")
    with pytest.raises(ValueError, match='cell.toml:2: cpu.model = "fast": out of range; expected one of "ops", "measured", "lsi2"'):
        _core.Controller(bus, '[cpu]\nmodel = "fast"\n', "cell.toml")
    with pytest.raises(ValueError, match="arm.guarded_speed must be a number"):
        _core.Controller(bus, '[arm]\nguarded_speed = "x"\n', "cell.toml")


def test_holdsites_outside_the_bin_are_not_tried_and_the_session_still_ends():
    # A negative margin shrinks "inside the bin" to the floor's central 16 cm square: every other
    # holdsite is skipped (remembered as a failure, so the memory retires it) and never tried.
    ctl, cell = run_fake('[cell]\nsite_margin = -0.10\n', seed=3, parts_per_bin=4)
    st = ctl.stats()
    assert st["finished"] and st["failure"] == ""
    assert st["outside_bin"] > 0
    removed = [p for p in cell.parts if p["where"] == "site"]
    assert len(removed) == st["parts_removed"]
    # Parts whose bar never crosses the central square stay behind; the bins still end empty
    # (after images that offered only outside holdsites), not at the simulated-time cap.
    assert sum(p["where"] == "bin" for p in cell.parts) > 0
    assert st["bin_empty"] == (True, True)
    base, _ = run_fake("", seed=3, parts_per_bin=4)
    assert base.stats()["outside_bin"] == 0  # every fake part lies inside its bin


def _grasps(commands):
    """(guarded move, deepening MOVE or None) for each guarded move that ended in a CLOSE."""
    from holdsite import msg

    K = msg.arm_command_t
    out = []
    for i, c in enumerate(commands[:-2]):
        if c.kind != K.GUARDED_MOVE:
            continue
        nxt, after = commands[i + 1], commands[i + 2]
        if nxt.kind == K.CLOSE:
            out.append((c, None))
        elif nxt.kind == K.MOVE and after.kind == K.CLOSE:
            out.append((c, nxt))
    return out


def test_the_hand_goes_grasp_depth_further_down_the_line_of_sight_before_closing():
    import numpy as np


    ctl, cell = run_fake("[arm]\ngrasp_depth = 0.004\n", seed=3, parts_per_bin=4)
    grasps = _grasps(cell.commands)
    assert grasps and ctl.stats()["parts_removed"] > 0
    assert all(move is not None for _, move in grasps)
    for guarded, move in grasps:
        # From the guarded move's start, the MOVE's target lies on the same line of sight, past
        # where the proximity tripped (the guarded travel) by grasp_depth.
        step = np.array(move.position) - np.array(guarded.position)
        d = np.array(guarded.direction)
        assert np.linalg.norm(np.cross(step, d)) < 1e-6
        assert np.dot(step, d) > 0.004
    ctl0, cell0 = run_fake("[arm]\ngrasp_depth = 0.0\n", seed=3, parts_per_bin=4)
    grasps0 = _grasps(cell0.commands)
    assert grasps0 and all(move is None for _, move in grasps0)


def _carries(commands):
    """The MOVEs of each carry: from the lift after a CLOSE to the OPEN that follows it."""
    K = msg.arm_command_t
    carries, cur, closed = [], None, False
    for c in commands:
        if c.kind == K.CLOSE:
            closed, cur = True, []
        elif c.kind == K.OPEN and closed:
            carries.append(cur)
            closed, cur = False, None
        elif c.kind == K.MOVE and closed:
            cur.append(c)
    return carries


def test_held_parts_are_carried_at_transit_height_and_let_go_over_their_site():
    ctl, cell = run_fake("[arm]\ntransit_z = 0.33\n", seed=3, parts_per_bin=4, wall_y=0.56, wall_top=0.30)
    st = ctl.stats()
    assert st["finished"] and st["parts_removed"] > 0
    # The wall would stop any carry lower than 0.30 m: none was.
    assert cell.wall_hits == 0
    assert sum(p["where"] == "site" for p in cell.parts) == st["parts_removed"]
    for moves in _carries(cell.commands):
        lift, up, over = moves[0], moves[1], moves[2]
        assert lift.position[2] == pytest.approx(0.25)        # out of the pile to the approach height
        assert up.position[:2] == pytest.approx(lift.position[:2]) and up.position[2] == pytest.approx(0.33)
        assert over.position[2] == pytest.approx(0.33)        # then over to the site at transit_z
        assert over.position[1] > 0.7


def test_a_carry_stopped_by_the_wall_lifts_and_goes_on():
    # transit_z no higher than the approach: the first crossing hits the wall (overload); the
    # controller lifts 5 cm and crosses again, and the part still reaches the site.
    ctl, cell = run_fake("[arm]\ntransit_z = 0.25\n", seed=3, parts_per_bin=4, wall_y=0.56, wall_top=0.28)
    st = ctl.stats()
    assert st["finished"] and st["parts_removed"] > 0
    assert cell.wall_hits >= st["parts_removed"]
    assert sum(p["where"] == "site" for p in cell.parts) == st["parts_removed"]
    assert not any(g.outcome == msg.grasp_result_t.DROPPED for g in cell.grasps)


class HookedCell(FakeCell):
    """The first guarded descent ends with an open finger hooked under a part: an overload there,
    and from then on every move overloads at once with the hand where it is (lifting pulls on
    the part), until the jaws close and draw the finger out (the sim's seed-31006 three-type
    session: 176 N on the hand, under a cylinder, the session stopped with the robot wedged)."""

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self.hooked = None  # None: not yet; True: hooked; False: freed
        self.stuck_moves = 0

    def on_command(self, c):
        K = msg.arm_command_t
        if self.hooked is None and c.kind == K.GUARDED_MOVE:
            super().on_command(c)
            self.hooked = True
            self.cmd["result"] = msg.arm_status_t.STOP_OVERLOAD
            return
        if self.hooked and c.kind == K.MOVE:
            self.commands.append(c)
            self.stuck_moves += 1
            self.cmd = dict(id=c.command_id, end_us=self.t + 50 * STEP_US, result=msg.arm_status_t.STOP_OVERLOAD)
            return
        if self.hooked and c.kind == K.CLOSE:
            self.hooked = False
        super().on_command(c)


def test_a_finger_hooked_under_a_part_is_drawn_out_by_closing_the_jaws():
    # Recover (open, lift), unhook (back down, lift) both stop at once; the jaws close where the
    # hand is and it lifts out, and the session goes on to empty the bins.
    ctl, cell = run_fake("", seed=3, parts_per_bin=4, cell_class=HookedCell)
    st = ctl.stats()
    assert cell.hooked is False and cell.stuck_moves >= 2, (cell.hooked, cell.stuck_moves)
    assert st["finished"] and not st["failure"] and st["parts_removed"] > 0, st
    K = msg.arm_command_t
    kinds = [c.kind for c in cell.commands]
    at = kinds.index(K.CLOSE)  # the first close is the unhook's: no grasp was reached before it
    assert kinds[at - 1] == K.MOVE and kinds[at + 1] == K.MOVE
    assert cell.commands[at + 1].position[2] > cell.commands[at].position[2] + 0.01  # out, upwards


def test_a_part_the_beam_misses_in_transit_but_the_jaws_hold_is_delivered():
    ctl, cell = run_fake("", seed=3, parts_per_bin=4, beam_blind_above=0.27)
    st = ctl.stats()
    assert st["finished"] and st["parts_removed"] > 0
    assert sum(p["where"] == "site" for p in cell.parts) == st["parts_removed"]
    assert not any(g.outcome == msg.grasp_result_t.DROPPED for g in cell.grasps)
    # With a carry_min_gap wider than the jaws stay on the part (20 mm), the beam alone decides:
    # the carry is judged lost, and the part is let go where the hand is (over the site: it lands there).
    ctl2, cell2 = run_fake("[arm]\ncarry_min_gap = 0.025\n", seed=3, parts_per_bin=4, beam_blind_above=0.27)
    assert any(g.outcome == msg.grasp_result_t.DROPPED for g in cell2.grasps)
    assert all(p["where"] != "hand" for p in cell2.parts)


def test_a_part_the_beam_misses_after_the_lift_is_carried_by_the_jaws_that_stayed_on_it():
    # The beam is dark from 0.2 m up, so at the lift's end (approach_z 0.25) it says nothing is held
    # (the sim's seed 9102: a rod held at an angle, carried HOME as an empty grasp and out of the
    # session in the hand). The jaws have not closed any further since the CLOSE: held.
    ctl, cell = run_fake("", seed=3, parts_per_bin=4, beam_blind_above=0.2)
    st = ctl.stats()
    assert st["finished"] and st["parts_removed"] == 8, st
    assert not any(g.outcome == msg.grasp_result_t.EMPTY for g in cell.grasps)
    assert all(p["where"] == "site" for p in cell.parts)
    # The beam alone (the encoders' rule off): every attempt reads empty, and the part in the hand
    # goes back down into the pile with the next attempt.
    ctl2, cell2 = run_fake("[arm]\nheld_gap_tolerance = 0.0\n", seed=3, parts_per_bin=4, beam_blind_above=0.2)
    assert ctl2.stats()["parts_removed"] == 0
    assert any(g.outcome == msg.grasp_result_t.EMPTY for g in cell2.grasps)


def test_jaws_that_closed_on_after_the_lift_held_nothing():
    # A part that slips out during the lift lets the grip close on: at the lift's end the jaws are
    # still closing (8 mm apart, as seen in the sim: 20 mm at the CLOSE, 5.7 mm at the lift's end,
    # then shut), not where the CLOSE left them, so that attempt is empty, not a success.
    class Slipping(FakeCell):
        def on_command(self, c):
            z = self.pos[2]
            super().on_command(c)
            if c.kind == msg.arm_command_t.MOVE and self.held is not None and c.position[2] > z + 0.1:
                self.held["where"] = "bin"
                self.held, self.gap = None, 0.008

    ctl, cell = run_fake("", seed=3, parts_per_bin=2, cell_class=Slipping)
    assert ctl.stats()["parts_removed"] == 0
    assert cell.grasps and all(g.outcome == msg.grasp_result_t.EMPTY for g in cell.grasps if g.outcome != msg.grasp_result_t.NO_CONTACT)


def test_the_reach_model_keeps_the_hand_off_the_walls():
    # Geometry of the default cell (config defaults): floor top 0.02 m, floor 0.36 m, walls 0.10 m
    # high leaning 30° out; fingers 8 × 16 × 45 mm at a 30 mm opening, palm 60 × 30 mm.
    ctl, _ = run_fake("", seed=3, parts_per_bin=2)
    cx, cy = 0.35, 0.35
    assert ctl.surface_z(0, cx, cy) == pytest.approx(0.02)
    assert ctl.surface_z(0, cx + 0.18 + 0.03, cy) == pytest.approx(0.02 + 0.03 / math.tan(math.radians(30)))
    assert ctl.surface_z(0, cx + 0.5, cy) == pytest.approx(0.12)  # beyond the walls' reach: their top
    assert ctl.lowest_tcp_z(0, cx, cy, 0.0) == pytest.approx(0.024)  # floor + floor_clearance
    # At the floor's +x edge: jaws closing across the wall put a finger 23 mm up the slope; along
    # it, 8 mm.
    across, along = ctl.lowest_tcp_z(0, cx + 0.18, cy, 0.0), ctl.lowest_tcp_z(0, cx + 0.18, cy, math.pi / 2)
    assert across == pytest.approx(0.02 + 0.023 / math.tan(math.radians(30)) + 0.004)
    assert along == pytest.approx(0.02 + 0.008 / math.tan(math.radians(30)) + 0.004)
    # A holdsite: the image's centre is reachable; at its edge column only with the jaws along the wall.
    cam = ctl.camera(0)
    mid = ctl.reach(0, 63.5, 63.5, 0.0)
    assert mid["reachable"] and mid["lowest"][2] == pytest.approx(0.024, abs=1e-6)
    verdicts = {}
    for angle in (0.0, 90.0):
        w = cam.wrist_angle(0.0, 63.5, math.radians(angle), 0.05)
        verdicts["along" if abs(math.sin(w)) > 0.9 else "across"] = ctl.reach(0, 0.0, 63.5, angle)["reachable"]
    edge_x = cam.point_at_z(0.0, 63.5, 0.05)[0]
    assert abs(abs(edge_x - cx) - 0.18) < 0.01  # the image's edge column is the floor's edge
    assert verdicts == {"across": False, "along": True}


def test_unreachable_holdsites_are_counted_and_their_image_cycles_count():
    # A zero allowance: the fingertips never come within it of the surface (floor_clearance is
    # more), so every holdsite inside the bins is unreachable. None is tried, each image that
    # offered them is an image cycle that removed nothing, and the bins end empty.
    ctl, cell = run_fake("[cell]\nreach_allowance = 0.0\n", seed=3, parts_per_bin=4)
    st = ctl.stats()
    assert st["finished"] and st["failure"] == "" and st["bin_empty"] == (True, True)
    assert st["unreachable"] > 0 and st["attempts"] == 0 and st["parts_removed"] == 0
    assert st["image_cycles"] > 0 and st["not_removed"] == st["image_cycles"]
    base, _ = run_fake("", seed=3, parts_per_bin=4)
    assert base.stats()["unreachable"] == 0


@pytest.mark.parametrize("release_deg", [45.0, 0.0, -30.0])
def test_a_part_is_carried_to_its_site_turned_to_the_release_angle_nearest_its_grasp(release_deg):
    # The site plate is square: the release angle counts modulo 90°, and of those the one nearest
    # the grasp's wrist is taken (the least turning on the way).
    ctl, cell = run_fake(f"[arm]\nrelease_wrist_deg = {release_deg}\n", seed=3, parts_per_bin=4)
    assert ctl.stats()["parts_removed"] > 0
    carries = _carries(cell.commands)
    assert carries
    for moves in carries:
        grasp_wrist = moves[0].wrist_rad
        for m in moves[2:]:  # across to the site and down to the release pose
            k = (math.degrees(m.wrist_rad) - release_deg) / 90.0
            assert k == pytest.approx(round(k), abs=1e-6)
            assert abs(m.wrist_rad) <= math.pi + 1e-9
            assert abs(m.wrist_rad - grasp_wrist) <= math.radians(45.0) + 1e-6 or abs(abs(m.wrist_rad) - math.pi) < math.radians(45)


def test_a_bar_along_a_walls_foot_is_the_seam_and_is_not_tried():
    # The fake camera's edge columns are the floor's edges (u = 0: x = 0.17 m from the centre). A
    # bar along the +x/-x walls (jaws closing along x) within seam_band of the foot is the seam;
    # across it, or farther in, it is a part; seam_band = 0 turns the check off.
    ctl, _ = run_fake("", seed=3, parts_per_bin=2)
    cam = ctl.camera(0)

    def site(u, along):
        for angle in (0.0, 90.0):
            w = cam.wrist_angle(u, 63.5, math.radians(angle), 0.05)
            if (abs(math.cos(w)) > 0.9) == along:
                return ctl.reach(0, u, 63.5, angle)
        raise AssertionError("no angle")

    px = 0.36 / 128
    assert site(2.0, along=True)["on_seam"] and site(125.0, along=True)["on_seam"]  # 6-7 mm from the foot
    assert not site(2.0, along=False)["on_seam"]
    assert not site(2.0 + 0.02 / px, along=True)["on_seam"]  # 26 mm in
    assert not site(63.5, along=True)["on_seam"]
    # A bar there as bright as a part (M at seam_below_t × T and more) is a part.
    u = 2.0
    for angle in (0.0, 90.0):
        if ctl.reach(0, u, 63.5, angle)["on_seam"]:
            assert ctl.reach(0, u, 63.5, angle, 24.9)["on_seam"] and not ctl.reach(0, u, 63.5, angle, 25.0)["on_seam"]
    off, _ = run_fake("[cell]\nseam_band = 0.0\n", seed=3, parts_per_bin=2)
    assert not off.reach(0, 2.0, 63.5, 0.0)["on_seam"] and not off.reach(0, 2.0, 63.5, 90.0)["on_seam"]
