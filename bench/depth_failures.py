"""Why PJ's grasps fail on the depth camera: seeded sessions, each failed attempt classified
from the frame it was planned on and the cell's ground truth (tuning seeds only).

    .venv/bin/python bench/depth_failures.py --seeds 1000,1001 --out /tmp/fail.json

For every grasp attempt it keeps the outcome, the holdsite, and, measured on the depth frame the
holdsite came from (heights in mm, h = 65535 - d, no-data pixels left out): the plus band's mean
height and each jaw band's highest sample at the holdsite's angle (the PJ window of the designed
filter), so that a finger landing on a neighbour (OVERLOAD) can be told from one landing on the
part itself; the finger footprints' room (reference.finger_room: how far below the fingertips'
depth at the proximity trip the highest point under either finger lies, mm, from the hand model
at --mm-per-px); for an OVERLOAD also what the cell says the hand hit (its overload_detail). Per
session: the image cycles that removed nothing within three attempts, as their outcome triples,
and the parts out of the cell by cause with the attempt that last held them.
"""

from __future__ import annotations

import argparse
import collections
import json
import math
import sys

import numpy as np

from holdsite import _core, msg
from holdsite.harness import Session, camera_params, prepare_cell, with_camera
from holdsite.msg import grasp_result_t as GR
from holdsite.sim import parse_parts

NAMES = {GR.SUCCESS: "SUCCESS", GR.EMPTY: "EMPTY", GR.NO_CONTACT: "NO_CONTACT", GR.OVERLOAD: "OVERLOAD",
         GR.DROPPED: "DROPPED", GR.REJECTED: "REJECTED"}


