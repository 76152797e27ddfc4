"""Faults the running cell must survive, on real processes over UDP (holdsite-sim, holdsited,
the shim) and through the CLI. Each session is the short seeded one of holdsite.faults (two rods
per bin, faults.SEED: it empties both bins in about 26 s of simulated time, 2 s of wall time), and
"survived" means it gave the same grasps and census as the same seed run cleanly in one process,
or, where the fault changes the session (bad frames, a false holdsite), that it still ends with
every part accounted for."""

from __future__ import annotations

import json
import pathlib
import signal
import subprocess
import sys
import time

import pytest

from holdsite import _core, faults, msg
from conftest import needs_udp  # noqa: E402

pytest.importorskip("holdsite.sim")


@pytest.fixture(scope="module")
def clean():
    s = faults.clean_session(faults.SEED, "connecting_rod:2", faults.SHORT)
    assert s["finished"], s  # the reference must itself be a whole session (else pick another faults.SEED)
    return s


@needs_udp
def test_sim_killed_mid_grasp_and_resumed_from_its_journal(tmp_path, clean):
    r = faults.sim_restart(tmp_path, clean=clean)
    assert r["daemon_said_lost"], r
    assert r["noticed_after_s"] < 5.0, r  # cell_timeout 1.5 s, on a loaded machine
    assert r["commands_while_lost"] == 0, r  # it stopped commanding
    assert r["controller_faults"]["cell_outages"] == 1 and r["daemon_said_back"], r
    assert r["same_as_clean"], r
    assert r["finished"] and r["daemon_exit"] == 0, r
    assert r["parts_lost"] == 0 and r["duplicate_results"] == 0, r
    assert "inputs replayed" in r["resume_log"][0]
    assert r["survived"] == 1


@needs_udp
@pytest.mark.parametrize("kill_at", [1, 3])
def test_sim_killed_mid_grasp_and_resumed_from_its_checkpoint(tmp_path, clean, kill_at):
    """--checkpoint: the journal holds only the inputs since the last GRANT, and the world restored
    from the checkpoint is the dead one's: the session is still the clean one, step for step."""
    r = faults.sim_restart(tmp_path, clean=clean, kill_at=kill_at, checkpoint=True)
    assert r["journal_bytes_at_kill"] < 1000, r  # a round of inputs, not the session's (3 KB by the 3rd grasp)
    assert "cell.checkpoint (TICK" in r["resume_log"][0], r
    assert r["commands_while_lost"] == 0 and r["daemon_said_back"], r
    assert r["same_as_clean"], r  # the same grasp decisions, census and physics steps
    assert r["survived"] == 1 and r["parts_lost"] == 0, r


# The vacuum cup on the short session's rods (the sim is started with the config's hand), aimed by
# the brightest-spot baseline: the cup's own filter finds no patch on a rod to seal on (its shaft
# is narrower than the lip, its ends have bores) and would end the session at once. The lip lands
# on the rods and the suction goes on, but nothing seals, so the session ends at its cap; it is
# the same session all the same. (Cylinder sessions are not used here: on main too, a cylinder
# session in one process and the same over processes differ.)
VACUUM = '[arm]\nhand = "vacuum"\n[detector]\nmethod = "brightest"\n[rescore]\nfilter = "none"\n' + faults.SHORT


@pytest.fixture(scope="module")
def clean_vacuum():
    return faults.clean_session(faults.SEED, "connecting_rod:2", VACUUM)


@needs_udp
@pytest.mark.parametrize("kill_at", [2, 4])
def test_a_vacuum_sim_killed_mid_grasp_and_resumed_from_its_checkpoint(tmp_path, clean_vacuum, kill_at):
    """The same with the vacuum cup, killed just after a CLOSE (suction on, the lip pressed on a
    part, the bellows giving): the restored cup goes on as the dead one would have, so the session
    is still the clean one, step for step. (A sealed cup's state: tests/sim/test_cell_state.py.)"""
    empty = msg.grasp_result_t.EMPTY
    assert sum(g[3] == empty for g in clean_vacuum["grasps"]) >= 2, clean_vacuum  # the lip met parts, suction on
    r = faults.sim_restart(tmp_path, config=VACUUM, clean=clean_vacuum, kill_at=kill_at, checkpoint=True)
    assert r["journal_bytes_at_kill"] < 1000, r
    assert "cell.checkpoint (TICK" in r["resume_log"][0], r
    assert r["commands_while_lost"] == 0 and r["daemon_said_back"], r
    assert r["same_as_clean"], r  # the same grasp decisions, census and physics steps
    assert r["parts_lost"] == 0 and r["duplicate_results"] == 0, r


