"""The cycle benchmark: several seeded sessions in one process (holdsite.sessions, as `holdsite
run` runs one), with the Table II shares pooled over them, the time per piece and its arm share,
the vision cost per image and the wall-clock real-time factor. Every figure is measured in the
same run. Seeds as everywhere: --seed S --loads N (N/2 two-bin sessions) or --seeds S,S,...

    .venv/bin/python bench/bench_cycle.py --loads 20 --parts connecting_rod:20 --cpu ops
    .venv/bin/python bench/bench_cycle.py --loads 6 --cpu lsi2
"""

from __future__ import annotations

import argparse
import json
import pathlib
import statistics
import sys

from holdsite.harness import config_text
from holdsite.sessions import (SessionSpec, add_seed_options, add_stop_option, exit_code, run_sessions, seeds_from, stopped, verdict_counts, verdict_line, add_cluster_options, cluster_from)
from holdsite.sim import parse_parts


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_seed_options(p, seed=0, loads=20)
    p.add_argument("--parts", default="connecting_rod:20")
    p.add_argument("--cpu", default="ops", choices=("ops", "measured", "lsi2"))
    add_cluster_options(p, jobs=1)  # one worker: wall times undisturbed
    p.add_argument("--out", default="results/bench_cycle")
    add_stop_option(p)
    a = p.parse_args(argv)
    out = pathlib.Path(a.out)
    parts = parse_parts(a.parts)
    specs = [SessionSpec(seed=seed, parts=parts, config=config_text(cpu=a.cpu)) for seed in seeds_from(a)]

    def progress(spec, s):
        print(f"{verdict_line(s)}; p1 {s['p1']:.2f} within_three {s['within_three']:.2f} "
              f"{s.get('sim_seconds_per_piece') or float('nan'):.2f} s/piece wall {s['wall_seconds']:.1f} s", file=sys.stderr)

    results = run_sessions(specs, **cluster_from(a), progress=progress)
    # Every session counts, one that stopped early with what it removed before it stopped.
    runs = results
    cycles = sum(r["image_cycles"] for r in runs)
    pooled = {k: sum(r[k] * r["image_cycles"] for r in runs) / cycles if cycles else 0.0
              for k in ("p1", "p2", "p3", "not_removed", "within_three")}
    spp = [r["sim_seconds_per_piece"] for r in runs if r["sim_seconds_per_piece"]]
    result = {
        "command": " ".join(["bench/bench_cycle.py"] + (argv or sys.argv[1:])),
        "seeds": [spec.seed for spec in specs], "parts": a.parts, "cpu": a.cpu,
        "verdicts": verdict_counts(results),
        "stopped": [{"seed": r["seed"], "parts_removed": r.get("parts_removed", 0), "failure": r.get("failure")}
                    for r in stopped(results)],
        "pooled": pooled, "image_cycles": cycles,
        "parts_removed": sum(r["parts_removed"] for r in runs),
        "sessions": [{"seed": r["seed"], "verdict": r["verdict"], "parts_removed": r["parts_removed"],
                      "parts_left": r.get("parts_left"), "reason": r.get("verdict_reason", "")} for r in runs],
        "parts_left": [r["parts_left"] for r in runs],
        "double_picks": sum(r["double_picks"] for r in runs),
        "vision_overruns": sum(r["vision_overruns"] for r in runs),
        "sim_seconds_per_piece_median": statistics.median(spp) if spp else None,
        "arm_share_median": statistics.median([r["arm_share"] for r in runs if r["arm_share"]]) if spp else None,
        "vision_seconds_per_image_median": statistics.median([r["vision_seconds"] / r["images"] for r in runs if r["images"]] or [0.0]),
        "wall_seconds_median": statistics.median([r["wall_seconds"] for r in runs]),
        "wall_seconds_max": max(r["wall_seconds"] for r in runs),
        "real_time_factor_median": statistics.median([r["real_time_factor"] for r in runs if r.get("real_time_factor")] or [0.0]),
        "runs": runs,
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench.json").write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps({k: v for k, v in result.items() if k != "runs"}, indent=2))
    return exit_code(results, a.allow_stopped, command="bench_cycle.py")


if __name__ == "__main__":
    sys.exit(main())
