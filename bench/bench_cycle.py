"""The cycle benchmark: several seeded loads through `holdsite run` (in one process), with the
Table II shares pooled over the loads, the time per piece and its arm share, the vision cost
per image and the wall-clock real-time factor. Every figure is measured in the same run.

    .venv/bin/python bench/bench_cycle.py --loads 10 --parts connecting_rod:20 --cpu ops
    .venv/bin/python bench/bench_cycle.py --loads 3 --cpu lsi2
"""

from __future__ import annotations

import argparse
import json
import pathlib
import statistics
import sys
import time

from holdsite import cli


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--loads", type=int, default=10)
    p.add_argument("--first-seed", type=int, default=0)
    p.add_argument("--parts", default="connecting_rod:20")
    p.add_argument("--cpu", default="ops", choices=("ops", "measured", "lsi2"))
    p.add_argument("--out", default="results/bench_cycle")
    a = p.parse_args(argv)
    out = pathlib.Path(a.out)
    runs = []
    for k in range(a.loads):
        seed = a.first_seed + k
        d = out / f"seed{seed:03d}"
        t0 = time.monotonic()
        rc = cli.main(["run", "--seed", str(seed), "--parts", a.parts, "--cpu", a.cpu, "--out", str(d), "--quiet", "--overlays", "2"])
        s = json.loads((d / "summary.json").read_text())
        s["rc"] = rc
        s["bench_wall"] = time.monotonic() - t0
        runs.append(s)
        print(f"seed {seed}: p1 {s['p1']:.2f} within_three {s['within_three']:.2f} removed {s['parts_removed']} "
              f"left {s['parts_left']} {s['sim_seconds_per_piece'] or float('nan'):.2f} s/piece wall {s['wall_seconds']:.1f} s",
              file=sys.stderr)
    cycles = sum(r["image_cycles"] for r in runs)
    pooled = {k: sum(r[k] * r["image_cycles"] for r in runs) / cycles if cycles else 0.0
              for k in ("p1", "p2", "p3", "not_removed", "within_three")}
    spp = [r["sim_seconds_per_piece"] for r in runs if r["sim_seconds_per_piece"]]
    result = {
        "command": " ".join(["bench/bench_cycle.py"] + (argv or sys.argv[1:])),
        "loads": a.loads, "parts": a.parts, "cpu": a.cpu,
        "pooled": pooled, "image_cycles": cycles,
        "parts_removed": sum(r["parts_removed"] for r in runs),
        "parts_left": [r["parts_left"] for r in runs],
        "double_picks": sum(r["double_picks"] for r in runs),
        "vision_overruns": sum(r["vision_overruns"] for r in runs),
        "sim_seconds_per_piece_median": statistics.median(spp) if spp else None,
        "arm_share_median": statistics.median([r["arm_share"] for r in runs if r["arm_share"]]) if spp else None,
        "vision_seconds_per_image_median": statistics.median([r["vision_seconds"] / r["images"] for r in runs if r["images"]]),
        "wall_seconds_median": statistics.median([r["wall_seconds"] for r in runs]),
        "wall_seconds_max": max(r["wall_seconds"] for r in runs),
        "real_time_factor_median": statistics.median([r["real_time_factor"] for r in runs if r["real_time_factor"]]),
        "runs": runs,
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench.json").write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps({k: v for k, v in result.items() if k != "runs"}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
