"""Faults the running cell must survive, injected into real processes (docs/faults.md).

Each scenario starts ``holdsite-sim`` and ``holdsited`` over UDP multicast on loopback (on
ports of its own, so that other sessions on the machine do not hear it), injects one kind of
fault, and compares the session with the same seed run cleanly in one process: the lockstep
protocol makes a session a function of its seed, so "survived" can mean "gave the same result",
not just "did not crash". Every scenario returns a record with the faults injected, whether the
session survived them, and the parts census (``parts_lost`` = loaded − accounted for).

    python -m holdsite.faults shim --cell URL --controller URL [--drop P --dup P --reorder P]

runs the lossy link on its own (it prints what it did as JSON when stopped).
``bench/bench_faults.py`` runs every scenario and writes the counts into docs/faults.md.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import random
import select
import signal
import subprocess
import sys
import time

from . import _core, msg
from .executables import exe, supervised_env  # the installed holdsited / holdsite-sim

# The short seeded session every scenario runs: two rods per bin, both bins emptied in about 26 s
# of simulated time (2 s of wall time) on the vision and grasp of this commit. Another seed may be
# needed when those change: the fixture in tests/faults/test_cell_faults.py checks that this one still ends.
SEED = 5
SHORT = "[session]\nmax_sim_seconds = 90.0\ncell_timeout = 1.5\n"  # a 2-rod-per-bin session (seed 5: 60.4 s with the wide view)
_AC = msg.arm_command_t
MOVE, GUARDED_MOVE, OPEN, CLOSE, STOP = _AC.MOVE, _AC.GUARDED_MOVE, _AC.OPEN, _AC.CLOSE, _AC.STOP

# Which side sends what (the shim relays each message once, away from its sender).
CELL_CHANNELS = {*msg.CAMERA, msg.ARM_STATUS, msg.TRUTH}
CONTROLLER_CHANNELS = {msg.ARM_COMMAND, msg.CAMERA_REQUEST, msg.STATS, msg.GRASP, *msg.VISION}


def udp_url(offset: int = 0) -> str:
    """A multicast URL on a port of this process's own (7700..8099)."""
    return f"udpm://239.255.76.67:{7700 + (os.getpid() * 2 + offset) % 400}?ttl=0"


def origin(channel: str, data: bytes) -> str | None:
    """'cell' or 'controller': who sent this message (None: neither, e.g. garbage)."""
    if channel in CELL_CHANNELS:
        return "cell"
    if channel in CONTROLLER_CHANNELS:
        return "controller"
    try:
        if channel == msg.CLOCK:
            return "cell" if msg.clock_t.decode(data).kind == msg.clock_t.TICK else "controller"
        if channel == msg.HEARTBEAT:
            return "cell" if msg.heartbeat_t.decode(data).process == "holdsite-sim" else "controller"
    except Exception:  # noqa: BLE001 - not a message of ours: nobody's
        return None
    return None


# --- the lossy link ---------------------------------------------------------------------------

class Shim:
    """Relays every message between the cell's bus and the controller's, dropping, duplicating and
    reordering (holding one back until after the next) each with its probability, seeded."""

    def __init__(self, cell_url: str, controller_url: str, *, drop=0.0, dup=0.0, reorder=0.0, seed=0):
        import lcm

        self.lc = {"cell": lcm.LCM(cell_url), "controller": lcm.LCM(controller_url)}
        self.p = (drop, dup, reorder)
        self.rng = random.Random(seed)
        self.counts = {"relayed": 0, "dropped": 0, "duplicated": 0, "reordered": 0}
        self.held = {"cell": None, "controller": None}  # (channel, data, since) per destination
        for side, lc in self.lc.items():
            lc.subscribe(".*", lambda ch, data, side=side: self._on(side, ch, data))

    def _on(self, side: str, ch: str, data: bytes) -> None:
        if origin(ch, data) != side:
            return  # our own relay coming back, or something nobody sent
        dest = "controller" if side == "cell" else "cell"
        self.counts["relayed"] += 1
        r = self.rng.random()
        drop, dup, reorder = self.p
        if r < drop:
            self.counts["dropped"] += 1
            return
        if r < drop + dup:
            self.counts["duplicated"] += 1
            self._send(dest, ch, data)
            self._send(dest, ch, data)
            return
        if r < drop + dup + reorder and self.held[dest] is None:
            self.counts["reordered"] += 1
            self.held[dest] = (ch, data, time.monotonic())
            return
        self._send(dest, ch, data)

    def _send(self, dest, ch, data):
        self.lc[dest].publish(ch, data)
        held = self.held[dest]
        if held is not None:
            self.held[dest] = None
            self.lc[dest].publish(held[0], held[1])

    def _flush_old(self):
        # A held message must not wait for ever for one to overtake it.
        for dest, held in self.held.items():
            if held is not None and time.monotonic() - held[2] > 0.03:
                self.held[dest] = None
                self.lc[dest].publish(held[0], held[1])

    def run(self, stop):
        fds = {lc.fileno(): lc for lc in self.lc.values()}
        while not stop():
            ready, _, _ = select.select(list(fds), [], [], 0.01)
            for fd in ready:
                fds[fd].handle()
            self._flush_old()


