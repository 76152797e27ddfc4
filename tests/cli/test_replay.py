"""Session logs in LCM's format: `holdsite run --log`, `holdsite replay`, `holdsite replay --summary`."""

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

lcm = pytest.importorskip("lcm")
pytest.importorskip("holdsite.sim")  # the harness runs the simulated cell

from holdsite import msg  # noqa: E402
from conftest import needs_udp  # noqa: E402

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
    # Replay needs a session that ran to its end, not one that emptied its bins: exit 3 with the
    # verdict "finished" (a part left where no holdsite reached T) is such a session too.
    p = holdsite_cmd("run", "--seed", 3, "--parts", "connecting_rod:3", "--out", d / "out", "--log", log, "--quiet", ok=False)
    summary = json.loads((d / "out" / "summary.json").read_text())
    assert p.returncode in (0, 3) and summary["verdict"] in ("finished", "emptied"), (p.returncode, p.stderr)
    return log, summary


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


def test_skipped_holdsites_are_replayed(tmp_path):
    """Holdsites passed over without an attempt (out of reach, outside the bin) enter the failure
    memory: the log carries them (HOLDSITE_SKIP), and a replay without them re-detects differently."""
    cfg = tmp_path / "c.toml"
    cfg.write_text("[cell]\nreach_allowance = 0.0\n")  # the fingertips never come that close: every site is out of reach
    log = tmp_path / "s.lcmlog"
    holdsite_cmd("run", "--seed", 3, "--parts", "connecting_rod:3", "--config", cfg, "--out", tmp_path / "out", "--log", log,
                 "--quiet", ok=False)
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    skips = [msg.holdsite_skip_t.decode(ev.data) for ev in lcm.EventLog(str(log), "r") if ev.channel == msg.SKIP]
    assert summary["unreachable"] == len(skips) > 0
    assert all(k.reason == msg.holdsite_skip_t.UNREACHABLE for k in skips)
    out = json.loads(holdsite_cmd("replay", log, "--json", "--config", cfg).stdout)
    assert out["analyses"] >= 4 and out["reproduced"] == out["analyses"]
    stripped = tmp_path / "noskip.lcmlog"
    _rewrite(log, stripped, lambda ch, data, n: None if ch == msg.SKIP else data)
    p = holdsite_cmd("replay", stripped, "--json", "--config", cfg, ok=False)
    assert p.returncode == 1 and json.loads(p.stdout)["mismatch_count"] > 0


def test_not_a_log(tmp_path):
    junk = tmp_path / "junk.lcmlog"
    junk.write_bytes(b"definitely not an lcm log" * 10)
    p = holdsite_cmd("replay", junk, ok=False)
    assert p.returncode == 2 and "junk.lcmlog" in p.stderr and "Traceback" not in p.stderr
    p = holdsite_cmd("replay", tmp_path / "none.lcmlog", ok=False)
    assert p.returncode == 2 and "no such log" in p.stderr


# --- damaged, cut and interrupted logs -------------------------------------------------------------

def _rewrite(src, dst, change):
    """Copies the log, each event's data passed through change(channel, data, seen) (None drops it)."""
    a, b = lcm.EventLog(str(src), "r"), lcm.EventLog(str(dst), "w", overwrite=True)
    seen: dict[str, int] = {}
    for ev in a:
        data = change(ev.channel, ev.data, seen.get(ev.channel, 0))
        seen[ev.channel] = seen.get(ev.channel, 0) + 1
        if data is not None:
            b.write_event(ev.timestamp, ev.channel, data)
    a.close()
    b.close()


@pytest.mark.parametrize("channel", ["HOLDSITE_VISION_A", "HOLDSITE_GRASP", "HOLDSITE_STATS", "HOLDSITE_CAMERA_B",
                                     "HOLDSITE_TRUTH", "HOLDSITE_ARM_STATUS"])
