"""The three verdicts (stopped early, finished, emptied), the same in every command that runs
sessions, and their exit codes (docs/cli.md, "Verdicts and exit codes").

Sessions are small (two rods per bin). A session is made to stop early with a simulated-time cap
too short for its bins; one that the controller declares finished with its parts still in the bins
with a threshold no holdsite reaches (or a site margin that puts every holdsite outside the bin)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("holdsite.sim")

from holdsite import campaign, cli, msg, summary  # noqa: E402
from holdsite.sessions import SessionSpec, exit_code, run_sessions, stopped_text, verdict_counts  # noqa: E402

BIN = Path(sys.executable).parent
ROOT = Path(__file__).resolve().parents[2]
CAP = "[session]\nmax_sim_seconds = 20.0\n"   # two rods per bin take longer than this
BLIND_T = "[detector]\nT = 1e6\n"              # the most the key table allows; M is at most 510: both bins "empty" at once


def _run(tmp_path, config: str, *extra, name="o"):
    cfg = tmp_path / f"{name}.toml"
    cfg.write_text(config)
    p = subprocess.run([str(BIN / "holdsite"), "run", "--parts", "connecting_rod:2", "--seed", "1", "--config", str(cfg),
                        "--out", str(tmp_path / name), "--quiet", *extra], capture_output=True, text=True, timeout=300)
    return p, json.loads((tmp_path / name / "summary.json").read_text())


# --- the rule ------------------------------------------------------------------------------------

def test_the_verdict_rule():
    assert summary.verdict({"failure": "the robot is stuck", "finished": False, "parts_left": 3}) == "stopped early"
    assert summary.verdict({"error": "RuntimeError: x", "failure": "", "finished": False}) == "stopped early"
    assert summary.verdict({"failure": "", "finished": True, "parts_left": 0}) == "emptied"
    assert summary.verdict({"failure": "", "finished": True, "parts_left": 1}) == "finished"
    assert summary.verdict({"failure": "", "finished": True, "parts_left": None}) == "finished"  # no census: not known empty
    assert summary.verdict({"failure": "", "finished": False, "parts_left": 5}) == "cut"


def test_summary_says_why_bins_declared_empty_are_not():
    st, truth = msg.cycle_stats_t(), msg.cell_truth_t()
    st.finished, st.bin_empty = True, [True, True]
    truth.in_bin = [3, 0]
    a, b = msg.holdsite_list_t(), msg.holdsite_list_t()
    a.empty, a.inhibited_sites = True, 2
    b.empty = True
    s = summary.summarize(st, truth, seed=1, parts={"connecting_rod": 4}, mode="in-process", last_lists=(a, b))
    assert s["verdict"] == "finished" and s["finished"] is True and s["emptied"] is False
    assert s["bin_empty_reasons"] == ["no holdsite reached T (2 sites inhibited by the failure memory)", "no holdsite reached T"]
    assert s["verdict_reason"].startswith("bins not empty: 3 parts left (A 3, B 0); A: no holdsite reached T (2 sites")
    truth.in_bin = [0, 0]
    s = summary.summarize(st, truth, seed=1, parts={"connecting_rod": 4}, mode="in-process", last_lists=(a, b))
    assert s["verdict"] == "emptied" and s["emptied"] is True and s["verdict_reason"] == ""
    st.failure = "the session exceeded session.max_sim_seconds of simulated time"
    s = summary.summarize(st, truth, seed=1, parts={"connecting_rod": 4}, mode="in-process", last_lists=(a, b))
    assert s["verdict"] == "stopped early" and s["finished"] is False and s["verdict_reason"] == st.failure


def test_a_bin_given_up_while_its_frame_shows_parts_says_so():
    """The vision's empty verdict is for a frame that shows no parts; a bin left after images that
    showed parts but proposed nothing (the cup's tops all remembered failures, tilted or under
    others) is named as such, not as one where no holdsite reached T."""
    st, truth = msg.cycle_stats_t(), msg.cell_truth_t()
    st.finished, st.bin_empty = True, [True, True]
    truth.in_bin = [5, 0]
    a, b = msg.holdsite_list_t(), msg.holdsite_list_t()
    a.empty, a.inhibited_sites, a.num_holdsites = False, 4, 0
    b.empty = True
    s = summary.summarize(st, truth, seed=1, parts={"cylinder": 5}, mode="in-process", last_lists=(a, b))
    assert s["bin_empty_reasons"] == ["parts seen but no holdsite proposed, image after image (4 sites inhibited by the failure memory)",
                                      "no holdsite reached T"]


def test_a_cup_only_bin_given_up_names_the_cup():
    """With both tools and only parts the jaws cannot hold ([rescore] parts all as wide as their
    opening), the jaws' sites are never tried: a bin given up is the cup's, whose list is not
    published, and the reason says so instead of blaming the jaws' untried sites."""
    st, truth = msg.cycle_stats_t(), msg.cell_truth_t()
    st.finished, st.bin_empty = True, [True, False]
    truth.in_bin = [12, 3]
    a = msg.holdsite_list_t()
    a.empty, a.num_holdsites = False, 1
    a.holdsites = [msg.holdsite_t()]
    s = summary.summarize(st, truth, seed=1, parts={"cylinder": 20}, mode="in-process", last_lists=(a, None),
                          both_tools=True, jaws_fit=False)
    assert s["bin_empty_reasons"][0].startswith("the cup had no site it could try, image after image")
    assert "the jaws were not tried" in s["bin_empty_reasons"][0]
    s = summary.summarize(st, truth, seed=1, parts={"cylinder": 20}, mode="in-process", last_lists=(a, None), both_tools=True)
    assert s["bin_empty_reasons"][0].startswith("no holdsite could be tried")
    from holdsite import _core
    assert not _core.jaws_hold_any('[rescore]\nparts = "cylinder"\n')
    assert _core.jaws_hold_any('[rescore]\nparts = "cylinder,connecting_rod"\n') and _core.jaws_hold_any("")


