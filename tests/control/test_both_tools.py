"""Both tools in one cell ([arm] hand = "both", holdsite-sim --hand both): the pj jaws and the vacuum
cup on a tool changer at a stand. The cell simulates the change (the mounted tool is the one whose
physics acts, the change costs simulated time), the controller runs both filters on each frame and
chooses each attempt's tool from the tools' success rates so far (tool_chooser.hpp), logging the
choice with each attempt; what cannot run with both tools is refused naming the input."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from holdsite import ConfigError, _core
from holdsite.config import check_config_text

pytest.importorskip("holdsite.sim")  # the sessions run the simulated cell
from holdsite import msg  # noqa: E402
from holdsite.harness import Session  # noqa: E402
from holdsite.sim import Cell  # noqa: E402

# One pytest-xdist worker runs the whole module: its module fixtures (whole sessions) are computed once.
pytestmark = pytest.mark.xdist_group("both_tools_session")

BOTH = '[arm]\nhand = "both"\n'
CHANGER = _core.part_models()["tool_changer"]
HIGH = "[calibration]\nz_low = 0.18\nz_high = 0.28\n[arm]\napproach_z = 0.32\n"  # the cylinders' pile (campaign.PART_SETTINGS)


# --- the chooser's arithmetic ------------------------------------------------------------------

def direct_choice(prior, tally, mounted, has_site, attempt_s, change_s, min_rate):
    """The chooser's rule written out: Beta posterior means, each over its expected seconds."""
    rate = [(prior[t][0] + tally[t][1]) / (prior[t][0] + prior[t][1] + tally[t][0]) for t in (0, 1)]
    value = [rate[t] / (attempt_s + (0 if t == mounted else change_s)) if has_site[t] else 0.0 for t in (0, 1)]
    if not any(has_site):
        return -1, rate, value
    if not all(has_site):
        only = 0 if has_site[0] else 1
        return (only if rate[only] >= min_rate else -1), rate, value
    other = 1 - mounted
    return (other if value[other] > value[mounted] else mounted), rate, value


@pytest.mark.parametrize("tally, mounted, has_site", [
    ([(0, 0), (0, 0)], 0, (True, True)),     # before any attempt: the mounted tool (no change to pay)
    ([(1, 0), (0, 0)], 0, (True, True)),     # the jaws failed once: an untried cup is worth its change
    ([(3, 2), (0, 0)], 0, (True, True)),     # 2 of 3: the jaws stay
    ([(10, 7), (4, 1)], 1, (True, True)),    # the jaws' better rate pays for going back
    ([(3, 0), (0, 0)], 0, (True, False)),    # the cup has no site: the jaws, while their rate is not hopeless
    ([(30, 0), (0, 0)], 0, (True, False)),   # ... and then none (1/32 < min_rate)
    ([(0, 0), (0, 0)], 1, (False, False)),   # neither: none
])
@pytest.mark.parametrize("text", ["", "[tools]\nprior_pj = [2.0, 1.0]\nprior_vacuum = [0.5, 0.5]\nattempt_seconds = 5.0\n"
                                      "change_seconds = 6.5\nmin_rate = 0.2\n"])
def test_the_chooser_is_each_tools_beta_posterior_rate_per_expected_second(tally, mounted, has_site, text):
    import tomllib

    keys = {(k["table"], k["name"]): k["default"] for k in _core.config_keys()}
    given = tomllib.loads(text).get("tools", {})

    def key(name):
        return given.get(name, keys[("tools", name)])

    prior = [key("prior_pj"), key("prior_vacuum")]
    got = _core.choose_tool(text, [a for a, _ in tally], [s for _, s in tally], mounted, list(has_site))
    tool, rate, value = direct_choice(prior, tally, mounted, has_site, key("attempt_seconds"), key("change_seconds"), key("min_rate"))
    assert got["tool"] == tool
    assert got["rate"] == pytest.approx(rate, rel=1e-12) and got["value"] == pytest.approx(value, rel=1e-12)


