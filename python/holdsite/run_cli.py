"""``holdsite run``: a whole simulated session, both bins, until both are empty.

By default in one process over memq://: the simulated cell (C++, ODE) and the controller (C++:
executive, vision, dual-bin cycle) on one bus. ``--processes`` starts ``holdsite-sim`` and
``holdsited`` over UDP multicast on loopback instead; the summary is computed from the same
messages (HOLDSITE_STATS, HOLDSITE_TRUTH) either way, so a seed gives the same summary.
Ends with a Table II-style summary and writes RESULTS/summary.json and a few overlays.
"""

from __future__ import annotations

import json
import math
import os
import pathlib
import signal
import subprocess
import sys
import time

from . import _core, msg
from .executables import exe, supervised_env
from .node import CLOCKS, node_from_spec
from .harness import camera_of, camera_params, tell_parts, with_camera
from .progress import Progress
from .sim import check_frame_faults, mark_params, parse_mark, parse_parts
from .summary import summarize, tool_summary

# models.hpp's hands (pj, pj-wide, vacuum) and "both": the pj jaws and the cup on a tool changer.
HANDS = tuple(_core.part_models()["hands"]) + ("both",)

CPU_MODELS = ("ops", "measured", "lsi2")
VISION_SOURCES = ("internal", "external")
EXIT_OK, EXIT_USAGE, EXIT_INCOMPLETE, EXIT_PROCESS = 0, 2, 3, 4