# --- holdsite run --------------------------------------------------------------------------------

def test_run_with_parts_left_is_not_a_success(tmp_path):
    p, s = _run(tmp_path, BLIND_T)
    assert p.returncode == 3, p.stdout + p.stderr
    assert s["verdict"] == "finished" and s["finished"] and not s["emptied"] and s["failure"] == ""
    assert s["parts_left"] == 4 and s["bin_empty"] == [True, True]
    assert "bins not empty: 4 parts left (A 2, B 2); no holdsite reached T" in p.stdout
    # Every holdsite outside the bin (a site margin that puts the whole floor out of it): the
    # controller's other reason for an empty bin, named as such.
    p, s = _run(tmp_path, "[cell]\nsite_margin = -0.2\n", name="outside")
    assert p.returncode == 3 and s["verdict"] == "finished" and s["parts_left"] == 4
    reason = "no holdsite could be tried, image after image (each outside the bin or out of the hand's reach)"
    assert s["bin_empty_reasons"] == [reason] * 2
    assert reason in p.stdout


def test_run_stopped_early_and_emptied(tmp_path):
    p, s = _run(tmp_path, CAP)
    assert p.returncode == 3 and s["verdict"] == "stopped early" and "max_sim_seconds" in s["failure"]
    assert "the session stopped early: the session exceeded" in p.stdout
    p, s = _run(tmp_path, "", name="whole")
    assert p.returncode == 0, p.stdout + p.stderr
    assert s["verdict"] == "emptied" and s["emptied"] and s["parts_left"] == 0 and s["verdict_reason"] == ""


# --- run_sessions ---------------------------------------------------------------------------------

