"""`holdsite run`, the harness on the real simulated cell, and the two processes over UDP.

Sessions here are short (two rods per bin, a cap of simulated time) so that the tests stay fast;
they check the machinery (calibration from the sim's target, the lockstep, the summary, the
same result in one process and in two), not picking rates (docs/results.md)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from holdsite import _core, cli, msg
from conftest import needs_udp  # noqa: E402

pytest.importorskip("holdsite.sim")

SHORT = "[session]\nmax_sim_seconds = 40.0\n"
KEYS = ["p1", "p2", "p3", "not_removed", "within_three", "images", "attempts", "parts_removed", "parts_left",
        "double_picks", "sim_seconds_per_piece", "arm_share", "vision_overruns", "seed"]


def test_bad_parts_spec_names_the_input(capsys):
    assert cli.main(["run", "--parts", "connecting_rod"]) == 2
    assert "--parts 'connecting_rod'" in capsys.readouterr().err
    assert cli.main(["run", "--parts", "sprocket:3"]) == 2
    assert "unknown part type 'sprocket'" in capsys.readouterr().err


def test_bad_config_names_file_and_key(tmp_path, capsys):
    bad = tmp_path / "cell.toml"
    bad.write_text("[arm]\nspeed = 3\n")
    assert cli.main(["run", "--config", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "cell.toml:2" in err and "unknown key 'speed'" in err


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    cfg = out / "short.toml"
    cfg.write_text(SHORT)
    rc = cli.main(["run", "--parts", "connecting_rod:2", "--seed", "3", "--config", str(cfg), "--out", str(out / "in"), "--quiet"])
    return rc, out, json.loads((out / "in" / "summary.json").read_text())


def test_run_writes_summary_and_overlays(short_run):
    rc, out, s = short_run
    # Either both bins were emptied within the cap (exit 0), or the controller declared them empty
    # with a part still in one (exit 3, "bins not empty"), or the cap stopped it, said so, exit 3.
    assert (rc, s["verdict"], s["finished"], s["failure"] == "") in (
        (0, "emptied", True, True), (3, "finished", True, True), (3, "stopped early", False, False))
    if s["verdict"] == "stopped early":
        assert "max_sim_seconds" in s["failure"]
    assert s["emptied"] == (s["parts_left"] == 0)
    for k in KEYS:
        assert k in s
    assert s["seed"] == 3 and s["mode"] == "in-process"
    assert s["attempts"] >= 1 and s["images"] >= 1
    # Conservation: every part is in a bin, at a site, or out (the hand is empty between cycles).
    assert s["parts_left"] + s["parts_delivered"] + s["parts_fallen"] <= 4
    assert s["parts_left"] + s["parts_delivered"] + s["parts_fallen"] >= 3
    assert s["overlays"] and all((out / "in" / n).exists() for n in s["overlays"])
    assert 0 <= s["p1"] + s["p2"] + s["p3"] + s["not_removed"] <= 1.0 + 1e-9


def test_harness_steps_event_by_event_and_reads_the_clock():
    from holdsite.harness import Session

    s = Session(seed=3, parts={"connecting_rod": 2}, config=SHORT + '[cpu]\nmodel = "lsi2"\n')
    # Calibrated on the empty cell before the parts dropped: the models are there before the first message.
    assert s.calibration is not None and "camera_model 1" in s.calibration
    assert s.controller.camera(0).valid and s.controller.camera(1).valid
    assert s.step(1) == 1  # the first TICK
    while not s.grasps and s.run_cycle():  # to the first image cycle
        pass
    tr = s.trace()
    slices = [e for e in tr if e[2] == "vision_slice"]
    assert slices and max(e[4] for e in slices) < 1_000_000  # bounded slices (< 1 s each on the LSI-2 model)
    assert s.controller.max_arm_wait_us <= s.controller.max_slice_us + 1000
    assert s.vision["A"] and s.vision["A"][0].ops > 0
    assert s.grasps and s.grasps[0].attempt == 1


@needs_udp
def test_processes_over_udp_give_the_same_summary(short_run):
    rc, out, s_in = short_run
    r = subprocess.run([sys.executable, "-m", "holdsite", "run", "--processes", "--parts", "connecting_rod:2", "--seed", "3",
                        "--config", str(out / "short.toml"), "--out", str(out / "proc"), "--quiet"],
                       capture_output=True, text=True, timeout=240)
    assert r.returncode == rc, r.stderr
    s_proc = json.loads((out / "proc" / "summary.json").read_text())
    assert s_proc["mode"] == "processes"
    for k in set(s_in) - {"mode", "wall_seconds", "real_time_factor"}:
        assert s_proc[k] == s_in[k], k


def test_daemons_help_and_exit_codes():
    import shutil

    exe = shutil.which("holdsited") or str(__import__("pathlib").Path(sys.executable).parent / "holdsited")
    r = subprocess.run([exe, "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and "exit codes:" in r.stdout and "--lcm-url" in r.stdout
    r = subprocess.run([exe, "--bogus"], capture_output=True, text=True)
    assert r.returncode == 2 and "--bogus" in r.stderr
    r = subprocess.run([exe, "--print-config"], capture_output=True, text=True)
    assert r.returncode == 0 and "[cpu]" in r.stdout and 'model = "ops"' in r.stdout
    sim = exe.replace("holdsited", "holdsite-sim")
    r = subprocess.run([sim, "--seed", "-1"], capture_output=True, text=True)
    assert r.returncode == 2 and "--seed" in r.stderr
    r = subprocess.run([exe, "--lcm-url", "bogus://x"], capture_output=True, text=True, timeout=10)
    assert r.returncode == 1 and "bogus://x" in r.stderr


def test_daemon_exits_cleanly_on_sigint():
    import shutil
    import signal
    import time

    exe = shutil.which("holdsited") or str(__import__("pathlib").Path(sys.executable).parent / "holdsited")
    p = subprocess.Popen([exe, "--lcm-url", "memq://"], stderr=subprocess.PIPE, text=True)
    time.sleep(0.5)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=5)
    assert p.returncode == 3
    assert "stopped by signal 2" in err
