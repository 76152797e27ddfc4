"""A depth camera end to end, as a user meets it: `holdsite run --camera depth`, a controller and
a cell of different kinds refused, one calibration file per kind, a depth session's log replayed,
and logs recorded before image_t had its format field still read by replay and spy."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

lcm = pytest.importorskip("lcm")
pytest.importorskip("holdsite.sim")  # the simulated cell

from holdsite import _core, cli, msg  # noqa: E402
from holdsite import spy as spymod  # noqa: E402
from holdsite.harness import Session  # noqa: E402
from holdsite.sim import Cell  # noqa: E402
from conftest import needs_udp  # noqa: E402

BIN = Path(sys.executable).parent


def holdsite_cmd(*args):
    return subprocess.run([str(BIN / "holdsite"), *map(str, args)], capture_output=True, text=True, timeout=900)


@pytest.fixture(scope="module")
def depth_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("depth")
    log = d / "s.lcmlog"
    p = holdsite_cmd("run", "--camera", "depth", "--seed", 3, "--parts", "connecting_rod:3", "--out", d / "out",
                     "--log", log, "--quiet")
    return p, d, json.loads((d / "out" / "summary.json").read_text()), log


def test_run_on_the_depth_camera_picks_the_bins_empty(depth_run):
    p, d, s, log = depth_run
    assert p.returncode == 0, p.stderr
    assert s["camera"] == "depth" and s["verdict"] == "emptied" and s["parts_removed"] >= 5
    assert s["p1"] > 0.5
    # The frames it picked from were depth: 16-bit, in the camera's unit (the calibration before
    # the drop, in the camera's infrared image, is not in the session's log: see below).
    formats = set()
    for e in lcm.EventLog(str(log), "r"):
        if e.channel in msg.CAMERA:
            im = msg.decode_frame(e.data)
            formats.add((im.kind, im.format))
            if im.format == msg.image_t.FORMAT_DEPTH16:
                assert im.depth_mm_per_count == pytest.approx(0.1) and len(im.data) == 2 * im.width * im.height
    assert formats == {(msg.image_t.KIND_BIN, msg.image_t.FORMAT_DEPTH16)}
    cal = _core.read_calibration_file(str(d / "out" / "calibration.txt"))
    assert [c["pose_fingerprint"] for c in cal["cameras"]] == [Cell(seed=3, params={"camera.kind": "depth"}).camera_fingerprint(b)
                                                              for b in "AB"]


def test_the_depth_sessions_log_replays(depth_run):
    _, d, _, log = depth_run
    cfg = d / "depth.toml"
    cfg.write_text('[camera]\nkind = "depth"\n')
    # The session's lists were rescored by the filters designed in height, and name them.
    lists = [msg.decode(e.channel, e.data) for e in lcm.EventLog(str(log), "r") if e.channel in msg.VISION]
    named = {tuple(v.filter_parts) for v in lists if v.num_holdsites > 0}
    assert named == {("connecting_rod",)}, named
    p = holdsite_cmd("replay", log, "--config", cfg, "--json")
    assert p.returncode == 0, p.stderr
    r = json.loads(p.stdout)
    assert r["analyses"] > 0 and r["reproduced"] == r["analyses"], r["mismatches"]


def test_a_session_with_the_section_check_replays(tmp_path):
    """[rescore] section_length on the depth camera: replay re-ranks the logged frames with the
    twin's section check (design.section_continues) and reproduces every list."""
    cfg = tmp_path / "section.toml"
    cfg.write_text('[camera]\nkind = "depth"\n[rescore]\nsection_length = 38.0\nsection_drop = 6.0\n')
    log = tmp_path / "s.lcmlog"
    p = holdsite_cmd("run", "--config", cfg, "--seed", 4, "--parts", "connecting_rod:4", "--out", tmp_path / "out",
                     "--log", log, "--quiet")
    assert p.returncode == 0, p.stderr
    p = holdsite_cmd("replay", log, "--config", cfg, "--json")
    assert p.returncode == 0, p.stderr
    r = json.loads(p.stdout)
    assert r["analyses"] > 0 and r["reproduced"] == r["analyses"], r["mismatches"]
    # Without the check the same frames rank otherwise somewhere: the replay did apply it.
    plain = tmp_path / "plain.toml"
    plain.write_text('[camera]\nkind = "depth"\n[rescore]\nsection_length = 0.0\n')
    r0 = json.loads(holdsite_cmd("replay", log, "--config", plain, "--json").stdout)
    assert r0["reproduced"] < r0["analyses"], r0


