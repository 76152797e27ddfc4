"""The vacuum cup's holdsites in the controller ([detector] method = "cup", which follows [arm] hand =
"vacuum"): a session with the cup picks cylinders, what the controller proposes is what the NumPy
twin (holdsite.cup_filter.cup_propose) finds on the same frames, and each tool's filter is refused
with the other tool."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from holdsite import ConfigError
from holdsite.config import check_config_text

pytest.importorskip("holdsite.sim")  # the sessions run the simulated cell
from holdsite import msg  # noqa: E402
from holdsite.cup_filter import cup_propose  # noqa: E402
from holdsite.harness import Session  # noqa: E402

VACUUM = '[arm]\nhand = "vacuum"\n'


def test_a_vacuum_run_on_cylinders_removes_parts(tmp_path):
    r = subprocess.run([sys.executable, "-m", "holdsite", "run", "--hand", "vacuum", "--parts", "cylinder:5", "--seed", "3001",
                        "--quiet", "--overlays", "0", "--out", str(tmp_path)], capture_output=True, text=True, timeout=900)
    assert r.returncode in (0, 3), r.stderr  # 3: the session ended with parts left
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["verdict"] in ("emptied", "finished"), s
    assert s["parts_removed"] >= 2 and s["parts_fallen"] == 0, s  # of 10


def test_the_controller_proposes_what_the_numpy_twin_finds_on_the_frames():
    s = Session(seed=3002, parts={"cylinder": 5}, config=VACUUM, keep_images=1000)
    while len(s.vision["A"]) + len(s.vision["B"]) < 8 and s.run_cycle():
        pass
    compared = 0
    for b in "AB":
        frames = {im.image_index: im for im in s.images[b]}
        for v in s.vision[b]:
            # Frames analysed with no failure remembered (the twin's memory would have to replay
            # the grasps'): at least each bin's first.
            if v.inhibited_sites or v.image_index not in frames:
                continue
            im = frames[v.image_index]
            img = np.frombuffer(bytes(im.data), np.uint8).reshape(im.height, im.width)
            want = cup_propose(img)
            got = [(h.x_px, h.y_px, h.magnitude) for h in v.holdsites]
            assert got == [(h["cx"], h["cy"], pytest.approx(h["magnitude"], abs=1e-9)) for h in want], (b, v.image_index)
            assert v.empty == (not want)
            assert all(h.angle_rad == 0.0 for h in v.holdsites)  # a cup has no closing direction
            compared += 1
    assert compared >= 2
    assert sum(g.outcome == msg.grasp_result_t.SUCCESS for g in s.grasps) >= 1


@pytest.mark.parametrize("text, says", [
    (VACUUM + '[detector]\nmethod = "pj"\n', 'detector.method = "pj" with arm.hand = "vacuum"'),
    ('[arm]\nhand = "pj-wide"\n[detector]\nmethod = "cup"\n', 'detector.method = "cup" with arm.hand = "pj-wide"'),
    ('[detector]\nmethod = "cup"\n', 'detector.method = "cup" with arm.hand = "pj"'),
])
def test_a_tool_with_the_other_tools_filter_is_refused_naming_both_keys(text, says):
    with pytest.raises(ValueError, match=says.replace(".", r"\.")):
        check_config_text(text, "cell.toml")
    with pytest.raises(ConfigError, match="detector.method"):
        Session(seed=1, parts={"cylinder": 1}, config=text)


def test_the_filter_follows_the_hand_unless_set(tmp_path):
    from holdsite import _core
    from holdsite.design import design, save_filter

    # Either order in the file: the hand is read first, a method named is the file's.
    check_config_text(VACUUM, "cell.toml")
    check_config_text('[detector]\nmethod = "brightest"\n' + VACUUM, "cell.toml")  # a baseline is either tool's
    check_config_text('[detector]\nmethod = "cup"\n' + VACUUM, "cell.toml")
    keys = {(k["table"], k["name"]): k for k in _core.config_keys()}
    assert keys[("detector", "method")]["choices"] == ["pj", "cup", "blind", "brightest"]
    with pytest.raises(ValueError, match="cup_lip = 12: expected 3 times an odd block side"):
        check_config_text(VACUUM + '[detector]\ncup_lip = 12\n', "cell.toml")
    # A filter file re-ranks jaw holdsites: refused with the cup's.
    jaws = tmp_path / "rod.json"
    save_filter(design("connecting_rod"), jaws, png=False)
    with pytest.raises(ValueError, match=f'rescore.filter = "{jaws}" with detector.method = "cup"'):
        check_config_text(VACUUM + f'[rescore]\nfilter = "{jaws}"\n', "cell.toml")


def test_the_key_defaults_are_the_cylinder_design():
    """[detector] cup_* are holdsite design-filter --hand vacuum --part cylinder's, at 128²."""
    from holdsite import _core
    from holdsite.cup_filter import design_cup

    d = design_cup("cylinder")
    keys = {k["name"]: k["default_toml"] for k in _core.config_keys() if k["table"] == "detector"}
    assert (int(keys["cup_lip"]), int(keys["cup_max_spread"]), int(keys["cup_max_var"])) == (d["lip"], d["max_spread"], d["max_var"])
    assert float(keys["cup_T"]) == d["T_gray"]
    assert float(keys["cup_part_length"]) == d["part_length"] and float(keys["cup_max_slope"]) == d["max_slope"]
    assert float(keys["cup_face_T"]) == d["face_T"]


def test_a_cup_sessions_log_replays_through_the_cup_filter(tmp_path):
    """holdsite replay re-runs the cup's filter on a vacuum session's frames (the log's statuses
    name the hand), with the failure memory replayed from the logged grasps."""
    from holdsite.replay import replay

    log = tmp_path / "cup.lcmlog"
    s = Session(seed=3001, parts={"cylinder": 5}, config=VACUUM, log=str(log))
    s.run()
    s.close_log()
    r = replay(str(log))
    assert r["analyses"] >= 4 and r["reproduced"] == r["analyses"], r
    # With the jaws' filter it would not be the same session: the configuration says which.
    cfg = tmp_path / "cell.toml"
    cfg.write_text(VACUUM)
    assert replay(str(log), str(cfg))["reproduced"] == r["analyses"]