def test_run_sessions_keeps_a_session_that_raised_with_what_it_removed(monkeypatch):
    from holdsite import harness

    real = harness.Session.run_cycle
    seen = {"cycles": 0}

    def breaks_after_three(self, *args, **kwargs):  # run_cycle(poll=...) since the bounds work
        seen["cycles"] += 1
        if seen["cycles"] > 3:
            raise RuntimeError("the cell went away")
        return real(self, *args, **kwargs)

    monkeypatch.setattr(harness.Session, "run_cycle", breaks_after_three)
    (r,) = run_sessions([SessionSpec(seed=1, parts={"connecting_rod": 2}, label={"part": "connecting_rod"})])
    assert r["verdict"] == "stopped early" and r["error"] == "RuntimeError: the cell went away"
    assert r["failure"] == r["error"] and r["finished"] is False
    assert r["image_cycles"] >= 1 and r["attempts"] >= 1  # its summary up to the error, not a zero record
    # A session whose cell cannot be made: a record with the summary's keys, stopped early.
    (bad,) = run_sessions([SessionSpec(seed=1, parts={"connecting_rod": 2}, cell_params={"no.such.param": 1.0})])
    assert bad["verdict"] == "stopped early" and bad["parts_removed"] == 0 and bad["parts_loaded"] == 4
    assert set(summary.VERDICTS) == set(verdict_counts([r, bad]))
    assert verdict_counts([r, bad])["stopped early"] == 2
    assert exit_code([r, bad], stream=sys.stderr) == 3 and exit_code([r, bad], True, stream=sys.stderr) == 0
    assert "seed 1 (" in stopped_text([r])


# --- the commands that run many sessions ----------------------------------------------------------