def add_parser(sub) -> None:
    p = sub.add_parser("run", help="run a whole simulated bin-picking session (both bins, until empty)",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("--seed", type=int, default=0, help="seed of the cell (part drops, noise); default 0")
    p.add_argument("--parts", default="connecting_rod:20",
                   help="parts per bin, TYPE:COUNT[,...] (connecting_rod, yoke, cylinder); default connecting_rod:20")
    p.add_argument("--hand", choices=HANDS, default=None,
                   help="the hand of the cell and the controller ([arm] hand): pj (default), pj-wide, vacuum, or both "
                        "(the pj jaws and the cup on a tool changer, each attempt's tool chosen from their rates; not with "
                        "--processes)")
    p.add_argument("--config", metavar="CELL.toml", help="controller configuration (holdsited --print-config lists every key)")
    p.add_argument("--cpu", choices=CPU_MODELS, help="vision cost model on the simulated clock (default: the config's, ops)")
    p.add_argument("--out", default="results/run", metavar="DIR", help="results folder (summary.json, overlays); default results/run")
    p.add_argument("--overlays", type=int, default=4, metavar="N", help="overlays of the first N analysed images; default 4")
    p.add_argument("--processes", action="store_true", help="run holdsite-sim and holdsited as processes over UDP multicast")
    p.add_argument("--lcm-url", default=None, help="LCM URL (default memq://; with --processes udpm://239.255.76.67:7667?ttl=0)")
    p.add_argument("--quiet", action="store_true", help="no progress bar, no line per pick")
    p.add_argument("--log", metavar="FILE.lcmlog", help="log every message in LCM's format (lcm-logplayer, holdsite replay)")
    p.add_argument("--timeout", type=float, default=1800.0, help="wall-clock seconds before giving up; default 1800")
    p.add_argument("--mark", metavar="BIN[:DX,DY,DEG]",
                   help="paint a bright bar on a bin's floor (a false holdsite), DX, DY m from its centre, DEG from +x; default 0,0,30")
    p.add_argument("--frame-faults", metavar="SPEC",
                   help="spoil bin frames, e.g. A3:blank,B2:saturated,A5:size,B4:missing (bin, image index, fault)")
    p.add_argument("--camera", choices=("intensity", "depth"), default=None,
                   help="the cell's cameras and the controller's [camera] kind: intensity (8-bit gray; the default) or "
                        "depth (a D415-class depth camera, docs/sim.md; the designed rescoring is designed in height there)")
    p.add_argument("--vision", choices=VISION_SOURCES, default=None,
                   help="where the holdsites come from: internal (the [detector] method; the default) or external "
                        "(a node answers every frame: --node, docs/external.md)")
    p.add_argument("--node", metavar="MODULE:FUNCTION",
                   help="your detector, a function image -> [(x, y, angle_deg, score)] (MODULE:FUNCTION importable from "
                        "here, or path/to/file.py:FUNCTION), run as the external vision node; implies --vision external")
    p.add_argument("--node-clock", choices=CLOCKS, default="wall",
                   help="how the node measures its function's time, charged on the simulated clock: wall (default) or cpu")
    p.set_defaults(func=run)


def config_with_cpu(args) -> str:
    from .config import check_config_text, read_config_text

    text = read_config_text(args.config) if args.config else ""
    if args.config:
        # With the camera's kind (and on a depth camera no rescoring unless the file names a filter):
        # the file's own lines keep their numbers in the errors.
        check_config_text(with_camera(text, getattr(args, "camera", None), source=args.config), args.config)
    if args.cpu:
        text += f'\n[cpu]\nmodel = "{args.cpu}"\n'
    if vision_source(args):
        text += f'\n[vision]\nsource = "{vision_source(args)}"\n'
    if getattr(args, "hand", None):
        text += f'\n[arm]\nhand = "{args.hand}"\n'
    return with_camera(text, getattr(args, "camera", None), source=args.config or "config")


def vision_source(args) -> str | None:
    """--vision, or external for --node; None: the configuration's own. ValueError for --node with --vision internal."""
    if getattr(args, "node", None):
        if getattr(args, "vision", None) == "internal":
            raise ValueError("--node runs an external vision node: it needs --vision external (or no --vision)")
        return "external"
    return getattr(args, "vision", None)


def table(s: dict) -> str:
    it = s["independent_trials"]
    rows = [
        "Table II (shares of image cycles)      this run    paper   independent trials",
        f"  removed at the 1st attempt  p1     {s['p1']:8.2f}     0.57",
        f"  removed at the 2nd attempt  p2     {s['p2']:8.2f}     0.24   {it['p2']:.2f}",
        f"  removed at the 3rd attempt  p3     {s['p3']:8.2f}     0.06   {it['p3']:.2f}",
        f"  not removed in three               {s['not_removed']:8.2f}     0.13",
        f"  within three                       {s['within_three']:8.2f}     0.87",
        f"image cycles {s['image_cycles']}, images {s['images']}, attempts {s['attempts']}, parts removed {s['parts_removed']}, "
        f"left {s['parts_left']}, fallen {s['parts_fallen']}, double picks {s['double_picks']}",
    ]
    spp = s["sim_seconds_per_piece"]
    share = s["arm_share"]
    rows.append(f"simulated {s['sim_seconds']:.1f} s, {spp:.2f} s per piece, arm share {share:.2f}, vision {s['vision_seconds']:.2f} s, "
                f"overruns {s['vision_overruns']}" if spp is not None and share is not None else
                f"simulated {s['sim_seconds']:.1f} s, no part removed")
    rows.append(f"wall {s['wall_seconds']:.1f} s, real-time factor {s['real_time_factor']:.2f}" if s["real_time_factor"] else "")
    return "\n".join(rows)


class Collector:
    """Reads the session's messages off a bus: statistics, truth, grasps, frames and holdsites."""

    def __init__(self, overlays: int):
        self.stats = None
        self.truth = None
        self.grasps = []
        self.frames = {}      # (bin, image_index) -> image_t, first `overlays` only
        self.lists = {}       # (bin, image_index) -> holdsite_list_t
        self.last_lists = [None, None]  # each bin's latest holdsite_list_t: why it was declared empty
        self.overlays = overlays
        self.ignored = 0
        self.nodes = []  # the external vision nodes of an in-process session

    def feed(self, items, on_grasp=None):
        for ch, data in items:
            try:
                g = self._feed_one(ch, data)
            except Exception:  # noqa: BLE001 - a foreign or damaged message on our channels: not ours to read
                self.ignored += 1
                continue
            # Outside the try: a failure to report the pick (stderr gone) is not a bad message.
            if g is not None and on_grasp:
                on_grasp(g)

    def _feed_one(self, ch, data):
        """Reads one message; returns it if it is a grasp result."""
        if ch == msg.STATS:
            self.stats = msg.cycle_stats_t.decode(data)
        elif ch == msg.TRUTH:
            self.truth = msg.cell_truth_t.decode(data)
        elif ch == msg.GRASP:
            g = msg.grasp_result_t.decode(data)
            self.grasps.append(g)
            return g
        elif ch in msg.CAMERA and len(self.frames) < self.overlays:
            im = msg.decode_frame(data)
            if im.kind == msg.image_t.KIND_BIN:
                self.frames[(im.bin, im.image_index)] = im
        elif ch in msg.VISION:
            lst = msg.holdsite_list_t.decode(data)
            self.last_lists[msg.VISION.index(ch)] = lst
            if (lst.bin, lst.image_index) in self.frames:
                self.lists[(lst.bin, lst.image_index)] = lst

    def write_overlays(self, out: pathlib.Path) -> list[str]:
        import numpy as np

        from . import overlay, write_image

        names = []
        for (b, idx), im in sorted(self.frames.items()):
            lst = self.lists.get((b, idx))
            if lst is None:
                continue
            img = msg.frame_pixels(im)
            if img.dtype == np.uint16:
                # Depth drawn as height, the nearest bright, the dropouts black: what the PJ filter read.
                h = _core.depth_to_height(img)[0].astype(float)
                lo, hi = (np.percentile(h, 1), h.max()) if h.size else (0.0, 1.0)
                img = np.clip((h - lo) * 255.0 / max(hi - lo, 1.0), 0, 255).astype(np.uint8)
                img[msg.frame_pixels(im) == 0] = 0
            sites = [_core.make_holdsite(round(h.x_px), round(h.y_px), math.degrees(h.angle_rad), h.magnitude, h.rank)
                     for h in lst.holdsites]
            name = f"overlay_{'AB'[b]}_{idx:03d}.png"
            write_image(str(out / name), overlay(img, sites))
            names.append(name)
        return names


def pick_line(g) -> str:
    return (f"t={g.utime * 1e-6:8.2f} s  bin {'AB'[g.bin]}  image {g.image_index:3d}  attempt {g.attempt}  "
            f"{msg.outcome_words(g.outcome):12s} at ({g.x_px:5.1f}, {g.y_px:5.1f}) px, {math.degrees(g.angle_rad):6.1f} deg"
            + (f"  [{g.num_parts} parts]" if g.num_parts > 1 else "") + tool_words(g))


def tool_words(g) -> str:
    """With both tools: "  with vacuum (rates pj 0.40, vacuum 0.50; changed in 2.9 s)"; "" otherwise."""
    if not g.num_tools:
        return ""
    rates = ", ".join(f"{t} {r:.2f}" for t, r in zip(g.tools, g.rates))
    return f"  with {g.tool} (rates {rates}" + (f"; changed in {g.change_seconds:.1f} s)" if g.change_seconds > 0 else ")")


class _Log:
    """Every message taken from the bus, in LCM's own log format; a no-op without --log."""

    def __init__(self, path):
        self.log = None
        if path:
            import lcm

            self.log = lcm.EventLog(str(path), "w", overwrite=True)

    def take(self, bus, utime):
        msgs = bus.take()
        if self.log is not None:
            for ch, data in msgs:
                self.log.write_event(int(utime()), ch, data)
        return msgs

    def close(self):
        if self.log is not None:
            self.log.close()


def parts_out(truth) -> int:
    """Parts that have left the bins, by the cell's census: in neither bin nor the hand. Not the
    parts at the receiving sites, a count that falls when a delivered part bounces off its site
    (the bar went 35/40 -> 34/40 on it), nor the successful grasps, which miss the parts knocked
    out of a bin; a part dropped from the hand back into its bin was never out."""
    return int(truth.parts_total - truth.in_bin[0] - truth.in_bin[1] - truth.in_hand)


def run_in_process(args, parts, config, col, progress) -> None:
    """The session in this process: a harness.Session, whose every message ``col`` reads too."""
    from .harness import Session

    def on_message(ch, data):
        col.feed([(ch, data)], on_grasp=lambda g: progress.line(pick_line(g)))
        if ch == msg.TRUTH and col.truth is not None:
            progress.advance_to(parts_out(col.truth))

    nodes = [node_from_spec(args.node, clock=args.node_clock)] if args.node else []
    s = Session(seed=args.seed, parts=parts, config=config, config_source=args.config or "config",
                cell_params={**mark_params(args.mark), **camera_params(config)}, frame_faults=args.frame_faults, log=args.log,
                keep_images=1, on_message=on_message, nodes=nodes)
    col.nodes = nodes
    said = 0

    def each_cycle(session):
        nonlocal said
        notices = session.controller.notices
        for line in notices[said:]:  # faults the controller survived (holdsited logs the same lines)
            progress.line(f"holdsite run: warning: {line}", always=True)
        said = len(notices)
        check_timeout(session)

    def check_timeout(session):
        if session.wall_seconds > args.timeout:
            raise TimeoutError(f"--timeout {args.timeout} s of wall time passed")

    if s.calibration is not None:  # the record of the models this session picked with
        from .calibration import write_atomically

        write_atomically(pathlib.Path(args.out) / "calibration.txt", s.calibration)
    s.run(each_cycle, poll=check_timeout)
    each_cycle(s)  # the last cycle's notices
    if s.controller.error:
        raise RuntimeError(f"controller: {s.controller.error}")


MAX_RESTARTS = 5  # per daemon, per session


def _died(p) -> bool:
    """Killed by a signal it did not handle (SIGKILL, a crash): what the supervisor restarts. A
    daemon that exits by itself (even with an error) or on SIGINT/SIGTERM (exit 3) meant to."""
    return p.returncode is not None and p.returncode < 0


def _signal_name(rc: int) -> str:
    try:
        return signal.Signals(-rc).name
    except ValueError:
        return f"signal {-rc}"


NODE_START_S = 60.0  # wall s for the node process to import the user's module and listen


def start_node(args, url: str, out: pathlib.Path):
    """``holdsite vision-node`` for --node on ``url``, once it listens (its ready file): the cell's
    first frames would otherwise go by before it hears them, each skipped after the budget."""
    flag = out / "vision-node.ready"
    flag.unlink(missing_ok=True)
    cmd = [sys.executable, "-m", "holdsite", "vision-node", args.node, "--lcm-url", url, "--clock", args.node_clock, "--quiet",
           "--ready-file", str(flag)]
    # Like the daemons, killed with us however we die (HOLDSITE_PARENT_PID), not left as an orphan.
    p = subprocess.Popen(cmd, restore_signals=False, env=supervised_env())
    end = time.monotonic() + NODE_START_S
    while time.monotonic() < end and p.poll() is None and not flag.exists():
        time.sleep(0.02)
    if not flag.exists():
        if p.poll() is None:
            p.kill()
        p.wait()
        raise RuntimeError(f"the vision node {args.node} did not start within {NODE_START_S:.0f} s "
                           f"(exit code {p.returncode}; its error is above)")
    flag.unlink()
    return p


def run_processes(args, parts, config_path, col, progress, restarts: dict | None = None) -> None:
    """Both daemons over UDP, supervised: a holdsited that dies is started again with --resume
    from its checkpoint (in the results folder), a holdsite-sim with --resume from its checkpoint
    and the journal since, each up to MAX_RESTARTS times; ``restarts`` counts them by name."""
    url = args.lcm_url or "udpm://239.255.76.67:7667?ttl=0"
    restarts = {} if restarts is None else restarts
    restarts.update({"holdsited": 0, "holdsite-sim": 0})
    out = pathlib.Path(args.out)
    checkpoint, journal, cell_checkpoint = out / "holdsited.checkpoint", out / "cell.journal", out / "cell.checkpoint"
    for f in (checkpoint, journal, cell_checkpoint):
        f.unlink(missing_ok=True)  # a previous session's must not be resumed into this one
    bus = _core.Bus(url, ".*" if args.log else msg.pattern(msg.STATS, msg.TRUTH, msg.GRASP, *msg.CAMERA, *msg.VISION, msg.HEARTBEAT))
    log = _Log(args.log)
    wall_us = lambda: time.time() * 1e6  # noqa: E731 - the stock lcm-logger stamps wall time too
    parts_arg = ",".join(f"{k}:{v}" for k, v in parts.items())
    daemon = [exe("holdsited"), "--lcm-url", url, "--checkpoint", str(checkpoint)] + (["--config", config_path] if config_path else [])
    if vision_source(args):
        daemon += ["--vision", vision_source(args)]  # also in the config; the daemon's option says it on its command line
    # The sim is told the hand the controller's config names, so the two agree by construction.
    hand = _core.hand_of(pathlib.Path(config_path).read_text(), config_path) if config_path else "pj"
    # The sim checkpoints after every GRANT, so its journal holds one round of inputs and a resume
    # replays that much, whatever the length of the session.
    sim = [exe("holdsite-sim"), "--lcm-url", url, "--seed", str(args.seed), "--parts", parts_arg, "--hand", hand, "--journal", str(journal),
           "--checkpoint", str(cell_checkpoint)]
    sim += (["--mark", args.mark] if args.mark else []) + (["--frame-faults", args.frame_faults] if args.frame_faults else [])
    text = pathlib.Path(config_path).read_text() if config_path else ""
    sim += ["--camera", camera_of(text)]
    cams = camera_params(text)  # the configuration's field and image size, so the two agree by construction
    sim += (["--field", repr(cams["camera.field"])] if "camera.field" in cams else []) + (
        ["--size", str(cams["camera.size"])] if "camera.size" in cams else [])
    echo = lambda g: progress.line(pick_line(g))  # noqa: E731
    # They log to our stderr. With SIGPIPE ignored, as it is here, a reader of it that goes away
    # (`2>&1 | head`) makes their writes fail instead of killing them mid-session: this process
    # then stops on its own broken pipe and stops them as on Ctrl-C (holdsited stops the arm).
    # Killed with us, however we die (a SIGKILL, a test's timeout): not left running as orphans.
    env = supervised_env()
    node = start_node(args, url, out) if args.node else None
    procs = [subprocess.Popen(daemon, restore_signals=False, env=env), subprocess.Popen(sim, restore_signals=False, env=env)]
    if node is not None:
        # The node is the user's: if it dies the controller skips its frames and ends the session
        # saying so; it is not restarted.
        procs.append(node)
    t0 = time.monotonic()
    try:
        while True:
            bus.handle(100)
            col.feed(log.take(bus, wall_us), on_grasp=echo)
            if col.truth is not None:
                progress.advance_to(parts_out(col.truth))
            if col.stats is not None and col.stats.finished:
                break
            for i, (name, resume) in enumerate((("holdsited", ["--resume", str(checkpoint)]), ("holdsite-sim", ["--resume"]))):
                p = procs[i]
                if p.poll() is None or not _died(p) or restarts[name] >= MAX_RESTARTS:
                    continue
                if name == "holdsited" and not checkpoint.exists():
                    raise RuntimeError(f"holdsited died ({_signal_name(p.returncode)}) before its first checkpoint "
                                       "(calibration): nothing to resume from")
                restarts[name] += 1
                print(f"holdsite run: {name} died ({_signal_name(p.returncode)}); restarting it with --resume "
                      f"(restart {restarts[name]} of {MAX_RESTARTS})", file=sys.stderr, flush=True)
                procs[i] = subprocess.Popen((daemon if i == 0 else sim) + resume, restore_signals=False, env=env)
            exited = [p for p in procs[:2] if p.poll() is not None and p.returncode != 0]
            if exited:
                # A daemon that stops the session (e.g. at the simulated-time cap) publishes its last
                # statistics and then exits: read what is still in flight before calling it a crash,
                # or the outcome would depend on which of the two the OS delivers first.
                end = time.monotonic() + 0.5
                while time.monotonic() < end and not (col.stats is not None and (col.stats.finished or col.stats.failure)):
                    bus.handle(50)
                    col.feed(log.take(bus, wall_us), on_grasp=echo)
                if col.stats is not None and (col.stats.finished or col.stats.failure):
                    break
                p = exited[0]
                name = os.path.basename(p.args[0])
                if _died(p):
                    raise RuntimeError(f"{name} was killed by {_signal_name(p.returncode)} after {restarts.get(name, 0)} restarts "
                                       f"(at most {MAX_RESTARTS})")
                raise RuntimeError(f"{name} exited with code {p.returncode}")
            if time.monotonic() - t0 > args.timeout:
                raise TimeoutError(f"--timeout {args.timeout} s of wall time passed")
        # Let the last TRUTH arrive.
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            bus.handle(50)
            col.feed(log.take(bus, wall_us), on_grasp=echo)
    finally:
        # The daemon first: on SIGINT it stops the arm through the cell and publishes its last
        # statistics, which go into the log before it is closed; then the cell.
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
            end = time.monotonic() + 10
            while p.poll() is None and time.monotonic() < end:
                try:
                    bus.handle(50)
                    col.feed(log.take(bus, wall_us), on_grasp=echo)
                except KeyboardInterrupt:  # a second signal: stop waiting
                    break
            if p.poll() is None:
                p.kill()
                p.wait()
        # What they sent last (the daemon's final statistics, the STOP) may still be in the socket
        # when they have exited: read until the bus is quiet, so the log ends with it.
        end = time.monotonic() + 1.0
        try:
            while time.monotonic() < end and bus.handle(100) > 0:
                col.feed(log.take(bus, wall_us), on_grasp=echo)
            col.feed(log.take(bus, wall_us), on_grasp=echo)
        except KeyboardInterrupt:
            pass
        log.close()


def external_summary(args, col) -> dict:
    """The external node's figures: per frame, the time charged (its function's, measured by the
    node) and, in one process, the node's own time around the function (decoding the frame,
    checking and encoding the answer)."""
    out = {"node": args.node, "clock": args.node_clock}
    for n in col.nodes:
        per = 1 / n.frames if n.frames else 0.0
        out.update(frames=n.frames, failures=n.failures, compute_seconds_per_frame=n.compute_seconds * per,
                   overhead_seconds_per_frame=n.overhead_seconds * per)
    return out


def run(args) -> int:
    parts = parse_parts(args.parts)
    if args.node:
        from .node import load_function

        load_function(args.node)  # a bad MODULE:FUNCTION is a usage error here, before any process starts
    vision_source(args)
    try:
        from .sim import PART_TYPES
    except ImportError:  # pragma: no cover
        raise RuntimeError("holdsite run needs the simulated cell (built with ODE)") from None
    for name in parts:
        if name not in PART_TYPES:
            raise ValueError(f"--parts: unknown part type {name!r}; expected one of {', '.join(PART_TYPES)}")
    if args.mark:
        parse_mark(args.mark)
    if args.frame_faults:
        check_frame_faults(args.frame_faults)
    config = config_with_cpu(args)
    if args.processes and _core.hand_of(config, args.config or "config") == "both":
        # The supervised processes checkpoint, and neither side's checkpoint holds the tool changer.
        raise ValueError("--hand both with --processes: a session with the tool changer is not checkpointed, and --processes "
                         "supervises checkpointed processes; run it in-process (without --processes)")
    # SIGTERM ends the session as Ctrl-C does: the daemon stops the arm, the log is closed, exit 130.
    def _term(signum, frame):
        raise KeyboardInterrupt

    import threading

    main_thread = threading.current_thread() is threading.main_thread()
    old_term = signal.signal(signal.SIGTERM, _term) if main_thread else None
    try:
        return _run(args, parts, config)
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, old_term)