@needs_udp
def test_controller_killed_at_random_points_resumes_and_accounts_for_every_part(tmp_path, clean):
    r = faults.controller_restart(tmp_path, kills=3, kill_seed=2, clean=clean)
    assert r["injected"] == 3, r
    assert r["daemon_exit"] == 0 and r["sim_exit"] == 0, r  # the session ended by itself
    assert r["resumes_logged"] == 3, r
    assert r["parts_lost"] == 0 and r["parts_in_hand"] == 0 and r["bin_empty"] == [True, True], r
    assert r["survived"] == 3
    log = (tmp_path / "holdsited.err").read_text()
    # Each restart counts on from the last one's checkpoint (written at once on resuming).
    assert "(restart 3)" in log, log


@needs_udp
def test_resume_from_a_bad_checkpoint_is_a_clear_usage_error(tmp_path):
    url = faults.udp_url(4)
    cut = tmp_path / "cut.checkpoint"
    cut.write_text("holdsite-checkpoint 3\nimage 128 128\nids 3 4\n")
    other = tmp_path / "other.checkpoint"
    other.write_text("holdsite-checkpoint 3\nimage 64 64\n")
    old = tmp_path / "old.checkpoint"
    old.write_text("holdsite-checkpoint 1\nimage 128 128\n")
    for path, says in ((tmp_path / "missing", "cannot open"), (tmp_path, "directory"), (cut, "ends before its 'counters' line"),
                       (other, "64 x 64"), (old, "version 1, written by an older holdsited")):
        r = subprocess.run([faults.exe("holdsited"), "--lcm-url", url, "--resume", str(path)], capture_output=True, text=True, timeout=30)
        assert r.returncode == 2, r.stderr
        assert f"--resume {path}" in r.stderr and says in r.stderr, r.stderr


def _pids(w, name):
    return {h.pid for h in w.heartbeats if h.process == name}


