"""``holdsite replay LOG``: re-run the vision on a session's logged images and check that it
reproduces the logged holdsites; ``--summary`` prints the session's statistics from the log alone.

The log is LCM's own format (``holdsite run --log``, or the stock ``lcm-logger`` on a running
cell). Replaying follows the controller: each failed grasp (HOLDSITE_GRASP, outcome not SUCCESS)
and each holdsite passed over as outside the bin or out of reach (HOLDSITE_SKIP) is recorded in
that bin's failure memory, and each analysis result (HOLDSITE_VISION_A/B) is
compared with a fresh detection of the logged frame it names, using the memory as it stood.
Pass the session's controller configuration with ``--config`` if it was not the default.
"""

from __future__ import annotations

import json
import math
import os
import struct

import numpy as np

from . import DetectorConfig, FailureMemory, _core, msg
from .config import load_toml, detector_config_from_mapping

LCM_SYNC = bytes.fromhex("eda1da01")  # every event of an LCM log starts with it
TOL_PX = 1e-6
TOL_ANGLE_DEG = 0.01
TOL_MAG = 1e-6


def read_events(path):
    """(utime, channel, data) of every event in an LCM log; a clear error for anything else."""
    import lcm

    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(f"{path}: no such log")
    with open(path, "rb") as f:
        head = f.read(4)
    if head != LCM_SYNC:
        raise ValueError(f"{path}: not an LCM log (it does not start with LCM's event sync word)")
    try:
        log = lcm.EventLog(path, "r")
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: not an LCM log ({exc})") from None
    try:
        for ev in log:
            yield ev.timestamp, ev.channel, ev.data
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: damaged LCM log ({exc})") from None
    finally:
        log.close()


def _configs(config_path):
    """[detector], [memory] and, when the session rescored, ([rescore]) the filter and score.
    The config of the designed filters (made at the scale each VISION message names) is
    ``_designed_settings``'s."""
    if not config_path:
        return DetectorConfig(), dict(radius=6.0, images=3, max_failures=2, capacity=64), None
    from .config import check_config_text, read_config_text

    # The whole file, as holdsited checks it (unknown tables and keys, ranges), before its tables are used.
    check_config_text(read_config_text(config_path), os.fspath(config_path))
    data = load_toml(config_path)
    det = dict(data.get("detector", {}))
    det.pop("method", None)
    mem = dict(radius=6.0, images=3, max_failures=2, capacity=64)
    mem.update({k: v for k, v in data.get("memory", {}).items() if k in mem})
    rs = data.get("rescore", {})
    rescore = None
    if rs.get("filter", "designed") not in ("designed", "none"):
        from . import design

        f = design.load_filter(rs["filter"])
        det["S"] = int(rs.get("candidates", 10))
        if rs.get("pj_sizes"):
            det.update(W=f.W, Lm=f.Lm, Lp=f.Lp)
        score = rs.get("score", "file")
        rescore = (f, f.score if score == "file" else score)
    return detector_config_from_mapping(det, source=os.fspath(config_path)), mem, rescore


def _cup_method(config_path) -> bool | None:
    """Whether the configuration runs the cup's filter; None without one (the log's hand says)."""
    if not config_path:
        return None
    d = load_toml(config_path)
    method = d.get("detector", {}).get("method")
    return method == "cup" if method is not None else d.get("arm", {}).get("hand") == "vacuum"


def _designed_settings(config_path) -> dict:
    """What the designed filters need besides the logged scale: the detector's S while rescoring
    ([rescore] candidates), the score and the hand's opening ([arm] open_width), defaults included."""
    import re

    d = load_toml(config_path) if config_path else {}
    rs, arm = d.get("rescore", {}), d.get("arm", {})
    text = _core.describe_controller_config()

    def default(table, key):
        block = text.split(f"[{table}]", 1)[1]
        return float(re.search(rf"^{key} = ([0-9.eE+-]+)", block, re.M).group(1))

    score = rs.get("score", "file")
    return {"candidates": int(rs.get("candidates", default("rescore", "candidates"))),
            "score": "ncc" if score == "file" else score,
            "opening": float(arm.get("open_width", default("arm", "open_width"))),
            "jaw_clearance": float(rs.get("jaw_clearance", default("rescore", "jaw_clearance"))),
            "section_length": float(rs.get("section_length", default("rescore", "section_length"))),
            "section_drop": float(rs.get("section_drop", default("rescore", "section_drop")))}