def test_a_cut_short_message_is_counted_and_skipped(session, tmp_path, channel):
    log, _ = session
    bad = tmp_path / "cut.lcmlog"
    # The second message of the channel, cut to half its length (the first may be a calibration frame).
    _rewrite(log, bad, lambda ch, data, k: data[: len(data) // 2] if ch == channel and k == 1 else data)
    p = holdsite_cmd("replay", bad, "--json", ok=False)
    assert p.returncode in (0, 1) and "Traceback" not in p.stderr, p.stderr   # 1: a lost failure changes the memory
    assert json.loads(p.stdout)["undecodable"] == 1
    s = json.loads(holdsite_cmd("replay", "--summary", bad, "--json").stdout)
    assert s["undecodable"] == 1
    text = holdsite_cmd("replay", "--summary", bad).stdout
    assert "1 undecodable messages skipped" in text


# arm_status_t's fingerprint before the hands added `vacuum` and `hand` (lcm-gen of main at
# 9417d45): what every log recorded until then carries on HOLDSITE_ARM_STATUS.
ARM_STATUS_V1_FINGERPRINT = 0xD5F023EB5C595A4D


def test_a_log_recorded_before_the_hands_replays_as_it_did(session, tmp_path):
    """A log whose arm statuses have the old definition of arm_status_t (no `vacuum`, no `hand`),
    byte for byte what the older build wrote: replay, its summary and msg.decode read it as the
    same session, with nothing undecodable; the statuses come back as the pj hand's."""
    log, _ = session
    assert int.from_bytes(msg.arm_status_v1_t._get_packed_fingerprint(), "big") == ARM_STATUS_V1_FINGERPRINT
    assert msg.arm_status_t._get_packed_fingerprint() != msg.arm_status_v1_t._get_packed_fingerprint()
    old = tmp_path / "old.lcmlog"
    statuses = []

    def as_v1(ch, data, k):
        if ch != msg.ARM_STATUS:
            return data
        s = msg.arm_status_t.decode(data)
        statuses.append(s)
        v1 = msg.arm_status_v1_t()
        for name in msg.arm_status_v1_t.__slots__:
            setattr(v1, name, getattr(s, name))
        return v1.encode()

    _rewrite(log, old, as_v1)
    assert statuses and all(s.hand == "pj" and not s.vacuum for s in statuses)
    new_replay = json.loads(holdsite_cmd("replay", log, "--json").stdout)
    old_replay = json.loads(holdsite_cmd("replay", old, "--json").stdout)
    assert old_replay == new_replay and old_replay["undecodable"] == 0, old_replay
    new_summary = json.loads(holdsite_cmd("replay", "--summary", log, "--json").stdout)
    old_summary = json.loads(holdsite_cmd("replay", "--summary", old, "--json").stdout)
    assert old_summary == new_summary and old_summary["undecodable"] == 0
    decoded = [msg.decode(ev.channel, ev.data) for ev in lcm.EventLog(str(old), "r") if ev.channel == msg.ARM_STATUS]
    assert [type(m) for m in decoded] == [msg.arm_status_t] * len(statuses)
    assert [m.encode() for m in decoded] == [s.encode() for s in statuses]  # every field as recorded, hand "pj"
    # holdsite spy names the definition it decoded a message with.
    from holdsite.spy import Spy, load_types

    spy = Spy(load_types(("holdsite.msg",)))
    spy.handle(msg.ARM_STATUS, next(ev.data for ev in lcm.EventLog(str(old), "r") if ev.channel == msg.ARM_STATUS))
    assert spy.rows()[0]["type"] == "arm_status_v1_t" and spy.rows()[0]["malformed"] == 0
    assert spy.decoded(msg.ARM_STATUS)["sequence"] == statuses[0].sequence


def test_a_message_naming_a_third_bin_is_undecodable(session, tmp_path):
    log, _ = session
    bad = tmp_path / "bin.lcmlog"

    def third_bin(ch, data, k):
        if ch == msg.GRASP and k == 0:
            g = msg.grasp_result_t.decode(data)
            g.bin = 2
            return g.encode()
        return data

    _rewrite(log, bad, third_bin)
    p = holdsite_cmd("replay", bad, "--json", ok=False)
    assert "Traceback" not in p.stderr and json.loads(p.stdout)["undecodable"] == 1


def _outcomes_agree(s):
    removed = msg.outcome_words(msg.grasp_result_t.SUCCESS)
    assert s["grasp_results_consistent"], s
    assert s["grasp_outcomes"].get(removed, 0) == s["parts_removed"], s
    assert sum(s["grasp_outcomes"].values()) + s["attempts_under_way"] == s["attempts"], s
    assert s["attempts_under_way"] in (0, 1)


def test_the_numbers_of_a_cut_log_agree(session, tmp_path):
    log, _ = session
    whole = log.read_bytes()
    cut = tmp_path / "cut.lcmlog"
    checked = 0
    for n in range(len(whole) // 10, len(whole) - 1000, len(whole) // 23):
        cut.write_bytes(whole[:n])
        p = holdsite_cmd("replay", "--summary", cut, "--json", ok=False)
        if p.returncode == 2 and "no HOLDSITE_STATS" in p.stderr:
            continue  # cut before the first statistics
        assert p.returncode == 0, p.stderr
        s = json.loads(p.stdout)
        _outcomes_agree(s)
        assert s["verdict"] == "interrupted" and not s["finished"] and not s["ended"]
        text = holdsite_cmd("replay", "--summary", cut).stdout
        assert "interrupted: the log ends before the session's end" in text and "finished" not in text
        if s["after_last_stats"]["grasp_outcomes"]:
            assert "after the last statistics" in text
        checked += 1
    assert checked >= 10


def test_a_whole_log_says_finished(session):
    log, summary = session
    s = json.loads(holdsite_cmd("replay", "--summary", log, "--json").stdout)
    _outcomes_agree(s)
    assert s["attempts_under_way"] == 0 and s["after_last_stats"]["grasp_outcomes"] == {}
    assert (s["verdict"], s["finished"], s["ended"]) == ("finished", True, True) == ("finished", summary["finished"], True)
    assert "finished: both bins emptied" in holdsite_cmd("replay", "--summary", log).stdout


def _interrupted_run(tmp_path, *extra):
    """`holdsite run --log`, interrupted (SIGINT, as Ctrl-C) once two picks have been reported."""
    import signal

    log = tmp_path / "i.lcmlog"
    p = subprocess.Popen([str(BIN / "holdsite"), "run", "--seed", "4", "--parts", "connecting_rod:10", "--out",
                          str(tmp_path / "o"), "--log", str(log), *extra], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    picks = 0
    for line in p.stderr:
        picks += bool(re.match(r"t=\s*[\d.]+ s  bin [AB]  image\s+\d+  attempt \d", line))  # holdsite run's pick line
        if picks == 2:
            break
    p.send_signal(signal.SIGINT)
    p.communicate(timeout=120)
    assert picks == 2 and p.returncode == 130
    return log


def test_an_interrupted_session_log_says_so(tmp_path):
    log = _interrupted_run(tmp_path)
    s = json.loads(holdsite_cmd("replay", "--summary", log, "--json").stdout)
    assert (s["verdict"], s["finished"], s["ended"]) == ("interrupted", False, False)
    _outcomes_agree(s)
    assert "interrupted: the log ends before the session's end" in holdsite_cmd("replay", "--summary", log).stdout


@needs_udp
def test_an_interrupted_processes_session_log_says_so(tmp_path):
    import random

    # A port of its own: other sessions on this host use the default one.
    log = _interrupted_run(tmp_path, "--processes", "--lcm-url", f"udpm://239.255.76.67:{random.randint(7700, 7990)}?ttl=0")
    s = json.loads(holdsite_cmd("replay", "--summary", log, "--json").stdout)
    # holdsited stopped the arm and published its final statistics, naming the signal.
    assert (s["verdict"], s["finished"], s["ended"]) == ("stopped early", False, True)
    assert "SIGINT" in s["failure"]
    _outcomes_agree(s)
    text = holdsite_cmd("replay", "--summary", log).stdout
    assert "stopped early: holdsited stopped by SIGINT" in text and "finished" not in text