def shim_main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m holdsite.faults shim", description=Shim.__doc__)
    ap.add_argument("--cell", required=True, help="LCM URL of the cell's side")
    ap.add_argument("--controller", required=True, help="LCM URL of the controller's side")
    ap.add_argument("--drop", type=float, default=0.0)
    ap.add_argument("--dup", type=float, default=0.0)
    ap.add_argument("--reorder", type=float, default=0.0)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    if not all(0 <= p <= 1 for p in (a.drop, a.dup, a.reorder)) or a.drop + a.dup + a.reorder > 1:
        ap.error("--drop, --dup, --reorder must be probabilities with a sum <= 1")
    shim = Shim(a.cell, a.controller, drop=a.drop, dup=a.dup, reorder=a.reorder, seed=a.seed)
    stopping = []
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, lambda *_: stopping.append(1))
    print("ready", flush=True)
    shim.run(lambda: bool(stopping))
    print(json.dumps(shim.counts), flush=True)
    return 0


# --- processes and what they say ----------------------------------------------------------------

class Watch:
    """Reads a bus: the last statistics and census, every grasp result and arm command, heartbeats."""

    def __init__(self, url: str):
        # A large socket buffer: an observer that falls behind must not lose what it checks.
        if url.startswith("udpm://"):
            url += ("&" if "?" in url else "?") + "recv_buf_size=4194304"
        self.bus = _core.Bus(url, msg.pattern(msg.STATS, msg.TRUTH, msg.GRASP, msg.ARM_COMMAND, msg.ARM_STATUS, msg.HEARTBEAT))
        self.stats = None
        self.stats_msgs = []
        self.truth = None
        self.grasps = []
        self.commands = []   # (wall time, arm_command_t)
        self.statuses = []   # the last few arm_status_t
        self.heartbeats = []

    def pump(self, seconds: float = 0.05) -> None:
        end = time.monotonic() + seconds
        while True:
            self.bus.handle(20)
            for ch, data in self.bus.take():
                try:
                    m = msg.decode(ch, data)
                except Exception:  # noqa: BLE001 - injected garbage is not ours to read
                    continue
                if ch == msg.STATS:
                    self.stats = m
                    self.stats_msgs.append(m)
                elif ch == msg.TRUTH:
                    self.truth = m
                elif ch == msg.GRASP:
                    self.grasps.append(m)
                elif ch == msg.ARM_COMMAND:
                    self.commands.append((time.monotonic(), m))
                elif ch == msg.ARM_STATUS:
                    self.statuses = (self.statuses + [m])[-50:]
                elif ch == msg.HEARTBEAT:
                    self.heartbeats.append(m)
            if time.monotonic() >= end:
                return

    def until(self, cond, timeout: float, what: str) -> None:
        end = time.monotonic() + timeout
        while not cond():
            if time.monotonic() > end:
                raise TimeoutError(f"waited {timeout} s for {what}")
            self.pump(0.02)

    @property
    def finished(self) -> bool:
        return self.stats is not None and bool(self.stats.finished)


