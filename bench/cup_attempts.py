"""Every vacuum-cup attempt on cylinders against the sim's truth: where the lip came down on the
part it touched (across its top line, along its axis from its middle, the surface's tilt there),
whether the lip sealed and when it let go, and the images whose holdsite list left cylinders in
the bin unproposed (or called the bin empty while they lay there). The diagnosis behind issue 17's
"Cylinders with the vacuum cup" notes in docs/results.md; truth is read for this analysis only,
never by the controller.

    .venv/bin/python bench/cup_attempts.py --seeds 3000,3001 --config-text "$CYL" --out /tmp/cup

prints one line of JSON per attempt and per image, then the classified counts; with ``--out`` each
bin frame and its holdsites (the lip's circle at each aim, the cylinders' true top-line middles as
crosses) as PNG, for a look at what the cup is aimed at.
"""

from __future__ import annotations

import argparse
import collections
import json
import math
import sys
from pathlib import Path

import numpy as np

from holdsite import msg
from holdsite.harness import Session, prepare_cell, tell_parts  # noqa: F401  (tell_parts: the session's own)
from holdsite.sim import parse_parts
from holdsite.cup_filter import cup_propose

R = 0.030          # the cylinder's radius (include/holdsite/models.hpp, kCylinder)
HALF = 0.075       # half its length (sim/cell.cpp: 150 mm)
LIP_R = 0.015      # the cup's lip radius
UPRIGHT = 0.9      # |axis·z| above this: standing on an end face


def top_at(part, q):
    """Where the lip at q (robot frame, m) sits on a cylinder: (across, along, surface z, tilt deg,
    kind). Lying: across is q's distance from the top line (perpendicular to the axis and to the
    surface's normal there), along its offset from the part's middle along the axis; standing: the
    end face, across = distance from the face's centre."""
    c = np.asarray(part["feature_centre"], float)
    u = np.asarray(part["feature_axis"], float)
    u /= np.linalg.norm(u)
    q = np.asarray(q, float)
    if abs(u[2]) >= UPRIGHT:
        if u[2] < 0:
            u = -u
        f = c + HALF * u
        d = q - f
        radial = float(np.linalg.norm(d - (d @ u) * u))
        return radial, 0.0, float(f[2]), math.degrees(math.acos(min(1.0, u[2]))), "standing"
    n = np.array([0.0, 0.0, 1.0]) - u[2] * u
    n /= np.linalg.norm(n)
    side = np.cross(n, u)
    d = q - (c + R * n)
    along, across = float(d @ u), float(d @ side)
    # The surface's height under q, and its normal's angle from vertical there.
    a = max(-R, min(R, across))
    z = float(c[2] + R * math.sqrt(max(R * R - a * a, 0.0)) / R * n[2] + along * u[2] + a * side[2])
    normal = math.sqrt(max(R * R - a * a, 0.0)) / R * n + a / R * side
    tilt = math.degrees(math.acos(min(1.0, abs(normal[2]))))
    return across, along, z, tilt, "lying"


def under(parts, q, loc):
    """The part the lip at q lands on: of those whose top reaches under the lip's centre, the highest."""
    best = None
    for p in parts:
        if p["type"] != "cylinder" or p["location"] != loc:
            continue
        across, along, z, tilt, kind = top_at(p, q)
        reach = R + LIP_R if kind == "standing" else R
        if abs(across) > reach or (kind == "lying" and abs(along) > HALF + LIP_R):
            continue
        if best is None or z > best[1][2]:
            best = (p, (across, along, z, tilt, kind))
    return best


def classify(a):
    """The cause of a failed attempt, from the geometry where the lip came down."""
    if a["outcome"] in ("NO_CONTACT", "OVERLOAD", "REJECTED"):
        return a["outcome"].lower()
    if a.get("part") is None:
        return "no part under the lip"
    if a["sealed"] and a["outcome"] == "EMPTY":
        return "seal lost on lift"
    if a["sealed"] and a["outcome"] == "DROPPED":
        return "dropped in carry"
    if a["kind"] == "standing":
        return "face: off centre" if a["across_mm"] > 15 - 1 else "face: other"
    if abs(a["across_mm"]) > 4:
        return "off the top line"
    if a["tilt_deg"] > 15:
        return "tilt"
    if abs(a["along_mm"]) > HALF * 1e3 - LIP_R * 1e3:
        return "over the end"
    return "no seal, on the top line"


def los_at_z(h, z):
    p, d = np.asarray(h.los_point), np.asarray(h.los_direction)
    return p + d * (z - p[2]) / d[2]