@needs_udp
def test_holdsite_run_processes_restarts_a_killed_daemon_with_resume(tmp_path):
    """The supervisor: holdsited and holdsite-sim each killed with SIGKILL mid-session and started
    again (--resume: the checkpoint, the journal); the session ends, every part accounted for."""
    url = faults.udp_url(6)
    cfg = tmp_path / "short.toml"
    cfg.write_text(faults.SHORT)
    w = faults.Watch(url)
    p = subprocess.Popen([sys.executable, "-m", "holdsite", "run", "--processes", "--lcm-url", url, "--parts", "connecting_rod:2",
                          "--seed", str(faults.SEED), "--config", str(cfg), "--out", str(tmp_path / "o"), "--quiet", "--timeout", "240"],
                         stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        w.until(lambda: len(w.commands) >= 6 and _pids(w, "holdsited"), 60, "holdsited to be picking")
        first = _pids(w, "holdsited").pop()
        import os

        os.kill(first, signal.SIGKILL)
        w.until(lambda: _pids(w, "holdsited") - {first}, 60, "a new holdsited")
        n = len(w.commands)
        w.until(lambda: len(w.commands) >= n + 4, 60, "the resumed holdsited to command")
        sim = _pids(w, "holdsite-sim").pop()
        os.kill(sim, signal.SIGKILL)
        out, err = p.communicate(timeout=240)
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()
    assert p.returncode == 0, err
    assert "holdsited died (SIGKILL); restarting it with --resume (restart 1 of 5)" in err, err
    assert "holdsite-sim died (SIGKILL); restarting it with --resume (restart 1 of 5)" in err, err
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["restarts"] == {"holdsited": 1, "holdsite-sim": 1}, s
    assert s["finished"] and _accounted(s) == 4 and s["parts_in_hand"] == 0, s
    left = subprocess.run(["pgrep", "-f", url.split("?")[0]], capture_output=True, text=True).stdout.split()
    assert left == [], "holdsited or holdsite-sim still running"


@needs_udp
def test_daemons_do_not_outlive_a_killed_holdsite_run(tmp_path):
    """SIGKILL of `holdsite run --processes` (what a test's timeout does) takes its holdsited and
    holdsite-sim with it: the kernel sends them SIGTERM (HOLDSITE_PARENT_PID) and they stop."""
    r = faults.supervisor_killed(tmp_path)
    assert r["children"] == 2 and r["children_up"], r
    assert r["left_running"] == 0, r  # within 10 s (holdsited stops the arm first: at most 3 s of it)
    assert r["parts_lost"] == 0, r  # the sim's own census at its exit
    assert r["survived"] == 1, r


def test_a_daemon_whose_supervisor_is_gone_stops_at_once(tmp_path):
    """The supervisor dies before the daemon is up (its pid is no longer the daemon's parent): the
    daemon stops instead of running unsupervised; a malformed pid is a usage error."""
    import os

    env = {**os.environ, "HOLDSITE_PARENT_PID": "12345678"}
    r = subprocess.run([faults.exe("holdsited"), "--lcm-url", "memq://"], env=env, capture_output=True, text=True, timeout=30)
    assert r.returncode == 3 and "supervisor (pid 12345678) has already exited" in r.stderr, r.stderr
    env["HOLDSITE_PARENT_PID"] = "me"
    r = subprocess.run([faults.exe("holdsite-sim"), "--lcm-url", "memq://"], env=env, capture_output=True, text=True, timeout=30)
    assert r.returncode == 2 and "HOLDSITE_PARENT_PID=me" in r.stderr, r.stderr


@needs_udp
def test_sim_restarted_from_scratch_is_refused_clearly(tmp_path):
    url = faults.udp_url(0)
    w = faults.Watch(url)
    cell = faults.Cell(tmp_path, seed=faults.SEED, parts="connecting_rod:2", config=faults.SHORT, sim_url=url, ctl_url=url)
    try:
        cell.start_sim()
        w.until(lambda: any(c.kind == faults.GUARDED_MOVE for _, c in w.commands), 60, "a grasp")
        cell.kill_sim()
        cell.start_sim()  # no journal: a new world
        w.until(lambda: cell.daemon.poll() is not None, 20, "holdsited to give up")
    finally:
        cell.close()
    assert cell.daemon.returncode == 1
    assert "started again from its beginning" in cell.daemon_log() and "--resume" in cell.daemon_log()


@needs_udp
@pytest.mark.parametrize("shim_seed", [1, 2])
def test_lossy_link_drops_duplicates_reorders_and_nothing_changes(tmp_path, clean, shim_seed):
    r = faults.lossy_link(tmp_path, clean=clean, drop=0.08, dup=0.08, reorder=0.08, shim_seed=shim_seed)
    assert r["shim"]["dropped"] > 5 and r["shim"]["duplicated"] > 5 and r["shim"]["reordered"] > 5, r
    assert r["same_as_clean"], r  # no double pick, no lost result: the very same grasp decisions, census, steps
    assert r["finished"], r
    assert r["duplicate_results"] == 0, r
    assert r["parts_lost"] == 0, r
    assert r["controller_faults"]["retransmits"] > 0, r
    assert r["survived"] == r["injected"]


@needs_udp
def test_malformed_and_foreign_messages_are_ignored_counted_and_logged(tmp_path, clean):
    r = faults.foreign_messages(tmp_path, clean=clean)
    assert r["counted"] == r["injected"] == len(faults.garbage_messages()), r
    assert r["logged"] >= 5 and r["same_as_clean"] and r["daemon_exit"] == 0, r
    log = (tmp_path / "holdsited.err").read_text()
    assert "fingerprint 0x" in log and "too short" in log and "never made" in log


@needs_udp
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signal_mid_cycle_stops_the_arm_and_exits_3(tmp_path, sig):
    r = faults.signal_mid_cycle(tmp_path, sig)
    assert r["daemon_exit"] == 3 and r["exit_seconds"] < 5, r
    assert r["stop_commands"] == 1 and r["arm_at_rest"], r
    assert r["said_stopped"] and signal.Signals(sig).name in r["final_failure"], r
    assert r["trace_complete"] and r["trace_rows"] > 10, r
    assert r["parts_lost"] == 0 and r["sim_exit"] == 0, r


@needs_udp
def test_sigterm_to_holdsite_run_closes_the_log_and_exits_130(tmp_path):
    url = faults.udp_url(3)
    cfg = tmp_path / "short.toml"
    cfg.write_text(faults.SHORT)
    log = tmp_path / "s.lcmlog"
    w = faults.Watch(url)
    p = subprocess.Popen([sys.executable, "-m", "holdsite", "run", "--processes", "--lcm-url", url, "--parts", "connecting_rod:2",
                          "--seed", str(faults.SEED), "--config", str(cfg), "--out", str(tmp_path / "o"), "--log", str(log), "--quiet"],
                         stderr=subprocess.PIPE, text=True)
    w.until(lambda: any(c.kind == faults.GUARDED_MOVE for _, c in w.commands), 60, "a guarded move")
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=30)
    assert p.returncode == 130, err
    import lcm

    events = list(lcm.EventLog(str(log), "r"))
    kinds = [msg.arm_command_t.decode(e.data).kind for e in events if e.channel == "HOLDSITE_ARM_COMMAND"]
    stats = [msg.cycle_stats_t.decode(e.data) for e in events if e.channel == "HOLDSITE_STATS"]
    assert kinds[-1] == faults.STOP and "SIGINT" in stats[-1].failure  # holdsite run stopped its daemon with SIGINT
    left = subprocess.run(["pgrep", "-f", url.split("?")[0]], capture_output=True, text=True).stdout.split()
    assert left == [], "holdsited or holdsite-sim still running"


