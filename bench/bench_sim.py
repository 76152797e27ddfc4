"""Benchmark of the simulated cell: load-and-settle wall time, render time, real-time factor.

    .venv/bin/python bench/bench_sim.py [--seeds 5] [--frames 50] [--picks 6]

Targets (issue 3): settle <= 2 s, render 128² <= 5 ms, real-time factor >= 8 while picking with
20 parts in each bin. Each figure has a sanity check of its result; medians and worst cases.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
import time

import numpy as np

import holdsite
from holdsite.sim import Cell

TARGETS = {"settle": 2.0, "render128": 5.0, "rtf": 8.0}


def bench_settle(seeds: int):
    walls, cpus, sims, shares = [], [], [], []
    for seed in range(seeds):
        cell = Cell(seed=seed)
        t0, c0 = time.perf_counter(), time.process_time()
        rep = cell.load("A", {"connecting_rod": 20})
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
        assert rep["settled"] and cell.census()["bin_A"] == 20, rep
        sims.append(rep["settle_time"])
        shares.append(cell.pile_share("A"))
    return walls, cpus, sims, shares


def bench_render(frames: int):
    cell = Cell(seed=1, parts={"A": {"connecting_rod": 20}})
    out = {}
    for size in (128, 512):
        cell.render("A", size=size)  # warm
        times, cpu = [], []
        for _ in range(frames if size == 128 else max(5, frames // 5)):
            t0, c0 = time.perf_counter(), time.process_time()
            img = cell.render("A", size=size)
            times.append((time.perf_counter() - t0) * 1e3)
            cpu.append((time.process_time() - c0) * 1e3)
        assert img.shape == (size, size) and 10 < img.mean() < 200
        out[size] = times
        out[f"cpu{size}"] = cpu
    assert holdsite.detect(cell.render("A")), "no holdsite in a full bin"
    return out


def _flat(q) -> float:
    """|cos| of the angle between a part's own z axis (the rod's thickness) and the vertical."""
    w, x, y, _ = q
    return abs(1 - 2 * (x * x + y * y))


def _pick_top(cell: Cell, bin: str, site: int, tried: set) -> str:
    """Picks the highest untried rod of `bin` lying nearly flat, by its true shaft pose (a stand-in
    for the controller, which would use vision and its failure memory)."""
    rods = [p for p in cell.parts() if p["location"] == f"bin_{bin}" and p["id"] not in tried and _flat(p["quaternion"]) > 0.9]
    if not rods:
        return "empty"
    rod = max(rods, key=lambda p: p["feature_centre"][2])
    tried.add(rod["id"])
    c, a = np.array(rod["feature_centre"]), np.array(rod["feature_axis"])
    w = (math.atan2(a[1], a[0]) + math.pi) % math.pi - math.pi / 2
    steps = [lambda: cell.open(), lambda: cell.move_to(c[0], c[1], 0.18, w), lambda: cell.guarded_move_down(0.16, 0.05),
             lambda: cell.close(), lambda: cell.move_to(c[0], c[1], 0.25, w)]
    for s in steps:
        reply = s()
        if not reply:
            return "refused: " + reply.reason
        cell.wait(15)
        st = cell.status()
        if st["arm"]["id"] == reply.id and st["arm"]["state"] == "failed":
            cell.move_to(*[cell.status()[k] for k in ("x", "y")], 0.25, 0.0)
            cell.wait(15)
            return st["arm"]["reason"] + (f" ({st['overload_detail']})" if st["arm"]["reason"] == "overload" else "")
    held = cell.parts_in_hand()
    sx, sy, _ = cell.site_centre(site)
    cell.move_to(sx, sy, 0.2, 0.0)
    cell.wait(15)
    cell.open()
    cell.wait(5)
    return f"held {len(held)}" if held else "empty"


def bench_rtf(picks: int):
    cell = Cell(seed=2, parts={"connecting_rod": 20})
    t_sim0, t0, c0 = cell.time, time.perf_counter(), time.process_time()
    outcomes, tried = [], set()
    for i in range(picks):
        bin, other = ("A", "B") if i % 2 == 0 else ("B", "A")
        cell.freeze(other)
        outcomes.append(_pick_top(cell, bin, 1 if bin == "A" else 2, tried))
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    sim = cell.time - t_sim0
    census = cell.census()
    assert sum(census.values()) == 40, census
    return sim, wall, cpu, outcomes, census


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--frames", type=int, default=50)
    ap.add_argument("--picks", type=int, default=10)
    args = ap.parse_args()
    print(f"holdsite {holdsite.__version__} on {platform.processor() or platform.machine()}, "
          f"Python {platform.python_version()}; build: {holdsite._core.build_flags}; "
          f"load average before: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    walls, cpus, sims, shares = bench_settle(args.seeds)
    renders = bench_render(args.frames)
    sim, wall, cpu, outcomes, census = bench_rtf(args.picks)
    rtf = sim / wall
    rows = [
        ("load+settle 20 rods, wall s", statistics.median(walls), max(walls), f"<= {TARGETS['settle']}", max(walls) <= TARGETS["settle"]),
        ("  the same in CPU s (shared machine)", statistics.median(cpus), max(cpus), "", None),
        ("  simulated settle time, s", statistics.median(sims), max(sims), "", None),
        ("  floor share under >= 2 rods", statistics.median(shares), min(shares), "(worst = least)", None),
        ("render 128², ms", statistics.median(renders[128]), max(renders[128]), f"<= {TARGETS['render128']}",
         statistics.median(renders[128]) <= TARGETS["render128"]),
        ("  the same in CPU ms (shared machine)", statistics.median(renders["cpu128"]), max(renders["cpu128"]), "", None),
        ("render 512², ms", statistics.median(renders[512]), max(renders[512]), "", None),
        ("real-time factor, 2 bins x 20 rods, picking", rtf, rtf, f">= {TARGETS['rtf']}", rtf >= TARGETS["rtf"]),
        ("  the same per CPU second (shared machine)", sim / cpu, sim / cpu, "", None),
    ]
    print(f"\n{'measure':46} {'median':>9} {'worst':>9}  target")
    for name, med, worst, target, ok in rows:
        flag = "" if ok is None else ("  ok" if ok else "  MISSED")
        print(f"{name:46} {med:9.3f} {worst:9.3f}  {target}{flag}")
    print(f"\npicking: {args.picks} attempts, {sim:.1f} s simulated in {wall:.2f} s wall; outcomes {outcomes}; census {census}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