def test_the_stated_priors_and_costs_are_the_documented_defaults():
    keys = {(k["table"], k["name"]): k["default"] for k in _core.config_keys()}
    assert keys[("tools", "prior_pj")] == [1.0, 1.0] and keys[("tools", "prior_vacuum")] == [1.0, 2.0]
    assert keys[("tools", "attempt_seconds")] == 7.0 and keys[("tools", "change_seconds")] == 3.0
    # The mounted jaws until their third failure from the start: 1/4 per 7 s > 1/3 per 10 s > 1/5 per 7 s.
    for failures, tool in ((0, 0), (1, 0), (2, 0), (3, 1)):
        assert _core.choose_tool("", [failures, 0], [0, 0], 0, [True, True])["tool"] == tool, failures
    with pytest.raises(ValueError, match="successes"):
        _core.choose_tool("", [1, 0], [2, 0], 0, [True, True])


# --- refusals ----------------------------------------------------------------------------------

@pytest.mark.parametrize("text, says", [
    (BOTH + '[detector]\nmethod = "cup"\n', 'detector.method = "cup" with arm.hand = "both"'),
    (BOTH + '[detector]\nmethod = "blind"\n', 'detector.method = "blind" with arm.hand = "both"'),
    (BOTH + '[camera]\nkind = "depth"\n', 'arm.hand = "both" with camera.kind = "depth"'),
    (BOTH + '[vision]\nsource = "external"\n', 'arm.hand = "both" with vision.source = "external"'),
    (BOTH + "[tools]\nprior_pj = [0.0, 1.0]\n", "tools.prior_pj"),
    (BOTH + "[tools]\nattempt_seconds = -1.0\n", "tools.attempt_seconds"),
    ('[arm]\nhand = "two"\n', "arm.hand"),
])
def test_what_cannot_run_with_both_tools_is_refused_naming_the_keys(text, says):
    with pytest.raises(ValueError, match=says.replace(".", r"\.")):
        check_config_text(text, "cell.toml")


@pytest.mark.parametrize("cell_hand, config, says", [
    ("pj", BOTH, 'the cell\'s hand is "pj" but [arm] hand is "both"'),
    ("both", "", 'the cell\'s hand is "both/pj" but [arm] hand is "pj"'),
])
def test_a_cell_and_a_controller_that_disagree_on_both_tools_stop_at_the_first_status(cell_hand, config, says):
    import re

    # The harness calibrates its cell first: the controller refuses it there, before anything moves.
    with pytest.raises(RuntimeError, match=re.escape(says)):
        Session(seed=3100, parts={"connecting_rod": 1}, config=config, cell_params={"hand": cell_hand})