def run(seed, parts, config, cell_params, out, cycles=None, twin=None):
    cell, calibration, _ = prepare_cell(seed, parts, config=config, cell_params=cell_params)
    rec = {"attempts": [], "images": []}
    state = {"close": None, "sealed": False, "lost_at": None}

    def on_message(ch, data):
        if ch == msg.ARM_STATUS:
            st = msg.arm_status_t.decode(data)
            if state["close"] is not None:
                if st.vacuum:
                    state["sealed"] = True
                elif state["sealed"] and state["lost_at"] is None:
                    state["lost_at"] = st.position[2]

    s = Session(seed=seed, parts=parts, config=config, cell=cell, calibration=calibration, keep_images=2,
                on_message=on_message, record=msg.pattern(msg.GRASP, msg.STATS, *msg.VISION, msg.TRUTH, msg.ARM_COMMAND))
    names = {getattr(msg.grasp_result_t, k): k for k in ("SUCCESS", "EMPTY", "NO_CONTACT", "OVERLOAD", "DROPPED", "REJECTED")}
    n_cycles = 0
    while not s.finished:
        if s.run_until(r"HOLDSITE_ARM_COMMAND|HOLDSITE_GRASP|HOLDSITE_VISION_[AB]|HOLDSITE_STATS", 5_000_000) == 0:
            break
        for ch, m in s.messages:
            if ch == msg.ARM_COMMAND and m.kind == msg.arm_command_t.CLOSE:
                st = s.cell.status()
                state.update(close={"q": (st["x"], st["y"], st["z"]), "parts": s.cell.parts()}, sealed=False, lost_at=None)
            elif ch == msg.GRASP:
                a = {"seed": seed, "bin": "AB"[m.bin], "image": m.image_index, "attempt": m.attempt,
                     "outcome": names.get(m.outcome, str(m.outcome)), "sealed": state["sealed"], "part": None}
                if state["close"] is not None:
                    q = state["close"]["q"]
                    hit = under(state["close"]["parts"], q, "bin_" + a["bin"])
                    if hit is not None:
                        p, (across, along, z, tilt, kind) = hit
                        a.update(part=p["id"], kind=kind, across_mm=round(across * 1e3, 1), along_mm=round(along * 1e3, 1),
                                 tilt_deg=round(tilt, 1), lip_above_mm=round((q[2] - z) * 1e3, 1))
                    if state["lost_at"] is not None:
                        a["lost_at_z"] = round(state["lost_at"], 3)
                a["cause"] = "success" if a["outcome"] == "SUCCESS" else classify(a)
                rec["attempts"].append(a)
                print(json.dumps(a), flush=True)
                state["close"] = None
            elif ch in msg.VISION:
                b = "AB"[msg.VISION.index(ch)]
                pts = s.cell.parts()
                cyl = [p for p in pts if p["type"] == "cylinder" and p["location"] == "bin_" + b]
                aims = []
                for h in m.holdsites:
                    best = None
                    for p in cyl:
                        ac, al, z, tilt, kind = top_at(p, los_at_z(h, p["feature_centre"][2] + R))
                        ac, al, z, tilt, kind = top_at(p, los_at_z(h, z))
                        reach = R + LIP_R if kind == "standing" else R
                        if abs(ac) <= reach and (kind == "standing" or abs(al) <= HALF + LIP_R):
                            if best is None or z > best["z"]:
                                best = {"part": p["id"], "across_mm": round(ac * 1e3, 1), "along_mm": round(al * 1e3, 1),
                                        "tilt_deg": round(tilt, 1), "kind": kind, "z": z}
                    aims.append(best)
                img = {"seed": seed, "bin": b, "image": m.image_index, "empty": bool(m.empty), "holdsites": m.num_holdsites,
                       "inhibited": m.inhibited_sites, "cylinders_in_bin": len(cyl),
                       "lying": sum(abs(p["feature_axis"][2]) < UPRIGHT for p in cyl), "aims": aims}
                rec["images"].append(img)
                print(json.dumps({k: v for k, v in img.items() if k != "aims"} | {"aims": [
                    None if x is None else {k: v for k, v in x.items() if k != "z"} for x in aims]}), flush=True)
                if twin is not None:
                    frames = {im.image_index: im for im in s.images[b]}
                    if m.image_index in frames:
                        im = frames[m.image_index]
                        arr = np.frombuffer(bytes(im.data), np.uint8).reshape(im.height, im.width)
                        cam = s.controller.camera(msg.VISION.index(ch))
                        found, det = [], {}
                        for hs in cup_propose(arr, details=det, **twin):
                            best = None
                            for p in cyl:
                                z = p["feature_centre"][2] + R
                                for _ in range(2):
                                    ac, al, z, tilt, kind = top_at(p, cam.point_at_z(hs["cx"], hs["cy"], z))
                                reach = R + LIP_R if kind == "standing" else R
                                if abs(ac) <= reach and (kind == "standing" or abs(al) <= HALF + LIP_R):
                                    if best is None or z > best["z"]:
                                        best = {"part": p["id"], "across_mm": round(ac * 1e3, 1), "along_mm": round(al * 1e3, 1),
                                                "tilt_deg": round(tilt, 1), "kind": kind, "z": z}
                            found.append(None if best is None else {k: v for k, v in best.items() if k != "z"})
                        print(json.dumps({"twin": True, "seed": seed, "bin": b, "image": m.image_index, "aims": found,
                                          "regions": det["regions"]}), flush=True)
                if out is not None:
                    frames = {im.image_index: im for im in s.images[b]}
                    if m.image_index in frames:
                        overlay(frames[m.image_index], m, cyl, Path(out) / f"seed{seed}_{b}_{m.image_index:03d}.png")
            elif ch == msg.STATS:
                n_cycles += 1
        del s.messages[:]
        if cycles is not None and n_cycles >= cycles:
            break
    # What stayed: each cylinder's pitch (its axis from the horizontal): a top line the bellows
    # follow (under 20°), an end face they follow (over 70°), or neither.
    left = collections.Counter()
    for p in s.cell.parts():
        if p["type"] == "cylinder" and p["location"] in ("bin_A", "bin_B"):
            pitch = math.degrees(math.asin(min(1.0, abs(p["feature_axis"][2]))))
            left["top line within 20°" if pitch < 20 else "end face within 20°" if pitch > 70 else "neither within 20°"] += 1
    rec["left_by_pitch"] = dict(left)
    summ = s.summary()
    rec["summary"] = {k: summ.get(k) for k in ("verdict", "p1", "within_three", "parts_removed", "parts_left", "parts_fallen")}
    rec["summary"]["left_by_pitch"] = rec["left_by_pitch"]
    return rec