class Undecodable(Exception):
    """A message of a holdsite channel that does not decode (cut short, another type, inconsistent)."""


def _decode(channel, data):
    """The channel's message (msg.decode: also one recorded with an earlier definition of its
    type), with every way a damaged message fails (a cut-short one is a struct.error, a foreign
    one a ValueError) as one exception that the callers count."""
    try:
        return msg.decode(channel, data)
    except (ValueError, struct.error, IndexError, OverflowError, MemoryError) as exc:
        raise Undecodable(f"{msg.type_of(channel, data).__name__}: {exc}") from None


def _bin(m):
    """The message's bin, 0 or 1; any other value makes it inconsistent (undecodable)."""
    if m.bin not in (0, 1):
        raise Undecodable(f"{type(m).__name__}: bin {m.bin}")
    return m.bin


def _check(m) -> None:
    """What decoding leaves unchecked: the bin a message names, and an image's pixel count
    (LCM's Python decoder takes a cut-short byte array as it comes)."""
    if isinstance(m, (msg.image_t, msg.grasp_result_t, msg.holdsite_skip_t, msg.holdsite_list_t)):
        _bin(m)
    if isinstance(m, msg.image_t):
        bpp = 2 if m.format == msg.image_t.FORMAT_DEPTH16 else 1
        if not (m.width > 0 and m.height > 0 and len(m.data) == m.size == m.width * m.height * bpp):
            raise Undecodable(f"image_t: {len(m.data)} bytes of {m.size} for {m.width}x{m.height} pixels of {bpp} byte(s)")


def messages(path, counts: dict):
    """(utime, channel, message) of every decodable message on a holdsite channel of the log;
    ``counts["undecodable"]`` counts the others (cut short, another type, inconsistent), which are
    skipped. Other channels' messages are not ours to read and are passed over."""
    counts.setdefault("undecodable", 0)
    for utime, ch, data in read_events(path):
        if ch not in msg.CHANNELS:
            continue
        try:
            m = _decode(ch, data)
            _check(m)
        except Undecodable:
            counts["undecodable"] += 1
            continue
        yield utime, ch, m


