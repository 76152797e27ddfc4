"""The hands as models (include/holdsite/models.hpp): the vacuum cup's seal, its holding force
against Δp·A, its peel about the lip's edge, no seal over a hole or an edge; the wide jaws; the
hand names shared by the cell, the controller and design-filter, and refused when they differ."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("holdsite.sim")  # built only with ODE
from holdsite import _core  # noqa: E402
from holdsite.executables import exe  # noqa: E402
from holdsite.sim import Cell  # noqa: E402

HANDS = _core.part_models()["hands"]
CUP = HANDS["vacuum"]
G = 9.81
# The lip touches on a ring of 2.5 mm beads just inside its 15 mm radius (sim/robot.cpp): a part
# held off-centre pivots about the ring's far edge, 12.5 mm from the centre.
PIVOT = CUP["max_opening"] / 2 - 0.0025


def suction_force(kpa: float) -> float:
    return kpa * 1e3 * math.pi * (CUP["effective_diameter"] / 2) ** 2


def cup_cell(part: str, seed: int = 3, **params) -> Cell:
    # A slow lift (0.2 m/s² in z) makes the held part's load its weight, within 2 %.
    c = Cell(seed=seed, parts=None, params={"hand": "vacuum", "limits.amax_z": 0.2, **params})
    c.load("A", {part: 1})
    return c


def suck_at(c: Cell, x: float, y: float) -> dict:
    """Down onto (x, y) until the proximity sensor trips, 4 mm further (the controller's
    grasp_depth), suction on: the gripper channel's outcome."""
    assert c.move_to(x, y, 0.25)
    assert c.wait(20)
    # Slowly: at 0.2 m/s² the ram stops within 1 mm of the trip.
    assert c.guarded_move_down(0.22, 0.02)
    assert c.wait(20)
    s = c.status()
    # Over a hole the proximity beam (down the cup's axis) sees through it: the lip lands on the
    # ring around it and the bellows takes up the rest of the travel.
    assert s["arm"]["reason"] in ("proximity", "depth_limit"), s["arm"]
    if s["arm"]["reason"] == "proximity":
        assert c.move_to(s["x"], s["y"], s["z"] - 0.004)
        assert c.wait(5)
    assert c.close()
    assert c.wait(2)
    return c.status()


def lift(c: Cell) -> dict:
    s = c.status()
    assert c.move_to(s["x"], s["y"], 0.20)
    c.wait(20)
    c.advance(0.5)
    return c.status()


def test_the_hand_models_have_one_set_of_names():
    assert set(HANDS) == {"pj", "pj-wide", "vacuum"}
    # ... and "both", the jaws and the cup on the tool changer (tests/control/test_both_tools.py).
    assert [k["choices"] for k in _core.config_keys() if (k["table"], k["name"]) == ("arm", "hand")] == [["pj", "pj-wide", "vacuum", "both"]]
    assert Cell(seed=0).hand == "pj"
    assert HANDS["pj"]["max_opening"] == pytest.approx(Cell(seed=0).max_opening)
    wide = Cell(seed=0, params={"hand": "pj-wide"})
    assert wide.max_opening == pytest.approx(HANDS["pj-wide"]["max_opening"]) and wide.max_opening > 0.06
    # The cup's rating is Δp·A over its effective diameter.
    assert CUP["suction_force"] == pytest.approx(suction_force(CUP["vacuum_kpa"]))
    with pytest.raises(ValueError, match="unknown hand 'gripper'.*pj, pj-wide, vacuum"):
        Cell(seed=0, params={"hand": "gripper"})


def test_the_wide_jaws_close_on_a_cylinder_and_lift_it():
    c = Cell(seed=3, parts=None, params={"hand": "pj-wide"})
    c.load("A", {"cylinder": 1})
    p = c.parts()[0]
    x, y, _ = p["feature_centre"]
    ax = p["feature_axis"]
    wrist = math.atan2(ax[1], ax[0]) + math.pi / 2  # close across the axis
    wrist = (wrist + math.pi) % (2 * math.pi) - math.pi
    assert c.move_to(x, y, 0.25, wrist) and c.wait(20)
    assert c.open(HANDS["pj-wide"]["open_width"]) and c.wait(3)
    assert c.guarded_move_down(0.22, 0.08) and c.wait(20)
    s = c.status()
    assert c.move_to(s["x"], s["y"], s["z"] - 0.004, s["wrist"]) and c.wait(5)
    assert c.close(HANDS["pj-wide"]["grip_force"])
    c.advance(1.0)  # the controller's gripper_timeout: the squeezed cylinder rocks by tenths of a mm
    s = c.status()
    assert s["grasp"] and HANDS["pj-wide"]["open_width"] > s["gap"] > 0.055  # on the 60 mm cylinder, near its equator
    s = lift(c)
    assert c.parts_in_hand() == [0] and s["grasp"]
    # The wrist carries the weight, plus what the squeeze, a little off the horizontal, adds
    # (21.8 N for the 18.4 N cylinder), under the 30 N overload limit.
    assert 0.95 * p["mass"] * G < s["hand_force"] < 30.0