class Cell:
    """holdsite-sim and holdsited as processes (the sim on sim_url, the daemon on ctl_url)."""

    def __init__(self, work: pathlib.Path, *, seed: int, parts: str, config: str, sim_url: str, ctl_url: str,
                 sim_args=(), journal: bool = False, checkpoint: bool = False, daemon_args=()):
        self.work = pathlib.Path(work)
        self.work.mkdir(parents=True, exist_ok=True)
        self.seed, self.parts = seed, parts
        self.sim_url, self.ctl_url = sim_url, ctl_url
        self.sim_args = list(sim_args)
        self.journal = str(self.work / "cell.journal") if journal or checkpoint else None
        self.checkpoint = str(self.work / "cell.checkpoint") if checkpoint else None
        cfg = self.work / "cell.toml"
        cfg.write_text(_with_calibration(config, seed, self.work))
        from . import _core

        self.hand = _core.hand_of(cfg.read_text(), str(cfg))  # the sim gets the controller's hand
        self.daemon_err = open(self.work / "holdsited.err", "w")
        self.sim_errs = []
        self.trace = self.work / "trace.csv"
        if "--trace" not in daemon_args:
            daemon_args = [*daemon_args, "--trace", str(self.trace)]
        self.daemon = subprocess.Popen([exe("holdsited"), "--lcm-url", ctl_url, "--config", str(cfg), *daemon_args],
                                       stderr=self.daemon_err, env=supervised_env())
        self.sim = None

    def start_sim(self, resume: bool = False) -> None:
        args = [exe("holdsite-sim"), "--lcm-url", self.sim_url, "--seed", str(self.seed), "--parts", self.parts, "--hand", self.hand,
                "--quiet", *self.sim_args]
        if self.journal:
            args += ["--journal", self.journal] + (["--checkpoint", self.checkpoint] if self.checkpoint else []) + \
                (["--resume"] if resume else [])
        err = open(self.work / f"holdsite-sim.{len(self.sim_errs)}.err", "w")
        self.sim_errs.append(err)
        self.sim = subprocess.Popen(args, stderr=err, env=supervised_env())

    def restart_daemon(self, *extra) -> None:
        """A new holdsited in place of the dead one, with ``extra`` (--resume FILE), its log appended."""
        self.daemon = subprocess.Popen([exe("holdsited"), "--lcm-url", self.ctl_url, "--config", str(self.work / "cell.toml"),
                                        "--trace", str(self.trace), *extra], stderr=self.daemon_err, env=supervised_env())

    def kill_sim(self) -> None:
        self.sim.send_signal(signal.SIGKILL)
        self.sim.wait()

    def daemon_log(self) -> str:
        if not self.daemon_err.closed:
            self.daemon_err.flush()
        return (self.work / "holdsited.err").read_text()

    def sim_log(self, i: int = -1) -> str:
        if not self.sim_errs[i].closed:
            self.sim_errs[i].flush()
        return pathlib.Path(self.sim_errs[i].name).read_text()

    def daemon_counts(self) -> tuple[int, int, int] | None:
        """(parts removed, image cycles, attempts) from holdsited's last log line."""
        import re

        m = re.findall(r"(\d+) parts removed in (\d+) image cycles, (\d+) attempts", self.daemon_log())
        return tuple(map(int, m[-1])) if m else None

    def decisions(self) -> list[tuple[int, int]] | None:
        """(bin, outcome) of every grasp result, from the daemon's own trace (written at its exit)."""
        if not self.trace.exists():
            return None
        rows = [r.split(",") for r in self.trace.read_text().splitlines()[1:]]
        return [(int(r[3]), int(r[4])) for r in rows if len(r) == 5 and r[2] == "grasp_result"]

    def sim_census(self, i: int = -1) -> dict | None:
        """The census the sim logs as it exits (its own count, not what a lossy bus delivered)."""
        import re

        m = re.search(r"in (\d+) steps; parts: bin A (\d+), bin B (\d+), hand (\d+), sites (\d+), out (\d+)", self.sim_log(i))
        if not m:
            return None
        steps, a, b, hand, sites, out = map(int, m.groups())
        return {"steps": steps, "in_bin": (a, b), "in_hand": hand, "delivered": sites, "fallen": out}

    def close(self) -> None:
        for p in (self.daemon, self.sim):
            if p is not None and p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in (self.daemon, self.sim):
            if p is None:
                continue
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        self.daemon_err.close()
        for e in self.sim_errs:
            e.close()


def _with_calibration(config: str, seed: int, work: pathlib.Path) -> str:
    """holdsite-sim loads its bins at start: holdsited gets the calibration the clean session
    makes in-process on the empty cell (the same seed, the same cameras), so the two match."""
    from . import _core
    from .calibration import calibrate
    from .harness import config_text

    if _core.calibration_file_of(config, "config"):
        return config
    path = (work / "calibration.txt").resolve()
    calibrate(seed, config=config, out=path)
    return config_text(config, extra={"calibration": {"file": str(path)}})


def clean_session(seed: int, parts: str, config: str) -> dict:
    """The same session in one process, without faults: what every scenario must reproduce."""
    from .sessions import SessionSpec, raise_first_error, run_sessions
    from .sim import parse_parts

    results = run_sessions([SessionSpec(seed=seed, parts=parse_parts(parts), config=config, extract=_clean_record)])
    raise_first_error(results)
    return results[0]


def _clean_record(s) -> dict:
    return {"grasps": [grasp_key(g) for g in s.grasps], "steps": s.server.steps,
            "decisions": [(e[3], e[4]) for e in s.trace() if e[2] == "grasp_result"]}


def grasp_key(g) -> tuple:
    return (int(g.bin), int(g.image_index), int(g.attempt), int(g.outcome), int(g.num_parts), int(g.part_id))


class _Truth:
    def __init__(self, d):
        self.in_bin, self.in_hand, self.delivered, self.fallen = d["in_bin"], d["in_hand"], d["delivered"], d["fallen"]


def census(truth, loaded: int) -> dict:
    if isinstance(truth, dict):
        truth = _Truth(truth)
    accounted = int(truth.in_bin[0] + truth.in_bin[1] + truth.in_hand + truth.delivered + truth.fallen) if truth else 0
    return {"parts_loaded": loaded, "parts_accounted": accounted, "parts_lost": loaded - accounted,
            "parts_left": int(truth.in_bin[0] + truth.in_bin[1]) if truth else None,
            "parts_in_hand": int(truth.in_hand) if truth else None,
            "parts_delivered": int(truth.delivered) if truth else None, "parts_fallen": int(truth.fallen) if truth else None}


