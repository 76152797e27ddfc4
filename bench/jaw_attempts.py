"""Every attempt of a campaign session against the sim's truth: the tool, the outcome, the type of
the part under the guarded stop, and for each overload where the fingers were (each finger's
distance from the nearest part's axis, less its radius, and the TCP's distance in plan from the
nearest part's axis). The diagnosis behind session 10's notes on the jaws in a bin with
cylinders (docs/results.md, "Both tools"); truth is read for this analysis only, never by the
controller.

    .venv/bin/python bench/jaw_attempts.py --parts cylinder --hand pj-wide --seeds 3001 --attempts 60
    .venv/bin/python bench/jaw_attempts.py --parts connecting_rod:7,yoke:7,cylinder:6 --hand both --seeds 3001

prints one line of JSON per overload (with --verbose: per attempt), then the counts by tool, part
type and outcome. With --closing, each jaw attempt also gets the closing direction's error
in plan against the part under the guarded stop as it lay in the frame the holdsite came from
(a rod's shaft, or the yoke's arm, web or boss: the nearest of its body axes within 60° of
level) and that axis's tilt, and the counts by attempt and by band of each (docs/results.md,
"Yokes: the closing angle and the tilt"):

    .venv/bin/python bench/jaw_attempts.py --parts yoke:20 --seeds 1000,1001,1002,1003 --closing

For the overloads the part geometry is the cylinder's (R 30 mm, 150 mm long); for rods and yokes
the finger distances are to their feature axis and only a rough guide.
"""

from __future__ import annotations

import argparse
import collections
import json
import math

import numpy as np

from holdsite import campaign, msg
from holdsite.harness import Session, prepare_cell
from holdsite.sim import parse_parts

R, HALF = 0.030, 0.075  # the cylinder (include/holdsite/models.hpp, kCylinder; sim/cell.cpp)
NAMES = {getattr(msg.grasp_result_t, k): k for k in ("SUCCESS", "EMPTY", "NO_CONTACT", "OVERLOAD", "DROPPED", "REJECTED")}


def axis_of(p):
    u = np.asarray(p["feature_axis"], float)
    return np.asarray(p["feature_centre"], float), u / np.linalg.norm(u)


def seg_dist(q, c, u):
    d = q - c
    t = max(-HALF, min(HALF, float(d @ u)))
    return float(np.linalg.norm(d - t * u))


def plan_dist(q, c, u):
    """The TCP's distance in plan from the part's axis (projected to the floor)."""
    u2 = u[:2]
    n = float(np.linalg.norm(u2))
    d = q[:2] - c[:2]
    if n < 1e-9:
        return float(np.linalg.norm(d))
    u2 = u2 / n
    t = max(-HALF * n, min(HALF * n, float(d @ u2)))
    return float(np.linalg.norm(d - t * u2))


def overload_record(status, kind, parts, finger_half):
    q = np.asarray(status.position, float)
    close = np.array([math.cos(status.wrist_rad), math.sin(status.wrist_rad), 0.0])
    rec = {"command": "GUARDED_MOVE" if kind == msg.arm_command_t.GUARDED_MOVE else "MOVE", "z": round(float(q[2]), 3),
           "gap_mm": round(status.gripper_gap * 1e3, 1), "fingers": []}
    for sign in (-1, 1):
        f = q + sign * (status.gripper_gap / 2 + finger_half) * close
        best = min(((min(seg_dist(f + np.array([0, 0, h]), *axis_of(p)) for h in np.linspace(0, 0.05, 11)) - R, p) for p in parts),
                   key=lambda x: x[0], default=None)
        if best is not None:
            rec["fingers"].append({"clear_mm": round(best[0] * 1e3, 1), "part": best[1]["id"], "type": best[1]["type"]})
    if parts:
        near = min(parts, key=lambda p: plan_dist(q, *axis_of(p)))
        c, u = axis_of(near)
        uh = u[:2] / (np.linalg.norm(u[:2]) + 1e-12)
        rec.update(part=near["id"], type=near["type"], plan_mm=round(plan_dist(q, c, u) * 1e3, 1),
                   pitch_deg=round(math.degrees(math.asin(min(1.0, abs(u[2])))), 1),
                   closing_vs_axis_deg=round(math.degrees(math.acos(min(1.0, abs(float(close[:2] @ uh))))), 1))
    return rec


