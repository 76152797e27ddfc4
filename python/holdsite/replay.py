"""``holdsite replay LOG``: re-run the vision on a session's logged images and check that it
reproduces the logged holdsites; ``--summary`` prints the session's statistics from the log alone.

The log is LCM's own format (``holdsite run --log``, or the stock ``lcm-logger`` on a running
cell). Replaying follows the controller: each failed grasp (HOLDSITE_GRASP, outcome not SUCCESS)
is recorded in that bin's failure memory, and each analysis result (HOLDSITE_VISION_A/B) is
compared with a fresh detection of the logged frame it names, using the memory as it stood.
Pass the session's controller configuration with ``--config`` if it was not the default.
"""

from __future__ import annotations

import json
import math
import os
import sys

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
    """[detector], [memory] and, when the session rescored, ([rescore]) the filter and score."""
    if not config_path:
        return DetectorConfig(), dict(radius=6.0, images=3, max_failures=2, capacity=64), None
    data = load_toml(config_path)
    det = dict(data.get("detector", {}))
    det.pop("method", None)
    mem = dict(radius=6.0, images=3, max_failures=2, capacity=64)
    mem.update({k: v for k, v in data.get("memory", {}).items() if k in mem})
    rs = data.get("rescore", {})
    rescore = None
    if rs.get("filter"):
        from . import design

        f = design.load_filter(rs["filter"])
        det["S"] = int(rs.get("candidates", 10))
        if rs.get("pj_sizes"):
            det.update(W=f.W, Lm=f.Lm, Lp=f.Lp)
        score = rs.get("score", "file")
        rescore = (f, f.score if score == "file" else score)
    return detector_config_from_mapping(det, source=os.fspath(config_path)), mem, rescore


def replay(path, config_path=None) -> dict:
    """Compares every logged analysis with a re-run; returns counts and the first mismatches."""
    cfg, memcfg, rescore = _configs(config_path)
    memories = [FailureMemory(**memcfg), FailureMemory(**memcfg)]
    frames: dict[tuple[int, int], np.ndarray] = {}
    detectors: dict[tuple[int, int], _core.Detector] = {}
    out = {"analyses": 0, "reproduced": 0, "missing_frame": 0, "mismatches": [], "undecodable": 0}
    for _, ch, data in read_events(path):
        try:
            if ch in msg.CAMERA:
                im = msg.image_t.decode(data)
                if im.kind != msg.image_t.KIND_BIN:
                    continue
                if len(im.data) != im.width * im.height:
                    out["undecodable"] += 1
                    continue
                frames[(im.bin, im.image_index)] = np.frombuffer(bytes(im.data), np.uint8).reshape(im.height, im.width).copy()
                # Keep only the newest frames per bin: a log can hold thousands.
                for key in [k for k in frames if k[0] == im.bin and k[1] < im.image_index - 4]:
                    del frames[key]
            elif ch == msg.GRASP:
                g = msg.grasp_result_t.decode(data)
                if g.outcome != msg.grasp_result_t.SUCCESS:
                    memories[g.bin].record_failure(g.x_px, g.y_px)
            elif ch in msg.VISION:
                r = msg.holdsite_list_t.decode(data)
                out["analyses"] += 1
                img = frames.get((r.bin, r.image_index))
                if img is None:
                    out["missing_frame"] += 1
                    continue
                key = img.shape
                if key not in detectors:
                    detectors[key] = _core.Detector(cfg, img.shape)
                got = detectors[key].detect(img, memories[r.bin])
                if rescore is not None:
                    from types import SimpleNamespace

                    from .design import rescore as rerank

                    got = [SimpleNamespace(**d) for d in rerank(img, got, rescore[0], score=rescore[1])]
                diff = _compare(r, got)
                if diff is None:
                    out["reproduced"] += 1
                elif len(out["mismatches"]) < 10:
                    out["mismatches"].append({"bin": "AB"[r.bin], "image_index": r.image_index, "difference": diff})
                else:
                    out["mismatches"].append(None)
        except (ValueError, IndexError, KeyError):
            out["undecodable"] += 1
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


def summary(path) -> dict:
    """The session's statistics from the log alone: the last HOLDSITE_STATS and the grasp outcomes."""
    last = None
    outcomes: dict[str, int] = {}
    images = [0, 0]
    span = [None, None]
    for utime, ch, data in read_events(path):
        span[0] = utime if span[0] is None else span[0]
        span[1] = utime
        try:
            if ch == msg.STATS:
                last = msg.cycle_stats_t.decode(data)
            elif ch == msg.GRASP:
                g = msg.grasp_result_t.decode(data)
                name = msg.outcome_words(g.outcome)
                outcomes[name] = outcomes.get(name, 0) + 1
            elif ch in msg.CAMERA:
                im = msg.image_t.decode(data)
                if im.kind == msg.image_t.KIND_BIN:
                    images[im.bin] += 1
        except (ValueError, IndexError):
            continue
    if last is None:
        raise ValueError(f"{os.fspath(path)}: no HOLDSITE_STATS message in the log (is it a holdsite session?)")
    cycles = last.image_cycles
    return {
        "image_cycles": cycles,
        "p1": last.p1, "p2": last.p2, "p3": last.p3,
        "not_removed": last.not_removed / cycles if cycles else 0.0,
        "within_three": last.p1 + last.p2 + last.p3,
        "images": last.images,
        "attempts": last.attempts,
        "parts_removed": last.parts_removed,
        "double_picks": last.double_picks,
        "vision_overruns": last.vision_overruns,
        "seconds_per_piece": last.seconds_per_piece,
        "arm_share": last.arm_seconds / last.session_seconds if last.session_seconds > 0 else None,
        "finished": bool(last.finished),
        "grasp_outcomes": outcomes,
        "bin_images_logged": {"A": images[0], "B": images[1]},
        "log_seconds": (span[1] - span[0]) * 1e-6 if span[0] is not None else 0.0,
    }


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
        if args.json:
            print(json.dumps(s, indent=2))
        else:
            print(f"{args.log}: {s['images']} images, {s['image_cycles']} image cycles, {s['attempts']} attempts, "
                  f"{s['parts_removed']} parts removed")
            print(f"  p1 {s['p1']:.2f}  p2 {s['p2']:.2f}  p3 {s['p3']:.2f}  not removed {s['not_removed']:.2f}  "
                  f"within three {s['within_three']:.2f}")
            print("  outcomes: " + ", ".join(f"{k} {v}" for k, v in sorted(s["grasp_outcomes"].items())))
            sp = f"{s['seconds_per_piece']:.2f} s per piece" if s["seconds_per_piece"] else "no piece yet"
            print(f"  {sp}, vision overruns {s['vision_overruns']}, finished {s['finished']}")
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