def outcome(watch: Watch, clean: dict, loaded: int, sim: dict | None = None, decisions=None, daemon_counts=None,
            daemon_exit: int | None = None) -> dict:
    """What a processes session gave, beside the clean run: same grasps, same census, no duplicate.
    ``sim``: the census the (last) sim process logged at its exit, and ``decisions``: the daemon's
    grasp outcomes from its trace; both are preferred to what an observer on the bus saw."""
    keys = [grasp_key(g) for g in watch.grasps]
    st = watch.stats
    if daemon_counts is not None and st is not None:
        st.parts_removed, st.image_cycles, st.attempts = daemon_counts
    rec = census(sim if sim else watch.truth, loaded)
    rec["sim_steps"] = sim["steps"] if sim else None
    rec.update({
        # holdsited exits 0 exactly when the session finished; the observer may have missed the STATS.
        "finished": daemon_exit == 0 if daemon_exit is not None else bool(st and st.finished and not st.failure),
        "observed_finished": bool(st and st.finished and not st.failure),
        "failure": st.failure if st else "no statistics",
        "attempts": int(st.attempts) if st else 0,
        "parts_removed": int(st.parts_removed) if st else 0,
        "grasp_results": len(keys),
        "grasps": keys,
        "clean_grasps": clean["grasps"],
        "clean_parts_delivered": clean.get("parts_delivered"),
        "duplicate_results": len(keys) - len(set((k[0], k[1], k[2]) for k in keys)),
        "decisions_same": decisions == [tuple(d) for d in clean["decisions"]] if decisions is not None else None,
        "observed_all_results": keys == clean["grasps"],
        "same_as_clean": (decisions == [tuple(d) for d in clean["decisions"]] if decisions is not None else keys == clean["grasps"])
                         and bool(st) and int(st.parts_removed) == clean["parts_removed"] and int(st.attempts) == clean["attempts"]
                         and rec["parts_delivered"] == clean.get("parts_delivered")
                         and (sim is None or sim["steps"] == clean.get("steps")),
        "controller_faults": {k: int(getattr(st, k)) for k in ("ignored_messages", "bad_frames", "retransmits", "cell_outages")}
                             if st else {},
    })
    return rec


def _loaded(parts: str) -> int:
    from .sim import parse_parts

    return 2 * sum(parse_parts(parts).values())


# --- scenarios --------------------------------------------------------------------------------

def sim_restart(work, *, seed=SEED, parts="connecting_rod:2", config=SHORT, clean=None, kill_at=1, checkpoint=False) -> dict:
    """Kill -9 the sim in the middle of a grasp (right after the kill_at-th GUARDED_MOVE or CLOSE
    went out), let the daemon notice, then start a new sim that resumes from the dead one's journal
    (``checkpoint``: from its last checkpoint and the journal since, which is what is bounded)."""
    clean = clean or clean_session(seed, parts, config)
    url = udp_url(0)
    w = Watch(url)
    cell = Cell(work, seed=seed, parts=parts, config=config, sim_url=url, ctl_url=url, journal=True, checkpoint=checkpoint)
    try:
        cell.start_sim()
        w.until(lambda: sum(c.kind in (GUARDED_MOVE, CLOSE) for _, c in w.commands) >= kill_at, 60, "a grasp to begin")
        cell.kill_sim()
        journal_bytes = os.path.getsize(cell.journal)
        killed = time.monotonic()
        w.until(lambda: any(s.cell_lost for s in w.stats_msgs), 10, "the daemon to report the cell lost")
        noticed = time.monotonic() - killed
        # In flight when the sim died: what left before it; after that the daemon must be quiet.
        sent_while_lost = [c for t, c in w.commands if t > killed + 0.2]
        w.pump(0.3)
        cell.start_sim(resume=True)
        w.until(lambda: cell.daemon.poll() is not None, 120, "the session to finish after the restart (holdsited to exit)")
        w.until(lambda: cell.sim.poll() is not None, 10, "holdsite-sim to exit")
        rec = outcome(w, clean, _loaded(parts), cell.sim_census(), cell.decisions(), cell.daemon_counts(), cell.daemon.returncode)
        log = cell.daemon_log()
        rec.update({
            "fault": "sim killed mid-grasp, restarted from " + ("its checkpoint and journal" if checkpoint else "its journal"),
            "injected": 1,
            "journal_bytes_at_kill": journal_bytes,
            "noticed_after_s": round(noticed, 2),
            "commands_while_lost": len(sent_while_lost),
            "daemon_said_lost": "silent for" in log,
            "daemon_said_back": "the cell is back" in log,
            "daemon_exit": cell.daemon.returncode,
            "resume_log": cell.sim_log(1).strip().splitlines()[:1],
        })
        rec["survived"] = 1 if (rec["same_as_clean"] and rec["parts_lost"] == 0 and rec["daemon_said_lost"] and rec["daemon_said_back"]
                                and rec["commands_while_lost"] == 0 and rec["daemon_exit"] == 0) else 0
        return rec
    finally:
        cell.close()


