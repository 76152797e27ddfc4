"""Every release of a session against the sim's truth, and the upright releases replayed.

Traced (default): for each OPEN over a receiving site, the part that was let go (held, or
already on the plate below the jaws), the TCP's height then (a descent stopped above the release
pose means the hanging part touched the plate), the part's tilt and how far its centre of mass
hung below the TCP, and where it ended (on a site or out of the cell, with the cause). Then a
count by the TCP's height at the OPEN: the measurement behind `[arm] lay_down`
(docs/results.md, "Laying down a rod that hangs upright"); with `[arm] lay_down = false` the
height is where the part touched, since the jaws then open there. Truth is read for this
analysis only, never by the controller.

    .venv/bin/python bench/releases.py --seeds 0,1,2 [--config FILE.toml]

With --replay, the cell's whole state is saved (Cell.save_state) at every descent to a site with
a part in the hand, and each descent whose hanging part touched the plate 5 cm or more above
the release pose is replayed in a fresh cell (restore_state) four times, each a few ms later,
once let go where it touched and once laid down as the controller does (Cycle::lay_down_path, through _core.lay_down_path): how
often each leaves the part on the plate.

    .venv/bin/python bench/releases.py --seeds 20,21,22,23,24,25 --replay
"""

from __future__ import annotations

import argparse
import collections
import json
import math

import numpy as np

from holdsite import _core, msg
from holdsite.harness import Session, camera_params
from holdsite.sim import Cell

SITE_Y = 0.7  # a MOVE or OPEN beyond this y is over a receiving site (the cell's default sites at 0.78)
LAY_MIN = _core.LAY_MIN_HEIGHT  # the controller's own (Cycle::kLayMinHeight), not a copy
HEIGHTS = ((0.005, "at the release pose"), (0.05, "touched < 5 cm above"), (1.0, "touched >= 5 cm above"))


def trace(seed, config="", replay=False):
    """(records, upright descents' saved states)."""
    recs, saved = [], []
    state = {"status": None, "release_z": None}
    s = None

    def on_message(ch, data):
        if s is None:
            return
        if ch == msg.ARM_STATUS:
            state["status"] = msg.arm_status_t.decode(data)
        elif ch == msg.ARM_COMMAND:
            c = msg.arm_command_t.decode(data)
            if c.kind == msg.arm_command_t.MOVE and c.position[1] > SITE_Y and c.abort_on_overload and s.cell.parts_in_hand():
                state["release_z"] = c.position[2]
                if replay:
                    saved.append({"seed": seed, "time": s.cell.time, "state": s.cell.save_state(), "target": list(c.position),
                                  "wrist": c.wrist_rad, "held": s.cell.parts_in_hand()})
            if c.kind != msg.arm_command_t.OPEN or state["status"] is None:
                return
            q = np.asarray(state["status"].position, float)
            if q[1] < SITE_Y or state["release_z"] is None:
                return
            parts = s.cell.parts()
            held = set(s.cell.parts_in_hand())
            # The part let go: in the hand, or just set down on the plate under the jaws.
            near = [p for p in parts if p["id"] in held or (p["location"].startswith("site") and p["position"][2] > -1
                                                            and np.linalg.norm(np.asarray(p["position"][:2]) - q[:2]) < 0.06)]
            for p in near:
                c0 = np.asarray(p["position"], float)
                u = np.asarray(p["feature_axis"], float)
                u /= np.linalg.norm(u)
                recs.append({"seed": seed, "part": p["id"], "time": round(s.cell.time, 1),
                             "above_release_mm": round((q[2] - state["release_z"]) * 1e3, 1),
                             "tilt_deg": round(math.degrees(math.asin(min(1.0, abs(float(u[2]))))), 1),
                             "com_below_mm": round(float(q[2] - c0[2]) * 1e3, 1), "in_hand": p["id"] in held})
            state["release_z"] = None

    s = Session(seed=seed, config=config, on_message=on_message)
    s.BATCH = 1  # commands seen as the cell gets them, before it steps on
    while s.run_cycle():
        pass
    # A part counts at its own release, the first that names it: later ones may see it again,
    # lying on the plate under the jaws.
    final = {p["id"]: p for p in s.cell.parts()}
    out, seen = [], set()
    for r in recs:
        if r["part"] not in seen:
            seen.add(r["part"])
            out.append({**r, "end": final[r["part"]]["location"], "cause": final[r["part"]]["fall_cause"]})
    return out, saved


def on_plate(cell, ids):
    where = {p["id"]: p["location"] for p in cell.parts()}
    return all(where[i].startswith("site") for i in ids)


def replay_one(c, lay, delay_ms):
    """None when this descent did not touch LAY_MIN or more above the release pose."""
    cell = Cell(seed=c["seed"], parts=None, params={**camera_params(""), "hand": "pj"})
    cell.restore_state(c["state"])
    x, y, z = c["target"]
    w = c["wrist"]
    cell.advance(delay_ms / 1e3)
    cell.move_to(x, y, z, w)
    cell.wait(10)
    st = cell.status()
    h = st["z"] - z
    if h < LAY_MIN:
        return None
    if lay:
        for target in _core.lay_down_path((st["x"], st["y"], st["z"]), w, z):  # the controller's path
            cell.move_to(*target, w, False)
            cell.wait(10)
    cell.open()
    cell.wait(5)
    s2 = cell.status()
    cell.move_to(s2["x"], s2["y"], 0.32, w)
    cell.wait(10)
    cell.advance(4)
    return on_plate(cell, c["held"])


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seeds", default="1000")
    p.add_argument("--config", default=None, help="a controller TOML file (default: the built-in configuration)")
    p.add_argument("--replay", action="store_true", help="replay the upright touches, let go there and laid down")
    p.add_argument("--verbose", action="store_true", help="a line for every release, not only those that left the cell")
    a = p.parse_args(argv)
    config = open(a.config).read() if a.config else ""
    counts = collections.defaultdict(collections.Counter)
    trials = collections.Counter()
    seeds = [int(x) for x in a.seeds.split(",")]
    for seed in seeds:
        if seed >= 20000:
            raise SystemExit(f"--seeds: {seed} is a seed of the figures of record (20000 and up); tune below 20000")
    for seed in seeds:
        recs, saved = trace(seed, config, a.replay)
        for r in recs:
            band = next(name for lim, name in HEIGHTS if r["above_release_mm"] < lim * 1e3)
            counts[band]["on a site" if r["end"].startswith("site") else f"out ({r['cause']})"] += 1
            if a.verbose or not r["end"].startswith("site"):
                print(json.dumps(r), flush=True)
        for c in saved:
            for lay in (False, True):
                for k in range(4):
                    ok = replay_one(c, lay, 3 * k)
                    if ok is None:
                        break
                    trials[("laid down" if lay else "let go where it touched", "tried")] += 1
                    trials[("laid down" if lay else "let go where it touched", "on the plate")] += int(ok)
    for band in (name for _, name in HEIGHTS):
        if band in counts:
            print(json.dumps({"released": band, **dict(sorted(counts[band].items()))}))
    for how in ("let go where it touched", "laid down"):
        if trials[(how, "tried")]:
            print(json.dumps({"replayed upright touches": how, "trials": trials[(how, "tried")],
                              "on the plate": trials[(how, "on the plate")]}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