def test_campaign_counts_stopped_sessions_and_exits_3(tmp_path):
    out, docs = tmp_path / "camp", tmp_path / "results.md"
    cfg = tmp_path / "cap.toml"
    cfg.write_text(CAP)
    args = [str(BIN / "holdsite"), "campaign", "--parts", "connecting_rod", "--methods", "pj", "--arms", "designed", "--loads", "4", "--per-bin",
            "2", "--jobs", "1", "--config", str(cfg), "--out", str(out), "--docs", str(docs)]
    p = subprocess.run(args, capture_output=True, text=True, timeout=600)
    assert p.returncode == 3, p.stderr
    saved = [json.loads((out / "connecting_rod" / "designed" / f"seed_{s}.json").read_text()) for s in (1000, 1001)]
    assert all(s["verdict"] == "stopped early" for s in saved)
    removed = sum(s["parts_removed"] for s in saved)
    assert removed > 0  # they removed parts before the cap: those count
    text = docs.read_text()
    assert "| sessions emptied / finished / stopped early | stopped early |" in text
    assert "| 0 / 0 / 2 | seed 1000 (" in text and "max_sim_seconds" in text
    row = next(line for line in text.splitlines() if line.startswith("| connecting_rod | designed |"))
    assert f"| 8 | {removed} |" in row  # loaded, successes: pooled with what the stopped sessions removed
    assert "seed 1000: stopped early" in p.stderr and "2 of 2 session(s) stopped early" in p.stderr
    # Resumed from the saved sessions (the stopped ones are results too), and --allow-stopped.
    mtime = (out / "connecting_rod" / "designed" / "seed_1000.json").stat().st_mtime_ns
    p = subprocess.run(args + ["--allow-stopped", "--json"], capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    assert (out / "connecting_rod" / "designed" / "seed_1000.json").stat().st_mtime_ns == mtime
    (agg,) = json.loads(p.stdout)
    assert agg["verdicts"] == {"stopped early": 2, "finished": 0, "emptied": 0} and agg["parts_removed"] == removed
    assert [x["seed"] for x in agg["stopped"]] == [1000, 1001]


def test_campaign_table_counts_every_verdict():
    runs = [dict(seed=1, image_cycles=4, p1=0.5, p2=0.25, p3=0.0, not_removed=0.25, attempts=7, parts_loaded=4, parts_removed=3,
                 parts_left=0, double_picks=0, sim_seconds=40.0, verdict="emptied", failure=""),
            dict(seed=2, image_cycles=2, p1=0.5, p2=0.0, p3=0.0, not_removed=0.5, attempts=4, parts_loaded=4, parts_removed=1,
                 parts_left=3, double_picks=0, sim_seconds=20.0, verdict="stopped early", failure="the robot is stuck | here")]
    a = campaign.aggregate(runs)
    assert a["verdicts"] == {"stopped early": 1, "finished": 0, "emptied": 1} and a["parts_removed"] == 4
    assert a["image_cycles"] == 6 and a["p1"] == pytest.approx(3 / 6)
    t = campaign.table([dict(a, part="connecting_rod", method="pj")])
    assert "| 1 / 0 / 1 | seed 2 (1 removed): the robot is stuck \\| here |" in t


def test_compare_filters_reports_a_stopped_arm(tmp_path):
    cap = tmp_path / "cap.toml"
    cap.write_text(CAP)
    docs = tmp_path / "results.md"
    args = [sys.executable, "-m", "holdsite", "compare-filters", "--part", "connecting_rod", "--configs", f"capped={cap}",
            "--seeds", "11", "--per-bin", "2", "--out", str(tmp_path / "cmp"), "--docs", str(docs)]
    p = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert p.returncode == 3, p.stderr
    text = docs.read_text()
    pj = next(line for line in text.splitlines() if line.startswith("| connecting_rod | pj |"))
    capped = next(line for line in text.splitlines() if line.startswith("| connecting_rod | capped |"))
    assert pj.endswith("| 1 / 0 / 0 | — |")
    assert "| 0 / 0 / 1 | seed 11 (" in capped and "max_sim_seconds" in capped
    assert "seed 11 (connecting_rod, capped): stopped early" in p.stderr
    p = subprocess.run(args + ["--allow-stopped"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr


def test_train_trains_on_a_stopped_load_and_exits_3(tmp_path, monkeypatch, capsys):
    # train has no --config: the part's own settings carry the cap (campaign.PART_SETTINGS).
    # One bin of two rods empties in about 20 s: a 10 s cap stops it after an attempt or two.
    monkeypatch.setitem(campaign.PART_SETTINGS, "connecting_rod", {"config": "[session]\nmax_sim_seconds = 10.0\n", "cell": {}})
    out = tmp_path / "tr"
    rc = cli.main(["train", "--part", "connecting_rod", "--seeds", "1", "--per-bin", "2", "--out", str(out)])
    assert rc == 3
    err = capsys.readouterr().err
    assert "load 1/1: seed 1: stopped early" in err and "1 of 1 session(s) stopped early" in err
    (load,) = json.loads((out / "filter.json").read_text())["training"]["loads"]
    assert load["verdict"] == "stopped early" and "max_sim_seconds" in load["failure"] and load["attempts"] >= 1
    assert cli.main(["train", "--part", "connecting_rod", "--seeds", "1", "--per-bin", "2", "--out", str(out),
                     "--allow-stopped"]) == 0


def test_analyze_cycle_rows_carry_their_verdict(tmp_path, capsys):
    from holdsite.analysis import cycle

    rows = cycle.run([1], per_bin=2, cycles=1000, config=CAP)
    assert [r["verdict"] for r in rows] == ["stopped early", "stopped early"]
    table = cycle.format_table(rows)
    assert "| stopped early: the session exceeded session.max_sim_seconds" in table
    rc = cli.main(["analyze", "cycle", "--seeds", "1", "--per-bin", "2", "--cycles", "1", "--no-docs",
                   "--out", str(tmp_path)])
    got = capsys.readouterr()
    assert rc == 0 and "| ran its cycles |" in got.out and "seed 1 (LSI-2 model): cut" in got.err


def test_bench_session_outcomes_exits_3_on_a_stopped_session():
    script = ROOT / "bench" / "session_outcomes.py"
    args = [sys.executable, str(script), "--seeds", "1,2", "--parts", "connecting_rod:2", "--config-text", CAP]
    p = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert p.returncode == 3, p.stderr
    lines = [json.loads(x) for x in p.stdout.splitlines()]
    assert [x["seed"] for x in lines] == [1, 2] and all(x["verdict"] == "stopped early" for x in lines)
    assert all("max_sim_seconds" in x["verdict_reason"] for x in lines)
    p = subprocess.run(args + ["--allow-stopped"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr


def test_bench_cycle_counts_stopped_sessions(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT / "bench"))
    import bench_cycle
    from holdsite import harness

    real = harness.config_text
    monkeypatch.setattr(bench_cycle, "config_text", lambda **kw: real(CAP, **kw))
    rc = bench_cycle.main(["--seeds", "1", "--parts", "connecting_rod:2", "--out", str(tmp_path)])
    assert rc == 3
    b = json.loads((tmp_path / "bench.json").read_text())
    assert b["verdicts"]["stopped early"] == 1 and b["stopped"][0]["seed"] == 1
    assert b["parts_removed"] == b["stopped"][0]["parts_removed"] and len(b["runs"]) == 1