# Each restart costs simulated time (STOP, the held part carried or let go, HOME, both bins imaged
# again: 5-10 s), so four of them do not fit in SHORT's 90 s cap.
RESTART_CONFIG = "[session]\nmax_sim_seconds = 180.0\ncell_timeout = 1.5\n"


def controller_restart(work, *, kills=4, seed=SEED, parts="connecting_rod:2", config=RESTART_CONFIG, kill_seed=0,
                       clean=None) -> dict:
    """Kill -9 holdsited ``kills`` times at random points of one session (after a random number,
    3 to 12, of arm commands since it started), each time starting a new one with --resume from
    the dead one's checkpoint; the cell (one holdsite-sim, never restarted) holds the world still
    meanwhile. The session must end by itself, every part accounted for, none in the hand."""
    clean = clean or clean_session(seed, parts, config)
    rng = random.Random(kill_seed)
    url = udp_url(0)
    w = Watch(url)
    checkpoint = pathlib.Path(work) / "holdsited.checkpoint"
    cell = Cell(work, seed=seed, parts=parts, config=config, sim_url=url, ctl_url=url, daemon_args=["--checkpoint", str(checkpoint)])
    injected, at = 0, []
    try:
        cell.start_sim()
        while injected < kills:
            base = len(w.commands)
            n = rng.randint(3, 12)
            w.until(lambda: len(w.commands) >= base + n and checkpoint.exists() or cell.daemon.poll() is not None, 120,
                    f"{n} arm commands from holdsited")
            if cell.daemon.poll() is not None:
                break  # the session ended before this kill's point
            cell.daemon.send_signal(signal.SIGKILL)
            cell.daemon.wait()
            injected += 1
            at.append({"after_commands": len(w.commands), "kind": int(w.commands[-1][1].kind)})
            w.pump(rng.uniform(0.0, 0.5))  # the cell waits for a GRANT, repeating its TICK
            cell.restart_daemon("--resume", str(checkpoint))
        w.until(lambda: cell.daemon.poll() is not None, 180, "the resumed session to finish (holdsited to exit)")
        w.until(lambda: cell.sim.poll() is not None, 30, "holdsite-sim to exit")  # slow on a loaded machine
    finally:
        cell.close()
    log = cell.daemon_log()
    rec = census(cell.sim_census(), _loaded(parts))
    counts = cell.daemon_counts()
    rec.update({
        "fault": "holdsited killed (SIGKILL) at random points, restarted with --resume", "injected": injected, "kills": at,
        "daemon_exit": cell.daemon.returncode, "sim_exit": cell.sim.returncode,
        "resumes_logged": log.count("resumed the session (restart"),
        "parts_removed": counts[0] if counts else None, "attempts": counts[2] if counts else None,
        "clean_parts_delivered": clean.get("parts_delivered"), "clean_attempts": clean.get("attempts"),
        "bin_empty": list(w.stats.bin_empty) if w.stats else None,
        "successes": [(int(g.bin), int(g.part_id)) for g in w.grasps if g.outcome == msg.grasp_result_t.SUCCESS],
    })
    ok = (rec["daemon_exit"] == 0 and rec["sim_exit"] == 0 and rec["parts_lost"] == 0 and rec["parts_in_hand"] == 0
          and rec["resumes_logged"] == injected)
    rec["survived"] = injected if ok else 0
    return rec


def lossy_link(work, *, seed=SEED, parts="connecting_rod:2", config=SHORT, drop=0.05, dup=0.05, reorder=0.05, shim_seed=1,
               clean=None) -> dict:
    """A shim process between the sim and the daemon drops, duplicates and reorders messages both ways."""
    clean = clean or clean_session(seed, parts, config)
    sim_url, ctl_url = udp_url(0), udp_url(1)
    w_ctl, w_sim = Watch(ctl_url), Watch(sim_url)
    shim = subprocess.Popen([sys.executable, "-m", "holdsite.faults", "shim", "--cell", sim_url, "--controller", ctl_url,
                             "--drop", str(drop), "--dup", str(dup), "--reorder", str(reorder), "--seed", str(shim_seed)],
                            stdout=subprocess.PIPE, text=True)
    assert shim.stdout.readline().strip() == "ready"
    cell = Cell(work, seed=seed, parts=parts, config=config, sim_url=sim_url, ctl_url=ctl_url, sim_args=["--resend-ms", "30"])
    try:
        cell.start_sim()

        def pump_both():
            w_sim.pump(0.01)
            return cell.daemon.poll() is not None and cell.sim.poll() is not None

        # Both must end by themselves: the sim only once it has the daemon's final statistics.
        w_ctl.until(pump_both, 180, "the session to finish over the lossy link and both processes to exit")
    finally:
        shim.send_signal(signal.SIGINT)
        counts = json.loads(shim.communicate(timeout=10)[0].strip().splitlines()[-1])
        cell.close()
    rec = outcome(w_ctl, clean, _loaded(parts), cell.sim_census(), cell.decisions(), cell.daemon_counts(), cell.daemon.returncode)
    injected = counts["dropped"] + counts["duplicated"] + counts["reordered"]
    rec.update({"fault": f"lossy link (drop {drop:.0%}, duplicate {dup:.0%}, reorder {reorder:.0%})", "injected": injected,
                "shim": counts, "daemon_exit": cell.daemon.returncode, "sim_exit": cell.sim.returncode,
                "sim_log": cell.sim_log().strip().splitlines()[-1:]})
    rec["survived"] = injected if (rec["same_as_clean"] and rec["parts_lost"] == 0 and rec["duplicate_results"] == 0
                                   and rec["daemon_exit"] == 0 and rec["sim_exit"] == 0) else 0
    return rec