def _accounted(s):
    return s["parts_left"] + s["parts_in_hand"] + s["parts_delivered"] + s["parts_fallen"]


def _run(tmp_path, *extra, config=faults.SHORT):
    from holdsite import cli

    cfg = tmp_path / "c.toml"
    cfg.write_text(config)
    out = tmp_path / "o"
    rc = cli.main(["run", "--parts", "connecting_rod:2", "--seed", str(faults.SEED), "--config", str(cfg), "--out", str(out), "--quiet",
                   "--log", str(tmp_path / "s.lcmlog"), *extra])
    import lcm

    events = [(e.channel, e.data) for e in lcm.EventLog(str(tmp_path / "s.lcmlog"), "r")]
    return rc, json.loads((out / "summary.json").read_text()), events


def test_bad_frames_are_refused_and_requested_again(tmp_path, capsys):
    spoilt = {(0, 0), (1, 0), (0, 1), (1, 1)}
    # Refused frames cost time (each one a new exposure): a longer cap than the clean session needs.
    rc, s, events = _run(tmp_path, "--frame-faults", "A0:blank,B0:saturated,A1:size,B1:missing",
                         config="[session]\nmax_sim_seconds = 120.0\n")
    err = capsys.readouterr().err
    assert rc == 0 and s["finished"] and _accounted(s) == 4, s
    assert s["faults"]["bad_frames"] == 4
    for word in ("image is blank", "image is saturated", "is 64 x 64, expected 128 x 128", "missing"):
        assert word in err, word
    assert err.count("requested a new frame") == 4
    lists = [msg.holdsite_list_t.decode(d) for ch, d in events if ch.startswith("HOLDSITE_VISION")]
    grasps = [msg.grasp_result_t.decode(d) for ch, d in events if ch == "HOLDSITE_GRASP"]
    assert lists and not {(x.bin, x.image_index) for x in lists} & spoilt  # never analysed
    assert grasps and not {(g.bin, g.image_index) for g in grasps} & spoilt  # no grasp on them


def test_a_camera_that_keeps_sending_bad_frames_ends_the_session_clearly(tmp_path):
    rc, s, _ = _run(tmp_path, "--frame-faults", "A0:blank,A1:blank,A2:blank,A3:blank")
    assert rc == 3 and not s["finished"]
    assert s["failure"].startswith("camera A: 4 bad frames in a row (last: frame 3") and "blank" in s["failure"], s["failure"]
    assert s["attempts"] == 0 and s["faults"]["bad_frames"] == 4


