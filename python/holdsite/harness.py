"""The Python harness: a simulated cell and the controller in one process, over one message bus.

    >>> from holdsite.harness import Session
    >>> s = Session(seed=1, parts={"connecting_rod": 20})
    >>> s.run_cycle()              # until the next image cycle is decided (HOLDSITE_STATS)
    >>> s.step()                   # one message
    >>> s.now, s.stats(), s.trace()[:5], s.grasps[-1]

The controller (C++: executive, vision task, dual-bin cycle) and the cell (C++: ODE) talk only
through LCM messages on ``bus`` (memq:// by default), exactly as the two processes do over UDP;
the harness reads every message (``messages`` keeps the decoded ones of the channels in
``record``) and the simulated clock, so that tests can assert timing budgets.
"""

from __future__ import annotations

import pathlib
import re
import time
from collections.abc import Mapping

from . import _core, msg
from .summary import summarize, tool_summary

DEFAULT_PARTS = {"connecting_rod": 20}


def config_text(config: str | None = None, *, cpu: str | None = None, ns_per_op: float | None = None,
                extra: Mapping[str, Mapping[str, object]] | None = None) -> str:
    """The controller's TOML text: ``config`` (file contents) plus overrides appended as tables."""
    parts = [config or ""]
    tables: dict[str, dict[str, object]] = {}
    if cpu is not None:
        tables.setdefault("cpu", {})["model"] = cpu
    if ns_per_op is not None:
        tables.setdefault("cpu", {})["ns_per_op"] = float(ns_per_op)
    for t, kv in (extra or {}).items():
        tables.setdefault(t, {}).update(kv)

    def fmt(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return '"' + v + '"'
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(str(float(x)) for x in v) + "]"
        return repr(v)

    for t, kv in tables.items():
        parts.append(f"[{t}]\n" + "\n".join(f"{k} = {fmt(v)}" for k, v in kv.items()))
    text = "\n".join(parts)
    # TOML forbids a table twice; our parser accepts it and later keys win, as overrides should.
    return text


def prepare_cell(seed: int, parts: Mapping, *, config: str = "", config_source: str = "config",
                 cell_params: Mapping | None = None, one_bin: bool = False):
    """A cell loaded with ``parts`` (both bins, or bin A only with ``one_bin``) and the calibration
    its controller is to use: the ``[calibration] file`` of ``config`` (checked against the cell's
    cameras: ValueError naming the file and what differs), else one made here on the empty cell,
    the hand holding the target, before the parts drop. Returns (cell, calibration text, source)."""
    from .calibration import calibrate, check_for_cell
    from .sim import Cell

    cell_params = {**camera_params(config), **(cell_params or {})}  # the configuration's cameras
    # The cell gets the controller's hand unless told another (which the controller then refuses).
    cell_params.setdefault("hand", _core.hand_of(config, config_source))
    cell = Cell(seed=seed, parts=None, params=cell_params)
    path = _core.calibration_file_of(config, config_source)
    if path:
        check_for_cell(path, cell)
        text, source = pathlib.Path(path).read_text(), path
    else:
        text, source = calibrate(seed, config=config, config_source=config_source, cell=cell)["text"], "calibration before the drop"
        # The session's world starts afresh, the robot at HOME, as it does when the same file is
        # loaded (holdsite calibrate, then [calibration] file; holdsite-sim in --processes): a seed
        # gives the same session either way. Same seed, same cameras.
        cell = Cell(seed=seed, parts=None, params=cell_params)
    for b in ("A",) if one_bin else ("A", "B"):
        if parts:
            cell.load(b, parts)
    return cell, text, source


def written_value(config: str, table: str, key: str) -> str | None:
    """The last value the TOML text itself writes for ``[table] key`` (as written, quotes
    stripped), or None: whether the user set it. What the key resolves to after the defaults and
    the hand's values is holdsite.config.config_value."""
    found, current = None, ""
    for line in (config or "").splitlines():
        line = line.split("#", 1)[0].strip()
        if line.startswith("["):
            current = line.strip("[] ")
        elif current == table:
            m = re.match(rf"{re.escape(key)}\s*=\s*(.*)$", line)
            if m:
                found = m.group(1).strip().strip("\"'")
    return found


def sets_rescore_parts(config: str) -> bool:
    """Whether the TOML text sets ``[rescore] parts`` itself."""
    return written_value(config, "rescore", "parts") is not None


CAMERA_KINDS = ("intensity", "depth")


def camera_of(config: str) -> str:
    """The configuration's ``[camera] kind`` (default intensity)."""
    return written_value(config, "camera", "kind") or "intensity"


def with_camera(config: str, camera: str | None, *, source: str = "config") -> str:
    """The configuration for a session whose cameras are ``camera`` (None: the configuration's
    own): ``[camera] kind`` appended (the designed rescoring, the default, is designed for the
    kind; a filter file, designed for intensity, is refused on depth by the controller, saying
    so). ValueError if the configuration says another kind."""
    own = written_value(config, "camera", "kind")
    if camera is not None and camera not in CAMERA_KINDS:
        raise ValueError(f"--camera must be one of {', '.join(CAMERA_KINDS)}, got {camera!r}")
    if camera is not None and own is not None and own != camera:
        raise ValueError(f"--camera {camera}, but {source} sets [camera] kind = \"{own}\": the cell's cameras and the "
                         "controller's must be the same kind")
    kind = camera or own or "intensity"
    text = config or ""
    if camera is not None and own is None:
        text += f'\n[camera]\nkind = "{kind}"\n'
    return text


def camera_params(config: str) -> dict:
    """The cell parameters that give the cell the configuration's cameras: its ``[camera] kind``
    and ``field`` and its ``[session] image_width`` and ``image_height`` (the cell's cameras are
    square: ValueError if the two differ), each only when the configuration sets it."""
    kind = camera_of(config)
    out = {"camera.kind": kind} if kind != "intensity" else {}
    def number(table, key, kind, what):
        v = written_value(config, table, key)
        try:
            return None if v is None else kind(v)
        except ValueError:
            raise ValueError(f"[{table}] {key} = {v!r}: expected {what}") from None
    field = number("camera", "field", float, "the side of the cameras' field in metres")
    if field is not None:
        out["camera.field"] = field
    w = number("session", "image_width", int, "a whole number of pixels")
    h = number("session", "image_height", int, "a whole number of pixels")
    if w is not None or h is not None:
        if w is None or h is None or w != h:
            raise ValueError(f"[session] image_width {w} and image_height {h}: the cell's cameras are square; "
                             "set both to the same number of pixels")
        out["camera.size"] = int(w)
    return out


def tell_parts(config: str, parts: Mapping[str, int]) -> str:
    """The configuration with ``[rescore] parts`` naming the part types loaded, as an operator
    tells the controller what the bins hold (its designed rescoring filters are made for them),
    unless the configuration names them itself. Appended, so error line numbers stay the user's."""
    names = [p for p, n in parts.items() if n > 0]
    if not names or sets_rescore_parts(config):
        return config
    return (config or "") + f'\n[rescore]\nparts = "{",".join(names)}"\n'


class Session:
    """A cell and a controller on one bus. ``cell`` is a holdsite.sim.Cell (loaded here unless given).

    Hooks for a front end (``holdsite run``): ``log`` writes every message to an LCM log file;
    ``on_message(channel, data)`` sees every message as it is taken off the bus; ``run(progress)``
    calls ``progress(session)`` after every image cycle. ``frame_faults`` spoils bin frames as
    ``holdsite-sim --frame-faults`` does; ``config_source`` names the configuration in errors.

    Calibration: a cell made here is calibrated empty, before its parts drop (prepare_cell), unless
    the configuration names a ``[calibration] file``; ``calibration`` (a calibration file's text)
    gives the controller its models instead; with neither, a given ``cell`` is calibrated by the
    controller at start-up, the hand holding the target over whatever lies in the bins."""

    def __init__(self, seed: int = 0, parts: Mapping[str, int] | None = None, *, config: str = "",
                 lcm_url: str = "memq://", cell=None, record: str = msg.pattern(msg.GRASP, msg.STATS, *msg.VISION, msg.TRUTH),
                 cell_params: Mapping | None = None, keep_images: int = 4, log: str | None = None,
                 config_source: str = "config", frame_faults: str | None = None, on_message=None,
                 calibration: str | None = None, nodes=()):

        self._t0 = time.monotonic()
        self.seed = int(seed)
        self.parts = dict(DEFAULT_PARTS if parts is None else parts)
        self.bus = _core.Bus(lcm_url, ".*")
        self._record = re.compile(record)
        source = "calibration"
        if cell is None:
            cell, made, source = prepare_cell(self.seed, self.parts, config=config, config_source=config_source,
                                              cell_params=cell_params)
            calibration = calibration if calibration is not None else made
        self.cell = cell
        self.server = self.cell.serve(self.bus)
        if frame_faults:
            self.server.set_frame_faults(frame_faults)
        self.controller = _core.Controller(self.bus, tell_parts(config, self.parts), config_source)
        # With both tools, whether the jaws' sites are tried at all (the summary's reason for a bin given up).
        self.jaws_fit = _core.jaws_hold_any(tell_parts(config, self.parts))
        self.nodes = list(nodes)
        if self.nodes and self.controller.external_stats() is None:
            raise ValueError(f"{config_source}: vision nodes were given but [vision] source is \"internal\": "
                             "set source = \"external\" (holdsite run --vision external) or give no nodes")
        self.calibration = calibration  # the calibration file's text the controller uses, if given here
        if calibration is not None:
            self.controller.use_calibration(calibration, source)
        self.messages: list[tuple[str, object]] = []
        self.grasps: list = []
        self.stats_msgs: list = []
        self.last_stats = None  # the latest HOLDSITE_STATS, whatever ``record`` keeps
        self.last_lists = [None, None]  # each bin's latest holdsite_list_t, whatever ``record`` keeps
        self.truth = None
        self.images: dict[str, list] = {"A": [], "B": []}
        self.vision: dict[str, list] = {"A": [], "B": []}
        self.keep_images = keep_images
        self.delivered = 0
        self._on_message = on_message
        # Every message, in LCM's own log format (lcm-logplayer plays it; holdsite replay reads it),
        # stamped with simulated time so a replay's clock is the session's.
        self.log = None
        if log is not None:
            import lcm

            self.log = lcm.EventLog(str(log), "w", overwrite=True)
        self.server.start()

    # --- stepping ---------------------------------------------------------------------------
    def _collect(self) -> int:
        """Reads what the bus delivered; the nodes' answers are published. Returns their number."""
        replies = 0
        for ch, data in self.bus.take():
            for node in self.nodes:
                for out, reply in node.handle(ch, data):
                    self.bus.publish(out, reply)
                    replies += 1
            if self.log is not None:
                self.log.write_event(self.server.utime, ch, data)
            if self._on_message is not None:
                self._on_message(ch, data)
            if ch in msg.CAMERA:
                im = msg.decode_frame(data)
                if im.kind == msg.image_t.KIND_BIN:
                    lst = self.images["AB"[msg.CAMERA.index(ch)]]
                    lst.append(im)
                    del lst[:-self.keep_images]
                continue
            latest = None
            if ch == msg.STATS:
                latest = self.last_stats = msg.cycle_stats_t.decode(data)
            elif ch in msg.VISION:
                latest = self.last_lists[msg.VISION.index(ch)] = msg.holdsite_list_t.decode(data)
            if not self._record.fullmatch(ch):
                continue
            m = latest if latest is not None else msg.decode(ch, data)
            if ch == msg.GRASP:
                self.grasps.append(m)
            elif ch == msg.STATS:
                self.stats_msgs.append(m)
            elif ch == msg.TRUTH:
                self.truth = m
                continue  # one per TICK: keep the latest only
            elif ch in msg.VISION:
                self.vision["AB"[msg.VISION.index(ch)]].append(m)
            self.messages.append((ch, m))
        return replies

    @property
    def finished(self) -> bool:
        return self.controller.finished or self.server.done

    def step(self, messages: int = 1) -> int:
        """Delivers up to `messages` messages (one event each); returns how many were delivered."""
        n = self.bus.handle_until(r"(?!)", messages, 0)
        self._collect()
        return n

    def run_until(self, channel: str, max_messages: int = 10_000_000) -> int:
        n = self.bus.handle_until(channel, max_messages, 0)
        self._collect()
        return n

    # Messages delivered per call into C++: between two batches Python runs again, so a signal
    # (Ctrl-C, SIGTERM), a wall-clock limit (``poll``) and the collected messages' memory are
    # dealt with however long a cycle takes on the simulated clock (a slow CPU model).
    BATCH = 2000
    EXTERNAL_POLL_S = 0.001  # wall s between looks at an external answer's budget while the bus is idle

    def run_cycle(self, poll=None) -> bool:
        """Runs until the controller publishes its next statistics (one image cycle). False when over.
        ``poll(session)`` is called after every batch of messages; it may raise to stop the session."""
        if self.finished:
            return False
        before = self.last_stats
        while True:
            n = self.bus.handle_until(msg.STATS, self.BATCH, 0)
            replies = self._collect()
            if self.finished or self.last_stats is not before:
                break
            if n == self.BATCH or replies:
                if poll is not None:
                    poll(self)
                continue
            if self.controller.awaiting_external:
                # The cell's clock is held for an external node's answer that is not on the bus
                # yet: the controller skips the frame when its budget has passed.
                time.sleep(self.EXTERNAL_POLL_S)
                self.controller.poll_external()
                if poll is not None:
                    poll(self)
                continue
            if n == 0:
                raise RuntimeError("the session stalled: no message is queued (controller error: "
                                   f"{self.controller.error or 'none'}; cell refusal: {self.server.last_refusal or 'none'})")
            break  # the queue ran dry: the next call says stalled
        return not self.finished

    def run(self, progress=None, poll=None) -> dict:
        """The session to its end; ``progress(session)`` after every image cycle, ``poll(session)``
        after every batch of messages (a wall-clock limit)."""
        try:
            while self.run_cycle(poll):
                if progress is not None:
                    progress(self)
            self.bus.drain()
            self._collect()
        finally:
            self.close_log()  # also on Ctrl-C or an error: what was logged stays readable
        return self.summary()

    def close_log(self) -> None:
        if self.log is not None:
            self.log.close()
            self.log = None

    # --- reading ----------------------------------------------------------------------------
    @property
    def now(self) -> float:
        """Simulated time, s (the cell's clock: it is the master)."""
        return self.server.utime * 1e-6

    @property
    def wall_seconds(self) -> float:
        """Wall-clock seconds since the session was made (the bins' drop and settling included)."""
        return time.monotonic() - self._t0

    def stats(self) -> dict:
        return self.controller.stats()

    def trace(self, start: int = 0) -> list[tuple[int, str, str, int, int]]:
        return self.controller.trace(start)

    def summary(self) -> dict:
        """summary.json (holdsite.summary) from the last statistics and census, with the parts
        still in a bin and why (``leftovers``)."""
        stats = self.last_stats if self.last_stats is not None else msg.cycle_stats_t()  # none yet: all zero
        tools = tool_summary(self.grasps)
        out = summarize(stats, self.truth, seed=self.seed, parts=self.parts, mode="in-process",
                        wall_seconds=self.wall_seconds, last_lists=self.last_lists, both_tools=tools is not None,
                        jaws_fit=self.jaws_fit)
        out["leftovers"] = leftovers(self.cell)
        if tools is not None:
            out["tools"] = tools
        return out


WALL_FOOT_M = 0.03  # a centre this close inside the floor's edge: the part lies against the wall


def leftovers(cell) -> list[dict]:
    """Every part still in a bin, where it lies and whether a camera sees it: a part whose shaft
    (a rod's) or body centre lies beyond the floor's edge rests on a sloped wall, in view when the
    camera's field (``camera.field``: by default the floor alone) reaches it. Ground truth from
    the sim, for the summary only."""
    half = cell.bin_floor_size / 2
    field = cell.camera_field / 2 - cell.bin_floor_size / 2  # m beyond the floor's edge the view reaches
    out = []
    for q in cell.parts():
        if q["location"] not in ("bin_A", "bin_B"):
            continue
        b = q["location"][-1]
        cx, cy, _ = cell.bin_floor_centre(b)
        fx, fy, fz = q["feature_centre"]
        off = max(abs(fx - cx), abs(fy - cy)) - half  # m beyond the floor's edge (< 0: over the floor)
        in_view = off <= field
        why = ("on a wall, out of the camera's view" if not in_view
               else "on a wall, in view" if off > 0
               else "at the foot of a wall (in view; the jaws would meet the wall)" if off > -WALL_FOOT_M
               else "in view, in the open")
        out.append({"id": q["id"], "bin": b, "type": q["type"], "beyond_floor_m": round(off, 4), "in_view": in_view,
                    "why": why})
    return out


def _steady_interval(trace):
    """(first attempt, last success before the first empty bin, successes in between), µs."""
    first = next((e[0] for e in trace if e[2] == "attempt"), None)
    if first is None:
        return None, None, []
    empty = next((e[0] for e in trace if e[2] == "bin_empty"), None)
    end = empty if empty is not None else max(e[0] for e in trace)
    pieces = [e for e in trace if e[2] == "grasp_result" and e[4] == 0 and first <= e[0] <= end]
    # The interval ends at the last success before the first bin ran empty.
    if pieces:
        end = pieces[-1][0]
    return first, end, pieces


def steady_cycle(trace) -> dict:
    """Time per piece while both bins are going (from the first attempt to the first empty bin):
    the paper's dual-bin cycle, without the start-up analysis and the one-bin tail, where the
    arm must wait for each analysis of the last bin. ``trace``: Controller.trace()."""
    first, end, pieces = _steady_interval(trace)
    if first is None:
        return {"seconds_per_piece": None, "pieces": 0, "seconds": 0.0}
    seconds = (end - first) * 1e-6
    return {"seconds_per_piece": seconds / len(pieces) if pieces else None, "pieces": len(pieces), "seconds": seconds}


def vision_waits(trace) -> dict:
    """What the vision cost the arm in the dual-bin cycle (steady_cycle's interval), from the
    trace: ``dispatch_seconds``, the arm's waits to be dispatched after it became ready (a
    vision slice or quantum in progress: the ArmDispatch values), and ``overrun_seconds``, its
    waits for an analysis that was not ready when it came to the bin (overrun to VisionDone).
    Both are zero when the vision is free, so ``share`` (their sum over the interval) is the
    vision's cost to this run's cycle, paired: the same picks, with and without the waits —
    unlike two runs' times per piece, which also differ by the picks each run happened to make
    (another timing, another physics)."""
    first, end, pieces = _steady_interval(trace)
    if first is None or end <= first:
        return {"dispatch_seconds": 0.0, "overrun_seconds": 0.0, "seconds": 0.0, "pieces": 0, "attempts": 0,
                "share": None, "seconds_per_piece": None}
    dispatch = sum(e[4] for e in trace if e[2] == "arm_dispatch" and first < e[0] <= end)
    overrun = 0
    for i, e in enumerate(trace):
        if e[2] == "overrun" and first < e[0] <= end:
            done = next((x[0] for x in trace[i:] if x[2] == "vision_done" and x[3] == e[3]), end)
            overrun += max(0, min(done, end) - e[0])
    attempts = sum(1 for e in trace if e[2] == "attempt" and first <= e[0] <= end)
    seconds = (end - first) * 1e-6
    waits = (dispatch + overrun) * 1e-6
    return {"dispatch_seconds": dispatch * 1e-6, "overrun_seconds": overrun * 1e-6, "seconds": seconds,
            "pieces": len(pieces), "attempts": attempts, "share": waits / seconds,
            "seconds_per_piece": waits / len(pieces) if pieces else None}