def test_a_cell_and_a_controller_of_different_kinds_are_refused():
    # The controller's [camera] kind is intensity, the cell's cameras depth: its first frame (a
    # calibration picture, the depth camera's infrared) stops the session, naming both kinds.
    cell = Cell(seed=1, parts={"connecting_rod": 2}, params={"camera.kind": "depth"})
    s = Session(seed=1, parts={"connecting_rod": 2}, cell=cell, config="[session]\nmax_sim_seconds = 30.0\n")
    while s.run_cycle():
        pass
    failure = s.controller.stats()["failure"]
    assert "is a depth camera" in failure and '[camera] kind = "intensity"' in failure, failure
    assert "calibration frame 0" in failure and "a depth camera's infrared image" in failure, failure
    assert s.controller.stats()["attempts"] == 0
    # The other way round: a depth controller refuses an intensity cell's gray frames.
    cell = Cell(seed=1, parts={"connecting_rod": 2})
    s = Session(seed=1, parts={"connecting_rod": 2}, cell=cell,
                config='[camera]\nkind = "depth"\n[rescore]\nfilter = "none"\n[session]\nmax_sim_seconds = 30.0\n')
    while s.run_cycle():
        pass
    failure = s.controller.stats()["failure"]
    assert "is an intensity camera" in failure and '[camera] kind = "depth"' in failure, failure


def test_depth_unit_mismatch_is_refused():
    cell = Cell(seed=1, parts={"connecting_rod": 2}, params={"camera.kind": "depth", "camera.depth_mm_per_count": 1.0})
    s = Session(seed=1, parts={"connecting_rod": 2}, cell=cell,
                config='[camera]\nkind = "depth"\n[rescore]\nfilter = "none"\n[session]\nmax_sim_seconds = 60.0\n')
    while s.run_cycle():
        pass
    failure = s.controller.stats()["failure"]
    assert "1.000000 mm per count" in failure and "depth_mm_per_count = 0.100000" in failure, failure


def test_options_that_cannot_hold_together_exit_2(tmp_path):
    depth = tmp_path / "depth.toml"
    depth.write_text('[camera]\nkind = "depth"\n')
    p = holdsite_cmd("run", "--camera", "intensity", "--config", depth, "--out", tmp_path / "o")
    assert p.returncode == 2 and '--camera intensity, but' in p.stderr and 'kind = "depth"' in p.stderr
    # A filter file is designed for intensity: named on a depth camera, refused saying so.
    from holdsite import design

    filt = tmp_path / "filter.json"
    design.save_filter(design.design("connecting_rod", "pj"), filt, png=False)
    cfg = tmp_path / "file.toml"
    cfg.write_text(f'[rescore]\nfilter = "{filt}"\n')
    p = holdsite_cmd("run", "--camera", "depth", "--config", cfg, "--out", tmp_path / "o")
    assert p.returncode == 2 and f'rescore.filter = "{filt}" with camera.kind = "depth"' in p.stderr, p.stderr
    brightest = tmp_path / "brightest.toml"
    brightest.write_text('[detector]\nmethod = "brightest"\n')
    p = holdsite_cmd("run", "--camera", "depth", "--config", brightest, "--out", tmp_path / "o")
    assert p.returncode == 2 and 'detector.method = "brightest" with camera.kind = "depth"' in p.stderr, p.stderr
    p = subprocess.run([str(BIN / "holdsite-sim"), "--camera", "sonar"], capture_output=True, text=True, timeout=10)
    assert p.returncode == 2 and '--camera must be "intensity" or "depth", got "sonar"' in p.stderr