def garbage_messages() -> list[tuple[str, bytes]]:
    """Malformed and foreign messages on the daemon's channels (one of each kind per channel)."""
    rng = random.Random(5)
    hb = msg.heartbeat_t()
    hb.process, hb.message = "intruder", ""
    foreign = hb.encode()
    tick = msg.clock_t()
    tick.kind, tick.sequence = msg.clock_t.TICK, 1
    st = msg.arm_status_t()
    im = msg.image_t()
    im.request_id, im.width, im.height, im.size, im.data = 99999, 4, 4, 16, bytes(16)
    bad_len = bytearray(msg.image_t().encode())
    bad_len[38:42] = (-7 & 0xFFFFFFFF).to_bytes(4, "big")  # a negative pixel count
    out = []
    for ch, good in ((msg.CLOCK, tick.encode()), (msg.ARM_STATUS, st.encode()),
                     (msg.CAMERA[0], im.encode()), (msg.CAMERA[1], bytes(bad_len))):
        out += [(ch, foreign), (ch, good[: len(good) // 2]), (ch, bytes(rng.randrange(256) for _ in range(40))), (ch, b"")]
    out.append((msg.CAMERA[0], im.encode()))  # well-formed, but answers no request of ours
    out.append((msg.HEARTBEAT, b"\x00" * 11))
    return out


def foreign_messages(work, *, seed=SEED, parts="connecting_rod:2", config=SHORT, clean=None) -> dict:
    """Publishes malformed and foreign messages on the daemon's channels during a session over UDP."""
    clean = clean or clean_session(seed, parts, config)
    url = udp_url(0)
    w = Watch(url)
    intruder = _core.Bus(url, r"(?!)")
    bad = garbage_messages()
    cell = Cell(work, seed=seed, parts=parts, config=config, sim_url=url, ctl_url=url)
    injected = 0
    try:
        cell.start_sim()
        w.until(lambda: w.stats is not None or bool(w.commands), 60, "the session to start")
        for ch, data in bad:
            intruder.publish(ch, data)
            injected += 1
            w.pump(0.02)
        w.until(lambda: cell.daemon.poll() is not None, 120, "the session to finish (holdsited to exit)")
        w.until(lambda: cell.sim.poll() is not None, 10, "holdsite-sim to exit")
    finally:
        cell.close()
    rec = outcome(w, clean, _loaded(parts), cell.sim_census(), cell.decisions(), cell.daemon_counts(), cell.daemon.returncode)
    log = cell.daemon_log()
    rec.update({"fault": "malformed and foreign messages on the daemon's channels", "injected": injected,
                "counted": rec["controller_faults"].get("ignored_messages"), "daemon_exit": cell.daemon.returncode,
                "logged": log.count("ignored a message on")})
    rec["survived"] = injected if (rec["same_as_clean"] and rec["counted"] == injected and rec["parts_lost"] == 0
                                   and rec["daemon_exit"] == 0) else 0
    return rec


def signal_mid_cycle(work, sig=signal.SIGTERM, *, seed=SEED, parts="connecting_rod:2", config=SHORT) -> dict:
    """SIGTERM or SIGINT to holdsited in the middle of a grasp: it stops the arm, writes its trace
    and exits 3; the cell's census still adds up."""
    url = udp_url(0)
    w = Watch(url)
    trace = pathlib.Path(work) / "trace.csv"
    cell = Cell(work, seed=seed, parts=parts, config=config, sim_url=url, ctl_url=url, daemon_args=["--trace", str(trace)])
    try:
        cell.start_sim()
        w.until(lambda: any(c.kind == GUARDED_MOVE for _, c in w.commands), 60, "a guarded move")
        cell.daemon.send_signal(sig)
        t = time.monotonic()
        w.until(lambda: cell.daemon.poll() is not None, 10, "holdsited to exit")
        took = time.monotonic() - t
        w.until(lambda: cell.sim.poll() is not None, 10, "holdsite-sim to end with the session")
        w.pump(0.3)
    finally:
        cell.close()
    stops = [c for _, c in w.commands if c.kind == STOP]
    last = w.statuses[-1] if w.statuses else None
    log = cell.daemon_log()
    rows = trace.read_text().splitlines() if trace.exists() else []
    name = signal.Signals(sig).name
    rec = census(cell.sim_census() or w.truth, _loaded(parts))
    rec.update({
        "fault": f"{name} to holdsited mid-cycle", "injected": 1, "daemon_exit": cell.daemon.returncode,
        "exit_seconds": round(took, 2),
        "stop_commands": len(stops),
        "arm_at_rest": bool(last and stops and last.command_id == stops[-1].command_id and last.done and not last.moving),
        "said_stopped": "the arm is stopped" in log and f"stopped by signal {int(sig)}" in log,
        "final_failure": w.stats.failure if w.stats else None,
        "trace_rows": len(rows) - 1,
        "trace_complete": bool(rows) and rows[0].startswith("utime_us") and trace.read_text().endswith("\n"),
        "sim_exit": cell.sim.returncode,
    })
    rec["survived"] = 1 if (rec["daemon_exit"] == 3 and rec["stop_commands"] == 1 and rec["arm_at_rest"] and rec["said_stopped"]
                            and rec["trace_complete"] and rec["parts_lost"] == 0 and name in (rec["final_failure"] or "")) else 0
    return rec


def _running(pid: int) -> bool:
    """Alive and not a zombie (an orphan's zombie waits for whoever reaps orphans here)."""
    try:
        stat = pathlib.Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return False
    return stat[stat.rindex(")") + 2] != "Z"


def supervisor_killed(work, *, seed=SEED, parts="connecting_rod:2", config=SHORT, bound=10.0) -> dict:
    """SIGKILL of `holdsite run --processes` mid-session (what a test's timeout does): its holdsited
    and holdsite-sim must not run on as orphans. They get SIGTERM from the kernel
    (HOLDSITE_PARENT_PID), stop within ``bound`` s, and the sim's census at its exit adds up."""
    import re

    work = pathlib.Path(work)
    work.mkdir(parents=True, exist_ok=True)
    url = udp_url(8)
    cfg = work / "short.toml"
    cfg.write_text(config)
    w = Watch(url)
    err = open(work / "run.err", "w")  # the daemons inherit it: the sim's last lines land here
    p = subprocess.Popen([sys.executable, "-m", "holdsite", "run", "--processes", "--lcm-url", url, "--parts", parts,
                          "--seed", str(seed), "--config", str(cfg), "--out", str(work / "o"), "--quiet", "--timeout", "240"],
                         stderr=err, stdout=subprocess.DEVNULL)
    pids = lambda name: {h.pid for h in w.heartbeats if h.process == name}  # noqa: E731
    children: set = set()
    try:
        w.until(lambda: len(w.commands) >= 4 and pids("holdsited") and pids("holdsite-sim"), 60, "both daemons at work")
        children = pids("holdsited") | pids("holdsite-sim")
        up = all(_running(c) for c in children)
        p.send_signal(signal.SIGKILL)
        p.wait()
        t = time.monotonic()
        while time.monotonic() - t < bound and any(_running(c) for c in children):
            time.sleep(0.05)
        took = time.monotonic() - t
        left = [c for c in children if _running(c)]
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
        for c in children:
            if _running(c):
                os.kill(c, signal.SIGKILL)  # ours, and the fault not survived: do not leave it
        err.close()
    log = (work / "run.err").read_text()
    m = re.findall(r"parts: bin A (\d+), bin B (\d+), hand (\d+), sites (\d+), out (\d+)", log)
    truth = None
    if m:
        a, b, hand, sites, out = map(int, m[-1])
        truth = {"in_bin": (a, b), "in_hand": hand, "delivered": sites, "fallen": out}
    rec = census(truth, _loaded(parts))
    rec.update({"fault": "holdsite run --processes killed (SIGKILL) mid-session", "injected": 1, "children": len(children),
                "children_up": up, "left_running": len(left), "stopped_after_s": round(took, 2)})
    rec["survived"] = 1 if (up and len(children) == 2 and not left and rec["parts_lost"] == 0) else 0
    return rec


def cli_session(work, *extra, seed=SEED, parts="connecting_rod:2", config=SHORT) -> tuple[int, dict, str]:
    """``holdsite run`` in a subprocess: (exit code, summary.json, stderr)."""
    work = pathlib.Path(work)
    work.mkdir(parents=True, exist_ok=True)
    (work / "c.toml").write_text(config)
    r = subprocess.run([sys.executable, "-m", "holdsite", "run", "--parts", parts, "--seed", str(seed), "--config", str(work / "c.toml"),
                        "--out", str(work / "o"), "--quiet", "--overlays", "0", *extra], capture_output=True, text=True, timeout=600)
    return r.returncode, json.loads((work / "o" / "summary.json").read_text()), r.stderr


def _accounted(s: dict) -> dict:
    acc = s["parts_left"] + s["parts_in_hand"] + s["parts_delivered"] + s["parts_fallen"]
    loaded = 2 * sum(s["parts"].values())
    return {"parts_loaded": loaded, "parts_accounted": acc, "parts_lost": loaded - acc, "parts_fallen": s["parts_fallen"],
            "parts_left": s["parts_left"]}


def bad_frames(work, spec="A0:blank,B0:saturated,A1:size,B1:missing", **kw) -> dict:
    """Spoilt frames from the cell's camera: each refused, none analysed, a new one requested."""
    log = pathlib.Path(work) / "s.lcmlog"
    rc, s, err = cli_session(work, "--frame-faults", spec, "--log", str(log), config="[session]\nmax_sim_seconds = 120.0\n", **kw)
    import lcm

    spoilt = {("AB".index(i[0].upper()), int(i[1:].split(":")[0])) for i in spec.split(",")}
    events = list(lcm.EventLog(str(log), "r"))
    analysed = {(m.bin, m.image_index) for m in (msg.holdsite_list_t.decode(e.data) for e in events if e.channel in msg.VISION)}
    grasped = {(g.bin, g.image_index) for g in (msg.grasp_result_t.decode(e.data) for e in events if e.channel == msg.GRASP)}
    n = len(spec.split(","))
    rec = {"fault": f"bad frames ({spec})", "injected": n, "counted": s["faults"]["bad_frames"], "finished": s["finished"],
           "failure": s["failure"], "exit": rc, "spoilt_analysed": len(spoilt & analysed), "spoilt_grasped": len(spoilt & grasped),
           **_accounted(s)}
    # Survived: refused, none analysed or grasped from, the session ended and the census adds up.
    # (Parts the vision later misses in a bin count in parts_left: picking quality, not this fault.)
    rec["survived"] = n if (rc == 0 and rec["counted"] == n and rec["parts_lost"] == 0
                            and not rec["spoilt_analysed"] and not rec["spoilt_grasped"]) else 0
    return rec


MARK = "A:0.08,-0.06,120"  # on bare floor in bin A of SEED's load, clear of both rods
MARK_CONFIG = "[session]\nmax_sim_seconds = 180.0\n"  # the mark holds several sites, each tried up to n times


def mark_mask(mark: str = MARK, seed: int = SEED, parts: str = "connecting_rod:2"):
    """Pixels of the mark in its bin's image (where it changes the picture), grown by 4 pixels."""
    import numpy as np

    from .sim import Cell, mark_params, parse_mark, parse_parts

    b = "AB"[parse_mark(mark)[0]]
    with_mark = Cell(seed=seed, parts=parse_parts(parts), params=mark_params(mark)).render(b).astype(int)
    without = Cell(seed=seed, parts=parse_parts(parts)).render(b).astype(int)
    m = np.abs(with_mark - without) > 20
    grown = m.copy()
    for dy in range(-4, 5):
        for dx in range(-4, 5):
            grown |= np.roll(np.roll(m, dy, 0), dx, 1)
    return grown, int(m.sum())


def on_mark(grasps, mask, bin_index: int = 0):
    h, w = mask.shape
    return [g for g in grasps if g.bin == bin_index and 0 <= round(g.y_px) < h and 0 <= round(g.x_px) < w
            and mask[round(g.y_px), round(g.x_px)]]


def false_holdsite(work, mark=MARK, config=MARK_CONFIG, **kw) -> dict:
    """A bright bar on bin A's floor: tried, failed, inhibited for good; the session still ends."""
    log = pathlib.Path(work) / "s.lcmlog"
    rc, s, err = cli_session(work, "--mark", mark, "--log", str(log), config=config, **kw)
    import lcm

    grasps = [msg.grasp_result_t.decode(e.data) for e in lcm.EventLog(str(log), "r") if e.channel == msg.GRASP]
    mask, _ = mark_mask(mark)
    tried = on_mark(grasps, mask)
    rec = {"fault": f"false holdsite (--mark {mark})", "injected": 1, "attempts_on_it": len(tried),
           "succeeded_on_it": sum(g.outcome == msg.grasp_result_t.SUCCESS for g in tried), "finished": s["finished"], "failure": s["failure"], "exit": rc,
           "sim_seconds": s["sim_seconds"], **_accounted(s)}
    rec["survived"] = 1 if (rc == 0 and s["bin_empty"] == [True, True] and rec["parts_lost"] == 0 and tried
                            and not rec["succeeded_on_it"]) else 0
    return rec


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "shim":
        sys.exit(shim_main(sys.argv[2:]))
    print(__doc__)
    sys.exit(2)