def test_the_cup_seals_on_a_cylinder_and_holds_its_weight_within_suction_force():
    c = cup_cell("cylinder")
    p = c.parts()[0]
    s = suck_at(c, *p["feature_centre"][:2])
    assert s["gripper"]["reason"] == "holding" and s["vacuum"] and not s["grasp"]
    s = lift(c)
    assert s["vacuum"] and c.parts_in_hand() == [0]
    # The wrist carries the part's weight (the suction's pull on the lip is internal to the cup).
    assert s["hand_force"] == pytest.approx(p["mass"] * G, rel=0.05)
    assert c.open() and c.wait(1)
    c.advance(1.0)
    assert not c.status()["vacuum"] and c.parts_in_hand() == []


@pytest.mark.parametrize("ratio, holds", [(1.2, True), (0.85, False)])
def test_pull_off_force_is_the_suction_force(ratio, holds):
    """Δp chosen so that Δp·A is `ratio` times the cylinder's weight: above 1 it is carried, below
    it the seal breaks on the lift and the part stays in the bin."""
    mass = cup_cell("cylinder").parts()[0]["mass"]
    kpa = ratio * mass * G / suction_force(1.0)
    c = cup_cell("cylinder", **{"hand.vacuum_kpa": kpa})
    s = suck_at(c, *c.parts()[0]["feature_centre"][:2])
    assert s["vacuum"], "the seal is made whatever the vacuum level"
    s = lift(c)
    assert s["vacuum"] is holds
    assert (c.parts_in_hand() == [0]) is holds
    if not holds:
        assert s["gripper"]["reason"] == "slipped"
        assert c.parts()[0]["location"] == "bin_A"


@pytest.mark.parametrize("share, holds", [(0.5, True), (2.5, False)])
def test_a_part_held_off_centre_peels_off_when_its_moment_beats_the_suction(share, holds):
    """Held at d from its centre of mass, a part on a rigid flat lip pivots about the lip's far
    edge once W d > (F − W) r, i.e. beyond d* = r (F / W − 1) (9 mm for the cylinder): inside it
    the cup holds, well beyond it the lip peels open and the part drops. (Measured: the sim holds
    up to 16.5 mm and peels from 18 mm; docs/sim.md, "The vacuum cup".)"""
    c0 = cup_cell("cylinder")
    p = c0.parts()[0]
    weight = p["mass"] * G
    d_star = PIVOT * (CUP["suction_force"] / weight - 1)
    assert 0.005 < d_star < 0.02
    c = cup_cell("cylinder")
    at = np.array(p["feature_centre"]) + share * d_star * np.array(p["feature_axis"])
    s = suck_at(c, at[0], at[1])
    assert s["vacuum"]
    s = lift(c)
    assert s["vacuum"] is holds and (c.parts_in_hand() == [0]) is holds
    if not holds:
        assert s["gripper"]["reason"] == "slipped"


def rod_ends(c: Cell):
    p = c.parts()[0]
    shaft = np.array(p["feature_centre"])
    axis = np.array(p["feature_axis"])
    return shaft, shaft - 0.070 * axis  # the big end's ring is 70 mm from the shaft's centre


@pytest.mark.parametrize("where", ["big_end_ring", "shaft"])
def test_no_seal_over_a_hole_or_an_edge(where):
    """A connecting rod's big end is a ring (its bore under the lip) and its shaft is 20 mm wide
    (the 30 mm lip overhangs both edges): the cup touches the part but the air gets in."""
    c = cup_cell("connecting_rod", seed=0)
    shaft, ring = rod_ends(c)
    at = ring if where == "big_end_ring" else shaft
    s = suck_at(c, at[0], at[1])
    assert s["palm_contact"], "the lip rests on the part"
    assert s["gripper"]["reason"] == "closed_empty" and not s["vacuum"]
    s = lift(c)
    assert not s["vacuum"] and c.parts_in_hand() == []