def replay(path, config_path=None) -> dict:
    """Compares every logged analysis with a re-run; returns counts and the first mismatches."""
    cfg, memcfg, rescore = _configs(config_path)
    designed = _designed_settings(config_path)
    cfg_designed = DetectorConfig(**{**cfg.to_dict(), "S": designed["candidates"]})
    filters: dict[tuple, list] = {}  # (shape, (part, m_per_px), ...) -> the designed filters
    memories = [FailureMemory(**memcfg), FailureMemory(**memcfg)]
    frames: dict[tuple[int, int], np.ndarray] = {}
    detectors: dict[tuple, _core.Detector] = {}
    depth_scale = [None, None]  # each bin's depth camera's mm per count (its frames say it)
    out = {"analyses": 0, "reproduced": 0, "missing_frame": 0, "mismatches": [], "undecodable": 0}
    # The vacuum cup's sites come from its own filter ([detector] method = "cup", which follows
    # [arm] hand = "vacuum"; without a configuration, the hand the cell names in its statuses).
    cup = _cup_method(config_path)
    for _, ch, m in messages(path, out):
        if (ch == msg.ARM_STATUS and getattr(m, "hand", "").startswith("both/")) or (ch == msg.GRASP and m.num_tools):
            # Two filters with a failure memory each, and the chooser between them: a re-run of
            # one filter with one memory would "mismatch" wherever the other tool was used.
            raise ValueError(f"{os.fspath(path)}: a session with both tools on the tool changer ([arm] hand = \"both\": {ch} "
                             "in the log names them); replay re-runs the vision of one hand only")
        if ch == msg.ARM_STATUS and cup is None:
            cup = getattr(m, "hand", "pj") == "vacuum"
        if ch in msg.EXT_VISION:
            # Its holdsites came from a node this replay does not have: a re-run of the PJ
            # filter would "mismatch" on every frame.
            raise ValueError(f"{os.fspath(path)}: an external vision node answered this session's frames ({ch} in the log, "
                             "[vision] source = \"external\"); replay re-runs the controller's own vision only")
        if ch in msg.CAMERA:
            if m.kind != msg.image_t.KIND_BIN:
                continue
            img = msg.frame_pixels(m)
            if m.format == msg.image_t.FORMAT_DEPTH16:
                # As the controller read it: height counts, the dropouts filled, in the camera's unit.
                img = _core.depth_to_height(img)[0]
                depth_scale[m.bin] = m.depth_mm_per_count
            frames[(m.bin, m.image_index)] = img
            # Keep only the newest frames per bin: a log can hold thousands.
            for key in [k for k in frames if k[0] == m.bin and k[1] < m.image_index - 4]:
                del frames[key]
        elif ch == msg.GRASP:
            if m.outcome != msg.grasp_result_t.SUCCESS:
                if not (math.isfinite(m.x_px) and math.isfinite(m.y_px)):
                    out["undecodable"] += 1
                    continue
                memories[m.bin].record_failure(m.x_px, m.y_px)
        elif ch == msg.SKIP:
            if not (math.isfinite(m.x_px) and math.isfinite(m.y_px)):
                out["undecodable"] += 1
                continue
            memories[m.bin].record_failure(m.x_px, m.y_px)
        elif ch in msg.VISION:
            out["analyses"] += 1
            img = frames.get((m.bin, m.image_index))
            if img is None:
                out["missing_frame"] += 1
                continue
            # A message rescored by designed filters names each one's part and scale: the same are
            # designed again here (the NumPy twin, design.py) from the cell's models.
            named = tuple(zip(getattr(m, "filter_parts", []), getattr(m, "filter_m_per_px", [])))
            by_design = rescore is None and bool(named) and all(mpp > 0 for _, mpp in named)
            try:
                scale = depth_scale[m.bin] if img.dtype == np.uint16 else None
                key = (img.shape, by_design, scale)
                if key not in detectors:
                    c = cfg_designed if by_design else cfg
                    if scale is not None:
                        c = DetectorConfig(**{**c.to_dict(), "depth_mm_per_count": scale})
                    detectors[key] = _core.Detector(c, img.shape, "uint16" if scale is not None else "uint8")
                if cup:
                    got, by_design = _core.propose("cup", img, cfg, memory=memories[m.bin]), False
                else:
                    got = detectors[key].detect(img, memories[m.bin])
                if by_design and (img.shape, img.dtype.str, named) not in filters:
                    from .design import design, model_geometry

                    filters[(img.shape, img.dtype.str, named)] = [
                        design(geometry=model_geometry(part, designed["opening"], mpp, max(img.shape), height=img.dtype == np.uint16))
                        for part, mpp in named]
            except ValueError:  # a frame no detector takes (too small for the window), or a part no model names
                out["undecodable"] += 1
                continue
            if by_design:
                from types import SimpleNamespace

                from .design import rescore as rerank
                from .design import section_half_rows

                # The jaw and section checks on a depth camera's height image, in its counts, the
                # section's rows at the scale of the filters named (a mixed bin's are at one scale each).
                jaw = designed["jaw_clearance"] / scale if scale is not None else 0.0
                fs = filters[(img.shape, img.dtype.str, named)]
                rows = [section_half_rows(designed["section_length"], mpp) if scale is not None else 0 for _, mpp in named]
                got = [SimpleNamespace(**d) for d in rerank(img, got, fs, score=designed["score"], jaw_clearance=jaw,
                                                            section_rows=rows,
                                                            section_drop=designed["section_drop"] / scale if scale else 0.0)]
            elif rescore is not None and not cup:
                from types import SimpleNamespace

                from .design import rescore as rerank

                got = [SimpleNamespace(**d) for d in rerank(img, got, rescore[0], score=rescore[1])]
            diff = _compare(m, got)
            if diff is None:
                out["reproduced"] += 1
            elif len(out["mismatches"]) < 10:
                out["mismatches"].append({"bin": "AB"[m.bin], "image_index": m.image_index, "difference": diff})
            else:
                out["mismatches"].append(None)
    if out["analyses"] == 0:
        raise ValueError(f"{os.fspath(path)}: no HOLDSITE_VISION_A/B messages in the log (is it a holdsite session?)")
    out["mismatch_count"] = len(out["mismatches"])
    out["mismatches"] = [m for m in out["mismatches"] if m is not None]
    return out