def overlay(im, lst, cylinders, path):
    """The frame, ×4, the lip's circle at each holdsite (rank beside it) and a cross at each
    cylinder's true top-line middle (projected with the holdsites' own lines of sight: the nearest
    pixel whose line of sight passes it)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    img = np.frombuffer(bytes(im.data), np.uint8).reshape(im.height, im.width)
    fig, ax = plt.subplots(figsize=(6, 6), dpi=110)
    ax.imshow(img, cmap="gray", vmin=0, vmax=255, interpolation="nearest")
    lip_px = LIP_R / 0.00281
    for h in lst.holdsites:
        ax.add_patch(plt.Circle((h.x_px, h.y_px), lip_px, fill=False, color="lime", lw=1))
        ax.text(h.x_px + lip_px, h.y_px, str(h.rank), color="lime", fontsize=8)
    ax.set_title(f"bin {'AB'[lst.bin]} image {lst.image_index}: {lst.num_holdsites} holdsites, "
                 f"{len(cylinders)} cylinders, {lst.inhibited_sites} inhibited", fontsize=8)
    ax.set_axis_off()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seeds", default="3000")
    p.add_argument("--parts", default="cylinder:20")
    p.add_argument("--config-text", default='[arm]\nhand = "vacuum"\n')
    p.add_argument("--cell-params", default='{"hand": "vacuum"}')
    p.add_argument("--cycles", type=int, default=None, help="stop each session after this many image cycles")
    p.add_argument("--twin", default=None, metavar="JSON",
                   help="also run holdsite.cup_filter.cup_propose with these keyword arguments on every frame (no failure memory) "
                        "and print where its aims fall on the parts")
    p.add_argument("--out", default=None, help="a folder for the overlays (PNG)")
    a = p.parse_args(argv)
    causes = collections.Counter()
    for seed in (int(x) for x in a.seeds.split(",")):
        if seed >= 30000:
            raise SystemExit(f"--seeds: {seed} is a seed of the figures of record (30000 and up); tune below 30000")
        r = run(seed, parse_parts(a.parts), a.config_text, json.loads(a.cell_params), a.out, a.cycles,
                None if a.twin is None else json.loads(a.twin))
        causes.update(x["cause"] for x in r["attempts"])
        print(json.dumps({"seed": seed, **r["summary"]}), flush=True)
    print(json.dumps({"causes": dict(causes.most_common())}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