def test_the_cell_and_the_controller_must_have_the_same_hand():
    from holdsite.harness import Session

    # Refused on the first arm status, before anything moves: here in the calibration that
    # precedes the drop.
    with pytest.raises(RuntimeError, match='the cell\'s hand is "vacuum" but \\[arm\\] hand is "pj"'):
        Session(seed=1, parts={"connecting_rod": 2}, cell_params={"hand": "vacuum"})
    with pytest.raises(RuntimeError, match='the cell\'s hand is "pj" but \\[arm\\] hand is "pj-wide"'):
        Session(seed=1, parts={"connecting_rod": 2}, config='[arm]\nhand = "pj-wide"\n', cell_params={"hand": "pj"})
    # A session whose calibration is done: the controller stops at once, nothing attempted.
    from holdsite.calibration import calibrate

    text = calibrate(1)["text"]
    s = Session(seed=1, parts={"connecting_rod": 2}, cell=Cell(seed=1, parts={"connecting_rod": 2}, params={"hand": "pj-wide"}),
                calibration=text)
    stats = s.run()
    assert 'the cell\'s hand is "pj-wide" but [arm] hand is "pj"' in stats["failure"]
    assert stats["attempts"] == 0


def test_arm_hand_sets_the_keys_it_stands_for_wherever_the_file_sets_them():
    from holdsite.config import check_config_text

    with pytest.raises(ValueError, match='arm.hand = "jaws": out of range; expected one of "pj", "pj-wide", "vacuum"'):
        check_config_text('[arm]\nhand = "jaws"\n', "cell.toml")
    # The wide jaws' 80 N is refused for the 30 mm jaws, whose rating is 60 N.
    with pytest.raises(ValueError, match="arm.grip_force = 80.0 must be at most the rated force of"):
        check_config_text("[arm]\ngrip_force = 80.0\n", "cell.toml")
    check_config_text('[arm]\ngrip_force = 80.0\nhand = "pj-wide"\n', "cell.toml")
    # An open_width set before the hand is kept (the hand is applied first).
    check_config_text('[arm]\nopen_width = 0.09\nhand = "pj-wide"\n', "cell.toml")
    with pytest.raises(ValueError, match="arm.open_width = 0.09 must be at most arm.hand_opening = 0.03"):
        check_config_text("[arm]\nopen_width = 0.09\n", "cell.toml")


def test_holdsite_sim_refuses_an_unknown_hand():
    r = subprocess.run([exe("holdsite-sim"), "--hand", "gripper", "--lcm-url", "memq://"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert "--hand gripper: unknown hand 'gripper': expected one of pj, pj-wide, vacuum" in r.stderr


def test_design_filter_for_the_wide_jaws(tmp_path):
    out = tmp_path / "cyl.json"
    r = subprocess.run([sys.executable, "-m", "holdsite", "design-filter", "--part", "cylinder", "--hand", "pj-wide", "--out", str(out), "--json"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["hand"] == "pj-wide"
    doc = json.loads(out.read_text())
    assert doc["geometry"]["opening"] == pytest.approx(HANDS["pj-wide"]["open_width"])
    assert doc["geometry"]["finger_thickness"] == pytest.approx(HANDS["pj-wide"]["finger_thickness"])
    # The minus bands reach the open fingers' outer faces: 72 mm / 2 + 10 mm from the centre.
    outer_px = (HANDS["pj-wide"]["open_width"] / 2 + HANDS["pj-wide"]["finger_thickness"]) / (d["mm_per_px"] / 1e3)
    assert d["Lp"] / 2 + d["Lm"] >= outer_px - 1
    for bad, why in (("wide", "unknown hand"),):
        r = subprocess.run([sys.executable, "-m", "holdsite", "design-filter", "--part", "cylinder", "--hand", bad, "--out", str(out)],
                           capture_output=True, text=True, timeout=300)
        assert r.returncode != 0 and why in r.stderr, r.stderr


def test_a_vacuum_session_runs_end_to_end_on_cylinders():
    """The controller with [arm] hand = "vacuum": approach, descend until the proximity trips,
    suction on instead of CLOSE, lift on the vacuum switch, carry, suction off at the site. It
    aims at the jaws' holdsites for now (the cup's own filter is another design)."""
    from holdsite.campaign import PART_SETTINGS
    from holdsite.harness import Session

    config = PART_SETTINGS["cylinder"]["config"] + '[arm]\nhand = "vacuum"\n'
    s = Session(seed=1002, parts={"cylinder": 2}, config=config)
    assert s.cell.hand == "vacuum"
    out = s.run()
    assert out["failure"] == "", out["failure"]
    assert out["parts_delivered"] >= 1 and out["attempts"] >= out["parts_delivered"]
    assert out["parts_delivered"] + out["parts_fallen"] + out["parts_left"] + out["parts_in_hand"] == 4