def _compare(logged, got) -> str | None:
    if logged.num_holdsites != len(got):
        return f"{logged.num_holdsites} holdsites logged, {len(got)} re-detected"
    for a, b in zip(logged.holdsites, got):
        da = abs((math.degrees(a.angle_rad) - b.angle_deg + 90.0) % 180.0 - 90.0)
        if (abs(a.x_px - b.cx) > TOL_PX or abs(a.y_px - b.cy) > TOL_PX or a.rank != b.rank or da > TOL_ANGLE_DEG
                or abs(a.magnitude - b.magnitude) > TOL_MAG * max(1.0, abs(b.magnitude))):
            return (f"rank {a.rank}: logged ({a.x_px:.1f}, {a.y_px:.1f}) {math.degrees(a.angle_rad):.3f}° M {a.magnitude:.4f}; "
                    f"re-detected ({b.cx:.1f}, {b.cy:.1f}) {b.angle_deg:.3f}° M {b.magnitude:.4f}")
    return None


VERDICTS = ("finished", "stopped early", "interrupted")


def summary(path) -> dict:
    """The session's statistics from the log alone. Every count is the controller's, as of the
    last HOLDSITE_STATS in the log, and the grasp outcomes are the HOLDSITE_GRASP messages logged
    before it, so that the numbers agree however the log was cut; the grasp results logged after
    it (an image cycle the log does not finish) are reported apart. The verdict is the log's own:
    ``finished`` (the final statistics: both bins emptied), ``stopped early`` (the final
    statistics name a failure, a stopped holdsited's included) or ``interrupted`` (no final
    statistics: the log ends before the session did)."""
    last = None
    last_utime = None
    tally: dict[str, int] = {}    # outcomes of every grasp result so far
    at_last: dict[str, int] = {}  # the tally when the last statistics were logged
    images = [0, 0]
    span = [None, None]
    counts = {"undecodable": 0}
    for utime, ch, m in messages(path, counts):
        span[0] = utime if span[0] is None else span[0]
        span[1] = utime
        if ch == msg.STATS:
            last, last_utime, at_last = m, utime, dict(tally)
        elif ch == msg.GRASP:
            name = msg.outcome_words(m.outcome)
            tally[name] = tally.get(name, 0) + 1
        elif ch in msg.CAMERA and m.kind == msg.image_t.KIND_BIN:
            images[m.bin] += 1
    if last is None:
        raise ValueError(f"{os.fspath(path)}: no HOLDSITE_STATS message in the log (is it a holdsite session?)")
    after = {k: v - at_last.get(k, 0) for k, v in tally.items() if v > at_last.get(k, 0)}
    decided = sum(at_last.values())
    # The controller counts an attempt when it begins, so its statistics may include one whose
    # result comes after them (one arm: at most one).
    under_way = last.attempts - decided
    consistent = 0 <= under_way <= 1 and at_last.get(msg.outcome_words(msg.grasp_result_t.SUCCESS), 0) == last.parts_removed
    ended = bool(last.finished)
    verdict = "interrupted" if not ended else "stopped early" if last.failure else "finished"
    cycles = last.image_cycles
    return {
        "image_cycles": cycles,
        "p1": last.p1, "p2": last.p2, "p3": last.p3,
        "not_removed": last.not_removed / cycles if cycles else 0.0,
        "within_three": last.p1 + last.p2 + last.p3,
        "images": last.images,
        "attempts": last.attempts,
        "attempts_under_way": under_way if consistent else None,
        "parts_removed": last.parts_removed,
        "double_picks": last.double_picks,
        "vision_overruns": last.vision_overruns,
        "seconds_per_piece": last.seconds_per_piece,
        "arm_share": last.arm_seconds / last.session_seconds if last.session_seconds > 0 else None,
        "verdict": verdict,
        # As in summary.json: both bins emptied (the message's flag also covers a stopped session).
        "finished": verdict == "finished",
        "ended": ended,
        "failure": last.failure,
        "grasp_outcomes": at_last,
        "grasp_results_consistent": consistent,
        "after_last_stats": {"grasp_outcomes": after,
                             "log_seconds": (span[1] - last_utime) * 1e-6},
        "undecodable": counts["undecodable"],
        "bin_images_logged": {"A": images[0], "B": images[1]},
        "log_seconds": (span[1] - span[0]) * 1e-6 if span[0] is not None else 0.0,
    }