def _processes_calibration(args, config: str, out: pathlib.Path) -> str:
    """holdsite-sim loads its bins at start: the calibration is made here first, on an empty cell
    of the same seed (the same cameras), and holdsited loads it; a configured file is checked
    against the cameras instead (ValueError naming it)."""
    from .calibration import calibrate, check_for_cell
    from .harness import config_text
    from .sim import Cell

    path = _core.calibration_file_of(config, args.config or "config")
    if path:
        check_for_cell(path, Cell(seed=args.seed, parts=None,
                                  params={**camera_params(config), "hand": _core.hand_of(config, args.config or "config")}))
        return config
    made = (out / "calibration.txt").resolve()
    calibrate(args.seed, config=config, config_source=args.config or "config", out=made, cell_params=camera_params(config))
    return config_text(config, extra={"calibration": {"file": str(made)}})


def _run(args, parts, config) -> int:
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    col = Collector(args.overlays)
    # stdout is the summary's alone; the bar (a terminal only) and the pick lines go to stderr.
    progress = Progress(2 * sum(parts.values()), unit="part", desc="out of the bins", quiet=args.quiet)
    t0 = time.monotonic()
    restarts: dict = {}
    try:
        if args.processes:
            config = _processes_calibration(args, config, out)
            # holdsited is told the part types loaded, as Session tells the in-process controller.
            config = tell_parts(config, parts)
            cfg_path = None
            if config:
                cfg_path = str(out / "cell.toml")
                pathlib.Path(cfg_path).write_text(config)
            run_processes(args, parts, cfg_path, col, progress, restarts)
        else:
            run_in_process(args, parts, config, col, progress)
    finally:
        progress.close()
    if col.stats is None:
        print("holdsite run: no statistics were received", file=sys.stderr)
        return EXIT_INCOMPLETE
    # From the messages alone in either mode (the sim's own census is not at hand in --processes),
    # so that a seed gives the same summary both ways.
    tools = tool_summary(col.grasps)
    summary = summarize(col.stats, col.truth, seed=args.seed, parts=parts, mode="processes" if args.processes else "in-process",
                        wall_seconds=time.monotonic() - t0, last_lists=col.last_lists, both_tools=tools is not None,
                        jaws_fit=_core.jaws_hold_any(tell_parts(config, parts)))
    if tools is not None:
        summary["tools"] = tools  # as the harness's summary has it (holdsite campaign)
    if args.processes:
        summary["restarts"] = restarts  # daemons the supervisor started again (--resume)
    if vision_source(args) == "external":
        summary["external"] = external_summary(args, col)
    if camera_of(config) != "intensity":
        summary["camera"] = camera_of(config)  # (an intensity session's summary is as it always was)
    summary["overlays"] = col.write_overlays(out)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(table(summary))
    # The verdict (holdsite.summary): exit 0 only when the bins are emptied by the sim's own
    # census; a controller that declared them empty with parts still in them has not done the job.
    if summary["verdict"] == "stopped early":
        print(f"the session stopped early: {summary['failure']}")
    elif summary["verdict"] != "emptied":
        print(summary["verdict_reason"])
    print(f"results in {out}/ (summary.json, {len(summary['overlays'])} overlays)")
    return EXIT_OK if summary["verdict"] == "emptied" else EXIT_INCOMPLETE