@needs_udp
def test_bad_frames_over_udp_with_the_daemon(tmp_path):
    url = faults.udp_url(4)
    cfg = tmp_path / "c.toml"
    cfg.write_text("[session]\nmax_sim_seconds = 120.0\n")
    r = subprocess.run([sys.executable, "-m", "holdsite", "run", "--processes", "--lcm-url", url, "--parts", "connecting_rod:2",
                        "--seed", str(faults.SEED), "--config", str(cfg), "--out", str(tmp_path / "o"), "--quiet", "--frame-faults", "B0:missing,A0:size"],
                       capture_output=True, text=True, timeout=120)
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert r.returncode == 0 and s["finished"] and _accounted(s) == 4, r.stderr
    assert s["faults"]["bad_frames"] == 2
    assert "holdsited: warning: camera B: no frame arrived for request" in r.stderr


def test_false_holdsite_is_given_up_and_the_session_ends(tmp_path):
    import math

    mask, pixels = faults.mark_mask()
    assert pixels > 50  # the mark is there to see
    rc, s, events = _run(tmp_path, "--mark", faults.MARK, config=faults.MARK_CONFIG)
    grasps = [msg.grasp_result_t.decode(d) for ch, d in events if ch == "HOLDSITE_GRASP"]
    tried = faults.on_mark(grasps, mask)
    assert rc == 0 and s["finished"] and _accounted(s) == 4 and s["bin_empty"] == [True, True], s
    assert tried and all(g.outcome != 0 for g in tried)  # it was a lure, and it can never be grasped
    # The failure memory's promise: no site is tried more often than n (max_failures = 2).
    for g in tried:
        assert sum(math.hypot(h.x_px - g.x_px, h.y_px - g.y_px) <= 6.0 for h in tried) <= 2, [(h.x_px, h.y_px) for h in tried]


def test_false_holdsite_without_a_lasting_memory_holds_the_cell(tmp_path):
    # The control: with failures forgotten after one image, the same mark keeps the cell busy
    # until the simulated-time cap. So the test above measures the memory, not the mark.
    rc, s, _ = _run(tmp_path, "--mark", faults.MARK, config=faults.MARK_CONFIG + "[memory]\nimages = 1\nmax_failures = 1000\n")
    assert rc == 3 and "max_sim_seconds" in s["failure"] and _accounted(s) == 4


def test_mark_and_frame_fault_specs_are_checked(capsys):
    from holdsite import cli

    assert cli.main(["run", "--mark", "C:0,0,0"]) == 2
    assert "--mark 'C:0,0,0'" in capsys.readouterr().err
    assert cli.main(["run", "--frame-faults", "A1:dark"]) == 2
    assert "--frame-faults item 'A1:dark'" in capsys.readouterr().err


# --- the robot refuses what it cannot do ----------------------------------------------------

class Driver:
    """Plays the controller's side of the lockstep against a real holdsite-sim, by hand."""

    def __init__(self, url):
        self.bus = _core.Bus(url, r"HOLDSITE_(CLOCK|ARM_STATUS)")
        self.seq, self.cid, self.status, self.tick = 0, 0, None, None

    def wait(self, seq, timeout=10.0, grant=None):
        end = time.monotonic() + timeout
        next_resend = time.monotonic() + 0.5
        while time.monotonic() < end:
            self.bus.handle(20)
            for ch, data in self.bus.take():
                if ch == "HOLDSITE_ARM_STATUS":
                    s = msg.arm_status_t.decode(data)
                    if s.sequence == seq:
                        self.status = s
                elif ch == "HOLDSITE_CLOCK":
                    c = msg.clock_t.decode(data)
                    if c.kind == msg.clock_t.TICK and c.sequence == seq:
                        self.tick = c
            if self.tick is not None and self.tick.sequence == seq and self.status is not None and self.status.sequence == seq:
                return self.status
            if grant is not None and time.monotonic() > next_resend:
                self.bus.publish("HOLDSITE_CLOCK", grant)
                next_resend = time.monotonic() + 0.5
        raise TimeoutError(f"no TICK {seq}")

    def command(self, kind, position=(0.6, 0.5, 0.4), wrist=0.0, direction=(0, 0, -1), max_distance=0.1, speed=0.05,
                width=0.02, force=20.0, advance=0.5):
        self.cid += 1
        c = msg.arm_command_t()
        c.command_id, c.kind, c.position, c.wrist_rad, c.direction = self.cid, kind, list(position), wrist, list(direction)
        c.max_distance, c.max_speed, c.gripper_width, c.gripper_force = max_distance, speed, width, force
        c.abort_on_overload = True
        self.bus.publish("HOLDSITE_ARM_COMMAND", c.encode())
        self.seq += 1
        g = msg.clock_t()
        g.kind, g.sequence, g.until_utime, g.stop_on_event = msg.clock_t.GRANT, self.seq, self.tick.utime + int(advance * 1e6), False
        g.command_id = self.cid
        self.bus.publish("HOLDSITE_CLOCK", g.encode())
        return self.wait(self.seq, grant=g.encode())