def test_one_calibration_file_per_camera_kind(tmp_path):
    p = subprocess.run([str(BIN / "holdsite"), "calibrate", "--camera", "depth"], cwd=tmp_path, capture_output=True,
                       text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    depth_file = tmp_path / "results" / "calibration" / "calibration_depth.txt"
    assert depth_file.exists() and not (tmp_path / "results" / "calibration" / "calibration.txt").exists()
    cal = _core.read_calibration_file(str(depth_file))
    assert max(max(c["residual_px"]) for c in cal["cameras"]) < _core.MAX_CALIBRATION_RESIDUAL_PX
    # Made for the depth camera, refused by the intensity camera (its fingerprint is another).
    cfg = tmp_path / "cell.toml"
    cfg.write_text(f'[calibration]\nfile = "{depth_file}"\n')
    p = holdsite_cmd("run", "--camera", "intensity", "--config", cfg, "--parts", "connecting_rod:1", "--out", tmp_path / "o")
    assert p.returncode == 2 and "calibrate again" in p.stderr, p.stderr


def as_recorded_before_the_format_field(log: Path, old: Path) -> int:
    """The log with every frame as the build before image_t's format field wrote it: an image_v1_t
    (whose fingerprint and bytes are the old image_t's). Returns the frames rewritten."""
    out = lcm.EventLog(str(old), "w", overwrite=True)
    n = 0
    for e in lcm.EventLog(str(log), "r"):
        data = e.data
        if e.channel in msg.CAMERA:
            im = msg.image_t.decode(data)
            assert im.format == msg.image_t.FORMAT_GRAY8
            v1 = msg.image_v1_t()
            for name in msg.image_v1_t.__slots__:
                setattr(v1, name, getattr(im, name))
            data = v1.encode()
            n += 1
        out.write_event(e.timestamp, e.channel, data)
    out.close()
    return n


# The fingerprint of image_t before its format field (lcm-gen of the old definition), so that the
# kept definition is known to be byte-for-byte the one old logs hold.
OLD_IMAGE_T_FINGERPRINT = "d8197c5ae548c1d8"


def test_logs_recorded_before_the_format_field_still_decode(tmp_path):
    assert msg.image_v1_t._get_packed_fingerprint().hex() == OLD_IMAGE_T_FINGERPRINT
    log, old = tmp_path / "new.lcmlog", tmp_path / "old.lcmlog"
    p = holdsite_cmd("run", "--seed", 3, "--parts", "connecting_rod:2", "--out", tmp_path / "o", "--log", log, "--quiet")
    assert p.returncode in (0, 3), p.stderr
    assert as_recorded_before_the_format_field(log, old) > 0
    new_r, old_r = (json.loads(holdsite_cmd("replay", f, "--json").stdout) for f in (log, old))
    assert old_r["analyses"] == new_r["analyses"] > 0 and old_r["reproduced"] == old_r["analyses"]
    assert old_r["undecodable"] == 0
    new_s, old_s = (json.loads(holdsite_cmd("replay", f, "--summary", "--json").stdout) for f in (log, old))
    assert old_s == new_s and old_s["bin_images_logged"]["A"] > 0
    # spy names and decodes the old frames by their fingerprint.
    spy = spymod.Spy(spymod.load_types())
    for e in lcm.EventLog(str(old), "r"):
        if e.channel in msg.CAMERA:
            spy.handle(e.channel, e.data)
            break
    row = next(r for r in spy.rows() if r["channel"] in msg.CAMERA)
    assert row["type"] == "image_v1_t"
    fields = spy.decoded(row["channel"])
    assert fields["width"] == 128 and fields["kind"] in (0, 1)
    # And the frame decodes as an image_t of 8-bit gray for every reader of frames.
    e = next(e for e in lcm.EventLog(str(old), "r") if e.channel in msg.CAMERA)
    im = msg.decode_frame(e.data)
    assert im.format == msg.image_t.FORMAT_GRAY8 and msg.frame_pixels(im).dtype == np.uint8


def test_campaign_rows_per_camera_where_the_method_runs():
    from holdsite import campaign

    spec = campaign.session_spec("connecting_rod", "pj", 5, 20, "", "clearance", camera="depth")
    assert spec.cell_params["camera.kind"] == "depth" and spec.label["method"] == "clearance-depth"
    assert spec.name == "connecting_rod/clearance-depth/seed_5"
    _core.check_controller_config(spec.config, "spec")  # the depth camera's configuration holds together
    same = campaign.session_spec("connecting_rod", "pj", 5, 20, "", "clearance")
    assert "camera.kind" not in same.cell_params and same.name == "connecting_rod/clearance/seed_5"
    # On depth every PJ arm (the designed filters in height) and external nodes run; on intensity everything.
    runs = {(m, a): campaign.applies(m, a, "depth") for m, a in
            [("pj", "designed"), ("pj", "clearance"), ("pj", "paper"), ("blind", None), ("brightest", None), ("external", None)]}
    assert [k for k, v in runs.items() if v] == [("pj", "designed"), ("pj", "clearance"), ("pj", "paper"), ("external", None)]
    _core.check_controller_config(campaign.session_spec("connecting_rod", "pj", 5, 20, "", "designed", camera="depth").config, "spec")
    assert all(campaign.applies(m, a, "intensity") for m, a in runs)
    assert cli.main(["campaign", "--methods", "brightest", "--camera", "depth", "--no-docs", "--out", "/nonexistent"]) == 2


def test_an_external_node_gets_the_depth_frame_as_the_camera_sends_it():
    import holdsite

    counts = np.array([[0, 9000, 9001], [8880, 0, 9002]], np.uint16)
    im = msg.image_t()
    im.request_id, im.bin, im.image_index, im.width, im.height = 3, 0, 1, 3, 2
    im.kind, im.format, im.depth_mm_per_count = msg.image_t.KIND_BIN, msg.image_t.FORMAT_DEPTH16, 0.1
    im.data = counts.astype("<u2").tobytes()
    im.size = len(im.data)
    seen = []

    def fn(image):
        seen.append(image.copy())
        return [(1, 1, 0.0, 1.0)]

    node = holdsite.vision_node(fn, name="depth")
    (ch, data), = node.handle(msg.CAMERA[0], im.encode())
    assert seen[0].dtype == np.uint16 and np.array_equal(seen[0], counts)  # distance counts, 0 = no data
    assert msg.ext_vision_t.decode(data).num_sites == 1


@needs_udp
def test_the_two_processes_on_the_depth_camera_give_the_in_process_summary(tmp_path):
    import random

    url = f"udpm://239.255.76.67:{random.randint(7700, 7990)}?ttl=0"
    runs = {}
    for mode, extra in (("in", []), ("proc", ["--processes", "--lcm-url", url])):
        p = holdsite_cmd("run", "--camera", "depth", "--parts", "connecting_rod:2", "--seed", 3, "--out", tmp_path / mode,
                         "--quiet", *extra)
        assert p.returncode in (0, 3), p.stderr
        runs[mode] = json.loads((tmp_path / mode / "summary.json").read_text())
    skip = {"wall_seconds", "real_time_factor", "mode", "restarts", "overlays"}
    a, b = runs["in"], runs["proc"]
    assert a["camera"] == b["camera"] == "depth"
    assert {k: v for k, v in a.items() if k not in skip} == {k: v for k, v in b.items() if k not in skip}
