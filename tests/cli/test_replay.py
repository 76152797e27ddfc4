"""Session logs in LCM's format: `holdsite run --log`, `holdsite replay`, `holdsite replay --summary`."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

lcm = pytest.importorskip("lcm")
pytest.importorskip("holdsite.sim")  # the harness runs the simulated cell

from holdsite import msg  # noqa: E402

BIN = Path(sys.executable).parent


def holdsite_cmd(*args, ok=True):
    p = subprocess.run([str(BIN / "holdsite"), *map(str, args)], capture_output=True, text=True, timeout=600)
    if ok:
        assert p.returncode == 0, p.stderr
    return p


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    d = tmp_path_factory.mktemp("session")
    log = d / "s.lcmlog"
    holdsite_cmd("run", "--seed", 3, "--parts", "connecting_rod:3", "--out", d / "out", "--log", log, "--quiet")
    return log, json.loads((d / "out" / "summary.json").read_text())


def test_replay_reproduces_every_logged_analysis(session):
    log, _ = session
    out = json.loads(holdsite_cmd("replay", log, "--json").stdout)
    assert out["analyses"] >= 3 and out["reproduced"] == out["analyses"] and out["mismatch_count"] == 0


def test_summary_from_the_log_alone(session):
    log, summary = session
    s = json.loads(holdsite_cmd("replay", "--summary", log, "--json").stdout)
    for k in ("p1", "p2", "p3", "within_three", "images", "attempts", "parts_removed"):
        assert s[k] == pytest.approx(summary[k]), k
    assert sum(s["grasp_outcomes"].values()) == summary["attempts"]


def test_a_tampered_log_is_caught(session, tmp_path):
    log, _ = session
    bad = tmp_path / "bad.lcmlog"
    src, dst = lcm.EventLog(str(log), "r"), lcm.EventLog(str(bad), "w", overwrite=True)
    changed = False
    for ev in src:
        data = ev.data
        if ev.channel.startswith("HOLDSITE_VISION_") and not changed:
            m = msg.holdsite_list_t.decode(data)
            if m.num_holdsites:
                m.holdsites[0].x_px += 2.0
                data, changed = m.encode(), True
        dst.write_event(ev.timestamp, ev.channel, data)
    src.close()
    dst.close()
    assert changed
    p = holdsite_cmd("replay", bad, ok=False)
    assert p.returncode == 1 and "re-detected" in p.stdout


def test_not_a_log(tmp_path):
    junk = tmp_path / "junk.lcmlog"
    junk.write_bytes(b"definitely not an lcm log" * 10)
    p = holdsite_cmd("replay", junk, ok=False)
    assert p.returncode == 2 and "junk.lcmlog" in p.stderr and "Traceback" not in p.stderr
    p = holdsite_cmd("replay", tmp_path / "none.lcmlog", ok=False)
    assert p.returncode == 2 and "no such log" in p.stderr