@needs_udp
def test_robot_refuses_commands_outside_the_workspace_or_its_limits_with_a_reason(tmp_path):
    url = faults.udp_url(6)
    sim = subprocess.Popen([faults.exe("holdsite-sim"), "--lcm-url", url, "--seed", str(faults.SEED), "--parts", "connecting_rod:0", "--quiet"])
    try:
        d = Driver(url)
        home = d.wait(0, timeout=30)
        St, C = msg.arm_status_t, msg.arm_command_t
        refused = [
            (dict(kind=C.MOVE, position=(1.6, 0.5, 0.3)), "move_to"),           # beyond the x slide
            (dict(kind=C.MOVE, position=(0.6, 0.5, -0.2)), "move_to"),          # below the floor
            (dict(kind=C.MOVE, position=(0.6, 0.5, 0.3), wrist=4.0), "wrist"),  # past the wrist's stops
            (dict(kind=C.CLOSE, force=500.0), "force = 500"),                  # above the grip force limit
            (dict(kind=C.GUARDED_MOVE, speed=1.0), "speed = 1"),               # above the guarded speed limit
            (dict(kind=C.GUARDED_MOVE, max_distance=0.9, speed=0.05), "envelope"),  # would run out of the workspace
            (dict(kind=C.OPEN, width=0.2), "gap = 0.2"),                        # wider than the hand opens
            (dict(kind=9), "unknown command kind 9"),
        ]
        for cmd, words in refused:
            s = d.command(**cmd)
            assert s.command_id == d.cid and s.done and s.stop_reason == St.STOP_REJECTED, cmd
            assert words in s.reason, (cmd, s.reason)
            assert list(s.position) == pytest.approx(list(home.position), abs=1e-4), cmd  # never executed
            assert s.wrist_rad == pytest.approx(home.wrist_rad, abs=1e-4) and s.gripper_gap == pytest.approx(home.gripper_gap, abs=2e-3)
            assert not s.moving
        # The same path executes a command that is within the limits (so the refusals above are the robot's).
        s = d.command(kind=C.MOVE, position=(0.6, 0.5, 0.3), advance=2.0)
        assert s.stop_reason == St.STOP_REACHED and s.reason == "" and s.position[2] == pytest.approx(0.3, abs=2e-3)
    finally:
        sim.send_signal(signal.SIGINT)
        sim.wait(timeout=10)


def test_journal_replay_reaches_the_same_world_and_drops_a_torn_record(tmp_path):
    from holdsite.sim import Cell

    journal = tmp_path / "cell.journal"
    bus = _core.Bus("memq://", r"(?!)")
    cell = Cell(seed=faults.SEED, parts={"connecting_rod": 2})
    server = cell.serve(bus)
    server.open_journal(str(journal))
    ctl = _core.Controller(bus, faults.SHORT)
    server.start()
    while len([e for e in ctl.trace() if e[2] == "attempt"]) < 2:
        assert bus.handle_until(".*", 1, 0) == 1
    bus.drain()
    size = journal.stat().st_size

    def resumed(path):
        c = Cell(seed=faults.SEED, parts={"connecting_rod": 2})
        s = c.serve(_core.Bus("memq://", r"(?!)"))
        n = s.resume(str(path))
        return n, s, c

    n, s2, c2 = resumed(journal)
    assert (s2.sequence, s2.utime, s2.steps) == (server.sequence, server.utime, server.steps)
    assert [p["position"] for p in c2.parts()] == [p["position"] for p in cell.parts()]  # bit for bit
    # A process killed while writing leaves a torn last record: it is dropped, the rest replayed.
    torn = tmp_path / "torn.journal"
    torn.write_bytes(journal.read_bytes()[: size - 3])
    n_torn, s3, _ = resumed(torn)
    assert n_torn == n - 1 and torn.stat().st_size < size - 3
    with pytest.raises(OSError, match="nosuch.journal"):
        resumed(tmp_path / "nosuch.journal")