def _outcomes(tally: dict[str, int]) -> str:
    return ", ".join(f"{k} {v}" for k, v in sorted(tally.items())) or "none"


def summary_text(log, s: dict) -> str:
    under = f" ({s['attempts_under_way']} without a result)" if s["attempts_under_way"] else ""
    lines = [f"{log}: {s['images']} images, {s['image_cycles']} image cycles, {s['attempts']} attempts{under}, "
             f"{s['parts_removed']} parts removed",
             f"  p1 {s['p1']:.2f}  p2 {s['p2']:.2f}  p3 {s['p3']:.2f}  not removed {s['not_removed']:.2f}  "
             f"within three {s['within_three']:.2f}",
             "  outcomes: " + _outcomes(s["grasp_outcomes"])]
    sp = f"{s['seconds_per_piece']:.2f} s per piece" if s["seconds_per_piece"] else "no piece yet"
    lines.append(f"  {sp}, vision overruns {s['vision_overruns']}")
    if s["verdict"] == "finished":
        lines.append("  finished: both bins emptied")
    elif s["verdict"] == "stopped early":
        lines.append(f"  stopped early: {s['failure']}")
    else:
        lines.append("  interrupted: the log ends before the session's end (no final statistics)")
    tail = s["after_last_stats"]
    n = sum(tail["grasp_outcomes"].values())
    if n:
        lines.append(f"  after the last statistics the log holds {n} more grasp result{'s' if n > 1 else ''} "
                     f"({_outcomes(tail['grasp_outcomes'])}), of an image cycle it does not finish: not counted above")
    if not s["grasp_results_consistent"]:
        lines.append(f"  warning: the log's grasp results ({sum(s['grasp_outcomes'].values())}) do not match its statistics "
                     f"({s['attempts']} attempts, {s['parts_removed']} removed): some are missing from the log or undecodable")
    if s["undecodable"]:
        lines.append(f"  {s['undecodable']} undecodable messages skipped")
    return "\n".join(lines)


def add_parser(sub) -> None:
    p = sub.add_parser("replay", help="re-run the vision on a logged session; --summary: its statistics",
                       description=__doc__.splitlines()[0])
    p.add_argument("log", help="LCM log of a session (holdsite run --log FILE, or lcm-logger)")
    p.add_argument("--summary", action="store_true", help="print the session's statistics from the log alone")
    p.add_argument("--config", metavar="CELL.toml", help="the session's controller configuration (for [detector], [memory], [rescore])")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(func=run)


def run(args) -> int:
    if args.summary:
        s = summary(args.log)
        print(json.dumps(s, indent=2) if args.json else summary_text(args.log, s))
        return 0
    r = replay(args.log, args.config)
    if args.json:
        print(json.dumps(r, indent=2))
    else:
        print(f"{args.log}: {r['reproduced']} of {r['analyses']} logged analyses reproduced exactly"
              + (f", {r['missing_frame']} without their frame in the log" if r["missing_frame"] else "")
              + (f", {r['undecodable']} undecodable messages skipped" if r["undecodable"] else ""))
        for m in r["mismatches"]:
            print(f"  bin {m['bin']} image {m['image_index']}: {m['difference']}")
    return 0 if r["mismatch_count"] == 0 else 1