def band_heights(h: np.ndarray, x: float, y: float, angle_rad: float, W: int, Lm: int, Lp: int) -> dict:
    """Plus band's mean and each jaw band's highest sample of height image ``h`` (NaN = no data),
    nearest-pixel samples of the rotated window centred at (x, y), columns along the closing
    direction."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    half = (Lp + 2 * Lm - 1) / 2.0
    vals = {"neg": [], "plus": [], "pos": []}
    for i in range(W):
        v = i - (W - 1) / 2.0
        for j in range(Lp + 2 * Lm):
            u = j - half
            X, Y = int(round(x + u * c - v * s)), int(round(y + u * s + v * c))
            if not (0 <= X < h.shape[1] and 0 <= Y < h.shape[0]) or not np.isfinite(h[Y, X]):
                continue
            vals["neg" if j < Lm else "plus" if j < Lm + Lp else "pos"].append(float(h[Y, X]))
    plus = float(np.mean(vals["plus"])) if vals["plus"] else float("nan")
    jaw = [max(vals[k]) if vals[k] else float("nan") for k in ("neg", "pos")]
    return {"plus": plus, "jaw_max": jaw, "clear_mm": plus - max(jaw)}


SHAFT_FREE_M = 0.039  # half the rod's shaft between its end rings (models: 78 mm free)
SHAFT_HALF_WIDTH_M = 0.010


def aimed_at(poses, point) -> dict:
    """Where the guarded move stopped (x, y) against the rods as the frame was taken: the nearest
    shaft (its free length between the rings), the distance across it and along it from its centre."""
    best = None
    for pid, c, ax in poses:
        a = np.array([ax[0], ax[1]])
        n = np.linalg.norm(a)
        if n < 0.2:  # a rod standing on end: no shaft seen from above
            continue
        a = a / n
        d = np.array(point[:2]) - c[:2]
        along, across = float(d @ a), float(abs(d[0] * a[1] - d[1] * a[0]))
        dist = math.hypot(max(0.0, abs(along) - SHAFT_FREE_M), across)
        if best is None or dist < best[0]:
            best = (dist, pid, along, across)
    if best is None:
        return {"on_shaft": False}
    return {"on_shaft": best[0] < SHAFT_HALF_WIDTH_M, "shaft_part": best[1], "shaft_along_mm": best[2] * 1e3,
            "shaft_across_mm": best[3] * 1e3}


SECTION_HALF_ROWS = (5, 7, 9, 11)


def section_falls(frame, x, y, angle_deg, window, mm_per_count) -> dict:
    """How far the section's height falls below the plus band's mean within k rows either way of
    the holdsite (design.section_continues' measure, mm), for each k of SECTION_HALF_ROWS."""
    from holdsite.design import section_fall

    W, Lm, Lp = window
    h = _core.depth_to_height(frame)[0].astype(float) * mm_per_count  # the controller's height image
    return {str(k): section_fall(h, x, y, angle_deg, W, Lm, Lp, Lp + 2 * Lm + 2, k) for k in SECTION_HALF_ROWS}


def finger_rooms(frame, x, y, angle_deg, mm_per_px: float, mm_per_count: float) -> dict:
    """reference.finger_room at the holdsite's grid cell on the controller's height image, for the
    default hand's fingers, at the fingertips' depth when the proximity sensor trips (the finger's
    length less the proximity range) and at the end of grasp_depth (4 mm more)."""
    from holdsite import reference

    hand = _core.part_models()["hands"]["pj"]
    h = _core.depth_to_height(frame)[0]
    xi, yi = int(round(x)), int(round(y))
    trip = (hand["length"] - hand["proximity_range"]) * 1e3
    foot = dict(inner=hand["open_width"] * 1e3 / 2 / mm_per_px, thickness=hand["finger_thickness"] * 1e3 / mm_per_px,
                width=hand["finger_width"] * 1e3 / mm_per_px, mm_per_count=mm_per_count)
    return {"trip": reference.finger_room(h, xi, yi, angle_deg, insertion=trip, **foot),
            "deep": reference.finger_room(h, xi, yi, angle_deg, insertion=trip + 4.0, **foot)}


def run(seed: int, parts: dict, config: str, cell: dict, mm_per_count: float, window, mm_per_px: float = 2.78) -> dict:
    cell_obj, calibration, _ = prepare_cell(seed, parts, config=config, cell_params=cell)
    frames: dict = {}
    poses: dict = {}

    def on_message(ch, data):
        if ch in msg.CAMERA:
            im = msg.decode_frame(data)
            if im.kind == msg.image_t.KIND_BIN:
                key = ("AB"[msg.CAMERA.index(ch)], im.image_index)
                frames[key] = msg.frame_pixels(im)
                # Ground truth as the frame was taken: where each rod's shaft lay.
                poses[key] = [(p["id"], np.array(p["feature_centre"]), np.array(p["feature_axis"])) for p in cell_obj.parts()
                              if p["location"] == "bin_" + key[0]]

    s = Session(seed=seed, parts=parts, config=config, cell=cell_obj, calibration=calibration, on_message=on_message)
    attempts = []
    seen = 0
    held_by = {}  # part id -> index of the attempt that last held it
    while s.run_cycle():
        for g in s.grasps[seen:]:
            rec = {"bin": "AB"[g.bin], "image": g.image_index, "attempt": g.attempt, "outcome": NAMES.get(g.outcome, g.outcome),
                   "x": g.x_px, "y": g.y_px, "angle_deg": math.degrees(g.angle_rad), "stop_z": g.stop_position[2],
                   "num_parts": g.num_parts, "part": g.part_id}
            f = frames.get((rec["bin"], g.image_index))
            if f is not None:
                h = np.where(f > 0, (65535.0 - f.astype(float)) * mm_per_count, np.nan)
                rec.update(band_heights(h, g.x_px, g.y_px, g.angle_rad, *window))
                rec["section_fall_mm"] = section_falls(f, g.x_px, g.y_px, math.degrees(g.angle_rad), window, mm_per_count)
                rec["finger_room_mm"] = finger_rooms(f, g.x_px, g.y_px, math.degrees(g.angle_rad), mm_per_px, mm_per_count)
            if (rec["bin"], g.image_index) in poses:
                rec.update(aimed_at(poses[(rec["bin"], g.image_index)], g.stop_position))
            if g.outcome == GR.OVERLOAD:
                rec["hit"] = s.cell.status().get("overload_detail", "")
            if g.part_id >= 0:
                held_by[g.part_id] = len(attempts)
            attempts.append(rec)
        seen = len(s.grasps)
        # Frames no attempt can name any more (older than the bin's last three) are dropped.
        for key in [k for k in frames if k[1] < max((i for b, i in frames if b == k[0]), default=0) - 6]:
            del frames[key]
            poses.pop(key, None)
    s.bus.drain()
    s._collect()
    summ = s.summary()
    cycles = collections.defaultdict(list)
    for a in attempts:
        cycles[(a["bin"], a["image"])].append(a["outcome"])
    failed = collections.Counter(",".join(o) for o in cycles.values() if "SUCCESS" not in o)
    fallen = [{"id": p["id"], "cause": p.get("fall_cause"), "last_attempt": held_by.get(p["id"])}
              for p in s.cell.parts() if p["location"] == "out"]
    return {"seed": seed, "p1": summ["p1"], "within_three": summ["within_three"], "verdict": summ["verdict"],
            "image_cycles": summ["image_cycles"], "parts_left": summ["parts_left"], "parts_fallen": summ["parts_fallen"],
            "outcomes": dict(collections.Counter(a["outcome"] for a in attempts)), "failed_cycles": dict(failed),
            "fallen": fallen, "attempts": attempts}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seeds", required=True, help="comma-separated tuning seeds (below 40000)")
    p.add_argument("--parts", default="connecting_rod:20")
    p.add_argument("--config-text", default="", help="controller TOML text (overrides the defaults)")
    p.add_argument("--window", default="7,5,7", help="W,Lm,Lp of the band measure, pixels (the designed rod window)")
    p.add_argument("--mm-per-px", type=float, default=2.78, help="image scale for the finger footprints (the calibrated floor's)")
    p.add_argument("--out", required=True, help="JSON file for every session's record")
    a = p.parse_args(argv)
    seeds = [int(x) for x in a.seeds.split(",")]
    if any(x >= 40000 for x in seeds):
        p.error("--seeds: 40000 and up are the figures of record's; tune below them")
    config = with_camera(a.config_text, "depth")
    cell = camera_params(config)
    window = tuple(int(v) for v in a.window.split(","))
    out = []
    for seed in seeds:
        r = run(seed, parse_parts(a.parts), config, cell, 0.1, window, a.mm_per_px)
        out.append(r)
        print(json.dumps({k: v for k, v in r.items() if k not in ("attempts", "fallen")}), flush=True)
        with open(a.out, "w") as f:
            json.dump(out, f)
    return 0


if __name__ == "__main__":
    sys.exit(main())