# Each part's pieces about its feature centre, in its body frame (sim/cell.cpp): centre, half sizes.
PIECES = {"connecting_rod": [("shaft", (0, 0, 0), (0.050, 0.010, 0.006))],
          "yoke": [("web", (0, 0, 0), (0.035, 0.013, 0.010)), ("arm", (-0.025, 0, 0.0375), (0.010, 0.013, 0.0275)),
                   ("arm", (0.025, 0, 0.0375), (0.010, 0.013, 0.0275)), ("boss", (0, 0, -0.0225), (0.012, 0.012, 0.0125))]}
BANDS = ((15.0, "<15"), (30.0, "15-30"), (180.0, ">=30"))
TILTS = ((10.0, "<10"), (20.0, "10-20"), (30.0, "20-30"), (180.0, ">=30"))


def rotation(q):
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def closing_record(q, wrist, parts, held):
    """The piece nearest the TCP (or 8 mm above it, the surface the beam tripped on) of the held
    part, else of any rod or yoke, within 10 mm (else None); the closing direction's angle in
    plan to the nearest of that part's body axes within 60° of level (a box piece is gripped
    across one of its faces, so a grasp along a body axis is square to it), and that axis's tilt."""
    close = np.array([math.cos(wrist), math.sin(wrist), 0.0])
    pool = [p for p in parts if p["id"] == held] or [p for p in parts if p["type"] in PIECES]
    best = None
    for p in pool:
        if p["type"] not in PIECES:
            continue
        R, c = rotation(p["quaternion"]), np.asarray(p["feature_centre"], float)
        for dz in (0.0, 0.008):
            loc = R.T @ (q + np.array([0.0, 0.0, dz]) - c)
            for name, pc, h in PIECES[p["type"]]:
                d = float(np.linalg.norm(np.maximum(np.abs(loc - np.asarray(pc)) - np.asarray(h), 0.0)))
                if best is None or d < best[0]:
                    best = (d, p, name, R)
    if best is None or best[0] > 0.010:
        return None  # nothing the frame showed lies under the stop (the pile moved since)
    d, p, piece, R = best
    # A tilted part's axes are compared by their projections: the wrist turns in plan only.
    err, tilt = 90.0, 90.0
    for i in range(3):
        a = R[:, i]
        n = float(np.linalg.norm(a[:2]))
        if n < 0.5:
            continue
        e = math.degrees(math.acos(min(1.0, abs(float(close[:2] @ a[:2])) / n)))
        if e < err:
            err, tilt = e, math.degrees(math.asin(min(1.0, abs(float(a[2])))))
    return {"part": p["id"], "piece": piece, "piece_mm": round(d * 1e3, 1), "closing_error_deg": round(err, 1),
            "axis_tilt_deg": round(tilt, 1), "band": next(b for lim, b in BANDS if err < lim),
            "tilt_band": next(b for lim, b in TILTS if tilt < lim)}