def test_run_with_both_tools_refuses_processes_and_a_checkpoint(tmp_path):
    r = subprocess.run([sys.executable, "-m", "holdsite", "run", "--hand", "both", "--processes", "--parts", "cylinder:1",
                        "--out", str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "--hand both with --processes" in r.stderr, r.stderr
    r = subprocess.run([sys.executable, "-m", "holdsite", "run", "--hand", "two", "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "--hand" in r.stderr and "both" in r.stderr
    from holdsite.executables import exe

    r = subprocess.run([exe("holdsite-sim"), "--hand", "both", "--journal", str(tmp_path / "j"), "--checkpoint", str(tmp_path / "c")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "--hand both with --checkpoint" in r.stderr, r.stderr
    with pytest.raises(ValueError, match="cannot be checkpointed"):
        Cell(seed=0, parts=None, params={"hand": "both"}).save_state()
    cfg = tmp_path / "both.toml"
    cfg.write_text(BOTH)
    r = subprocess.run([exe("holdsited"), "--lcm-url", "memq://", "--config", str(cfg), "--checkpoint", str(tmp_path / "k")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "--checkpoint" in r.stderr and 'hand = "both"' in r.stderr, r.stderr


# --- the cell's tool changer ---------------------------------------------------------------------

def test_the_changer_mounts_the_other_tool_at_the_stand_on_the_simulated_clock():
    c = Cell(seed=3, parts=None, params={"hand": "both"})
    c.load("A", {"cylinder": 1})
    assert c.hand == "both/pj" and c.mounted_tool == "pj" and c.status()["gap"] > 0.02  # the jaws, open
    r = c.change_tool("vacuum")
    assert not r and "not at the tool stand" in r.reason  # away from the stand
    assert not c.change_tool("gripper") and "unknown tool" in c.change_tool("gripper").reason
    x, y, z = CHANGER["station"]
    assert c.move_to(x, y, z, 0.0) and c.wait(20)
    t0 = c.time
    assert c.change_tool("vacuum")
    assert c.wait(10)
    s = c.status()
    assert s["gripper"]["reason"] == "changed" and c.mounted_tool == "vacuum" and c.hand == "both/vacuum"
    assert c.time - t0 == pytest.approx(CHANGER["change_seconds"], abs=0.002) and c.tool_changes == 1
    assert s["gap"] == 0.0  # no jaws now
    assert c.change_tool("vacuum") and c.wait(1) and c.status()["gripper"]["reason"] == "mounted"  # already on: at once
    # The cup's physics acts: over the cylinder's middle it seals and lifts it, the jaws' fingers
    # (in their nest) touching nothing.
    p = c.parts()[0]
    px, py, _ = p["feature_centre"]
    assert c.move_to(px, py, 0.25) and c.wait(20)
    assert c.guarded_move_down(0.22, 0.02) and c.wait(20)
    s = c.status()
    assert c.move_to(s["x"], s["y"], s["z"] - 0.004) and c.wait(5)
    assert c.close() and c.wait(2)
    assert c.status()["vacuum"]
    assert c.move_to(s["x"], s["y"], 0.25) and c.wait(20)
    assert c.status()["vacuum"] and c.parts_in_hand() == [0]
    # Nothing goes into a nest held.
    assert c.move_to(x, y, z, 0.0) and c.wait(20)
    r = c.change_tool("pj")
    assert not r and "holds a part" in r.reason


# --- a session with both tools ---------------------------------------------------------------------

@pytest.fixture(scope="module")
def both_session():
    # Rods for the jaws and cylinders for the cup, in each bin.
    s = Session(seed=3100, parts={"connecting_rod": 3, "cylinder": 3}, config=BOTH + HIGH,
                record=msg.pattern(msg.GRASP, msg.STATS, *msg.VISION, msg.TRUTH, msg.ARM_COMMAND))
    while s.run_cycle():
        pass
    return s


def test_a_session_with_both_tools_picks_with_each_and_logs_each_choice(both_session):
    s = both_session
    out = s.summary()
    assert out["verdict"] in ("emptied", "finished"), out
    tools = out["tools"]
    assert tools["pj"]["successes"] >= 1 and tools["vacuum"]["successes"] >= 1, tools
    assert tools["changes"] >= 1 and tools["change_seconds"] >= tools["changes"] * CHANGER["change_seconds"]
    # The vision finished while the arm moved: no attempt waited for an analysis, on the simulated clock.
    assert out["vision_overruns"] == 0
    # Every attempt's log says what the chooser saw, and it is what the session's own outcomes
    # give: each tool's Beta posterior (priors (1, 1) and (1, 2)) over the attempts before it, per
    # expected second.
    tally = {"pj": [0, 0], "vacuum": [0, 0]}
    mounted = "pj"
    for g in s.grasps:
        assert g.num_tools == 2 and list(g.tools) == ["pj", "vacuum"] and g.tool in ("pj", "vacuum")
        want = [(1 + tally["pj"][1]) / (2 + tally["pj"][0]), (1 + tally["vacuum"][1]) / (3 + tally["vacuum"][0])]
        assert list(g.rates) == pytest.approx(want, rel=1e-12)
        for t, v in zip(("pj", "vacuum"), g.parts_per_second):
            if v > 0:  # 0: no site of that tool was left
                r = want[("pj", "vacuum").index(t)]
                assert v == pytest.approx(r / (7.0 + (0 if t == mounted else 3.0)), rel=1e-12)
        assert g.parts_per_second[("pj", "vacuum").index(g.tool)] == max(g.parts_per_second)
        if min(g.parts_per_second) == 0:  # the other tool had no site: this one only while not hopeless
            assert g.rates[("pj", "vacuum").index(g.tool)] >= 0.05
        # A change, exactly when the tool is not the one the last attempt left mounted.
        assert (g.change_seconds > 0) == (g.tool != mounted)
        mounted = g.tool
        tally[g.tool][0] += 1
        tally[g.tool][1] += int(g.outcome == msg.grasp_result_t.SUCCESS)


def test_the_pick_lines_say_each_attempts_tool_and_rates(both_session):
    from holdsite.run_cli import pick_line

    changed = next(g for g in both_session.grasps if g.change_seconds > 0)
    line = pick_line(changed)
    assert f"with {changed.tool} (rates pj {changed.rates[0]:.2f}, vacuum {changed.rates[1]:.2f}; changed in" in line
    old = msg.grasp_result_t()
    assert "with" not in pick_line(old)  # one hand: as before


def test_a_both_tools_log_is_refused_by_replay_and_old_results_still_decode(tmp_path, both_session):
    from holdsite.replay import replay

    log = tmp_path / "both.lcmlog"
    s = Session(seed=3101, parts={"cylinder": 1}, config=BOTH + HIGH, log=str(log))
    for _ in range(2):
        if not s.run_cycle():
            break
    s.log.close()
    with pytest.raises(ValueError, match="both tools"):
        replay(log)
    # A result logged before the tool fields decodes as today's, its tool not recorded.
    old = msg.grasp_result_v1_t()
    old.bin, old.attempt, old.outcome, old.x_px, old.part_id = 1, 2, msg.grasp_result_t.EMPTY, 40.5, -1
    m = msg.decode(msg.GRASP, old.encode())
    assert isinstance(m, msg.grasp_result_t) and m.attempt == 2 and m.x_px == 40.5
    assert m.tool == "" and m.num_tools == 0 and m.change_seconds == 0.0


@pytest.mark.parametrize("parts, fit", [("cylinder", False), ("cylinder,yoke", True), ("connecting_rod", True),
                                        (None, True)])
def test_the_jaws_hold_a_part_type_only_if_it_is_narrower_than_their_opening(parts, fit):
    # The pj jaws open 30 mm: the 60 mm cylinder is not theirs, a 20 mm rod or yoke is; a
    # configuration that names no part types (the default names the rod) keeps the jaws.
    text = BOTH + HIGH + ("" if parts is None else f'[rescore]\nparts = "{parts}"\n')
    assert _core.jaws_hold_any(text) is fit


def test_with_both_tools_a_bin_of_cylinders_gets_no_jaw_attempt():
    # The jaws are mounted first and their prior is the better: before the cylinders' width was
    # weighed, the first attempts were the jaws' (and a session's first 19 or so lost on crests
    # between two darker flanks, docs/results.md).
    s = Session(seed=3102, parts={"cylinder": 4}, config=BOTH + HIGH, record=msg.pattern(msg.GRASP, msg.STATS, msg.ARM_COMMAND))
    for _ in range(3):
        if not s.run_cycle():
            break
    tools = [g.tool for g in s.grasps]
    assert tools and set(tools) == {"vacuum"}, tools
    assert s.summary()["tools"]["changes"] == 1  # the jaws, mounted at the start, for the cup once


def test_a_tool_change_rises_straight_out_of_the_bin_before_it_crosses_to_the_stand(both_session):
    # A change after a failed attempt starts where that attempt left the tool, maybe low in the
    # pile: opened there, then straight up to transit_z, then to the stand (a slant from the pile
    # to the stand caught on parts and walls: "could not reach the tool stand").
    C = msg.arm_command_t
    cmds = [m for ch, m in both_session.messages if ch == msg.ARM_COMMAND]
    changes = [i for i, m in enumerate(cmds) if m.kind in (C.TOOL_PJ, C.TOOL_VACUUM)]
    assert changes
    x, y, z = CHANGER["station"]
    transit_z = {(k["table"], k["name"]): k["default"] for k in _core.config_keys()}[("arm", "transit_z")]
    for i in changes:
        let_go, rise, station = cmds[i - 3], cmds[i - 2], cmds[i - 1]
        assert let_go.kind == C.OPEN and rise.kind == C.MOVE and station.kind == C.MOVE
        assert list(station.position) == pytest.approx([x, y, z])
        assert list(rise.position[:2]) == pytest.approx(list(let_go.position[:2]), abs=1e-3)  # (the hand settles while it opens)
        assert rise.position[2] == pytest.approx(max(let_go.position[2], transit_z), abs=1e-3)


# --- the campaign ------------------------------------------------------------------------------------

def test_the_campaign_runs_a_three_type_bin_with_both_tools():
    from holdsite import campaign

    mix = campaign.parse_mix("connecting_rod:7,yoke:7,cylinder:6")
    spec = campaign.session_spec(mix, "pj", 3100, 20, "", "designed", hand="both")
    assert spec.parts == {"connecting_rod": 7, "yoke": 7, "cylinder": 6}
    assert spec.label["method"] == "designed+both" and spec.name == "mix-connecting_rod7-yoke7-cylinder6/designed+both/seed_3100"
    # Both tools, the tall pile's placement, not the wide jaws' filter sizes nor their cell.
    assert _core.hand_of(spec.config, "spec") == "both" and "approach_z = 0.32" in spec.config and "Lp = 21" not in spec.config
    assert "hand" not in spec.cell_params
    _core.check_controller_config(spec.config, "spec")
    # Each part's own hand by default, as before.
    assert _core.hand_of(campaign.session_spec("cylinder", "pj", 1, 20, "", "designed").config, "spec") == "pj-wide"
    assert campaign.hand_refusal("blind", "intensity", "both") and campaign.hand_refusal("pj", "intensity", "both") is None


@pytest.mark.parametrize("args, said", [
    (["--mix", ""], "--mix"),
    (["--mix", "connecting_rod:7,yoke:-1,cylinder:6"], "--mix"),
    (["--mix", "connecting_rod:700,yoke:7,cylinder:6"], "out of range"),
    (["--mix", "rod:7,yoke:7"], "unknown part type"),
    (["--hands", "both,claw"], "--hands"),
    (["--hands", ""], "--hands"),
])
def test_a_bad_campaign_mix_or_hand_is_refused_naming_the_option(tmp_path, args, said):
    r = subprocess.run([sys.executable, "-m", "holdsite", "campaign", "--methods", "pj", "--arms", "designed", "--seeds", "1",
                        "--no-docs", "--out", str(tmp_path), *args], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and said in r.stderr, r.stderr
    assert not any(tmp_path.iterdir())  # no session ran


def test_config_value_is_what_the_hand_and_then_the_file_make_of_a_key():
    # [arm] hand is applied before the file's other keys, wherever they stand in it.
    def arm(text, name):
        return _core.config_value(text, "arm", name)

    assert arm("", "open_width") == 0.030 and arm('[arm]\nhand = "pj-wide"\n', "open_width") == 0.072
    assert arm(BOTH, "open_width") == 0.030 and arm(BOTH, "hand") == "both"
    assert arm('[arm]\nopen_width = 0.08\nhand = "pj-wide"\n', "open_width") == 0.08
    assert _core.config_value(BOTH + HIGH, "calibration", "z_low") == 0.18
    assert _core.config_value("", "detector", "footprint_check") is False
    from holdsite.config import config_value

    assert config_value(BOTH, "tools", "prior_vacuum") == [1.0, 2.0]
    with pytest.raises(ConfigError, match="unknown key 'nope' in \\[detector\\]"):
        _core.config_value(BOTH, "detector", "nope")
    with pytest.raises(ConfigError, match="arm.hand"):
        _core.config_value('[arm]\nhand = "claw"\n', "detector", "footprint_check")


def test_config_error_is_a_value_error():
    assert issubclass(ConfigError, ValueError)
    assert json.loads(json.dumps(CHANGER))["change_seconds"] == CHANGER["unlock_seconds"] + CHANGER["nest_shift_seconds"] + \
        CHANGER["lock_seconds"]


def test_holdsite_run_with_both_tools_reports_each_tools_attempts(tmp_path):
    """The main job's summary.json with both tools: each tool's attempts and successes, as the
    campaign's summaries have them, and the changes counted."""
    r = subprocess.run([sys.executable, "-m", "holdsite", "run", "--hand", "both", "--parts", "connecting_rod:2", "--seed", "3100",
                        "--out", str(tmp_path / "out"), "--quiet"], capture_output=True, text=True, timeout=600)
    assert r.returncode in (0, 3), r.stderr
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    tools = s["tools"]
    tried = {k: v for k, v in tools.items() if isinstance(v, dict)}
    assert tried and sum(v["attempts"] for v in tried.values()) == s["attempts"]
    assert sum(v["successes"] for v in tried.values()) == s["parts_removed"]
    assert tools["changes"] >= 0 and (tools["changes"] == 0) == (tools["change_seconds"] == 0)




def _jaw_and_veto_scores(s, bin_name, cylinder_m_per_px=None):
    """Each bin_name list's jaw holdsites, scored on their own frame by the controller's filters as
    the message names them (C++ design and rescoring stage): {image_index: [(x, y, jaws' best,
    the cylinder's), ...] in the list's order}, and the filters named (the cylinder's at
    cylinder_m_per_px when the lists name none)."""
    hands = _core.part_models()["hands"]
    frames = {im.image_index: msg.frame_pixels(im) for im in s.images[bin_name]}
    out, names = {}, set()
    for v in s.vision[bin_name]:
        if v.num_holdsites == 0 or v.image_index not in frames:
            continue
        img = frames[v.image_index]
        named = list(zip(v.filter_parts, v.filter_m_per_px))
        names.add(tuple(v.filter_parts))
        if cylinder_m_per_px is not None:
            named.append(("cylinder", cylinder_m_per_px))
        scorers = {False: [], True: []}
        for part, mpp in named:
            wide = part == "cylinder"
            h = hands["pj-wide" if wide else "pj"]
            f = _core.design_filter(part, mpp, h["open_width"], max(img.shape), finger_thickness=h["finger_thickness"],
                                    finger_width=h["finger_width"])
            scorers[wide].append(_core.Rescorer(f["template"], "ncc"))
        rows = []
        for t in v.holdsites:
            a = math.degrees(t.angle_rad)
            rows.append((t.x_px, t.y_px, max(r.score(img, t.x_px, t.y_px, a) for r in scorers[False]),
                         max(r.score(img, t.x_px, t.y_px, a) for r in scorers[True])))
        out[v.image_index] = rows
    return out, names, dict(named).get("cylinder")


def _mixed_session(config):
    s = Session(seed=3103, parts={"connecting_rod": 3, "cylinder": 3}, config=BOTH + HIGH + config, keep_images=64,
                record=msg.pattern(msg.GRASP, *msg.VISION))
    for _ in range(6):
        if not s.run_cycle():
            break
    return s


def test_with_both_tools_the_jaws_leave_a_site_more_like_a_cylinder_to_the_cup():
    # [rescore] veto_wide (the default): each jaw candidate is also scored by the cylinder's filter
    # (designed for pj-wide, the narrowest jaws that open wider); one it scores above every filter
    # of a part the jaws hold ranks after every other jaw site, and the jaws try it only when the
    # cup has no site. On the three-type bin within three went from 0.32-0.43 to 0.72-0.74 on
    # tuning seeds (docs/results.md).
    on = _mixed_session("")
    lists, names, mpp = {}, set(), None
    for b in "AB":
        got, n, m = _jaw_and_veto_scores(on, b)
        lists.update({(b, k): v for k, v in got.items()}), names.update(n)
        mpp = mpp or m
    assert names == {("connecting_rod", "cylinder")} and len(lists) >= 4, lists
    vetoed = 0
    for rows in lists.values():
        flags = [v > j for *_, j, v in rows]
        assert flags == sorted(flags), rows  # every vetoed site after every other
        vetoed += sum(flags)
    assert vetoed > 0, lists
    jaws = [g for g in on.grasps if g.tool == "pj"]
    assert jaws, "no jaw attempt: the rods are the jaws'"
    for g in jaws:
        rows = lists.get(("AB"[g.bin], g.image_index))
        if rows is None:
            continue
        (x, y, j, v), = [r for r in rows if abs(r[0] - g.x_px) < 1e-6 and abs(r[1] - g.y_px) < 1e-6]
        if v > j:  # a cylinder-like site: only when the cup had none (nothing to compare it with)
            assert g.parts_per_second[1] == 0.0, g
    # Without it the lists name the jaws' filters only, and some of the sites are more like a
    # cylinder: what the rule above acts on is there on this seed.
    off = _mixed_session("[rescore]\nveto_wide = false\n")
    plain, named_off = {}, set()
    for b in "AB":
        got, n, _ = _jaw_and_veto_scores(off, b, mpp)
        plain.update(got), named_off.update(n)
    assert named_off == {("connecting_rod",)}
    assert any(v > j for rows in plain.values() for *_, j, v in rows), plain