def run(seed, parts, hand, camera, extra, max_attempts, verbose, closing=False, bands=None):
    if bands is None:
        bands = collections.defaultdict(collections.Counter)
    part = next(iter(parts)) if len(parts) == 1 else dict(parts)
    spec = campaign.session_spec(part, "pj", seed, next(iter(parts.values())), extra, "designed", hand=hand, camera=camera)
    cell, calibration, _ = prepare_cell(spec.seed, spec.parts, config=spec.config, cell_params=spec.cell_params)
    finger_half = 0.005
    state = {"kind": None, "last": None, "overloads": []}
    s = None

    def on_message(ch, data):
        if closing and ch in msg.CAMERA:
            # The pile as the frame saw it: a holdsite's attempt is judged against this, not against
            # the pile its own or an earlier attempt of the image stirred.
            state.setdefault("frames", {})[(msg.CAMERA.index(ch), msg.image_t.decode(data).image_index)] = [
                p for p in s.cell.parts() if p["location"].startswith("bin")]
        if ch == msg.ARM_COMMAND:
            state["kind"] = msg.arm_command_t.decode(data).kind
        elif ch == msg.ARM_STATUS:
            st = msg.arm_status_t.decode(data)
            if closing and st.done:
                state.setdefault("stops", []).append((np.asarray(st.position, float), st.wrist_rad))
            if st.done and st.stop_reason == msg.arm_status_t.STOP_OVERLOAD and state["last"] != st.command_id:
                state["last"] = st.command_id
                in_bins = [p for p in s.cell.parts() if p["location"].startswith("bin")]
                state["overloads"].append(overload_record(st, state["kind"], in_bins, finger_half))

    s = Session(seed=spec.seed, parts=spec.parts, config=spec.config, cell=cell, calibration=calibration, on_message=on_message,
                record=msg.pattern(msg.GRASP))
    counts = collections.Counter()
    n = 0
    while not s.finished and (max_attempts is None or n < max_attempts):
        if s.run_until(r"HOLDSITE_GRASP", 5_000_000) == 0:
            break
        for ch, m in s.messages:
            if ch != msg.GRASP:
                continue
            n += 1
            q = np.asarray(m.stop_position, float)
            everything = s.cell.parts()
            if m.part_id >= 0:
                typ = next(p["type"] for p in everything if p["id"] == m.part_id)
            else:
                in_bins = [p for p in everything if p["location"].startswith("bin")]
                typ = min(in_bins, key=lambda p: plan_dist(q, *axis_of(p)))["type"] if in_bins else "none"
            outcome = NAMES.get(m.outcome, str(m.outcome))
            counts[(m.tool, typ, outcome)] += 1
            row = {"seed": seed, "attempt": n, "tool": m.tool, "type": typ, "outcome": outcome, "overloads": state["overloads"]}
            stops, state["stops"] = state.get("stops", []), []
            frame = state.get("frames", {}).get((int(m.bin), m.image_index))
            if closing and stops and frame is not None and m.tool != "vacuum":
                # The wrist where the guarded move stopped: the status reported at that position.
                at, wrist = min(stops, key=lambda t: float(np.linalg.norm(t[0] - q)))
                rec = closing_record(at, wrist, frame, m.part_id)
                if rec is not None:
                    row.update(image_attempt=int(m.attempt), **rec)
                    bands[("closing_error_deg", int(m.attempt), rec["band"])][outcome] += 1
                    bands[("axis_tilt_deg", int(m.attempt), rec["tilt_band"])][outcome] += 1
            if verbose or state["overloads"]:
                print(json.dumps(row), flush=True)
            state["overloads"] = []
        del s.messages[:]
    return counts


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seeds", default="3001")
    p.add_argument("--parts", default="cylinder:20", help="PART:N or a mix PART:N,PART:N,... (N a bin)")
    p.add_argument("--hand", default=None, help="the campaign's --hands value (default: the part's own hand)")
    p.add_argument("--camera", default="intensity", choices=("intensity", "depth"))
    p.add_argument("--config-text", default="", help="controller TOML added to the campaign's settings")
    p.add_argument("--attempts", type=int, default=None, help="stop each session after this many attempts")
    p.add_argument("--verbose", action="store_true", help="a line for every attempt, not only those with an overload")
    p.add_argument("--closing", action="store_true",
                   help="each jaw attempt's closing-angle error against the part the frame showed under it (rods, yokes)")
    a = p.parse_args(argv)
    total = collections.Counter()
    bands = collections.defaultdict(collections.Counter)
    for seed in (int(x) for x in a.seeds.split(",")):
        if seed >= 30000:
            raise SystemExit(f"--seeds: {seed} is a seed of the figures of record (30000 and up); tune below 30000")
        total.update(run(seed, parse_parts(a.parts), a.hand, a.camera, a.config_text, a.attempts, a.verbose, a.closing, bands))
    for (tool, typ, outcome), k in sorted(total.items()):
        print(json.dumps({"tool": tool, "type": typ, "outcome": outcome, "attempts": k}))
    order = {"closing_error_deg": [b for _, b in BANDS], "axis_tilt_deg": [b for _, b in TILTS]}
    for (what, attempt, band), c in sorted(bands.items(), key=lambda kv: (kv[0][0], kv[0][1], order[kv[0][0]].index(kv[0][2]))):
        n = sum(c.values())
        print(json.dumps({"image_attempt": attempt, what: band, "attempts": n,
                          "success": round(c["SUCCESS"] / n, 3), "outcomes": dict(sorted(c.items()))}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
